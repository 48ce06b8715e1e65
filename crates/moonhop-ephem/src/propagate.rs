//! The ephemeris force model (SPEC §8) and its propagation in 3-D, with sensitivities.
//!
//! ```text
//! r'' = -muE r/|r|^3 - muS ((r - rS)/|r - rS|^3 + rS/|rS|^3)
//!       [- muM ((r - rM)/|r - rM|^3 + rM/|rM|^3)   with the Moon's gravity]
//! ```
//!
//! geocentric, ICRF axes, time in seconds from the departure, the bodies from a [`Bodies`].
//! The sensitivities to the initial velocity, `X = dr/dv0` and `Y = dv/dv0` (3 x 3 each), obey
//! `X' = Y`, `Y' = G(r, t) X` with `G` the gravity gradient; they leave the step control to the
//! state (`n_err = 6`). Events along a leg: the crossings of the Moon's instantaneous distance
//! (`|r| = |rM(t)|`) and the apsides (`r . v = 0`), located on the dense output.

use crate::bodies::{Bodies, Gm};
use crate::ephemeris::{Vec3, dot};
use crate::error::{EphemError, Result};
use moonhop_core::Tolerances;
use moonhop_ode::{Dop853, OdeSystem, Options, StepOutcome, roots::brent};

/// Length of the state with its velocity sensitivities: r, v, X (row-major), Y (row-major).
pub const SENS_LEN: usize = 24;
/// Event location tolerance on the dense output, s.
pub const EVENT_TOL_S: f64 = 1e-3;

/// The force model: Earth, Sun and, optionally, the Moon as point masses.
#[derive(Debug, Clone, Copy)]
pub struct Force<'b, B: Bodies> {
    pub bodies: &'b B,
    pub gm: Gm,
    pub moon_gravity: bool,
}

type Mat3 = [[f64; 3]; 3];

/// `-mu d/|d|^3` and, when asked, its gradient `-mu (I/|d|^3 - 3 d d^T/|d|^5)` added in.
#[inline(always)]
fn point_mass(mu: f64, d: Vec3, a: &mut Vec3, g: Option<&mut Mat3>) {
    let r2 = dot(d, d);
    let r = r2.sqrt();
    let k = mu / (r2 * r);
    for i in 0..3 {
        a[i] -= k * d[i];
    }
    if let Some(g) = g {
        let k5 = 3.0 * k / r2;
        for i in 0..3 {
            for j in 0..3 {
                g[i][j] += k5 * d[i] * d[j];
            }
            g[i][i] -= k;
        }
    }
}

/// The tidal (third-body) acceleration of a body of GM `mu` at geocentric `p` on geocentric
/// `r`, `-mu ((r - p)/|r - p|^3 + p/|p|^3)` (its direct pull minus the Earth's, the indirect
/// term), added into `a`; with `g`, its gradient in `r` (the direct term's alone) added in.
#[inline(always)]
fn third_body(mu: f64, r: Vec3, p: Vec3, a: &mut Vec3, g: Option<&mut Mat3>) {
    point_mass(mu, [r[0] - p[0], r[1] - p[1], r[2] - p[2]], a, g);
    let pp = dot(p, p);
    let k = mu / (pp * pp.sqrt());
    for i in 0..3 {
        a[i] -= k * p[i];
    }
}

impl<B: Bodies> Force<'_, B> {
    /// The acceleration at `r` and time `t_s`; with `grad`, the gravity gradient into it.
    #[inline]
    pub fn acceleration(&self, t_s: f64, r: Vec3, mut grad: Option<&mut Mat3>) -> Vec3 {
        let mut a = [0.0; 3];
        point_mass(self.gm.earth, r, &mut a, grad.as_deref_mut());
        if self.moon_gravity {
            third_body(self.gm.sun, r, self.bodies.sun_km(t_s), &mut a, grad.as_deref_mut());
            third_body(self.gm.moon, r, self.bodies.moon_km(t_s), &mut a, grad);
        } else {
            third_body(self.gm.sun, r, self.bodies.sun_km(t_s), &mut a, grad);
        }
        a
    }

    /// The Sun's gradient (tidal) acceleration at geocentric `r` and time `t_s`,
    /// `g_S = -muS ((r - rS)/|r - rS|^3 + rS/|rS|^3)`, km/s^2: the solar term of
    /// [`Self::acceleration`] alone (Horyu-VI's trajectory paper, Eq. (9), its Fig. 5).
    pub fn sun_gradient_kms2(&self, t_s: f64, r: Vec3) -> Vec3 {
        let mut a = [0.0; 3];
        third_body(self.gm.sun, r, self.bodies.sun_km(t_s), &mut a, None);
        a
    }
}

