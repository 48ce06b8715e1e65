//! The 2-D differential corrector on (latitude, time of flight) at fixed v-infinity and theta0,
//! and the 3-D pseudo-arclength corrector used by continuation.
//!
//! Newton iterations on the residual `F(lat, T) = r(T) - rM(T)` of [`crate::residual`] (its
//! Jacobian from the STM), damped by backtracking until the miss decreases; the outcome is a
//! [`Report`] ([`crate::report`]).

pub use crate::report::{Report, Status};
pub use crate::residual::{Partials, partials};
use crate::rounds::{Engine, Rounds};
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::{Departure, Tolerances};

/// Settings of the corrector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectorConfig {
    /// Converged when the miss is below this, km.
    pub miss_tol_km: f64,
    /// Newton iterations allowed.
    pub max_iterations: u32,
    /// Largest latitude step per iteration, rad.
    pub max_dlat_rad: f64,
    /// Largest TOF step per iteration, s.
    pub max_dtof_s: f64,
    /// TOF upper bound, s.
    pub max_tof_s: f64,
    /// Integration tolerances.
    pub tol: Tolerances,
}

impl Default for CorrectorConfig {
    fn default() -> Self {
        Self {
            miss_tol_km: 1e-3,
            max_iterations: 25,
            max_dlat_rad: 2f64.to_radians(),
            max_dtof_s: 5.0 * SECONDS_PER_DAY,
            max_tof_s: 400.0 * SECONDS_PER_DAY,
            tol: Tolerances::default(),
        }
    }
}

fn norm2(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// Corrects `(lat, tof)` at the v-infinity, subscript and theta0 of `dep` (its latitude is the
/// initial guess) so that the spacecraft meets the Moon.
pub fn correct(dep: &Departure, tof_guess_s: f64, cfg: &CorrectorConfig) -> Report {
    let rounds = Rounds::new(Engine::Scalar, cfg.tol);
    rounds.block_on(correct_in(&rounds, dep, tof_guess_s, cfg))
}

/// [`correct`] as a task of [`Rounds`] (its propagations in the rounds' engine; `cfg.tol` is
/// the rounds' own).
pub async fn correct_in(rounds: &Rounds, dep: &Departure, tof_guess_s: f64, cfg: &CorrectorConfig) -> Report {
    debug_assert_eq!(&cfg.tol, rounds.tol(), "one set of tolerances per run");
    let mut lat = dep.lat_rad;
    let mut tof = tof_guess_s;
    let mut it = 0;
    let report = |status, lat, tof, miss, it| Report { status, lat_rad: lat, tof_s: tof, miss_km: miss, iterations: it };
    let Some(mut e) = rounds.eval(dep.with_lat(lat), tof).await else {
        return report(Status::IntegrationFailed, lat, tof, f64::NAN, 0);
    };
    let mut miss = norm2(e.f);
    loop {
        if miss < cfg.miss_tol_km {
            return report(Status::Converged, lat, tof, miss, it);
        }
        if it >= cfg.max_iterations {
            return report(Status::MaxIterations, lat, tof, miss, it);
        }
        it += 1;
        let det = e.d_lat[0] * e.d_tof[1] - e.d_lat[1] * e.d_tof[0];
        let scale = norm2(e.d_lat) * norm2(e.d_tof);
        if !(det.abs() > 1e-12 * scale) {
            return report(Status::Singular, lat, tof, miss, it);
        }
        let mut dlat = -(e.d_tof[1] * e.f[0] - e.d_tof[0] * e.f[1]) / det;
        let mut dtof = -(-e.d_lat[1] * e.f[0] + e.d_lat[0] * e.f[1]) / det;
        let limit = (dlat.abs() / cfg.max_dlat_rad).max(dtof.abs() / cfg.max_dtof_s);
        if limit > 1.0 {
            dlat /= limit;
            dtof /= limit;
        }
        let mut accepted = None;
        let mut alpha = 1.0;
        for _ in 0..8 {
            let (nl, nt) = (lat + alpha * dlat, tof + alpha * dtof);
            if nl.abs() > std::f64::consts::FRAC_PI_2 || !(nt > 0.0) || nt > cfg.max_tof_s {
                alpha *= 0.5;
                continue;
            }
            if let Some(ne) = rounds.eval(dep.with_lat(nl), nt).await {
                let nm = norm2(ne.f);
                if nm < miss || nm < cfg.miss_tol_km {
                    accepted = Some((nl, nt, ne, nm));
                    break;
                }
            }
            alpha *= 0.5;
        }
        match accepted {
            Some((nl, nt, ne, nm)) => {
                lat = nl;
                tof = nt;
                e = ne;
                miss = nm;
            }
            None => {
                let nl = lat + dlat;
                let nt = tof + dtof;
                let status = if nl.abs() > std::f64::consts::FRAC_PI_2 || !(nt > 0.0) || nt > cfg.max_tof_s {
                    Status::OutOfRange
                } else {
                    Status::Singular
                };
                return report(status, lat, tof, miss, it);
            }
        }
    }
}
