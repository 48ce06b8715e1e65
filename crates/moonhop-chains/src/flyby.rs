//! The planar patched-conic lunar flyby (SPEC §5).
//!
//! v-infinity vectors are in the Moon's local (Rhat, Vhat) basis, km/s; radii are from the
//! Moon's centre, km. With `e = 1 + rp v^2 / muM` the eccentricity of a hyperbola of speed `v`
//! and periapsis radius `rp`:
//!
//! - largest bend of a flyby at one speed: `delta_max = 2 asin(1 / (1 + rp v^2 / muM))`;
//! - periapsis radius for a bend `delta` at one speed: `rp = muM / v^2 (1 / sin(delta/2) - 1)`;
//! - a powered flyby joins an incoming speed `vin` to an outgoing `vout` with one impulse at
//!   periapsis, `dv = |sqrt(vout^2 + 2 muM/rp) - sqrt(vin^2 + 2 muM/rp)|`, `rp` solving
//!   `asin(1/e_in) + asin(1/e_out) = delta` (bracketed Brent on `ln rp`);
//! - capture into a lunar orbit of periapsis radius `rp` and apoapsis radius `ra`, burning at
//!   `rp`: `dv = sqrt(v^2 + 2 muM/rp) - sqrt(muM (2/rp - 2/(rp + ra)))`.
//!
//! Where the periapsis that the bend needs lies below the lowest allowed radius, the flyby is
//! infeasible: [`Flyby::feasible`] is false, [`Flyby::dv_kms`] is the impulse at the lowest
//! radius and [`Flyby::bend_excess_rad`] the part of the bend it cannot give. The optimiser
//! works with that extension ([`Flyby::gradients`]); a user-facing `dv` is NaN there
//! ([`powered_dv_kms`]).

use crate::error::{Result, invalid, non_negative, positive};
use moonhop_core::constants::{MU_MOON, R_MOON};
use moonhop_ode::roots::brent;

/// Bracket of the periapsis search, km: the bend tends to pi as `rp -> 0` and to 0 as
/// `rp -> inf`; bends outside `[B(RP_HI), B(RP_LO)]` are given the bracket's ends.
const RP_LO_KM: f64 = 1e-3;
const RP_HI_KM: f64 = 1e15;

/// Angle between two vectors, rad in [0, pi]: `|atan2(a x b, a . b)|` (accurate for small
/// bends, where an arccos of a cosine near 1 is not).
pub fn bend_rad(a: [f64; 2], b: [f64; 2]) -> f64 {
    signed_angle(a, b).abs()
}

fn signed_angle(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1])
}

/// Largest bend (rad) of a flyby at speed `vinf_kms` (km/s) with periapsis radius `rp_km`
/// (km): `2 asin(1 / (1 + rp v^2 / muM))`.
pub fn max_bend_rad(vinf_kms: f64, rp_km: f64) -> f64 {
    2.0 * (1.0 / (1.0 + rp_km * vinf_kms * vinf_kms / MU_MOON)).asin()
}

/// The largest bend (rad) of the ballistic test (SPEC §5) between speeds `vin_kms` and
/// `vout_kms`: the one-speed formula at their mean, periapsis radius `rp_km`. The search, the
/// chain tables of the CLI and Python all apply this one rule.
pub fn mean_speed_max_bend_rad(vin_kms: f64, vout_kms: f64, rp_km: f64) -> f64 {
    max_bend_rad(0.5 * (vin_kms + vout_kms), rp_km)
}

/// Periapsis radius (km) of a flyby at speed `vinf_kms` that bends by `bend_rad`:
/// `muM / v^2 (1 / sin(delta / 2) - 1)`; infinite for no bend.
pub fn required_rp_km(vinf_kms: f64, bend_rad: f64) -> f64 {
    if bend_rad <= 0.0 {
        return f64::INFINITY;
    }
    MU_MOON / (vinf_kms * vinf_kms) * (1.0 / (0.5 * bend_rad).sin() - 1.0)
}

/// Bend (rad) of a flyby that comes in at `vin_kms`, leaves at `vout_kms` with an impulse at
/// periapsis radius `rp_km`: `asin(1/e_in) + asin(1/e_out)`.
pub fn two_speed_bend_rad(vin_kms: f64, vout_kms: f64, rp_km: f64) -> f64 {
    let half = |v: f64| (1.0 / (1.0 + rp_km * v * v / MU_MOON)).asin();
    half(vin_kms) + half(vout_kms)
}

