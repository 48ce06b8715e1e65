//! Exact transfers at any (v-infinity, theta0) from the branches of a table: the one home of
//! what `Database.candidates`, `Database.solutions` and `Database.transfer` decide.
//!
//! 1. Candidates ([`BranchIndex::candidates`]): on the table level nearest the v-infinity
//!    asked for (the lower of two equally near), every branch segment of the families wanted
//!    that contains theta0, interpolated there ([`Segments::at`](crate::segments::Segments::at));
//!    both departures unless one is given; ordered by TOF, then branch id.
//! 2. Solutions ([`BranchIndex::solutions`]): each candidate re-corrected at the level and
//!    continued in v-infinity to the speed asked for (`moonhop_families::vinf`); kept when it
//!    converged and its (corrected) family name still matches the pattern; of several that
//!    converged to one solution (two segments, a fold's two sides meeting) the first is kept:
//!    same departure, latitude equal when rounded to 1e-5 deg, TOF to 1e-4 d
//!    ([`SAME_LAT_PER_DEG`], [`SAME_TOF_PER_DAY`]; ties of the rounding to even). Each keeps the branch id of its
//!    candidate and reports theta0 as asked (in [0, 360)), not its round trip through radians.
//! 3. One transfer ([`BranchIndex::transfer`]): the solution with TOF nearest the one asked
//!    for, else the shortest (the first of equals); none is [`ChainError::NoSolution`], which
//!    lists the theta0 arcs the family's segments cover at the level
//!    ([`BranchIndex::coverage`]).
//!
//! The corrector runs at the table's integration tolerances and a tenth of its miss tolerance
//! ([`Settings::for_table`]).

pub use crate::error::MAX_LISTED_ARCS;
use crate::error::{ChainError, Result, finite, positive};
use crate::segments::BranchIndex;
use moonhop_core::constants::{R_EARTH, SECONDS_PER_DAY};
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::vinf::{Guess, correct_all};
use moonhop_families::{CorrectorConfig, FamilyPattern, Status, Transfer};

/// Keys per degree of latitude of the duplicate rule of [`BranchIndex::solutions`] (a
/// resolution of 1e-5 deg).
pub const SAME_LAT_PER_DEG: f64 = 1e5;
/// Keys per day of TOF of the duplicate rule (a resolution of 1e-4 d).
pub const SAME_TOF_PER_DAY: f64 = 1e4;
/// The corrector's miss tolerance as a fraction of the table's.
pub const MISS_TOL_FRACTION: f64 = 0.1;

/// What to solve for: the families (a pattern), v-infinity (km/s), theta0 (deg, any turn) and
/// the departure subscript (both without one).
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    pub families: &'a FamilyPattern,
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub departure: Option<Subscript>,
}

/// How candidates are corrected.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The corrector (miss tolerance, iterations, integration tolerances).
    pub corrector: CorrectorConfig,
    /// Largest step of the continuation in v-infinity, km/s.
    pub max_step_kms: f64,
    /// Perigee radius below which a solution is an `earth_impact`, km.
    pub impact_radius_km: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self { corrector: CorrectorConfig::default(), max_step_kms: 0.02, impact_radius_km: R_EARTH + 100.0 }
    }
}

impl Settings {
    /// The settings for a table built with tolerances `tol` and miss tolerance
    /// `table_miss_tol_km` (km; the corrector's default when the table does not say): a tenth
    /// of that miss, the rest as [`Settings::default`].
    pub fn for_table(tol: Tolerances, table_miss_tol_km: Option<f64>) -> Result<Self> {
        let d = Self::default();
        let miss = positive("miss_tol_km", table_miss_tol_km.unwrap_or(d.corrector.miss_tol_km))?;
        Ok(Self { corrector: CorrectorConfig { miss_tol_km: MISS_TOL_FRACTION * miss, tol, ..d.corrector }, ..d })
    }
}

/// An interpolated guess at one theta0 (not corrected).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The segment's start row in the table (name, branch id and arrival come from it).
    pub row: usize,
    pub departure: Subscript,
    /// The table level, km/s.
    pub level_kms: f64,
    /// The theta0 asked for, deg in [0, 360).
    pub theta0_deg: f64,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
    pub lat_f_deg: f64,
}

/// A corrected solution: the database row (its branch id the candidate's) and the steps of
/// the continuation in v-infinity.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub transfer: Transfer,
    pub vinf_steps: u32,
}

/// The duplicate key of a solution: departure, latitude and TOF rounded to their resolutions.
fn same_key(t: &Transfer) -> (Subscript, i64, i64) {
    let key = |x: f64, per: f64| (x * per).round_ties_even() as i64;
    (t.departure, key(t.lat0_deg, SAME_LAT_PER_DEG), key(t.tof_days, SAME_TOF_PER_DAY))
}

