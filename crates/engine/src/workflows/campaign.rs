//! Campaigns: a study of trials run until its budget of COMPLETE trials is met.
//!
//! Per trial: read the history from the store, choose params (the optimiser, a fixed setting or
//! a grid point), record the trial RUNNING with its params and a heartbeat before anything moves,
//! run the episode, then write the outcome and events in one transaction (telemetry streams in
//! during the episode). On start, trials left RUNNING by a dead process are marked FAIL/aborted,
//! so rerunning the same command after kill -9 or a power loss carries on: no trial is lost,
//! duplicated, or counted twice.
//!
//! Several workers (threads of one process, `--workers N`, or processes on one store, `aquabot
//! worker`) share a study through the store alone. Each asks with the trials RUNNING elsewhere
//! told as lies (`study::with_pending`, recorded as `aquabot:pending`), claims its trial only if
//! no other was started since it looked (`TrialStore::claim_trial`, one transaction), and starts
//! none the budget no longer needs. A trial whose heartbeat stops for the grace period is marked
//! FAIL/aborted by any worker, and the budget is still met.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::core::clock::RobotClock;
use crate::core::operator::Operator;
use crate::core::telemetry::spawn_writer;
use crate::episode::{run_episode_with, EpisodePlan, EpisodeResult, Outcome};
use crate::{EngineError, ExperimentError};
use aquabot_optim::random::GridSearch;
pub use aquabot_optim::study::{build_optimizer, param_values, spec_text, trial_attrs};
use aquabot_optim::study::{with_pending, PENDING_KEY};
use aquabot_optim::{trial_seed, Optimizer};
use aquabot_robot::RobotFactory;
use aquabot_spec::experiment::GridMode;
use aquabot_spec::experiment::{OptimizerKind, SurrogateVariant};
use aquabot_spec::{Axis, ExperimentKind, Loaded, LoadedExperiment, Parameter, TaskSpec};
use aquabot_store::{
    confirm, NewStudy, NewTrial, Recommendation, TrialMode, TrialOutcome, TrialRecord, TrialState, TrialStore,
};

/// Options of `aquabot run` that are not in the experiment file.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Overrides the experiment's `episodes`.
    pub episodes: Option<u32>,
    /// Overrides the experiment's `seed`.
    pub seed: Option<u64>,
    /// Run the simulator at most this many times faster than real time.
    pub pace: Option<f64>,
    pub telemetry_hz: f64,
    /// Give up after this many FAIL trials in a row (reset failures, setup trouble).
    pub max_consecutive_failures: u32,
    /// Overrides the experiment's optimiser and surrogate variant (comparisons).
    pub optimizer: Option<OptimizerKind>,
    pub variant: Option<SurrogateVariant>,
    /// Overrides the study name (comparisons in one store).
    pub study: Option<String>,
    /// Overrides the experiment's `confirm.episodes` (0: no confirmation).
    pub confirm: Option<u32>,
    /// Whom a reset asks for help (`regrasp` with `then: ask`); none: nobody.
    pub operator: Option<OperatorHandle>,
    /// Episodes run at once by this process, each worker its own robot (default 1).
    pub workers: u32,
    /// This process joins workers elsewhere (`aquabot worker`): trials found RUNNING are theirs
    /// until their heartbeat stops, not left over from a dead run of this one.
    pub join: bool,
    /// How often a RUNNING trial's heartbeat is written (Optuna's `heartbeat_interval`).
    pub heartbeat: std::time::Duration,
    /// How long a RUNNING trial may go without a heartbeat before any worker marks it
    /// FAIL/aborted (Optuna's `grace_period`; default twice the heartbeat, as Optuna's).
    pub grace: Option<std::time::Duration>,
    /// Records every trial this process runs (`--rerun-dir`); none: no recordings.
    pub recorders: Option<RecordersHandle>,
}

/// What makes the trials' recordings, as options carry it.
#[derive(Clone)]
pub struct RecordersHandle(pub Arc<dyn crate::episode::TrialRecorders>);

impl std::fmt::Debug for RecordersHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RecordersHandle")
    }
}

impl RunOptions {
    /// The grace period in force.
    pub fn grace(&self) -> std::time::Duration {
        self.grace.unwrap_or(2 * self.heartbeat)
    }
}

/// The person a campaign may ask, as options carry it.
#[derive(Clone)]
pub struct OperatorHandle(pub Arc<dyn Operator>);

impl std::fmt::Debug for OperatorHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("OperatorHandle")
    }
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            episodes: None,
            seed: None,
            pace: None,
            telemetry_hz: 10.0,
            max_consecutive_failures: 10,
            optimizer: None,
            variant: None,
            study: None,
            confirm: None,
            operator: None,
            workers: 1,
            join: false,
            heartbeat: std::time::Duration::from_secs(10),
            grace: None,
            recorders: None,
        }
    }
}

/// One finished trial, as progress reporting sees it.
#[derive(Clone, Debug)]
pub struct TrialReport {
    pub number: i64,
    pub mode: TrialMode,
    pub arm: Option<String>,
    pub params: Vec<(Axis, f64)>,
    pub state: TrialState,
    pub success: bool,
    pub completion_time_s: Option<f64>,
    pub value: Option<f64>,
    pub failure_reason: Option<String>,
}

/// Receives campaign progress (the CLI draws a progress bar from it).
pub trait Progress: Send {
    fn begin(&mut self, _study: &str, _budget: u64, _complete: u64) {}
    fn trial_started(&mut self, _number: i64, _params: &[(Axis, f64)]) {}
    fn trial_finished(&mut self, _report: &TrialReport) {}
    fn note(&mut self, _message: &str) {}
}

/// Progress that only logs.
pub struct LogProgress;
impl Progress for LogProgress {
    fn trial_finished(&mut self, r: &TrialReport) {
        tracing::info!(number = r.number, state = r.state.as_str(), success = r.success, value = ?r.value, "trial finished");
    }
    fn note(&mut self, message: &str) {
        tracing::info!("{message}");
    }
}

