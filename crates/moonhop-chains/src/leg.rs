//! One leg of a chain as a smooth function of its departure v-infinity and solar phase.
//!
//! A leg of a given family at `(vinf, theta0)` is the corrected transfer `(lat, T)` with
//! `F(lat, T; vinf, theta0) = r(T) - rM(T) = 0` (SPEC §4). Its arrival vector `a` (local basis)
//! is then a function of `(vinf, theta0)` alone, with derivatives from the implicit function
//! theorem on `F`: `d(lat, T)/d(vinf, theta0) = -[F_lat F_T]^-1 [F_vinf F_theta0]`, and
//! `da = a_lat dlat + a_T dT + a_vinf dvinf + a_theta0 dtheta0`, every partial from one
//! propagation with the STM ([`moonhop_families::corrector::partials`]).
//!
//! [`continue_leg`] moves a leg to another `(vinf, theta0)` in steps, with these derivatives as
//! the predictor and the corrector after each step; a corrected point far from its predictor
//! is refused (the guard against silent jumps to another branch, SPEC §7).

use moonhop_core::{Departure, Subscript};
use moonhop_families::corrector::{Partials, correct, partials};
use moonhop_families::{CorrectorConfig, Status};

/// A corrected leg and its sensitivities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Departure subscript.
    pub subscript: Subscript,
    /// Departure v-infinity, km/s.
    pub vinf_kms: f64,
    /// Solar phase at departure, rad (not reduced).
    pub theta0_rad: f64,
    /// Departure latitude, rad.
    pub lat_rad: f64,
    /// Time of flight, s.
    pub tof_s: f64,
    /// Miss distance at arrival, km.
    pub miss_km: f64,
    /// Arrival v-infinity vector in the Moon's local basis, km/s.
    pub arrival_local: [f64; 2],
    /// `d(lat, T) / d(vinf, theta0)`: `dlat[0] = dlat/dvinf` (rad per km/s), `dlat[1] = dlat/dtheta0`.
    pub dlat: [f64; 2],
    /// `dT/dvinf` (s per km/s), `dT/dtheta0` (s per rad).
    pub dtof: [f64; 2],
    /// `da_i/dvinf`, `da_i/dtheta0` for the two components `i` of the arrival vector.
    pub darr: [[f64; 2]; 2],
}

impl Leg {
    /// The departure vector in the Moon's local basis, km/s.
    pub fn departure_local(&self) -> [f64; 2] {
        self.departure().vinf_local()
    }

    /// The departure (not validated: every leg here was corrected).
    pub fn departure(&self) -> Departure {
        Departure { vinf_kms: self.vinf_kms, theta0_rad: self.theta0_rad, subscript: self.subscript, lat_rad: self.lat_rad }
    }

    /// Derivative of the departure vector with respect to the latitude, km/s per rad.
    pub fn ddeparture_dlat(&self) -> [f64; 2] {
        let (s, c) = self.lat_rad.sin_cos();
        [-self.vinf_kms * s * self.subscript.sin_lon(), self.vinf_kms * c]
    }

    /// Derivative of the departure vector with respect to the speed (the unit direction).
    pub fn ddeparture_dvinf(&self) -> [f64; 2] {
        let (s, c) = self.lat_rad.sin_cos();
        [c * self.subscript.sin_lon(), s]
    }

    /// The first-order prediction of `(lat, T)` at `(vinf, theta0)`.
    pub fn predict(&self, vinf_kms: f64, theta0_rad: f64) -> (f64, f64) {
        let (dv, dth) = (vinf_kms - self.vinf_kms, theta0_rad - self.theta0_rad);
        (self.lat_rad + self.dlat[0] * dv + self.dlat[1] * dth, self.tof_s + self.dtof[0] * dv + self.dtof[1] * dth)
    }
}

/// Why a leg could not be solved: the corrector's status (or `Singular` for a Jacobian that
/// cannot be inverted, `OutOfRange` for a branch jump or a latitude off the globe).
pub type LegFailure = Status;