/// The state alone (6).
pub(crate) struct Plain<'f, 'b, B: Bodies>(pub(crate) &'f Force<'b, B>);

impl<B: Bodies> OdeSystem<6> for Plain<'_, '_, B> {
    fn rhs(&self, t: f64, y: &[f64; 6], dydt: &mut [f64; 6]) {
        let a = self.0.acceleration(t, [y[0], y[1], y[2]], None);
        dydt[..3].copy_from_slice(&y[3..6]);
        dydt[3..].copy_from_slice(&a);
    }
}

/// The state and its sensitivities to the initial velocity (24).
struct WithSens<'f, 'b, B: Bodies>(&'f Force<'b, B>);

impl<B: Bodies> OdeSystem<SENS_LEN> for WithSens<'_, '_, B> {
    fn rhs(&self, t: f64, y: &[f64; SENS_LEN], dydt: &mut [f64; SENS_LEN]) {
        let mut g = [[0.0; 3]; 3];
        let a = self.0.acceleration(t, [y[0], y[1], y[2]], Some(&mut g));
        dydt[..3].copy_from_slice(&y[3..6]);
        dydt[3..6].copy_from_slice(&a);
        // X' = Y; Y' = G X.
        dydt[6..15].copy_from_slice(&y[15..24]);
        for i in 0..3 {
            for j in 0..3 {
                dydt[15 + 3 * i + j] = g[i][0] * y[6 + j] + g[i][1] * y[9 + j] + g[i][2] * y[12 + j];
            }
        }
    }
}

/// Length of the state with its full transition matrix: r, v, then the 6 x 6 matrix row-major.
pub const STM_LEN: usize = 42;

/// The state and its 6 x 6 transition matrix (42).
struct WithStm<'f, 'b, B: Bodies>(&'f Force<'b, B>);

impl<B: Bodies> OdeSystem<STM_LEN> for WithStm<'_, '_, B> {
    fn rhs(&self, t: f64, y: &[f64; STM_LEN], dydt: &mut [f64; STM_LEN]) {
        let mut g = [[0.0; 3]; 3];
        let a = self.0.acceleration(t, [y[0], y[1], y[2]], Some(&mut g));
        dydt[..3].copy_from_slice(&y[3..6]);
        dydt[3..6].copy_from_slice(&a);
        // Phi' = [[0, I], [G, 0]] Phi: rows 0-2 take rows 3-5, rows 3-5 are G times rows 0-2.
        for j in 0..6 {
            for i in 0..3 {
                dydt[6 + 6 * i + j] = y[6 + 6 * (3 + i) + j];
                dydt[6 + 6 * (3 + i) + j] = g[i][0] * y[6 + j] + g[i][1] * y[12 + j] + g[i][2] * y[18 + j];
            }
        }
    }
}

/// The state at `t1_s` of the trajectory through `y0` at `t0_s` (either direction), and the
/// transition matrix `d y(t1) / d y(t0)`.
pub fn transition<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], t0_s: f64, t1_s: f64, tol: &Tolerances) -> Result<([f64; 6], [[f64; 6]; 6])> {
    transition_hinted(force, y0, t0_s, t1_s, tol, &mut 0.0)
}

