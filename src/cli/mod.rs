//! The `aquabot` command line: argument parsing, output formatting and exit codes.
//!
//! Exit codes: 0 success, 1 a failed run or check, 2 bad input (a spec error, a refused query).
//! Logic lives in the library crates; this module only wires it to the terminal.
//!
//! Three binaries share it ([`Tier`]). `aquabot` runs the commands that need neither libtorch
//! nor OpenCV itself, so they start in milliseconds: validate, schema, sql, report, ask, tell,
//! and `run` and `episode` where the specs need neither (the scripted expert on the plain
//! simulator). It hands the commands that need OpenCV alone (the simulator's tools, calibration,
//! teleoperation, demonstrations, campaigns on cameras or a vehicle) to `aquabot-vision`
//! (`src/vision`), and those that need libtorch to `aquabot-full` (`src/full`), by `exec`: same
//! process, same arguments, same exit code.

mod ask_cmd;
mod dataset_cmd;
mod doors;
mod operator;
mod report_cmd;
mod run_cmd;
mod sql;

pub(crate) use operator::terminal_operator;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code for a failed run or check.
pub const EXIT_FAILED: u8 = 1;
/// Exit code for bad input.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Why a command did not succeed: what stderr says, and so which exit code it ends with. The
/// codes are given here and nowhere else.
#[derive(Debug)]
pub(crate) enum CliError {
    /// Bad input (a spec error, a refused query, a missing study): exit 2. Printed as it is.
    BadInput(String),
    /// A failed run or check: exit 1. Printed as it is.
    Failed(String),
    /// A check or an episode that failed, having said so on stdout or stderr already: exit 1.
    CheckFailed,
}

impl CliError {
    /// `error: {e}`, exit 2.
    pub(crate) fn bad(e: impl std::fmt::Display) -> Self {
        CliError::BadInput(format!("error: {e}"))
    }
    /// `error: {e}`, exit 1.
    pub(crate) fn failed(e: impl std::fmt::Display) -> Self {
        CliError::Failed(format!("error: {e}"))
    }
    /// A store's error: bad input where the file given is the wrong one (a dataset, a newer
    /// AquaBot's store), a failed run otherwise.
    pub(crate) fn from_store(e: aquabot_store::StoreError) -> Self {
        if e.is_wrong_file() {
            CliError::bad(e)
        } else {
            CliError::failed(e)
        }
    }
    /// Prints the message (if not told already) and gives the exit code.
    pub(crate) fn report(self) -> ExitCode {
        let (message, code) = match self {
            CliError::BadInput(m) => (Some(m), EXIT_BAD_INPUT),
            CliError::Failed(m) => (Some(m), EXIT_FAILED),
            CliError::CheckFailed => (None, EXIT_FAILED),
        };
        if let Some(m) = message {
            eprintln!("{m}");
        }
        ExitCode::from(code)
    }
}

/// What a command returns: success (0, or the code a handed-over command ended with), or why not.
pub(crate) type CliResult = Result<ExitCode, CliError>;