impl BranchIndex {
    /// The interpolated guesses of `req` (step 1 of the module docs); none for a table
    /// without rows.
    pub fn candidates(&self, req: &Request<'_>) -> Result<Vec<Candidate>> {
        positive("vinf_kms", req.vinf_kms)?;
        finite("theta0_deg", req.theta0_deg)?;
        let Some(level) = self.nearest_level(req.vinf_kms) else { return Ok(Vec::new()) };
        let allowed = self.name_mask(&req.families.select(self.names.iter().map(String::as_str)));
        let deps = match req.departure {
            Some(d) => vec![d],
            None => Subscript::BOTH.to_vec(),
        };
        let theta0_deg = req.theta0_deg.rem_euclid(360.0);
        let mut out: Vec<Candidate> = Vec::new();
        for dep in deps {
            out.extend(self.at(level, dep, req.theta0_deg, Some(&allowed)).into_iter().map(|h| Candidate {
                row: h.row,
                departure: dep,
                level_kms: self.levels_kms[level],
                theta0_deg,
                lat0_deg: h.lat0_deg,
                tof_days: h.tof_days,
                vinf_f_kms: h.vinf_f_kms,
                lat_f_deg: h.lat_f_deg,
            }));
        }
        // Stable: equal keys keep the departure and window order.
        out.sort_by(|a, b| {
            a.tof_days.total_cmp(&b.tof_days).then(self.rows.branch_id[a.row].cmp(&self.rows.branch_id[b.row]))
        });
        Ok(out)
    }

    /// The solutions of `req` (step 2 of the module docs), corrected in parallel on the
    /// current rayon pool; the result does not depend on its size.
    pub fn solutions(&self, req: &Request<'_>, settings: &Settings) -> Result<Vec<Solution>> {
        let cands = self.candidates(req)?;
        let guesses = cands
            .iter()
            .map(|c| {
                let dep = Departure::new(c.level_kms, c.theta0_deg.to_radians(), c.departure, c.lat0_deg.to_radians())?;
                Ok(Guess { dep, tof_s: c.tof_days * SECONDS_PER_DAY, vinf_to_kms: req.vinf_kms })
            })
            .collect::<Result<Vec<Guess>>>()?;
        let corrected = correct_all(&guesses, &settings.corrector, settings.max_step_kms, settings.impact_radius_km);
        let mut seen: Vec<(Subscript, i64, i64)> = Vec::new();
        let mut out = Vec::new();
        for (c, s) in cands.iter().zip(corrected) {
            let mut t = s.transfer;
            if t.status != Status::Converged || !req.families.is_match(&t.name) {
                continue;
            }
            let key = same_key(&t);
            if seen.contains(&key) {
                continue;
            }
            seen.push(key);
            t.branch_id = self.rows.branch_id[c.row];
            t.theta0_deg = c.theta0_deg;
            out.push(Solution { transfer: t, vinf_steps: s.steps });
        }
        Ok(out)
    }

