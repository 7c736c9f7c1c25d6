//! `aquabot run` (campaigns) and `aquabot episode` (one episode, outside any campaign). Both
//! binaries run them: the light one where the specs need neither libtorch nor OpenCV (the
//! scripted expert on the plain simulator), handing the rest to the binary that loads what they
//! need.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::cli::{Binary, CliError, CliResult, Command, Tier};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};

use aquabot_engine::clock::RobotClock;
use aquabot_engine::episode::{run_episode, run_episode_with, EpisodePlan};
use aquabot_engine::workflows::campaign::{
    run_campaign, CampaignSummary, OperatorHandle, Progress, RunOptions, TrialReport,
};
use aquabot_robot::{CameraId, RobotRequest};
use aquabot_spec::Axis;
use aquabot_store::{AnyStore, TelemetryRow};

/// The progress bar: trial k/N, last and best time, the current speed vector, success rate.
struct Bar {
    bar: ProgressBar,
    best: Option<f64>,
    done: u64,
    successes: u64,
}

impl Progress for Bar {
    fn begin(&mut self, study: &str, budget: u64, complete: u64) {
        self.bar.set_length(budget);
        self.bar.set_position(complete);
        self.bar.set_prefix(study.to_string());
    }
    fn trial_started(&mut self, number: i64, params: &[(Axis, f64)]) {
        let v: Vec<String> = params.iter().map(|(a, x)| format!("{a} {x:.2}")).collect();
        self.bar.set_message(format!("trial {number}: [{}]", v.join(", ")));
    }
    fn trial_finished(&mut self, r: &TrialReport) {
        if r.state == aquabot_store::TrialState::Complete {
            self.bar.inc(1);
            self.done += 1;
            if r.success {
                self.successes += 1;
                if let Some(t) = r.completion_time_s {
                    self.best = Some(self.best.map_or(t, |b: f64| b.min(t)));
                }
            }
        }
        let last = match (r.success, r.completion_time_s) {
            (true, Some(t)) => format!("{t:.2} s"),
            _ => format!("failed ({})", r.failure_reason.as_deref().unwrap_or("?")),
        };
        let rate = if self.done > 0 { 100.0 * self.successes as f64 / self.done as f64 } else { 0.0 };
        super::bar_line(
            &self.bar,
            format!(
                "trial {:>4} {:<8} {}  last {}  best {}  success {:.0}%",
                r.number,
                r.mode.as_str(),
                r.arm.as_deref().unwrap_or(""),
                last,
                self.best.map_or("-".into(), |b| format!("{b:.2} s")),
                rate
            ),
        );
    }
    fn note(&mut self, message: &str) {
        super::bar_line(&self.bar, message.to_string());
    }
}

/// The arguments of `aquabot run` and `aquabot worker`.
#[derive(clap::Args, Debug, Clone)]
pub struct CampaignArgs {
    pub experiment: PathBuf,
    /// The store (default: the experiment's `store`).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Overrides the experiment's `episodes`.
    #[arg(long)]
    pub episodes: Option<u32>,
    /// Overrides the experiment's `seed` (every worker of a study must use the same).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run the simulator at most this many times faster than real time.
    #[arg(long)]
    pub pace: Option<f64>,
    /// Where the simulated robot's pose comes from (default: the experiment's rig, else
    /// `emulated`): `cameras` runs the pool-camera pipeline on rendered views.
    #[arg(long, value_parser = ["cameras", "emulated"])]
    pub localisation: Option<String>,
    /// self_learning: overrides the experiment's optimiser (comparisons against outside
    /// anchors; the Optuna samplers run in the project venv's Python).
    #[arg(long, value_parser = ["surrogate", "random", "optuna_tpe", "optuna_gp", "optuna_gp_constrained", "optuna_cmaes"])]
    pub optimizer: Option<String>,
    /// self_learning: overrides the surrogate's variant.
    #[arg(long, value_parser = ["failure_aware", "aquabot", "paper", "authors_code"])]
    pub variant: Option<String>,
    /// Overrides the study name (several methods or seeds in one store).
    #[arg(long)]
    pub study: Option<String>,
    /// self_learning: overrides the experiment's `confirm.episodes` (0: no confirmation).
    #[arg(long)]
    pub confirm: Option<u32>,
    /// Episodes run at once by this process, each worker with its own robot from the rig.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub workers: u32,
    /// Seconds between a RUNNING trial's heartbeats in the store.
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = positive_seconds)]
    pub heartbeat_interval: f64,
    /// Seconds a RUNNING trial may go without a heartbeat before a worker marks it FAIL/aborted
    /// (default: twice the heartbeat interval, as Optuna's).
    #[arg(long, value_name = "S", value_parser = positive_seconds)]
    pub grace_period: Option<f64>,
    /// Record every trial this process runs for Rerun's viewer, one file per trial:
    /// DIR/<study>/trial-<number>.rrd (frames, poses, commands, events).
    #[arg(long, value_name = "DIR")]
    pub rerun_dir: Option<PathBuf>,
}

