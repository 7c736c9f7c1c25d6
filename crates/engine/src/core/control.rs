//! Steering on the pose estimate: the PID controller behind the `navigate` policy and the
//! `navigate_to` reset step, tested alone and wrapped by each.
//!
//! Proportional action alone leaves a standing error wherever something pushes steadily (a
//! current, a held object's weight less its buoyancy): the error must grow until its command
//! balances the push. The integral takes that load instead, as a pilot leans into a current.
//! The derivative acts on the measured velocity (from successive fixes; the IMU's yaw rate), so
//! a new goal gives no kick.

use aquabot_robot::{FixQuality, PoseEstimate};
use aquabot_spec::task::{PidAxis, PidGains};
use aquabot_types::wrap_angle as wrap;

/// Within this distance of the goal the horizontal and vertical integrals accumulate; farther
/// out the vehicle is in transit and proportional action saturates anyway.
const INTEGRATE_WITHIN_M: f64 = 0.4;
/// The time constant of the low-pass filter on the velocity from successive fixes.
const VELOCITY_TAU_S: f64 = 0.15;

/// Where a navigation goes: a position in the pool frame, optionally a heading; inside
/// `tolerance_m` the proportional horizontal action halves, so the vehicle settles instead of
/// hunting; every axis's command stays within `max_cmd`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    pub position_m: [f64; 3],
    pub yaw_rad: Option<f64>,
    pub tolerance_m: f64,
    pub max_cmd: f64,
}

/// PID on the pose estimate toward a goal in the pool frame, returning the normalised motion
/// command in the body frame. Holds state (the integrals, the velocity estimate): one per
/// navigation, [`PosePid::reset`] for a new one. With no fix it gives zero thrust rather than
/// flying blind, and neither integrates nor differentiates.
#[derive(Clone, Debug)]
pub struct PosePid {
    gains: PidGains,
    /// Accumulated error: pool-frame x, y, z (metre-seconds) and yaw (radian-seconds).
    integral: [f64; 4],
    /// The last control tick's time.
    last_tick_s: Option<f64>,
    /// The last fix used for the velocity estimate: its time and position.
    last_fix: Option<(f64, [f64; 3])>,
    /// Pool-frame velocity, low-pass filtered over successive fixes.
    velocity: [f64; 3],
}

impl PosePid {
    pub fn new(gains: PidGains) -> Self {
        PosePid { gains, integral: [0.0; 4], last_tick_s: None, last_fix: None, velocity: [0.0; 3] }
    }

    /// Forgets the integrals and the velocity estimate (a new navigation).
    pub fn reset(&mut self) {
        *self = PosePid::new(self.gains);
    }

    /// The command at `t_s` toward `goal`; `yaw_rate` is the IMU's (rad/s).
    pub fn command(&mut self, t_s: f64, pose: &PoseEstimate, yaw_rate: f64, goal: &Goal) -> [f64; 6] {
        let Goal { position_m: goal, yaw_rad: yaw_goal, tolerance_m, max_cmd } = *goal;
        let mut m = [0.0; 6];
        if pose.quality == FixQuality::None {
            self.last_tick_s = None;
            self.last_fix = None;
            return m;
        }
        let dt = self.last_tick_s.map_or(0.0, |t| (t_s - t).clamp(0.0, 0.1));
        self.last_tick_s = Some(t_s);
        self.observe(pose);

        let p = pose.position_m;
        let e = [goal[0] - p[0], goal[1] - p[1], goal[2] - p[2]];
        let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
        let slow = if dist < tolerance_m { 0.5 } else { 1.0 };
        let (h, v) = (self.gains.horizontal, self.gains.vertical);
        // Pool-frame demand before the integral, then with it.
        let pd = |g: &PidAxis, e: f64, vel: f64, slow: f64| g.p * e * slow - g.d * vel;
        let ux = pd(&h, e[0], self.velocity[0], slow) + h.i * self.integral[0];
        let uy = pd(&h, e[1], self.velocity[1], slow) + h.i * self.integral[1];
        let uz = pd(&v, e[2], self.velocity[2], 1.0) + v.i * self.integral[2];

        let yaw = pose.rpy_rad[2];
        let (c, s) = (yaw.cos(), yaw.sin());
        let (fx, fy) = (c * ux + s * uy, -s * ux + c * uy);
        m[0] = fx.clamp(-max_cmd, max_cmd);
        m[1] = fy.clamp(-max_cmd, max_cmd);
        m[2] = uz.clamp(-max_cmd, max_cmd);
        let yaw_err = yaw_goal.map_or(0.0, |g| wrap(g - yaw));
        let yg = self.gains.yaw;
        let ur = yg.p * yaw_err - yg.d * yaw_rate + yg.i * self.integral[3];
        m[5] = ur.clamp(-max_cmd, max_cmd);

        // Anti-windup: integrate only near the goal and while the loop's command is not
        // saturated, and never past the limit.
        let near = dist.max(e[2].abs()) < INTEGRATE_WITHIN_M;
        let horizontal_free = fx.abs() < max_cmd && fy.abs() < max_cmd;
        let limit = self.gains.integral_limit;
        let integrate = |i: &mut f64, g: &PidAxis, e: f64, free: bool| {
            if g.i > 0.0 && free {
                *i = (*i + e * dt).clamp(-limit / g.i, limit / g.i);
            }
        };
        integrate(&mut self.integral[0], &h, e[0], near && horizontal_free);
        integrate(&mut self.integral[1], &h, e[1], near && horizontal_free);
        integrate(&mut self.integral[2], &v, e[2], near && uz.abs() < max_cmd);
        integrate(&mut self.integral[3], &yg, yaw_err, yaw_goal.is_some() && ur.abs() < max_cmd);
        m
    }

    /// Updates the velocity estimate from a new fix (a fix arrives at the localiser's rate,
    /// slower than control ticks; a repeated one changes nothing).
    fn observe(&mut self, pose: &PoseEstimate) {
        match self.last_fix {
            Some((t, _)) if pose.t_s <= t => {}
            Some((t, p)) if pose.t_s - t < 0.5 => {
                let dt = pose.t_s - t;
                let a = 1.0 - (-dt / VELOCITY_TAU_S).exp();
                for ((v, now), then) in self.velocity.iter_mut().zip(pose.position_m).zip(p) {
                    *v += a * ((now - then) / dt - *v);
                }
                self.last_fix = Some((pose.t_s, pose.position_m));
            }
            // The first fix, or one after a gap: no velocity to tell yet.
            _ => {
                self.velocity = [0.0; 3];
                self.last_fix = Some((pose.t_s, pose.position_m));
            }
        }
    }
}
