//! Demonstrations: recording the scripted expert (or a person at the gamepad, see `teleop`)
//! through the engine, DAgger episodes in which a trained policy drives and the expert labels,
//! and replaying a recorded episode through the simulator to compare trajectories. Frames are
//! kept at 10 Hz and actions at 30 Hz, as in the paper.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use crate::core::clock::SimClock;
use crate::core::policy::{ActionChunk, Needs, Observation, Policy};
use crate::episode::{run_episode_with, EpisodePlan, EpisodeRecorder, EpisodeResult, PolicyFactory};
use crate::workflows::focus::{Deal, FailureFocus};
use crate::EngineError;
use aquabot_robot::{CameraId, Command, Frame, PoseEstimate, Proprioception};
use aquabot_robot::{Robot, RobotFactory};
use aquabot_spec::task::ObjectKind;
use aquabot_spec::{Loaded, TaskSpec};
use aquabot_store::demos::{DemoFrame, DemoStep, DemoStore, NewDemo};
use aquabot_store::TelemetryRow;
use aquabot_types::rng::trial_seed;

pub const ACTION_HZ: f64 = 30.0;
pub const FRAME_HZ: f64 = 10.0;
pub const DEMO_CAMERAS: [CameraId; 2] = [CameraId::Top, CameraId::Front];

/// The demonstrator's newest action, shared by a labelling policy and the recorder.
pub type SharedLabel = Arc<Mutex<Option<[f64; 8]>>>;

/// Collects steps at 30 Hz and each new frame of the recorded cameras.
#[derive(Default)]
pub struct DemoRecorder {
    pub steps: Vec<DemoStep>,
    pub frames: Vec<DemoFrame>,
    next_step_s: f64,
    last_captured: Vec<(CameraId, f64)>,
    pub encode_errors: usize,
    /// Where the label comes from when the executed action is not the demonstrator's (DAgger).
    pub label: Option<SharedLabel>,
}

impl DemoRecorder {
    /// The recorded episode as a dataset stores it (one transaction), from `source`.
    pub fn into_demo(self, task: &Loaded<TaskSpec>, seed: u64, source: String, r: &EpisodeResult) -> NewDemo {
        NewDemo {
            task_name: task.spec.name.clone(),
            task_sha256: task.sha256.clone(),
            seed,
            source,
            success: r.success(),
            completion_time_s: r.completion_time_s,
            frame_hz: FRAME_HZ,
            action_hz: ACTION_HZ,
            frames: self.frames,
            steps: self.steps,
        }
    }
}

impl EpisodeRecorder for DemoRecorder {
    fn tick(&mut self, stage: usize, t_s: f64, cmd: &Command, p: &Proprioception, pose: &PoseEstimate) {
        if t_s + 1e-9 < self.next_step_s {
            return;
        }
        self.next_step_s += 1.0 / ACTION_HZ;
        self.steps.push(DemoStep {
            t_s,
            stage,
            action: cmd.action,
            label: self.label.as_ref().and_then(|l| *l.lock().unwrap_or_else(|e| e.into_inner())),
            gripper_opening: p.gripper_opening,
            gripper_rate: p.gripper_rate,
            rpy_rad: p.rpy_rad,
            depth_m: p.depth_m,
            position_m: pose.position_m,
        });
    }
    fn frames(&mut self, _stage: usize, t_s: f64, frames: &[Frame]) {
        for f in frames {
            let seen = self.last_captured.iter().find(|(c, _)| *c == f.camera).map(|x| x.1);
            if seen == Some(f.captured_s) {
                continue;
            }
            self.last_captured.retain(|(c, _)| *c != f.camera);
            self.last_captured.push((f.camera, f.captured_s));
            match crate::native::vision("recording frames")
                .and_then(|n| n.encode_jpeg(f, aquabot_types::FRAME_JPEG_QUALITY))
            {
                Ok(jpeg) => self.frames.push(DemoFrame {
                    camera: f.camera.name().to_string(),
                    t_s,
                    captured_s: f.captured_s,
                    width: f.width,
                    height: f.height,
                    jpeg,
                }),
                Err(_) => self.encode_errors += 1,
            }
        }
    }
}

