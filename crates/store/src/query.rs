//! Read-only SQL over a store, for `aquabot sql` and for users' own questions, and the typed
//! read-only queries of reports ([`studies`], [`trial_extras`]) on a store opened with
//! [`SqliteStore::open_read_only`].
//!
//! The connection is opened read-only (`mode=ro`) with `PRAGMA query_only`, so no statement can
//! change the file, whatever it says; a write is refused with an error that says so.

use std::collections::BTreeMap;
use std::path::Path;

use sqlx::sqlite::{SqliteConnectOptions, SqliteRow};
use sqlx::{Column, ConnectOptions, Connection, Row, TypeInfo, ValueRef};

use super::{PgStore, SqliteStore, StoreError, StudyId};

/// The result of a query: column names and rows of display text (NULL as an empty cell).
#[derive(Clone, Debug, PartialEq)]
pub struct QueryResult {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Option<String>>>,
}

/// Runs one statement read-only against the store at `path` (a file, or a PostgreSQL URL).
pub async fn run_read_only(path: &Path, sql: &str) -> Result<QueryResult, StoreError> {
    if let Some(url) = super::postgres::url_of(path) {
        return run_read_only_pg(url, sql).await;
    }
    super::sqlite::require_file(path)?;
    // The user's own statement, however long it takes, is no warning: sqlx's slow-statement
    // log (stderr, after 1 s) is off.
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .create_if_missing(false)
        .pragma("query_only", "ON")
        .disable_statement_logging();
    let mut conn =
        opts.connect().await.map_err(|source| StoreError::Open { path: path.display().to_string(), source })?;
    let result = sqlx::query(sqlx::AssertSqlSafe(sql.to_string())).fetch_all(&mut conn).await;
    let _ = conn.close().await;
    let rows = result.map_err(|e| match &e {
        sqlx::Error::Database(db) if is_write_refusal(db.message()) => StoreError::Invalid(format!(
            "`aquabot sql` is read-only and refused a statement that writes ({}); the file is unchanged",
            db.message()
        )),
        _ => StoreError::Sql(e),
    })?;
    let columns: Vec<String> =
        rows.first().map(|r| r.columns().iter().map(|c| c.name().to_string()).collect()).unwrap_or_default();
    let rows = rows.iter().map(row_text).collect();
    Ok(QueryResult { columns, rows })
}

/// One statement in a READ ONLY transaction on PostgreSQL, rolled back. Each row comes back
/// as PostgreSQL's own JSON of it (`row_to_json`), so every column type (enums, NUMERIC,
/// TIMESTAMP) reads as text; the column order is the statement's, as the server describes it.
async fn run_read_only_pg(url: &str, sql: &str) -> Result<QueryResult, StoreError> {
    use sqlx::postgres::PgConnectOptions;
    use sqlx::Executor;
    let name = super::postgres::redact(url);
    let opts: PgConnectOptions = url.parse().map_err(|source| StoreError::Open { path: name.clone(), source })?;
    let mut conn = opts
        .disable_statement_logging()
        .connect()
        .await
        .map_err(|source| StoreError::Open { path: name.clone(), source })?;
    let statement = sql.trim().trim_end_matches(';').to_string();
    let result = async {
        conn.execute("BEGIN READ ONLY").await?;
        let columns: Vec<String> = conn
            .describe(sqlx::SqlSafeStr::into_sql_str(sqlx::AssertSqlSafe(statement.clone())))
            .await?
            .columns()
            .iter()
            .map(|c| c.name().to_string())
            .collect();
        if columns.is_empty() {
            // No rows to show (a SET, or a write, which the transaction refuses).
            conn.execute(sqlx::AssertSqlSafe(statement.clone())).await?;
            return Ok((columns, Vec::new()));
        }
        // A CTE holds a query or a write's RETURNING alike (the transaction refuses the write).
        let wrapped = format!("WITH q AS ({statement}) SELECT row_to_json(q)::text FROM q");
        let rows: Vec<String> = sqlx::query_scalar(sqlx::AssertSqlSafe(wrapped)).fetch_all(&mut conn).await?;
        Ok::<_, sqlx::Error>((columns, rows))
    }
    .await;
    let _ = conn.execute("ROLLBACK").await;
    let _ = conn.close().await;
    let (columns, rows) = result.map_err(|e| match &e {
        sqlx::Error::Database(db) if db.code().as_deref() == Some("25006") => StoreError::Invalid(format!(
            "`aquabot sql` is read-only and refused a statement that writes ({}); the database is unchanged",
            db.message()
        )),
        _ => StoreError::Sql(e),
    })?;
    let rows = rows
        .iter()
        .map(|json| {
            let row: serde_json::Map<String, serde_json::Value> = serde_json::from_str(json).unwrap_or_default();
            columns
                .iter()
                .map(|c| match row.get(c) {
                    None | Some(serde_json::Value::Null) => None,
                    Some(serde_json::Value::String(s)) => Some(s.clone()),
                    Some(v) => Some(v.to_string()),
                })
                .collect()
        })
        .collect();
    Ok(QueryResult { columns, rows })
}

