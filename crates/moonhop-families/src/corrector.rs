//! The 2-D differential corrector on (latitude, time of flight) at fixed v-infinity and theta0,
//! and the 3-D pseudo-arclength corrector used by continuation.
//!
//! Residual: `F(lat, T) = r(T) - rM(T)` (2 components, `se-rot`, km). Jacobian from the STM:
//! `dF/dlat = Phi_rv(T) dv0/dlat`, `dF/dT = v(T) - vM(T)`, `dF/dtheta0 = Phi(T) dy0/dtheta0 - K rM(T)`
//! (K the 90° rotation). Newton steps are damped by backtracking until the miss decreases.

use moonhop_core::constants::{SECONDS_PER_DAY, w_sun, w_synodic};
use moonhop_core::dynamics::SunEarth;
use moonhop_core::globe::moon_se_rot;
use moonhop_core::propagate::final_state_stm;
use crate::rounds::{Engine, Rounds};
use moonhop_core::{Departure, Tolerances};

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

/// Residual and Jacobian columns at one point.
pub(crate) struct Eval {
    pub f: [f64; 2],
    pub d_lat: [f64; 2],
    pub d_tof: [f64; 2],
    pub d_theta0: [f64; 2],
}

pub(crate) fn evaluate(dep: &Departure, tof_s: f64, tol: &Tolerances) -> Option<Eval> {
    let y0 = dep.state_se_rot();
    let (s, phi, _) = final_state_stm(&y0, tof_s, tol).ok()?;
    Some(residual_columns(dep, &y0, &s, &phi, tof_s))
}

/// [`evaluate`] at many points at once: the state and the two directions the columns need
/// (latitude, theta0; not the whole STM) run through the lane-parallel integrator
/// (`moonhop_core::batch::final_states_tangents`, in a regularised time), longest first in
/// chunks in parallel on the current pool ([`crate::rounds::longest_first`]), results in order.
/// The numbers differ from [`evaluate`]'s at integration accuracy (other steps), not with the
/// grouping or the number of threads.
pub(crate) fn evaluate_many(points: &[(Departure, f64)], tol: &Tolerances) -> Vec<Option<Eval>> {
    crate::rounds::longest_first(points, |p| p.1, |chunk| {
        let y0s: Vec<[f64; 4]> = chunk.iter().map(|(d, _)| d.state_se_rot()).collect();
        let dirs: Vec<[[f64; 4]; 2]> = chunk.iter().zip(&y0s).map(|((d, _), y0)| [d.dstate_dlat(), theta0_direction(y0)]).collect();
        let tofs: Vec<f64> = chunk.iter().map(|p| p.1).collect();
        match moonhop_core::batch::final_states_tangents(&y0s, &dirs, &tofs, tol) {
            Ok(out) => chunk
                .iter()
                .zip(out)
                .map(|((dep, tof), r)| r.ok().map(|(s, u, _)| columns(dep, &s, [u[0][0], u[0][1]], [u[1][0], u[1][1]], *tof)))
                .collect(),
            Err(_) => (0..chunk.len()).map(|_| None).collect(),
        }
    })
}

fn residual_columns(dep: &Departure, y0: &[f64; 4], s: &[f64; 4], phi: &[[f64; 4]; 4], tof_s: f64) -> Eval {
    let dv = dep.dstate_dlat();
    let d_lat = [phi[0][2] * dv[2] + phi[0][3] * dv[3], phi[1][2] * dv[2] + phi[1][3] * dv[3]];
    let dy0 = theta0_direction(y0);
    let mut d_th = [0.0; 2];
    for (i, d) in d_th.iter_mut().enumerate() {
        *d = (0..4).map(|j| phi[i][j] * dy0[j]).sum::<f64>();
    }
    columns(dep, s, d_lat, d_th, tof_s)
}

/// Rotating the whole initial state by theta0: `dy0/dtheta0 = (K r0, K v0)`, `K(x, y) = (-y, x)`.
fn theta0_direction(y0: &[f64; 4]) -> [f64; 4] {
    [-y0[1], y0[0], -y0[3], y0[2]]
}

/// The residual and its columns from the final state and the position parts of the propagated
/// latitude and theta0 directions (`Phi(T) dy0/dlat`, `Phi(T) dy0/dtheta0`): the Moon's
/// motion enters the TOF column, its rotation with theta0 the theta0 column (`- K rM(T)`).
fn columns(dep: &Departure, s: &[f64; 4], d_lat: [f64; 2], mut d_th: [f64; 2], tof_s: f64) -> Eval {
    let m = moon_se_rot(dep.theta0_rad, tof_s);
    d_th[0] -= -m[1];
    d_th[1] -= m[0];
    Eval { f: miss_vector(dep.theta0_rad, tof_s, s), d_lat, d_tof: [s[2] - m[2], s[3] - m[3]], d_theta0: d_th }
}

