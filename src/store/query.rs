//! Read-only SQL over a store, for `aquabot sql` and for users' own questions.
//!
//! The connection is opened read-only (`mode=ro`) with `PRAGMA query_only`, so no statement can
//! change the file, whatever it says; a write is refused with an error that says so.

use std::path::Path;

use sqlx::sqlite::{SqliteConnectOptions, SqliteRow};
use sqlx::{Column, ConnectOptions, Connection, Row, TypeInfo, ValueRef};

use super::StoreError;

/// The result of a query: column names and rows of display text (NULL as an empty cell).
#[derive(Clone, Debug, PartialEq)]
pub struct QueryResult {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Option<String>>>,
}

/// Runs one statement read-only against the store at `path`.
pub async fn run_read_only(path: &Path, sql: &str) -> Result<QueryResult, StoreError> {
    if !path.is_file() {
        return Err(StoreError::Open {
            path: path.display().to_string(),
            source: sqlx::Error::Configuration("no such database file".into()),
        });
    }
    let opts =
        SqliteConnectOptions::new().filename(path).read_only(true).create_if_missing(false).pragma("query_only", "ON");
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
