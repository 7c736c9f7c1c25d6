//! The PostgreSQL backend of [`TrialStore`], for a study shared by workers on several machines.
//!
//! The schema is Optuna's as optuna creates it on PostgreSQL (enum types, SERIAL keys) plus ours
//! (`migrations/postgres/`, the same migrations as SQLite's in this dialect), so `optuna.load_study`
//! and optuna-dashboard open a study here as on SQLite. sqlx's PostgreSQL migrator holds an
//! advisory lock while it migrates, so workers may open a new database at once.
//!
//! Concurrency: a claim locks its study's row (`SELECT ... FOR UPDATE`) for the transaction that
//! counts the study's trials and inserts the next, so claims on one study are serialised and
//! claims on different studies are not; creating a study takes a transaction-scoped advisory lock.
//! Heartbeats and the grace period are read on the server's clock (`now() AT TIME ZONE 'UTC'`,
//! as Optuna's naive TIMESTAMP columns hold it), so workers whose clocks
//! disagree still agree on which trials are stale.

use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};
use sqlx::{Postgres, Row, Transaction};

use super::sqlite::{distribution_json, now_text, value_type};
use super::{
    Event, NewStudy, NewTrial, Recommendation, SpecText, StoreError, StudyId, TelemetryRow, TrialOutcome, TrialRecord,
    TrialRef, TrialState, TrialStore,
};

/// A trial store in a PostgreSQL database.
#[derive(Clone, Debug)]
pub struct PgStore {
    pool: PgPool,
    /// The URL without its password, for messages.
    name: String,
}

/// The PostgreSQL URL a `--db` argument is, if it is one rather than an SQLite file's path.
pub fn url_of(arg: &std::path::Path) -> Option<&str> {
    arg.to_str().filter(|a| a.starts_with("postgres://") || a.starts_with("postgresql://"))
}

impl PgStore {
    /// Connects to the database at `url` (`postgres://user[:password]@host[:port]/db`) and
    /// applies any migration it lacks.
    pub async fn open(url: &str) -> Result<Self, StoreError> {
        let name = redact(url);
        let opts: PgConnectOptions = url.parse().map_err(|source| StoreError::Open { path: name.clone(), source })?;
        let pool = PgPoolOptions::new()
            .max_connections(4)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(opts)
            .await
            .map_err(|source| StoreError::Open { path: name.clone(), source })?;
        super::migrators::POSTGRES
            .run(&pool)
            .await
            .map_err(|source| StoreError::Migrate { path: name.clone(), source })?;
        Ok(PgStore { pool, name })
    }

    /// Connects to the database at `url` for reading only (a report): no migration is run, and
    /// a database without AquaBot's tables is refused by the first query that needs them.
    pub async fn open_read_only(url: &str) -> Result<Self, StoreError> {
        let name = redact(url);
        let opts: PgConnectOptions = url.parse().map_err(|source| StoreError::Open { path: name.clone(), source })?;
        let pool = PgPoolOptions::new()
            .max_connections(2)
            .after_connect(|conn, _| {
                Box::pin(async move {
                    sqlx::Executor::execute(conn, "SET default_transaction_read_only = on").await.map(|_| ())
                })
            })
            .connect_with(opts)
            .await
            .map_err(|source| StoreError::Open { path: name.clone(), source })?;
        Ok(PgStore { pool, name })
    }

    pub(crate) fn pool(&self) -> &PgPool {
        &self.pool
    }

    /// The database, named without its password.
    pub fn name(&self) -> &str {
        &self.name
    }

    pub async fn close(self) {
        self.pool.close().await;
    }

    /// The experiment and task texts a study was created with: ((path, text), (path, text)).
    pub async fn study_specs(
        &self,
        study: StudyId,
    ) -> Result<Option<((String, String), (String, String))>, StoreError> {
        let row = sqlx::query(
            "SELECT e.path, e.text, t.path, t.text FROM aquabot_studies s
             JOIN aquabot_specs e ON e.spec_id = s.experiment_spec_id
             JOIN aquabot_specs t ON t.spec_id = s.task_spec_id WHERE s.study_id = $1",
        )
        .bind(study.0)
        .fetch_optional(&self.pool)
        .await?;
        Ok(row.map(|r| ((r.get(0), r.get(1)), (r.get(2), r.get(3)))))
    }

