//! The trial history: every campaign is a study and every episode a trial, in Optuna's RDB
//! schema plus AquaBot's own tables keyed by trial_id (see migrations/).
//!
//! The engine and the optimisers talk to [`TrialStore`] only; [`sqlite::SqliteStore`] is the
//! embedded backend, [`postgres::PgStore`] the one a study shared by workers on several machines
//! lives in, and [`AnyStore`] whichever a `--db` argument names. The store records what it is
//! told; it makes no engine decisions.

pub mod demos;
pub mod file_kind;
mod migrators;
pub mod postgres;
pub mod query;
mod rows;
pub mod sqlite;

use std::collections::BTreeMap;
use std::future::Future;

pub use file_kind::{inspect, inspect_untouched, FileKind, Holds, Mismatch};
pub use postgres::PgStore;
pub use sqlite::SqliteStore;

/// The store a `--db` argument names: an SQLite file, or a PostgreSQL database by URL
/// (`postgres://user@host:port/db`).
#[derive(Clone, Debug)]
pub enum AnyStore {
    Sqlite(SqliteStore),
    Postgres(PgStore),
}

impl AnyStore {
    /// Opens (an SQLite file: creating) the store `arg` names and applies its migrations.
    pub async fn open(arg: &std::path::Path) -> Result<Self, StoreError> {
        match postgres::url_of(arg) {
            Some(url) => Ok(AnyStore::Postgres(PgStore::open(url).await?)),
            None => Ok(AnyStore::Sqlite(SqliteStore::open(arg).await?)),
        }
    }

    /// Opens the store `arg` names for reading only (a report): an SQLite file read-only, a
    /// PostgreSQL database in read-only transactions, neither migrated.
    pub async fn open_read_only(arg: &std::path::Path) -> Result<Self, StoreError> {
        match postgres::url_of(arg) {
            Some(url) => Ok(AnyStore::Postgres(PgStore::open_read_only(url).await?)),
            None => Ok(AnyStore::Sqlite(SqliteStore::open_read_only(arg).await?)),
        }
    }

    /// Opens the store `arg` names, which must exist already (an SQLite file is not created).
    pub async fn open_existing(arg: &std::path::Path) -> Result<Self, StoreError> {
        match postgres::url_of(arg) {
            Some(url) => Ok(AnyStore::Postgres(PgStore::open(url).await?)),
            None => Ok(AnyStore::Sqlite(SqliteStore::open_existing(arg).await?)),
        }
    }

    pub async fn close(self) {
        match self {
            AnyStore::Sqlite(s) => s.close().await,
            AnyStore::Postgres(p) => p.close().await,
        }
    }

    /// The experiment and task texts a study was created with: ((path, text), (path, text)).
    pub async fn study_specs(
        &self,
        study: StudyId,
    ) -> Result<Option<((String, String), (String, String))>, StoreError> {
        match self {
            AnyStore::Sqlite(s) => s.study_specs(study).await,
            AnyStore::Postgres(p) => p.study_specs(study).await,
        }
    }

    /// Trial number `number` of `study`.
    pub async fn trial_by_number(&self, study: StudyId, number: i64) -> Result<Option<TrialRef>, StoreError> {
        match self {
            AnyStore::Sqlite(s) => s.trial_by_number(study, number).await,
            AnyStore::Postgres(p) => p.trial_by_number(study, number).await,
        }
    }

    /// The events of one trial, in time order.
    pub async fn events(&self, trial: TrialRef) -> Result<Vec<Event>, StoreError> {
        match self {
            AnyStore::Sqlite(s) => s.events(trial).await,
            AnyStore::Postgres(p) => p.events(trial).await,
        }
    }
}

/// Calls the same method on whichever backend an [`AnyStore`] holds.
macro_rules! either {
    ($self:ident, $s:ident => $call:expr) => {
        match $self {
            AnyStore::Sqlite($s) => $call.await,
            AnyStore::Postgres($s) => $call.await,
        }
    };
}

