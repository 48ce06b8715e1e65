//! Reference transfers shared by the model tests.
#![allow(dead_code)]

use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::{Departure, Subscript};

/// A transfer given by SPEC conventions, with its source.
pub struct Case {
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub sub: Subscript,
    pub lat_deg: f64,
    pub tof_days: f64,
}

impl Case {
    pub fn departure(&self) -> Departure {
        Departure::new(self.vinf_kms, self.theta0_deg.to_radians(), self.sub, self.lat_deg.to_radians()).unwrap()
    }
    pub fn tof_s(&self) -> f64 {
        self.tof_days * SECONDS_PER_DAY
    }
}

/// Transfer (a): 0 revolutions, stays outside the lunar orbit, apogee ~1.6 million km.
/// Lat and TOF were solved independently with heyoka (Taylor, tol 1e-15).
pub const CASE_A: Case =
    Case { vinf_kms: 1.2, theta0_deg: 60.0, sub: Subscript::Outward, lat_deg: -18.971629169184, tof_days: 81.058874902232 };
/// Transfer (b): 2 revolutions, perigees near 10,600 km (same source).
pub const CASE_B: Case =
    Case { vinf_kms: 1.2, theta0_deg: 60.0, sub: Subscript::Inward, lat_deg: -33.085975799239, tof_days: 78.923854927461 };
