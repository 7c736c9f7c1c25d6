//! The jaw gauge a task needs: the rig's file, else one fitted to the robots' own frames.

use crate::EngineError;

fn native() -> Result<&'static dyn crate::native::Vision, EngineError> {
    crate::native::vision("the front-camera jaw gauge").map_err(EngineError::JawGauge)
}

/// The jaw gauge a task needs (a gripper_stall with `opening: front_camera`), if it needs one:
/// the rig's `jaw_gauge` file, else one fitted to the robots' own calibration frames (the
/// simulator makes them at its onboard resolution).
pub fn jaw_gauge(
    task: &aquabot_spec::TaskSpec,
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    robots: &dyn aquabot_robot::RobotFactory,
) -> Result<Option<std::sync::Arc<dyn aquabot_types::JawReader>>, EngineError> {
    if !task.stages.iter().any(|s| s.success.reads_front_camera()) {
        return Ok(None);
    }
    match (rig, rig.and_then(|r| r.spec.jaw_gauge.as_ref().map(|f| r.resolve(f)))) {
        (_, Some(path)) => Ok(Some(native()?.load_jaw_gauge(&path).map_err(EngineError::JawGauge)?)),
        (rig, None) => match robots.jaw_calibration_frames(&task.scene)? {
            Some(frames) => Ok(Some(native()?.fit_jaw_gauge(&frames).map_err(EngineError::JawGauge)?)),
            None => Err(EngineError::NoJawGauge {
                place: rig.map_or_else(|| "the robot".to_string(), |r| r.path.display().to_string()),
                task: task.name.clone(),
            }),
        },
    }
}
