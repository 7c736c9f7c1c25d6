//! One episode: the reset routine (retried), then each stage's policy closed-loop at its control
//! rate over the 100 Hz low-level loop, with the trial's speed gains applied to the policy's
//! output, the stage's success detector, its timeout, and the task's safety limits every tick.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use super::clock::Clock;
use super::detect::{self, DetectorInput};
use super::operator::{Answer, Operator};
use super::policy::{EpisodeContext, Observation, PolicySource};
use super::reset::{self, StepStatus};
use super::telemetry::TelemetryOut;
use crate::EngineError;
use aquabot_robot::{action, CameraId, Command, Frame, GroundTruth, PoseEstimate, Proprioception, Robot, RobotError};
use aquabot_spec::task::{Policy as PolicySpec, ResetStep, Reward, TaskSpec, WhenEmpty};
use aquabot_store::{Event, EventKind, TelemetryRow};
use aquabot_types::rng::Rng;
use aquabot_types::TICK_S;

/// What to run.
#[derive(Clone)]
pub struct EpisodePlan<'a> {
    pub task: &'a TaskSpec,
    /// The folder the task's relative paths are resolved against.
    pub task_dir: &'a Path,
    /// Replaces the task's policy (an experiment's `policy:` or variant).
    pub policy_override: Option<&'a PolicySpec>,
    /// Speed gains per axis (surge, sway, heave, roll, pitch, yaw).
    pub gains: [f64; 6],
    pub seed: u64,
    pub telemetry_hz: f64,
    /// Cameras to stream besides those the policies need (recording demonstrations, benchmarks).
    pub record_cameras: Vec<CameraId>,
    /// Reads the jaw opening from the front camera, for gripper_stall with `opening:
    /// front_camera` (see [`crate::workflows::gauge::jaw_gauge`]).
    pub jaw_gauge: Option<&'a std::sync::Arc<dyn aquabot_types::JawReader>>,
    /// Whom a `regrasp` reset step asks for help when the jaws stay empty (none: nobody, and
    /// the reset attempt fails).
    pub operator: Option<std::sync::Arc<dyn Operator>>,
}

/// Receives what the policy saw and did during the stages: enough to train on and to replay.
pub trait EpisodeRecorder: Send {
    /// Every low-level tick: the command sent (before speed scaling), then what the robot reports.
    fn tick(&mut self, stage: usize, t_s: f64, cmd: &Command, proprio: &Proprioception, pose: &PoseEstimate);
    /// Every control step: the newest frames of the recorded cameras.
    fn frames(&mut self, stage: usize, t_s: f64, frames: &[Frame]);
    /// Whether [`EpisodeRecorder::truth`] is wanted (it costs a ground-truth query per tick).
    fn wants_truth(&self) -> bool {
        false
    }
    /// Every low-level tick after `tick`, where the robot is simulated: its ground truth.
    fn truth(&mut self, _t_s: f64, _truth: &GroundTruth) {}
}

/// Makes a recorder for each trial of a campaign (`aquabot run --rerun-dir`): the engine knows
/// no file format, the binary installs one.
pub trait TrialRecorders: Send + Sync {
    /// A recorder for trial `number` of `study`.
    fn start(&self, study: &str, number: i64) -> Result<Box<dyn TrialRecording>, RecorderError>;
}

/// One trial's recording: an [`EpisodeRecorder`] finished with the episode's result.
pub trait TrialRecording: EpisodeRecorder {
    fn finish(self: Box<Self>, result: &EpisodeResult) -> Result<(), RecorderError>;
}

/// What a recorder's own format failed with (the engine only reports it: a trial goes on).
pub type RecorderError = Box<dyn std::error::Error + Send + Sync>;

/// How an episode ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Success,
    /// A stage or the episode timed out.
    Failure,
    /// The robot faulted or a safety limit was exceeded.
    Fault,
    /// The reset routine failed on every attempt.
    ResetFailed,
    /// Stopped by the operator (Ctrl-C).
    Interrupted,
}

#[derive(Clone, Debug)]
pub struct EpisodeResult {
    pub outcome: Outcome,
    /// From the first stage's start to the last stage's success.
    pub completion_time_s: Option<f64>,
    pub failure_reason: Option<String>,
    pub events: Vec<Event>,
    /// Engine time of the whole episode, reset included.
    pub duration_s: f64,
    pub reset_attempts: u32,
    pub telemetry_dropped: u64,
}