#[derive(Parser, Debug)]
#[command(
    name = "aquabot",
    version,
    about = "Self-improving underwater manipulation: tasks, campaigns and the trial history"
)]
pub(crate) struct Cli {
    /// Log as JSON lines instead of human-readable text (filter with RUST_LOG, e.g. RUST_LOG=debug).
    #[arg(long, global = true)]
    log_json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Check task and experiment specs (and the tasks experiments reference); writes nothing.
    Validate {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Also run N episodes of each task's reset and demonstrator on the simulator and
        /// report what fails (reset step, stage, reason): a new task's reachability in seconds.
        #[arg(long = "try", value_name = "N")]
        tries: Option<u32>,
    },
    /// Write the JSON Schemas of the spec kinds (task, experiment and rig .schema.json).
    Schema {
        #[arg(long, default_value = "schema")]
        out: PathBuf,
        /// Exit 1 if the files in OUT differ from what this build generates (writes nothing).
        #[arg(long)]
        check: bool,
    },
    /// Run one SQL statement read-only against a store and print the result.
    Sql {
        #[arg(long)]
        db: PathBuf,
        query: String,
        /// CSV instead of a table.
        #[arg(long)]
        csv: bool,
    },
    /// Tables I-V and Figs. 5-6 from a store alone: report.md, PNG and SVG figures, tables printed.
    #[command(long_about = report_cmd::LONG_ABOUT)]
    Report(report_cmd::ReportArgs),
    /// Run (or resume) a campaign: every trial is recorded in the store. This process owns the
    /// study: trials an earlier run left RUNNING are marked FAIL/aborted when it starts.
    Run(run_cmd::CampaignArgs),
    /// Join a campaign's study as one more worker (another process or machine on the same
    /// store): trials RUNNING elsewhere are left to their workers until their heartbeat stops.
    Worker(run_cmd::CampaignArgs),
    /// Run one episode of a task outside any campaign and print its result.
    Episode {
        task: PathBuf,
        /// Speed gains, e.g. surge=1.5,yaw=2 (others: the task's base).
        #[arg(long, default_value = "")]
        params: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The rig whose robot runs it (default: the simulator in-process), e.g.
        /// rigs/sim_mavlink.yaml for a vehicle over MAVLink.
        #[arg(long)]
        rig: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        /// Record the episode for Rerun's viewer (`rerun FILE.rrd`): camera frames, poses,
        /// the action and speed gains, the gripper and every event on the `sim` timeline.
        #[arg(long)]
        rerun: Option<PathBuf>,
    },
    /// Ask the study's optimiser for the next params; records a RUNNING trial (ask and tell).
    Ask {
        #[arg(long)]
        db: PathBuf,
        #[arg(long)]
        study: String,
        /// The self_learning experiment whose settings a new study takes.
        #[arg(long)]
        experiment: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Complete a trial that `ask` started, with its value or as failed.
    Tell {
        #[arg(long)]
        db: PathBuf,
        #[arg(long)]
        study: String,
        #[arg(long)]
        trial: i64,
        #[arg(long)]
        value: Option<f64>,
        /// The episode failed, for this reason (value: --value, else the task's failure value).
        #[arg(long)]
        failed: Option<String>,
    },
    /// Demonstration datasets: collect from the scripted expert, list, show, replay.
    Demos {
        #[command(subcommand)]
        command: DemosCommand,
    },
    /// Drive the simulator in real time with a gamepad or the keyboard and record demonstrations.
    Teleop {
        #[arg(long)]
        task: PathBuf,
        /// The dataset file (created if missing; saved episodes are added to it).
        #[arg(long)]
        out: PathBuf,
        /// The first episode's seed (episode k uses the same scene as `demos collect --seed`).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// gamepad, keyboard or script:FILE (default: a gamepad if one is connected, else the keyboard).
        #[arg(long)]
        input: Option<String>,
        /// Run the simulator at most this many times faster than real time.
        #[arg(long, default_value_t = 1.0)]
        pace: f64,
        /// Drive the robot this rig names (default: the embedded simulator); a real vehicle's
        /// rig must stream its top and front cameras.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// The pilot's screen: `window` shows the top and front cameras live with the status
        /// (OpenCV's window), `none` the status line alone; `auto`: a window where there is a
        /// display.
        #[arg(long, default_value = "auto", value_parser = ["auto", "window", "none"])]
        view: String,
    },
    /// Train a behaviour-cloning policy on a demonstration dataset.
    Train(TrainArgs),
    /// Report the native back ends this build links (libtorch, OpenCV, SQLite).
    Doctor,
    /// Simulator tools.
    Sim {
        #[command(subcommand)]
        command: SimCommand,
    },
    /// Trash sorting's object classifier: collect frames of held objects, train.
    Classifier {
        #[command(subcommand)]
        which: ClassifierCommand,
    },
    /// Rigs: open a rig's pool-camera streams and localise the marker in them.
    Rig {
        #[command(subcommand)]
        which: RigCommand,
    },
    /// Camera calibration, saved as OpenCV YAML that rig configs reference.
    Calibrate {
        #[command(subcommand)]
        which: CalibrateCommand,
    },
    /// Benchmarks: a human table, or with --json one JSON object whose keys are the figures.
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

/// `LOW:HIGH`, two gains with 0 < LOW <= HIGH.
fn parse_gain_range(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected LOW:HIGH, e.g. 0.5:3"))?;
    let num = |v: &str| v.trim().parse::<f64>().map_err(|_| format!("`{v}` is not a number"));
    let (lo, hi) = (num(lo)?, num(hi)?);
    if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
        return Err(format!("`{s}`: need 0 < LOW <= HIGH"));
    }
    Ok((lo, hi))
}

#[derive(Subcommand, Debug)]
pub(crate) enum DemosCommand {
    /// Record the task's scripted expert in the simulator (successful episodes are kept).
    Collect {
        #[arg(long)]
        task: PathBuf,
        /// Episodes to run (default: the task's `training.demos`).
        #[arg(long)]
        episodes: Option<u32>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The dataset file (default: runs/demos/<task>.db).
        #[arg(long)]
        out: Option<PathBuf>,
        /// DAgger: this BC checkpoint drives and the scripted expert labels each step; every
        /// episode is kept, failures included. Use a --seed other than the demonstrations'.
        #[arg(long)]
        dagger: Option<PathBuf>,
        /// With --dagger: end each stage after at most this many seconds.
        #[arg(long, requires = "dagger")]
        stage_timeout: Option<f64>,
        /// With --dagger: drive each episode at its own speed vector, every gain drawn from
        /// LOW:HIGH (e.g. 0.5:3, the self-learning box); the expert labels at base speed.
        #[arg(long, requires = "dagger", value_parser = parse_gain_range)]
        speed_gains: Option<(f64, f64)>,
        /// With --dagger, on a task whose scene draws one of several objects (`spawn: one_of`):
        /// draw each episode's object toward those the policy has failed on so far in this
        /// collection (weight: the failure rate's posterior mean, (failures + 1) / (episodes + 2)).
        #[arg(long, requires = "dagger")]
        focus_failures: bool,
        /// Scenes hold only the task's objects of these kinds (e.g. `--kind toy`), for more
        /// episodes of what a policy fails on.
        #[arg(long, value_delimiter = ',')]
        kind: Vec<String>,
        /// The robot this rig names (default: the embedded simulator). The scripted expert
        /// reads ground truth: a real vehicle's rig is refused (record with `aquabot teleop`).
        #[arg(long)]
        rig: Option<PathBuf>,
    },
    /// List a dataset's episodes.
    List {
        #[arg(long)]
        dataset: PathBuf,
    },
    /// Print an episode's steps; with --out, write its first and last frames as PNG; with
    /// --rerun, record it for Rerun's viewer (frames, pose, action, label, gripper).
    Show {
        #[arg(long)]
        dataset: PathBuf,
        #[arg(long)]
        episode: i64,
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        rerun: Option<PathBuf>,
    },
    /// Write the dataset in another format: `lerobot`, a LeRobot v3.0 folder that
    /// `LeRobotDataset(repo_id, root=OUT)` loads (each step a row, the JPEG frames as image
    /// features, what LeRobot has no field for as `aquabot.*` features).
    Export {
        #[arg(long)]
        dataset: PathBuf,
        #[arg(long, value_enum, default_value_t = DatasetFormat::Lerobot)]
        format: DatasetFormat,
        /// The folder to create (it must not exist).
        #[arg(long)]
        out: PathBuf,
        /// info.json's `robot_type`.
        #[arg(long, default_value = "aquabot_sim")]
        robot_type: String,
    },
    /// Read a dataset in another format (a LeRobot v3.0 folder, with image or video features)
    /// into a new dataset file, to train on here (video frames decoded with OpenCV's FFmpeg and
    /// kept as JPEG).
    Import {
        #[arg(long, value_enum, default_value_t = DatasetFormat::Lerobot)]
        format: DatasetFormat,
        /// The folder to read.
        dir: PathBuf,
        /// The dataset file to create (it must not exist).
        #[arg(long)]
        out: PathBuf,
    },
    /// Replay an episode's actions through the simulator from its seed and compare trajectories.
    Replay {
        #[arg(long)]
        dataset: PathBuf,
        #[arg(long)]
        episode: i64,
        #[arg(long)]
        task: PathBuf,
    },
}

/// The dataset formats `demos export` writes and `demos import` reads.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DatasetFormat {
    /// LeRobot's dataset v3.0 (lerobot 0.4).
    Lerobot,
}

