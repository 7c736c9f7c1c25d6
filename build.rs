//! Bakes libtorch's location into every binary we build (the CLI, tests, benches) so they run
//! without LD_LIBRARY_PATH. torch-sys exports its lib folder as DEP_TCH_LIBTORCH_LIB because this
//! crate depends on it directly; `--no-as-needed -ltorch` keeps the CUDA parts of libtorch linked
//! when the venv's torch has them, so a GPU is used where one exists.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath={lib}");
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
        println!("cargo:rustc-link-arg=-ltorch");
        println!("cargo:rustc-link-arg=-Wl,--as-needed");
    }
}