/// Per arm (variant, grid point, task/arm, or the whole self-learning run).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmSummary {
    pub arm: String,
    pub complete: usize,
    pub successes: usize,
    pub mean_time_s: Option<f64>,
    pub std_time_s: Option<f64>,
    pub best_time_s: Option<f64>,
    pub best_params: BTreeMap<String, f64>,
}

impl ArmSummary {
    /// The counts and times of an arm's COMPLETE trials; the best is its fastest success.
    fn of(arm: String, complete: &[&TrialRecord]) -> Self {
        let times: Vec<f64> =
            complete.iter().filter(|t| t.success == Some(true)).filter_map(|t| t.completion_time_s).collect();
        let (mean, std) = aquabot_types::mean_std(&times).unzip();
        let best = complete.iter().filter(|t| t.success == Some(true)).min_by(|a, b| {
            a.completion_time_s.unwrap_or(f64::INFINITY).total_cmp(&b.completion_time_s.unwrap_or(f64::INFINITY))
        });
        ArmSummary {
            arm,
            complete: complete.len(),
            successes: times.len(),
            mean_time_s: mean,
            std_time_s: std,
            best_time_s: best.and_then(|t| t.completion_time_s),
            best_params: best.map(|t| t.params.clone()).unwrap_or_default(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct CampaignSummary {
    pub study: String,
    pub kind: ExperimentKind,
    pub budget: u64,
    pub complete: u64,
    pub failed: u64,
    /// Trials found RUNNING when the campaign started, now FAIL/aborted.
    pub aborted_on_resume: Vec<i64>,
    pub interrupted: bool,
    pub arms: Vec<ArmSummary>,
    /// Self-learning: what the history recommends running now.
    pub recommendation: Option<Recommendation>,
    /// Self-learning with `confirm`: the recommendation against base speed, paired.
    pub confirmation: Option<Confirmation>,
}

/// A setting trials are run at.
#[derive(Clone, Debug)]
struct Arm {
    label: Option<String>,
    task: usize,
    variant: Option<usize>,
    params: Vec<(Axis, f64)>,
}

/// The settings an experiment runs, in order (not used by self-learning, which has one).
async fn arms<S: TrialStore>(exp: &LoadedExperiment, store: &S) -> Result<Vec<Arm>, EngineError> {
    let e = &exp.experiment.spec;
    let task = &exp.task.spec;
    let fixed: Vec<(Axis, f64)> = match &e.params {
        Some(p) => p.iter().map(|(a, v)| (*a, *v)).collect(),
        None => task.speed.dimensions.iter().map(|a| (*a, task.speed.base)).collect(),
    };
    Ok(match e.kind {
        ExperimentKind::SelfLearning => vec![Arm { label: None, task: 0, variant: None, params: Vec::new() }],
        ExperimentKind::Evaluate => match &e.variants {
            Some(vs) => (0..vs.len())
                .map(|i| Arm { label: Some(vs[i].name.clone()), task: 0, variant: Some(i), params: fixed.clone() })
                .collect(),
            None => vec![Arm { label: None, task: 0, variant: None, params: fixed }],
        },
        ExperimentKind::Sweep => {
            let Some(grid) = &e.grid else { return Err(ExperimentError::SweepNeedsGrid.into()) };
            if let Some(d) = grid.disturbance {
                // One arm per value, each on its own copy of the task (after the transfer's).
                let first = 1 + exp.transfer_tasks.len();
                return Ok((grid.values.iter().enumerate())
                    .map(|(k, v)| Arm {
                        label: Some(format!("{d}={v}")),
                        task: first + k,
                        variant: None,
                        params: fixed.clone(),
                    })
                    .collect());
            }
            let dims = grid.dimensions.clone().unwrap_or_else(|| task.speed.dimensions.clone());
            let points: Vec<Vec<(Axis, f64)>> = match grid.mode {
                GridMode::Tied => grid.values.iter().map(|v| dims.iter().map(|a| (*a, *v)).collect()).collect(),
                GridMode::Product => {
                    let mut pts: Vec<Vec<(Axis, f64)>> = vec![Vec::new()];
                    for a in &dims {
                        pts = pts
                            .into_iter()
                            .flat_map(|p| {
                                grid.values.iter().map(move |v| {
                                    let mut q = p.clone();
                                    q.push((*a, *v));
                                    q
                                })
                            })
                            .collect();
                    }
                    pts
                }
            };
            points
                .into_iter()
                .map(|p| {
                    let label = p.iter().map(|(a, v)| format!("{a}={v}")).collect::<Vec<_>>().join(",");
                    let label = match grid.mode {
                        GridMode::Tied => format!("gain={}", p.first().map_or(0.0, |x| x.1)),
                        GridMode::Product => label,
                    };
                    Arm { label: Some(label), task: 0, variant: None, params: p }
                })
                .collect()
        }
        ExperimentKind::Transfer => {
            let Some(source) = &e.source else { return Err(ExperimentError::TransferNeedsSource.into()) };
            let learned = match &source.store {
                Some(path) => {
                    let other = aquabot_store::SqliteStore::open_read_only(&exp.experiment.resolve(path)).await?;
                    learned_params(&other, source, e.seed).await?
                }
                None => learned_params(store, source, e.seed).await?,
            };
            let mut out = Vec::new();
            for (i, t) in exp.transfer_tasks.iter().enumerate() {
                let base: Vec<(Axis, f64)> = t.spec.speed.dimensions.iter().map(|a| (*a, t.spec.speed.base)).collect();
                out.push(Arm {
                    label: Some(format!("{}/base", t.spec.name)),
                    task: i + 1,
                    variant: None,
                    params: base,
                });
                out.push(Arm {
                    label: Some(format!("{}/learned", t.spec.name)),
                    task: i + 1,
                    variant: None,
                    params: learned.clone(),
                });
            }
            out
        }
    })
}

/// A sweep over a disturbance: the task once per grid value, that value written into it
/// (recorded as the same task file; the trial's variant names the value).
fn disturbed_tasks(exp: &LoadedExperiment) -> Vec<Loaded<TaskSpec>> {
    let Some(grid) = exp.experiment.spec.grid.as_ref().filter(|_| exp.experiment.spec.kind == ExperimentKind::Sweep)
    else {
        return Vec::new();
    };
    let Some(d) = grid.disturbance else { return Vec::new() };
    grid.values
        .iter()
        .map(|v| {
            let mut t = exp.task.clone();
            d.apply(&mut t.spec, *v, grid.object.as_deref());
            t
        })
        .collect()
}

/// A source study and its COMPLETE trials (confirmations left out), or an error naming it when
/// it has no successful one.
async fn source_trials<S: TrialStore>(
    store: &S,
    study: &str,
) -> Result<(aquabot_store::StudyId, Vec<TrialRecord>), EngineError> {
    let id = store.find_study(study).await?.ok_or_else(|| ExperimentError::NoSourceStudy(study.to_string()))?;
    let trials: Vec<TrialRecord> =
        learning_trials(&store.trials(id).await?).into_iter().filter(|t| t.state == TrialState::Complete).collect();
    if !trials.iter().any(|t| t.success == Some(true)) {
        return Err(ExperimentError::NoSuccessfulSourceTrial(study.to_string()).into());
    }
    Ok((id, trials))
}

fn axes_of(params: &BTreeMap<String, f64>) -> Vec<(Axis, f64)> {
    params.iter().filter_map(|(k, v)| Axis::from_name(k).map(|a| (a, *v))).collect()
}

/// The params of a study's best successful COMPLETE trial (a confirmation is not a candidate).
pub async fn best_params<S: TrialStore>(store: &S, study: &str) -> Result<Vec<(Axis, f64)>, EngineError> {
    let (_, trials) = source_trials(store, study).await?;
    let best = trials
        .iter()
        .filter(|t| t.success == Some(true))
        .min_by(|a, b| a.value.unwrap_or(f64::INFINITY).total_cmp(&b.value.unwrap_or(f64::INFINITY)));
    Ok(best.map(|t| axes_of(&t.params)).unwrap_or_default())
}

/// The speed vector a transfer carries over from its source study (`source.pick`).
///
/// `surrogate` takes the source study's recommendation: the one its campaign recorded for its
/// current history, or (a study that recorded none, or has grown since) the same recommendation
/// made now from every COMPLETE trial that set the axes all of them set, over the paper's
/// [0.5, 3] widened to what was tried, seeded by the transfer's seed.
pub async fn learned_params<S: TrialStore>(
    store: &S,
    source: &aquabot_spec::experiment::Source,
    seed: u64,
) -> Result<Vec<(Axis, f64)>, EngineError> {
    use aquabot_spec::experiment::Pick;
    match source.pick {
        Pick::BestTrial => best_params(store, &source.study).await,
        Pick::Surrogate => {
            let (id, trials) = source_trials(store, &source.study).await?;
            if let Some(r) = store.recommendation(id).await? {
                if r.trials_used == complete_count(&trials) as i64 {
                    tracing::info!(study = %source.study, trials = r.trials_used, "transfer: the source study's recorded recommendation");
                    return Ok(axes_of(&r.params));
                }
            }
            // The axes every trial set, over [0.5, 3] widened to what was tried.
            let space: Vec<Parameter> = trials[0]
                .params
                .keys()
                .filter_map(|k| Axis::from_name(k))
                .filter(|a| trials.iter().all(|t| t.params.contains_key(a.name())))
                .map(|name| {
                    let seen = trials.iter().map(|t| t.params[name.name()]);
                    Parameter { name, low: seen.clone().fold(0.5, f64::min), high: seen.fold(3.0, f64::max) }
                })
                .collect();
            let c = aquabot_optim::surrogate::recommend(&space, &trials, seed).ok_or_else(|| {
                let successes = trials.iter().filter(|t| t.success == Some(true)).count();
                ExperimentError::TooFewSourceTrials { study: source.study.clone(), trials: successes }
            })?;
            tracing::info!(
                study = %source.study,
                trials = trials.len(),
                predicted_value = c.expected_value,
                "transfer: the source study's recommendation for its history"
            );
            Ok(space.iter().map(|s| s.name).zip(c.params).collect())
        }
    }
}

fn arm_label_matches(t: &TrialRecord, arm: &Arm) -> bool {
    t.variant == arm.label
}

/// Runs (or resumes) a campaign: `opts.workers` episodes at once (each worker its own robot from
/// `robots` and its own clock), every trial asked for and told through `store`, until the budget
/// of COMPLETE trials is met; then, for self-learning, the recommendation and its confirmation.
pub async fn run_campaign<S>(
    exp: &LoadedExperiment,
    store: &S,
    robots: &dyn RobotFactory,
    opts: &RunOptions,
    progress: &mut dyn Progress,
    stop: Arc<AtomicBool>,
) -> Result<CampaignSummary, EngineError>
where
    S: TrialStore + Clone + 'static,
{
    let e = &exp.experiment.spec;
    let per_setting = opts.episodes.unwrap_or(e.episodes) as u64;
    let seed = opts.seed.unwrap_or(e.seed);
    let arms = arms(exp, store).await?;
    let budget = per_setting * arms.len() as u64;
    let disturbed = disturbed_tasks(exp);
    let tasks: Vec<&Loaded<TaskSpec>> =
        std::iter::once(&exp.task).chain(exp.transfer_tasks.iter()).chain(disturbed.iter()).collect();

    let study_name = opts.study.clone().unwrap_or_else(|| e.name.clone());
    let (study, aborted) = open_study(exp, store, &study_name, budget, opts, progress).await?;
    let jaw_gauges = tasks
        .iter()
        .map(|t| super::gauge::jaw_gauge(&t.spec, exp.rig.as_ref(), robots))
        .collect::<Result<Vec<_>, _>>()?;
    let history = learning_trials(&store.trials(study).await?);
    progress.begin(&study_name, budget, complete_count(&history).min(budget));

    let campaign = Campaign {
        store,
        study,
        exp,
        tasks,
        space: exp.parameter_space(),
        arms,
        per_setting,
        budget,
        seed,
        robots,
        jaw_gauges,
        opts,
        stop: &stop,
        gave_up: AtomicBool::new(false),
        asking: tokio::sync::Mutex::new(()),
    };
    // Each worker's robot and clock, built once: a vehicle is not connected again to confirm.
    let mut seats = (0..opts.workers.max(1))
        .map(|_| {
            // Simulated time for the simulator; a real vehicle moves on the wall clock.
            Ok(Seat { robot: robots.build()?, clock: RobotClock::for_robots(robots.time_base(), opts.pace) })
        })
        .collect::<Result<Vec<_>, EngineError>>()?;
    let mut interrupted = campaign.run_workers(&Phase::Learn, &mut seats, progress).await?;

    // Self-learning ends with what to run now, and (when asked) its confirmation against base.
    let mut recommendation = None;
    if e.kind == ExperimentKind::SelfLearning && !interrupted {
        let history = store.trials(study).await?;
        recommendation = recommend(store, study, &campaign.space, &learning_trials(&history), seed).await?;
        let pairs = opts.confirm.or(e.confirm.as_ref().map(|c| c.episodes)).unwrap_or(0);
        if let (Some(rec), true) = (&recommendation, pairs > 0) {
            progress.note(&format!("confirming the recommendation: {pairs} episodes at it and {pairs} at base speed"));
            let phase = Phase::Confirm { rec: rec.clone(), pairs };
            interrupted = campaign.run_workers(&phase, &mut seats, progress).await?;
        }
    }
    let history = store.trials(study).await?;
    let arms = &campaign.arms;
    let mut summary = summarize(study_name, e.kind, budget, &learning_trials(&history), arms, aborted, interrupted);
    summary.confirmation = confirmation_summary(&history, recommendation.as_ref());
    summary.recommendation = recommendation;
    Ok(summary)
}

/// The trials a study learns from and counts against its budget: all but confirmations.
fn learning_trials(history: &[TrialRecord]) -> Vec<TrialRecord> {
    history.iter().filter(|t| !confirm::is_confirmation(t)).cloned().collect()
}

fn complete_count(h: &[TrialRecord]) -> u64 {
    h.iter().filter(|t| t.state == TrialState::Complete).count() as u64
}

/// The study's recommendation for its current history: the one recorded for as many trials, or
/// a new one, recorded. None while the history has fewer than two successes.
async fn recommend<S: TrialStore>(
    store: &S,
    study: aquabot_store::StudyId,
    space: &[Parameter],
    learning: &[TrialRecord],
    seed: u64,
) -> Result<Option<Recommendation>, EngineError> {
    let used = complete_count(learning) as i64;
    if let Some(r) = store.recommendation(study).await? {
        if r.trials_used == used {
            return Ok(Some(r));
        }
    }
    let Some(c) = aquabot_optim::surrogate::recommend(space, learning, seed) else { return Ok(None) };
    let rec = Recommendation {
        trials_used: used,
        method: aquabot_optim::surrogate::variant_name(SurrogateVariant::FailureAware).into(),
        params: space.iter().map(|p| p.name.name().to_string()).zip(c.params.iter().copied()).collect(),
        predicted_value: Some(c.expected_value),
        predicted_success: Some(c.success),
        predicted_time_s: Some(c.time_s),
    };
    store.record_recommendation(study, &rec).await?;
    tracing::info!(
        trials = used,
        predicted_value = c.expected_value,
        predicted_success = c.success,
        "recommendation recorded"
    );
    Ok(Some(rec))
}

/// Pair k's seed: from a stream of its own, so no demonstration, DAgger round or campaign trial
/// (all `trial_seed(their seed, k)`) shares it.
pub fn confirm_seed(campaign_seed: u64, pair: u32) -> u64 {
    trial_seed(campaign_seed ^ 0xC0F1_A4ED_5EED_0001, pair as i64 + (1 << 40))
}

/// The confirmation trials of the recommendation fitted to `trials_used` trials.
fn confirmations_of(history: &[TrialRecord], trials_used: i64) -> impl Iterator<Item = &TrialRecord> {
    history.iter().filter(move |t| confirm::confirms(t, trials_used))
}

/// The confirmation's two arms, paired: per arm its COMPLETE trials, successes and mean time.
fn confirmation_summary(history: &[TrialRecord], rec: Option<&Recommendation>) -> Option<Confirmation> {
    let confirm: Vec<&TrialRecord> =
        confirmations_of(history, rec?.trials_used).filter(|t| t.state == TrialState::Complete).collect();
    if confirm.is_empty() {
        return None;
    }
    let arm = |label: &str| {
        let mine: Vec<&TrialRecord> = confirm.iter().copied().filter(|t| t.variant.as_deref() == Some(label)).collect();
        ArmSummary::of(label.to_string(), &mine)
    };
    Some(Confirmation { recommended: arm(confirm::RECOMMENDED), base: arm(confirm::BASE) })
}

/// A confirmation's two arms (each arm's `best_params` is its setting, once one succeeded).
#[derive(Clone, Debug, PartialEq)]
pub struct Confirmation {
    pub recommended: ArmSummary,
    pub base: ArmSummary,
}

/// What a campaign's workers do next: learn (until the budget is met), or confirm a
/// recommendation (`pairs` episodes at it and as many at base speed).
enum Phase {
    Learn,
    Confirm { rec: Recommendation, pairs: u32 },
}

/// What a worker found to do when it looked at the study.
enum Next {
    /// A trial to claim and run.
    Run(Job),
    /// Nothing to start: what is left is RUNNING on other workers (one may still fail).
    Wait,
    /// The phase is over.
    Done,
}

/// One trial to run: its number (claimed only if still the next), setting, params, how they
/// were chosen, and its seed.
struct Job {
    number: i64,
    arm: Arm,
    params: Vec<(Axis, f64)>,
    mode: TrialMode,
    attrs: BTreeMap<String, serde_json::Value>,
    seed: u64,
}

/// The system attribute (`aquabot:worker`) naming the worker that ran a trial.
pub const WORKER_KEY: &str = "worker";

/// Worker `k` of this process as trials record it: `host:pid/k`.
fn worker_name(k: u32) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    format!("{}:{}/{k}", host.trim(), std::process::id())
}

/// How often a worker with nothing to start looks at the study again.
const WAIT_POLL: std::time::Duration = std::time::Duration::from_millis(200);

/// What one worker runs its episodes on, for the whole campaign.
struct Seat {
    robot: Box<dyn aquabot_robot::Robot>,
    clock: RobotClock,
}

/// A campaign as its workers share it: what every trial is recorded and run with.
struct Campaign<'a, S> {
    store: &'a S,
    study: aquabot_store::StudyId,
    exp: &'a LoadedExperiment,
    tasks: Vec<&'a Loaded<TaskSpec>>,
    space: Vec<Parameter>,
    arms: Vec<Arm>,
    per_setting: u64,
    budget: u64,
    seed: u64,
    robots: &'a dyn RobotFactory,
    jaw_gauges: Vec<Option<Arc<dyn aquabot_types::JawReader>>>,
    opts: &'a RunOptions,
    stop: &'a AtomicBool,
    /// Set by a worker that stopped with an error: the others start nothing more.
    gave_up: AtomicBool,
    /// Held by this process's worker that is choosing and claiming its next trial: a surrogate
    /// fit already uses both cores, and one made beside another's would lose the claim and be
    /// made again.
    asking: tokio::sync::Mutex<()>,
}

/// Progress of a worker on its own thread, handed to the campaign's [`Progress`].
enum ProgressEvent {
    Started(i64, Vec<(Axis, f64)>),
    Finished(TrialReport),
    Note(String),
}

struct Forward(std::sync::mpsc::Sender<ProgressEvent>);

impl Progress for Forward {
    fn trial_started(&mut self, number: i64, params: &[(Axis, f64)]) {
        let _ = self.0.send(ProgressEvent::Started(number, params.to_vec()));
    }
    fn trial_finished(&mut self, report: &TrialReport) {
        let _ = self.0.send(ProgressEvent::Finished(report.clone()));
    }
    fn note(&mut self, message: &str) {
        let _ = self.0.send(ProgressEvent::Note(message.to_string()));
    }
}

impl<S: TrialStore + Clone + 'static> Campaign<'_, S> {
    /// Runs `phase` on a worker per seat: one on this task, or each on a thread of its own (so
    /// episodes run side by side on the cores) in this runtime. Returns whether it was
    /// interrupted; the first worker's error, once every worker has stopped.
    async fn run_workers(
        &self,
        phase: &Phase,
        seats: &mut [Seat],
        progress: &mut dyn Progress,
    ) -> Result<bool, EngineError> {
        if let [seat] = seats {
            return self.worker(0, phase, seat, progress).await;
        }
        let handle = tokio::runtime::Handle::current();
        if handle.runtime_flavor() != tokio::runtime::RuntimeFlavor::MultiThread {
            return Err(ExperimentError::Workers("several workers need a multi-threaded runtime".into()).into());
        }
        tokio::task::block_in_place(|| {
            std::thread::scope(|scope| {
                let (tx, rx) = std::sync::mpsc::channel();
                let mut workers = Vec::new();
                for (k, seat) in (0u32..).zip(seats.iter_mut()) {
                    let (tx, handle) = (tx.clone(), handle.clone());
                    let worker =
                        std::thread::Builder::new().name(format!("worker-{k}")).spawn_scoped(scope, move || {
                            let r = handle.block_on(self.worker(k, phase, seat, &mut Forward(tx)));
                            if r.is_err() {
                                self.gave_up.store(true, Ordering::Relaxed);
                            }
                            r
                        });
                    match worker {
                        Ok(w) => workers.push(w),
                        Err(e) => {
                            self.gave_up.store(true, Ordering::Relaxed);
                            return Err(ExperimentError::Workers(format!("cannot start a worker thread: {e}")).into());
                        }
                    }
                }
                drop(tx);
                // Until every worker has stopped (and dropped its sender).
                for event in rx {
                    match event {
                        ProgressEvent::Started(number, params) => progress.trial_started(number, &params),
                        ProgressEvent::Finished(report) => progress.trial_finished(&report),
                        ProgressEvent::Note(message) => progress.note(&message),
                    }
                }
                let (mut interrupted, mut error) = (false, None);
                for w in workers {
                    match w.join() {
                        Ok(Ok(i)) => interrupted |= i,
                        Ok(Err(e)) => {
                            error.get_or_insert(e);
                        }
                        Err(panic) => std::panic::resume_unwind(panic),
                    }
                }
                error.map_or(Ok(interrupted), Err)
            })
        })
    }

    /// One worker: looks at the study, claims the next trial it needs (if no other worker has
    /// started one since it looked), runs it, until the phase is over. Trials whose worker
    /// stopped beating are marked FAIL/aborted on the way. Returns whether it was interrupted.
    async fn worker(
        &self,
        k: u32,
        phase: &Phase,
        seat: &mut Seat,
        progress: &mut dyn Progress,
    ) -> Result<bool, EngineError> {
        let me = serde_json::json!(worker_name(k));
        let mut optimizer = build_optimizer(self.exp, self.seed, self.budget, self.opts.optimizer, self.opts.variant);
        let mut grid = GridSearch {
            points: self.arms.iter().map(|a| (a.label.clone().unwrap_or_default(), a.params.clone())).collect(),
            per_point: self.per_setting,
        };
        let Seat { robot, clock } = seat;
        let mut consecutive_failures = 0;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(true);
            }
            if self.gave_up.load(Ordering::Relaxed) {
                return Ok(false);
            }
            // A robot that faulted (a real vehicle's lost link) waits until it can go on, before
            // the next trial is recorded; one that cannot stops the campaign, its history intact.
            if let Some(fault) = robot.fault() {
                tracing::warn!(%fault, "the robot faulted: waiting for it to recover before the next trial");
                robot.recover()?;
            }
            let gone = self.store.abort_stale_trials(self.study, Some(self.opts.grace())).await?;
            if !gone.is_empty() {
                progress.note(&format!(
                    "trial(s) {gone:?} stopped beating for over {:.0} s (their worker is gone): now FAIL/aborted",
                    self.opts.grace().as_secs_f64()
                ));
            }
            let asking = self.asking.lock().await;
            let history = self.store.trials(self.study).await?;
            let next = match phase {
                Phase::Learn => self.next_learning(&history, optimizer.as_mut(), &mut grid)?,
                Phase::Confirm { rec, pairs } => self.next_confirmation(&history, rec, *pairs),
            };
            let mut job = match next {
                Next::Run(job) => job,
                Next::Wait => {
                    drop(asking);
                    tokio::time::sleep(WAIT_POLL).await;
                    continue;
                }
                Next::Done => return Ok(false),
            };
            job.attrs.insert(WORKER_KEY.into(), me.clone());
            let task = self.tasks[job.arm.task];
            let setting = Setting::of(&self.exp.experiment.spec, task, &job.arm);
            let new = self.new_trial(&job, task, &setting, robot.backend().name());
            // Another worker started a trial since this one looked: look again.
            let Some(trial) = self.store.claim_trial(self.study, job.number, &new).await? else { continue };
            drop(asking);
            let outcome = self.run(trial, &job, &setting, robot.as_mut(), clock, progress).await?;
            if outcome.0 == Outcome::Interrupted {
                return Ok(true);
            }
            if outcome.1.state == TrialState::Fail {
                consecutive_failures += 1;
                if consecutive_failures >= self.opts.max_consecutive_failures {
                    return Err(EngineError::TooManyFailures {
                        count: consecutive_failures,
                        last: outcome.1.failure_reason.unwrap_or_default(),
                    });
                }
            } else {
                consecutive_failures = 0;
            }
        }
    }