impl TrialStore for AnyStore {
    async fn get_or_create_study(&self, study: &NewStudy) -> Result<StudyId, StoreError> {
        either!(self, s => s.get_or_create_study(study))
    }
    async fn find_study(&self, name: &str) -> Result<Option<StudyId>, StoreError> {
        either!(self, s => s.find_study(name))
    }
    async fn start_trial(&self, study: StudyId, trial: &NewTrial) -> Result<TrialRef, StoreError> {
        either!(self, s => s.start_trial(study, trial))
    }
    async fn claim_trial(&self, study: StudyId, number: i64, trial: &NewTrial) -> Result<Option<TrialRef>, StoreError> {
        either!(self, s => s.claim_trial(study, number, trial))
    }
    async fn heartbeat(&self, trial: TrialRef) -> Result<(), StoreError> {
        either!(self, s => s.heartbeat(trial))
    }
    async fn append_telemetry(&self, trial: TrialRef, rows: &[TelemetryRow]) -> Result<(), StoreError> {
        either!(self, s => s.append_telemetry(trial, rows))
    }
    async fn finish_trial(&self, trial: TrialRef, outcome: &TrialOutcome) -> Result<(), StoreError> {
        either!(self, s => s.finish_trial(trial, outcome))
    }
    async fn abort_stale_trials(
        &self,
        study: StudyId,
        silent_for: Option<std::time::Duration>,
    ) -> Result<Vec<i64>, StoreError> {
        either!(self, s => s.abort_stale_trials(study, silent_for))
    }
    async fn trials(&self, study: StudyId) -> Result<Vec<TrialRecord>, StoreError> {
        either!(self, s => s.trials(study))
    }
    async fn record_recommendation(&self, study: StudyId, rec: &Recommendation) -> Result<(), StoreError> {
        either!(self, s => s.record_recommendation(study, rec))
    }
    async fn recommendation(&self, study: StudyId) -> Result<Option<Recommendation>, StoreError> {
        either!(self, s => s.recommendation(study))
    }
}

/// Errors of the trial store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("store `{path}`: {}", sql_message(.source))]
    Open { path: String, source: sqlx::Error },
    #[error("store `{path}`: cannot apply the schema migrations: {source}")]
    Migrate { path: String, source: sqlx::migrate::MigrateError },
    #[error("`{path}` {why}")]
    WrongFile { path: String, why: Mismatch },
    #[error("store: {}", sql_message(.0))]
    Sql(#[from] sqlx::Error),
    #[error("store: no study named `{0}`")]
    NoStudy(String),
    #[error("store: study `{study}` has no trial number {number}")]
    NoTrial { study: String, number: i64 },
    #[error("store: trial {trial_id} is {state}, not RUNNING: it cannot be finished again")]
    NotRunning { trial_id: i64, state: String },
    #[error("store: {0}")]
    Invalid(String),
}

impl StoreError {
    /// The file given is the wrong one (another kind of file, or a newer AquaBot's): the input's
    /// fault, not the run's.
    pub fn is_wrong_file(&self) -> bool {
        matches!(self, StoreError::WrongFile { .. })
    }
}

/// SQLite's error, and what to do about it where the file or its disk is the trouble (by its
/// primary result code: 13 full, 11 corrupt, 26 not a database, 8 read-only).
pub fn sql_message(e: &sqlx::Error) -> String {
    let code = e.as_database_error().and_then(|d| d.code()).and_then(|c| c.parse::<i64>().ok());
    let advice = match code.map(|c| c & 0xff) {
        Some(13) => {
            "the disk holding the store is full: free space and run the same command again; every trial \
             recorded so far is kept, and a campaign resumes where it stopped"
        }
        Some(11) | Some(26) => {
            "the store file is damaged or is not a store: keep a copy, check it with `sqlite3 FILE 'PRAGMA \
             integrity_check'`, and point --db (or --dataset) at a good one"
        }
        Some(8) => "the store file or its folder is read-only: check its permissions",
        _ => return e.to_string(),
    };
    format!("{e} ({advice})")
}

/// Optuna's trial states (WAITING and PRUNED are read, never written by AquaBot).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrialState {
    Running,
    Complete,
    Pruned,
    Fail,
    Waiting,
}

impl TrialState {
    pub fn as_str(self) -> &'static str {
        match self {
            TrialState::Running => "RUNNING",
            TrialState::Complete => "COMPLETE",
            TrialState::Pruned => "PRUNED",
            TrialState::Fail => "FAIL",
            TrialState::Waiting => "WAITING",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "RUNNING" => TrialState::Running,
            "COMPLETE" => TrialState::Complete,
            "PRUNED" => TrialState::Pruned,
            "FAIL" => TrialState::Fail,
            "WAITING" => TrialState::Waiting,
            _ => return None,
        })
    }
}

