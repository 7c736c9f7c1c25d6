//! Bakes libtorch's location into the `aquabot` binary and the integration tests so they run
//! without LD_LIBRARY_PATH. torch-sys exports its lib folder as DEP_TCH_LIBTORCH_LIB because this
//! package depends on it directly. Only `aquabot-full` gets `--no-as-needed -ltorch`, which keeps the
//! CUDA parts of libtorch linked when the venv's torch has them (a GPU is used where one exists);
//! a test that uses no network links no libtorch at all.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath={lib}");
        println!("cargo:rustc-link-arg-bin=aquabot-full=-Wl,--no-as-needed");
        println!("cargo:rustc-link-arg-bin=aquabot-full=-ltorch");
        println!("cargo:rustc-link-arg-bin=aquabot-full=-Wl,--as-needed");
    }
}