impl EpisodeResult {
    pub fn success(&self) -> bool {
        self.outcome == Outcome::Success
    }
    /// The objective value: completion time, or the failure value.
    pub fn value(&self, reward: &Reward) -> f64 {
        let Reward::CompletionTime { failure_value, .. } = reward;
        match (self.outcome.clone(), self.completion_time_s) {
            (Outcome::Success, Some(t)) => t,
            _ => *failure_value,
        }
    }
}

struct Recorder {
    t0: f64,
    events: Vec<Event>,
}

impl Recorder {
    fn event(&mut self, now: f64, kind: EventKind, detail: serde_json::Value) {
        tracing::debug!(kind = kind.as_str(), %detail, t = now - self.t0, "episode event");
        self.events.push(Event::new(now - self.t0, kind, detail));
    }
}

/// The loop state shared by resets and stages.
struct Loop<'a, C: Clock> {
    robot: &'a mut dyn Robot,
    clock: &'a mut C,
    telemetry: &'a mut dyn TelemetryOut,
    stop: &'a AtomicBool,
    rec: Recorder,
    telemetry_every: u64,
    ticks: u64,
    thrust_cap: f64,
    max_depth_m: f64,
    geofence: aquabot_spec::Region,
    last_cmd: Command,
    /// The localisation fix's quality at the last tick; each change is an event.
    fix_quality: aquabot_robot::FixQuality,
    /// The fix where the reset last opened the jaws (its `release` step) this episode.
    released_at: Option<PoseEstimate>,
    /// When the episode started, and the clock's late ticks then.
    t_start: f64,
    missed_before: u64,
}

enum TickEnd {
    Fault(String),
    Interrupted,
}

impl<'a, C: Clock> Loop<'a, C> {
    fn new(
        robot: &'a mut dyn Robot,
        clock: &'a mut C,
        telemetry: &'a mut dyn TelemetryOut,
        stop: &'a AtomicBool,
        task: &TaskSpec,
        telemetry_hz: f64,
    ) -> Self {
        let pool = task.scene.pool.size_m;
        let geofence = task.safety.geofence.clone().unwrap_or(aquabot_spec::Region {
            min: [-0.5 * pool[0] + 0.1, -0.5 * pool[1] + 0.1, 0.0],
            max: [0.5 * pool[0] - 0.1, 0.5 * pool[1] - 0.1, pool[2]],
        });
        let (t_start, missed_before) = (clock.now_s(), clock.missed_ticks());
        Loop {
            rec: Recorder { t0: t_start, events: Vec::new() },
            robot,
            clock,
            telemetry,
            stop,
            telemetry_every: ((100.0 / telemetry_hz.max(0.01)).round() as u64).max(1),
            ticks: 0,
            thrust_cap: task.safety.thrust_cap,
            max_depth_m: task.safety.max_depth(pool[2]),
            geofence,
            last_cmd: Command::IDLE,
            fix_quality: aquabot_robot::FixQuality::Good,
            released_at: None,
            t_start,
            missed_before,
        }
    }

    /// The episode's result, with the control ticks that came late counted in its story.
    fn finish(
        mut self,
        outcome: Outcome,
        completion: Option<f64>,
        reason: Option<String>,
        attempts: u32,
    ) -> EpisodeResult {
        // Until the next episode nothing commands the robot: a real one holds still.
        self.robot.hold();
        let dropped = self.telemetry.dropped();
        // On the wall clock a late tick is a control-loop overrun: count it in the episode's story.
        let missed = self.clock.missed_ticks() - self.missed_before;
        if missed > 0 {
            let now = self.clock.now_s();
            tracing::warn!(missed, "control ticks came late");
            self.rec.event(now, EventKind::MissedTicks, serde_json::json!({"count": missed}));
        }
        EpisodeResult {
            outcome,
            completion_time_s: completion,
            failure_reason: reason,
            duration_s: self.clock.now_s() - self.t_start,
            events: self.rec.events,
            reset_attempts: attempts,
            telemetry_dropped: dropped,
        }
    }

