//! Errors of the model crate.

use moonhop_ode::OdeError;

/// What can go wrong when setting up or running a propagation of the model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoreError {
    /// An input is out of its documented range or not finite.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidInput { name: &'static str, value: f64, reason: &'static str },
    /// A departure or arrival subscript other than 'i' or 'o'.
    #[error("unknown departure '{0}': expected 'i' (inward) or 'o' (outward)")]
    UnknownSubscript(String),
    /// A frame name other than eci, se-rot, moon-rot.
    #[error("unknown frame '{0}': expected 'eci', 'se-rot' or 'moon-rot'")]
    UnknownFrame(String),
    /// The integrator failed.
    #[error("integration failed: {0}")]
    Integration(#[from] OdeError),
}

/// Who is to blame for an error: the one classification the CLI (exit codes) and the Python
/// binding (exception classes) share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Bad input: an argument, a tolerance, a time span or an initial state.
    Input,
    /// The integrator gave up on valid input (step underflow, step budget, a non-finite state).
    Integration,
    /// A broken internal invariant (a dense-output request outside its step).
    Internal,
}

impl CoreError {
    /// Classifies the error (every variant listed explicitly, so that a new one must be).
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::InvalidInput { .. } | Self::UnknownSubscript(_) | Self::UnknownFrame(_) => ErrorKind::Input,
            Self::Integration(ode) => match ode {
                OdeError::InvalidTolerance { .. }
                | OdeError::InvalidOption { .. }
                | OdeError::InvalidTimeSpan { .. }
                | OdeError::NonFiniteInitialState { .. } => ErrorKind::Input,
                OdeError::NonFiniteState { .. } | OdeError::StepSizeTooSmall { .. } | OdeError::MaxStepsExceeded { .. } => {
                    ErrorKind::Integration
                }
                OdeError::OutsideStep { .. } => ErrorKind::Internal,
            },
        }
    }

    /// True if the error comes from the input rather than from the computation.
    pub fn is_input_error(&self) -> bool {
        self.kind() == ErrorKind::Input
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, CoreError>;

/// Checks that `value` is finite.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(CoreError::InvalidInput { name, value, reason: "must be finite" })
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(CoreError::InvalidInput { name, value, reason: "must be positive and finite" })
    }
}