    /// The one solution of `req` (step 3 of the module docs): TOF nearest `tof_days` (days)
    /// when given, else the shortest. `family` names the families in the error.
    pub fn transfer(&self, req: &Request<'_>, family: &str, tof_days: Option<f64>, settings: &Settings) -> Result<Solution> {
        let sols = self.solutions(req, settings)?;
        let dist = |s: &Solution| match tof_days {
            Some(t) => (s.transfer.tof_days - t).abs(),
            None => s.transfer.tof_days,
        };
        // The first of equals (`min_by` keeps the first).
        let best = sols.into_iter().min_by(|a, b| dist(a).total_cmp(&dist(b)));
        best.ok_or_else(|| {
            let level = self.nearest_level(req.vinf_kms);
            let allowed = self.name_mask(&req.families.select(self.names.iter().map(String::as_str)));
            ChainError::NoSolution {
                family: family.to_string(),
                vinf_kms: req.vinf_kms,
                theta0_deg: req.theta0_deg,
                level_kms: level.map(|l| self.levels_kms[l]),
                covered: level.map(|l| self.coverage(l, req.departure, Some(&allowed))).unwrap_or_default(),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::no_solution_message;
    use crate::segments::BranchRows;
    use crate::segments::tests::{push_member, table};

    /// Branches of one member pair each (1 deg wide) at `starts` deg: one arc each.
    fn arcs_table(starts: &[f64]) -> BranchRows {
        let mut t = table(0.0, 1.0, 0);
        for (k, &s) in starts.iter().enumerate() {
            let dep = if k % 2 == 0 { Subscript::Inward } else { Subscript::Outward };
            for j in 0..2 {
                push_member(&mut t, "Bii", 100 + k as u64, j, 0.9, s + j as f64, dep, 20.0);
            }
        }
        t
    }

    /// The explanation lists the arcs of both departures, merged and sorted, one decimal, at
    /// most eight, and only those of the families asked for.
    #[test]
    fn the_explanation_lists_the_covered_arcs() {
        let idx = BranchIndex::new(arcs_table(&[10.0, 30.0, 30.5, 359.5])).unwrap();
        let covered = idx.coverage(0, None, Some(&idx.name_mask(&["Bii"])));
        let msg = no_solution_message("Bii", 0.95, 200.0, Some(0.9), &covered);
        assert_eq!(
            msg,
            "family 'Bii' has no solution at vinf_kms = 0.95, theta0_deg = 200.0 \
             (at 0.9 km/s it covers theta0 in: [10.0, 11.0], [30.0, 31.5], [359.5, 0.5])"
        );
        // One departure alone: its own arcs (branches 0 and 2 of the table are inward).
        let inward = idx.coverage(0, Some(Subscript::Inward), Some(&idx.name_mask(&["Bii"])));
        assert_eq!(inward.len(), 2, "{inward:?}");
        // Ten arcs: eight listed, then " ...".
        let starts: Vec<f64> = (0..10).map(|k| 20.0 * k as f64 + 5.0).collect();
        let idx = BranchIndex::new(arcs_table(&starts)).unwrap();
        let covered = idx.coverage(0, None, None);
        assert_eq!(covered.len(), 10);
        let msg = no_solution_message("B*", 0.9, 1.0, Some(0.9), &covered);
        assert!(msg.ends_with("[145.0, 146.0] ...)"), "{msg}");
        assert_eq!(msg.matches('[').count(), 8, "{msg}");
        // Another family's pattern: nothing covered.
        let cii = idx.name_mask(&["Cii"]);
        assert_eq!(no_solution_message("Cii", 0.9, 1.0, Some(0.9), &idx.coverage(0, None, Some(&cii))),
                   "family 'Cii' has no solution at vinf_kms = 0.9, theta0_deg = 1.0 (at 0.9 km/s it covers theta0 in: nothing)");
    }

    /// Candidates come from the nearest level only (the lower of two equally near), both
    /// departures, the families of the pattern, sorted by TOF then branch id.
    #[test]
    fn candidates_take_the_nearest_level_and_sort_by_tof() {
        let mut t = table(10.0, 1.0, 5); // Bii, branch 7, TOF 10..14 at 10..14 deg; Cii lone
        // A second branch of Bii at 1.1 km/s, outward, TOF 30.
        for k in 0..3 {
            push_member(&mut t, "Bii", 8, k, 1.1, 10.0 + k as f64, Subscript::Outward, 30.0);
        }
        let idx = BranchIndex::new(t).unwrap();
        let p = FamilyPattern::new("B*").unwrap();
        let req = |v: f64| Request { families: &p, vinf_kms: v, theta0_deg: 371.5, departure: None };
        let c = idx.candidates(&req(0.95)).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!((c[0].level_kms, c[0].departure, c[0].theta0_deg), (0.9, Subscript::Inward, 11.5));
        assert!((c[0].tof_days - 11.5).abs() < 1e-12);
        // 1.0 is (to rounding) as near to 0.9 as to 1.1: the lower; NaN: the lowest.
        assert_eq!(idx.candidates(&req(1.0)).unwrap()[0].level_kms, 0.9);
        assert_eq!(idx.nearest_level(f64::NAN), Some(0));
        assert_eq!(idx.candidates(&req(1.05)).unwrap()[0].level_kms, 1.1);
        let none = FamilyPattern::new("Cii").unwrap();
        assert!(idx.candidates(&Request { families: &none, ..req(0.9) }).unwrap().is_empty());
        assert!(matches!(idx.candidates(&req(f64::NAN)), Err(ChainError::InvalidInput { name: "vinf_kms", .. })));
        assert!(matches!(
            idx.candidates(&Request { theta0_deg: f64::INFINITY, ..req(0.9) }),
            Err(ChainError::InvalidInput { name: "theta0_deg", .. })
        ));
    }

    #[test]
    fn the_duplicate_key_rounds_to_its_resolution() {
        let report = moonhop_families::Report { status: Status::Converged, lat_rad: 0.0, tof_s: 0.0, miss_km: 0.0, iterations: 0 };
        let mut t = Transfer::unsolved(&Departure::new(0.9, 0.0, Subscript::Inward, 0.0).unwrap(), &report);
        let key = |t: &mut Transfer, lat: f64, tof: f64| {
            t.lat0_deg = lat;
            t.tof_days = tof;
            same_key(t)
        };
        assert_eq!(key(&mut t, -1.2345678, 10.00004), (Subscript::Inward, -123_457, 100_000));
        assert_eq!(key(&mut t, -1.2345681, 9.99996), (Subscript::Inward, -123_457, 100_000));
        assert_ne!(key(&mut t, -1.2345641, 10.0).1, key(&mut t, -1.2345678, 10.0).1);
        assert_eq!(key(&mut t, -0.0, 10.0), key(&mut t, 0.0, 10.0));
    }
}