/// How a trial's params were chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrialMode {
    Explore,
    Exploit,
    Eval,
    Sweep,
    Manual,
    /// A confirmation episode after a self-learning campaign (at its recommendation or at base
    /// speed, paired by seed): not part of the budget, not seen by the optimiser.
    Confirm,
}

impl TrialMode {
    pub fn as_str(self) -> &'static str {
        match self {
            TrialMode::Explore => "explore",
            TrialMode::Exploit => "exploit",
            TrialMode::Eval => "eval",
            TrialMode::Sweep => "sweep",
            TrialMode::Manual => "manual",
            TrialMode::Confirm => "confirm",
        }
    }
}

/// Confirmation trials (mode `confirm`), as campaigns write them and reports read them back: the
/// variant labels of their two arms, and the system attribute naming the recommendation (by its
/// `trials_used`) they confirm.
pub mod confirm {
    use super::{TrialMode, TrialRecord};

    /// The arm at the recommended speed vector.
    pub const RECOMMENDED: &str = "recommended";
    /// The arm at base speed.
    pub const BASE: &str = "base";
    /// The key of the trial attribute holding the confirmed recommendation's `trials_used`
    /// (stored as `aquabot:recommendation_trials`, like every attribute a campaign sets).
    pub const RECOMMENDATION_KEY: &str = "recommendation_trials";

    pub fn is_confirmation(t: &TrialRecord) -> bool {
        t.mode.as_deref() == Some(TrialMode::Confirm.as_str())
    }

    /// Whether `t` confirms the recommendation fitted to `trials_used` trials.
    pub fn confirms(t: &TrialRecord, trials_used: i64) -> bool {
        is_confirmation(t)
            && t.system_attrs.get(&format!("aquabot:{RECOMMENDATION_KEY}")).and_then(|v| v.as_i64())
                == Some(trials_used)
    }
}

/// A float parameter with its Optuna distribution bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamValue {
    pub name: String,
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

/// A spec text to record with a study (stored once per distinct content).
#[derive(Clone, Debug)]
pub struct SpecText {
    pub kind: &'static str,
    pub path: String,
    pub text: String,
    pub sha256: String,
}

/// What a new study records about itself.
#[derive(Clone, Debug)]
pub struct NewStudy {
    pub name: String,
    /// The experiment kind (self_learning, evaluate, ...), or `external` for ask/tell studies.
    pub kind: String,
    pub experiment: Option<SpecText>,
    pub task: Option<SpecText>,
    pub episode_budget: Option<i64>,
    /// Stored as study user attributes (JSON values), visible in optuna-dashboard.
    pub user_attrs: BTreeMap<String, serde_json::Value>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StudyId(pub i64);

/// A trial as the store identifies it: the global trial_id and its number in the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrialRef {
    pub trial_id: i64,
    pub number: i64,
}

/// A trial about to run: recorded as RUNNING, with its params and a heartbeat, before anything moves.
#[derive(Clone, Debug)]
pub struct NewTrial {
    pub params: Vec<ParamValue>,
    pub mode: TrialMode,
    pub seed: i64,
    pub backend: String,
    pub task_name: Option<String>,
    pub task_sha256: Option<String>,
    pub policy_kind: Option<String>,
    pub checkpoint_sha256: Option<String>,
    pub variant: Option<String>,
    /// Where the robot's pose came from: `cameras`, `emulated` (sim), or the backend's own.
    pub localisation: Option<String>,
    /// How the params were chosen (predicted value, surrogate loss, ...): trial system attributes.
    pub system_attrs: BTreeMap<String, serde_json::Value>,
}

/// One event of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub t_s: f64,
    /// One of [`EventKind`]'s names as the engine writes them (`aquabot_events.kind`).
    pub kind: String,
    pub detail: serde_json::Value,
}

impl Event {
    pub fn new(t_s: f64, kind: EventKind, detail: serde_json::Value) -> Self {
        Event { t_s, kind: kind.as_str().to_string(), detail }
    }
}