/// A clap-checked name as the enum serde spells the same way.
fn named<T: serde::de::DeserializeOwned>(v: &Option<String>) -> Option<T> {
    v.as_ref().and_then(|o| serde_json::from_value(serde_json::json!(o)).ok())
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v < 1e6 => Ok(v),
        _ => Err(format!("`{s}` is not a number of seconds above 0")),
    }
}

impl CampaignArgs {
    /// The options of the engine these arguments ask for (clap has checked the names; serde
    /// spells the enums the same way). `join`: `aquabot worker`.
    fn options(&self, join: bool) -> RunOptions {
        RunOptions {
            episodes: self.episodes,
            seed: self.seed,
            pace: self.pace,
            optimizer: named(&self.optimizer),
            variant: named(&self.variant),
            study: self.study.clone(),
            confirm: self.confirm,
            workers: self.workers,
            join,
            heartbeat: std::time::Duration::from_secs_f64(self.heartbeat_interval),
            grace: self.grace_period.map(std::time::Duration::from_secs_f64),
            recorders: self.rerun_dir.as_ref().map(|dir| {
                aquabot_engine::workflows::campaign::RecordersHandle(Arc::new(aquabot_recording::RerunDir::new(dir)))
            }),
            ..RunOptions::default()
        }
    }

    fn localisation(&self) -> Option<aquabot_spec::rig::LocalisationMode> {
        use aquabot_spec::rig::LocalisationMode as Localisation;
        self.localisation.as_ref().map(|l| if l == "cameras" { Localisation::Cameras } else { Localisation::Emulated })
    }
}

/// The robots of `rig` with `request` on top, where this binary can run what the specs need
/// (`specs_need`); else the tier that can.
fn robots_here(
    bin: &Binary,
    specs_need: Option<aquabot_spec::task::NativeNeed>,
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    request: &RobotRequest,
) -> Result<Result<Box<dyn aquabot_robot::RobotFactory>, Tier>, CliError> {
    let needs = Tier::for_need(specs_need.as_ref());
    if needs > bin.tier {
        tracing::debug!("{}: handed to {needs:?}", specs_need.map(|n| n.why).unwrap_or_default());
        return Ok(Err(needs));
    }
    Ok((bin.robots)(rig, request)?.ok_or(Tier::Vision))
}

pub fn run(cmd: Command, bin: &Binary) -> CliResult {
    let (args, join) = match &cmd {
        Command::Run(args) => (args.clone(), false),
        Command::Worker(args) => (args.clone(), true),
        _ => return (bin.rest)(cmd),
    };
    let exp = match aquabot_spec::load_experiment(&args.experiment) {
        Ok(e) => e,
        Err(e) => {
            return Err(CliError::BadInput(e.to_string()));
        }
    };
    let request = RobotRequest { localisation: args.localisation(), ..RobotRequest::default() };
    let robots = match robots_here(bin, exp.native_need(), exp.rig.as_ref(), &request)? {
        Ok(robots) => robots,
        Err(needs) => return super::exec(needs),
    };
    let rt = super::runtime_or_fail()?;
    let db = args.db.clone().unwrap_or_else(|| exp.store_path());
    let opts = args.options(join);
    let stop = Arc::new(AtomicBool::new(false));
    rt.block_on(async {
        let store = AnyStore::open(&db).await.map_err(CliError::from_store)?;
        let is_file = matches!(store, AnyStore::Sqlite(_));
        {
            let stop = stop.clone();
            tokio::spawn(async move {
                if tokio::signal::ctrl_c().await.is_ok() {
                    eprintln!("\ninterrupted: aborting the current trial, then exiting");
                    stop.store(true, Ordering::Relaxed);
                }
            });
        }
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let person = super::operator::Terminal { bar: Some(bar.clone()) };
        let opts = RunOptions { operator: Some(OperatorHandle(Arc::new(person))), ..opts };
        let mut progress = Bar { bar, best: None, done: 0, successes: 0 };
        let result = run_campaign(&exp, &store, robots.as_ref(), &opts, &mut progress, stop.clone()).await;
        progress.bar.finish_and_clear();
        store.close().await;
        match result {
            Ok(summary) => {
                print_summary(&summary, &db);
                // The curve is drawn beside a store file (a report reads a database the same way).
                if summary.kind == aquabot_spec::ExperimentKind::SelfLearning && is_file {
                    learning_curve_png(&db, &summary.study).await;
                }
                if summary.interrupted {
                    Err(CliError::Failed(
                        "stopped before the budget was met; run the same command again to carry on".into(),
                    ))
                } else {
                    Ok(ExitCode::SUCCESS)
                }
            }
            // The store's trouble names its file.
            Err(aquabot_engine::EngineError::Store(e)) => {
                Err(CliError::Failed(format!("error: {}: {e}", db.display())))
            }
            Err(e) => Err(CliError::failed(e)),
        }
    })
}

