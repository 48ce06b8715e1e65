//! Re-correction of a guess and continuation in v-infinity at fixed theta0: what
//! `Database.transfer` and `Database.solutions` run (through `moonhop_chains::exact`) and
//! `Chain.refine` (through the binding's `correct`).
//!
//! A guess (lat, TOF) at the v-infinity of a table level is corrected there (Newton, SPEC §4),
//! then walked to the v-infinity wanted: secant predictor on (lat, TOF) through the last two
//! solutions (the first step predicts the current point), steps of at most `max_step_kms`,
//! grown by 1.5 after a success and halved after a failure, given up below
//! [`MIN_VINF_STEP_KMS`]. A walk that cannot go on stops at its last solution with the status
//! of the correction that failed: where the branch folds in v-infinity (no solution beyond),
//! the corrector stops converging there and the walk ends, it does not jump elsewhere.
//!
//! Every entry of [`correct_all`] is independent; the batch runs in parallel and its result
//! does not depend on the number of threads.

use crate::corrector::{CorrectorConfig, Report, Status, correct};
use crate::transfer::{Transfer, describe};
use moonhop_core::Departure;
use rayon::prelude::*;

/// Smallest v-infinity step of the continuation before it gives up, km/s.
pub const MIN_VINF_STEP_KMS: f64 = 1e-4;

/// Largest latitude a predicted departure may have, rad.
// NOTE: just inside ±90 deg, where `Departure::new` refuses a latitude; a secant predictor near a
// polar departure may overshoot the pole, and is clamped rather than refused.
pub const LAT_LIMIT_RAD: f64 = 1.5707;

/// The end of a walk in v-infinity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walk {
    /// The last correction: converged at the target, or the failed one where the walk stopped.
    pub report: Report,
    /// The v-infinity of `report`, km/s: the target when converged, else where it failed.
    pub vinf_kms: f64,
    /// The v-infinity of the last solution, km/s.
    pub last_solution_vinf_kms: f64,
    /// Corrections made after the first one.
    pub steps: u32,
}

/// Walks from the solution `(lat_rad, tof_s)` at `from_kms` to `to_kms` (see the module docs);
/// `correct(vinf_kms, lat_rad, tof_s)` corrects the predicted point (latitude already clamped to
/// [`LAT_LIMIT_RAD`]). `first` is the converged report at `from_kms`.
pub fn walk(
    first: Report,
    from_kms: f64,
    to_kms: f64,
    max_step_kms: f64,
    mut correct: impl FnMut(f64, f64, f64) -> Report,
) -> Walk {
    // (vinf, lat, tof) of the last two solutions.
    let mut prev: Option<(f64, f64, f64)> = None;
    let mut cur = (from_kms, first.lat_rad, first.tof_s);
    let mut last = first;
    let mut step = max_step_kms.min((to_kms - cur.0).abs());
    let mut steps = 0u32;
    while cur.0 != to_kms {
        let dir = (to_kms - cur.0).signum();
        let v = if (to_kms - cur.0).abs() <= step { to_kms } else { cur.0 + dir * step };
        let (lat, tof) = match prev {
            Some(p) if p.0 != cur.0 => {
                let u = (v - cur.0) / (cur.0 - p.0);
                (cur.1 + u * (cur.1 - p.1), cur.2 + u * (cur.2 - p.2))
            }
            _ => (cur.1, cur.2),
        };
        let r = correct(v, lat.clamp(-LAT_LIMIT_RAD, LAT_LIMIT_RAD), tof);
        steps += 1;
        if r.status == Status::Converged {
            prev = Some(cur);
            cur = (v, r.lat_rad, r.tof_s);
            last = r;
            step = (step * 1.5).min(max_step_kms);
        } else {
            step *= 0.5;
            if step < MIN_VINF_STEP_KMS {
                return Walk { report: r, vinf_kms: v, last_solution_vinf_kms: cur.0, steps };
            }
        }
    }
    Walk { report: last, vinf_kms: cur.0, last_solution_vinf_kms: cur.0, steps }
}

/// One guess to correct: the departure (its v-infinity, theta0, subscript and latitude), the
/// TOF guess, and the v-infinity to continue it to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guess {
    /// Departure at the guess's v-infinity and latitude.
    pub dep: Departure,
    /// TOF guess, s.
    pub tof_s: f64,
    /// v-infinity to continue to, km/s (the departure's for none).
    pub vinf_to_kms: f64,
}

/// The outcome of one guess: a row (described when converged; otherwise the departure and the
/// corrector's last iterate, NaN elsewhere, with the failed status) and the continuation steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Corrected {
    /// The database row of the outcome.
    pub transfer: Transfer,
    /// Continuation steps taken.
    pub steps: u32,
}

/// Corrects `g` at its v-infinity, then continues it to `g.vinf_to_kms` (see the module docs);
/// transfers below `impact_radius_km` at perigee are `earth_impact`.
pub fn correct_guess(g: &Guess, cfg: &CorrectorConfig, max_step_kms: f64, impact_radius_km: f64) -> Corrected {
    let first = correct(&g.dep, g.tof_s, cfg);
    if first.status != Status::Converged || g.vinf_to_kms == g.dep.vinf_kms {
        return Corrected { transfer: row(g.dep.with_lat(first.lat_rad), first, cfg, impact_radius_km), steps: 0 };
    }
    let w = walk(first, g.dep.vinf_kms, g.vinf_to_kms, max_step_kms, |v, lat, tof| {
        match Departure::new(v, g.dep.theta0_rad, g.dep.subscript, lat) {
            Ok(d) => correct(&d, tof, cfg),
            Err(_) => Report { status: Status::OutOfRange, lat_rad: lat, tof_s: tof, miss_km: f64::NAN, iterations: 0 },
        }
    });
    let dep = Departure { vinf_kms: w.vinf_kms, lat_rad: w.report.lat_rad, ..g.dep };
    Corrected { transfer: row(dep, w.report, cfg, impact_radius_km), steps: w.steps }
}

