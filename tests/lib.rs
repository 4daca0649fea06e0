//! The slower suites of thermoloco live in this package's `[[test]]` targets (`make test-slow`);
//! this library holds what the process suites share.

use std::path::{Path, PathBuf};

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is inside the workspace").to_path_buf()
}

/// The interpreter `make python-client` installs the Python client (and `tensorboard`) into.
pub fn python() -> PathBuf {
    let path = workspace().join("target/py-venv/bin/python");
    assert!(path.exists(), "{} is missing: run `make python-client` (make test does)", path.display());
    path
}

/// A workspace binary, next to the running test's executable (`make test` builds them first).
pub fn binary(name: &str) -> PathBuf {
    let test_exe = std::env::current_exe().expect("the test knows its executable");
    let dir = test_exe.parent().and_then(|deps| deps.parent()).expect("tests run from target/<profile>/deps");
    let path = dir.join(name);
    assert!(path.exists(), "{} is missing: build the workspace's binaries first (make test does)", path.display());
    path
}

/// A port free on 127.0.0.1 now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .map(|address| address.port())
        .expect("a free port")
}

/// Waits until `127.0.0.1:port` accepts connections (panics after `timeout`).
pub fn wait_for_port(port: u16, timeout: std::time::Duration) {
    let started = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(started.elapsed() < timeout, "nothing listens on port {port}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// Exports the shipped or checkpointed `policy` with `thermoloco export --format onnx` into a fresh
/// temporary folder named after `suite`, and returns the folder.
pub fn export_onnx(policy: &str, suite: &str) -> PathBuf {
    let name: String = policy.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    let out = std::env::temp_dir().join(format!("thermoloco-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let exported = std::process::Command::new(binary("thermoloco"))
        .args(["export", "--policy", policy, "--format", "onnx", "--out"])
        .arg(&out)
        .output()
        .expect("thermoloco runs");
    assert!(exported.status.success(), "{policy}: {}", String::from_utf8_lossy(&exported.stderr));
    out
}
