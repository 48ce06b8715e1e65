//! Exact transfers from a table's branches (`moonhop_chains::exact`), on a real branch.
//!
//! The table is one branch of transfer (a) (v-infinity 1.2 km/s, `o`, theta0 60 deg) followed
//! in theta0 from 58 to 62 deg by natural-parameter continuation (each member corrected from
//! the previous one). Solutions are checked against an independent propagation
//! (`moonhop_core::propagate::final_eci` at a tighter tolerance than the corrector's): their
//! departure must land on the Moon.

use moonhop_chains::ChainError;
use moonhop_chains::exact::{Request, Settings};
use moonhop_chains::segments::{Arc, BranchIndex, BranchRows};
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::propagate::final_eci;
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::corrector::correct;
use moonhop_families::transfer::describe;
use moonhop_families::{CorrectorConfig, FamilyPattern, Status};

/// Distance from the Moon of a re-propagated solution: the corrector's target (a tenth of the
/// table's 1e-3 km) plus the two tolerances' disagreement, km.
const MISS_KM: f64 = 1e-3;
/// The table's v-infinity, km/s.
const LEVEL_KMS: f64 = 1.2;
/// Members of the branch: theta0 from 58 to 62 deg by 0.5 deg.
const THETA_DEG: [f64; 9] = [58.0, 58.5, 59.0, 59.5, 60.0, 60.5, 61.0, 61.5, 62.0];

fn settings() -> Settings {
    Settings::for_table(Tolerances::with_rtol(1e-12), Some(1e-3)).unwrap()
}

/// The branch (id 1), one row per angle of [`THETA_DEG`], every one converged and named.
fn branch() -> BranchRows {
    let cfg = CorrectorConfig { miss_tol_km: 1e-6, ..CorrectorConfig::default() };
    let start = (-18.971629169184f64.to_radians(), 81.058874902232 * SECONDS_PER_DAY);
    let mut members = Vec::new();
    // From 60 deg (transfer (a)) up to 62, then from 60 down to 58, each member corrected
    // from its neighbour nearer 60.
    for way in [&THETA_DEG[4..], &[60.0, 59.5, 59.0, 58.5, 58.0][..]] {
        let (mut lat, mut tof) = start;
        for &th in way {
            let dep = Departure::new(LEVEL_KMS, th.to_radians(), Subscript::Outward, lat).unwrap();
            let r = correct(&dep, tof, &cfg);
            assert_eq!(r.status, Status::Converged, "member at {th} deg");
            (lat, tof) = (r.lat_rad, r.tof_s);
            members.push((th, describe(&dep, &r, &cfg.tol, 0.0).unwrap()));
        }
    }
    members.sort_by(|a, b| a.0.total_cmp(&b.0));
    members.dedup_by(|a, b| a.0 == b.0);
    assert_eq!(members.len(), THETA_DEG.len());
    let mut rows = BranchRows::default();
    for (seq, (th, t)) in members.iter().enumerate() {
        assert_eq!(t.name, members[0].1.name, "one family along the branch");
        rows.name.push(t.name.clone());
        rows.branch_id.push(1);
        rows.branch_seq.push(seq as u32);
        rows.vinf_kms.push(LEVEL_KMS);
        rows.theta0_deg.push(*th);
        rows.departure.push(Subscript::Outward);
        rows.lat0_deg.push(t.lat0_deg);
        rows.tof_days.push(t.tof_days);
        rows.vinf_f_kms.push(t.vinf_f_kms);
        rows.arrival.push(t.arrival);
        rows.lat_f_deg.push(t.lat_f_deg);
        rows.status.push(Status::Converged);
    }
    rows
}

/// `rows` and a copy of them as branch `id`.
fn with_copy(rows: &BranchRows, id: u64) -> BranchRows {
    let mut t = rows.clone();
    t.name.extend(rows.name.iter().cloned());
    t.branch_id.extend(rows.branch_id.iter().map(|_| id));
    t.branch_seq.extend(&rows.branch_seq);
    t.vinf_kms.extend(&rows.vinf_kms);
    t.theta0_deg.extend(&rows.theta0_deg);
    t.departure.extend(&rows.departure);
    t.lat0_deg.extend(&rows.lat0_deg);
    t.tof_days.extend(&rows.tof_days);
    t.vinf_f_kms.extend(&rows.vinf_f_kms);
    t.arrival.extend(&rows.arrival);
    t.lat_f_deg.extend(&rows.lat_f_deg);
    t.status.extend(&rows.status);
    t
}

/// The family of `rows` (their first name), their index and the family's pattern.
fn indexed(rows: BranchRows) -> (String, BranchIndex, FamilyPattern) {
    let name = rows.name[0].clone();
    let fam = FamilyPattern::new(&name).unwrap();
    (name, BranchIndex::new(rows).unwrap(), fam)
}

/// The miss of a solution's departure propagated for its TOF at rtol 1e-13, km.
fn miss_km(t: &moonhop_families::Transfer) -> f64 {
    let dep = Departure::new(t.vinf_kms, t.theta0_deg.to_radians(), t.departure, t.lat0_deg.to_radians()).unwrap();
    final_eci(&dep, t.tof_days * SECONDS_PER_DAY, false, &Tolerances::with_rtol(1e-13)).unwrap().miss_km
}

