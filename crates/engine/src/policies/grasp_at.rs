//! The `grasp_at` policy kind: a grasp at a known place on the pool-camera fix alone (no image
//! of the vehicle's own), as a real vehicle can make where its reset released the object.
//!
//! Over the object at `hover_m`, then down until the jaws' centre is on it, then close. Jaws
//! that close fully have missed: open, climb back to the hover height, try again.

use aquabot_robot::{action, FixQuality, PoseEstimate};

use crate::core::policy::{ActionChunk, Needs, Observation, Policy};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Approach,
    Descend,
    Close { since_s: f64 },
}

pub struct GraspAt {
    object_m: [f64; 3],
    jaws_body_m: [f64; 3],
    tolerance_m: f64,
    hover_m: f64,
    max_command: f64,
    control_hz: f64,
    phase: Phase,
    settled_since: Option<f64>,
    /// The velocity estimated from successive fixes (low-passed), for damping.
    velocity: [f64; 3],
    last_fix: Option<(f64, [f64; 3])>,
}

impl GraspAt {
    pub fn new(
        object_m: [f64; 3],
        jaws_body_m: [f64; 3],
        tolerance_m: f64,
        hover_m: f64,
        max_command: f64,
        control_hz: f64,
    ) -> Self {
        GraspAt {
            object_m,
            jaws_body_m,
            tolerance_m,
            hover_m,
            max_command,
            control_hz,
            phase: Phase::Approach,
            settled_since: None,
            velocity: [0.0; 3],
            last_fix: None,
        }
    }

    /// Where the body must be for the jaws' centre to be at `target` (attitude as it is now).
    fn body_goal(&self, pose: &PoseEstimate, target: [f64; 3]) -> [f64; 3] {
        let at_origin = PoseEstimate { position_m: [0.0; 3], ..*pose };
        let offset = jaws_in_pool(&at_origin, self.jaws_body_m);
        std::array::from_fn(|i| target[i] - offset[i])
    }
}

impl Policy for GraspAt {
    fn kind(&self) -> &'static str {
        "grasp_at"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn control_hz(&self) -> f64 {
        self.control_hz
    }
    fn start(&mut self, _seed: u64) {
        self.phase = Phase::Approach;
        self.settled_since = None;
        self.velocity = [0.0; 3];
        self.last_fix = None;
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut a = [0.0; action::DIM];
        let pose = &obs.pose;
        if pose.quality == FixQuality::None {
            // No fix: hold still, jaws as they are.
            return vec![a];
        }
        // Where the object is: below the jaws where the reset released it, else the spec's place.
        let object = match obs.context.released_at.filter(|r| r.quality != FixQuality::None) {
            Some(r) => {
                // Full attitude: held weight at the front pitches the vehicle nose-down.
                let jaws = jaws_in_pool(&r, self.jaws_body_m);
                [jaws[0], jaws[1], self.object_m[2]]
            }
            None => self.object_m,
        };
        let above = [object[0], object[1], object[2] + self.hover_m];
        let target = match self.phase {
            Phase::Approach => above,
            Phase::Descend | Phase::Close { .. } => object,
        };
        let goal = self.body_goal(pose, target);
        let p = pose.position_m;
        let t = obs.t_s;
        if let Some((t0, p0)) = self.last_fix.filter(|(t0, _)| t - t0 > 1e-3) {
            for i in 0..3 {
                self.velocity[i] = 0.6 * self.velocity[i] + 0.4 * (p[i] - p0[i]) / (t - t0);
            }
        }
        self.last_fix = Some((t, p));
        // Across the jaws (body y) the object must sit within the gap; along them (body x) the
        // jaws are long: the lateral error is the one held to the tolerance.
        let (c, s) = (pose.rpy_rad[2].cos(), pose.rpy_rad[2].sin());
        let (dx, dy) = (goal[0] - p[0], goal[1] - p[1]);
        let (along, across) = ((c * dx + s * dy).abs(), (-s * dx + c * dy).abs());
        let horizontal = across.max(along / 3.0);
        let vertical = (goal[2] - p[2]).abs();
        tracing::debug!(t, object = ?object, phase = ?self.phase, horizontal, vertical, pos = ?p, goal = ?goal, opening = obs.proprio.gripper_opening, "grasp_at");
        match self.phase {
            Phase::Approach => {
                a[action::OPEN] = 1.0;
                if horizontal < self.tolerance_m && vertical < 2.0 * self.tolerance_m {
                    self.phase = Phase::Descend;
                }
            }
            Phase::Descend => {
                a[action::OPEN] = 1.0;
                if horizontal < self.tolerance_m && vertical < self.tolerance_m {
                    let since = *self.settled_since.get_or_insert(t);
                    if t - since >= 0.3 {
                        self.phase = Phase::Close { since_s: t };
                    }
                } else {
                    self.settled_since = None;
                }
                // Too far off to the side: the jaws would land on the object. Back up over it.
                if horizontal > 2.0 * self.tolerance_m {
                    self.phase = Phase::Approach;
                    self.settled_since = None;
                }
            }
            Phase::Close { since_s } => {
                a[action::CLOSE] = 1.0;
                // Closed all the way on nothing: a miss. Open and come round again.
                if t - since_s > 2.0 && obs.proprio.gripper_opening < 0.02 {
                    self.phase = Phase::Approach;
                    self.settled_since = None;
                }
            }
        }
        a[..6].copy_from_slice(&steer(pose, self.velocity, goal, self.max_command));
        vec![a]
    }
}

/// PD steering to `goal` in the body frame, stiffer than the resets' `pose_pd` (no slow-down
/// near the goal) and damped by the fixes' velocity: the jaws must end within a couple of
/// centimetres of the object.
/// The jaws' centre in the pool frame for a body pose (roll, pitch, yaw as the fix gives them).
fn jaws_in_pool(pose: &PoseEstimate, jaws_body_m: [f64; 3]) -> [f64; 3] {
    let [r, p, y] = pose.rpy_rad;
    let v = nalgebra::Rotation3::from_euler_angles(r, p, y) * nalgebra::Vector3::from(jaws_body_m);
    std::array::from_fn(|i| pose.position_m[i] + v[i])
}

fn steer(pose: &PoseEstimate, velocity: [f64; 3], goal: [f64; 3], max_command: f64) -> [f64; 6] {
    const KP: [f64; 3] = [3.0, 3.0, 2.5];
    const KD: [f64; 3] = [2.0, 2.0, 1.5];
    let (c, s) = (pose.rpy_rad[2].cos(), pose.rpy_rad[2].sin());
    let pool: [f64; 3] = std::array::from_fn(|i| KP[i] * (goal[i] - pose.position_m[i]) - KD[i] * velocity[i]);
    let body = [c * pool[0] + s * pool[1], -s * pool[0] + c * pool[1], pool[2]];
    let mut m = [0.0; 6];
    for i in 0..3 {
        m[i] = body[i].clamp(-max_command, max_command);
    }
    m
}