/// [`transition`] from a first trial step `hint` (s; 0 chooses it), which it sets to the step
/// its controller proposed after the first one: the next flight of a nearby trajectory over
/// the same span starts there instead of growing its steps from a cautious first one.
pub fn transition_hinted<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], t0_s: f64, t1_s: f64, tol: &Tolerances, hint: &mut f64) -> Result<([f64; 6], [[f64; 6]; 6])> {
    let mut y = [0.0; STM_LEN];
    y[..6].copy_from_slice(&y0);
    for i in 0..6 {
        y[6 + 7 * i] = 1.0;
    }
    let yf = if t1_s == t0_s { y } else { run_hinted(WithStm(force), t0_s, y, t1_s, options(tol), hint)? };
    let mut phi = [[0.0; 6]; 6];
    for (i, row) in phi.iter_mut().enumerate() {
        row.copy_from_slice(&yf[6 + 6 * i..12 + 6 * i]);
    }
    Ok(([yf[0], yf[1], yf[2], yf[3], yf[4], yf[5]], phi))
}

/// The state at `t1_s` of the trajectory through `y0` at `t0_s` (either direction), without
/// the transition matrix (the steps of [`transition`], its error control being on the state
/// alone), from and setting a first-step `hint` as [`transition_hinted`].
pub fn flow_hinted<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], t0_s: f64, t1_s: f64, tol: &Tolerances, hint: &mut f64) -> Result<[f64; 6]> {
    if t1_s == t0_s {
        return Ok(y0);
    }
    run_hinted(Plain(force), t0_s, y0, t1_s, options(tol), hint)
}

fn run_hinted<S: OdeSystem<N>, const N: usize>(sys: S, t0: f64, y0: [f64; N], t1: f64, mut opts: Options<N>, hint: &mut f64) -> Result<[f64; N]> {
    opts.h_init = (*hint > 0.0 && hint.is_finite()).then_some(*hint);
    let mut st = Dop853::new(sys, t0, y0, t1, opts).map_err(ode)?;
    let mut first = true;
    while st.step().map_err(ode)? == StepOutcome::Stepped {
        if first {
            *hint = st.next_step_size().abs();
            first = false;
        }
    }
    Ok(*st.y())
}

/// The right-hand side `(v, a)` of the state at `t_s`.
pub fn rate<B: Bodies>(force: &Force<'_, B>, t_s: f64, y: &[f64; 6]) -> [f64; 6] {
    let a = force.acceleration(t_s, [y[0], y[1], y[2]], None);
    [y[3], y[4], y[5], a[0], a[1], a[2]]
}

pub(crate) fn options<const N: usize>(tol: &Tolerances) -> Options<N> {
    let mut atol = [1.0; N];
    atol[..3].fill(tol.atol_km);
    atol[3..6].fill(tol.atol_kms);
    let mut o = Options::new(tol.rtol, atol);
    o.n_err = 6;
    o.max_steps = tol.max_steps;
    o
}

pub(crate) fn ode(e: moonhop_ode::OdeError) -> EphemError {
    EphemError::Integration { reason: e.to_string() }
}

/// The states at `times_s` (seconds from departure, ascending, >= 0) of the trajectory from
/// `y0` (geocentric r in km, v in km/s).
pub fn states_at<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], times_s: &[f64], tol: &Tolerances) -> Result<Vec<[f64; 6]>> {
    if times_s.iter().any(|t| !(t.is_finite() && *t >= 0.0)) || times_s.windows(2).any(|w| w[1] < w[0]) {
        return Err(EphemError::InvalidInput { name: "times", value: format!("{} values", times_s.len()), reason: "must be finite, >= 0 and ascending" });
    }
    if y0.iter().any(|x| !x.is_finite()) {
        return Err(EphemError::InvalidInput { name: "state", value: format!("{y0:?}"), reason: "must be finite" });
    }
    let Some(&t_end) = times_s.last() else { return Ok(Vec::new()) };
    let mut out = Vec::with_capacity(times_s.len());
    let mut i = 0;
    while i < times_s.len() && times_s[i] == 0.0 {
        out.push(y0);
        i += 1;
    }
    if i == times_s.len() {
        return Ok(out);
    }
    let sys = Plain(force);
    let mut st = Dop853::new(&sys, 0.0, y0, t_end, options(tol)).map_err(ode)?;
    loop {
        let done = st.step().map_err(ode)? == StepOutcome::ReachedEnd;
        while i < times_s.len() && (times_s[i] <= st.t() || done) {
            out.push(st.dense(times_s[i].min(st.t())).map_err(ode)?);
            i += 1;
        }
        if done || i == times_s.len() {
            return Ok(out);
        }
    }
}