    /// Sends `cmd`, lets one 10 ms tick pass, checks safety, logs telemetry.
    async fn tick(&mut self, mut cmd: Command, check_safety: bool) -> Result<(), TickEnd> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(TickEnd::Interrupted);
        }
        cmd.thrust_cap = self.thrust_cap;
        self.last_cmd = cmd;
        let sent = self.robot.send(&cmd).and_then(|_| self.robot.advance(TICK_S));
        self.clock.tick(TICK_S).await;
        self.ticks += 1;
        for (severity, text) in self.robot.take_status_texts() {
            let now = self.clock.now_s();
            self.rec.event(now, EventKind::VehicleText, serde_json::json!({"severity": severity, "text": text}));
        }
        let quality = self.robot.pose_estimate().quality;
        if quality != self.fix_quality {
            // Losing the fix (a pool camera, or both) and getting it back are part of the story.
            let now = self.clock.now_s();
            let detail = serde_json::json!({"quality": quality.name(), "was": self.fix_quality.name()});
            self.rec.event(now, EventKind::Localisation, detail);
            self.fix_quality = quality;
        }
        if let Err(e) = sent {
            let reason = match e {
                RobotError::Faulted(f) => format!("fault: {f}"),
                other => format!("robot error: {other}"),
            };
            return Err(TickEnd::Fault(reason));
        }
        if self.ticks.is_multiple_of(self.telemetry_every) {
            self.log_telemetry(&cmd);
        }
        if check_safety {
            let depth = self.robot.proprioception().depth_m;
            if depth > self.max_depth_m {
                return Err(TickEnd::Fault(format!(
                    "safety: depth {depth:.2} m exceeds max_depth_m {}",
                    self.max_depth_m
                )));
            }
            let pose = self.robot.pose_estimate();
            if pose.quality != aquabot_robot::FixQuality::None && !self.geofence.contains(pose.position_m) {
                let p = pose.position_m;
                return Err(TickEnd::Fault(format!(
                    "safety: left the geofence at ({:.2}, {:.2}, {:.2}) m",
                    p[0], p[1], p[2]
                )));
            }
        }
        Ok(())
    }

    /// Updates a success detector with what the robot reports now.
    fn judge(
        &mut self,
        det: &mut dyn detect::Detector,
        t_s: f64,
        (proprio, pose): (&Proprioception, &PoseEstimate),
        said: Said<'_>,
        ctx: &EpisodeContext,
    ) -> bool {
        let truth = if det.needs_truth() { self.robot.privileged() } else { None };
        let command = self.last_cmd;
        let front = if det.needs_front() { self.robot.frame(CameraId::Front) } else { None };
        let input = DetectorInput {
            t_s,
            proprio,
            pose,
            command: &command,
            truth: truth.as_ref(),
            policy_done: said.policy_done,
            decision: said.decision,
            context: ctx,
            front,
        };
        det.update(&input)
    }

    fn log_telemetry(&mut self, cmd: &Command) {
        let t_s = self.clock.now_s() - self.rec.t0;
        let proprio = self.robot.proprioception();
        let row = match self.robot.privileged() {
            Some(gt) => TelemetryRow {
                t_s,
                position_m: gt.position_m,
                rpy_rad: gt.rpy_rad,
                velocity_body_mps: [gt.velocity_body[0], gt.velocity_body[1], gt.velocity_body[2]],
                gripper_opening: proprio.gripper_opening,
                action: cmd.action,
            },
            None => {
                let pose = self.robot.pose_estimate();
                TelemetryRow {
                    t_s,
                    position_m: pose.position_m,
                    rpy_rad: proprio.rpy_rad,
                    velocity_body_mps: [0.0; 3],
                    gripper_opening: proprio.gripper_opening,
                    action: cmd.action,
                }
            }
        };
        self.telemetry.push(row);
    }
}

/// What the policy said of itself this tick, for its stage's detector.
#[derive(Clone, Copy, Default)]
struct Said<'a> {
    policy_done: bool,
    decision: Option<&'a str>,
}

/// A stage as it runs: its spec, policy and success detector.
type Stage<'a> = (&'a aquabot_spec::task::Stage, Box<dyn super::policy::Policy>, Box<dyn detect::Detector>);

/// How an episode ended early: the outcome and why.
type EarlyEnd = (Outcome, String);

