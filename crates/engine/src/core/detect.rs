//! Success detectors: decide from signals a real robot has (commands, gripper opening, the pose
//! estimate) or, for objects, from what the backend can tell about them (ground truth in the sim).

use super::policy::EpisodeContext;
use std::collections::VecDeque;

use std::sync::Arc;

use aquabot_robot::{action, Command, Frame, GroundTruth, PoseEstimate, Proprioception};
use aquabot_spec::task;
use aquabot_types::JawReader;

/// What detectors look at, every low-level tick.
pub struct DetectorInput<'a> {
    pub t_s: f64,
    pub proprio: &'a Proprioception,
    pub pose: &'a PoseEstimate,
    /// The command the policy sent last.
    pub command: &'a Command,
    pub truth: Option<&'a GroundTruth>,
    pub policy_done: bool,
    pub decision: Option<&'a str>,
    pub context: &'a EpisodeContext,
    /// The newest front-camera frame, for detectors that read the image (`needs_front`).
    pub front: Option<&'a Frame>,
}

/// What detectors may be built with besides their spec.
#[derive(Clone, Copy, Default)]
pub struct DetectorEnv<'a> {
    /// The backend can report object positions (the simulator).
    pub has_truth: bool,
    /// Reads the jaw opening from the front camera (gripper_stall with `opening: front_camera`).
    pub jaw_gauge: Option<&'a Arc<dyn JawReader>>,
}

pub trait Detector: Send {
    fn kind(&self) -> &'static str;
    /// Forgets everything (a stage starts).
    fn reset(&mut self);
    /// True once the detector has fired.
    fn update(&mut self, input: &DetectorInput) -> bool;
    /// Whether `update` reads object positions (so the engine fetches them only when needed).
    fn needs_truth(&self) -> bool {
        false
    }
    /// Whether `update` reads the front camera's image.
    fn needs_front(&self) -> bool {
        false
    }
}

/// Why a detector could not be built on this robot: a setup error, before anything moves.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DetectorError {
    #[error(
        "gripper_stall with `opening: front_camera` needs a jaw gauge (the rig's `jaw_gauge:`; on the simulator, its own)"
    )]
    NoJawGauge,
    #[error("{0} needs object positions, which this backend cannot report yet")]
    NeedsGroundTruth(&'static str),
}

/// Builds a detector tree from its spec.
pub fn build(spec: &task::Detector, env: &DetectorEnv) -> Result<Box<dyn Detector>, DetectorError> {
    let has_truth = env.has_truth;
    Ok(match spec {
        task::Detector::GripperStall { hold_s, closed_below, moving_above, opening } => {
            let mut d = GripperStall::new(*hold_s, *closed_below, *moving_above);
            if *opening == task::OpeningSource::FrontCamera {
                let gauge = env.jaw_gauge.ok_or(DetectorError::NoJawGauge)?;
                d.camera = Some(CameraOpening { gauge: gauge.clone(), readings: VecDeque::new(), last_s: f64::NAN });
            }
            Box::new(d)
        }
        task::Detector::ObjectInRegion { object, zone, hold_s, released } => {
            if !has_truth {
                return Err(DetectorError::NeedsGroundTruth("object_in_region"));
            }
            Box::new(ObjectInRegion {
                object: object.clone(),
                zone: zone.clone(),
                released: *released,
                hold: Hold::new(*hold_s),
            })
        }
        task::Detector::RobotInRegion { zone, margin_m, hold_s } => {
            Box::new(RobotInRegion { zone: zone.clone(), margin_m: *margin_m, hold: Hold::new(*hold_s) })
        }
        task::Detector::Classified {} => Box::new(Classified),
        task::Detector::PolicyDone {} => Box::new(PolicyDone),
        task::Detector::All { of } => Box::new(Combine { mode: Mode::All, parts: build_all(of, env)?, next: 0 }),
        task::Detector::Any { of } => Box::new(Combine { mode: Mode::Any, parts: build_all(of, env)?, next: 0 }),
        task::Detector::Sequence { of } => {
            Box::new(Combine { mode: Mode::Sequence, parts: build_all(of, env)?, next: 0 })
        }
    })
}