/// Builds the sensitivities at a corrected point.
fn with_partials(dep: Departure, tof_s: f64, miss_km: f64, p: &Partials) -> Result<Leg, LegFailure> {
    let [[fl0, ft0, fv0, fth0], [fl1, ft1, fv1, fth1]] = p.df;
    let det = fl0 * ft1 - fl1 * ft0;
    if !(det.abs() > 1e-14 * (fl0.hypot(fl1) * ft0.hypot(ft1))) {
        return Err(Status::Singular);
    }
    // Solve [F_lat F_T] x = -rhs for the two right-hand sides.
    let solve = |r0: f64, r1: f64| (-(ft1 * r0 - ft0 * r1) / det, -(-fl1 * r0 + fl0 * r1) / det);
    let (dlat_v, dt_v) = solve(fv0, fv1);
    let (dlat_th, dt_th) = solve(fth0, fth1);
    let mut darr = [[0.0; 2]; 2];
    for (i, row) in p.da.iter().enumerate() {
        darr[i][0] = row[0] * dlat_v + row[1] * dt_v + row[2];
        darr[i][1] = row[0] * dlat_th + row[1] * dt_th + row[3];
    }
    Ok(Leg {
        subscript: dep.subscript,
        vinf_kms: dep.vinf_kms,
        theta0_rad: dep.theta0_rad,
        lat_rad: dep.lat_rad,
        tof_s,
        miss_km,
        arrival_local: p.arrival_local,
        dlat: [dlat_v, dlat_th],
        dtof: [dt_v, dt_th],
        darr,
    })
}

/// Corrects a leg at `(vinf_kms, theta0_rad)` from a guess `(lat_rad, tof_s)` and computes its
/// sensitivities.
pub fn solve_leg(
    subscript: Subscript,
    vinf_kms: f64,
    theta0_rad: f64,
    lat_rad: f64,
    tof_s: f64,
    cfg: &CorrectorConfig,
) -> Result<Leg, LegFailure> {
    if !(lat_rad.abs() <= std::f64::consts::FRAC_PI_2) || !(vinf_kms > 0.0) || !(tof_s > 0.0) {
        return Err(Status::OutOfRange);
    }
    let dep = Departure { vinf_kms, theta0_rad, subscript, lat_rad };
    let r = correct(&dep, tof_s, cfg);
    if r.status != Status::Converged {
        return Err(r.status);
    }
    let dep = dep.with_lat(r.lat_rad);
    let p = partials(&dep, r.tof_s, &cfg.tol).ok_or(Status::IntegrationFailed)?;
    with_partials(dep, r.tof_s, r.miss_km, &p)
}

/// Largest continuation step, in the scaled norm of [`step_norm`].
const MAX_STEP: f64 = 1.0;
/// Smallest step before the continuation gives up.
const MIN_STEP: f64 = 1e-4;

/// Size of a move in `(vinf, theta0)`: km/s per 0.02 and degrees per 2 — one unit is about
/// as far as a predictor stays reliable on the long legs.
fn step_norm(dv_kms: f64, dth_rad: f64) -> f64 {
    (dv_kms / 0.02).hypot(dth_rad.to_degrees() / 2.0)
}

/// Distance between a corrected point and its predictor, scaled (deg of latitude, days).
fn jump(leg: &Leg, lat_pred: f64, tof_pred: f64) -> f64 {
    (leg.lat_rad - lat_pred).to_degrees().hypot((leg.tof_s - tof_pred) / 86_400.0)
}

/// Whether `next`, corrected from the prediction `(lat_pred, tof_pred)` made at `from`, stays
/// on `from`'s branch: nearer its predictor than half the predicted move (plus 1e-3 deg or day).
pub fn accepts(from: &Leg, next: &Leg, lat_pred: f64, tof_pred: f64) -> bool {
    let moved = (lat_pred - from.lat_rad).to_degrees().hypot((tof_pred - from.tof_s) / 86_400.0);
    jump(next, lat_pred, tof_pred) <= 0.5 * moved + 1e-3
}

