//! The outcome of a correction, as data: its [`Report`] and [`Status`], what the corrector
//! ([`crate::corrector`]) returns and a [`crate::Transfer`] keeps.

/// Outcome of a correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Status {
    /// The miss distance fell below the tolerance.
    Converged,
    /// The iteration budget ran out first.
    MaxIterations,
    /// The Jacobian was singular (or the step search failed to reduce the miss).
    Singular,
    /// A propagation failed.
    IntegrationFailed,
    /// Converged, but the trajectory passes below the Earth-impact radius.
    EarthImpact,
    /// The latitude left [-90°, 90°] or the TOF left (0, max].
    OutOfRange,
}

impl Status {
    /// The name stored in databases.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "max_iterations",
            Self::Singular => "singular",
            Self::IntegrationFailed => "integration_failed",
            Self::EarthImpact => "earth_impact",
            Self::OutOfRange => "out_of_range",
        }
    }
}

/// Result of a correction: always returned, whatever the outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// How it ended.
    pub status: Status,
    /// Latitude reached, rad.
    pub lat_rad: f64,
    /// TOF reached, s.
    pub tof_s: f64,
    /// Final miss distance, km.
    pub miss_km: f64,
    /// Newton iterations used.
    pub iterations: u32,
}
