//! Errors of the integrator.

/// What can go wrong while setting up or advancing an integration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdeError {
    /// A tolerance is not a positive finite number.
    #[error("invalid tolerance {name} = {value}: must be positive and finite")]
    InvalidTolerance { name: &'static str, value: f64 },
    /// An option (step size, step budget) is out of range.
    #[error("invalid option {name} = {value}")]
    InvalidOption { name: &'static str, value: f64 },
    /// The time span is not finite.
    #[error("invalid time span: t0 = {t0}, t_end = {t_end}")]
    InvalidTimeSpan { t0: f64, t_end: f64 },
    /// The initial state holds a NaN or an infinity.
    #[error("initial state component {index} is not finite ({value})")]
    NonFiniteInitialState { index: usize, value: f64 },
    /// The right-hand side produced a NaN or an infinity.
    #[error("the state became non-finite at t = {t}")]
    NonFiniteState { t: f64 },
    /// The step size fell below the round-off limit of the current time.
    #[error("step size underflow at t = {t}: h = {h}")]
    StepSizeTooSmall { t: f64, h: f64 },
    /// The step budget was exhausted before the end time.
    #[error("step budget of {max_steps} exhausted at t = {t}")]
    MaxStepsExceeded { t: f64, max_steps: usize },
    /// Dense output was asked outside the last step.
    #[error("dense output requested at t = {t}, outside the last step [{t_lo}, {t_hi}]")]
    OutsideStep { t: f64, t_lo: f64, t_hi: f64 },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, OdeError>;
