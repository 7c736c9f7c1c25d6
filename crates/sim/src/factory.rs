//! The simulator as a robot factory: simulated robots of one configuration. The rig-reading
//! factory of every backend is `aquabot_backends::for_rig`, which hands this one perception's
//! pool-camera localiser; [`plain`] is the same simulator for a process without OpenCV.

use aquabot_robot::{Robot, RobotFactory, RobotRequest};
use aquabot_spec::rig::{LocalisationMode, RigBackend, RigSpec};
use aquabot_spec::task::Scene;
use aquabot_spec::Loaded;
use aquabot_types::{Frame, RobotError};

use crate::robot::{SimConfig, SimRobot};

/// Simulated robots of one configuration.
pub struct SimRobots {
    config: SimConfig,
}

impl SimRobots {
    /// Robots of `config` (with `Localisation::Cameras`, its `localiser` is required).
    pub fn new(config: SimConfig) -> Self {
        SimRobots { config }
    }
}

impl RobotFactory for SimRobots {
    fn backend(&self) -> aquabot_types::Backend {
        aquabot_types::Backend::Sim
    }
    fn time_base(&self) -> aquabot_types::TimeBase {
        aquabot_types::TimeBase::Stepped
    }
    fn localisation(&self) -> LocalisationMode {
        self.config.localisation
    }
    fn onboard_resolution(&self) -> usize {
        self.config.onboard_resolution
    }
    fn build(&self) -> Result<Box<dyn Robot>, RobotError> {
        Ok(Box::new(SimRobot::new(self.config.clone())))
    }
    fn jaw_calibration_frames(&self, scene: &Scene) -> Result<Option<Vec<(Frame, f64)>>, RobotError> {
        SimRobot::jaw_calibration_frames(scene, self.config.onboard_resolution).map(Some)
    }
}

/// The simulator a rig (`None`: the embedded default) and a request name, where it needs no
/// pool-camera images: `backend: sim`, emulated localisation, no calibration files to read.
/// `None` otherwise (`for_rig` builds those, with perception). Gives the same robots `for_rig`
/// gives for such a rig.
pub fn plain(rig: Option<&Loaded<RigSpec>>, request: &RobotRequest) -> Option<SimRobots> {
    let mut config = SimConfig::default();
    if let Some(rig) = rig {
        let calibrated = rig.spec.pool_cameras.iter().any(|c| c.calibration.is_some());
        if rig.spec.backend != RigBackend::Sim || calibrated {
            return None;
        }
        config.localisation = rig.spec.localisation;
    }
    if let Some(l) = request.localisation {
        config.localisation = l;
    }
    if config.localisation != LocalisationMode::Emulated {
        return None;
    }
    if let Some(r) = request.onboard_resolution {
        config.onboard_resolution = r;
    }
    Some(SimRobots::new(config))
}