/// Every guess by [`correct_guess`], in parallel on the current pool, in order.
pub fn correct_all(guesses: &[Guess], cfg: &CorrectorConfig, max_step_kms: f64, impact_radius_km: f64) -> Vec<Corrected> {
    guesses.par_iter().map(|g| correct_guess(g, cfg, max_step_kms, impact_radius_km)).collect()
}

/// The row of a correction at `dep`: described when converged (a converged solution that
/// cannot be re-propagated with events is reported `integration_failed`), else the departure
/// and the last iterate with NaN elsewhere.
fn row(dep: Departure, report: Report, cfg: &CorrectorConfig, impact_radius_km: f64) -> Transfer {
    let described = if report.status == Status::Converged { describe(&dep, &report, &cfg.tol, impact_radius_km) } else { None };
    if let Some(mut t) = described {
        t.iterations = report.iterations;
        return t;
    }
    let status = if report.status == Status::Converged { Status::IntegrationFailed } else { report.status };
    Transfer::unsolved(&dep, &Report { status, ..report })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn converged(lat_rad: f64, tof_s: f64) -> Report {
        Report { status: Status::Converged, lat_rad, tof_s, miss_km: 0.0, iterations: 1 }
    }

    /// A model branch that folds in v-infinity: solutions `lat^2 = 1 - v` (two halves meeting at
    /// the fold v = 1, none beyond), TOF = 10 + lat. Newton on `lat^2 - (1 - v)` from the
    /// prediction; beyond the fold it cannot converge.
    fn fold_corrector(v: f64, lat: f64, _tof: f64) -> Report {
        let mut x = lat;
        for it in 1..=25 {
            let f = x * x - (1.0 - v);
            if f.abs() < 1e-14 {
                return converged(x, 10.0 + x);
            }
            if x == 0.0 {
                return Report { status: Status::Singular, lat_rad: x, tof_s: 10.0 + x, miss_km: f.abs(), iterations: it };
            }
            x -= f / (2.0 * x);
        }
        Report { status: Status::MaxIterations, lat_rad: x, tof_s: 10.0 + x, miss_km: f64::NAN, iterations: 25 }
    }

    #[test]
    fn a_smooth_branch_is_followed_to_the_target() {
        // lat = 0.5 v, TOF = 10 + v: a secant predictor is exact after the first step.
        let mut calls = 0;
        let w = walk(converged(0.5, 11.0), 1.0, 1.1, 0.02, |v, lat, tof| {
            calls += 1;
            let (want_lat, want_tof) = (0.5 * v, 10.0 + v);
            if calls > 1 {
                assert!((lat - want_lat).abs() < 1e-12 && (tof - want_tof).abs() < 1e-12, "secant prediction");
            }
            converged(want_lat, want_tof)
        });
        assert_eq!(w.report.status, Status::Converged);
        assert_eq!(w.vinf_kms, 1.1);
        assert!((w.report.lat_rad - 0.55).abs() < 1e-12);
        // Steps of 0.02 (the cap): five, or six when rounding leaves a sliver for the last.
        assert!((5..=6).contains(&w.steps), "{}", w.steps);
    }

    #[test]
    fn a_walk_stops_at_a_fold_in_vinf_without_jumping() {
        // From the upper half (lat > 0) at v = 0.5 towards 1.5, across the fold at v = 1.
        let start = fold_corrector(0.5, 0.7, 0.0);
        assert_eq!(start.status, Status::Converged);
        let mut solutions = Vec::new();
        let w = walk(start, 0.5, 1.5, 0.02, |v, lat, tof| {
            let r = fold_corrector(v, lat, tof);
            if r.status == Status::Converged {
                solutions.push((v, r.lat_rad));
            }
            r
        });
        assert_ne!(w.report.status, Status::Converged, "there is no solution at 1.5");
        assert!(matches!(w.report.status, Status::MaxIterations | Status::Singular), "{:?}", w.report.status);
        // It stopped at the fold: its last solution within the last step sizes of v = 1 ...
        // (the model's Newton accepts |f| < 1e-14, so "at the fold" is to within that).
        let (last, failed) = (w.last_solution_vinf_kms, w.vinf_kms);
        assert!(last <= 1.0 + 1e-12 && last > 1.0 - 1e-3, "{last}");
        assert!(failed > last && failed < 1.0 + 1e-3, "{failed}");
        // ... and every solution on the way is on its own half of the branch (no jump to lat < 0).
        assert!(solutions.iter().all(|&(v, lat)| lat > 0.0 && (lat * lat - (1.0 - v)).abs() < 1e-12), "{solutions:?}");
    }

    #[test]
    fn a_predicted_latitude_beyond_the_pole_is_clamped() {
        // A branch heading for the pole: the secant overshoots 90 deg and is clamped.
        let mut seen = Vec::new();
        let _ = walk(converged(1.5, 1.0), 1.0, 1.2, 0.02, |v, lat, tof| {
            seen.push(lat);
            converged((1.5 + 2.0 * (v - 1.0)).min(LAT_LIMIT_RAD), tof)
        });
        assert!(seen.iter().all(|l| l.abs() <= LAT_LIMIT_RAD));
        assert!(seen.iter().any(|&l| l == LAT_LIMIT_RAD));
    }
}