/// The trajectory from `y0` (geocentric r in km, v in km/s) sampled at times it chooses as it
/// goes: `t = 0`, then each next time `step(t, y)` (s, > 0) after the last sample, and
/// `t_end_s` (a step that would pass it, or leave less than a step before it, is cut so that
/// the last steps split the rest evenly). The integrator's steps are those of [`states_at`] to
/// `t_end_s` (the samples are read on its dense output), so a sample equals the state
/// [`states_at`] gives at the same time.
pub fn states_stepped<B: Bodies>(
    force: &Force<'_, B>,
    y0: [f64; 6],
    t_end_s: f64,
    tol: &Tolerances,
    mut step: impl FnMut(f64, &[f64; 6]) -> f64,
) -> Result<Vec<(f64, [f64; 6])>> {
    if !(t_end_s.is_finite() && t_end_s >= 0.0) {
        return Err(EphemError::InvalidInput { name: "t_end_s", value: t_end_s.to_string(), reason: "must be finite and >= 0" });
    }
    if y0.iter().any(|x| !x.is_finite()) {
        return Err(EphemError::InvalidInput { name: "state", value: format!("{y0:?}"), reason: "must be finite" });
    }
    let mut out = vec![(0.0, y0)];
    if t_end_s == 0.0 {
        return Ok(out);
    }
    // The next sample after `t` (at state `y`).
    let mut next_after = |t: f64, y: &[f64; 6]| -> Result<f64> {
        let h = step(t, y);
        if !(h.is_finite() && h > 0.0) {
            return Err(EphemError::InvalidInput { name: "sample step", value: h.to_string(), reason: "must be finite and > 0" });
        }
        let rest = t_end_s - t;
        Ok(if rest <= h {
            t_end_s
        } else if rest < 2.0 * h {
            t + 0.5 * rest
        } else {
            t + h
        })
    };
    let mut next = next_after(0.0, &y0)?;
    let sys = Plain(force);
    let mut st = Dop853::new(&sys, 0.0, y0, t_end_s, options(tol)).map_err(ode)?;
    loop {
        let done = st.step().map_err(ode)? == StepOutcome::ReachedEnd;
        while next <= st.t() || done {
            let y = st.dense(next.min(st.t())).map_err(ode)?;
            out.push((next, y));
            if next >= t_end_s {
                return Ok(out);
            }
            next = next_after(next, &y)?;
        }
    }
}

/// An event along a leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Time from departure, s.
    pub t_s: f64,
    /// `|r|` there, km.
    pub r_km: f64,
    /// The Moon's distance from the Earth there, km.
    pub moon_r_km: f64,
    /// For a crossing: outward (`|r| - |rM|` increasing); for an apsis: a perigee.
    pub rising: bool,
}

/// A leg flown with sensitivities.
#[derive(Debug, Clone)]
pub struct Flown {
    /// The final state and sensitivities.
    pub y: [f64; SENS_LEN],
    /// Crossings of the Moon's distance (when events were asked for).
    pub crossings: Vec<Event>,
    /// Apsides (when events were asked for).
    pub apsides: Vec<Event>,
}