/// What `collect` did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CollectReport {
    pub saved: usize,
    pub failed: usize,
    /// Episodes whose seed the dataset already held (from an earlier, perhaps interrupted, run).
    pub already_stored: usize,
    pub frames: usize,
    pub steps: usize,
    /// With `focus_failures`: per object, (name, failed, episodes), stored ones included.
    pub focus: Vec<(String, u32, u32)>,
}

/// DAgger (Ross, Gordon and Bagnell 2011): the policy being trained drives, and the scripted
/// expert, shown the same observation, says what it would have done. Recording those labels on
/// the states the policy itself reaches teaches it to recover from its own mistakes, which
/// demonstrations alone never show.
pub struct Dagger {
    driver: Box<dyn Policy>,
    expert: Box<dyn Policy>,
    label: SharedLabel,
}

impl Dagger {
    pub fn new(driver: Box<dyn Policy>, expert: Box<dyn Policy>, label: SharedLabel) -> Self {
        Dagger { driver, expert, label }
    }
}

impl Policy for Dagger {
    fn kind(&self) -> &'static str {
        "dagger"
    }
    fn needs(&self) -> Needs {
        Needs { cameras: self.driver.needs().cameras, privileged: true }
    }
    fn control_hz(&self) -> f64 {
        self.driver.control_hz()
    }
    fn start(&mut self, seed: u64) {
        self.driver.start(seed);
        self.expert.start(seed);
        *self.label.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let label = self.expert.act(obs).first().copied();
        *self.label.lock().unwrap_or_else(|e| e.into_inner()) = label;
        self.driver.act(obs)
    }
}

/// A stage's own policy in a DAgger episode (sorting's classify, transport, place): it acts as
/// it is, and its steps carry no expert label.
struct Unlabelled {
    inner: Box<dyn Policy>,
    label: SharedLabel,
}

impl Policy for Unlabelled {
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }
    fn needs(&self) -> Needs {
        self.inner.needs()
    }
    fn control_hz(&self) -> f64 {
        self.inner.control_hz()
    }
    fn start(&mut self, seed: u64) {
        *self.label.lock().unwrap_or_else(|e| e.into_inner()) = None;
        self.inner.start(seed);
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        self.inner.act(obs)
    }
    fn done(&self) -> bool {
        self.inner.done()
    }
    fn decision(&self) -> Option<String> {
        self.inner.decision()
    }
}

/// Who acts while demonstrations are collected.
#[derive(Clone, Copy, Debug)]
pub enum Demonstrator<'a> {
    /// The task's scripted expert; only successful episodes are kept.
    Expert,
    /// DAgger: this BC checkpoint drives, the expert labels; every episode is kept, failures
    /// included, as those hold the states the policy needs to learn to leave. A stage timeout
    /// shorter than the task's keeps a stuck policy from filling the dataset with one state.
    /// With `speed_gains: (low, high)`, each episode runs at its own speed vector, every gain of
    /// the task's speed dimensions drawn uniformly from [low, high] (seeded by the episode's
    /// seed), while the expert's labels stay in the base-speed action space: the policy learns
    /// to act in the states it reaches when a self-learning campaign speeds it up. With
    /// `focus_failures`, each episode's object is drawn toward those the policy has failed on in
    /// this collection so far ([`FailureFocus`]; the scene must draw one object per episode).
    Dagger { checkpoint: &'a Path, stage_timeout_s: Option<f64>, speed_gains: Option<(f64, f64)>, focus_failures: bool },
}

/// How an episode's `source` records the speed gains its DAgger collection drew from.
const GAINS: &str = " gains=";

