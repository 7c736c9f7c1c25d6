//! Learning from the stored history: optimisers that pick the next trial's speed gains.
//! Behaviour cloning and classifiers join here with their issues. Nothing here talks to a robot.
//!
//! An [`Optimizer`] sees only the trials of its study (as the store returns them), so resuming a
//! campaign, or pointing an optimiser at any study, is just reading the store again.

pub mod bc;
pub mod bc_train;
pub mod classifier;
pub mod mlp;
pub mod random;
pub mod surrogate;

use std::collections::BTreeMap;

use crate::spec::{Axis, Parameter};
use crate::store::{TrialMode, TrialRecord};

#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    #[error("optimiser: {0}")]
    Invalid(String),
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

/// A deterministic per-trial seed from a campaign seed and a trial number.
/// The SHA-256 of a file's bytes, hex, read in a stream: how a checkpoint or a dataset is
/// identified in what was recorded about it.
pub fn sha256_file(path: &std::path::Path) -> std::io::Result<String> {
    use sha2::Digest;
    let mut hasher = sha2::Sha256::new();
    std::io::copy(&mut std::fs::File::open(path)?, &mut hasher)?;
    Ok(hex::encode(hasher.finalize()))
}

pub fn trial_seed(campaign_seed: u64, trial_number: i64) -> u64 {
    let mut x = campaign_seed ^ (trial_number as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The search space as Optuna distributions.
pub fn bounds(space: &[Parameter]) -> BTreeMap<Axis, (f64, f64)> {
    space.iter().map(|p| (p.name, (p.low, p.high))).collect()
}