/// Writes `<study>_learning_curve.png` beside the store, with the reference lines `aquabot
/// report` draws (single-setting evaluate studies of the same task at base speed).
async fn learning_curve_png(db: &Path, study: &str) {
    let out = db.parent().unwrap_or(Path::new(".")).join(format!("{study}_learning_curve.png"));
    let drawn = aquabot_report::load(db).await.and_then(|report| {
        let picked = report.select(&[study.to_string()])?;
        picked.iter().try_for_each(|s| {
            aquabot_report::figures::study_learning_curve(&report, s, aquabot_report::DEFAULT_WINDOW, &out)
        })
    });
    match drawn {
        Ok(()) => println!("learning curve: {}", out.display()),
        Err(e) => eprintln!("warning: learning curve not drawn: {e}"),
    }
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.2}"))
}

pub fn print_summary(s: &CampaignSummary, db: &Path) {
    let mut t = comfy_table::Table::new();
    t.set_header(["setting", "complete", "success", "mean time (s)", "std (s)", "best (s)", "best params"]);
    for a in &s.arms {
        let params: Vec<String> = a.best_params.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
        t.add_row([
            a.arm.clone(),
            a.complete.to_string(),
            format!("{}/{}", a.successes, a.complete),
            fmt_opt(a.mean_time_s),
            fmt_opt(a.std_time_s),
            fmt_opt(a.best_time_s),
            params.join(", "),
        ]);
    }
    println!("{} ({}): {}/{} COMPLETE trials, {} FAIL", s.study, s.kind.name(), s.complete, s.budget, s.failed);
    println!("{t}");
    if let Some(r) = &s.recommendation {
        let params: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v:.2}")).collect();
        println!(
            "recommended (from {} trials): {}  predicted {} s expected, success {}, {} s when it succeeds",
            r.trials_used,
            params.join(","),
            fmt_opt(r.predicted_value),
            fmt_opt(r.predicted_success),
            fmt_opt(r.predicted_time_s)
        );
    }
    if let Some(c) = &s.confirmation {
        let mut t = comfy_table::Table::new();
        t.set_header(["confirmation", "success", "mean time (s)", "std (s)"]);
        for a in [&c.recommended, &c.base] {
            t.add_row([
                a.arm.clone(),
                format!("{}/{}", a.successes, a.complete),
                fmt_opt(a.mean_time_s),
                fmt_opt(a.std_time_s),
            ]);
        }
        println!("{t}");
        if let (Some(r), Some(b)) = (c.recommended.mean_time_s, c.base.mean_time_s) {
            println!(
                "the recommendation is {:.0} % faster than base speed (mean time of successes)",
                100.0 * (1.0 - r / b)
            );
        }
    }
    println!(
        "store: {} (query with `aquabot sql --db {} \"SELECT * FROM trial_summary\"`)",
        db.display(),
        db.display()
    );
}

pub struct EpisodeArgs {
    pub task: PathBuf,
    pub params: Vec<(Axis, f64)>,
    pub seed: u64,
    pub rig: Option<PathBuf>,
    pub json: bool,
}

/// Parses `surge=1.5,yaw=2`.
pub fn parse_params(s: &str) -> Result<Vec<(Axis, f64)>, String> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').ok_or_else(|| format!("`{p}`: expected AXIS=GAIN"))?;
            let axis = Axis::from_name(k.trim())
                .ok_or_else(|| format!("`{k}` is not an axis (surge, sway, heave, roll, pitch, yaw)"))?;
            let v: f64 = v.trim().parse().map_err(|_| format!("`{v}` is not a number"))?;
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{axis}: a gain must be > 0, got {v}"));
            }
            Ok((axis, v))
        })
        .collect()
}

