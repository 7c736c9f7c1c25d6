//! The `release` policy kind: open the jaws and back away.

use aquabot_robot::action;

use crate::core::policy::{ActionChunk, Needs, Observation, Policy};

/// Opens the gripper for `duration_s` and backs up a little: the place stage.
pub struct Release {
    duration_s: f64,
    started_s: Option<f64>,
    now_s: f64,
}

impl Release {
    pub fn new(duration_s: f64) -> Self {
        Release { duration_s, started_s: None, now_s: 0.0 }
    }
}

impl Policy for Release {
    fn kind(&self) -> &'static str {
        "release"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn start(&mut self, _seed: u64) {
        self.started_s = None;
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let start = *self.started_s.get_or_insert(obs.t_s);
        self.now_s = obs.t_s;
        let mut a = [0.0; action::DIM];
        a[action::OPEN] = 1.0;
        if obs.t_s - start > 0.5 * self.duration_s {
            a[action::SURGE] = -0.3;
            a[action::HEAVE] = 0.3;
        }
        vec![a]
    }
    fn done(&self) -> bool {
        self.started_s.is_some_and(|s| self.now_s - s >= self.duration_s)
    }
}
