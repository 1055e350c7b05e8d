// The build script of every crate that links libtorch (their Cargo.toml `build` points here).
pub fn main() {
    // tch adds no rpath; bake the libtorch folder into this package's binaries and tests so they run
    // without LD_LIBRARY_PATH. The canonical path matters: libtorch_cpu finds the CUDA stubs it NEEDs
    // through its own $ORIGIN rpath, which a symlinked folder would break.
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(dir) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        let lib = lib.canonicalize().unwrap_or(lib);
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