/// Solves `from`'s family at `(vinf_kms, theta0_rad)` by continuation: first-order predictor,
/// corrector, steps of at most one [`step_norm`] unit, halved when the corrector fails or
/// lands farther from the predictor than half the predicted move (plus 1e-3 deg or day).
pub fn continue_leg(from: &Leg, vinf_kms: f64, theta0_rad: f64, cfg: &CorrectorConfig) -> Result<Leg, LegFailure> {
    continue_leg_within(from, vinf_kms, theta0_rad, cfg, 400).map_err(|(e, _)| e)
}

/// [`continue_leg`] with at most `max_solves` corrections: a trial point of an optimiser
/// that the continuation cannot reach quickly is better rejected than chased. On failure,
/// also the farthest leg reached on the way (`from` itself if no step succeeded).
pub fn continue_leg_within(
    from: &Leg,
    vinf_kms: f64,
    theta0_rad: f64,
    cfg: &CorrectorConfig,
    max_solves: usize,
) -> Result<Leg, (LegFailure, Leg)> {
    let mut cur = *from;
    let mut frac_step = 1.0f64;
    let mut last_err;
    for _ in 0..max_solves {
        let (dv, dth) = (vinf_kms - cur.vinf_kms, theta0_rad - cur.theta0_rad);
        let dist = step_norm(dv, dth);
        if dist == 0.0 {
            return Ok(cur);
        }
        let u = (frac_step * MAX_STEP / dist).min(1.0);
        let (v, th) = if u >= 1.0 { (vinf_kms, theta0_rad) } else { (cur.vinf_kms + u * dv, cur.theta0_rad + u * dth) };
        let (lat, tof) = cur.predict(v, th);
        match solve_leg(cur.subscript, v, th, lat, tof, cfg) {
            Ok(next) if accepts(&cur, &next, lat, tof) => {
                cur = next;
                frac_step = (frac_step * 1.5).min(1.0);
                continue;
            }
            Ok(_) => last_err = Status::OutOfRange,
            Err(e) => last_err = e,
        }
        frac_step *= 0.5;
        if frac_step * MAX_STEP < MIN_STEP {
            return Err((last_err, cur));
        }
    }
    Err((Status::MaxIterations, cur))
}

