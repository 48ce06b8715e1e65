//! Samples of flown trajectories dense enough for a reader that interpolates them (the
//! ephemeris files of [`crate::oem`]: GMAT and STK read an OEM with Lagrange or Hermite
//! polynomials over a few neighbouring states).
//!
//! The step follows the motion: a fraction of the local time scale
//! `tau = min over the gravitating bodies of min(d / |w|, sqrt(d^3 / mu))` (`d`, `w` the
//! position and velocity relative to the Earth, and to the Moon when it has gravity), at most
//! [`Sampling::max_step_s`]. An interpolating polynomial of degree `n` over steps `h` errs by
//! about `d (h / tau)^(n+1)` times a constant (`1e-3` for 8 points): the default fraction 0.05
//! keeps a degree-7 Lagrange reader far below a kilometre next to a 100 km periapsis, where
//! `tau` is ~13 minutes (the Python test `test_oem.py` measures it).

use crate::bodies::{Bodies, Gm, RealBodies};
use crate::ephemeris::{Ephemeris, dot, sub};
use crate::error::{EphemError, Result};
use crate::propagate::{Force, states_stepped};
use crate::shoot::{Node, NodeKind, Shifted};
use crate::time::TdbSeconds;
use moonhop_core::Tolerances;
use moonhop_core::constants::SECONDS_PER_DAY;

/// Shortest sample step, s (a floor for a state that passes through a body's centre, as a
/// massless-Moon leg departs).
pub const MIN_STEP_S: f64 = 1.0;

/// How densely a flight is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    /// The step as a fraction of the local time scale.
    pub step_fraction: f64,
    /// Longest step, s.
    pub max_step_s: f64,
}

impl Default for Sampling {
    fn default() -> Self {
        Self { step_fraction: 0.05, max_step_s: 3600.0 }
    }
}

impl Sampling {
    /// The settings' own checks (an `InvalidInput` naming the field).
    pub fn validate(&self) -> Result<()> {
        if !(self.step_fraction.is_finite() && self.step_fraction > 0.0 && self.step_fraction <= 1.0) {
            return Err(EphemError::InvalidInput { name: "step_fraction", value: self.step_fraction.to_string(), reason: "must be in (0, 1]" });
        }
        if !(self.max_step_s.is_finite() && self.max_step_s >= MIN_STEP_S) {
            return Err(EphemError::InvalidInput { name: "max_step_s", value: self.max_step_s.to_string(), reason: "must be finite and >= 1 s" });
        }
        Ok(())
    }

    /// The step after the state `y` at `t_s`.
    pub(crate) fn step_s<B: Bodies>(&self, force: &Force<'_, B>, t_s: f64, y: &[f64; 6]) -> f64 {
        (self.step_fraction * time_scale_s(force, t_s, y)).clamp(MIN_STEP_S, self.max_step_s)
    }
}

/// The local time scale of the motion at `t_s` (s): for the Earth and, with the Moon's gravity,
/// the Moon, the shorter of `d / |w|` and `sqrt(d^3 / mu)` (relative distance and speed).
pub fn time_scale_s<B: Bodies>(force: &Force<'_, B>, t_s: f64, y: &[f64; 6]) -> f64 {
    let scale = |d: [f64; 3], w: [f64; 3], mu: f64| {
        let r = dot(d, d).sqrt();
        (r / dot(w, w).sqrt()).min((r * r * r / mu).sqrt())
    };
    let (r, v) = ([y[0], y[1], y[2]], [y[3], y[4], y[5]]);
    let earth = scale(r, v, force.gm.earth);
    if !force.moon_gravity {
        return earth;
    }
    let m = force.bodies.geometry(t_s).moon;
    earth.min(scale(sub(r, m.r_km), sub(v, m.v_kms), force.gm.moon))
}

/// The flight from `y0` for `tof_s` seconds, sampled by `sampling`: (s from the start, state),
/// from 0 to `tof_s` inclusive.
pub fn sample_flight<B: Bodies>(force: &Force<'_, B>, y0: [f64; 6], tof_s: f64, sampling: &Sampling, tol: &Tolerances) -> Result<Vec<(f64, [f64; 6])>> {
    sampling.validate()?;
    states_stepped(force, y0, tof_s, tol, |t, y| sampling.step_s(force, t, y))
}

/// A leg flown in DE421 from `y0` (geocentric ICRF) at `t0_tdb_s` for `tof_s`, with or without
/// the Moon's gravity, sampled by `sampling`: (TDB s, state).
pub fn sample_leg(
    eph: &Ephemeris,
    t0_tdb_s: TdbSeconds,
    y0: [f64; 6],
    tof_s: f64,
    moon_gravity: bool,
    sampling: &Sampling,
    tol: &Tolerances,
) -> Result<Vec<(TdbSeconds, [f64; 6])>> {
    if !(tof_s.is_finite() && tof_s >= 0.0) {
        return Err(EphemError::InvalidInput { name: "tof_s", value: tof_s.to_string(), reason: "must be finite and >= 0" });
    }
    let bodies = RealBodies::new(eph, t0_tdb_s, tof_s / SECONDS_PER_DAY + 1.0)?;
    let f = Force { bodies: &bodies, gm: Gm::DE421, moon_gravity };
    Ok(sample_flight(&f, y0, tof_s, sampling, tol)?.into_iter().map(|(t, y)| (t0_tdb_s + t, y)).collect())
}