/// Flies `y0` (r, v) for `tof_s` with the velocity sensitivities; with `events`, records the
/// crossings of the Moon's distance and the apsides.
pub fn fly<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], tof_s: f64, tol: &Tolerances, events: bool) -> Result<Flown> {
    let mut y = [0.0; SENS_LEN];
    y[..6].copy_from_slice(&y0);
    y[15] = 1.0;
    y[19] = 1.0;
    y[23] = 1.0;
    let sys = WithSens(force);
    let mut st = Dop853::new(&sys, 0.0, y, tof_s, options(tol)).map_err(ode)?;
    let (mut crossings, mut apsides) = (Vec::new(), Vec::new());
    let gc = |t: f64, y: &[f64; SENS_LEN]| {
        let m = force.bodies.geometry(t).moon.r_km;
        dot([y[0], y[1], y[2]], [y[0], y[1], y[2]]).sqrt() - dot(m, m).sqrt()
    };
    let ga = |y: &[f64; SENS_LEN]| y[0] * y[3] + y[1] * y[4] + y[2] * y[5];
    let (mut c0, mut a0) = (gc(0.0, &y), ga(&y));
    loop {
        let done = st.step().map_err(ode)? == StepOutcome::ReachedEnd;
        if events {
            let (t_prev, t) = (st.t_prev(), st.t());
            let yt = *st.y();
            let (c1, a1) = (gc(t, &yt), ga(&yt));
            if c0 != 0.0 && c0.signum() != c1.signum() {
                let tc = brent(|s| st.dense(s).map(|y| gc(s, &y)), t_prev, t, c0, c1, EVENT_TOL_S).map_err(ode)?;
                crossings.push(event(force, tc, st.dense(tc).map_err(ode)?, c1 > c0));
            }
            if a0 != 0.0 && a0.signum() != a1.signum() {
                let ta = brent(|s| st.dense(s).map(|y| ga(&y)), t_prev, t, a0, a1, EVENT_TOL_S).map_err(ode)?;
                apsides.push(event(force, ta, st.dense(ta).map_err(ode)?, a1 > a0));
            }
            (c0, a0) = (c1, a1);
        }
        if done {
            return Ok(Flown { y: *st.y(), crossings, apsides });
        }
    }
}