    /// The next learning trial: none once the budget of COMPLETE trials is met, none to start
    /// while the trials RUNNING would meet it, else the optimiser's (or grid's, or the next
    /// setting's) choice from the history with the pending trials told as lies.
    fn next_learning(
        &self,
        history: &[TrialRecord],
        optimizer: &mut dyn Optimizer,
        grid: &mut GridSearch,
    ) -> Result<Next, EngineError> {
        let learning = learning_trials(history);
        if complete_count(&learning) >= self.budget {
            return Ok(Next::Done);
        }
        let (told, pending) = with_pending(&learning);
        if complete_count(&told) >= self.budget {
            return Ok(Next::Wait);
        }
        let number = history.len() as i64;
        let kind = self.exp.experiment.spec.kind;
        let (arm, params, mode, mut attrs) =
            choose(kind, &self.arms, &told, number, optimizer, grid, self.per_setting)?;
        if !pending.is_empty() {
            attrs.insert(PENDING_KEY.into(), serde_json::json!(pending));
        }
        Ok(Next::Run(Job { number, arm, params, mode, attrs, seed: trial_seed(self.seed, number) }))
    }

    /// The next confirmation episode: pair k is one at the recommendation and one at base speed,
    /// both on `confirm_seed(seed, k)`, run in order until each has a COMPLETE trial.
    fn next_confirmation(&self, history: &[TrialRecord], rec: &Recommendation, pairs: u32) -> Next {
        let task = &self.exp.task.spec;
        let base: Vec<(Axis, f64)> = task.speed.dimensions.iter().map(|a| (*a, task.speed.base)).collect();
        let arms = [
            Arm { label: Some(confirm::RECOMMENDED.into()), task: 0, variant: None, params: axes_of(&rec.params) },
            Arm { label: Some(confirm::BASE.into()), task: 0, variant: None, params: base },
        ];
        let mine: Vec<&TrialRecord> = confirmations_of(history, rec.trials_used).collect();
        let mut running = false;
        for k in 0..pairs {
            let seed = confirm_seed(self.seed, k);
            for arm in &arms {
                let has = |state| {
                    mine.iter().any(|t| t.state == state && t.variant == arm.label && t.seed == Some(seed as i64))
                };
                if has(TrialState::Complete) {
                    continue;
                }
                if has(TrialState::Running) {
                    running = true;
                    continue;
                }
                let attrs = BTreeMap::from([
                    ("confirm_pair".to_string(), serde_json::json!(k)),
                    (confirm::RECOMMENDATION_KEY.to_string(), serde_json::json!(rec.trials_used)),
                ]);
                let (number, params) = (history.len() as i64, arm.params.clone());
                return Next::Run(Job { number, arm: arm.clone(), params, mode: TrialMode::Confirm, attrs, seed });
            }
        }
        if running {
            Next::Wait
        } else {
            Next::Done
        }
    }