/// The residual `r(T) - r_M(T)` (km, se-rot) of the final state `s` of a departure at
/// `theta0_rad` after `tof_s`: what the corrector drives to zero, and a row's miss.
pub(crate) fn miss_vector(theta0_rad: f64, tof_s: f64, s: &[f64; 4]) -> [f64; 2] {
    let m = moon_se_rot(theta0_rad, tof_s);
    [s[0] - m[0], s[1] - m[1]]
}

/// Partial derivatives at one point `(lat, TOF, vinf, theta0)` of a leg, in that order of
/// columns (rad, s, km/s, rad): of the residual `F = r(T) - rM(T)` (km) and of the arrival
/// v-infinity vector `a` in the Moon's local (Rhat, Vhat) basis (km/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Partials {
    /// The residual, km.
    pub f: [f64; 2],
    /// The arrival vector, km/s: `a = Rot(-psi) [(v - vM) + wS K (r - rM)]` with the `se-rot`
    /// states at `T` and `psi = theta0 + (wM - wS) T` the Moon's `se-rot` angle (the `eci`
    /// relative velocity seen in the Moon's basis; equal to `decompose_arrival`'s vector when
    /// the spacecraft is at the Moon).
    pub arrival_local: [f64; 2],
    /// `dF_i / d(lat, T, vinf, theta0)`.
    pub df: [[f64; 4]; 2],
    /// `da_i / d(lat, T, vinf, theta0)`.
    pub da: [[f64; 4]; 2],
}

/// The [`Partials`] of a leg departing as `dep` with time of flight `tof_s` (one propagation
/// with the STM); `None` when the propagation fails.
pub fn partials(dep: &Departure, tof_s: f64, tol: &Tolerances) -> Option<Partials> {
    let y0 = dep.state_se_rot();
    let (s, phi, _) = final_state_stm(&y0, tof_s, tol).ok()?;
    let e = residual_columns(dep, &y0, &s, &phi, tof_s);
    let m = moon_se_rot(dep.theta0_rad, tof_s);
    let ws = w_sun();
    let wsyn = w_synodic();
    let mat = |d: &[f64; 4]| -> [f64; 4] {
        let mut o = [0.0; 4];
        for (i, oi) in o.iter_mut().enumerate() {
            *oi = (0..4).map(|j| phi[i][j] * d[j]).sum();
        }
        o
    };
    let acc = SunEarth::new().acceleration(&s);
    // Derivatives of the relative state s(T) - m(T) along each column.
    let d_lat = mat(&dep.dstate_dlat());
    let d_vinf = mat(&dep.dstate_dvinf());
    let d_th_s = mat(&[-y0[1], y0[0], -y0[3], y0[2]]);
    let d_th = [d_th_s[0] + m[1], d_th_s[1] - m[0], d_th_s[2] + m[3], d_th_s[3] - m[2]];
    let d_t = [s[2] - m[2], s[3] - m[3], acc[0] + wsyn * wsyn * m[0], acc[1] + wsyn * wsyn * m[1]];
    let cols = [d_lat, d_t, d_vinf, d_th];
    let dpsi = [0.0, wsyn, 0.0, 1.0];
    let rel = [s[0] - m[0], s[1] - m[1], s[2] - m[2], s[3] - m[3]];
    let w = [rel[2] - ws * rel[1], rel[3] + ws * rel[0]];
    let psi = dep.theta0_rad + wsyn * tof_s;
    let (sn, c) = psi.sin_cos();
    let rot = |u: [f64; 2]| [c * u[0] + sn * u[1], -sn * u[0] + c * u[1]];
    let a = rot(w);
    let mut df = [[0.0; 4]; 2];
    let mut da = [[0.0; 4]; 2];
    for (j, d) in cols.iter().enumerate() {
        df[0][j] = d[0];
        df[1][j] = d[1];
        let dw = rot([d[2] - ws * d[1], d[3] + ws * d[0]]);
        // d Rot(-psi) = -dpsi K Rot(-psi), K(x, y) = (-y, x).
        da[0][j] = dw[0] + dpsi[j] * a[1];
        da[1][j] = dw[1] - dpsi[j] * a[0];
    }
    // The first two columns equal the corrector's own (same propagation).
    debug_assert!((df[0][0] - e.d_lat[0]).abs() <= 1e-9 * (1.0 + e.d_lat[0].abs()));
    Some(Partials { f: e.f, arrival_local: a, df, da })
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