#[derive(Subcommand, Debug)]
pub(crate) enum ClassifierCommand {
    /// Front-camera frames of held objects in the simulator, labelled with their category, as an
    /// image folder (`OUT/<category>/<object>_<seed>_<k>.png`).
    Collect {
        #[arg(long)]
        task: PathBuf,
        /// Episodes: one held object each (spawn one_of: the object the seed draws).
        #[arg(long, default_value_t = 180)]
        episodes: usize,
        /// Frames per episode (5 Hz, the robot hovering and turning).
        #[arg(long, default_value_t = 12)]
        frames: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// The robot this rig names (default: the embedded simulator). Labels come from the
        /// simulator's knowledge of the held object: a real vehicle's rig is refused.
        #[arg(long)]
        rig: Option<PathBuf>,
    },
    /// Train the classifier on an image folder; the best held-out epoch is kept.
    Train {
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 15)]
        epochs: usize,
        #[arg(long, default_value_t = 0)]
        seed: i64,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
pub(crate) enum RigCommand {
    /// Open both pool cameras' sources (devices, URLs, files), read them for --seconds and
    /// localise the rig's marker with the rig's calibrations: frames, drops, latency, fixes.
    Check {
        rig: PathBuf,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// One JSON object (with every fix) instead of the summary.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
pub(crate) enum CalibrateCommand {
    /// Camera matrix and distortion from chessboard images (PNG or JPEG, all from one camera).
    Intrinsics {
        /// Inner corners per row and per column, e.g. 9x6 for a board of 10 x 7 squares.
        #[arg(long)]
        pattern: String,
        /// Side of a square, m.
        #[arg(long)]
        square_m: f64,
        /// The calibration file to write (OpenCV YAML).
        #[arg(long)]
        out: PathBuf,
        #[arg(required = true)]
        images: Vec<PathBuf>,
    },
    /// A jaw gauge (the gripper's opening read from the front camera) from front images at
    /// known openings, given as IMAGE=OPENING (0 closed .. 1 open), e.g. open.png=1 shut.png=0.
    Jaws {
        /// The gauge file to write (OpenCV YAML), for a rig's `jaw_gauge:`.
        #[arg(long)]
        out: PathBuf,
        /// A jaw pixel: every channel at most this (0..255; default: the gauge's, 110).
        #[arg(long)]
        max_value: Option<u8>,
        /// A jaw pixel: channels within this of each other (0..255; default: the gauge's, 25).
        #[arg(long)]
        max_chroma: Option<u8>,
        #[arg(required = true)]
        samples: Vec<String>,
    },
    /// Each pool camera's pose in the pool frame from a survey: a marker at measured poses, seen
    /// by the cameras (a views file; `aquabot sim survey` writes one). Writes `<camera>.yaml`
    /// (intrinsics, rvec, tvec) per camera into --out-dir, for a rig's `calibration:`.
    Rig {
        /// The views file (YAML): target marker, cameras' intrinsics files, surveyed views.
        views: PathBuf,
        #[arg(long)]
        out_dir: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
pub(crate) enum SimCommand {
    /// Write a survey of the simulator's pool cameras for `aquabot calibrate rig`: the robot at
    /// measured poses, a PNG per camera and pose, the exact intrinsics, and views.yaml.
    Survey {
        task: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 24)]
        views: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Serve the simulated ROV, the task's scene placed, as an ArduSub vehicle over MAVLink in
    /// real time, as a BlueROV2 is to its topside: HEARTBEAT (a submarine, ArduPilot's modes),
    /// ATTITUDE, VFR_HUD, SCALED_PRESSURE2, SERVO_OUTPUT_RAW; MANUAL_CONTROL from system 255;
    /// arm, disarm and mode commands with ACKs; disarmed after 2.5 s without the ground station.
    Serve(ServeArgs),
    /// Write the camera images of a task's start state as PNG (same seed, same bytes).
    Snapshot {
        task: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Onboard camera resolution (square).
        #[arg(long, default_value_t = aquabot_sim::DEFAULT_ONBOARD_RESOLUTION)]
        resolution: usize,
    },
}

#[derive(Subcommand, Debug)]
pub(crate) enum BenchCommand {
    /// Real-time factor of the simulator: physics only, and with top + front cameras at the
    /// default resolution and at 224x224 (keys physics_rtf, cameras_default_rtf, cameras_224_rtf).
    Sim {
        #[arg(long)]
        json: bool,
        /// Simulated seconds per measurement.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// The task whose scene is simulated.
        #[arg(long, default_value = "tasks/grasping.yaml")]
        task: PathBuf,
    },
    /// Median time of one surrogate step (fit + inverse optimisation) at 120 trials, per variant
    /// (key step_s_median: the default variant's).
    Surrogate {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 120)]
        trials: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// Every optimiser and Optuna's samplers on the same synthetic campaigns of a bimodal
    /// objective (fast settings fail more often): the true expected value of the last 10
    /// suggestions and of the recommendation from each history, per seed (keys: per method).
    Optimisers {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 60)]
        trials: i64,
        #[arg(long, default_value_t = 8)]
        seeds: u64,
        /// Comma-separated (default: all): failure_aware, aquabot, paper, authors_code, random,
        /// optuna_tpe, optuna_gp, optuna_gp_constrained, optuna_cmaes.
        #[arg(long)]
        methods: Option<String>,
    },
    /// The surrogate variants, random search and Optuna's samplers on the same campaign seeds,
    /// against base speed.
    SelfLearning {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "experiments/grasping_self_learning_expert.yaml")]
        experiment: PathBuf,
        #[arg(long, default_value_t = 60)]
        episodes: u32,
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Keep the store here (default: a temporary file).
        #[arg(long)]
        db: Option<PathBuf>,
    },
    /// One BC inference step at the paper's size (two cameras at 224, ResNet-18 trunk, obs
    /// horizon 2) and at the CPU default (keys paper_step_ms, default_step_ms), and with the
    /// diffusion and ACT decoders (diffusion_step_ms, act_step_ms, and their paper_ sizes).
    Policy {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 30)]
        steps: usize,
    },
    /// The host's speed now: a 512x512 fp32 matrix product through libtorch, GFLOP/s, the best of
    /// three medians of 20 (key reference_gflops), the figure run.sh's time estimates scale by.
    Host {
        #[arg(long)]
        json: bool,
    },
    /// BC training throughput at the grasping task's CPU default, per decoder: samples and
    /// camera frames per second of forward, backward and update, the batch's making apart, and
    /// a 512x512 matrix product's GFLOP/s from the same run to read them against (keys
    /// reference_gflops, and per decoder samples_per_s, images_per_s, step_ms, data_ms).
    Train {
        #[arg(long)]
        json: bool,
        /// Timed optimiser steps per decoder.
        #[arg(long, default_value_t = 10)]
        steps: usize,
        #[arg(long, default_value_t = 32)]
        batch: usize,
        /// The task whose `training` network is measured.
        #[arg(long, default_value = "tasks/grasping.yaml")]
        task: PathBuf,
    },
    /// Pool-camera localisation on sim renders of both pool cameras over a trajectory: position
    /// RMSE against ground truth and time per fix on one core (keys rmse_m, fix_ms).
    Localisation {
        #[arg(long)]
        json: bool,
        /// Fixes (one per 0.1 s of the trajectory).
        #[arg(long, default_value_t = 300)]
        fixes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The task whose scene is simulated.
        #[arg(long, default_value = "tasks/grasping.yaml")]
        task: PathBuf,
    },
    /// The MAVLink link over loopback: the simulator served as an ArduSub vehicle and driven by
    /// the MAVLink robot at 100 Hz (keys command_latency_ms_p50, command_latency_ms_p99,
    /// telemetry_hz).
    Mavlink {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// The task whose scene is simulated.
        #[arg(long, default_value = "tasks/grasping.yaml")]
        task: PathBuf,
    },
    /// Simulated episodes per second with the scripted expert and cameras on (key episodes_per_s).
    Engine {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 20)]
        episodes: u32,
        #[arg(long, default_value = "tasks/grasping.yaml")]
        task: PathBuf,
    },
    /// Episodes per second of a campaign with one worker and with N, each on a new store (keys
    /// episodes_per_s_1, episodes_per_s_n, n, speedup).
    Workers {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 20)]
        episodes: u32,
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(2..=64))]
        n: u32,
        #[arg(long, default_value = "experiments/grasping_expert_baseline.yaml")]
        experiment: PathBuf,
        /// `cameras`: the pool-camera pipeline on rendered views, every frame (a pool's
        /// campaign); `emulated`: the pose given (the store's writes then dominate).
        #[arg(long, default_value = "cameras", value_parser = ["cameras", "emulated"])]
        localisation: String,
    },
}

