//! The `navigate` policy kind: to a zone at a fixed height on the pool-camera pose.

use aquabot_robot::action;

use crate::core::control::pose_pd;
use crate::core::policy::{ActionChunk, Needs, Observation, Policy};

/// PD steering on the localisation pose to a zone at a fixed height, holding whatever is in the gripper.
pub struct Navigate {
    target: String,
    tolerance_m: f64,
    height_m: f64,
    control_hz: f64,
}

impl Navigate {
    pub fn new(target: String, tolerance_m: f64, height_m: f64, control_hz: f64) -> Self {
        Navigate { target, tolerance_m, height_m, control_hz }
    }
}

impl Policy for Navigate {
    fn kind(&self) -> &'static str {
        "navigate"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn control_hz(&self) -> f64 {
        self.control_hz
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut a = [0.0; action::DIM];
        let Some(zone) = obs.context.zone(&self.target) else { return vec![a] };
        let c = zone.region.center();
        let goal = [c[0], c[1], self.height_m];
        a[..6].copy_from_slice(&pose_pd(&obs.pose, goal, None, self.tolerance_m, 0.5));
        vec![a]
    }
}
