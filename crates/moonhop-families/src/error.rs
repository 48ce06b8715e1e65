//! Errors of the family engine.

use moonhop_core::CoreError;

/// What can go wrong before an algorithm even starts (bad input); algorithm outcomes are data
/// ([`crate::corrector::Status`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FamilyError {
    /// An input is out of its documented range or not finite.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidInput { name: &'static str, value: f64, reason: String },
    /// A family pattern that does not compile ([`crate::pattern`]).
    #[error("invalid family pattern {pattern:?}: {reason}")]
    InvalidPattern { pattern: String, reason: String },
    /// The model rejected an input.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, FamilyError>;

pub(crate) fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> FamilyError {
    FamilyError::InvalidInput { name, value, reason: reason.into() }
}
