//! Steering on the pose estimate: the pure controller behind the `navigate` policy and the
//! `navigate_to` reset step, tested alone and wrapped by each.

use aquabot_robot::{FixQuality, PoseEstimate};
use aquabot_types::wrap_angle as wrap;

/// A PD controller on the pose estimate toward `goal` (pool frame), returning the normalised
/// motion command in the body frame. Used by `navigate` and the `navigate_to` reset step.
/// With no fix it returns zero thrust rather than flying blind.
pub fn pose_pd(pose: &PoseEstimate, goal: [f64; 3], yaw_goal: Option<f64>, tolerance_m: f64, max_cmd: f64) -> [f64; 6] {
    let mut m = [0.0; 6];
    if pose.quality == FixQuality::None {
        return m;
    }
    let yaw = pose.rpy_rad[2];
    let (dx, dy, dz) = (goal[0] - pose.position_m[0], goal[1] - pose.position_m[1], goal[2] - pose.position_m[2]);
    let (c, s) = (yaw.cos(), yaw.sin());
    let (fx, fy) = (c * dx + s * dy, -s * dx + c * dy);
    let dist = (dx * dx + dy * dy).sqrt();
    let k = 1.6;
    let slow = if dist < tolerance_m { 0.5 } else { 1.0 };
    m[0] = (k * fx * slow).clamp(-max_cmd, max_cmd);
    m[1] = (k * fy * slow).clamp(-max_cmd, max_cmd);
    m[2] = (2.0 * dz).clamp(-max_cmd, max_cmd);
    let yaw_err = match yaw_goal {
        Some(g) => wrap(g - yaw),
        None => 0.0,
    };
    m[5] = (1.2 * yaw_err).clamp(-max_cmd, max_cmd);
    m
}
