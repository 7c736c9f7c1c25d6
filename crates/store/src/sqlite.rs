//! The embedded SQLite backend of [`TrialStore`].
//!
//! Durability rules: WAL journal with `synchronous = FULL` (a committed trial survives power
//! loss), foreign keys on, a busy timeout for concurrent readers (optuna-dashboard, `aquabot sql`),
//! one writer connection, and every write transaction opened with `BEGIN IMMEDIATE` so it takes
//! the write lock before it reads (a deferred read-then-write would fail with SQLITE_BUSY).

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, Sqlite, Transaction};

use super::{
    Event, NewStudy, NewTrial, ParamValue, Recommendation, SpecText, StoreError, StudyId, TelemetryRow, TrialOutcome,
    TrialRecord, TrialRef, TrialState, TrialStore,
};

/// A trial store in one SQLite file.
#[derive(Clone, Debug)]
pub struct SqliteStore {
    pool: SqlitePool,
    path: PathBuf,
}

/// The one writer connection of a store file: WAL, synchronous = FULL (a commit survives power
/// loss), foreign keys, a busy timeout for concurrent readers. Shared by trial stores and
/// demonstration datasets.
pub(crate) async fn writer_pool(path: &Path, create: bool) -> Result<SqlitePool, StoreError> {
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .create_if_missing(create)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(30));
    SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(opts)
        .await
        .map_err(|source| StoreError::Open { path: path.display().to_string(), source })
}

/// An error naming `path` unless it is an existing file (opening must not create a store).
pub(crate) fn require_file(path: &Path) -> Result<(), StoreError> {
    if path.is_file() {
        return Ok(());
    }
    Err(StoreError::Open {
        path: path.display().to_string(),
        source: sqlx::Error::Configuration("no such database file".into()),
    })
}

/// Optuna's DATETIME text form (naive, microseconds), in UTC.
pub(crate) fn now_text() -> String {
    chrono::Utc::now().format("%Y-%m-%d %H:%M:%S%.6f").to_string()
}

pub(crate) fn distribution_json(p: &ParamValue) -> String {
    // The exact form optuna writes for a FloatDistribution.
    serde_json::json!({"name": "FloatDistribution", "attributes": {"step": null, "low": p.low, "high": p.high, "log": false}})
        .to_string()
}

pub(crate) fn value_type(v: f64) -> &'static str {
    if v == f64::INFINITY {
        "INF_POS"
    } else if v == f64::NEG_INFINITY {
        "INF_NEG"
    } else {
        "FINITE"
    }
}