/// The async runtime every command that talks to a store or runs the engine uses (two workers:
/// this project's machines have two cores). Failing to start it is a failed run, reported once.
pub(crate) fn runtime_or_fail() -> Result<tokio::runtime::Runtime, CliError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::failed(format!("cannot start the async runtime: {e}")))
}

fn init_logging(json: bool) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = if json { builder.json().try_init() } else { builder.try_init() };
}

/// The robots of a rig (`None`: the embedded simulator) with a request on top, or `None` where
/// this binary cannot build them.
pub(crate) type Robots = fn(
    Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    &aquabot_robot::RobotRequest,
) -> Result<Option<Box<dyn aquabot_robot::RobotFactory>>, CliError>;

/// What a binary has loaded: the three binaries, each loading more than the one before.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Tier {
    /// `aquabot`: neither libtorch nor OpenCV.
    Light,
    /// `aquabot-vision`: OpenCV (and the engine's image side).
    Vision,
    /// `aquabot-full`: libtorch and OpenCV.
    Full,
}

impl Tier {
    /// The tier that runs what `spec` needs (none: the light one).
    pub(crate) fn for_need(need: Option<&aquabot_spec::task::NativeNeed>) -> Tier {
        use aquabot_spec::task::NativeLib;
        match need.map(|n| n.lib) {
            None => Tier::Light,
            Some(NativeLib::OpenCv) => Tier::Vision,
            Some(NativeLib::Libtorch) => Tier::Full,
        }
    }

