//! The jaw gauge a task needs: the rig's file, else one fitted to the robots' own frames.

use crate::EngineError;

/// Whether a detector tree reads the jaw opening from the front camera.
fn reads_front_camera(d: &aquabot_spec::task::Detector) -> bool {
    use aquabot_spec::task::{Detector, OpeningSource};
    match d {
        Detector::GripperStall { opening, .. } => *opening == OpeningSource::FrontCamera,
        Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => of.iter().any(reads_front_camera),
        _ => false,
    }
}

/// The jaw gauge a task needs (a gripper_stall with `opening: front_camera`), if it needs one:
/// the rig's `jaw_gauge` file, else one fitted to the robots' own calibration frames (the
/// simulator makes them at its onboard resolution).
pub fn jaw_gauge(
    task: &aquabot_spec::TaskSpec,
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    robots: &dyn aquabot_robot::RobotFactory,
) -> Result<Option<aquabot_perception::gripper::JawGauge>, EngineError> {
    use aquabot_perception::gripper::JawGauge;
    if !task.stages.iter().any(|s| reads_front_camera(&s.success)) {
        return Ok(None);
    }
    match (rig, rig.and_then(|r| r.spec.jaw_gauge.as_ref().map(|f| r.resolve(f)))) {
        (_, Some(path)) => Ok(Some(JawGauge::load(&path)?)),
        (rig, None) => match robots.jaw_calibration_frames(&task.scene)? {
            Some(frames) => Ok(Some(JawGauge::from_frames(&frames)?)),
            None => Err(EngineError::NoJawGauge {
                place: rig.map_or_else(|| "the robot".to_string(), |r| r.path.display().to_string()),
                task: task.name.clone(),
            }),
        },
    }
}