impl SqliteStore {
    /// Opens the store at `path`, creating the file and its folder if needed, and brings the
    /// schema up to date.
    pub async fn open(path: &Path) -> Result<Self, StoreError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| StoreError::Open { path: path.display().to_string(), source: sqlx::Error::Io(e) })?;
        }
        Self::connect(path, true).await
    }

    /// Opens an existing store for writing (an error if the file does not exist).
    pub async fn open_existing(path: &Path) -> Result<Self, StoreError> {
        require_file(path)?;
        Self::connect(path, false).await
    }

    /// Opens an existing store for reading only (reports): no migrations, the file opened
    /// `mode=ro` with `PRAGMA query_only`, so no call through it can change the file.
    pub async fn open_read_only(path: &Path) -> Result<Self, StoreError> {
        require_file(path)?;
        let opts = SqliteConnectOptions::new()
            .filename(path)
            .read_only(true)
            .create_if_missing(false)
            .pragma("query_only", "ON")
            .busy_timeout(Duration::from_secs(30));
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(opts)
            .await
            .map_err(|source| StoreError::Open { path: path.display().to_string(), source })?;
        Ok(SqliteStore { pool, path: path.to_path_buf() })
    }

    /// The connection pool, for the typed read-only queries of [`super::query`].
    pub(crate) fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    /// The newest schema migration this build knows.
    pub fn known_migration() -> i64 {
        super::migrators::newest(&super::migrators::TRIAL_STORE)
    }

    async fn connect(path: &Path, create: bool) -> Result<Self, StoreError> {
        super::file_kind::expect(path, super::Holds::TrialStore).await?;
        let pool = writer_pool(path, create).await?;
        // Workers started together may migrate a new store at once: SQLite's migrator takes no
        // lock, so the one that finds a migration applied under it reads the list again.
        let mut tries = 0;
        while let Err(source) = super::migrators::TRIAL_STORE.run(&pool).await {
            tries += 1;
            if tries == 5 {
                return Err(StoreError::Migrate { path: path.display().to_string(), source });
            }
            tokio::time::sleep(Duration::from_millis(50 * tries)).await;
        }
        Ok(SqliteStore { pool, path: path.to_path_buf() })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub async fn close(self) {
        self.pool.close().await;
    }

    async fn write_tx(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        Ok(self.pool.begin_with("BEGIN IMMEDIATE").await?)
    }

    /// Inserts a RUNNING trial numbered as the study's next; with `want` only if that is `want`.
    async fn insert_trial(
        &self,
        study: StudyId,
        want: Option<i64>,
        trial: &NewTrial,
    ) -> Result<Option<TrialRef>, StoreError> {
        let mut tx = self.write_tx().await?;
        let number: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM trials WHERE study_id = ?")
            .bind(study.0)
            .fetch_one(&mut *tx)
            .await?;
        if want.is_some_and(|w| w != number) {
            return Ok(None);
        }
        let now = now_text();
        let trial_id: i64 = sqlx::query_scalar(
            "INSERT INTO trials (number, study_id, state, datetime_start) VALUES (?, ?, 'RUNNING', ?) RETURNING trial_id",
        )
        .bind(number)
        .bind(study.0)
        .bind(&now)
        .fetch_one(&mut *tx)
        .await?;
        for p in &trial.params {
            if !(p.low <= p.value && p.value <= p.high) {
                return Err(StoreError::Invalid(format!(
                    "param {} = {} is outside its distribution [{}, {}]",
                    p.name, p.value, p.low, p.high
                )));
            }
            sqlx::query(
                "INSERT INTO trial_params (trial_id, param_name, param_value, distribution_json) VALUES (?, ?, ?, ?)",
            )
            .bind(trial_id)
            .bind(&p.name)
            .bind(p.value)
            .bind(distribution_json(p))
            .execute(&mut *tx)
            .await?;
        }
        sqlx::query("INSERT INTO trial_heartbeats (trial_id, heartbeat) VALUES (?, ?)")
            .bind(trial_id)
            .bind(&now)
            .execute(&mut *tx)
            .await?;
        for (k, v) in &trial.system_attrs {
            sqlx::query("INSERT INTO trial_system_attributes (trial_id, key, value_json) VALUES (?, ?, ?)")
                .bind(trial_id)
                .bind(k)
                .bind(v.to_string())
                .execute(&mut *tx)
                .await?;
        }
        let task_spec_id: Option<i64> = match &trial.task_sha256 {
            Some(h) => {
                sqlx::query_scalar("SELECT spec_id FROM aquabot_specs WHERE sha256 = ?")
                    .bind(h)
                    .fetch_optional(&mut *tx)
                    .await?
            }
            None => None,
        };
        sqlx::query(
            "INSERT INTO aquabot_trials (trial_id, mode, seed, backend, task_name, task_spec_id, policy_kind, checkpoint_sha256, variant, localisation) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(trial_id)
        .bind(trial.mode.as_str())
        .bind(trial.seed)
        .bind(&trial.backend)
        .bind(&trial.task_name)
        .bind(task_spec_id)
        .bind(&trial.policy_kind)
        .bind(&trial.checkpoint_sha256)
        .bind(&trial.variant)
        .bind(&trial.localisation)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(TrialRef { trial_id, number }))
    }

    async fn spec_id(tx: &mut Transaction<'static, Sqlite>, spec: &SpecText) -> Result<i64, StoreError> {
        sqlx::query(
            "INSERT OR IGNORE INTO aquabot_specs (sha256, kind, path, text, created_at) VALUES (?, ?, ?, ?, ?)",
        )
        .bind(&spec.sha256)
        .bind(spec.kind)
        .bind(&spec.path)
        .bind(&spec.text)
        .bind(now_text())
        .execute(&mut **tx)
        .await?;
        let id: i64 = sqlx::query_scalar("SELECT spec_id FROM aquabot_specs WHERE sha256 = ?")
            .bind(&spec.sha256)
            .fetch_one(&mut **tx)
            .await?;
        Ok(id)
    }

    /// Trial number `number` of `study`.
    pub async fn trial_by_number(&self, study: StudyId, number: i64) -> Result<Option<TrialRef>, StoreError> {
        let row = sqlx::query("SELECT trial_id FROM trials WHERE study_id = ? AND number = ?")
            .bind(study.0)
            .bind(number)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.map(|r| TrialRef { trial_id: r.get(0), number }))
    }

    /// The events of one trial, in time order.
    pub async fn events(&self, trial: TrialRef) -> Result<Vec<Event>, StoreError> {
        let rows = sqlx::query("SELECT t_s, kind, detail FROM aquabot_events WHERE trial_id = ? ORDER BY event_id")
            .bind(trial.trial_id)
            .fetch_all(&self.pool)
            .await?;
        Ok(rows
            .into_iter()
            .map(|r| Event {
                t_s: r.get(0),
                kind: r.get(1),
                detail: serde_json::from_str(r.get::<&str, _>(2)).unwrap_or(serde_json::Value::Null),
            })
            .collect())
    }

    /// The experiment and task texts a study was created with: ((path, text), (path, text)).
    pub async fn study_specs(
        &self,
        study: StudyId,
    ) -> Result<Option<((String, String), (String, String))>, StoreError> {
        let row = sqlx::query(
            "SELECT e.path, e.text, t.path, t.text FROM aquabot_studies s
             JOIN aquabot_specs e ON e.spec_id = s.experiment_spec_id
             JOIN aquabot_specs t ON t.spec_id = s.task_spec_id WHERE s.study_id = ?",
        )
        .bind(study.0)
        .fetch_optional(&self.pool)
        .await?;
        Ok(row.map(|r| ((r.get(0), r.get(1)), (r.get(2), r.get(3)))))
    }

    /// Number of telemetry rows of one trial.
    pub async fn telemetry_len(&self, trial: TrialRef) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM aquabot_telemetry WHERE trial_id = ?")
            .bind(trial.trial_id)
            .fetch_one(&self.pool)
            .await?)
    }
}