    /// The tier a command left to the binaries needs (`run` and `episode`: their specs decide).
    fn of(command: &Command) -> Tier {
        match command {
            Command::Demos { command: DemosCommand::Collect { dagger: Some(_), .. } } => Tier::Full,
            // Demonstrations keep JPEG frames (OpenCV); what the task's stages run may need more.
            Command::Demos { command: DemosCommand::Collect { task, .. } } | Command::Teleop { task, .. } => {
                let need = aquabot_spec::load_task(task).ok().and_then(|t| t.spec.demonstration_need());
                Tier::Vision.max(Tier::for_need(need.as_ref()))
            }
            Command::Demos { .. } | Command::Sim { .. } | Command::Calibrate { .. } | Command::Rig { .. } => {
                Tier::Vision
            }
            _ => Tier::Full,
        }
    }

    fn binary(self) -> &'static str {
        match self {
            Tier::Light => "aquabot",
            Tier::Vision => "aquabot-vision",
            Tier::Full => "aquabot-full",
        }
    }
}

/// Replaces this process with the binary of `tier` beside it and the same arguments: same
/// process id (signals, exit code and terminal are the caller's), its libraries loaded only now.
pub(crate) fn exec(tier: Tier) -> CliResult {
    use std::os::unix::process::CommandExt;
    let mut args = std::env::args_os();
    let name = args.next().unwrap_or_else(|| "aquabot".into());
    let exe = match std::env::current_exe() {
        Ok(exe) => exe.with_file_name(tier.binary()),
        Err(e) => {
            return Err(CliError::failed(format!(
                "cannot find this executable to start {} beside it: {e}",
                tier.binary()
            )))
        }
    };
    let err = std::process::Command::new(&exe).arg0(name).args(args).exec();
    Err(CliError::failed(format!(
        "cannot start {}: {err} (it runs the commands that need {}; `cargo build --release` builds it)",
        exe.display(),
        if tier == Tier::Full { "libtorch" } else { "OpenCV" }
    )))
}