    /// Trial number `number` of `study`.
    pub async fn trial_by_number(&self, study: StudyId, number: i64) -> Result<Option<TrialRef>, StoreError> {
        let id: Option<i32> = sqlx::query_scalar("SELECT trial_id FROM trials WHERE study_id = $1 AND number = $2")
            .bind(study.0)
            .bind(number)
            .fetch_optional(&self.pool)
            .await?;
        Ok(id.map(|trial_id| TrialRef { trial_id: trial_id.into(), number }))
    }

    /// The events of one trial, in time order.
    pub async fn events(&self, trial: TrialRef) -> Result<Vec<Event>, StoreError> {
        let rows = sqlx::query("SELECT t_s, kind, detail FROM aquabot_events WHERE trial_id = $1 ORDER BY event_id")
            .bind(trial.trial_id as i32)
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

    async fn spec_id(tx: &mut Transaction<'static, Postgres>, spec: &SpecText) -> Result<i64, StoreError> {
        sqlx::query("INSERT INTO aquabot_specs (sha256, kind, path, text, created_at) VALUES ($1, $2, $3, $4, (now() AT TIME ZONE 'UTC')) \
             ON CONFLICT (sha256) DO NOTHING")
        .bind(&spec.sha256)
        .bind(spec.kind)
        .bind(&spec.path)
        .bind(&spec.text)
        .execute(&mut **tx)
        .await?;
        let id: i32 = sqlx::query_scalar("SELECT spec_id FROM aquabot_specs WHERE sha256 = $1")
            .bind(&spec.sha256)
            .fetch_one(&mut **tx)
            .await?;
        Ok(id.into())
    }

    /// Inserts a RUNNING trial numbered as the study's next (its row locked meanwhile); with
    /// `want` only if that is `want`.
    async fn insert_trial(
        &self,
        study: StudyId,
        want: Option<i64>,
        trial: &NewTrial,
    ) -> Result<Option<TrialRef>, StoreError> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT study_id FROM studies WHERE study_id = $1 FOR UPDATE")
            .bind(study.0 as i32)
            .fetch_one(&mut *tx)
            .await?;
        let number: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM trials WHERE study_id = $1")
            .bind(study.0 as i32)
            .fetch_one(&mut *tx)
            .await?;
        if want.is_some_and(|w| w != number) {
            return Ok(None);
        }
        let trial_id: i32 = sqlx::query_scalar(
            "INSERT INTO trials (number, study_id, state, datetime_start) VALUES ($1, $2, 'RUNNING', $3::timestamp) RETURNING trial_id",
        )
        .bind(number as i32)
        .bind(study.0 as i32)
        .bind(now_text())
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
                "INSERT INTO trial_params (trial_id, param_name, param_value, distribution_json) VALUES ($1, $2, $3, $4)",
            )
            .bind(trial_id)
            .bind(&p.name)
            .bind(p.value)
            .bind(distribution_json(p))
            .execute(&mut *tx)
            .await?;
        }
        sqlx::query("INSERT INTO trial_heartbeats (trial_id, heartbeat) VALUES ($1, (now() AT TIME ZONE 'UTC'))")
            .bind(trial_id)
            .execute(&mut *tx)
            .await?;
        for (k, v) in &trial.system_attrs {
            sqlx::query("INSERT INTO trial_system_attributes (trial_id, key, value_json) VALUES ($1, $2, $3)")
                .bind(trial_id)
                .bind(k)
                .bind(v.to_string())
                .execute(&mut *tx)
                .await?;
        }
        let task_spec_id: Option<i32> = match &trial.task_sha256 {
            Some(h) => {
                sqlx::query_scalar("SELECT spec_id FROM aquabot_specs WHERE sha256 = $1")
                    .bind(h)
                    .fetch_optional(&mut *tx)
                    .await?
            }
            None => None,
        };
        sqlx::query(
            "INSERT INTO aquabot_trials (trial_id, mode, seed, backend, task_name, task_spec_id, policy_kind, checkpoint_sha256, variant, localisation) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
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
        Ok(Some(TrialRef { trial_id: trial_id.into(), number }))
    }
}

