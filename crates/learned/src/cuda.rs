//! CUDA for libtorch, loaded only when a GPU is asked for and present. The binaries link
//! libtorch's CPU part alone (`libtorch_cpu`); its CUDA part (`libtorch_cuda`, with cuDNN,
//! cuBLAS and the rest) registers itself with libtorch when it is loaded, so loading it at start
//! is what makes `tch::Cuda::is_available()` true. Without a GPU it is never loaded: a process
//! on a CPU machine maps none of it.
//!
//! `AQUABOT_DEVICE` asks: `cpu` never loads it; `cuda` loads it or fails; unset (or `auto`)
//! loads it where an NVIDIA device is present (`/dev/nvidiactl`).

use std::path::{Path, PathBuf};

/// What `AQUABOT_DEVICE` asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceChoice {
    Cpu,
    Auto,
    Cuda,
}

#[derive(Debug, thiserror::Error)]
pub enum CudaError {
    #[error("AQUABOT_DEVICE={0}: expected cpu, cuda or auto")]
    BadChoice(String),
    #[error("AQUABOT_DEVICE=cuda, but this machine shows no NVIDIA device (/dev/nvidiactl)")]
    NoDevice,
    #[error("cannot load {}: {message}", .path.display())]
    Load { path: PathBuf, message: String },
}

impl DeviceChoice {
    /// From `AQUABOT_DEVICE`.
    pub fn from_env() -> Result<DeviceChoice, CudaError> {
        match std::env::var("AQUABOT_DEVICE").as_deref() {
            Err(_) | Ok("") | Ok("auto") => Ok(DeviceChoice::Auto),
            Ok("cpu") => Ok(DeviceChoice::Cpu),
            Ok("cuda") => Ok(DeviceChoice::Cuda),
            Ok(other) => Err(CudaError::BadChoice(other.to_string())),
        }
    }
}

/// Whether this machine has an NVIDIA device (its driver's control node).
pub fn device_present() -> bool {
    Path::new("/dev/nvidiactl").exists()
}

/// Loads `libtorch_cuda.so` from `torch_lib` where `choice` and the machine ask for it; whether
/// it was loaded. Under `auto`, a libtorch without a CUDA part (a CPU build) is no error, and one
/// that does not load is a warning (the process goes on on the CPU); under `cuda` both are.
pub fn load(choice: DeviceChoice, torch_lib: &Path) -> Result<bool, CudaError> {
    let wanted = match choice {
        DeviceChoice::Cpu => false,
        DeviceChoice::Auto => device_present(),
        DeviceChoice::Cuda if device_present() => true,
        DeviceChoice::Cuda => return Err(CudaError::NoDevice),
    };
    let path = torch_lib.join("libtorch_cuda.so");
    if !wanted || (choice == DeviceChoice::Auto && !path.is_file()) {
        return Ok(false);
    }
    match open_for_good(&path) {
        Ok(()) => Ok(true),
        Err(message) if choice == DeviceChoice::Auto => {
            tracing::warn!("{}: {message}; running on the CPU", path.display());
            Ok(false)
        }
        Err(message) => Err(CudaError::Load { path, message }),
    }
}

/// `dlopen(path, RTLD_NOW | RTLD_GLOBAL)`, never closed.
// Loading a library runs its initialisers: libtorch_cuda's register the CUDA backend with the
// libtorch already loaded, which is the point. It is never unloaded, so nothing it registered
// dangles; RTLD_GLOBAL lets the libraries it loads resolve against each other.
#[allow(unsafe_code)]
fn open_for_good(path: &Path) -> Result<(), String> {
    use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
    let lib = unsafe { Library::open(Some(path), RTLD_NOW | RTLD_GLOBAL) }.map_err(|e| e.to_string())?;
    std::mem::forget(lib);
    Ok(())
}