fn build_all(of: &[task::Detector], env: &DetectorEnv) -> Result<Vec<Box<dyn Detector>>, DetectorError> {
    of.iter().map(|d| build(d, env)).collect()
}

/// A condition that must hold continuously for `hold_s`.
#[derive(Clone, Debug)]
pub struct Hold {
    hold_s: f64,
    since: Option<f64>,
}

impl Hold {
    pub fn new(hold_s: f64) -> Self {
        Hold { hold_s, since: None }
    }
    pub fn update(&mut self, condition: bool, t_s: f64) -> bool {
        if !condition {
            self.since = None;
            return false;
        }
        let since = *self.since.get_or_insert(t_s);
        t_s - since >= self.hold_s - 1e-9
    }
    pub fn reset(&mut self) {
        self.since = None;
    }
}

/// The paper's grasp detector: close commanded AND not fully closed AND not moving, for hold_s.
/// The opening comes from proprioception, or from the front camera through a [`JawReader`].
pub struct GripperStall {
    hold: Hold,
    closed_below: f64,
    moving_above: f64,
    camera: Option<CameraOpening>,
}

/// The opening read from front frames: one reading per new frame, kept for [`STILL_WINDOW_S`].
struct CameraOpening {
    gauge: Arc<dyn JawReader>,
    /// (capture time, opening), oldest first.
    readings: VecDeque<(f64, f64)>,
    last_s: f64,
}

/// From the camera, "moving" is judged over this window: the change between the highest and
/// lowest reading in it, per second (a pixel of quantisation is no motion at 10 Hz this way).
pub const STILL_WINDOW_S: f64 = 0.6;

impl CameraOpening {
    /// (opening, |rate|) from the readings so far, once they span most of the window.
    fn update(&mut self, front: Option<&Frame>) -> Option<(f64, f64)> {
        if let Some(f) = front {
            if f.captured_s != self.last_s {
                self.last_s = f.captured_s;
                match self.gauge.opening(f) {
                    Some(o) => self.readings.push_back((f.captured_s, o)),
                    // Jaws not found: what was read before says nothing about now.
                    None => self.readings.clear(),
                }
                while self.readings.front().is_some_and(|(t, _)| f.captured_s - t > STILL_WINDOW_S + 1e-9) {
                    self.readings.pop_front();
                }
            }
        }
        let (&(t0, _), &(t1, latest)) = (self.readings.front()?, self.readings.back()?);
        if t1 - t0 < 0.8 * STILL_WINDOW_S {
            return None;
        }
        let (lo, hi) =
            self.readings.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r.1), b.max(r.1)));
        Some((latest, (hi - lo) / STILL_WINDOW_S))
    }
}

impl GripperStall {
    pub fn new(hold_s: f64, closed_below: f64, moving_above: f64) -> Self {
        GripperStall { hold: Hold::new(hold_s), closed_below, moving_above, camera: None }
    }
}

impl Detector for GripperStall {
    fn kind(&self) -> &'static str {
        "gripper_stall"
    }
    fn reset(&mut self) {
        self.hold.reset();
        if let Some(c) = &mut self.camera {
            c.readings.clear();
            c.last_s = f64::NAN;
        }
    }
    fn needs_front(&self) -> bool {
        self.camera.is_some()
    }
    fn update(&mut self, i: &DetectorInput) -> bool {
        let closing =
            i.command.action[action::CLOSE] > 0.5 && i.command.action[action::CLOSE] > i.command.action[action::OPEN];
        let (opening, rate) = match &mut self.camera {
            None => (i.proprio.gripper_opening, i.proprio.gripper_rate.abs()),
            Some(c) => match c.update(i.front) {
                Some(r) => r,
                None => return self.hold.update(false, i.t_s),
            },
        };
        let not_closed = opening > self.closed_below;
        let still = rate < self.moving_above;
        self.hold.update(closing && not_closed && still, i.t_s)
    }
}