/// The speed vector of a DAgger episode driven at random gains: each of the task's speed
/// dimensions uniform in [low, high], from a stream of the episode's seed.
pub fn episode_gains(spec: &TaskSpec, seed: u64, (low, high): (f64, f64)) -> Vec<(aquabot_spec::Axis, f64)> {
    let mut rng = aquabot_types::rng::Rng::derive(seed, 0x0067_6169_6e73);
    spec.speed.dimensions.iter().map(|a| (*a, rng.range(low, high))).collect()
}

/// The range of speed gains a DAgger episode's collection drew from (`demos collect
/// --speed-gains`), read from its `source`.
pub fn source_gains(source: &str) -> Option<(f64, f64)> {
    let (_, rest) = source.split_once(GAINS)?;
    let (lo, hi) = rest.split(' ').next()?.split_once(':')?;
    Some((lo.parse().ok()?, hi.parse().ok()?))
}

/// How an episode's `source` records the world its task's `training.randomise` drew.
const WORLD: &str = " world=";

/// Domain randomisation (`training.randomise`): the task with each listed number of its world
/// drawn uniformly for this episode, from a stream of its seed, and what was drawn (for the
/// episode's `source`); None when the task randomises nothing.
pub fn randomised(spec: &TaskSpec, seed: u64) -> Option<(TaskSpec, String)> {
    if spec.training.randomise.is_empty() {
        return None;
    }
    let mut rng = aquabot_types::rng::Rng::derive(seed, 0x0077_6f72_6c64);
    let mut task = spec.clone();
    let mut drawn = Vec::new();
    for (d, [low, high]) in &spec.training.randomise {
        let v = rng.range(*low, *high);
        d.apply(&mut task, v, None);
        drawn.push(format!("{d}:{v:.4}"));
    }
    Some((task, format!("{WORLD}{}", drawn.join(","))))
}

/// How an episode's `source` records the object kinds its collection was restricted to.
const KINDS: &str = " kinds=";

/// The object kinds an episode's scene was restricted to (`demos collect --kind`), read from its
/// `source`; empty when it held all of the task's objects.
pub fn source_kinds(source: &str) -> Vec<ObjectKind> {
    source
        .split_once(KINDS)
        .map(|(_, rest)| rest.split(' ').next().unwrap_or("").split(',').filter_map(ObjectKind::from_name).collect())
        .unwrap_or_default()
}

/// How an episode's `source` records the one object its collection dealt (a one-of scene) or
/// drew (failure-focused) for it.
const OBJECT: &str = " object=";

/// The one object a collection dealt or drew for an episode (a one-of scene; `--focus-failures`),
/// read from its `source`.
pub fn source_object(source: &str) -> Option<&str> {
    source.split_once(OBJECT).and_then(|(_, rest)| rest.split(' ').next()).filter(|n| !n.is_empty())
}

/// Keeps only the scene's object named `name`.
fn restrict_object(spec: &mut TaskSpec, name: &str) -> Result<(), EngineError> {
    spec.scene.objects.retain(|o| o.name == name);
    if spec.scene.objects.is_empty() {
        return Err(EngineError::NoObjectNamed { task: spec.name.clone(), name: name.to_string() });
    }
    Ok(())
}

/// The task with the scene an episode's `source` says it was recorded in: only the objects of
/// its `--kind`s, or only the one object its collection dealt or drew for it.
pub fn recorded_scene(task: &TaskSpec, source: &str) -> Result<TaskSpec, EngineError> {
    let mut spec = task.clone();
    restrict_kinds(&mut spec, &source_kinds(source))?;
    if let Some(name) = source_object(source) {
        restrict_object(&mut spec, name)?;
    }
    Ok(spec)
}

/// Keeps only the scene's objects of `kinds` (all of them when `kinds` is empty).
pub fn restrict_kinds(spec: &mut TaskSpec, kinds: &[ObjectKind]) -> Result<(), EngineError> {
    if kinds.is_empty() {
        return Ok(());
    }
    spec.scene.objects.retain(|o| kinds.contains(&o.kind));
    if spec.scene.objects.is_empty() {
        let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
        return Err(EngineError::NoObjectOfKind { task: spec.name.clone(), kinds: names.join(" or ") });
    }
    Ok(())
}