/// How far `reached` got from `from` toward `(vinf_kms, theta0_rad)`, as a fraction of the
/// way in [`step_norm`] (0 when the target is `from` itself).
pub fn fraction_reached(from: &Leg, reached: &Leg, vinf_kms: f64, theta0_rad: f64) -> f64 {
    let total = step_norm(vinf_kms - from.vinf_kms, theta0_rad - from.theta0_rad);
    if total == 0.0 {
        return 0.0;
    }
    (step_norm(reached.vinf_kms - from.vinf_kms, reached.theta0_rad - from.theta0_rad) / total).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use moonhop_core::constants::SECONDS_PER_DAY;
    use moonhop_core::frames::se_rot_to_eci;
    use moonhop_core::globe::decompose_arrival;
    use moonhop_core::propagate::final_state;
    use moonhop_core::Tolerances;

    fn cfg() -> CorrectorConfig {
        CorrectorConfig { miss_tol_km: 1e-6, tol: Tolerances::with_rtol(1e-13), ..CorrectorConfig::default() }
    }

    /// Transfer (a) of the project's reference cases: vinf 1.2, theta0 60, o.
    fn leg_a() -> Leg {
        solve_leg(Subscript::Outward, 1.2, 60f64.to_radians(), -18.971629169184f64.to_radians(),
                  81.058874902232 * SECONDS_PER_DAY, &cfg()).unwrap()
    }

    /// The arrival vector from an independent decomposition of the final state (eci, SPEC §2).
    fn arrival_of(leg: &Leg) -> [f64; 2] {
        let dep = leg.departure();
        let (s, _) = final_state(&dep.state_se_rot(), leg.tof_s, &cfg().tol).unwrap();
        decompose_arrival(dep.theta0_rad, leg.tof_s, &se_rot_to_eci(leg.tof_s, &s)).vinf_local
    }

    #[test]
    fn arrival_vector_matches_the_globe_decomposition() {
        let leg = leg_a();
        let a = arrival_of(&leg);
        assert!((a[0] - leg.arrival_local[0]).abs() < 1e-9 && (a[1] - leg.arrival_local[1]).abs() < 1e-9);
    }

    /// Sensitivities against central differences of legs re-corrected at neighbouring
    /// (vinf, theta0).
    #[test]
    fn sensitivities_match_central_differences_of_corrected_legs() {
        let leg = leg_a();
        let c = cfg();
        let (hv, hth) = (1e-5, 1e-6);
        for (k, (dv, dth)) in [(hv, 0.0), (0.0, hth)].into_iter().enumerate() {
            let at = |sgn: f64| {
                let (v, th) = (leg.vinf_kms + sgn * dv, leg.theta0_rad + sgn * dth);
                let (lat, tof) = leg.predict(v, th);
                solve_leg(leg.subscript, v, th, lat, tof, &c).unwrap()
            };
            let (up, dn) = (at(1.0), at(-1.0));
            let h = 2.0 * (dv + dth);
            let fd_lat = (up.lat_rad - dn.lat_rad) / h;
            let fd_tof = (up.tof_s - dn.tof_s) / h;
            assert!((fd_lat - leg.dlat[k]).abs() < 1e-4 * leg.dlat[k].abs().max(1e-3), "dlat {k}: {fd_lat} vs {}", leg.dlat[k]);
            assert!((fd_tof - leg.dtof[k]).abs() < 1e-4 * leg.dtof[k].abs().max(1.0), "dtof {k}: {fd_tof} vs {}", leg.dtof[k]);
            for i in 0..2 {
                let fd = (arrival_of(&up)[i] - arrival_of(&dn)[i]) / h;
                assert!((fd - leg.darr[i][k]).abs() < 1e-4 * leg.darr[i][k].abs().max(1e-2), "da{i}/d{k}: {fd} vs {}", leg.darr[i][k]);
            }
        }
    }

    #[test]
    fn continuation_reaches_a_distant_point_and_matches_a_direct_solve() {
        let leg = leg_a();
        let c = cfg();
        let far = continue_leg(&leg, 1.25, 62f64.to_radians(), &c).unwrap();
        assert_eq!(far.vinf_kms, 1.25);
        assert!(far.miss_km < 1e-6);
        // Corrected again from its own values: the same point.
        let again = solve_leg(far.subscript, 1.25, far.theta0_rad, far.lat_rad, far.tof_s, &c).unwrap();
        assert!((again.lat_rad - far.lat_rad).abs() < 1e-10 && (again.tof_s - far.tof_s).abs() < 1e-4);
    }

    /// Out of corrections before the target: the failure says how far the branch was
    /// followed, with a corrected leg on the straight way there.
    #[test]
    fn a_continuation_out_of_budget_reports_how_far_it_got() {
        let leg = leg_a();
        let c = cfg();
        let (v, th) = (1.25, 62f64.to_radians());
        let (status, reached) = continue_leg_within(&leg, v, th, &c, 2).unwrap_err();
        assert_eq!(status, Status::MaxIterations);
        // Two unit steps of a way of hypot(0.05 / 0.02, 2 / 2) = 2.69 units.
        let f = fraction_reached(&leg, &reached, v, th);
        assert!((f - 2.0 / 2.5f64.hypot(1.0)).abs() < 1e-9, "fraction {f}");
        assert!(reached.miss_km < 1e-6);
        let along = (reached.vinf_kms - leg.vinf_kms) / (v - leg.vinf_kms);
        assert!((along - (reached.theta0_rad - leg.theta0_rad) / (th - leg.theta0_rad)).abs() < 1e-9);
        // With enough corrections the same call arrives.
        assert!(continue_leg_within(&leg, v, th, &c, 400).is_ok());
    }
}