    /// What a job is recorded with when it is claimed.
    fn new_trial(&self, job: &Job, task: &Loaded<TaskSpec>, setting: &Setting<'_>, backend: &str) -> NewTrial {
        NewTrial {
            params: param_values(&job.params, &self.space),
            mode: job.mode,
            seed: job.seed as i64,
            backend: backend.into(),
            task_name: Some(task.spec.name.clone()),
            task_sha256: Some(task.sha256.clone()),
            policy_kind: Some(setting.policy_kind.clone()),
            checkpoint_sha256: setting.checkpoint_sha256.clone(),
            variant: job.arm.label.clone(),
            localisation: Some(self.robots.localisation().name().to_string()),
            system_attrs: {
                let mut attrs = trial_attrs(&job.attrs, job.mode);
                if let Some(d) = &setting.decoder {
                    attrs.insert(aquabot_store::query::DECODER_ATTR.to_string(), serde_json::json!(d));
                }
                attrs
            },
        }
    }

    /// Runs a recorded trial's episode with its heartbeat and telemetry writer, and tells the store
    /// its outcome (one transaction). A setup error is recorded as the trial's failure, then returned.
    async fn run_trial<C: crate::core::clock::Clock>(
        &self,
        trial: aquabot_store::TrialRef,
        robot: &mut dyn aquabot_robot::Robot,
        clock: &mut C,
        plan: &EpisodePlan<'_>,
        task: &TaskSpec,
    ) -> Result<(EpisodeResult, TrialOutcome), EngineError> {
        let (store, stop, beat) = (self.store, self.stop, self.opts.heartbeat);
        let heartbeat = {
            let store = store.clone();
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(beat).await;
                    if store.heartbeat(trial).await.is_err() {
                        break;
                    }
                }
            })
        };
        let (mut sink, writer) = spawn_writer(store.clone(), trial, 4096, 256);
        let study = self.opts.study.as_deref().unwrap_or(&self.exp.experiment.spec.name);
        let mut recording = self.opts.recorders.as_ref().and_then(|r| match r.0.start(study, trial.number) {
            Ok(rec) => Some(rec),
            Err(e) => {
                tracing::warn!(trial = trial.number, "no recording: {e}");
                None
            }
        });
        // A recording shows what the robot's cameras saw.
        let with_cameras = recording.as_ref().map(|_| EpisodePlan {
            record_cameras: vec![aquabot_types::CameraId::Top, aquabot_types::CameraId::Front],
            ..plan.clone()
        });
        let recorder = recording.as_deref_mut().map(|r| r as &mut dyn crate::episode::EpisodeRecorder);
        let result =
            run_episode_with(robot, clock, with_cameras.as_ref().unwrap_or(plan), &mut sink, stop, recorder, None)
                .await;
        if let (Some(rec), Ok(r)) = (recording, &result) {
            if let Err(e) = rec.finish(r) {
                tracing::warn!(trial = trial.number, "recording not written: {e}");
            }
        }
        drop(sink);
        heartbeat.abort();
        let written = writer.await??;
        let result = match result {
            Ok(r) => r,
            Err(err) => {
                // A setup error: the trial never ran. Record why, then stop the campaign.
                let outcome = fail_outcome(format!("setup: {err}"));
                store.finish_trial(trial, &outcome).await?;
                return Err(err);
            }
        };
        let outcome = to_outcome(&result, task, written);
        match store.finish_trial(trial, &outcome).await {
            Ok(()) => Ok((result, outcome)),
            // Its heartbeat came late for the grace period (the process was stopped, the host
            // starved it) and another worker marked it FAIL/aborted: what it found is lost, the
            // campaign goes on.
            Err(aquabot_store::StoreError::NotRunning { state, .. }) => {
                tracing::warn!(trial = trial.number, %state, "the trial was marked aborted by another worker before it ended: its outcome is not recorded");
                Ok((result, fail_outcome("aborted".into())))
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Runs a claimed trial's episode and records its outcome.
    async fn run<C: crate::core::clock::Clock>(
        &self,
        trial: aquabot_store::TrialRef,
        job: &Job,
        setting: &Setting<'_>,
        robot: &mut dyn aquabot_robot::Robot,
        clock: &mut C,
        progress: &mut dyn Progress,
    ) -> Result<(Outcome, TrialOutcome), EngineError> {
        let task = self.tasks[job.arm.task];
        progress.trial_started(trial.number, &job.params);
        let plan = EpisodePlan {
            task: setting.task.as_ref().unwrap_or(&task.spec),
            task_dir: task.dir(),
            policy_override: setting.policy,
            gains: task.spec.speed.gains(&job.params),
            seed: job.seed,
            telemetry_hz: self.opts.telemetry_hz,
            record_cameras: Vec::new(),
            jaw_gauge: self.jaw_gauges[job.arm.task].as_ref(),
            operator: self.opts.operator.clone().map(|o| o.0),
        };
        let (result, outcome) = self.run_trial(trial, robot, clock, &plan, &task.spec).await?;
        progress.trial_finished(&TrialReport::of(trial.number, job.mode, &job.arm, &job.params, &outcome));
        Ok((result.outcome, outcome))
    }
}

/// What a trial of one setting runs: its task (only some categories' objects, for a variant
/// that keeps only those), the policy replacing the task's, and which weights act.
struct Setting<'e> {
    task: Option<TaskSpec>,
    policy: Option<&'e aquabot_spec::task::Policy>,
    policy_kind: String,
    /// The checkpoint's SHA-256, recorded with the trial.
    checkpoint_sha256: Option<String>,
    /// A `bc` checkpoint's decoder (`aquabot:decoder`, read by the report's tables).
    decoder: Option<String>,
}

