//! What an SQLite file holds, read without changing it: a trial store, a demonstration dataset,
//! nothing yet, or tables of something else; and the newest schema migration applied to it.
//!
//! Opening a store or a dataset looks first, so a dataset given where a store belongs (or the
//! reverse), or a file a newer AquaBot has migrated past what this build knows, is refused by
//! name before any migration runs: nothing in the file is changed.

use std::path::Path;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqlitePoolOptions};
use sqlx::Row;

use super::StoreError;

/// Which of AquaBot's files an SQLite file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Holds {
    /// No tables yet (a new or empty file): either kind may be created in it.
    Nothing,
    /// A trial store (`aquabot run`, `ask`/`tell`): Optuna's `studies` and `trials`.
    TrialStore,
    /// A demonstration dataset (`aquabot demos collect`, `teleop`): `demo_episodes`.
    Dataset,
    /// Tables, but neither kind's.
    Other,
}

impl Holds {
    /// The kind, as a sentence's object ("a trial store").
    pub fn describe(self) -> &'static str {
        match self {
            Holds::Nothing => "an empty SQLite file",
            Holds::TrialStore => "a trial store (the file `aquabot run` records campaigns in)",
            Holds::Dataset => "a demonstration dataset (the file `aquabot demos collect` writes)",
            Holds::Other => "an SQLite file of another program (neither a trial store nor a demonstration dataset)",
        }
    }
}

/// Why a file cannot be opened as the kind wanted: it holds another, or a newer AquaBot has
/// migrated it past what this build knows. Displayed as the end of a sentence about the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mismatch {
    Kind { holds: Holds, want: Holds },
    Newer { version: i64, known: i64 },
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::Kind { holds, want } => write!(f, "is {}, not {}", holds.describe(), want.describe()),
            Mismatch::Newer { version, known } => write!(
                f,
                "was written by a newer AquaBot: its schema is at migration {version}, this build knows up to \
                 {known}; open it with that version or a later one, or give another file (nothing in it was changed)"
            ),
        }
    }
}

/// What [`inspect`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileKind {
    pub holds: Holds,
    /// The newest migration applied (sqlx's `_sqlx_migrations`), if any.
    pub newest_migration: Option<i64>,
}

impl FileKind {
    /// Why this file cannot be opened as `want` by this build (none: it can; a file with no
    /// tables yet can be either kind).
    pub fn mismatch(&self, want: Holds) -> Option<Mismatch> {
        if self.holds != want && self.holds != Holds::Nothing {
            return Some(Mismatch::Kind { holds: self.holds, want });
        }
        use super::migrators::{newest, DATASET, TRIAL_STORE};
        let known = match want {
            Holds::Dataset => newest(&DATASET),
            _ => newest(&TRIAL_STORE),
        };
        self.newest_migration.filter(|v| *v > known).map(|version| Mismatch::Newer { version, known })
    }
}

/// Reads `path`'s tables and migration table read-only (`mode=ro`, `query_only`), with SQLite's
/// locking, so a writer at work is read consistently: the file must exist and be SQLite (an
/// empty file is SQLite with no tables).
pub async fn inspect(path: &Path) -> Result<FileKind, StoreError> {
    inspect_with(path, false).await
}

/// As [`inspect`], but opened `immutable`: no lock is taken and not even the shared-memory and
/// WAL files a reader of a WAL database makes appear, so the folder is left exactly as it was.
/// What is not checkpointed into the file yet is not seen, and a writer at work may make the
/// read fail: use its answer as evidence, and its failure as no answer.
pub async fn inspect_untouched(path: &Path) -> Result<FileKind, StoreError> {
    inspect_with(path, true).await
}

async fn inspect_with(path: &Path, immutable: bool) -> Result<FileKind, StoreError> {
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .immutable(immutable)
        .create_if_missing(false)
        .pragma("query_only", "ON")
        .busy_timeout(Duration::from_secs(30));
    let open = |source| StoreError::Open { path: path.display().to_string(), source };
    let pool = SqlitePoolOptions::new().max_connections(1).connect_with(opts).await.map_err(open)?;
    let found = async {
        let names: Vec<String> = sqlx::query("SELECT name FROM sqlite_master WHERE type = 'table'")
            .fetch_all(&pool)
            .await?
            .iter()
            .map(|r| r.get::<String, _>(0))
            .collect();
        let has = |t: &str| names.iter().any(|n| n == t);
        let holds = if has("studies") && has("trials") {
            Holds::TrialStore
        } else if has("demo_episodes") {
            Holds::Dataset
        } else if names.iter().all(|n| n == "_sqlx_migrations" || n.starts_with("sqlite_")) {
            Holds::Nothing
        } else {
            Holds::Other
        };
        let newest_migration = if has("_sqlx_migrations") {
            sqlx::query("SELECT MAX(version) FROM _sqlx_migrations").fetch_one(&pool).await?.get::<Option<i64>, _>(0)
        } else {
            None
        };
        Ok::<_, sqlx::Error>(FileKind { holds, newest_migration })
    }
    .await;
    pool.close().await;
    found.map_err(open)
}

/// An error if the file at `path` (if it exists and is not empty) is found to be one this build
/// cannot open as `want` ([`FileKind::mismatch`]). A file that cannot be read is left to the
/// open that follows, which says why.
pub(crate) async fn expect(path: &Path, want: Holds) -> Result<(), StoreError> {
    if std::fs::metadata(path).map(|m| m.len() == 0).unwrap_or(true) {
        return Ok(());
    }
    let Ok(found) = inspect(path).await else { return Ok(()) };
    match found.mismatch(want) {
        Some(why) => Err(StoreError::WrongFile { path: path.display().to_string(), why }),
        None => Ok(()),
    }
}
