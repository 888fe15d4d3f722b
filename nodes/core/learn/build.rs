//! Bakes an absolute rpath to libtorch into this package's own binaries (tests, examples).
//!
//! `.cargo/config.toml` sets `LIBTORCH=<repo>/.libtorch` for torch-sys and adds
//! `$ORIGIN`-relative rpaths that work for the default `target/` directory. Those cannot help
//! when `CARGO_TARGET_DIR` points outside the checkout, so this script adds `$LIBTORCH/lib` as
//! well. `rustc-link-arg` only reaches this package's binaries, not dependents', which is why
//! the config-level rpath is still needed.
//!
//! Note for GPU trainers: the linker drops `libtorch_cuda.so` (nothing references it directly),
//! so `tch::Cuda::is_available()` is false unless the *binary's* own build script adds
//! `cargo:rustc-link-arg-bins=-Wl,--push-state,--no-as-needed,-ltorch_cuda,--pop-state`.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let linux = std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "linux");
    if let (true, Some(libtorch)) = (linux, std::env::var_os("LIBTORCH")) {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