pub struct ObjectInRegion {
    object: Option<String>,
    zone: String,
    released: bool,
    hold: Hold,
}

impl Detector for ObjectInRegion {
    fn kind(&self) -> &'static str {
        "object_in_region"
    }
    fn needs_truth(&self) -> bool {
        true
    }
    fn reset(&mut self) {
        self.hold.reset();
    }
    fn update(&mut self, i: &DetectorInput) -> bool {
        let (Some(truth), Some(zone)) = (i.truth, i.context.zone(&self.zone)) else {
            return self.hold.update(false, i.t_s);
        };
        let inside = truth.objects.iter().any(|o| {
            let named = self.object.as_deref().is_none_or(|n| n == o.name);
            let held = truth.held.as_deref() == Some(o.name.as_str());
            let p = o.position_m;
            let r = &zone.region;
            let in_xy = p[0] >= r.min[0] && p[0] <= r.max[0] && p[1] >= r.min[1] && p[1] <= r.max[1];
            named && in_xy && p[2] <= r.max[2] + 0.2 && (!self.released || !held)
        });
        self.hold.update(inside, i.t_s)
    }
}

pub struct RobotInRegion {
    zone: String,
    margin_m: f64,
    hold: Hold,
}

impl Detector for RobotInRegion {
    fn kind(&self) -> &'static str {
        "robot_in_region"
    }
    fn reset(&mut self) {
        self.hold.reset();
    }
    fn update(&mut self, i: &DetectorInput) -> bool {
        let Some(zone) = i.context.zone(&self.zone) else { return self.hold.update(false, i.t_s) };
        let p = i.pose.position_m;
        let r = &zone.region;
        let m = self.margin_m;
        let inside = p[0] >= r.min[0] - m && p[0] <= r.max[0] + m && p[1] >= r.min[1] - m && p[1] <= r.max[1] + m;
        self.hold.update(inside && i.pose.quality != aquabot_robot::FixQuality::None, i.t_s)
    }
}

pub struct Classified;
impl Detector for Classified {
    fn kind(&self) -> &'static str {
        "classified"
    }
    fn reset(&mut self) {}
    fn update(&mut self, i: &DetectorInput) -> bool {
        i.decision.is_some()
    }
}

pub struct PolicyDone;
impl Detector for PolicyDone {
    fn kind(&self) -> &'static str {
        "policy_done"
    }
    fn reset(&mut self) {}
    fn update(&mut self, i: &DetectorInput) -> bool {
        i.policy_done
    }
}

enum Mode {
    All,
    Any,
    Sequence,
}

/// all / any / sequence over child detectors.
pub struct Combine {
    mode: Mode,
    parts: Vec<Box<dyn Detector>>,
    next: usize,
}

impl Detector for Combine {
    fn kind(&self) -> &'static str {
        match self.mode {
            Mode::All => "all",
            Mode::Any => "any",
            Mode::Sequence => "sequence",
        }
    }
    fn needs_truth(&self) -> bool {
        self.parts.iter().any(|p| p.needs_truth())
    }
    fn needs_front(&self) -> bool {
        self.parts.iter().any(|p| p.needs_front())
    }
    fn reset(&mut self) {
        self.next = 0;
        for p in &mut self.parts {
            p.reset();
        }
    }
    fn update(&mut self, i: &DetectorInput) -> bool {
        match self.mode {
            // Every part sees every tick (a fold, not `all`/`any`, which would stop early).
            #[allow(clippy::unnecessary_fold)]
            Mode::All => self.parts.iter_mut().fold(true, |acc, p| p.update(i) && acc),
            #[allow(clippy::unnecessary_fold)]
            Mode::Any => self.parts.iter_mut().fold(false, |acc, p| p.update(i) || acc),
            Mode::Sequence => {
                while self.next < self.parts.len() && self.parts[self.next].update(i) {
                    self.next += 1;
                }
                self.next >= self.parts.len()
            }
        }
    }
}
