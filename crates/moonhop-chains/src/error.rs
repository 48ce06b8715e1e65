//! Errors of the chain engine: bad input, and an exact transfer that does not exist; outcomes of the optimiser are data
//! ([`crate::optimize::Status`]).

use crate::arc::Arc;
use moonhop_core::CoreError;

/// What can go wrong before an algorithm starts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    /// An input is out of its documented range or not finite.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidInput { name: &'static str, value: f64, reason: String },
    /// Columns of a table of unequal lengths.
    #[error("invalid column {column}: {len} entries, expected {expected}")]
    ColumnLength { column: &'static str, len: usize, expected: usize },
    /// An objective name that is not one of the search's.
    #[error("invalid objective = {0:?}: expected one of max_vinf, min_vinf, min_tof, min_dv")]
    UnknownObjective(String),
    /// A chain without legs.
    #[error("invalid legs: a chain needs at least one leg")]
    NoLegs,
    /// A family without a solution at a (v-infinity, theta0) (`exact::BranchIndex::transfer`):
    /// the level searched (none for an empty table) and the theta0 arcs its segments cover
    /// there.
    #[error("{}", no_solution_message(family, *vinf_kms, *theta0_deg, *level_kms, covered))]
    NoSolution { family: String, vinf_kms: f64, theta0_deg: f64, level_kms: Option<f64>, covered: Vec<Arc> },
    /// The model rejected an input.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// Most covered arcs a [`ChainError::NoSolution`] message lists.
pub const MAX_LISTED_ARCS: usize = 8;

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, ChainError>;

pub(crate) fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> ChainError {
    ChainError::InvalidInput { name, value, reason: reason.into() }
}

/// `value` if it is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 { Ok(value) } else { Err(invalid(name, value, "must be positive and finite")) }
}

/// `value` if it is finite and >= 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 { Ok(value) } else { Err(invalid(name, value, "must be finite and >= 0")) }
}

/// `value` if it is finite.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() { Ok(value) } else { Err(invalid(name, value, "must be finite")) }
}

/// The message of [`ChainError::NoSolution`]: the arcs as `[from, to]` (deg, one decimal; an
/// arc through 360 has `from > to`), at most [`MAX_LISTED_ARCS`] of them, then ` ...`.
pub(crate) fn no_solution_message(family: &str, vinf_kms: f64, theta0_deg: f64, level_kms: Option<f64>, covered: &[Arc]) -> String {
    let head = format!("family '{family}' has no solution at vinf_kms = {vinf_kms:?}, theta0_deg = {theta0_deg:?}");
    let Some(level) = level_kms else { return format!("{head} (the table has no rows)") };
    let arcs: Vec<String> = covered
        .iter()
        .take(MAX_LISTED_ARCS)
        .map(|a| {
            let (from, to) = if a.len_deg >= 360.0 { (0.0, 360.0) } else { (a.start_deg, a.start_deg + a.len_deg) };
            let to = if to > 360.0 { to - 360.0 } else { to };
            format!("[{from:.1}, {to:.1}]")
        })
        .collect();
    let more = if covered.len() > MAX_LISTED_ARCS { " ..." } else { "" };
    let have = if arcs.is_empty() { "nothing".to_string() } else { arcs.join(", ") + more };
    format!("{head} (at {level:?} km/s it covers theta0 in: {have})")
}