/// What a binary brings to the command line it shares.
pub(crate) struct Binary {
    pub tier: Tier,
    /// Runs a command left to the binaries whose tier this binary has (one that needs more goes
    /// to the binary that has it, by [`exec`]).
    pub rest: fn(Command) -> CliResult,
    pub robots: Robots,
    /// Decodes the video features of a LeRobot dataset (`demos import`): OpenCV's FFmpeg, in the
    /// binaries that link OpenCV.
    pub videos: Option<&'static (dyn aquabot_datasets::lerobot::VideoDecoder + Sync)>,
}

impl Binary {
    /// Runs `command` here if this binary has the tier it needs, else where it does.
    fn run(&self, command: Command, needs: Tier) -> CliResult {
        if needs > self.tier {
            return exec(needs);
        }
        (self.rest)(command)
    }
}

/// Entry point of the binaries: the shared commands here, the rest through `bin.rest`; the one
/// place where an error becomes its message and exit code.
pub(crate) fn main(bin: Binary) -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.log_json);
    run(cli.command, &bin).unwrap_or_else(CliError::report)
}

/// Prints a line above a progress bar, or plainly when the bar is hidden (no terminal: CI logs,
/// pipes), where indicatif would drop it.
pub(crate) fn bar_line(bar: &indicatif::ProgressBar, line: String) {
    if bar.is_hidden() {
        println!("{line}");
    } else {
        bar.println(line);
    }
}