/// Runs one episode on `robot`: the reset, then every stage with the policy `policies` gives it.
pub async fn run<C: Clock>(
    robot: &mut dyn Robot,
    clock: &mut C,
    plan: &EpisodePlan<'_>,
    telemetry: &mut dyn TelemetryOut,
    stop: &AtomicBool,
    mut recorder: Option<&mut dyn EpisodeRecorder>,
    policies: &dyn PolicySource,
) -> Result<EpisodeResult, EngineError> {
    let task = plan.task;
    let mut stages = build_stages(robot, plan, policies)?;
    let mut lp = Loop::new(robot, clock, telemetry, stop, task, plan.telemetry_hz);
    let attempts = match reset_with_retries(&mut lp, plan, policies).await {
        Ok(attempts) => attempts,
        Err((attempts, (outcome, reason))) => return Ok(lp.finish(outcome, None, Some(reason), attempts)),
    };
    let t0 = lp.clock.now_s();
    let mut ctx = EpisodeContext {
        pool_m: task.scene.pool.size_m,
        zones: task.scene.zones.clone(),
        classified: None,
        released_at: lp.released_at,
    };
    let Reward::CompletionTime { timeout_s: episode_timeout_s, .. } = task.reward;
    for (i, stage) in stages.iter_mut().enumerate() {
        let run = StageRun { plan, index: i, t0, gains: plan.gains, episode_timeout_s };
        if let Some((outcome, reason)) = run_stage(&mut lp, &run, stage, &mut ctx, recorder.as_deref_mut()).await {
            return Ok(lp.finish(outcome, None, Some(reason), attempts));
        }
    }
    let completion = lp.clock.now_s() - t0;
    let now = lp.clock.now_s();
    lp.rec.event(now, EventKind::EpisodeSuccess, serde_json::json!({"completion_time_s": completion}));
    Ok(lp.finish(Outcome::Success, Some(completion), None, attempts))
}

/// The policy spec a stage runs: its own, else the experiment's override, else the task's.
fn stage_policy<'a>(plan: &EpisodePlan<'a>, stage: &'a aquabot_spec::task::Stage) -> &'a PolicySpec {
    stage.policy.as_ref().or(plan.policy_override).unwrap_or(&plan.task.policy)
}

/// Builds every stage's policy and detector (a bad component is a setup error, not a failed
/// trial), places the scene on a simulator whose reset will not, and streams the cameras the
/// stages and the recorder need.
fn build_stages<'a>(
    robot: &mut dyn Robot,
    plan: &EpisodePlan<'a>,
    policies: &dyn PolicySource,
) -> Result<Vec<Stage<'a>>, EngineError> {
    let task = plan.task;
    let has_truth = robot.simulation().is_some();
    let mut stages = Vec::with_capacity(task.stages.len());
    for (i, stage) in task.stages.iter().enumerate() {
        let spec = stage_policy(plan, stage);
        let pol = policies
            .policy(i, spec, plan.task_dir, &task.scene)
            .map_err(|e| EngineError::Stage { stage: stage.name.clone(), source: e.into() })?;
        let env = detect::DetectorEnv { has_truth, jaw_gauge: plan.jaw_gauge };
        let det = detect::build(&stage.success, &env)
            .map_err(|e| EngineError::Stage { stage: stage.name.clone(), source: e.into() })?;
        stages.push((stage, pol, det));
    }
    // A simulator with no scene yet, for a task whose reset does not place one.
    let places_scene = task.reset.steps.iter().any(|s| matches!(s, aquabot_spec::task::ResetStep::SceneReset { .. }));
    if let Some(sim) = robot.simulation_mut().filter(|s| !places_scene && !s.has_scene()) {
        sim.reset_scene(&task.scene, plan.seed, task.scene.held_at_start.as_deref())?;
    }
    let mut cameras: Vec<CameraId> = stages.iter().flat_map(|(_, p, _)| p.needs().cameras).collect();
    if stages.iter().any(|(_, _, d)| d.needs_front()) {
        cameras.push(CameraId::Front);
    }
    cameras.extend(plan.record_cameras.iter().copied());
    cameras.sort();
    cameras.dedup();
    robot.stream_cameras(&cameras);
    Ok(stages)
}

