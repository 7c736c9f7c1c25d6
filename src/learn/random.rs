//! Uniform random search over the box (the paper's exploration distribution), and the grid.

use super::*;
use crate::sim::rng::Rng;

/// Uniform sampling in [low, high] per dimension, seeded per trial number.
#[derive(Clone, Debug)]
pub struct RandomSearch {
    pub space: Vec<Parameter>,
    pub seed: u64,
}

impl RandomSearch {
    pub fn sample(&self, trial_number: i64, stream: u64) -> Vec<(Axis, f64)> {
        let mut rng = Rng::derive(trial_seed(self.seed, trial_number), stream);
        self.space.iter().map(|p| (p.name, rng.range(p.low, p.high))).collect()
    }
}

impl Optimizer for RandomSearch {
    fn suggest(&mut self, _history: &[TrialRecord], trial_number: i64) -> Result<Suggestion, LearnError> {
        Ok(Suggestion { params: self.sample(trial_number, 0x5EED), mode: TrialMode::Explore, attrs: BTreeMap::new() })
    }
}
