//! Learning from the stored history: optimisers that pick the next trial's speed gains.
//! Behaviour cloning and classifiers (libtorch) are `aquabot-bc`. Nothing here talks to a robot,
//! and nothing links a native library.
//!
//! An [`Optimizer`] sees only the trials of its study (as the store returns them), so resuming a
//! campaign, or pointing an optimiser at any study, is just reading the store again.

pub mod ensemble;
pub mod failure_aware;
pub mod mlp;
pub mod optuna;
pub mod random;
pub mod study;
pub mod surrogate;
pub mod synthetic;
pub mod work;

use std::collections::BTreeMap;

use aquabot_spec::{Axis, Parameter};
use aquabot_store::{TrialMode, TrialRecord};

#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    #[error("optimiser: {0}")]
    Invalid(String),
    #[error("optimiser: {0}")]
    Bridge(String),
}

/// The next trial's params and how they were chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Suggestion {
    pub params: Vec<(Axis, f64)>,
    pub mode: TrialMode,
    /// Recorded as trial system attributes: predicted value, surrogate loss, ...
    pub attrs: BTreeMap<String, serde_json::Value>,
}

/// Picks the next params from a study's history. Same history and seed, same suggestion.
pub trait Optimizer: Send {
    fn suggest(&mut self, history: &[TrialRecord], trial_number: i64) -> Result<Suggestion, LearnError>;
}

pub use aquabot_types::rng::trial_seed;

/// The search space as Optuna distributions.
pub fn bounds(space: &[Parameter]) -> BTreeMap<Axis, (f64, f64)> {
    space.iter().map(|p| (p.name, (p.low, p.high))).collect()
}