/// Periapsis radius (km) at which a powered flyby from `vin_kms` to `vout_kms` bends by
/// `bend_rad`: the root of `asin(1/e_in) + asin(1/e_out) = bend` (Brent on `ln rp`); infinite
/// for bends too small to resolve (below the bend at 1e15 km), tiny for bends near pi.
pub fn periapsis_km(vin_kms: f64, vout_kms: f64, bend_rad: f64) -> f64 {
    let f = |x: f64| -> std::result::Result<f64, ()> { Ok(two_speed_bend_rad(vin_kms, vout_kms, x.exp()) - bend_rad) };
    let (lo, hi) = (RP_LO_KM.ln(), RP_HI_KM.ln());
    let (flo, fhi) = (f(lo).unwrap_or(f64::NAN), f(hi).unwrap_or(f64::NAN));
    if !(fhi < 0.0) {
        return f64::INFINITY;
    }
    if !(flo > 0.0) {
        return RP_LO_KM;
    }
    brent(f, lo, hi, flo, fhi, 1e-15).map(f64::exp).unwrap_or(f64::NAN)
}

/// Impulse (km/s) at periapsis radius `rp_km` that changes the hyperbolic excess speed from
/// `vin_kms` to `vout_kms`, signed (positive when speeding up).
fn signed_dv(vin_kms: f64, vout_kms: f64, rp_km: f64) -> f64 {
    if rp_km.is_infinite() {
        return vout_kms - vin_kms;
    }
    let e = 2.0 * MU_MOON / rp_km;
    (vout_kms * vout_kms + e).sqrt() - (vin_kms * vin_kms + e).sqrt()
}

/// One flyby of the Moon between an incoming and an outgoing v-infinity vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flyby {
    /// Incoming and outgoing vectors, km/s (local basis).
    pub vin: [f64; 2],
    pub vout: [f64; 2],
    /// Their magnitudes, km/s.
    pub vin_kms: f64,
    pub vout_kms: f64,
    /// Angle between them, rad.
    pub bend_rad: f64,
    /// Lowest allowed periapsis radius, km.
    pub rp_min_km: f64,
    /// Largest bend of the two-speed flyby at `rp_min_km`, rad.
    pub max_bend_rad: f64,
    /// Periapsis radius that gives the bend, km (may lie below `rp_min_km`; infinite for no bend).
    pub rp_km: f64,
    /// Periapsis impulse, km/s, at `max(rp_km, rp_min_km)`: exact when feasible.
    pub dv_kms: f64,
    /// The bend reachable at `rp_min_km`: `rp_km >= rp_min_km`.
    pub feasible: bool,
    /// `bend - max_bend`, rad (positive when infeasible).
    pub bend_excess_rad: f64,
}

/// The flyby between `vin` and `vout` (local basis, km/s) with periapsis altitude at least
/// `min_alt_km` (km above the Moon's mean radius). Both vectors must be finite and non-zero.
pub fn flyby(vin: [f64; 2], vout: [f64; 2], min_alt_km: f64) -> Result<Flyby> {
    non_negative("min_alt_km", min_alt_km)?;
    let vin_kms = vin[0].hypot(vin[1]);
    let vout_kms = vout[0].hypot(vout[1]);
    positive("vinf_in_kms", vin_kms)?;
    positive("vinf_out_kms", vout_kms)?;
    Ok(flyby_unchecked(vin, vout, R_MOON + min_alt_km))
}

pub(crate) fn flyby_unchecked(vin: [f64; 2], vout: [f64; 2], rp_min_km: f64) -> Flyby {
    let vin_kms = vin[0].hypot(vin[1]);
    let vout_kms = vout[0].hypot(vout[1]);
    let bend = bend_rad(vin, vout);
    let max_bend = two_speed_bend_rad(vin_kms, vout_kms, rp_min_km);
    let rp = periapsis_km(vin_kms, vout_kms, bend);
    let feasible = rp >= rp_min_km;
    Flyby {
        vin,
        vout,
        vin_kms,
        vout_kms,
        bend_rad: bend,
        rp_min_km,
        max_bend_rad: max_bend,
        rp_km: rp,
        dv_kms: signed_dv(vin_kms, vout_kms, rp.max(rp_min_km)).abs(),
        feasible,
        bend_excess_rad: bend - max_bend,
    }
}

