//! Behaviour cloning on libtorch (tch): the BC network ([`bc`]) with its decoders (the paper's MLP,
//! [`diffusion`] and [`act`]), its training on demonstration datasets ([`bc_train`], with the
//! decoded frames kept beside a dataset, [`frame_cache`], and Adam over all the weights at once,
//! [`adam`], with each camera's encoder on a thread of its own, [`cameras`]), and trash sorting's image classifier ([`classifier`]).
//!
//! The only crate of ours that links libtorch, with the engine's policies that run its models.
//! It reads datasets from the store's demonstration files and never talks to a robot.

pub mod act;
pub mod adam;
pub mod bc;
pub mod bc_train;
pub mod cameras;
pub mod classifier;
pub mod diffusion;
pub mod frame_cache;

/// libtorch draws from one random generator for the whole process, and a crate's tests run side
/// by side in one. Each test here that draws from it (a new network's weights, a random batch, a
/// training step's noise) holds this lock, so that a test which seeds the generator twice to
/// compare two computations gets the same draws both times, however the host schedules it.
#[cfg(test)]
pub(crate) fn torch_rng() -> std::sync::MutexGuard<'static, ()> {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    GENERATOR.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
