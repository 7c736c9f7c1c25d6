//! The `navigate` policy kind: to a zone at a fixed height on the pool-camera pose.

use aquabot_robot::action;
use aquabot_spec::task::PidGains;

use crate::core::control::{Goal, PosePid};
use crate::core::policy::{ActionChunk, Needs, Observation, Policy};

/// PID steering on the localisation pose to a zone at a fixed height, holding whatever is in
/// the gripper.
pub struct Navigate {
    target: String,
    tolerance_m: f64,
    height_m: f64,
    control_hz: f64,
    pid: PosePid,
}

impl Navigate {
    pub fn new(target: String, tolerance_m: f64, height_m: f64, control_hz: f64, pid: PidGains) -> Self {
        Navigate { target, tolerance_m, height_m, control_hz, pid: PosePid::new(pid) }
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
        let goal = Goal {
            position_m: [c[0], c[1], self.height_m],
            yaw_rad: None,
            tolerance_m: self.tolerance_m,
            max_cmd: 0.5,
        };
        let m = self.pid.command(obs.t_s, &obs.pose, obs.proprio.rates_radps[2], &goal);
        a[..6].copy_from_slice(&m);
        vec![a]
    }
}