/// A chain flown with the Moon's gravity, given by its nodes ([`crate::shoot::Shot::nodes`]),
/// sampled by `sampling`: one arc per leg, from a periapsis (its state leaving, after the
/// impulse) to the next (its state arriving, before it), each shooting segment flown forward
/// from its node as [`crate::shoot::Shot::trajectory`] flies it (so an arc passes its free
/// nodes with the shooting's defects, below its feasibility tolerance).
pub fn sample_nodes(eph: &Ephemeris, nodes: &[Node], sampling: &Sampling, tol: &Tolerances) -> Result<Vec<Vec<(TdbSeconds, [f64; 6])>>> {
    sampling.validate()?;
    let (Some(first), Some(last)) = (nodes.first(), nodes.last()) else { return Ok(Vec::new()) };
    if first.kind == NodeKind::Free || last.kind == NodeKind::Free {
        return Err(EphemError::InvalidInput { name: "nodes", value: format!("{} nodes", nodes.len()), reason: "must begin and end at a periapsis" });
    }
    if nodes.windows(2).any(|w| !(w[1].tdb_s > w[0].tdb_s)) || nodes.iter().any(|n| !n.tdb_s.is_finite()) {
        return Err(EphemError::InvalidInput { name: "nodes", value: format!("{} nodes", nodes.len()), reason: "must have finite, increasing epochs" });
    }
    let total = last.tdb_s - first.tdb_s;
    let bodies = RealBodies::new(eph, first.tdb_s, total / SECONDS_PER_DAY + 1.0)?;
    let mut arcs = Vec::new();
    let mut arc: Vec<(TdbSeconds, [f64; 6])> = Vec::new();
    for w in nodes.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let lb = Shifted { inner: &bodies, dt: a.tdb_s - first.tdb_s };
        let f = Force { bodies: &lb, gm: Gm::DE421, moon_gravity: true };
        let flown = sample_flight(&f, a.y_out, b.tdb_s - a.tdb_s, sampling, tol)?;
        // The segment's end is the next node's own state.
        arc.extend(flown[..flown.len() - 1].iter().map(|(t, y)| (a.tdb_s + t, *y)));
        if b.kind != NodeKind::Free {
            arc.push((b.tdb_s, b.y_in));
            arcs.push(std::mem::take(&mut arc));
        }
    }
    Ok(arcs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagate::states_at;

    /// Samples equal the states `states_at` gives at the same times (one flight, its dense
    /// output), begin at 0 and end at the time of flight, no step longer than the maximum, and
    /// steps shrink where the time scale does (a lunar pass).
    #[test]
    fn regress_samples_are_the_flight_at_their_times() {
        let eph = crate::leg::tests_kernel();
        let t0 = crate::time::parse_tdb_seconds("2022-11-16T06:47:44Z").unwrap();
        let g = eph.geometry(t0).unwrap();
        // 2000 km from the Moon's centre, 2.3 km/s relative to it: a lunar hyperbola.
        let (rm, vm) = (g.moon.r_km, g.moon.v_kms);
        let n = crate::ephemeris::unit(rm);
        let t = crate::ephemeris::unit(crate::ephemeris::cross([0.0, 0.0, 1.0], n));
        let y0 = [rm[0] + 2000.0 * n[0], rm[1] + 2000.0 * n[1], rm[2] + 2000.0 * n[2], vm[0] + 2.3 * t[0], vm[1] + 2.3 * t[1], vm[2] + 2.3 * t[2]];
        let tol = Tolerances::default();
        let s = Sampling::default();
        let tof = 3.0 * SECONDS_PER_DAY;
        let bodies = RealBodies::new(&eph, t0, 4.0).unwrap();
        let f = Force { bodies: &bodies, gm: Gm::DE421, moon_gravity: true };
        let got = sample_flight(&f, y0, tof, &s, &tol).unwrap();
        assert_eq!(got[0], (0.0, y0));
        assert_eq!(got.last().unwrap().0, tof);
        let times: Vec<f64> = got.iter().map(|(t, _)| *t).collect();
        assert!(times.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= s.max_step_s * (1.0 + 1e-12)));
        let want = states_at(&f, y0, &times, &tol).unwrap();
        let leg = sample_leg(&eph, t0, y0, tof, true, &s, &tol).unwrap();
        assert!(leg.iter().zip(&got).all(|(a, b)| a.1 == b.1 && a.0 == t0 + b.0));
        for ((_, y), w) in got.iter().zip(&want) {
            assert_eq!(y, w);
        }
        // Next to the Moon the steps are a fraction of ~15 minutes; far away, the maximum.
        assert!(times[1] < 60.0, "{}", times[1]);
        assert!(times.windows(2).any(|w| w[1] - w[0] == s.max_step_s));
        assert!(sample_leg(&eph, t0, y0, tof, true, &Sampling { step_fraction: 0.0, ..s }, &tol).is_err());
        assert!(sample_leg(&eph, t0, y0, -1.0, true, &s, &tol).is_err());
        assert_eq!(sample_leg(&eph, t0, y0, 0.0, true, &s, &tol).unwrap(), vec![(t0, y0)]);
    }
}