impl<'e> Setting<'e> {
    fn of(e: &'e aquabot_spec::ExperimentSpec, task: &'e Loaded<TaskSpec>, arm: &Arm) -> Self {
        let variant = arm.variant.and_then(|i| e.variants.as_ref().and_then(|v| v.get(i)));
        let filtered = variant.and_then(|v| v.categories.as_ref()).map(|cats| {
            let mut t = task.spec.clone();
            t.scene.objects.retain(|o| cats.contains(&o.category_name()));
            t
        });
        let policy = match (variant, arm.task) {
            (Some(v), _) => v.policy.as_ref().or(e.policy.as_ref()),
            // The experiment's policy replaces its own task's, not a transfer task's.
            (None, 0) => e.policy.as_ref(),
            (None, _) => None,
        };
        let spec = policy.unwrap_or(&task.spec.policy);
        let (checkpoint_sha256, decoder) = match spec {
            aquabot_spec::task::Policy::Bc { checkpoint, .. } => {
                let path = task.resolve(checkpoint);
                (aquabot_spec::sha256_file(&path).ok(), crate::policies::checkpoint::bc_decoder(&path))
            }
            _ => (None, None),
        };
        Setting { task: filtered, policy, policy_kind: spec.kind().to_string(), checkpoint_sha256, decoder }
    }
}