/// `url` with its password replaced by `***`.
pub(crate) fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let creds = &url[scheme + 3..at];
            match creds.find(':') {
                Some(colon) => format!("{}{}:***{}", &url[..scheme + 3], &creds[..colon], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

impl TrialStore for PgStore {
    async fn get_or_create_study(&self, study: &NewStudy) -> Result<StudyId, StoreError> {
        let mut tx = self.pool.begin().await?;
        // One creator at a time: two workers starting a new study together make it once.
        sqlx::query("SELECT pg_advisory_xact_lock(hashtext('aquabot: create study'))").execute(&mut *tx).await?;
        let existing: Option<i32> = sqlx::query_scalar("SELECT study_id FROM studies WHERE study_name = $1")
            .bind(&study.name)
            .fetch_optional(&mut *tx)
            .await?;
        if let Some(id) = existing {
            tx.rollback().await?;
            return Ok(StudyId(id.into()));
        }
        let id: i32 = sqlx::query_scalar("INSERT INTO studies (study_name) VALUES ($1) RETURNING study_id")
            .bind(&study.name)
            .fetch_one(&mut *tx)
            .await?;
        sqlx::query("INSERT INTO study_directions (direction, study_id, objective) VALUES ('MINIMIZE', $1, 0)")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        for (k, v) in &study.user_attrs {
            sqlx::query("INSERT INTO study_user_attributes (study_id, key, value_json) VALUES ($1, $2, $3)")
                .bind(id)
                .bind(k)
                .bind(v.to_string())
                .execute(&mut *tx)
                .await?;
        }
        let exp_id = match &study.experiment {
            Some(s) => Some(Self::spec_id(&mut tx, s).await? as i32),
            None => None,
        };
        let task_id = match &study.task {
            Some(s) => Some(Self::spec_id(&mut tx, s).await? as i32),
            None => None,
        };
        sqlx::query("INSERT INTO aquabot_studies (study_id, kind, experiment_spec_id, task_spec_id, episode_budget, created_at) \
             VALUES ($1, $2, $3, $4, $5, (now() AT TIME ZONE 'UTC'))")
        .bind(id)
        .bind(&study.kind)
        .bind(exp_id)
        .bind(task_id)
        .bind(study.episode_budget)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(StudyId(id.into()))
    }

    async fn find_study(&self, name: &str) -> Result<Option<StudyId>, StoreError> {
        let id: Option<i32> = sqlx::query_scalar("SELECT study_id FROM studies WHERE study_name = $1")
            .bind(name)
            .fetch_optional(&self.pool)
            .await?;
        Ok(id.map(|id| StudyId(id.into())))
    }

    async fn start_trial(&self, study: StudyId, trial: &NewTrial) -> Result<TrialRef, StoreError> {
        // With no number asked for, the next one is always taken.
        self.insert_trial(study, None, trial).await?.ok_or_else(|| StoreError::Invalid("no trial number".into()))
    }

    async fn claim_trial(&self, study: StudyId, number: i64, trial: &NewTrial) -> Result<Option<TrialRef>, StoreError> {
        self.insert_trial(study, Some(number), trial).await
    }

    async fn heartbeat(&self, trial: TrialRef) -> Result<(), StoreError> {
        sqlx::query("UPDATE trial_heartbeats SET heartbeat = (now() AT TIME ZONE 'UTC') WHERE trial_id = $1")
            .bind(trial.trial_id as i32)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn append_telemetry(&self, trial: TrialRef, rows: &[TelemetryRow]) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        insert_telemetry(&mut tx, trial, rows).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn finish_trial(&self, trial: TrialRef, o: &TrialOutcome) -> Result<(), StoreError> {
        if !matches!(o.state, TrialState::Complete | TrialState::Fail) {
            return Err(StoreError::Invalid(format!("a trial ends COMPLETE or FAIL, not {}", o.state.as_str())));
        }
        let id = trial.trial_id as i32;
        let mut tx = self.pool.begin().await?;
        let state: String = sqlx::query_scalar("SELECT state::text FROM trials WHERE trial_id = $1 FOR UPDATE")
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
        if state != "RUNNING" {
            return Err(StoreError::NotRunning { trial_id: trial.trial_id, state });
        }
        sqlx::query("UPDATE trials SET state = $1::trialstate, datetime_complete = $2::timestamp WHERE trial_id = $3")
            .bind(o.state.as_str())
            .bind(now_text())
            .bind(id)
            .execute(&mut *tx)
            .await?;
        if let Some(v) = o.value {
            let stored = if v.is_finite() { Some(v) } else { None };
            sqlx::query(
                "INSERT INTO trial_values (trial_id, objective, value, value_type) VALUES ($1, 0, $2, $3::trialvaluetype)",
            )
            .bind(id)
            .bind(stored)
            .bind(value_type(v))
            .execute(&mut *tx)
            .await?;
        }
        sqlx::query(
            "UPDATE aquabot_trials SET success = $1, completion_time_s = $2, failure_reason = $3, episode_duration_s = $4 WHERE trial_id = $5",
        )
        .bind(o.success as i32)
        .bind(o.completion_time_s)
        .bind(&o.failure_reason)
        .bind(o.episode_duration_s)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        for (k, v) in &o.user_attrs {
            sqlx::query(
                "INSERT INTO trial_user_attributes (trial_id, key, value_json) VALUES ($1, $2, $3) \
                 ON CONFLICT (trial_id, key) DO UPDATE SET value_json = EXCLUDED.value_json",
            )
            .bind(id)
            .bind(k)
            .bind(v.to_string())
            .execute(&mut *tx)
            .await?;
        }
        for e in &o.events {
            sqlx::query("INSERT INTO aquabot_events (trial_id, t_s, kind, detail) VALUES ($1, $2, $3, $4)")
                .bind(id)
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

    async fn abort_stale_trials(&self, study: StudyId, silent_for: Option<Duration>) -> Result<Vec<i64>, StoreError> {
        let grace = silent_for.map(|g| g.as_secs_f64());
        let mut tx = self.pool.begin().await?;
        // Locked as they are read: a worker finishing one of them waits, then finds it FAIL.
        let stale: Vec<(i32, i32)> = sqlx::query_as("SELECT t.trial_id, t.number FROM trials t LEFT JOIN trial_heartbeats h ON h.trial_id = t.trial_id \
             WHERE t.study_id = $1 AND t.state = 'RUNNING' \
             AND ($2::float8 IS NULL OR h.heartbeat IS NULL OR h.heartbeat < (now() AT TIME ZONE 'UTC') - make_interval(secs => $2::float8)) \
             ORDER BY t.number FOR UPDATE OF t SKIP LOCKED")
        .bind(study.0 as i32)
        .bind(grace)
        .fetch_all(&mut *tx)
        .await?;
        if stale.is_empty() {
            tx.rollback().await?;
            return Ok(Vec::new());
        }
        let detail = super::rows::abort_detail(silent_for);
        for (trial_id, _) in &stale {
            sqlx::query("UPDATE trials SET state = 'FAIL', datetime_complete = $1::timestamp WHERE trial_id = $2")
                .bind(now_text())
                .bind(trial_id)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE aquabot_trials SET success = 0, failure_reason = 'aborted' WHERE trial_id = $1")
                .bind(trial_id)
                .execute(&mut *tx)
                .await?;
            sqlx::query("INSERT INTO aquabot_events (trial_id, t_s, kind, detail) VALUES ($1, 0, 'aborted', $2)")
                .bind(trial_id)
                .bind(&detail)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(stale.into_iter().map(|(_, n)| n.into()).collect())
    }

    async fn trials(&self, study: StudyId) -> Result<Vec<TrialRecord>, StoreError> {
        let id = study.0 as i32;
        let rows = sqlx::query(
            "SELECT t.trial_id, t.number, t.state::text, v.value, v.value_type::text, a.mode, a.success, a.completion_time_s, \
             a.failure_reason, a.variant, a.task_name, a.seed
             FROM trials t
             LEFT JOIN trial_values v ON v.trial_id = t.trial_id AND v.objective = 0
             LEFT JOIN aquabot_trials a ON a.trial_id = t.trial_id
             WHERE t.study_id = $1 ORDER BY t.number",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let params = sqlx::query(
            "SELECT p.trial_id, p.param_name, p.param_value FROM trial_params p JOIN trials t ON t.trial_id = p.trial_id WHERE t.study_id = $1",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let attrs = sqlx::query(
            "SELECT s.trial_id, s.key, s.value_json FROM trial_system_attributes s JOIN trials t ON t.trial_id = s.trial_id WHERE t.study_id = $1",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let rows = rows
            .into_iter()
            .map(|r| super::rows::TrialRow {
                trial_id: r.get::<i32, _>(0).into(),
                number: r.get::<i32, _>(1).into(),
                state: r.get(2),
                value: r.get(3),
                value_type: r.get(4),
                mode: r.get(5),
                success: r.get::<Option<i32>, _>(6).map(|s| s == 1),
                completion_time_s: r.get(7),
                failure_reason: r.get(8),
                variant: r.get(9),
                task_name: r.get(10),
                seed: r.get(11),
            })
            .collect();
        let params = params.into_iter().map(|p| (p.get::<i32, _>(0).into(), p.get(1), p.get(2))).collect();
        let attrs = attrs.into_iter().map(|a| (a.get::<i32, _>(0).into(), a.get(1), a.get(2))).collect();
        super::rows::assemble(rows, params, attrs)
    }

    async fn record_recommendation(&self, study: StudyId, rec: &Recommendation) -> Result<(), StoreError> {
        let params = serde_json::to_string(&rec.params).map_err(|e| StoreError::Invalid(e.to_string()))?;
        sqlx::query("INSERT INTO aquabot_recommendations (study_id, trials_used, method, params, predicted_value, predicted_success, predicted_time_s, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, (now() AT TIME ZONE 'UTC')) ON CONFLICT (study_id, trials_used) DO NOTHING")
        .bind(study.0 as i32)
        .bind(rec.trials_used as i32)
        .bind(&rec.method)
        .bind(params)
        .bind(rec.predicted_value)
        .bind(rec.predicted_success)
        .bind(rec.predicted_time_s)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn recommendation(&self, study: StudyId) -> Result<Option<Recommendation>, StoreError> {
        let row = sqlx::query(
            "SELECT trials_used, method, params, predicted_value, predicted_success, predicted_time_s
             FROM aquabot_recommendations WHERE study_id = $1 ORDER BY trials_used DESC LIMIT 1",
        )
        .bind(study.0 as i32)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            let params = super::rows::recommendation_params(r.get::<&str, _>(2))?;
            Ok(Recommendation {
                trials_used: r.get::<i32, _>(0).into(),
                method: r.get(1),
                params,
                predicted_value: r.get(3),
                predicted_success: r.get(4),
                predicted_time_s: r.get(5),
            })
        })
        .transpose()
    }
}

/// Appends rows after the trial's existing telemetry, numbering steps on.
async fn insert_telemetry(
    tx: &mut Transaction<'static, Postgres>,
    trial: TrialRef,
    rows: &[TelemetryRow],
) -> Result<(), StoreError> {
    if rows.is_empty() {
        return Ok(());
    }
    let id = trial.trial_id as i32;
    let first: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM aquabot_telemetry WHERE trial_id = $1")
        .bind(id)
        .fetch_one(&mut **tx)
        .await?;
    for (k, r) in rows.iter().enumerate() {
        sqlx::query(
            "INSERT INTO aquabot_telemetry (trial_id, step, t_s, x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad, u_mps, v_mps, w_mps, gripper_opening, action) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14)",
        )
        .bind(id)
        .bind((first + k as i64) as i32)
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