/// The reset routine, retried as the task allows. Returns the attempts it took, or how many it
/// made and how the episode ends.
async fn reset_with_retries<C: Clock>(
    lp: &mut Loop<'_, C>,
    plan: &EpisodePlan<'_>,
    policies: &dyn PolicySource,
) -> Result<u32, (u32, EarlyEnd)> {
    let (task, seed) = (plan.task, plan.seed);
    let mut rng = Rng::derive(seed, 0x7E5E7);
    let attempts_allowed = task.reset.retries + 1;
    let mut attempts = 0;
    loop {
        attempts += 1;
        let now = lp.clock.now_s();
        lp.rec.event(now, EventKind::ResetStart, serde_json::json!({"attempt": attempts}));
        match run_reset(lp, plan, policies, seed.wrapping_add(attempts as u64 - 1), &mut rng).await {
            Ok(()) => {
                let now = lp.clock.now_s();
                lp.rec.event(now, EventKind::ResetDone, serde_json::json!({"attempt": attempts}));
                // The scene this episode meets (which object a `one_of` spawn chose, by name and
                // category), so results can be grouped by object from the store alone. Only a
                // backend with ground truth (the simulator) knows it.
                if let Some(truth) = lp.robot.privileged() {
                    let objects: Vec<_> =
                        truth.objects.iter().map(|o| serde_json::json!({"name": o.name, "kind": o.category})).collect();
                    lp.rec.event(now, EventKind::Scene, serde_json::json!({"objects": objects}));
                }
                return Ok(attempts);
            }
            Err(TickEnd::Interrupted) => return Err((attempts, (Outcome::Interrupted, "interrupted".into()))),
            Err(TickEnd::Fault(reason)) => {
                let now = lp.clock.now_s();
                lp.rec.event(now, EventKind::ResetFailed, serde_json::json!({"attempt": attempts, "reason": reason}));
                if attempts >= attempts_allowed {
                    return Err((attempts, (Outcome::ResetFailed, format!("reset_failed: {reason}"))));
                }
            }
        }
    }
}

/// Where a stage sits in its episode, and how it is driven.
struct StageRun<'p, 'a> {
    plan: &'p EpisodePlan<'a>,
    index: usize,
    /// When the first stage started (the episode's completion clock).
    t0: f64,
    /// The speed gains its policy's actions are scaled by (a reset's regrasp: base speed).
    gains: [f64; 6],
    /// It fails when `t0` is this far behind.
    episode_timeout_s: f64,
}

/// How driving a stage ended.
enum Driven {
    Succeeded,
    StageTimeout,
    EpisodeTimeout,
    Ended(EarlyEnd),
}

/// Frames reused across control steps: the policy's cameras and the recorder's.
#[derive(Default)]
struct FrameBuffers {
    policy: Vec<Frame>,
    recorded: Vec<Frame>,
}

/// One stage of the episode: [`drive`] with the stage's events around it. `None` when the
/// stage succeeded.
async fn run_stage<'r, C: Clock>(
    lp: &mut Loop<'_, C>,
    run: &StageRun<'_, '_>,
    stage: &mut Stage<'_>,
    ctx: &mut EpisodeContext,
    recorder: Option<&mut (dyn EpisodeRecorder + 'r)>,
) -> Option<EarlyEnd> {
    let (spec, pol, _) = stage;
    let stage_t0 = lp.clock.now_s();
    lp.rec.event(stage_t0, EventKind::StageStart, serde_json::json!({"stage": spec.name, "policy": pol.kind()}));
    let (name, timeout_s) = (spec.name.clone(), spec.timeout_s);
    match drive(lp, run, stage, ctx, recorder).await {
        Driven::Succeeded => {
            let now = lp.clock.now_s();
            lp.rec.event(now, EventKind::StageSuccess, serde_json::json!({"stage": name, "t_stage_s": now - stage_t0}));
            None
        }
        Driven::StageTimeout => {
            let now = lp.clock.now_s();
            lp.rec.event(now, EventKind::StageTimeout, serde_json::json!({"stage": name}));
            Some((Outcome::Failure, format!("timeout: stage `{name}` did not succeed within {timeout_s} s")))
        }
        Driven::EpisodeTimeout => {
            let now = lp.clock.now_s();
            lp.rec.event(now, EventKind::EpisodeTimeout, serde_json::json!({"stage": name}));
            Some((Outcome::Failure, format!("timeout: the episode exceeded the reward's {} s", run.episode_timeout_s)))
        }
        Driven::Ended(end) => Some(end),
    }
}

