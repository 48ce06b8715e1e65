//! Arcs of solar phase: the theta0 coverage of a family ([`crate::segments`]) and of a
//! [`crate::ChainError::NoSolution`].

/// A closed arc of theta0: from `start_deg` (in [0, 360)) counter-clockwise over `len_deg`
/// (in (0, 360]; 360 is the whole circle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arc {
    pub start_deg: f64,
    pub len_deg: f64,
}

impl Arc {
    /// True when `theta_deg` lies on the arc (ends included).
    pub fn contains(&self, theta_deg: f64) -> bool {
        self.len_deg >= 360.0 || (theta_deg - self.start_deg).rem_euclid(360.0) <= self.len_deg
    }
}
