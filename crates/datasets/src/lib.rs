//! Demonstration datasets in the formats the field trains on. Today: LeRobot's v3.0 layout
//! (`lerobot`), written from and read into our own dataset files (`aquabot_store::demos`), so a
//! dataset recorded here trains in LeRobot and one edited with LeRobot's tools trains here.

pub mod lerobot;
mod parquet_io;
mod stats;

/// What went wrong, naming the file and, where there is one, the feature or column.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The files are not what the format says (or not what we can read yet).
    #[error("{path}: {why}")]
    Format { path: String, why: String },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {source}")]
    Parquet { path: String, source: parquet::errors::ParquetError },
    #[error("{path}: {source}")]
    Arrow { path: String, source: arrow_schema::ArrowError },
    #[error(transparent)]
    Store(#[from] aquabot_store::StoreError),
}

impl DatasetError {
    pub(crate) fn format(path: &std::path::Path, why: impl Into<String>) -> Self {
        DatasetError::Format { path: path.display().to_string(), why: why.into() }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        DatasetError::Io { path: path.display().to_string(), source }
    }
}