impl TrialStore for SqliteStore {
    async fn get_or_create_study(&self, study: &NewStudy) -> Result<StudyId, StoreError> {
        let mut tx = self.write_tx().await?;
        let existing: Option<i64> = sqlx::query_scalar("SELECT study_id FROM studies WHERE study_name = ?")
            .bind(&study.name)
            .fetch_optional(&mut *tx)
            .await?;
        if let Some(id) = existing {
            tx.rollback().await?;
            return Ok(StudyId(id));
        }
        let id: i64 = sqlx::query_scalar("INSERT INTO studies (study_name) VALUES (?) RETURNING study_id")
            .bind(&study.name)
            .fetch_one(&mut *tx)
            .await?;
        sqlx::query("INSERT INTO study_directions (direction, study_id, objective) VALUES ('MINIMIZE', ?, 0)")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        for (k, v) in &study.user_attrs {
            sqlx::query("INSERT INTO study_user_attributes (study_id, key, value_json) VALUES (?, ?, ?)")
                .bind(id)
                .bind(k)
                .bind(v.to_string())
                .execute(&mut *tx)
                .await?;
        }
        let exp_id = match &study.experiment {
            Some(s) => Some(Self::spec_id(&mut tx, s).await?),
            None => None,
        };
        let task_id = match &study.task {
            Some(s) => Some(Self::spec_id(&mut tx, s).await?),
            None => None,
        };
        sqlx::query(
            "INSERT INTO aquabot_studies (study_id, kind, experiment_spec_id, task_spec_id, episode_budget, created_at) VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(&study.kind)
        .bind(exp_id)
        .bind(task_id)
        .bind(study.episode_budget)
        .bind(now_text())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(StudyId(id))
    }

    async fn find_study(&self, name: &str) -> Result<Option<StudyId>, StoreError> {
        let id: Option<i64> = sqlx::query_scalar("SELECT study_id FROM studies WHERE study_name = ?")
            .bind(name)
            .fetch_optional(&self.pool)
            .await?;
        Ok(id.map(StudyId))
    }

    async fn start_trial(&self, study: StudyId, trial: &NewTrial) -> Result<TrialRef, StoreError> {
        // With no number asked for, the next one is always taken.
        self.insert_trial(study, None, trial).await?.ok_or_else(|| StoreError::Invalid("no trial number".into()))
    }

    async fn claim_trial(&self, study: StudyId, number: i64, trial: &NewTrial) -> Result<Option<TrialRef>, StoreError> {
        self.insert_trial(study, Some(number), trial).await
    }

    async fn heartbeat(&self, trial: TrialRef) -> Result<(), StoreError> {
        sqlx::query("UPDATE trial_heartbeats SET heartbeat = ? WHERE trial_id = ?")
            .bind(now_text())
            .bind(trial.trial_id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn finish_trial(&self, trial: TrialRef, o: &TrialOutcome) -> Result<(), StoreError> {
        if !matches!(o.state, TrialState::Complete | TrialState::Fail) {
            return Err(StoreError::Invalid(format!("a trial ends COMPLETE or FAIL, not {}", o.state.as_str())));
        }
        let mut tx = self.write_tx().await?;
        let state: String = sqlx::query_scalar("SELECT state FROM trials WHERE trial_id = ?")
            .bind(trial.trial_id)
            .fetch_one(&mut *tx)
            .await?;
        if state != "RUNNING" {
            return Err(StoreError::NotRunning { trial_id: trial.trial_id, state });
        }
        sqlx::query("UPDATE trials SET state = ?, datetime_complete = ? WHERE trial_id = ?")
            .bind(o.state.as_str())
            .bind(now_text())
            .bind(trial.trial_id)
            .execute(&mut *tx)
            .await?;
        if let Some(v) = o.value {
            let stored = if v.is_finite() { Some(v) } else { None };
            sqlx::query("INSERT INTO trial_values (trial_id, objective, value, value_type) VALUES (?, 0, ?, ?)")
                .bind(trial.trial_id)
                .bind(stored)
                .bind(value_type(v))
                .execute(&mut *tx)
                .await?;
        }
        sqlx::query(
            "UPDATE aquabot_trials SET success = ?, completion_time_s = ?, failure_reason = ?, episode_duration_s = ? WHERE trial_id = ?",
        )
        .bind(o.success)
        .bind(o.completion_time_s)
        .bind(&o.failure_reason)
        .bind(o.episode_duration_s)
        .bind(trial.trial_id)
        .execute(&mut *tx)
        .await?;
        for (k, v) in &o.user_attrs {
            sqlx::query("INSERT OR REPLACE INTO trial_user_attributes (trial_id, key, value_json) VALUES (?, ?, ?)")
                .bind(trial.trial_id)
                .bind(k)
                .bind(v.to_string())
                .execute(&mut *tx)
                .await?;
        }
        for e in &o.events {
            sqlx::query("INSERT INTO aquabot_events (trial_id, t_s, kind, detail) VALUES (?, ?, ?, ?)")
                .bind(trial.trial_id)
                .bind(e.t_s)
                .bind(&e.kind)
                .bind(e.detail.to_string())
                .execute(&mut *tx)
                .await?;
        }
        insert_telemetry(&mut tx, trial, &o.telemetry).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn append_telemetry(&self, trial: TrialRef, rows: &[TelemetryRow]) -> Result<(), StoreError> {
        let mut tx = self.write_tx().await?;
        insert_telemetry(&mut tx, trial, rows).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn abort_stale_trials(&self, study: StudyId, silent_for: Option<Duration>) -> Result<Vec<i64>, StoreError> {
        // Trials beating since the cut-off belong to a live worker. A read first: most calls (a
        // worker looking before each trial) find nothing stale and take no write lock.
        let cutoff = silent_for.map(|g| {
            let g = chrono::Duration::from_std(g).unwrap_or(chrono::Duration::MAX);
            (chrono::Utc::now() - g).format("%Y-%m-%d %H:%M:%S%.6f").to_string()
        });
        if stale_trials(&self.pool, study, cutoff.as_deref()).await?.is_empty() {
            return Ok(Vec::new());
        }
        let mut tx = self.write_tx().await?;
        let stale = stale_trials(&mut *tx, study, cutoff.as_deref()).await?;
        let now = now_text();
        let detail = super::rows::abort_detail(silent_for);
        for (trial_id, _) in &stale {
            sqlx::query("UPDATE trials SET state = 'FAIL', datetime_complete = ? WHERE trial_id = ?")
                .bind(&now)
                .bind(trial_id)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE aquabot_trials SET success = 0, failure_reason = 'aborted' WHERE trial_id = ?")
                .bind(trial_id)
                .execute(&mut *tx)
                .await?;
            sqlx::query("INSERT INTO aquabot_events (trial_id, t_s, kind, detail) VALUES (?, 0, 'aborted', ?)")
                .bind(trial_id)
                .bind(&detail)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(stale.into_iter().map(|(_, n)| n).collect())
    }

    async fn record_recommendation(&self, study: StudyId, rec: &Recommendation) -> Result<(), StoreError> {
        let params = serde_json::to_string(&rec.params).map_err(|e| StoreError::Invalid(e.to_string()))?;
        let mut tx = self.write_tx().await?;
        sqlx::query(
            "INSERT INTO aquabot_recommendations (study_id, trials_used, method, params, predicted_value, predicted_success, predicted_time_s, created_at)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (study_id, trials_used) DO NOTHING",
        )
        .bind(study.0)
        .bind(rec.trials_used)
        .bind(&rec.method)
        .bind(params)
        .bind(rec.predicted_value)
        .bind(rec.predicted_success)
        .bind(rec.predicted_time_s)
        .bind(now_text())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    async fn recommendation(&self, study: StudyId) -> Result<Option<Recommendation>, StoreError> {
        let row = sqlx::query(
            "SELECT trials_used, method, params, predicted_value, predicted_success, predicted_time_s
             FROM aquabot_recommendations WHERE study_id = ? ORDER BY trials_used DESC LIMIT 1",
        )
        .bind(study.0)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            let params = super::rows::recommendation_params(r.get::<&str, _>(2))?;
            Ok(Recommendation {
                trials_used: r.get(0),
                method: r.get(1),
                params,
                predicted_value: r.get(3),
                predicted_success: r.get(4),
                predicted_time_s: r.get(5),
            })
        })
        .transpose()
    }

    async fn trials(&self, study: StudyId) -> Result<Vec<TrialRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT t.trial_id, t.number, t.state, v.value, v.value_type, a.mode, a.success, a.completion_time_s, a.failure_reason, a.variant, a.task_name, a.seed
             FROM trials t
             LEFT JOIN trial_values v ON v.trial_id = t.trial_id AND v.objective = 0
             LEFT JOIN aquabot_trials a ON a.trial_id = t.trial_id
             WHERE t.study_id = ? ORDER BY t.number",
        )
        .bind(study.0)
        .fetch_all(&self.pool)
        .await?;
        let params = sqlx::query(
            "SELECT p.trial_id, p.param_name, p.param_value FROM trial_params p JOIN trials t ON t.trial_id = p.trial_id WHERE t.study_id = ?",
        )
        .bind(study.0)
        .fetch_all(&self.pool)
        .await?;
        let attrs = sqlx::query(
            "SELECT s.trial_id, s.key, s.value_json FROM trial_system_attributes s JOIN trials t ON t.trial_id = s.trial_id WHERE t.study_id = ?",
        )
        .bind(study.0)
        .fetch_all(&self.pool)
        .await?;
        let rows = rows
            .into_iter()
            .map(|r| super::rows::TrialRow {
                trial_id: r.get(0),
                number: r.get(1),
                state: r.get(2),
                value: r.get(3),
                value_type: r.get(4),
                mode: r.get(5),
                success: r.get(6),
                completion_time_s: r.get(7),
                failure_reason: r.get(8),
                variant: r.get(9),
                task_name: r.get(10),
                seed: r.get(11),
            })
            .collect();
        let params = params.into_iter().map(|p| (p.get(0), p.get(1), p.get(2))).collect();
        let attrs = attrs.into_iter().map(|a| (a.get(0), a.get(1), a.get(2))).collect();
        super::rows::assemble(rows, params, attrs)
    }
}

/// The study's RUNNING trials (number order) whose last heartbeat is before `cutoff` (Optuna's
/// DATETIME text, which sorts as time), or every one with no cut-off.
async fn stale_trials<'e, E: sqlx::Executor<'e, Database = Sqlite>>(
    ex: E,
    study: StudyId,
    cutoff: Option<&str>,
) -> Result<Vec<(i64, i64)>, sqlx::Error> {
    sqlx::query_as(
        "SELECT t.trial_id, t.number FROM trials t LEFT JOIN trial_heartbeats h ON h.trial_id = t.trial_id \
         WHERE t.study_id = ?1 AND t.state = 'RUNNING' AND (?2 IS NULL OR h.heartbeat IS NULL OR h.heartbeat < ?2) \
         ORDER BY t.number",
    )
    .bind(study.0)
    .bind(cutoff)
    .fetch_all(ex)
    .await
}

/// Appends rows after the trial's existing telemetry, numbering steps on.
async fn insert_telemetry(
    tx: &mut Transaction<'static, Sqlite>,
    trial: TrialRef,
    rows: &[TelemetryRow],
) -> Result<(), StoreError> {
    if rows.is_empty() {
        return Ok(());
    }
    let first: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM aquabot_telemetry WHERE trial_id = ?")
        .bind(trial.trial_id)
        .fetch_one(&mut **tx)
        .await?;
    for (k, r) in rows.iter().enumerate() {
        sqlx::query(
            "INSERT INTO aquabot_telemetry (trial_id, step, t_s, x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad, u_mps, v_mps, w_mps, gripper_opening, action) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(trial.trial_id)
        .bind(first + k as i64)
        .bind(r.t_s)
        .bind(r.position_m[0])
        .bind(r.position_m[1])
        .bind(r.position_m[2])
        .bind(r.rpy_rad[0])
        .bind(r.rpy_rad[1])
        .bind(r.rpy_rad[2])
        .bind(r.velocity_body_mps[0])
        .bind(r.velocity_body_mps[1])
        .bind(r.velocity_body_mps[2])
        .bind(r.gripper_opening)
        .bind(serde_json::to_string(&r.action).unwrap_or_default())
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}

/// Parses a `sqlite:` URL or a plain path.
pub fn path_from_arg(arg: &str) -> PathBuf {
    let s = arg
        .strip_prefix("sqlite:///")
        .or_else(|| arg.strip_prefix("sqlite://"))
        .or_else(|| arg.strip_prefix("sqlite:"))
        .unwrap_or(arg);
    PathBuf::from_str(s).unwrap_or_else(|_| PathBuf::from(arg))
}
