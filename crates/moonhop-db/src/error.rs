//! Errors of the database crate: one enum, structured fields, one-line messages.

use moonhop_core::CoreError;
use moonhop_families::FamilyError;
use std::path::PathBuf;

/// What can go wrong reading, writing, building or querying a database.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// The file does not exist.
    #[error("{}: no such file", path.display())]
    NotFound {
        /// The path asked for.
        path: PathBuf,
    },
    /// The file is not Parquet, is truncated, or its data do not decode.
    #[error("{}: not a readable Parquet file ({reason})", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the Parquet reader said.
        reason: String,
    },
    /// A Parquet file that is not a moonhop database (no `schema_version`, missing or
    /// mistyped columns).
    #[error("{}: not a moonhop database ({reason})", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
        /// What is missing or wrong.
        reason: String,
    },
    /// The file was written by a newer moonhop with a schema this version cannot read.
    #[error("{}: schema version {found} is newer than this moonhop reads ({supported}); upgrade moonhop", path.display())]
    FutureSchema {
        /// The file.
        path: PathBuf,
        /// Its schema version.
        found: u32,
        /// The newest version this build reads.
        supported: u32,
    },
    /// A build configuration key has a bad value (or the file does not parse).
    #[error("config: {key}: {reason}")]
    Config {
        /// The key (`vinf_kms`, `departures`, ...), or `toml` for a syntax error.
        key: String,
        /// What is wrong, on one line.
        reason: String,
    },
    /// An output or parts directory exists and belongs to a different configuration.
    #[error("{}: exists with a different build config (hash {}, this config {}); use --force to replace it", path.display(), short(found), short(expected))]
    ConfigMismatch {
        /// The file or directory.
        path: PathBuf,
        /// Config hash found there.
        found: String,
        /// Config hash of this build.
        expected: String,
    },
    /// Another build or merge is writing the same output (it holds the output's lock).
    #[error("{}: another moonhop build is writing it (lock {} is held); wait for it to finish", out.display(), lock.display())]
    Locked {
        /// The output.
        out: PathBuf,
        /// Its lock file.
        lock: PathBuf,
    },
    /// Shard files that cannot be merged.
    #[error("merge: {reason}")]
    Merge {
        /// What is wrong.
        reason: String,
    },
    /// A bad query or command argument (pattern, range, shard spec).
    #[error("invalid {name} '{value}': {reason}")]
    InvalidArgument {
        /// The argument (`--family`, `--shard`, ...).
        name: &'static str,
        /// The value given.
        value: String,
        /// What it should be.
        reason: String,
    },
    /// An operating-system error on a path.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The family engine rejected the level settings.
    #[error(transparent)]
    Family(#[from] FamilyError),
    /// The model rejected an input.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The Parquet writer failed while writing a table.
    #[error("table: {0}")]
    Table(String),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, DbError>;

impl DbError {
    /// True if the error comes from the user's input (config, arguments, existing files that
    /// belong to another config), false for failed I/O or computation.
    pub fn is_input_error(&self) -> bool {
        match self {
            Self::Config { .. } | Self::ConfigMismatch { .. } | Self::Merge { .. } | Self::InvalidArgument { .. } => true,
            Self::NotFound { .. } | Self::Corrupt { .. } | Self::Foreign { .. } | Self::FutureSchema { .. } => true,
            Self::Family(FamilyError::InvalidInput { .. } | FamilyError::InvalidPattern { .. }) => true,
            Self::Family(FamilyError::Core(_)) | Self::Core(_) => false,
            Self::Io { .. } | Self::Table(_) | Self::Locked { .. } => false,
        }
    }
}

fn short(hash: &str) -> &str {
    hash.get(..12).unwrap_or(hash)
}

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> DbError {
    let path = path.into();
    move |source| DbError::Io { path, source }
}

pub(crate) fn config_err(key: impl Into<String>, reason: impl Into<String>) -> DbError {
    DbError::Config { key: key.into(), reason: reason.into() }
}

pub(crate) fn table_err(e: impl std::fmt::Display) -> DbError {
    DbError::Table(e.to_string().replace('\n', " "))
}