/// What can happen in an episode: the contract between the engine, which writes these into
/// `aquabot_events.kind`, and every query that reads them back (here, the report, users' SQL).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EventKind {
    /// A reset attempt begins (`attempt`).
    ResetStart,
    /// A reset step begins (`index`, `kind`).
    ResetStep,
    ResetDone,
    /// A reset attempt failed (`attempt`, `reason`).
    ResetFailed,
    /// The objects this episode meets (`objects`: `name`, `kind`); simulators only.
    Scene,
    /// The localisation fix changed quality (`quality`, ...).
    Localisation,
    /// A stage begins (`stage`, `policy`).
    StageStart,
    /// A classifier decided (`category`).
    Classified,
    /// A stage's detector fired (`stage`, `t_stage_s`).
    StageSuccess,
    StageTimeout,
    EpisodeTimeout,
    /// The last stage succeeded (`completion_time_s`).
    EpisodeSuccess,
    /// The robot faulted or a safety limit was hit (`stage`, `reason`).
    Fault,
    /// Control ticks came late on the wall clock (`count`).
    MissedTicks,
    /// A real vehicle said something (MAVLink STATUSTEXT: `severity`, `text`).
    VehicleText,
    /// A `regrasp` reset step judged the jaws (`attempt`: 0 for the first look, `held`, and
    /// `reason` when an attempt failed).
    Regrasp,
    /// The engine asked a person for help and paused (`question`).
    OperatorAsked,
    /// The person answered (`answer`: `done`, `declined` or `nobody`, `waited_s`).
    OperatorAnswered,
}

impl EventKind {
    pub const ALL: [EventKind; 18] = [
        EventKind::ResetStart,
        EventKind::ResetStep,
        EventKind::ResetDone,
        EventKind::ResetFailed,
        EventKind::Scene,
        EventKind::Localisation,
        EventKind::StageStart,
        EventKind::Classified,
        EventKind::StageSuccess,
        EventKind::StageTimeout,
        EventKind::EpisodeTimeout,
        EventKind::EpisodeSuccess,
        EventKind::Fault,
        EventKind::MissedTicks,
        EventKind::VehicleText,
        EventKind::Regrasp,
        EventKind::OperatorAsked,
        EventKind::OperatorAnswered,
    ];

    /// The name stored in `aquabot_events.kind`.
    pub const fn as_str(self) -> &'static str {
        match self {
            EventKind::ResetStart => "reset_start",
            EventKind::ResetStep => "reset_step",
            EventKind::ResetDone => "reset_done",
            EventKind::ResetFailed => "reset_failed",
            EventKind::Scene => "scene",
            EventKind::Localisation => "localisation",
            EventKind::StageStart => "stage_start",
            EventKind::Classified => "classified",
            EventKind::StageSuccess => "stage_success",
            EventKind::StageTimeout => "stage_timeout",
            EventKind::EpisodeTimeout => "episode_timeout",
            EventKind::EpisodeSuccess => "episode_success",
            EventKind::Fault => "fault",
            EventKind::MissedTicks => "missed_ticks",
            EventKind::VehicleText => "vehicle_text",
            EventKind::Regrasp => "regrasp",
            EventKind::OperatorAsked => "operator_asked",
            EventKind::OperatorAnswered => "operator_answered",
        }
    }

    /// The kind a stored name names, if it is one of ours.
    pub fn from_name(name: &str) -> Option<EventKind> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

/// One telemetry sample.
#[derive(Clone, Debug, PartialEq)]
pub struct TelemetryRow {
    pub t_s: f64,
    pub position_m: [f64; 3],
    pub rpy_rad: [f64; 3],
    pub velocity_body_mps: [f64; 3],
    pub gripper_opening: f64,
    pub action: [f64; 8],
}

/// How a trial ended, written with its events and telemetry in one transaction.
#[derive(Clone, Debug)]
pub struct TrialOutcome {
    /// COMPLETE (the episode ran to an outcome, success or not) or FAIL (it could not be judged:
    /// reset failure, fault, abort).
    pub state: TrialState,
    /// The objective value (completion time, or the failure value); None for FAIL.
    pub value: Option<f64>,
    pub success: bool,
    pub completion_time_s: Option<f64>,
    pub failure_reason: Option<String>,
    pub episode_duration_s: Option<f64>,
    pub events: Vec<Event>,
    pub telemetry: Vec<TelemetryRow>,
    pub user_attrs: BTreeMap<String, serde_json::Value>,
}