impl Flyby {
    /// Periapsis altitude of the flyby, km (infinite for no bend).
    pub fn alt_km(&self) -> f64 {
        self.rp_km - R_MOON
    }

    /// `|vout| - |vin|`, km/s.
    pub fn mismatch_kms(&self) -> f64 {
        self.vout_kms - self.vin_kms
    }

    /// The ballistic test's largest bend at `rp_min_km` ([`mean_speed_max_bend_rad`]), rad.
    pub fn max_bend_mean_rad(&self) -> f64 {
        mean_speed_max_bend_rad(self.vin_kms, self.vout_kms, self.rp_min_km)
    }

    /// Periapsis radius of the one-speed flyby at the mean speed that gives the bend, km
    /// (infinite for no bend).
    pub fn rp_mean_km(&self) -> f64 {
        required_rp_km(0.5 * (self.vin_kms + self.vout_kms), self.bend_rad)
    }

    /// The ballistic test (SPEC §5): the speeds agree within `vinf_tol_kms` and the bend is
    /// at most [`Self::max_bend_mean_rad`] (to 1e-12 relative).
    pub fn ballistic(&self, vinf_tol_kms: f64) -> bool {
        self.mismatch_kms().abs() <= vinf_tol_kms && self.bend_rad <= self.max_bend_mean_rad() * (1.0 + 1e-12)
    }

    /// The impulse as a user sees it: `dv_kms` when feasible, NaN when the bend cannot be
    /// reached above the lowest periapsis.
    pub fn dv_or_nan(&self) -> f64 {
        if self.feasible { self.dv_kms } else { f64::NAN }
    }

    /// The signed impulse `s` (`dv = |s|`) and the bend excess `g`, with their gradients
    /// with respect to the two vectors: what the optimiser linearises.
    pub fn gradients(&self) -> FlybyGradients {
        let (p, q) = (self.vin_kms, self.vout_kms);
        let (a, b) = (self.vin, self.vout);
        let mu = MU_MOON;
        // d|a|/da = a/p.
        let dp = [a[0] / p, a[1] / p];
        let dq = [b[0] / q, b[1] / q];
        // Bend: delta = |theta|, theta the angle from a to b.
        let theta = signed_angle(a, b);
        let sg = if theta >= 0.0 { 1.0 } else { -1.0 };
        let dd_da = [sg * a[1] / (p * p), -sg * a[0] / (p * p)];
        let dd_db = [-sg * b[1] / (q * q), sg * b[0] / (q * q)];
        // Half-bend h(v, rp) = asin(1/e), e = 1 + rp v^2/mu: dh/de = -1/(e sqrt(e^2 - 1)).
        let dh_de = |v: f64, rp: f64| {
            let e = 1.0 + rp * v * v / mu;
            -1.0 / (e * (e * e - 1.0).sqrt())
        };
        // Bend excess g = delta - B(rp_min; p, q).
        let rpm = self.rp_min_km;
        let db_dp_min = dh_de(p, rpm) * 2.0 * rpm * p / mu;
        let db_dq_min = dh_de(q, rpm) * 2.0 * rpm * q / mu;
        let g = self.bend_excess_rad;
        let dg_da = [dd_da[0] - db_dp_min * dp[0], dd_da[1] - db_dp_min * dp[1]];
        let dg_db = [dd_db[0] - db_dq_min * dq[0], dd_db[1] - db_dq_min * dq[1]];
        // Signed impulse.
        let (s, ds_da, ds_db);
        if self.rp_km.is_infinite() {
            s = q - p;
            ds_da = [-dp[0], -dp[1]];
            ds_db = dq;
        } else {
            let rp = self.rp_km.max(rpm);
            let e = 2.0 * mu / rp;
            let (sq, sp) = ((q * q + e).sqrt(), (p * p + e).sqrt());
            s = sq - sp;
            // Partial derivatives at fixed rp, and with respect to rp.
            let (mut s_p, mut s_q, mut s_d) = (-p / sp, q / sq, 0.0);
            if self.feasible {
                let s_rp = -mu / (rp * rp) * (1.0 / sq - 1.0 / sp);
                let b_rp = dh_de(p, rp) * p * p / mu + dh_de(q, rp) * q * q / mu;
                let b_p = dh_de(p, rp) * 2.0 * rp * p / mu;
                let b_q = dh_de(q, rp) * 2.0 * rp * q / mu;
                // B(rp, p, q) = delta: drp = (d delta - B_p dp - B_q dq) / B_rp.
                s_p -= s_rp * b_p / b_rp;
                s_q -= s_rp * b_q / b_rp;
                s_d = s_rp / b_rp;
            }
            ds_da = [s_p * dp[0] + s_d * dd_da[0], s_p * dp[1] + s_d * dd_da[1]];
            ds_db = [s_q * dq[0] + s_d * dd_db[0], s_q * dq[1] + s_d * dd_db[1]];
        }
        FlybyGradients { s, ds_da, ds_db, g, dg_da, dg_db }
    }
}

