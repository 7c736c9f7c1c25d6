//! The schema migrations of each kind of database this crate writes, and the newest one this
//! build knows of each (a file migrated past it was written by a newer AquaBot).

use sqlx::migrate::Migrator;

/// A trial store in SQLite: Optuna's schema and ours (`migrations/`).
pub(crate) static TRIAL_STORE: Migrator = sqlx::migrate!("../../migrations");
/// A demonstration dataset (`migrations/demos/`).
pub(crate) static DATASET: Migrator = sqlx::migrate!("../../migrations/demos");
/// A trial store in PostgreSQL (`migrations/postgres/`).
pub(crate) static POSTGRES: Migrator = sqlx::migrate!("../../migrations/postgres");

/// The newest migration `m` holds.
pub(crate) fn newest(m: &Migrator) -> i64 {
    m.iter().map(|m| m.version).max().unwrap_or(0)
}
