//! The policy contract: what turns an observation into the 8-D action, at the policy's control
//! rate. The kinds that implement it are in `crate::policies`.
//!
//! A policy states what it needs ([`Needs`]): which cameras, and whether it may read ground
//! truth. Only scripted policies (the human-like expert) ask for ground truth, the way a human
//! operator looks at the scene; learned policies never get it.

use std::path::Path;

use aquabot_robot::{action, CameraId, Frame, GroundTruth, PoseEstimate, Proprioception};
use aquabot_spec::task::{self, Zone, BIN_FOR_CLASS};

/// What a policy needs from the robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Needs {
    pub cameras: Vec<CameraId>,
    pub privileged: bool,
}

/// Shared, per-episode knowledge: the scene's zones and what earlier stages decided.
#[derive(Clone, Debug, Default)]
pub struct EpisodeContext {
    pub pool_m: [f64; 3],
    pub zones: Vec<Zone>,
    /// The category the classify stage decided.
    pub classified: Option<String>,
    /// The pose fix where this episode's reset opened the jaws (its `release` step), if it did.
    pub released_at: Option<PoseEstimate>,
}

impl EpisodeContext {
    /// Resolves a zone reference (`bin_for_class` included) to the zone.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        if name == BIN_FOR_CLASS {
            let cat = self.classified.as_deref()?;
            self.zones.iter().find(|z| z.kind == task::ZoneKind::Bin && z.category.as_deref() == Some(cat))
        } else {
            self.zones.iter().find(|z| z.name == name)
        }
    }
}

/// What a policy sees at one control step.
pub struct Observation<'a> {
    pub t_s: f64,
    pub proprio: Proprioception,
    pub pose: PoseEstimate,
    /// The newest frame of each camera the policy asked for, in the order it asked.
    pub frames: &'a [Frame],
    /// Ground truth: `Some` only for policies whose [`Needs::privileged`] is true.
    pub privileged: Option<&'a GroundTruth>,
    pub context: &'a EpisodeContext,
    /// The motion the vehicle was last asked for: the previous action after the run's speed
    /// gains (surge, sway, heave, roll, pitch, yaw), as a pilot knows the stick they gave. In a
    /// DAgger episode it is the driver's, not the labelling expert's.
    pub last_motion: [f64; 6],
}

/// A policy's output for one control step: the next `action_horizon` actions, executed one per
/// control period before the policy is asked again.
pub type ActionChunk = Vec<[f64; action::DIM]>;

pub trait Policy: Send {
    fn kind(&self) -> &'static str;
    fn needs(&self) -> Needs;
    fn control_hz(&self) -> f64 {
        10.0
    }
    /// Called when a stage using the policy starts.
    fn start(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &Observation) -> ActionChunk;
    /// A policy with a fixed routine (release) says when it has finished.
    fn done(&self) -> bool {
        false
    }
    /// A classifier's decision, once made.
    fn decision(&self) -> Option<String> {
        None
    }
}

/// Where an episode's stage policies come from: the registry of kinds (`crate::policies`), or a
/// factory that replaces them (demo replay, DAgger).
pub trait PolicySource: Sync {
    /// The policy of stage `stage`, whose spec is `spec` (relative paths against `spec_dir`).
    fn policy(
        &self,
        stage: usize,
        spec: &task::Policy,
        spec_dir: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError>;
}

/// Why a policy could not be built: a setup error, reported before anything moves.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolicyError {
    #[error("policy kind `{kind}` needs the checkpoint `{path}`, which does not exist: {how}")]
    MissingCheckpoint { kind: &'static str, path: String, how: &'static str },
    #[error("{path}: {message}")]
    Checkpoint { path: String, message: String },
    /// A checkpoint that exists but does not load (its own message names it).
    #[error("{0}")]
    Load(String),
    /// A learned kind in a process that did not load libtorch (see `crate::native`).
    #[error("policy kind `{0}` needs libtorch, which this binary does not load (aquabot-full does)")]
    NotLoaded(&'static str),
}
