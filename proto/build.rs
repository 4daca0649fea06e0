//! Generates the thermoloco.v1 messages and services, and the ONNX model messages (the official
//! `onnx.proto` of the onnx 1.20.0 wheel, vendored in onnx/ with its licence) that
//! `thermoloco export --format onnx` writes, with a vendored protoc (no system install).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protoc = protoc_bin_vendored::protoc_bin_path()?;
    // SAFETY: build scripts are single-threaded; prost-build reads PROTOC from the environment.
    unsafe { std::env::set_var("PROTOC", protoc) };
    println!("cargo:rerun-if-changed=thermoloco.proto");
    println!("cargo:rerun-if-changed=onnx/onnx.proto");
    tonic_prost_build::configure().bytes(".thermoloco.v1.Tensor.data").compile_protos(&["thermoloco.proto"], &["."])?;
    tonic_prost_build::configure()
        .build_client(false)
        .build_server(false)
        .compile_protos(&["onnx/onnx.proto"], &["onnx"])?;
    Ok(())
}
