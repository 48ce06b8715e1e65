//! Reference transfers shared by the benchmarks (SPEC conventions; lat and TOF solved
//! independently with heyoka at tol 1e-15).

use moonhop_core::{Departure, Subscript};

/// A named benchmark transfer.
pub struct BenchCase {
    /// Short label.
    pub name: &'static str,
    /// Departure.
    pub departure: Departure,
    /// Time of flight, s.
    pub tof_s: f64,
}

/// Transfers (a) and (b).
pub fn cases() -> Vec<BenchCase> {
    let day = moonhop_core::constants::SECONDS_PER_DAY;
    let d = |sub, lat: f64| Departure::new(1.2, 60f64.to_radians(), sub, lat.to_radians()).unwrap();
    vec![
        BenchCase { name: "a_0rev_far", departure: d(Subscript::Outward, -18.971629169184), tof_s: 81.058874902232 * day },
        BenchCase { name: "b_2rev_perigee", departure: d(Subscript::Inward, -33.085975799239), tof_s: 78.923854927461 * day },
    ]
}