fn run(command: Command, bin: &Binary) -> CliResult {
    doors::check(&command)?;
    match command {
        Command::Validate { files, tries } => validate(&files, tries, bin),
        Command::Schema { out, check } => schema(&out, check),
        Command::Sql { db, query, csv } => sql::run(&db, &query, csv),
        Command::Report(args) => report_cmd::report(args),
        Command::Ask { db, study, experiment, json } => ask_cmd::ask(ask_cmd::AskArgs { db, study, experiment, json }),
        Command::Tell { db, study, trial, value, failed } => {
            ask_cmd::tell(ask_cmd::TellArgs { db, study, trial, value, failed })
        }
        cmd @ (Command::Run(_) | Command::Worker(_)) => run_cmd::run(cmd, bin),
        cmd @ Command::Episode { .. } => run_cmd::episode(cmd, bin),
        Command::Demos { command: DemosCommand::Export { dataset, format, out, robot_type } } => {
            dataset_cmd::export(&dataset, format, &out, &robot_type)
        }
        Command::Demos { command: DemosCommand::Import { format, dir, out } } => {
            // Video features need a decoder, which only the binaries with OpenCV have.
            if bin.videos.is_none() && aquabot_datasets::lerobot::has_video_features(&dir) {
                return exec(Tier::Vision);
            }
            dataset_cmd::import(format, &dir, &out, bin.videos)
        }
        other => {
            let needs = Tier::of(&other);
            bin.run(other, needs)
        }
    }
}

fn validate(files: &[PathBuf], tries: Option<u32>, bin: &Binary) -> CliResult {
    let mut bad = 0usize;
    let mut tasks = Vec::new();
    for f in files {
        match aquabot_spec::validate_file(f) {
            Ok(kind) => {
                println!("ok   {} ({})", f.display(), kind.name());
                if kind == aquabot_spec::SpecKind::Task {
                    tasks.push(f.clone());
                }
            }
            Err(errors) => {
                bad += 1;
                eprintln!("{errors}");
            }
        }
    }
    if bad > 0 {
        return Err(CliError::BadInput(format!("{bad} of {} file(s) have errors", files.len())));
    }
    match tries {
        Some(n) => run_cmd::try_tasks(&tasks, n, bin),
        None => Ok(ExitCode::SUCCESS),
    }
}