/// The study (created on the first run, with its specs and budget), and the trials an earlier
/// process left RUNNING, now FAIL/aborted: every one when this process owns the study (`aquabot
/// run`), those whose heartbeat stopped when it joins other workers (`aquabot worker`).
async fn open_study<S: TrialStore>(
    exp: &LoadedExperiment,
    store: &S,
    name: &str,
    budget: u64,
    opts: &RunOptions,
    progress: &mut dyn Progress,
) -> Result<(aquabot_store::StudyId, Vec<i64>), EngineError> {
    let e = &exp.experiment.spec;
    let study = store
        .get_or_create_study(&NewStudy {
            name: name.to_string(),
            kind: e.kind.name().to_string(),
            experiment: Some(spec_text("experiment", &exp.experiment)),
            task: Some(spec_text("task", &exp.task)),
            episode_budget: Some(budget as i64),
            user_attrs: BTreeMap::from([
                ("aquabot:kind".to_string(), serde_json::json!(e.kind.name())),
                ("aquabot:task".to_string(), serde_json::json!(exp.task.spec.name)),
            ]),
        })
        .await?;
    let aborted = store.abort_stale_trials(study, opts.join.then(|| opts.grace())).await?;
    if !aborted.is_empty() {
        progress.note(&format!(
            "resumed: trial(s) {aborted:?} were left RUNNING by an earlier process and are now FAIL/aborted"
        ));
    }
    Ok((study, aborted))
}

