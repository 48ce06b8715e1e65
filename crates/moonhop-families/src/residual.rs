//! The corrector's residual and its derivatives at one point.
//!
//! Residual: `F(lat, T) = r(T) - rM(T)` (2 components, `se-rot`, km). Jacobian from the STM:
//! `dF/dlat = Phi_rv(T) dv0/dlat`, `dF/dT = v(T) - vM(T)`, `dF/dtheta0 = Phi(T) dy0/dtheta0 - K rM(T)`
//! (K the 90° rotation). [`partials`] adds the derivatives in v-infinity and those of the
//! arrival v-infinity vector.

use crate::threads::longest_first;
use moonhop_core::constants::{w_sun, w_synodic};
use moonhop_core::dynamics::SunEarth;
use moonhop_core::globe::moon_se_rot;
use moonhop_core::propagate::final_state_stm;
use moonhop_core::{Departure, Tolerances};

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
/// chunks in parallel on the current pool ([`crate::threads::longest_first`]), results in order.
/// The numbers differ from [`evaluate`]'s at integration accuracy (other steps), not with the
/// grouping or the number of threads.
pub(crate) fn evaluate_many(points: &[(Departure, f64)], tol: &Tolerances) -> Vec<Option<Eval>> {
    longest_first(points, |p| p.1, |chunk| {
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