fn event<B: Bodies>(force: &Force<'_, B>, t_s: f64, y: [f64; SENS_LEN], rising: bool) -> Event {
    let m = force.bodies.geometry(t_s).moon.r_km;
    Event { t_s, r_km: dot([y[0], y[1], y[2]], [y[0], y[1], y[2]]).sqrt(), moon_r_km: dot(m, m).sqrt(), rising }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bodies::ModelBodies;

    fn force(b: &ModelBodies, moon_gravity: bool) -> Force<'_, ModelBodies> {
        Force { bodies: b, gm: Gm::MODEL, moon_gravity }
    }

    /// The Sun's gradient acceleration is the quadrupole tide `muS/|rS|^3 (3 (r . s) s - r)`
    /// (`s` the Sun's direction) to first order in `|r|/|rS|`, and the solar term of the force:
    /// the force with the Earth's and the Moon's GM set to zero.
    #[test]
    fn val_sun_gradient_is_the_solar_tide() {
        let b = ModelBodies::new([0.1, 0.2, 1.0], [1.0, 0.0, 0.0], 0.7);
        let f = force(&b, true);
        let r = [3.0e5, -2.5e5, 4.0e4];
        let t = 1.0e6;
        let g = f.sun_gradient_kms2(t, r);
        let rs = b.sun_km(t);
        let d = dot(rs, rs).sqrt();
        let s = [rs[0] / d, rs[1] / d, rs[2] / d];
        let k = f.gm.sun / (d * d * d);
        let rs_dot = dot(r, s);
        let tide = [0, 1, 2].map(|i| k * (3.0 * rs_dot * s[i] - r[i]));
        let rel = ((0..3).map(|i| (g[i] - tide[i]).powi(2)).sum::<f64>() / dot(tide, tide)).sqrt();
        assert!(rel < 3.0 * dot(r, r).sqrt() / d, "relative difference {rel}");
        let sun_only = Force { gm: Gm { earth: 0.0, moon: 0.0, ..Gm::MODEL }, ..f };
        assert_eq!(sun_only.acceleration(t, r, None), g);
    }

    /// The sensitivities against central differences of the plain propagation.
    #[test]
    fn val_sensitivities_match_central_differences() {
        let b = ModelBodies::new([0.1, 0.2, 1.0], [1.0, 0.0, 0.0], 0.7);
        let tol = Tolerances::default();
        let y0 = [3.0e5, 1.0e5, 2.0e4, -0.3, 0.9, 0.1];
        let t = 20.0 * 86_400.0;
        for moon in [false, true] {
            let f = force(&b, moon);
            let y = fly(&f, y0, t, &tol, false).unwrap().y;
            let end = |dv: [f64; 3]| {
                let mut y = y0;
                for k in 0..3 {
                    y[3 + k] += dv[k];
                }
                states_at(&f, y, &[t], &tol).unwrap()[0]
            };
            let h = 1e-6;
            for j in 0..3 {
                let mut e = [0.0; 3];
                e[j] = h;
                let (p, m) = (end(e), end([-e[0], -e[1], -e[2]]));
                for i in 0..6 {
                    let fd = (p[i] - m[i]) / (2.0 * h);
                    let an = y[6 + 3 * i + j];
                    assert!((fd - an).abs() <= 1e-5 * an.abs().max(1.0), "moon {moon} d y{i}/d v{j}: {an} vs {fd}");
                }
            }
            assert!(y[..6].iter().zip(end([0.0; 3])).all(|(a, b)| (a - b).abs() <= 1e-6 * b.abs().max(1.0)));
        }
    }

    /// The full transition matrix against central differences, forward and backward, with
    /// the Moon's gravity.
    #[test]
    fn val_transition_matrix_matches_central_differences() {
        let b = ModelBodies::new([0.1, 0.2, 1.0], [1.0, 0.0, 0.0], 0.7);
        let f = force(&b, true);
        let tol = Tolerances::default();
        let y0 = [3.0e5, 1.0e5, 2.0e4, -0.3, 0.9, 0.1];
        for (t0, t1) in [(1.0e5, 9.0e5), (9.0e5, 2.0e5)] {
            let (_, phi) = transition(&f, y0, t0, t1, &tol).unwrap();
            for j in 0..6 {
                let h = if j < 3 { 1e-2 } else { 1e-7 };
                let mut p = y0;
                p[j] += h;
                let mut m = y0;
                m[j] -= h;
                let (yp, _) = transition(&f, p, t0, t1, &tol).unwrap();
                let (ym, _) = transition(&f, m, t0, t1, &tol).unwrap();
                for i in 0..6 {
                    let fd = (yp[i] - ym[i]) / (2.0 * h);
                    assert!((fd - phi[i][j]).abs() <= 1e-5 * phi[i][j].abs().max(if i < 3 { 1.0 } else { 1e-6 }), "{t0}->{t1} d y{i}/d y0{j}: {} vs {fd}", phi[i][j]);
                }
            }
        }
    }

    /// Without the Sun and the Moon, the trajectory is a Kepler orbit: energy and angular
    /// momentum conserved, and the apsides found where r . v changes sign.
    #[test]
    fn val_two_body_conserves_energy_and_finds_apsides() {
        struct Far;
        impl Bodies for Far {
            fn geometry(&self, _t: f64) -> crate::ephemeris::Geometry {
                crate::ephemeris::Geometry {
                    moon: crate::ephemeris::State { r_km: [1e30, 0.0, 0.0], v_kms: [0.0, 1.0, 0.0] },
                    sun_r_km: [1e30, 0.0, 0.0],
                }
            }
            fn gm(&self) -> Gm {
                Gm { earth: 398_600.0, moon: 0.0, sun: 0.0 }
            }
        }
        let f = Force { bodies: &Far, gm: Far.gm(), moon_gravity: false };
        let y0 = [7000.0, 0.0, 0.0, 0.0, 9.0, 1.0];
        let energy = |y: &[f64]| 0.5 * dot([y[3], y[4], y[5]], [y[3], y[4], y[5]]) - 398_600.0 / dot([y[0], y[1], y[2]], [y[0], y[1], y[2]]).sqrt();
        let fl = fly(&f, y0, 5.0 * 86_400.0, &Tolerances::default(), true).unwrap();
        assert!((energy(&fl.y) / energy(&y0) - 1.0).abs() < 1e-10);
        // Period from the vis-viva semi-major axis; apogees half a period after each perigee.
        let a = -398_600.0 / (2.0 * energy(&y0));
        let period = std::f64::consts::TAU * (a.powi(3) / 398_600.0).sqrt();
        let apo: Vec<f64> = fl.apsides.iter().filter(|e| !e.rising).map(|e| e.t_s).collect();
        assert!(!apo.is_empty());
        for (k, t) in apo.iter().enumerate() {
            assert!((t - (k as f64 + 0.5) * period).abs() < 1e-2, "apogee {k} at {t}, period {period}");
        }
    }
}