/// The linearisation data of one flyby (see [`Flyby::gradients`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlybyGradients {
    /// Signed periapsis impulse, km/s (`dv = |s|`).
    pub s: f64,
    pub ds_da: [f64; 2],
    pub ds_db: [f64; 2],
    /// Bend excess over the largest bend at the lowest periapsis, rad (feasible when <= 0).
    pub g: f64,
    pub dg_da: [f64; 2],
    pub dg_db: [f64; 2],
}

/// Powered-flyby impulse (km/s) from `vin` to `vout` (local basis, km/s) with periapsis
/// altitude at least `min_alt_km`; NaN where the bend needs a lower periapsis.
pub fn powered_dv_kms(vin: [f64; 2], vout: [f64; 2], min_alt_km: f64) -> Result<f64> {
    Ok(flyby(vin, vout, min_alt_km)?.dv_or_nan())
}

/// A lunar orbit to be captured into: periapsis and apoapsis altitudes above the Moon's mean
/// radius, km.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureOrbit {
    pub peri_alt_km: f64,
    pub apo_alt_km: f64,
}

impl CaptureOrbit {
    /// Validates the altitudes: finite, `0 <= peri <= apo`.
    pub fn new(peri_alt_km: f64, apo_alt_km: f64) -> Result<Self> {
        non_negative("capture peri_alt_km", peri_alt_km)?;
        non_negative("capture apo_alt_km", apo_alt_km)?;
        if apo_alt_km < peri_alt_km {
            return Err(invalid("capture apo_alt_km", apo_alt_km, format!("must be >= the periapsis altitude {peri_alt_km}")));
        }
        Ok(Self { peri_alt_km, apo_alt_km })
    }

    /// Burn at periapsis (km/s) from a hyperbola of excess speed `vinf_kms` into this orbit,
    /// and its derivative with respect to `vinf_kms`.
    pub fn dv_kms(&self, vinf_kms: f64) -> (f64, f64) {
        let rp = R_MOON + self.peri_alt_km;
        let ra = R_MOON + self.apo_alt_km;
        let vh = (vinf_kms * vinf_kms + 2.0 * MU_MOON / rp).sqrt();
        let vo = (MU_MOON * (2.0 / rp - 2.0 / (rp + ra))).sqrt();
        (vh - vo, vinf_kms / vh)
    }