/// The next trial's setting, its params, its mode, and how they were chosen.
type Choice = (Arm, Vec<(Axis, f64)>, TrialMode, BTreeMap<String, serde_json::Value>);

/// The next trial's setting, params, mode and how they were chosen: the optimiser's suggestion
/// (self-learning), the next grid point (sweeps), or the first setting short of its episodes.
fn choose(
    kind: ExperimentKind,
    arms: &[Arm],
    history: &[TrialRecord],
    number: i64,
    optimizer: &mut dyn Optimizer,
    grid: &mut GridSearch,
    per_setting: u64,
) -> Result<Choice, EngineError> {
    if kind == ExperimentKind::SelfLearning {
        let s = optimizer.suggest(history, number)?;
        return Ok((arms[0].clone(), s.params, s.mode, s.attrs));
    }
    if kind == ExperimentKind::Sweep {
        let s = grid.suggest(history, number)?;
        let label = s.attrs.get("grid_point").and_then(|v| v.as_str()).unwrap_or_default().to_string();
        let arm = arms
            .iter()
            .find(|a| a.label.as_deref() == Some(label.as_str()))
            .cloned()
            .ok_or_else(|| ExperimentError::UnknownGridPoint(label.clone()))?;
        return Ok((arm, s.params, s.mode, s.attrs));
    }
    let arm = arms
        .iter()
        .find(|a| {
            (history.iter().filter(|t| t.state == TrialState::Complete && arm_label_matches(t, a)).count() as u64)
                < per_setting
        })
        .cloned()
        .ok_or(ExperimentError::NoSettingLeft)?;
    let p = arm.params.clone();
    Ok((arm, p, TrialMode::Eval, BTreeMap::new()))
}