fn schema(out: &std::path::Path, check: bool) -> CliResult {
    let schemas = aquabot_spec::json_schemas();
    if check {
        let mut stale = false;
        for (name, text) in &schemas {
            let path = out.join(name);
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                eprintln!("{} is out of date: run `aquabot schema --out {}`", path.display(), out.display());
                stale = true;
            }
        }
        return if stale { Err(CliError::CheckFailed) } else { Ok(ExitCode::SUCCESS) };
    }
    std::fs::create_dir_all(out).map_err(|e| CliError::Failed(format!("cannot create {}: {e}", out.display())))?;
    for (name, text) in &schemas {
        let path = out.join(name);
        // Write beside, then rename: a reader never sees half a schema.
        let tmp = out.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", path.display())))?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `aquabot sim serve`: the task, the link, the scene's seed and held object, the cameras.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    pub task: PathBuf,
    /// Where the ground station is: `udpout:HOST:PORT` sends to it (a vehicle sends to the
    /// topside's 14550), `udpin:ADDR:PORT` listens, `tcpin:ADDR:PORT` waits for it on TCP.
    #[arg(long, default_value = "udpout:127.0.0.1:14550")]
    pub mavlink: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Start with this object in the jaws (as a person hands it to the robot once).
    #[arg(long)]
    pub in_gripper: Option<String>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The vehicle's system id (SYSID_THISMAV).
    #[arg(long, default_value_t = 1)]
    pub system_id: u8,
    /// Where the cameras are served as MJPEG over HTTP (`http://ADDR/<camera>.mjpg`).
    #[arg(long, default_value = "127.0.0.1:8090")]
    pub http: String,
    /// The cameras served (pool_left, pool_right, top, front); empty: none.
    #[arg(long, default_value = "pool_left,pool_right", value_delimiter = ',')]
    pub cameras: Vec<String>,
    /// Sign what it sends and take only signed messages, with the key this file holds (a
    /// passphrase or 64 hex digits, as a rig's `mavlink.signing_key_file`).
    #[arg(long)]
    pub signing_key_file: Option<PathBuf>,
}

/// `aquabot train`: the task's `training` settings, each overridable.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[arg(long)]
    pub task: PathBuf,
    #[arg(long)]
    pub dataset: PathBuf,
    /// The checkpoint (default: runs/checkpoints/<task>.safetensors).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overrides the task's `training.epochs`.
    #[arg(long)]
    pub epochs: Option<u32>,
    /// Overrides the task's `training.batch`.
    #[arg(long)]
    pub batch: Option<u32>,
    /// Overrides the task's `training.lr`.
    #[arg(long)]
    pub lr: Option<f64>,
    /// The paper's network size (ResNet-18 width at 224x224) whatever the task says.
    #[arg(long)]
    pub paper_size: bool,
    /// Overrides the task's `training.action_horizon`.
    #[arg(long)]
    pub action_horizon: Option<u32>,
    /// Overrides the task's `training.decoder` (its `diffusion` or `act` settings apply).
    #[arg(long, value_parser = ["mlp", "diffusion", "act"])]
    pub decoder: Option<String>,
    /// Overrides the task's `training.gripper`: `buttons` (logits) or `continuous` (the paper's).
    #[arg(long, value_parser = ["buttons", "continuous"])]
    pub gripper: Option<String>,
    /// Train on the dataset's demonstrations alone, leaving its DAgger episodes out (BC the
    /// paper's way).
    #[arg(long)]
    pub demonstrations_only: bool,
    /// Decode every frame again instead of reading the decoded frames kept beside the dataset
    /// (`DATASET.frames/`, written by the first training at each image size).
    #[arg(long)]
    pub no_frame_cache: bool,
    /// The encoders' arithmetic in training: `bf16` mixed precision (fp32 weights, bf16
    /// convolutions), `fp32`, or `auto`: bf16 where the CPU computes it natively (AVX-512 BF16 or
    /// AMX), else fp32.
    #[arg(long, default_value = "auto", value_parser = ["auto", "fp32", "bf16"])]
    pub precision: String,
    /// How the CPU's cores share training's work: `camera` (the default) runs each camera's
    /// encoder on a thread of its own with its share of the cores where that pays (two or more
    /// cameras, a core each), `shared` splits every operation across all the cores.
    #[arg(long, default_value = "camera", value_parser = ["camera", "shared"])]
    pub threads: String,
    /// Validate and keep an exponential moving average of the weights (Diffusion Policy's
    /// schedule: power 0.75, at most 0.9999) instead of the weights as trained.
    #[arg(long)]
    pub ema: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Cap the optimiser steps per epoch (quick runs).
    #[arg(long)]
    pub max_steps_per_epoch: Option<usize>,
    /// Start from this checkpoint's weights and action statistics (e.g. a DAgger round's
    /// policy, fine-tuned on the grown dataset); its network must match the task's settings.
    #[arg(long)]
    pub init: Option<PathBuf>,
}