    /// Burn at periapsis (km/s) into this orbit from a speed `speed_kms` relative to the Moon
    /// there (a hyperbola's or an ellipse's; negative when the arrival is slower than the
    /// orbit's periapsis speed).
    pub fn dv_from_periapsis_speed_kms(&self, speed_kms: f64) -> f64 {
        let rp = R_MOON + self.peri_alt_km;
        let ra = R_MOON + self.apo_alt_km;
        speed_kms - (MU_MOON * (2.0 / rp - 2.0 / (rp + ra))).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tolerance of the identities below, rad or km/s.
    const TIGHT: f64 = 1e-12;

    #[test]
    fn one_speed_formulas_invert_each_other() {
        for &(v, rp) in &[(0.3, 1837.4), (1.2, 5000.0), (2.1, 1e5)] {
            let d = max_bend_rad(v, rp);
            assert!((required_rp_km(v, d) - rp).abs() < 1e-8 * rp);
            // At equal speeds the two-speed bend is the one-speed bend.
            assert!((two_speed_bend_rad(v, v, rp) - d).abs() < TIGHT);
        }
    }

    #[test]
    fn periapsis_root_solves_the_bend_equation() {
        for &(p, q, d) in &[(0.6, 0.7, 0.4), (1.2, 1.0, 1.0), (0.2, 2.0, 0.05), (1.0, 1.0, 1e-6)] {
            let rp = periapsis_km(p, q, d);
            assert!((two_speed_bend_rad(p, q, rp) - d).abs() < 1e-12, "{p} {q} {d}: rp {rp}");
        }
        assert!(periapsis_km(1.0, 1.0, 0.0).is_infinite());
    }

    #[test]
    fn ballistic_flyby_costs_nothing() {
        // Same speed, bend below the maximum: dv = 0 exactly, periapsis from the one-speed formula.
        let v = 0.9f64;
        let a = [v, 0.0];
        let b = [v * 0.3f64.cos(), v * 0.3f64.sin()];
        let f = flyby(a, b, 100.0).unwrap();
        assert!(f.feasible);
        assert!(f.dv_kms < 1e-15);
        assert!((f.rp_km - required_rp_km(v, 0.3)).abs() < 1e-6 * f.rp_km);
    }

    #[test]
    fn radial_change_without_bend_costs_the_speed_difference() {
        let f = flyby([0.5, 0.5], [0.7, 0.7], 100.0).unwrap();
        assert!((f.dv_kms - (0.7 - 0.5) * 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn too_much_bend_is_infeasible() {
        let f = flyby([1.0, 0.0], [-1.0, 0.01], 100.0).unwrap();
        assert!(!f.feasible && f.bend_excess_rad > 0.0);
        assert!(f.dv_or_nan().is_nan());
        assert!(flyby([0.0, 0.0], [1.0, 0.0], 100.0).is_err());
        assert!(flyby([1.0, 0.0], [1.0, 0.0], -1.0).is_err());
    }

    /// Central differences of the signed impulse and the bend excess against [`Flyby::gradients`].
    #[test]
    fn gradients_match_central_differences() {
        let cases = [
            ([0.61, 0.32], [0.12, 0.71], 100.0),  // feasible, different speeds
            ([1.1, -0.2], [0.9, 0.5], 100.0),     // feasible
            ([0.3, 0.05], [-0.25, 0.2], 200.0),   // infeasible: rp clamped
        ];
        let h = 1e-6;
        for (a, b, alt) in cases {
            let rpm = R_MOON + alt;
            let gr = flyby_unchecked(a, b, rpm).gradients();
            for i in 0..4 {
                let bump = |sgn: f64| {
                    let (mut a2, mut b2) = (a, b);
                    if i < 2 { a2[i] += sgn * h } else { b2[i - 2] += sgn * h }
                    flyby_unchecked(a2, b2, rpm).gradients()
                };
                let (up, dn) = (bump(1.0), bump(-1.0));
                let ds = (up.s - dn.s) / (2.0 * h);
                let dg = (up.g - dn.g) / (2.0 * h);
                let (es, eg) = if i < 2 { (gr.ds_da[i], gr.dg_da[i]) } else { (gr.ds_db[i - 2], gr.dg_db[i - 2]) };
                assert!((ds - es).abs() < 1e-6 * (1.0 + es.abs()), "case {a:?} {b:?} comp {i}: fd {ds} vs {es}");
                assert!((dg - eg).abs() < 1e-6 * (1.0 + eg.abs()), "case {a:?} {b:?} comp {i}: fd {dg} vs {eg}");
            }
        }
    }

    #[test]
    fn capture_burn_matches_vis_viva() {
        let orbit = CaptureOrbit::new(100.0, 10_000.0).unwrap();
        let (dv, ddv) = orbit.dv_kms(0.0);
        // From a parabola (v-infinity 0) the burn is the escape speed minus the orbit's periapsis speed.
        let rp = R_MOON + 100.0;
        let a = R_MOON + 0.5 * (100.0 + 10_000.0);
        let expected = (2.0 * MU_MOON / rp).sqrt() - (MU_MOON * (2.0 / rp - 1.0 / a)).sqrt();
        assert!((dv - expected).abs() < TIGHT);
        assert_eq!(ddv, 0.0);
        assert!(CaptureOrbit::new(100.0, 50.0).is_err());
    }
}
