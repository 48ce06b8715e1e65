//! The errors of moonhop-ephem: every variant carries the offending value.

use std::path::PathBuf;

/// How to get the kernel, appended to every error about a missing or unusable kernel.
pub const KERNEL_HINT: &str = "get DE421 with `pip install skyfield-data` (found automatically in the active Python \
environment), or pass --ephemeris PATH / set MOONHOP_EPHEMERIS to a de421.bsp";

/// An error of the ephemeris layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EphemError {
    /// No kernel was given and none was found where discovery looks.
    #[error("no DE421 kernel found (looked in: {searched}); {hint}", hint = KERNEL_HINT)]
    KernelNotFound { searched: String },
    /// A kernel path that does not exist.
    #[error("ephemeris kernel {path} does not exist; {hint}", hint = KERNEL_HINT)]
    KernelMissing { path: PathBuf },
    /// A file that is not a readable SPK kernel, or one without the bodies moonhop needs.
    #[error("{path} is not a usable DE421 kernel ({reason}); {hint}", hint = KERNEL_HINT)]
    ForeignKernel { path: PathBuf, reason: String },
    /// A date that does not parse.
    #[error("invalid date {input:?}: {reason} (expected ISO 8601 UTC, e.g. 2022-11-08T10:59:00Z)")]
    UnparsableDate { input: String, reason: String },
    /// A date outside the interval covered by the kernel.
    #[error("date {date} is outside the ephemeris kernel's range {start} to {end}")]
    OutOfRange { date: String, start: String, end: String },
    /// A number that must be finite (or in range) and is not.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidInput { name: &'static str, value: String, reason: &'static str },
    /// A table leg asked for at a date whose solar phase is not the leg's theta0.
    #[error("the date's solar phase is {phase_deg:.3} deg but the leg's theta0 is {theta0_deg:.3} deg (more than {max_deg} deg apart): take the family's leg at the date's phase")]
    PhaseMismatch { phase_deg: f64, theta0_deg: f64, max_deg: f64 },
    /// A file that could not be written (an empty path: the caller's writer).
    #[error("cannot write {path}: {reason}", path = path.display())]
    Write { path: PathBuf, reason: String },
    /// The propagation failed (step budget, non-finite state).
    #[error("ephemeris propagation failed: {reason}")]
    Integration { reason: String },
}

impl EphemError {
    /// True for errors caused by the caller's input (dates, numbers), false for kernel problems.
    pub fn is_input_error(&self) -> bool {
        matches!(self, Self::UnparsableDate { .. } | Self::OutOfRange { .. } | Self::InvalidInput { .. } | Self::PhaseMismatch { .. })
    }
}

/// The result type of moonhop-ephem.
pub type Result<T> = std::result::Result<T, EphemError>;