impl TrialReport {
    fn of(number: i64, mode: TrialMode, arm: &Arm, params: &[(Axis, f64)], outcome: &TrialOutcome) -> Self {
        TrialReport {
            number,
            mode,
            arm: arm.label.clone(),
            params: params.to_vec(),
            state: outcome.state,
            success: outcome.success,
            completion_time_s: outcome.completion_time_s,
            value: outcome.value,
            failure_reason: outcome.failure_reason.clone(),
        }
    }
}

fn fail_outcome(reason: String) -> TrialOutcome {
    TrialOutcome {
        state: TrialState::Fail,
        value: None,
        success: false,
        completion_time_s: None,
        failure_reason: Some(reason),
        episode_duration_s: None,
        events: Vec::new(),
        telemetry: Vec::new(),
        user_attrs: BTreeMap::new(),
    }
}

/// COMPLETE for every episode that reached an outcome the optimiser should learn from (success,
/// timeout, a fault the params caused); FAIL for trials that could not be judged (reset failure,
/// interruption).
pub fn to_outcome(r: &EpisodeResult, task: &TaskSpec, telemetry_rows: u64) -> TrialOutcome {
    let judged = matches!(r.outcome, Outcome::Success | Outcome::Failure | Outcome::Fault);
    let mut user_attrs = BTreeMap::from([
        ("reset_attempts".to_string(), serde_json::json!(r.reset_attempts)),
        ("telemetry_rows".to_string(), serde_json::json!(telemetry_rows)),
    ]);
    if r.telemetry_dropped > 0 {
        user_attrs.insert("telemetry_dropped".into(), serde_json::json!(r.telemetry_dropped));
    }
    TrialOutcome {
        state: if judged { TrialState::Complete } else { TrialState::Fail },
        value: if judged { Some(r.value(&task.reward)) } else { None },
        success: r.success(),
        completion_time_s: r.completion_time_s,
        failure_reason: r.failure_reason.clone(),
        episode_duration_s: Some(r.duration_s),
        events: r.events.clone(),
        telemetry: Vec::new(),
        user_attrs,
    }
}

fn summarize(
    study: String,
    kind: ExperimentKind,
    budget: u64,
    history: &[TrialRecord],
    arms: &[Arm],
    aborted: Vec<i64>,
    interrupted: bool,
) -> CampaignSummary {
    let complete: Vec<&TrialRecord> = history.iter().filter(|t| t.state == TrialState::Complete).collect();
    let arm_summaries = arms
        .iter()
        .map(|arm| {
            let mine: Vec<&TrialRecord> = complete
                .iter()
                .copied()
                .filter(|t| kind == ExperimentKind::SelfLearning || arm_label_matches(t, arm))
                .collect();
            ArmSummary::of(arm.label.clone().unwrap_or_else(|| "all".into()), &mine)
        })
        .collect();
    CampaignSummary {
        study,
        kind,
        budget,
        complete: complete.len() as u64,
        failed: history.iter().filter(|t| t.state == TrialState::Fail).count() as u64,
        aborted_on_resume: aborted,
        interrupted,
        arms: arm_summaries,
        recommendation: None,
        confirmation: None,
    }
}
