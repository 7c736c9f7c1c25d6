//! Uniform random search over the box (the paper's exploration distribution), and the grid.

use std::collections::BTreeMap;

use super::{trial_seed, Axis, LearnError, Optimizer, Parameter, Suggestion, TrialMode, TrialRecord};
use aquabot_types::rng::Rng;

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

/// A grid, for sweeps: each point is run until it has `per_point` COMPLETE trials, in order.
/// Trials are matched to points by the label recorded as their variant.
#[derive(Clone, Debug)]
pub struct GridSearch {
    /// (label, params) per grid point.
    pub points: Vec<(String, Vec<(Axis, f64)>)>,
    pub per_point: u64,
}

impl Optimizer for GridSearch {
    fn suggest(&mut self, history: &[TrialRecord], _trial_number: i64) -> Result<Suggestion, LearnError> {
        let done = |label: &str| {
            history
                .iter()
                .filter(|t| t.state == aquabot_store::TrialState::Complete && t.variant.as_deref() == Some(label))
                .count() as u64
        };
        let (label, params) = self
            .points
            .iter()
            .find(|(label, _)| done(label) < self.per_point)
            .ok_or_else(|| LearnError::Invalid("every grid point has its episodes".into()))?;
        let attrs = BTreeMap::from([("grid_point".to_string(), serde_json::json!(label))]);
        Ok(Suggestion { params: params.clone(), mode: TrialMode::Sweep, attrs })
    }
}