fn is_write_refusal(msg: &str) -> bool {
    let m = msg.to_ascii_lowercase();
    m.contains("readonly") || m.contains("read-only") || m.contains("query_only")
}

fn row_text(r: &SqliteRow) -> Vec<Option<String>> {
    (0..r.len())
        .map(|i| {
            let raw = r.try_get_raw(i).ok()?;
            if raw.is_null() {
                return None;
            }
            let ty = raw.type_info().name().to_string();
            match ty.as_str() {
                "INTEGER" | "BOOLEAN" => r.try_get::<i64, _>(i).ok().map(|v| v.to_string()),
                "REAL" => r.try_get::<f64, _>(i).ok().map(|v| v.to_string()),
                "BLOB" => r.try_get::<Vec<u8>, _>(i).ok().map(|b| format!("<{} bytes>", b.len())),
                _ => r.try_get::<String, _>(i).ok(),
            }
        })
        .collect()
}

/// A study as reports list it.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyInfo {
    pub id: StudyId,
    pub name: String,
    /// The campaign kind (`self_learning`, `evaluate`, `sweep`, `transfer`); None for a study
    /// that AquaBot did not create (e.g. one made by Optuna itself).
    pub kind: Option<String>,
}

/// Every study of the store, in creation order; an error naming the file if it is not an
/// AquaBot store (an empty file, another SQLite database).
pub async fn studies(store: &super::AnyStore) -> Result<Vec<StudyInfo>, StoreError> {
    match store {
        super::AnyStore::Sqlite(s) => sqlite_studies(s).await,
        super::AnyStore::Postgres(p) => pg_studies(p).await,
    }
}

async fn sqlite_studies(store: &SqliteStore) -> Result<Vec<StudyInfo>, StoreError> {
    let tables: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'
         AND name IN ('studies', 'trials', 'aquabot_studies', 'aquabot_trials', 'aquabot_events')",
    )
    .fetch_one(store.pool())
    .await?;
    if tables < 5 {
        return Err(StoreError::Invalid(format!(
            "`{}` is not an AquaBot store: it lacks the studies/trials/aquabot_* tables",
            store.path().display()
        )));
    }
    let rows = sqlx::query(
        "SELECT s.study_id, s.study_name, a.kind FROM studies s
         LEFT JOIN aquabot_studies a ON a.study_id = s.study_id ORDER BY s.study_id",
    )
    .fetch_all(store.pool())
    .await?;
    Ok(rows.iter().map(|r| StudyInfo { id: StudyId(r.get(0)), name: r.get(1), kind: r.get(2) }).collect())
}

/// The trial system attribute naming a `bc` policy's decoder (`mlp`, `diffusion`, `act`, read
/// from its checkpoint when the trial was claimed).
pub const DECODER_ATTR: &str = "aquabot:decoder";

/// What reports need of a trial beyond [`super::TrialRecord`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrialExtras {
    /// The policy kind that acted (`scripted_expert`, `bc`, ...).
    pub policy_kind: Option<String>,
    /// A `bc` policy's decoder ([`DECODER_ATTR`]).
    pub decoder: Option<String>,
    /// The distinct `kind`s of the objects its `scene` events list (detail
    /// `{"objects": [{"name": .., "kind": ..}, ..]}`), sorted; empty without such events.
    pub object_kinds: Vec<String>,
}

/// A JSON-encoded string attribute's text.
fn json_string(value: String) -> Option<String> {
    serde_json::from_str::<String>(&value).ok()
}

/// [`TrialExtras`] of every trial of `study`, by trial_id.
pub async fn trial_extras(store: &super::AnyStore, study: StudyId) -> Result<BTreeMap<i64, TrialExtras>, StoreError> {
    match store {
        super::AnyStore::Sqlite(s) => sqlite_trial_extras(s, study).await,
        super::AnyStore::Postgres(p) => pg_trial_extras(p, study).await,
    }
}

