//! Moon-to-Moon transfer families (SPEC §3–4): latitude scans, seeds, the 2-D differential
//! corrector, the direct solve, naming, continuation in theta0 and mirroring.
//!
//! This is the only crate that uses rayon. Parallel work is built as a list of items in a fixed
//! order, mapped with `par_iter` and collected in that order, so results do not depend on the
//! number of threads.

pub mod continuation;
pub mod corrector;
mod error;
pub mod naming;
pub mod pattern;
mod report;
mod residual;
pub mod rounds;
pub mod scan;
pub mod threads;
pub mod transfer;
pub mod vinf;

pub use corrector::{CorrectorConfig, Report, Status};
pub use error::{FamilyError, Result};
pub use pattern::FamilyPattern;
pub use scan::{ScanConfig, SolveFilter, solve};
pub use transfer::Transfer;
