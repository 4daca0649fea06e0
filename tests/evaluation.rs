//! The Evaluator with real processes on loopback: a `thermoloco-evaluator` serving the CLI client
//! (`thermoloco eval ... --server`), its results folder and refusals, a client killed mid-stream
//! freeing its slot; and a running `thermoloco learner` evaluating its own latest checkpoint.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use thermoloco_tests::{binary, free_port, python, wait_for_port, workspace};

/// A scratch folder, removed at the end unless the test failed.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("thermoloco-evaluation-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("files kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Kills a child process when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn eval(url: &str, token: &str, args: &[&str]) -> Output {
    Command::new(binary("thermoloco"))
        .arg("eval")
        .args(args)
        .args(["--server", url, "--token", token])
        .output()
        .unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn start_evaluator(dir: &Path, port: u16) -> Killed {
    let log = std::fs::File::create(dir.join("evaluator.log")).unwrap();
    let child = Command::new(binary("thermoloco-evaluator"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--token", "sesame", "--max-running", "1", "--threads", "1"])
        .arg("--policies")
        .arg(dir.join("policies"))
        .arg("--results-dir")
        .arg(dir.join("served"))
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    wait_for_port(port, Duration::from_secs(20));
    Killed(child)
}

#[test]
fn an_evaluator_process_serves_the_cli_refuses_strangers_and_frees_a_killed_clients_slot() {
    let scratch = Scratch::new("served");
    let dir = &scratch.0;
    let exported = Command::new(binary("thermoloco"))
        .args(["export", "--policy", "nlp", "--out"])
        .arg(dir.join("policies").join("nlp-copy"))
        .output()
        .unwrap();
    assert!(exported.status.success(), "{}", text(&exported.stderr));
    let port = free_port();
    let _evaluator = start_evaluator(dir, port);
    let url = format!("http://127.0.0.1:{port}");

    let listed = eval(&url, "sesame", &["policies"]);
    assert!(listed.status.success(), "{}", text(&listed.stderr));
    for name in ["| default | nominal", "| nlp | nominal", "| nlp-copy | nominal"] {
        assert!(text(&listed.stdout).contains(name), "{name}: {}", text(&listed.stdout));
    }
    let stranger = eval(&url, "wrong", &["policies"]);
    assert!(!stranger.status.success());
    assert!(text(&stranger.stderr).contains("bearer token"), "{}", text(&stranger.stderr));

    // The shipped nlp and its exported copy are the same weights: the same trials, number for number.
    let out = dir.join("out");
    let trials = ["--trials", "2", "--terrain", "slope_course", "--start-c", "58", "--seed", "5"];
    let mut args = vec!["terrain-trials", "--policy", "nlp", "--policy", "nlp-copy", "--out", out.to_str().unwrap()];
    args.extend(trials);
    let ran = eval(&url, "sesame", &args);
    assert!(ran.status.success(), "{}", text(&ran.stderr));
    assert!(text(&ran.stdout).contains("Table II"), "{}", text(&ran.stdout));
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    assert_eq!(result["reports"]["nlp"], result["reports"]["nlp-copy"]);
    let csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2, "{csv}");
    assert!(std::fs::read_to_string(out.join("tables.md")).unwrap().contains("slope_course"));
    let served: Vec<_> = std::fs::read_dir(dir.join("served")).unwrap().flatten().collect();
    assert_eq!(served.len(), 1, "the evaluator writes one results folder per evaluation");

    // The Python client's example: the same request gives the same numbers as the Rust client's.
    let python_out = dir.join("python");
    let example = Command::new(python())
        .arg(workspace().join("proto/python/examples/terrain_trials.py"))
        .args(["--server", &format!("127.0.0.1:{port}"), "--token", "sesame", "--policy", "nlp"])
        .args(trials)
        .arg("--out")
        .arg(&python_out)
        .output()
        .unwrap();
    assert!(example.status.success(), "{}", text(&example.stderr));
    let printed = text(&example.stdout);
    assert!(printed.contains("nlp: nominal") && printed.contains("Table II"), "{printed}");
    let from_python: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(python_out.join("result.json")).unwrap()).unwrap();
    assert_eq!(from_python["reports"]["nlp"], result["reports"]["nlp"]);

    // Every scenario through the Python client, at a tiny size.
    let every = Command::new(python())
        .arg(workspace().join("proto/python/examples/every_scenario.py"))
        .args(["--server", &format!("127.0.0.1:{port}"), "--token", "sesame", "--policy", "nlp"])
        .output()
        .unwrap();
    assert!(every.status.success(), "{}", text(&every.stderr));
    let lines: Vec<serde_json::Value> =
        text(&every.stdout).lines().map(|line| serde_json::from_str(line).unwrap()).collect();
    let scenarios: Vec<&str> = lines.iter().filter_map(|line| line["scenario"].as_str()).collect();
    assert_eq!(scenarios, ["walk", "long_horizon", "step_commands", "terrain_trials", "long_course"]);
    for line in &lines[..5] {
        assert!(line["report"].is_object() && line["files"].as_array().unwrap().len() >= 3, "{line}");
    }
    assert_eq!(lines[5]["refused"], "StatusCode.NOT_FOUND", "{}", lines[5]);

    let refused = eval(&url, "sesame", &["walk", "--policy", "nlp", "--robots", "0"]);
    assert!(!refused.status.success());
    assert!(text(&refused.stderr).contains("robots"), "{}", text(&refused.stderr));

    // One slot: a long evaluation holds it, a second call is refused, and killing the first
    // client frees it.
    let log = dir.join("evaluator.log");
    let trials_started = || std::fs::read_to_string(&log).unwrap().matches("\"terrain_trials\"").count();
    let before = trials_started();
    let mut long = Killed(
        Command::new(binary("thermoloco"))
            .args([
                "eval",
                "terrain-trials",
                "--policy",
                "nlp",
                "--trials",
                "256",
                "--server",
                &url,
                "--token",
                "sesame",
            ])
            .arg("--out")
            .arg(dir.join("never"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let walk_out = dir.join("walk");
    let walk = ["walk", "--policy", "nlp", "--robots", "1", "--out", walk_out.to_str().unwrap()];
    let started = Instant::now();
    while trials_started() <= before {
        assert!(started.elapsed() < Duration::from_secs(30), "the long evaluation never started");
        std::thread::sleep(Duration::from_millis(100));
    }
    let busy = eval(&url, "sesame", &walk);
    assert!(!busy.status.success());
    assert!(text(&busy.stderr).contains("evaluations already"), "{}", text(&busy.stderr));
    long.0.kill().unwrap();
    let _ = long.0.wait();
    let started = Instant::now();
    loop {
        let free = eval(&url, "sesame", &walk);
        if free.status.success() {
            break;
        }
        assert!(text(&free.stderr).contains("evaluations already"), "{}", text(&free.stderr));
        assert!(started.elapsed() < Duration::from_secs(30), "the killed client's slot was never freed");
        std::thread::sleep(Duration::from_millis(100));
    }
}

const CONFIG: &str = r#"
seed = 3
threads = 1
checkpoint_every = 1

[env]
num_envs = 4

[env.terrain]
kind = "flat"

[ppo]
steps_per_env = 8

[curriculum]
terrain = false

[budget]
nominal_samples = 10000000
"#;

#[test]
fn a_running_learner_evaluates_its_own_latest_checkpoint() {
    let scratch = Scratch::new("learner");
    let dir = &scratch.0;
    std::fs::write(dir.join("config.toml"), CONFIG).unwrap();
    let port = free_port();
    let log = std::fs::File::create(dir.join("learner.log")).unwrap();
    let _learner = Killed(
        Command::new(binary("thermoloco"))
            .args(["learner", "--listen", &format!("127.0.0.1:{port}"), "--token", "sesame", "--config"])
            .arg(dir.join("config.toml"))
            .arg("--run-dir")
            .arg(dir.join("run"))
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    wait_for_port(port, Duration::from_secs(20));
    let url = format!("http://127.0.0.1:{port}");
    let _actor = Killed(
        Command::new(binary("thermoloco-actor"))
            .args(["--learner", &url, "--token", "sesame", "--envs", "4", "--threads", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let started = Instant::now();
    while !text(&eval(&url, "sesame", &["policies"]).stdout).contains("| latest | nominal") {
        assert!(started.elapsed() < Duration::from_secs(120), "no checkpoint listed as latest");
        std::thread::sleep(Duration::from_millis(200));
    }
    let json = dir.join("walk.json");
    let walk = eval(
        &url,
        "sesame",
        &[
            "walk",
            "--policy",
            "latest",
            "--robots",
            "1",
            "--json",
            json.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ],
    );
    assert!(walk.status.success(), "{}", text(&walk.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(report["mean_speed_error"].as_f64().unwrap().is_finite(), "{report}");
    assert_eq!(report["check"]["robots"].as_u64(), Some(1));
}