/// The task as demonstrations record it: only the objects of `kinds` (if any), the policy the
/// task's `training.demonstrator` names, with its hand noise.
fn recording_task(task: &TaskSpec, kinds: &[ObjectKind]) -> Result<TaskSpec, EngineError> {
    let mut spec = task.clone();
    restrict_kinds(&mut spec, kinds)?;
    if let Some(d) = &spec.training.demonstrator {
        spec.policy = d.clone();
    }
    if let (Some(n), aquabot_spec::task::Policy::ScriptedExpert { action_noise, .. }) =
        (spec.training.demo_action_noise, &mut spec.policy)
    {
        *action_noise = n;
    }
    Ok(spec)
}

/// DAgger's driver: the checkpoint as a `bc` policy on both cameras, with the stages cut at
/// `stage_timeout_s`. Fails before the first episode when it or a stage's policy does not load.
fn dagger_driver(
    spec: &mut TaskSpec,
    task_dir: &Path,
    checkpoint: &Path,
    stage_timeout_s: Option<f64>,
) -> Result<aquabot_spec::task::Policy, EngineError> {
    if let Some(t) = stage_timeout_s {
        for stage in &mut spec.stages {
            stage.timeout_s = stage.timeout_s.min(t);
        }
    }
    let driver_spec = aquabot_spec::task::Policy::Bc {
        checkpoint: checkpoint.to_path_buf(),
        cameras: vec![aquabot_spec::task::CameraName::Top, aquabot_spec::task::CameraName::Front],
        obs_horizon: 2,
        action_horizon: 1,
        control_hz: 10.0,
        diffusion_steps: None,
        temporal_ensemble: None,
    };
    crate::policies::build(&driver_spec, Path::new("."), &spec.scene)?;
    for p in std::iter::once(&spec.policy).chain(spec.stages.iter().filter_map(|s| s.policy.as_ref())) {
        crate::policies::build(p, task_dir, &spec.scene)?;
    }
    Ok(driver_spec)
}