/// A stage, closed loop: the policy at its control rate, its chunk executed one action per
/// control period at the run's gains, the detector and the timeouts every tick.
async fn drive<'r, C: Clock>(
    lp: &mut Loop<'_, C>,
    run: &StageRun<'_, '_>,
    (stage, pol, det): &mut Stage<'_>,
    ctx: &mut EpisodeContext,
    mut recorder: Option<&mut (dyn EpisodeRecorder + 'r)>,
) -> Driven {
    let (plan, i, t0) = (run.plan, run.index, run.t0);
    let stage_t0 = lp.clock.now_s();
    pol.start(plan.seed ^ (i as u64 + 1).wrapping_mul(0xA5A5));
    det.reset();
    let needs = pol.needs();
    let ticks_per_step = ((100.0 / pol.control_hz()).round() as u64).max(1);
    let mut frames = FrameBuffers::default();
    let mut chunk: Vec<[f64; action::DIM]> = Vec::new();
    let mut next = 0usize;
    let mut cmd = Command { action: [0.0; action::DIM], speed_gains: run.gains, thrust_cap: 1.0 };
    let mut k = 0u64;
    loop {
        if k.is_multiple_of(ticks_per_step) {
            if next >= chunk.len() {
                // Observe and act.
                let proprio = lp.robot.proprioception();
                let pose = lp.robot.pose_estimate();
                refresh_frames(lp.robot, &needs.cameras, &mut frames.policy);
                let truth = if needs.privileged { lp.robot.privileged() } else { None };
                let obs = Observation {
                    t_s: lp.clock.now_s() - t0,
                    proprio,
                    pose,
                    frames: &frames.policy,
                    privileged: truth.as_ref(),
                    context: ctx,
                    last_motion: lp.last_cmd.scaled_motion(),
                };
                chunk = pol.act(&obs);
                next = 0;
                if let Some(d) = pol.decision() {
                    if ctx.classified.as_deref() != Some(d.as_str()) {
                        let now = lp.clock.now_s();
                        lp.rec.event(now, EventKind::Classified, serde_json::json!({"category": d}));
                        ctx.classified = Some(d);
                    }
                }
            }
            if let Some(a) = chunk.get(next) {
                cmd.action = sanitize(a);
            }
            next += 1;
            if let Some(r) = recorder.as_deref_mut() {
                refresh_frames(lp.robot, &plan.record_cameras, &mut frames.recorded);
                r.frames(i, lp.clock.now_s() - t0, &frames.recorded);
            }
        }
        k += 1;
        if let Err(e) = lp.tick(cmd, true).await {
            return Driven::Ended(match e {
                TickEnd::Interrupted => (Outcome::Interrupted, "interrupted".into()),
                TickEnd::Fault(reason) => {
                    let now = lp.clock.now_s();
                    lp.rec.event(now, EventKind::Fault, serde_json::json!({"stage": stage.name, "reason": reason}));
                    (Outcome::Fault, reason)
                }
            });
        }
        let now = lp.clock.now_s();
        let proprio = lp.robot.proprioception();
        let pose = lp.robot.pose_estimate();
        if let Some(r) = recorder.as_deref_mut() {
            r.tick(i, now - t0, &lp.last_cmd, &proprio, &pose);
            if r.wants_truth() {
                if let Some(gt) = lp.robot.privileged() {
                    r.truth(now - t0, &gt);
                }
            }
        }
        let decision = pol.decision();
        let said = Said { policy_done: pol.done(), decision: decision.as_deref() };
        if lp.judge(det.as_mut(), now - t0, (&proprio, &pose), said, ctx) {
            return Driven::Succeeded;
        }
        if now - stage_t0 > stage.timeout_s {
            return Driven::StageTimeout;
        }
        if now - t0 > run.episode_timeout_s {
            return Driven::EpisodeTimeout;
        }
    }
}

/// NaN-safe, range-limited copy of a policy's action.
fn sanitize(a: &[f64; action::DIM]) -> [f64; action::DIM] {
    std::array::from_fn(|i| {
        let x = if a[i].is_finite() { a[i] } else { 0.0 };
        if i >= action::OPEN {
            x.clamp(0.0, 1.0)
        } else {
            x.clamp(-1.0, 1.0)
        }
    })
}

/// Copies the newest frame of each camera into reused buffers.
fn refresh_frames(robot: &mut dyn Robot, cameras: &[CameraId], frames: &mut Vec<Frame>) {
    frames.retain(|f| cameras.contains(&f.camera));
    for &cam in cameras {
        let Some(new) = robot.frame(cam) else { continue };
        match frames.iter_mut().find(|f| f.camera == cam) {
            Some(f) if f.captured_s == new.captured_s => {}
            Some(f) => f.clone_from(new),
            None => frames.push(new.clone()),
        }
    }
    frames.sort_by_key(|f| cameras.iter().position(|c| *c == f.camera));
}