#[test]
fn a_solution_between_nodes_and_off_the_level_meets_the_moon() {
    // Off the level by 0.001 km/s only: this branch is sensitive in v-infinity (by 1.22 km/s
    // the continuation ends on another family).
    let (name, idx, fam) = indexed(branch());
    for (vinf, theta) in [(LEVEL_KMS, 60.25), (LEVEL_KMS, 420.25), (1.201, 59.75)] {
        let req = Request { families: &fam, vinf_kms: vinf, theta0_deg: theta, departure: None };
        assert_eq!(idx.candidates(&req).unwrap().len(), 1);
        let sols = idx.solutions(&req, &settings()).unwrap();
        assert_eq!(sols.len(), 1, "{vinf} km/s, {theta} deg");
        let t = &sols[0].transfer;
        assert_eq!((t.status, t.name.as_str(), t.branch_id, t.departure), (Status::Converged, name.as_str(), 1, Subscript::Outward));
        assert_eq!(t.vinf_kms, vinf);
        assert_eq!(t.theta0_deg, theta.rem_euclid(360.0), "theta0 as asked, not its round trip");
        assert_eq!(sols[0].vinf_steps > 0, vinf != LEVEL_KMS);
        let miss = miss_km(t);
        assert!(miss < MISS_KM, "{vinf} km/s, {theta} deg: misses the Moon by {miss:.3e} km");
        // The one transfer is that solution, whatever the TOF asked for.
        for tof in [None, Some(1.0), Some(f64::NAN)] {
            assert_eq!(idx.transfer(&req, &name, tof, &settings()).unwrap(), sols[0]);
        }
    }
}

/// Two segments (two copies of the branch) give two candidates that converge to one solution:
/// it is returned once, with the first candidate's branch id.
#[test]
fn two_segments_converging_to_one_solution_give_it_once() {
    let (_, idx, fam) = indexed(with_copy(&branch(), 2));
    let req = Request { families: &fam, vinf_kms: LEVEL_KMS, theta0_deg: 61.2, departure: Some(Subscript::Outward) };
    let cands = idx.candidates(&req).unwrap();
    assert_eq!(cands.iter().map(|c| idx.rows.branch_id[c.row]).collect::<Vec<_>>(), [1, 2]);
    let sols = idx.solutions(&req, &settings()).unwrap();
    assert_eq!(sols.len(), 1, "{sols:?}");
    assert_eq!(sols[0].transfer.branch_id, 1);
    assert!(miss_km(&sols[0].transfer) < MISS_KM);
    // The inward departure has no branch.
    assert!(idx.solutions(&Request { departure: Some(Subscript::Inward), ..req }, &settings()).unwrap().is_empty());
}

/// Only converged solutions whose corrected name matches the pattern are kept.
#[test]
fn solutions_are_converged_and_of_the_families_asked_for() {
    let mut rows = branch();
    let name = rows.name[0].clone();
    // The table calls the branch "Xoo": its candidates are found by that name, but the
    // corrected transfers are named by their trajectory and no longer match.
    let mut renamed = rows.clone();
    renamed.name.iter_mut().for_each(|n| *n = "Xoo".into());
    let idx = BranchIndex::new(renamed).unwrap();
    let xoo = FamilyPattern::new("Xoo").unwrap();
    let req = Request { families: &xoo, vinf_kms: LEVEL_KMS, theta0_deg: 60.25, departure: None };
    assert_eq!(idx.candidates(&req).unwrap().len(), 1);
    assert!(idx.solutions(&req, &settings()).unwrap().is_empty());
    // A pattern matching both names keeps it.
    let either = FamilyPattern::any_of(&["Xoo", name.as_str()]).unwrap();
    assert_eq!(idx.solutions(&Request { families: &either, ..req }, &settings()).unwrap().len(), 1);
    // Guesses 10 deg off the branch, with one Newton iteration allowed: none converges.
    rows.lat0_deg.iter_mut().for_each(|l| *l += 10.0);
    let idx = BranchIndex::new(rows).unwrap();
    let fam = FamilyPattern::new(&name).unwrap();
    let mut one = settings();
    one.corrector.max_iterations = 1;
    assert!(idx.solutions(&Request { families: &fam, ..req }, &one).unwrap().is_empty());
}

/// Outside the branch's theta0 range, or for a family it does not hold, the transfer is a
/// `NoSolution` naming the level and the arcs covered.
#[test]
fn no_solution_says_where_the_family_has_some() {
    let (name, idx, fam) = indexed(branch());
    let req = Request { families: &fam, vinf_kms: 1.25, theta0_deg: 200.0, departure: None };
    let e = idx.transfer(&req, &name, None, &settings()).unwrap_err();
    match &e {
        ChainError::NoSolution { level_kms, covered, .. } => {
            assert_eq!(*level_kms, Some(LEVEL_KMS));
            assert_eq!(covered.as_slice(), [Arc { start_deg: 58.0, len_deg: 4.0 }]);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        e.to_string(),
        format!("family '{name}' has no solution at vinf_kms = 1.25, theta0_deg = 200.0 (at 1.2 km/s it covers theta0 in: [58.0, 62.0])")
    );
    let cii = FamilyPattern::new("Cii").unwrap();
    let e = idx.transfer(&Request { families: &cii, theta0_deg: 60.0, ..req }, "Cii", None, &settings()).unwrap_err();
    assert!(e.to_string().ends_with("(at 1.2 km/s it covers theta0 in: nothing)"), "{e}");
    // The inward departure alone covers nothing.
    let e = idx.transfer(&Request { departure: Some(Subscript::Inward), theta0_deg: 60.0, ..req }, &name, None, &settings());
    assert!(e.unwrap_err().to_string().ends_with("nothing)"));
    // An empty table has no level.
    let empty = BranchIndex::new(BranchRows::default()).unwrap();
    let e = empty.transfer(&req, &name, None, &settings()).unwrap_err();
    assert!(matches!(e, ChainError::NoSolution { level_kms: None, .. }), "{e:?}");
}

