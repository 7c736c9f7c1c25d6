//! Bakes libtorch's location into the binaries and the integration tests so they run without
//! LD_LIBRARY_PATH. torch-sys exports its lib folder as DEP_TCH_LIBTORCH_LIB because this package
//! depends on it directly. Only libtorch's CPU part is linked (where a binary uses it at all);
//! `aquabot-full` loads the CUDA part at start where a GPU is asked for and present
//! (`aquabot_learned::cuda`), and a test that uses no network links no libtorch at all.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath={lib}");
        // Where aquabot-full finds libtorch's CUDA part, loaded at start only where a GPU is
        // asked for and present (aquabot_learned::cuda).
        println!("cargo:rustc-env=AQUABOT_TORCH_LIB={lib}");
    }
}
