//! The moonhop family database: a versioned Parquet schema (see `SCHEMA.md`), its atomic
//! writer and classified-error reader, the build configuration, the resumable and shardable
//! build driver, and the `info`, `query` and `validate` operations.
//!
//! Invariants:
//! - Only [`schema`] knows column names, types and encodings; only [`io`] knows metadata keys.
//!   The Parquet crate is used in this crate only.
//! - A file on disk is always complete: writes go through a temporary sibling, fsync, rename.
//! - The same config gives the same bytes, whatever the thread count: work items have stable
//!   ids, branch ids derive from them, rows are sorted by [`schema::row_order`], and metadata
//!   holds no wall-clock value.

pub mod build;
pub mod config;
mod error;
pub mod info;
pub mod io;
pub mod query;
pub mod schema;
pub mod validate;

pub use build::{BuildOptions, BuildSummary, OutputStatus, build, merge, output_status};
pub use config::{BuildConfig, Shard, WorkItem};
pub use error::{DbError, Result};
pub use info::Info;
pub use io::{Database, FileKind, Metadata, read};
pub use query::Query;
pub use schema::SCHEMA_VERSION;
pub use validate::ValidateReport;