async fn run_reset<C: Clock>(
    lp: &mut Loop<'_, C>,
    plan: &EpisodePlan<'_>,
    policies: &dyn PolicySource,
    seed: u64,
    rng: &mut Rng,
) -> Result<(), TickEnd> {
    let task = plan.task;
    for (i, spec) in task.reset.steps.iter().enumerate() {
        let now = lp.clock.now_s();
        lp.rec.event(now, EventKind::ResetStep, serde_json::json!({"index": i, "kind": spec.kind()}));
        let Some(mut step) = reset::build(spec, &task.scene, seed) else {
            if let ResetStep::Regrasp { stage, attempts, timeout_s, check_s, then } = spec {
                let how = Regrasp {
                    stage: stage.as_deref(),
                    attempts: *attempts,
                    timeout_s: *timeout_s,
                    check_s: *check_s,
                    then: *then,
                };
                regrasp(lp, plan, policies, &how).await?;
            }
            continue;
        };
        step.start(lp.robot, now, rng).map_err(|e| TickEnd::Fault(e.to_string()))?;
        if matches!(spec, ResetStep::Release { .. }) {
            lp.released_at = Some(lp.robot.pose_estimate());
        }
        loop {
            let now = lp.clock.now_s();
            let pose = lp.robot.pose_estimate();
            let proprio = lp.robot.proprioception();
            match step.step(now, &pose, &proprio) {
                StepStatus::Done => break,
                StepStatus::Failed(reason) => return Err(TickEnd::Fault(reason)),
                StepStatus::Running(a) => {
                    let cmd = Command { action: sanitize(&a), speed_gains: [1.0; 6], thrust_cap: 1.0 };
                    lp.tick(cmd, false).await?;
                }
            }
        }
    }
    Ok(())
}

/// A `regrasp` reset step's settings (see [`ResetStep::Regrasp`]).
struct Regrasp<'s> {
    stage: Option<&'s str>,
    attempts: u32,
    timeout_s: f64,
    check_s: f64,
    then: WhenEmpty,
}

/// Makes sure the jaws hold the object: looks, grasps again with the stage's policy at base
/// speed, then asks a person. Every look and attempt is a `regrasp` event.
async fn regrasp<C: Clock>(
    lp: &mut Loop<'_, C>,
    plan: &EpisodePlan<'_>,
    policies: &dyn PolicySource,
    how: &Regrasp<'_>,
) -> Result<(), TickEnd> {
    let task = plan.task;
    let index = how.stage.and_then(|n| task.stages.iter().position(|s| s.name == n)).unwrap_or(0);
    let Some(stage) = task.stages.get(index) else {
        return Err(TickEnd::Fault("regrasp: the task has no stage to grasp with".into()));
    };
    let env = detect::DetectorEnv { has_truth: lp.robot.simulation().is_some(), jaw_gauge: plan.jaw_gauge };
    let setup = |e: String| TickEnd::Fault(format!("regrasp with stage `{}`: {e}", stage.name));
    let mut det = detect::build(&stage.success, &env).map_err(|e| setup(e.to_string()))?;
    // Where the last episode released the object is not this episode's to know: the policy
    // aims where its spec says.
    let mut ctx = EpisodeContext {
        pool_m: task.scene.pool.size_m,
        zones: task.scene.zones.clone(),
        classified: None,
        released_at: None,
    };
    let looked = |lp: &mut Loop<'_, C>, attempt: u32, held: bool, reason: Option<&str>| {
        let now = lp.clock.now_s();
        let detail = serde_json::json!({"attempt": attempt, "held": held, "reason": reason});
        lp.rec.event(now, EventKind::Regrasp, detail);
        held
    };
    let held = jaws_hold(lp, det.as_mut(), how.check_s, &ctx).await?;
    if looked(lp, 0, held, None) {
        return Ok(());
    }
    for attempt in 1..=how.attempts {
        let pol = policies
            .policy(index, stage_policy(plan, stage), plan.task_dir, &task.scene)
            .map_err(|e| setup(e.to_string()))?;
        let t0 = lp.clock.now_s();
        let run = StageRun { plan, index, t0, gains: [1.0; 6], episode_timeout_s: how.timeout_s };
        let within = aquabot_spec::task::Stage { timeout_s: how.timeout_s, ..stage.clone() };
        let mut running: Stage<'_> = (&within, pol, det);
        let driven = drive(lp, &run, &mut running, &mut ctx, None).await;
        det = running.2;
        match driven {
            Driven::Succeeded => {
                looked(lp, attempt, true, None);
                return Ok(());
            }
            Driven::StageTimeout | Driven::EpisodeTimeout => {
                let reason = format!("no grasp within {} s", how.timeout_s);
                looked(lp, attempt, false, Some(&reason));
            }
            Driven::Ended((Outcome::Interrupted, _)) => return Err(TickEnd::Interrupted),
            Driven::Ended((_, reason)) => return Err(TickEnd::Fault(format!("regrasp: {reason}"))),
        }
    }
    let tried = match how.attempts {
        0 => String::new(),
        n => format!(" after {n} grasp attempt{}", if n == 1 { "" } else { "s" }),
    };
    if how.then == WhenEmpty::Fail {
        return Err(TickEnd::Fault(format!("regrasp: the jaws hold nothing{tried}")));
    }
    let question = format!(
        "task {}: the jaws hold nothing{tried}. Hand the object to the robot (between its jaws), then answer",
        task.name
    );
    match ask(lp, plan.operator.as_ref(), &question).await? {
        Answer::Done => {}
        Answer::Declined => {
            return Err(TickEnd::Fault(format!("regrasp: the jaws hold nothing{tried}, and the person declined")))
        }
        Answer::Nobody(why) => {
            return Err(TickEnd::Fault(format!(
                "regrasp: the jaws hold nothing{tried}, and nobody could be asked ({why})"
            )))
        }
    }
    let held = jaws_hold(lp, det.as_mut(), how.check_s, &ctx).await?;
    if looked(lp, how.attempts + 1, held, (!held).then_some("still empty after the person answered")) {
        Ok(())
    } else {
        Err(TickEnd::Fault(format!("regrasp: the jaws hold nothing after the person answered{tried}")))
    }
}

