//! Re-propagation of every row at a tighter tolerance than the build's.
//!
//! For each row: departure state from (vinf, theta0, departure, lat0), propagated to
//! `tof_days` at [`validate_rtol`] (1e-13, or a tenth of the build's rtol if that is tighter,
//! so that the check is always at least ten times tighter than the build); miss = distance to the Moon at that time; Jacobi drift =
//! `C(final) - C(initial)`. Quantiles are nearest-rank (`q(p)` = the `ceil(p n)`-th smallest).
//! A converged, non-mirrored row whose miss exceeds the database's `miss_tol_km` fails.

use crate::error::Result;
use crate::io::Database;
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::globe::miss_se_rot_km;
use moonhop_core::jacobi::jacobi;
use moonhop_core::propagate::final_state;
use moonhop_core::{Departure, Tolerances};
use moonhop_families::{Status, Transfer};
use rayon::prelude::*;
use serde::Serialize;

/// Relative tolerance of the re-propagation of a database built at rtol 1e-12 or looser.
pub const VALIDATE_RTOL: f64 = 1e-13;

/// Relative tolerance of the re-propagation of a database built at `build_rtol`:
/// `min(VALIDATE_RTOL, build_rtol / 10)`.
pub fn validate_rtol(build_rtol: f64) -> f64 {
    VALIDATE_RTOL.min(build_rtol / 10.0)
}

/// Median, 99th percentile and maximum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantiles {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub q99: f64,
    /// Maximum.
    pub max: f64,
}

/// Nearest-rank quantiles of `v` (NaN-free); `None` when empty.
pub fn quantiles(v: &[f64]) -> Option<Quantiles> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    Some(Quantiles { median: q(0.5), q99: q(0.99), max: s[s.len() - 1] })
}

/// The row that missed most.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstRow {
    /// Family name.
    pub name: String,
    /// Branch id.
    pub branch_id: u64,
    /// v-infinity, km/s.
    pub vinf_kms: f64,
    /// theta0, deg.
    pub theta0_deg: f64,
    /// TOF, days.
    pub tof_days: f64,
    /// Re-propagated miss, km.
    pub miss_km: f64,
}

/// Outcome of a validation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidateReport {
    /// File.
    pub path: String,
    /// Rows in the file.
    pub rows: usize,
    /// Rows re-propagated successfully.
    pub checked: usize,
    /// Rows whose re-propagation failed.
    pub propagation_failures: usize,
    /// Converged, non-mirrored rows (the ones held to the tolerance).
    pub converged: usize,
    /// Relative tolerance used.
    pub rtol: f64,
    /// The database's convergence tolerance, km.
    pub miss_tol_km: f64,
    /// Miss distance of converged rows, km.
    pub miss_km: Option<Quantiles>,
    /// |re-propagated miss - stored miss| of converged rows, km: a lower bound of the build's
    /// integration error at arrival.
    pub miss_change_km: Option<Quantiles>,
    /// |Jacobi drift| over every checked row, km^2/s^2.
    pub jacobi_drift_km2_s2: Option<Quantiles>,
    /// Converged rows missing by more than `miss_tol_km`.
    pub over_tolerance: usize,
    /// The converged row with the largest miss.
    pub worst: Option<WorstRow>,
    /// True when no converged row is over tolerance and none failed to propagate.
    pub passed: bool,
}

/// Re-propagates one row: (miss km, Jacobi drift km^2/s^2).
pub fn check_row(t: &Transfer, tol: &Tolerances) -> Result<(f64, f64)> {
    let th = t.theta0_deg.to_radians();
    let dep = Departure::new(t.vinf_kms, th, t.departure, t.lat0_deg.to_radians())?;
    let y0 = dep.state_se_rot();
    let tof_s = t.tof_days * SECONDS_PER_DAY;
    let (y, _) = final_state(&y0, tof_s, tol)?;
    Ok((miss_se_rot_km(th, tof_s, &y), jacobi(&y) - jacobi(&y0)))
}

/// Validates every row, in parallel on `threads` workers (0: one per core).
pub fn validate(db: &Database, threads: usize) -> Result<ValidateReport> {
    let rtol = validate_rtol(db.meta.config.rtol);
    let tol = Tolerances::with_rtol(rtol);
    let pool = crate::build::pool(threads)?;
    let results: Vec<Option<(f64, f64)>> = pool.install(|| db.rows.par_iter().map(|t| check_row(t, &tol).ok()).collect());
    let miss_tol = db.meta.config.miss_tol_km;
    let held = |t: &Transfer| t.status == Status::Converged && !t.mirrored;
    let mut miss = Vec::new();
    let mut change = Vec::new();
    let mut drift = Vec::new();
    let mut worst: Option<WorstRow> = None;
    let mut over = 0;
    let mut failures = 0;
    for (t, r) in db.rows.iter().zip(&results) {
        let Some((m, d)) = *r else {
            failures += 1;
            continue;
        };
        drift.push(d.abs());
        if held(t) {
            miss.push(m);
            change.push((m - t.miss_km).abs());
            // NaN counts as over tolerance.
            if m.is_nan() || m > miss_tol {
                over += 1;
            }
            if worst.as_ref().is_none_or(|w| m > w.miss_km) {
                worst = Some(WorstRow {
                    name: t.name.clone(),
                    branch_id: t.branch_id,
                    vinf_kms: t.vinf_kms,
                    theta0_deg: t.theta0_deg,
                    tof_days: t.tof_days,
                    miss_km: m,
                });
            }
        }
    }
    Ok(ValidateReport {
        path: db.path.display().to_string(),
        rows: db.rows.len(),
        checked: db.rows.len() - failures,
        propagation_failures: failures,
        converged: db.rows.iter().filter(|t| held(t)).count(),
        rtol,
        miss_tol_km: miss_tol,
        miss_km: quantiles(&miss),
        miss_change_km: quantiles(&change),
        jacobi_drift_km2_s2: quantiles(&drift),
        over_tolerance: over,
        worst,
        passed: over == 0 && failures == 0,
    })
}

impl ValidateReport {
    /// The human-readable report.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let q = |x: &Option<Quantiles>| match x {
            Some(q) => format!("median {:.3e}  q99 {:.3e}  max {:.3e}", q.median, q.q99, q.max),
            None => "no rows".into(),
        };
        let _ = writeln!(s, "{}: {} rows re-propagated at rtol {:e} ({} failed to propagate)", self.path, self.checked, self.rtol, self.propagation_failures);
        let _ = writeln!(s, "miss of {} converged rows, km: {}", self.converged, q(&self.miss_km));
        let _ = writeln!(s, "|miss - stored miss|, km: {}", q(&self.miss_change_km));
        let _ = writeln!(s, "|Jacobi drift|, km^2/s^2: {}", q(&self.jacobi_drift_km2_s2));
        if let Some(w) = &self.worst {
            let _ = writeln!(
                s,
                "worst: {} (branch {}) vinf {} km/s theta0 {:.4} deg tof {:.4} d: {:.3e} km",
                w.name, w.branch_id, w.vinf_kms, w.theta0_deg, w.tof_days, w.miss_km
            );
        }
        let _ = writeln!(
            s,
            "{}: {} converged rows over miss_tol_km = {:e}",
            if self.passed { "passed" } else { "FAILED" },
            self.over_tolerance,
            self.miss_tol_km
        );
        s
    }
}