pub fn episode(cmd: Command, bin: &Binary) -> CliResult {
    let Command::Episode { task, params, seed, rig, json, rerun } = &cmd else {
        return (bin.rest)(cmd);
    };
    let params = parse_params(params).map_err(|e| CliError::bad(format!("--params: {e}")))?;
    let args = EpisodeArgs { task: task.clone(), params, seed: *seed, rig: rig.clone(), json: *json };
    let mut recording = match rerun {
        Some(path) => Some((
            aquabot_recording::EpisodeRerun::create(path, &format!("aquabot episode {}", task.display()))
                .map_err(CliError::failed)?,
            path.clone(),
        )),
        None => None,
    };
    let task = aquabot_spec::load_task(&args.task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let rig = match &args.rig {
        Some(path) => {
            let rig = aquabot_spec::load_rig(path).map_err(|e| CliError::BadInput(e.to_string()))?;
            aquabot_spec::task_on_rig(&task, &rig, aquabot_spec::OnRig::Episode)
                .map_err(|e| CliError::BadInput(e.to_string()))?;
            Some(rig)
        }
        None => None,
    };
    for (a, _) in &args.params {
        if !task.spec.speed.dimensions.contains(a) {
            return Err(CliError::BadInput(format!(
                "error: --params: `{a}` is not a speed dimension of task `{}`",
                task.spec.name
            )));
        }
    }
    let robots = match robots_here(bin, task.spec.native_need(), rig.as_ref(), &RobotRequest::default())? {
        Ok(robots) => robots,
        Err(needs) => return super::exec(needs),
    };
    let rt = super::runtime_or_fail()?;
    let gains = task.spec.speed.gains(&args.params);
    let built = aquabot_engine::jaw_gauge(&task.spec, rig.as_ref(), robots.as_ref())
        .map_err(|e| e.to_string())
        .and_then(|gauge| Ok((robots.build().map_err(|e| e.to_string())?, gauge)));
    let (mut robot, jaw_gauge) = match built {
        Ok(b) => b,
        Err(e) => {
            return Err(CliError::failed(e));
        }
    };
    let plan = EpisodePlan {
        task: &task.spec,
        task_dir: task.dir(),
        policy_override: None,
        gains,
        seed: args.seed,
        telemetry_hz: 10.0,
        // A recording shows what the robot's cameras saw.
        record_cameras: if recording.is_some() { vec![CameraId::Top, CameraId::Front] } else { Vec::new() },
        jaw_gauge: jaw_gauge.as_ref(),
        operator: Some(crate::cli::terminal_operator()),
    };
    // The simulator in-process runs as fast as it can; a vehicle runs on the wall clock.
    let mut clock = RobotClock::for_robots(robots.time_base(), None);
    let mut telemetry: Vec<TelemetryRow> = Vec::new();
    let result = rt.block_on(async {
        let stop = Arc::new(AtomicBool::new(false));
        let on_ctrl_c = {
            let stop = stop.clone();
            tokio::spawn(async move {
                if tokio::signal::ctrl_c().await.is_ok() {
                    eprintln!("\ninterrupted: aborting the episode");
                    stop.store(true, Ordering::Relaxed);
                }
            })
        };
        let recorder = recording.as_mut().map(|(r, _)| r as &mut dyn aquabot_engine::episode::EpisodeRecorder);
        let result = run_episode_with(robot.as_mut(), &mut clock, &plan, &mut telemetry, &stop, recorder, None).await;
        on_ctrl_c.abort();
        result
    });
    // A vehicle disarms when its robot is dropped, before the result is printed.
    drop(robot);
    let r = result.map_err(CliError::failed)?;
    if let Some((rec, path)) = recording {
        rec.finish(&r.events).map_err(CliError::failed)?;
        if !args.json {
            println!("recording: {} (open it with `rerun {}`)", path.display(), path.display());
        }
    }
    print_episode(&task.spec, args.seed, &r, telemetry.len(), args.json);
    if r.success() {
        Ok(ExitCode::SUCCESS)
    } else {
        Err(CliError::CheckFailed)
    }
}

/// An episode's result: one JSON object, or a summary and its events.
fn print_episode(
    task: &aquabot_spec::TaskSpec,
    seed: u64,
    r: &aquabot_engine::episode::EpisodeResult,
    telemetry_rows: usize,
    json: bool,
) {
    let value = r.value(&task.reward);
    if json {
        let events: Vec<_> =
            r.events.iter().map(|e| serde_json::json!({"t_s": e.t_s, "kind": e.kind, "detail": e.detail})).collect();
        println!(
            "{}",
            serde_json::json!({
                "task": task.name, "seed": seed, "success": r.success(),
                "outcome": format!("{:?}", r.outcome).to_lowercase(),
                "completion_time_s": r.completion_time_s, "value": value,
                "failure_reason": r.failure_reason, "duration_s": r.duration_s,
                "reset_attempts": r.reset_attempts, "telemetry_rows": telemetry_rows, "events": events,
            })
        );
    } else {
        println!("task {} seed {}: {:?}", task.name, seed, r.outcome);
        match r.completion_time_s {
            Some(t) => println!("completion time {t:.2} s (value {value:.2})"),
            None => println!("failed: {} (value {value:.2})", r.failure_reason.as_deref().unwrap_or("?")),
        }
        for e in &r.events {
            println!("  {:>7.2} s  {:<16} {}", e.t_s, e.kind, e.detail);
        }
    }
}

/// `aquabot validate --try N`: N episodes (seeds 1..=N) of each task's reset and demonstrator
/// (`training.demonstrator`, else its policy) on the simulator in-process, each reported with
/// what failed: the reset step (index and kind) or the stage, and the reason. Exit 1 when any
/// episode failed.
pub fn try_tasks(tasks: &[PathBuf], n: u32, bin: &Binary) -> CliResult {
    let mut failed_tasks = 0usize;
    let rt = super::runtime_or_fail()?;
    for path in tasks {
        let loaded = aquabot_spec::load_task(path).map_err(|e| CliError::BadInput(e.to_string()))?;
        let mut spec = loaded.spec.clone();
        spec.policy = loaded.spec.demonstrator().clone();
        let robots = match robots_here(bin, spec.native_need(), None, &RobotRequest::default())? {
            Ok(robots) => robots,
            Err(needs) => return super::exec(needs),
        };
        let jaw_gauge = aquabot_engine::jaw_gauge(&spec, None, robots.as_ref()).map_err(CliError::failed)?;
        println!("try  {} ({} episodes, policy {}):", path.display(), n, spec.policy.kind());
        let mut failures: Vec<String> = Vec::new();
        for seed in 1..=u64::from(n) {
            let mut robot = robots.build().map_err(CliError::failed)?;
            let plan = EpisodePlan {
                task: &spec,
                task_dir: loaded.dir(),
                policy_override: None,
                gains: spec.speed.gains(&[]),
                seed,
                telemetry_hz: 10.0,
                record_cameras: Vec::new(),
                jaw_gauge: jaw_gauge.as_ref(),
                operator: None,
            };
            let stop = AtomicBool::new(false);
            let mut clock = RobotClock::for_robots(robots.time_base(), None);
            let mut telemetry: Vec<TelemetryRow> = Vec::new();
            let r = rt.block_on(run_episode(robot.as_mut(), &mut clock, &plan, &mut telemetry, &stop));
            let r = r.map_err(CliError::failed)?;
            if r.success() {
                println!("  seed {seed}: ok, {:.2} s", r.completion_time_s.unwrap_or(f64::NAN));
            } else {
                let place = failed_part(&r);
                println!("  seed {seed}: {place}: {}", r.failure_reason.as_deref().unwrap_or("?"));
                failures.push(place);
            }
        }
        if failures.is_empty() {
            println!("  all {n} succeeded");
        } else {
            failed_tasks += 1;
            let mut counts: Vec<(String, usize)> = Vec::new();
            for f in failures {
                match counts.iter_mut().find(|(p, _)| *p == f) {
                    Some((_, c)) => *c += 1,
                    None => counts.push((f, 1)),
                }
            }
            let said: Vec<String> = counts.iter().map(|(p, c)| format!("{p} ({c} of {n})")).collect();
            println!("  failed: {}", said.join(", "));
        }
    }
    if failed_tasks > 0 {
        Err(CliError::CheckFailed)
    } else {
        Ok(ExitCode::SUCCESS)
    }
}

/// Where a failed episode failed, from its events: the reset step that was running (its index
/// and kind) when the reset failed, else the stage that was running.
fn failed_part(r: &aquabot_engine::episode::EpisodeResult) -> String {
    let last = |kind: &str| r.events.iter().rev().find(|e| e.kind == kind);
    if r.outcome == aquabot_engine::episode::Outcome::ResetFailed {
        return match last("reset_step") {
            Some(e) => format!("reset.steps[{}] ({})", e.detail["index"], e.detail["kind"].as_str().unwrap_or("?")),
            None => "reset".to_string(),
        };
    }
    match last("stage_start") {
        Some(e) => format!("stage `{}`", e.detail["stage"].as_str().unwrap_or("?")),
        None => "episode".to_string(),
    }
}