/// Closes the jaws and holds still for up to `check_s`: whether the detector says they hold
/// something.
async fn jaws_hold<C: Clock>(
    lp: &mut Loop<'_, C>,
    det: &mut dyn detect::Detector,
    check_s: f64,
    ctx: &EpisodeContext,
) -> Result<bool, TickEnd> {
    det.reset();
    let mut close = [0.0; action::DIM];
    close[action::CLOSE] = 1.0;
    let cmd = Command { action: close, speed_gains: [1.0; 6], thrust_cap: 1.0 };
    let t0 = lp.clock.now_s();
    while lp.clock.now_s() - t0 < check_s {
        lp.tick(cmd, false).await?;
        let now = lp.clock.now_s();
        let (proprio, pose) = (lp.robot.proprioception(), lp.robot.pose_estimate());
        if lp.judge(det, now - t0, (&proprio, &pose), Said::default(), ctx) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Asks the operator, holding the robot still meanwhile; Ctrl-C stops the wait.
async fn ask<C: Clock>(
    lp: &mut Loop<'_, C>,
    operator: Option<&std::sync::Arc<dyn Operator>>,
    question: &str,
) -> Result<Answer, TickEnd> {
    let asked = lp.clock.now_s();
    lp.rec.event(asked, EventKind::OperatorAsked, serde_json::json!({"question": question}));
    let started = std::time::Instant::now();
    let answer = match operator {
        None => Answer::Nobody("no operator was given to this run".into()),
        Some(op) => {
            lp.robot.hold();
            let (op, q) = (op.clone(), question.to_string());
            let mut waiting = tokio::task::spawn_blocking(move || op.ask(&q));
            loop {
                tokio::select! {
                    answer = &mut waiting => {
                        break answer.unwrap_or_else(|e| Answer::Nobody(format!("the question's thread failed: {e}")));
                    }
                    () = tokio::time::sleep(std::time::Duration::from_millis(100)) => {
                        if lp.stop.load(Ordering::Relaxed) {
                            return Err(TickEnd::Interrupted);
                        }
                    }
                }
            }
        }
    };
    let now = lp.clock.now_s();
    let waited_s = started.elapsed().as_secs_f64();
    let detail = serde_json::json!({"answer": answer.name(), "waited_s": waited_s, "why": match &answer { Answer::Nobody(w) => Some(w.as_str()), _ => None }});
    lp.rec.event(now, EventKind::OperatorAnswered, detail);
    Ok(answer)
}