async fn sqlite_trial_extras(store: &SqliteStore, study: StudyId) -> Result<BTreeMap<i64, TrialExtras>, StoreError> {
    let mut out: BTreeMap<i64, TrialExtras> = BTreeMap::new();
    let policies = sqlx::query(
        "SELECT a.trial_id, a.policy_kind FROM aquabot_trials a JOIN trials t ON t.trial_id = a.trial_id
         WHERE t.study_id = ?",
    )
    .bind(study.0)
    .fetch_all(store.pool())
    .await?;
    for r in policies {
        out.entry(r.get(0)).or_default().policy_kind = r.get(1);
    }
    let decoders = sqlx::query(
        "SELECT a.trial_id, a.value_json FROM trial_system_attributes a JOIN trials t ON t.trial_id = a.trial_id
         WHERE t.study_id = ? AND a.key = ?",
    )
    .bind(study.0)
    .bind(DECODER_ATTR)
    .fetch_all(store.pool())
    .await?;
    for r in decoders {
        out.entry(r.get(0)).or_default().decoder = json_string(r.get(1));
    }
    let kinds = sqlx::query(
        "SELECT DISTINCT e.trial_id, json_extract(o.value, '$.kind') AS object_kind
         FROM aquabot_events e JOIN trials t ON t.trial_id = e.trial_id, json_each(e.detail, '$.objects') o
         WHERE t.study_id = ? AND e.kind = ? AND json_valid(e.detail) AND object_kind IS NOT NULL
         ORDER BY e.trial_id, object_kind",
    )
    .bind(study.0)
    .bind(crate::EventKind::Scene.as_str())
    .fetch_all(store.pool())
    .await?;
    for r in kinds {
        out.entry(r.get(0)).or_default().object_kinds.push(r.get(1));
    }
    Ok(out)
}

/// Every study, in creation order (a report's list); an error if AquaBot's tables are missing.
async fn pg_studies(store: &PgStore) -> Result<Vec<StudyInfo>, StoreError> {
    let tables: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM information_schema.tables WHERE table_schema = current_schema()
         AND table_name IN ('studies', 'trials', 'aquabot_studies', 'aquabot_trials', 'aquabot_events')",
    )
    .fetch_one(store.pool())
    .await?;
    if tables < 5 {
        return Err(StoreError::Invalid(format!(
            "`{}` is not an AquaBot store: it lacks the studies/trials/aquabot_* tables",
            store.name()
        )));
    }
    let rows = sqlx::query(
        "SELECT s.study_id, s.study_name, a.kind FROM studies s
         LEFT JOIN aquabot_studies a ON a.study_id = s.study_id ORDER BY s.study_id",
    )
    .fetch_all(store.pool())
    .await?;
    Ok(rows
        .iter()
        .map(|r| StudyInfo { id: StudyId(r.get::<i32, _>(0).into()), name: r.get(1), kind: r.get(2) })
        .collect())
}

/// What a report needs of each trial of `study` beyond its record, by trial_id.
async fn pg_trial_extras(store: &PgStore, study: StudyId) -> Result<BTreeMap<i64, TrialExtras>, StoreError> {
    let mut out: BTreeMap<i64, TrialExtras> = BTreeMap::new();
    let policies = sqlx::query(
        "SELECT a.trial_id, a.policy_kind FROM aquabot_trials a JOIN trials t ON t.trial_id = a.trial_id
         WHERE t.study_id = $1",
    )
    .bind(study.0 as i32)
    .fetch_all(store.pool())
    .await?;
    for r in policies {
        out.entry(r.get::<i32, _>(0).into()).or_default().policy_kind = r.get(1);
    }
    let decoders = sqlx::query(
        "SELECT a.trial_id, a.value_json FROM trial_system_attributes a JOIN trials t ON t.trial_id = a.trial_id
         WHERE t.study_id = $1 AND a.key = $2",
    )
    .bind(study.0 as i32)
    .bind(DECODER_ATTR)
    .fetch_all(store.pool())
    .await?;
    for r in decoders {
        out.entry(r.get::<i32, _>(0).into()).or_default().decoder = json_string(r.get(1));
    }
    let kinds = sqlx::query(
        "SELECT DISTINCT e.trial_id, o.value->>'kind' AS object_kind
         FROM aquabot_events e JOIN trials t ON t.trial_id = e.trial_id,
         jsonb_array_elements(CASE WHEN jsonb_typeof(e.detail::jsonb -> 'objects') = 'array'
                                   THEN e.detail::jsonb -> 'objects' ELSE '[]'::jsonb END) o
         WHERE t.study_id = $1 AND e.kind = $2 AND o.value->>'kind' IS NOT NULL
         ORDER BY 1, 2",
    )
    .bind(study.0 as i32)
    .bind(crate::EventKind::Scene.as_str())
    .fetch_all(store.pool())
    .await?;
    for r in kinds {
        out.entry(r.get::<i32, _>(0).into()).or_default().object_kinds.push(r.get(1));
    }
    Ok(out)
}