/// A stored trial, as optimisers and reports read it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialRecord {
    pub trial_id: i64,
    pub number: i64,
    pub state: TrialState,
    pub params: BTreeMap<String, f64>,
    pub value: Option<f64>,
    pub mode: Option<String>,
    pub success: Option<bool>,
    pub completion_time_s: Option<f64>,
    pub failure_reason: Option<String>,
    pub variant: Option<String>,
    pub task_name: Option<String>,
    pub seed: Option<i64>,
    pub system_attrs: BTreeMap<String, serde_json::Value>,
}

/// A study's recommended setting (see `migrations/0005_recommendations.sql`).
#[derive(Clone, Debug, PartialEq)]
pub struct Recommendation {
    pub trials_used: i64,
    pub method: String,
    pub params: BTreeMap<String, f64>,
    pub predicted_value: Option<f64>,
    pub predicted_success: Option<f64>,
    pub predicted_time_s: Option<f64>,
}

/// The storage interface of campaigns. Every write is atomic; trial numbers are unique per study.
pub trait TrialStore: Send + Sync {
    /// Returns the study of that name, creating it (direction MINIMIZE) if it does not exist.
    fn get_or_create_study(&self, study: &NewStudy) -> impl Future<Output = Result<StudyId, StoreError>> + Send;
    fn find_study(&self, name: &str) -> impl Future<Output = Result<Option<StudyId>, StoreError>> + Send;
    /// Records a RUNNING trial with its params and a first heartbeat; returns its number.
    fn start_trial(
        &self,
        study: StudyId,
        trial: &NewTrial,
    ) -> impl Future<Output = Result<TrialRef, StoreError>> + Send;
    /// Records a RUNNING trial as [`start_trial`](Self::start_trial) does, as number `number`
    /// only: None (nothing written) when the study has another number of trials by then, so a
    /// worker whose suggestion was made from an older history asks again. Deciding and claiming
    /// in one transaction is what keeps workers from starting a trial the budget no longer needs.
    fn claim_trial(
        &self,
        study: StudyId,
        number: i64,
        trial: &NewTrial,
    ) -> impl Future<Output = Result<Option<TrialRef>, StoreError>> + Send;
    fn heartbeat(&self, trial: TrialRef) -> impl Future<Output = Result<(), StoreError>> + Send;
    /// Appends telemetry rows of a RUNNING trial (the engine's batched writer, during the episode).
    fn append_telemetry(
        &self,
        trial: TrialRef,
        rows: &[TelemetryRow],
    ) -> impl Future<Output = Result<(), StoreError>> + Send;
    /// Writes the outcome, events and telemetry in one transaction; refuses a trial not RUNNING.
    fn finish_trial(
        &self,
        trial: TrialRef,
        outcome: &TrialOutcome,
    ) -> impl Future<Output = Result<(), StoreError>> + Send;
    /// Marks RUNNING trials of the study FAIL with reason "aborted" and returns their numbers:
    /// every one (`silent_for` None: the process that owns the study is resuming), or those
    /// whose last heartbeat is older than `silent_for` (their worker died; Optuna's
    /// `grace_period`).
    fn abort_stale_trials(
        &self,
        study: StudyId,
        silent_for: Option<std::time::Duration>,
    ) -> impl Future<Output = Result<Vec<i64>, StoreError>> + Send;
    /// All trials of the study, in number order.
    fn trials(&self, study: StudyId) -> impl Future<Output = Result<Vec<TrialRecord>, StoreError>> + Send;
    /// Records a recommendation; one fitted to as many trials as a recorded one is left as it was
    /// (the same history gives the same recommendation).
    fn record_recommendation(
        &self,
        study: StudyId,
        rec: &Recommendation,
    ) -> impl Future<Output = Result<(), StoreError>> + Send;
    /// The study's latest recommendation (fitted to the most trials).
    fn recommendation(&self, study: StudyId)
        -> impl Future<Output = Result<Option<Recommendation>, StoreError>> + Send;
}