/// Runs `episodes` episodes (at base speed, unless DAgger draws gains) and saves them, each in one transaction: the
/// successful ones of the task's own policy (the scripted expert), or every DAgger episode.
/// Episode k has the seed `trial_seed(seed, k)`; an episode whose seed the dataset already holds
/// for this task is skipped, so rerunning an interrupted collection completes it without
/// duplicates. With `kinds` non-empty, scenes hold only the task's objects of those kinds (more
/// episodes of what a policy fails on); the episode's `source` says so. A scene that holds one of
/// several objects per episode gets them dealt in turn ([`Deal`]), unless the failures focus
/// the draw; the episode's `source` names its object.
#[allow(clippy::too_many_arguments)]
pub async fn collect(
    task: &Loaded<TaskSpec>,
    robot: &mut dyn Robot,
    store: &DemoStore,
    episodes: u32,
    seed: u64,
    demonstrator: Demonstrator<'_>,
    kinds: &[ObjectKind],
    mut progress: impl FnMut(u32, bool),
) -> Result<CollectReport, EngineError> {
    // Frames are stored as JPEG: without the native side, fail before the first episode.
    crate::native::vision("recording demonstrations")?;
    let mut report = CollectReport::default();
    let mut clock = SimClock::new();
    let stop = AtomicBool::new(false);
    let mut spec = recording_task(&task.spec, kinds)?;
    let only = if kinds.is_empty() {
        String::new()
    } else {
        format!("{KINDS}{}", kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(","))
    };
    let stored = stored_outcomes(store, &task.spec.name).await?;
    let mut focus = match demonstrator {
        Demonstrator::Dagger { focus_failures: true, .. } => Some(FailureFocus::new(&spec)?),
        _ => None,
    };
    let deal = if focus.is_some() { None } else { Deal::new(&spec, seed) };
    let label: SharedLabel = Arc::new(Mutex::new(None));
    let dagger_factory = match demonstrator {
        Demonstrator::Expert => None,
        Demonstrator::Dagger { checkpoint, stage_timeout_s, .. } => {
            Some((dagger_driver(&mut spec, task.dir(), checkpoint, stage_timeout_s)?, label.clone()))
        }
    };
    let spec_ref = &spec;
    let dir = task.dir();
    let factory = dagger_factory.as_ref().map(|(driver_spec, label)| {
        move |stage: usize| -> Box<dyn Policy> {
            // The checkpoint path is the caller's (relative to the working directory), the
            // expert's components are the task file's.
            let build = |p, d: &Path| crate::policies::build(p, d, &spec_ref.scene).expect("built once already");
            match &spec_ref.stages[stage].policy {
                // A stage with its own policy is not the cloned policy's.
                Some(own) => Box::new(Unlabelled { inner: build(own, dir), label: label.clone() }),
                None => Box::new(Dagger::new(
                    build(driver_spec, Path::new(".")),
                    build(&spec_ref.policy, dir),
                    label.clone(),
                )),
            }
        }
    });
    for k in 0..episodes {
        let episode_seed = trial_seed(seed, k as i64);
        if let Some((source, success)) = stored.get(&episode_seed) {
            // A resumed focused collection counts the outcomes it stored, so it draws on as
            // the first run did.
            if let (Some(f), Some(object)) = (focus.as_mut(), source_object(source)) {
                f.record(object, *success);
            }
            report.already_stored += 1;
            progress(k, true);
            continue;
        }
        let params = match demonstrator {
            Demonstrator::Dagger { speed_gains: Some(range), .. } => episode_gains(&spec, episode_seed, range),
            _ => Vec::new(),
        };
        let object = episode_object(focus.as_ref(), deal.as_ref(), k, episode_seed);
        let episode_spec = episode_scene(&spec, object.as_deref())?;
        let world = randomised(&episode_spec, episode_seed);
        let plan = EpisodePlan {
            task: world.as_ref().map_or(&*episode_spec, |w| &w.0),
            task_dir: task.dir(),
            policy_override: None,
            gains: spec.speed.gains(&params),
            seed: episode_seed,
            telemetry_hz: 1.0,
            record_cameras: DEMO_CAMERAS.to_vec(),
            jaw_gauge: None,
            operator: None,
        };
        let mut rec = DemoRecorder { label: factory.is_some().then(|| label.clone()), ..Default::default() };
        let mut telemetry: Vec<TelemetryRow> = Vec::new();
        let f = factory.as_ref().map(|f| f as PolicyFactory<'_>);
        let r = run_episode_with(robot, &mut clock, &plan, &mut telemetry, &stop, Some(&mut rec), f).await?;
        progress(k, r.success());
        if let (Some(f), Some(name)) = (focus.as_mut(), &object) {
            f.record(name, r.success());
        }
        if !r.success() {
            report.failed += 1;
            if factory.is_none() {
                continue;
            }
        }
        report.frames += rec.frames.len();
        report.steps += rec.steps.len();
        let drawn = world.map_or(String::new(), |w| w.1);
        let object = object.as_ref().map_or(String::new(), |o| format!("{OBJECT}{o}"));
        let source = match demonstrator {
            Demonstrator::Expert => format!("{}{only}{object}{drawn}", spec.policy.kind()),
            Demonstrator::Dagger { checkpoint, speed_gains, .. } => {
                let gains = speed_gains.map_or(String::new(), |(lo, hi)| format!("{GAINS}{lo}:{hi}"));
                format!("dagger:{}{gains}{only}{object}{drawn}", checkpoint.display())
            }
        };
        store.save(&rec.into_demo(task, episode_seed, source, &r)).await?;
        report.saved += 1;
    }
    if let Some(f) = &focus {
        report.focus = f.tally().into_iter().map(|(n, failed, all)| (n.to_string(), failed, all)).collect();
    }
    Ok(report)
}

/// The seed, `source` and outcome of each episode of task `name` a dataset holds.
async fn stored_outcomes(
    store: &DemoStore,
    name: &str,
) -> Result<std::collections::HashMap<u64, (String, bool)>, EngineError> {
    let episodes = store.episodes().await?.into_iter();
    Ok(episodes.filter(|e| e.task_name == name).map(|e| (e.seed, (e.source, e.success))).collect())
}

/// The one object episode `k` (of seed `seed`) holds: drawn toward the failures, else dealt (a
/// one-of scene), else none (the scene as it is).
fn episode_object(focus: Option<&FailureFocus>, deal: Option<&Deal>, k: u32, seed: u64) -> Option<String> {
    match (focus, deal) {
        (Some(f), _) => Some(f.pick(seed).to_string()),
        (None, Some(d)) => Some(d.object(k).to_string()),
        (None, None) => None,
    }
}

/// The task as an episode runs it: as it is, or with only the one `object` dealt or drawn for it.
fn episode_scene<'s>(spec: &'s TaskSpec, object: Option<&str>) -> Result<std::borrow::Cow<'s, TaskSpec>, EngineError> {
    let mut episode = std::borrow::Cow::Borrowed(spec);
    if let Some(name) = object {
        restrict_object(episode.to_mut(), name)?;
    }
    Ok(episode)
}

