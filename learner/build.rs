//! With the `cuda` feature, keep libtorch_cuda linked: Rust links with --as-needed, which drops it
//! because no symbol of it is referenced directly, and libtorch then reports no CUDA device.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=CARGO_FEATURE_CUDA");
    if std::env::var_os("CARGO_FEATURE_CUDA").is_none() {
        return;
    }
    let libtorch = std::env::var("LIBTORCH").unwrap_or_default();
    let cuda = std::path::Path::new(&libtorch).join("lib").join("libtorch_cuda.so");
    if !cuda.exists() {
        println!("cargo:warning=feature `cuda` is on but {} is missing: CUDA stays unavailable", cuda.display());
        return;
    }
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch_cuda");
    println!("cargo:rustc-link-arg=-Wl,--as-needed");
}