/// Plays recorded actions back by time (each held until the next).
struct Replay {
    steps: Vec<DemoStep>,
    stage: usize,
}

impl Policy for Replay {
    fn kind(&self) -> &'static str {
        "replay"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn control_hz(&self) -> f64 {
        100.0
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let a = self
            .steps
            .iter()
            .rfind(|s| s.stage == self.stage && s.t_s <= obs.t_s + 1e-9)
            .map(|s| s.action)
            .unwrap_or([0.0; 8]);
        vec![a]
    }
}

/// Replays a recorded episode through the simulator from its seed, in the scene, world and at
/// the speed gains its `source` says it was recorded with; returns the largest distance between
/// the recorded and the replayed pose estimates, and whether the replay succeeded too.
pub async fn replay(
    task: &Loaded<TaskSpec>,
    robots: &dyn RobotFactory,
    seed: u64,
    source: &str,
    steps: &[DemoStep],
) -> Result<(f64, bool, Vec<DemoStep>), EngineError> {
    let mut robot = robots.build()?;
    let mut clock = SimClock::new();
    let stop = AtomicBool::new(false);
    let mut spec = recorded_scene(&task.spec, source)?;
    // The world its collection drew for this seed.
    if let Some((world, _)) = randomised(&spec, seed) {
        spec = world;
    }
    let plan = EpisodePlan {
        task: &spec,
        task_dir: task.dir(),
        policy_override: None,
        gains: spec.speed.gains(&source_gains(source).map_or(Vec::new(), |r| episode_gains(&spec, seed, r))),
        seed,
        telemetry_hz: 1.0,
        record_cameras: Vec::new(),
        jaw_gauge: None,
        operator: None,
    };
    let recorded = steps.to_vec();
    let factory = move |stage: usize| -> Box<dyn Policy> { Box::new(Replay { steps: recorded.clone(), stage }) };
    let mut rec = DemoRecorder::default();
    let mut telemetry: Vec<TelemetryRow> = Vec::new();
    let r = run_episode_with(robot.as_mut(), &mut clock, &plan, &mut telemetry, &stop, Some(&mut rec), Some(&factory))
        .await?;
    let n = steps.len().min(rec.steps.len());
    let dev = (0..n)
        .map(|i| {
            let (a, b) = (steps[i].position_m, rec.steps[i].position_m);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    Ok((dev, r.success(), rec.steps))
}
