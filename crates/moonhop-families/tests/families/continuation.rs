//! Continuation in theta0: every member is an independent, re-propagated solution.

use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::globe::moon_se_rot;
use moonhop_core::propagate::final_state;
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::Transfer;
use moonhop_families::continuation::{BranchEnd, ContinuationConfig, LevelConfig, branch_contains, build_level, holes, trace, trace_in, trace_seeds_in};
use moonhop_families::rounds::{Engine, Rounds};
use moonhop_families::scan::{ScanConfig, solve};

/// Re-propagated from its departure without the corrector, `m` meets the Moon within 1e-3 km.
fn assert_meets_the_moon(m: &Transfer) {
    let d = Departure::new(m.vinf_kms, m.theta0_deg.to_radians(), m.departure, m.lat0_deg.to_radians()).unwrap();
    let tof = m.tof_days * SECONDS_PER_DAY;
    let (s, _) = final_state(&d.state_se_rot(), tof, &Tolerances::default()).unwrap();
    let moon = moon_se_rot(d.theta0_rad, tof);
    let miss = (s[0] - moon[0]).hypot(s[1] - moon[1]);
    assert!(miss < 1e-3, "member at theta0 {} misses by {miss} km", m.theta0_deg);
}

#[test]
fn branch_through_transfer_a_is_made_of_true_transfers() {
    let scan = ScanConfig { max_tof_days: 120.0, ..ScanConfig::default() };
    let dep = Departure::new(1.2, 60f64.to_radians(), Subscript::Outward, 0.0).unwrap();
    let sols = solve(&dep, &scan).unwrap();
    let start = sols.iter().find(|s| (s.tof_days - 81.0588749).abs() < 1e-4).expect("transfer (a)");
    let t = std::time::Instant::now();
    let b = trace(start, 7, &scan, &ContinuationConfig::default());
    let el = t.elapsed();
    let th: Vec<f64> = b.members.iter().map(|m| m.theta0_deg).collect();
    let names: std::collections::BTreeSet<&str> = b.members.iter().map(|m| m.name.as_str()).collect();
    eprintln!("{} members in {el:?} ({:?}/point), ends {:?}, names {names:?}", b.members.len(), el / b.members.len() as u32, b.ends);
    eprintln!("theta0 from {:?} to {:?}", th.first(), th.last());
    assert!(b.members.len() > 20);
    // Re-propagate every 10th member without the corrector: it must meet the Moon.
    for m in b.members.iter().step_by(10) {
        assert_meets_the_moon(m);
        assert_eq!(m.branch_id, 7);
    }
    // Consecutive members are close in theta0 (the step bound).
    for w in b.members.windows(2) {
        let d = ((w[1].theta0_deg - w[0].theta0_deg + 180.0).rem_euclid(360.0) - 180.0).abs();
        assert!(d <= 1.0 + 1e-9, "theta0 gap {d}");
    }
    // The branch spans about 33..85 deg: every family has a hole over the rest of the circle,
    // and the holes come widest first.
    let h = holes(std::slice::from_ref(&b), 2.0);
    assert!(!h.is_empty());
    assert!(h.windows(2).all(|w| w[0].1 >= w[1].1));
    let (c, w) = h[0];
    assert!(w > 250.0 && !(30.0..=90.0).contains(&c), "widest hole {w} deg at {c}");
}

/// The AAio family at v-infinity 0.9 km/s (inward departure, TOF about 24 d) exists at every
/// theta0: its branch is a closed curve.
fn closed_branch_seed(theta0_deg: f64) -> (Transfer, ScanConfig) {
    let scan = ScanConfig { max_tof_days: 30.0, ..ScanConfig::default() };
    let dep = Departure::new(0.9, theta0_deg.to_radians(), Subscript::Inward, 0.0).unwrap();
    let sols = solve(&dep, &scan).unwrap();
    let seed = sols.into_iter().find(|s| s.name == "AAio").expect("an AAio transfer");
    (seed, scan)
}

/// Its two walks meet half way round and stop: the circle is walked once (one description per
/// member, give or take the last steps, and about one evaluation), every theta0 gap is within ds_max (also across the
/// meeting point and from the last member back to the first), every member's own miss is
/// within the corrector's tolerance and every 10th meets the Moon when re-propagated alone.
#[test]
fn a_closed_branch_is_walked_once() {
    let (seed, scan) = closed_branch_seed(0.0);
    let cfg = ContinuationConfig::default();
    let r = Rounds::new(Engine::Batched, scan.corrector.tol);
    let b = r.block_on(trace_in(&r, &seed, 3, &scan, &cfg));
    let n = b.members.len();
    let done = r.answered();
    eprintln!("{n} members, {done:?}");
    assert_eq!(b.ends, [BranchEnd::Closed; 2]);
    assert!((300..420).contains(&n), "{n} members for one circle at steps of at most 1 deg");
    assert!(done.descriptions as f64 <= 1.05 * n as f64 + 4.0, "{done:?} for {n} members");
    // From the polynomial predictor Newton's first step converges, and is taken without an
    // evaluation (374 evaluations for 363 members; 730 with the tangent predictor).
    assert!(done.evals as f64 <= 1.25 * n as f64, "{done:?} for {n} members");
    let gap = |a: &Transfer, b: &Transfer| ((b.theta0_deg - a.theta0_deg + 180.0).rem_euclid(360.0) - 180.0).abs();
    for w in b.members.windows(2) {
        assert!(gap(&w[0], &w[1]) <= cfg.ds_max + 1e-9, "theta0 gap {}", gap(&w[0], &w[1]));
    }
    assert!(gap(&b.members[n - 1], &b.members[0]) <= cfg.ds_max, "gap across the meeting point");
    let mut th: Vec<f64> = b.members.iter().map(|m| m.theta0_deg).collect();
    th.sort_by(f64::total_cmp);
    assert!(th.windows(2).all(|w| w[1] - w[0] <= cfg.ds_max + 1e-9) && th[0] + 360.0 - th[n - 1] <= cfg.ds_max);
    for (k, m) in b.members.iter().enumerate() {
        assert!(m.miss_km < scan.corrector.miss_tol_km, "member {k} misses by {} km", m.miss_km);
        assert_eq!((m.branch_id, m.branch_seq), (3, k as u32));
        if k % 10 == 0 {
            assert_meets_the_moon(m);
        }
    }
}

/// Two seeds of that branch 20 deg apart, traced together, give one branch; the second seed's
/// walks stop when the first's reaches it, so the circle is walked once plus at most the
/// stretch between the seeds, twice (the second seed's two walks). A seed on a kept branch is
/// not traced at all.
#[test]
fn seeds_on_one_branch_are_traced_once() {
    let (a, scan) = closed_branch_seed(0.0);
    let (b, _) = closed_branch_seed(20.0);
    let cfg = ContinuationConfig::default();
    let r = Rounds::new(Engine::Batched, scan.corrector.tol);
    let out = r.block_on(trace_seeds_in(&r, &[a.clone(), b.clone()], &[], &scan, &cfg));
    let done = r.answered();
    assert_eq!(out.len(), 1, "one branch");
    let n = out[0].members.len();
    eprintln!("{n} members, {done:?}");
    assert!(branch_contains(&out[0], &b));
    assert!(done.descriptions as f64 <= 1.05 * n as f64 + 2.0 * 25.0 + 8.0, "{done:?} for {n} members");
    let r = Rounds::new(Engine::Batched, scan.corrector.tol);
    assert!(r.block_on(trace_seeds_in(&r, &[b], &out, &scan, &cfg)).is_empty());
    assert_eq!(r.answered().evals, 0);
}

/// A branch that runs into the Earth ends with a converged member at most `IMPACT_EDGE_KM` above
/// the impact radius, so that the transfers clear of the Earth up to there lie between two
/// converged members. The case: the BBoi branch at v-infinity 1.8 km/s, departure o, which the
/// brute-force search (`data/reference/bruteforce-tof195/vinf1.8_theta20_o.csv`, scipy only)
/// finds at theta0 20 deg, lat0 -55.473769840544 deg, TOF 79.33449274283 d, 2.3 km above the
/// impact radius, where the branch reaches the Earth a few hundredths of a degree away.
#[test]
fn val_scipy_a_branch_that_reaches_the_earth_holds_the_transfers_up_to_the_impact() {
    use moonhop_core::constants::R_EARTH;
    use moonhop_families::continuation::IMPACT_EDGE_KM;
    use moonhop_families::corrector::Status;
    let scan = ScanConfig { max_tof_days: 120.0, ..ScanConfig::default() };
    let impact_km = R_EARTH + scan.impact_alt_km;
    let dep = Departure::new(1.8, 25f64.to_radians(), Subscript::Outward, 0.0).unwrap();
    let sols = solve(&dep, &scan).unwrap();
    let start = sols.iter().find(|s| s.name == "BBoi" && (s.tof_days - 79.2).abs() < 0.5).expect("the BBoi transfer near 79 d");
    let b = trace(start, 1, &scan, &ContinuationConfig::default());
    assert!(b.ends.contains(&BranchEnd::EarthImpact), "ends {:?}", b.ends);
    let k = b.members.iter().position(|m| m.status == Status::EarthImpact).expect("an impact member");
    // The impact member ends the walk; its neighbour inside the branch is the edge.
    let edge = if k == 0 { &b.members[1] } else { &b.members[k - 1] };
    assert_eq!(edge.status, Status::Converged);
    let above = edge.perigee_km - impact_km;
    assert!((0.0..=IMPACT_EDGE_KM).contains(&above), "edge perigee {above} km above the impact radius");
    assert_meets_the_moon(edge);
    // The brute-force transfer at theta0 20 deg lies between two converged members.
    let (lat_ref, tof_ref) = (-55.473769840544, 79.33449274283);
    let seg = b.members.windows(2).find(|w| {
        let (a, c) = (w[0].theta0_deg.min(w[1].theta0_deg), w[0].theta0_deg.max(w[1].theta0_deg));
        w.iter().all(|m| m.status == Status::Converged) && a <= 20.0 && 20.0 <= c
    });
    let w = seg.expect("a segment of converged members across theta0 20 deg");
    let f = (20.0 - w[0].theta0_deg) / (w[1].theta0_deg - w[0].theta0_deg);
    let lat = w[0].lat0_deg + f * (w[1].lat0_deg - w[0].lat0_deg);
    let tof = w[0].tof_days + f * (w[1].tof_days - w[0].tof_days);
    assert!((lat - lat_ref).abs() < 1e-2 && (tof - tof_ref).abs() < 1e-2, "interpolated ({lat}, {tof}) against ({lat_ref}, {tof_ref})");
}

/// A branch that leaves the TOF range ends with a converged member at most `TOF_EDGE_DAYS`
/// below the longest TOF, so that the transfers up to it lie between two converged members.
/// The case: the BCBoi branch at v-infinity 0.6 km/s, departure o, which the brute-force search
/// (`data/reference/bruteforce-tof195/vinf0.6_theta155_o.csv`, scipy only) finds at theta0
/// 155 deg, lat0 0.797150532689 deg, TOF 179.985753226637 d, 0.014 d below the 180 d bound.
#[test]
fn val_scipy_a_branch_that_leaves_the_tof_range_holds_the_transfers_up_to_the_bound() {
    use moonhop_families::continuation::TOF_EDGE_DAYS;
    use moonhop_families::corrector::Status;
    let scan = ScanConfig { max_tof_days: 180.0, ..ScanConfig::default() };
    let dep = Departure::new(0.6, 158f64.to_radians(), Subscript::Outward, 0.0).unwrap();
    let sols = solve(&dep, &scan).unwrap();
    let start = sols.iter().find(|s| s.name == "BCBoi" && (s.lat0_deg - 0.92).abs() < 0.1).expect("the BCBoi transfer near 179.7 d");
    let b = trace(start, 1, &scan, &ContinuationConfig::default());
    assert!(b.ends.contains(&BranchEnd::TofRange), "ends {:?}", b.ends);
    let longest = b.members.iter().map(|m| m.tof_days).fold(0.0, f64::max);
    assert!(longest <= 180.0 && longest >= 180.0 - TOF_EDGE_DAYS, "longest member TOF {longest} d");
    let (lat_ref, tof_ref) = (0.797150532689, 179.985753226637);
    let w = b
        .members
        .windows(2)
        .find(|w| w.iter().all(|m| m.status == Status::Converged) && w[0].theta0_deg.min(w[1].theta0_deg) <= 155.0 && 155.0 <= w[0].theta0_deg.max(w[1].theta0_deg))
        .expect("a segment of converged members across theta0 155 deg");
    assert_meets_the_moon(&w[0]);
    assert_meets_the_moon(&w[1]);
    let f = (155.0 - w[0].theta0_deg) / (w[1].theta0_deg - w[0].theta0_deg);
    let lat = w[0].lat0_deg + f * (w[1].lat0_deg - w[0].lat0_deg);
    let tof = w[0].tof_days + f * (w[1].tof_days - w[0].tof_days);
    assert!((lat - lat_ref).abs() < 1e-2 && (tof - tof_ref).abs() < 1e-2, "interpolated ({lat}, {tof}) against ({lat_ref}, {tof_ref})");
}

/// A branch inside the TOF range over a few degrees of theta0 only, between the seed angles, is
/// reached from a seed scan that meets it beyond the range (`LevelConfig::seed_tof_margin_days`):
/// the brute-force search (`data/reference/bruteforce-tof195/vinf0.9_theta245_i_lat-45to45.csv`,
/// scipy only) finds at theta0 245 deg, departure i, a transfer 0.09 d below the 180 d bound
/// (ADCio) whose branch is in the range over 242.8-245.3 deg only; the seed scan at 270 deg meets
/// that branch at 199 d. With a margin of 0 the level built from that seed scan misses it.
#[test]
fn val_scipy_a_branch_met_only_beyond_the_tof_range_is_traced_inside_it() {
    use moonhop_families::corrector::Status;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/reference/bruteforce-tof195/vinf0.9_theta245_i_lat-45to45.csv");
    let refs: Vec<_> = crate::completeness::read_reference(path).into_iter().filter(|r| r.tof_days > 179.5 && r.tof_days <= 180.0).collect();
    assert_eq!(refs.len(), 1, "the reference transfer next to the bound");
    let (lat_ref, tof_ref) = (refs[0].lat0_deg, refs[0].tof_days);
    let holds = |margin: f64| {
        let cfg = LevelConfig {
            scan: ScanConfig { max_tof_days: 180.0, ..ScanConfig::default() },
            continuation: ContinuationConfig::default(),
            seed_theta0_deg: vec![270.0],
            mirror_seeds: false,
            reseed_scans: 0,
            seed_tof_margin_days: margin,
        };
        let branches = build_level(0.9, Subscript::Inward, &cfg, 0, Engine::Batched).unwrap();
        assert!(branches.iter().flat_map(|b| &b.members).all(|m| m.tof_days <= 180.0), "a member beyond the range");
        branches.iter().any(|b| {
            b.members.windows(2).any(|w| {
                let (a, c) = (w[0].theta0_deg.min(w[1].theta0_deg), w[0].theta0_deg.max(w[1].theta0_deg));
                if !(w.iter().all(|m| m.status == Status::Converged) && a <= 245.0 && 245.0 <= c && c - a < 2.0) {
                    return false;
                }
                let f = (245.0 - w[0].theta0_deg) / (w[1].theta0_deg - w[0].theta0_deg);
                let lat = w[0].lat0_deg + f * (w[1].lat0_deg - w[0].lat0_deg);
                let tof = w[0].tof_days + f * (w[1].tof_days - w[0].tof_days);
                (lat - lat_ref).abs() < 1e-2 && (tof - tof_ref).abs() < 1e-2
            })
        })
    };
    assert!(holds(20.0), "no branch holds the transfer at ({lat_ref}, {tof_ref}) with the margin");
    assert!(!holds(0.0), "the level without the margin holds it too: the case no longer tests the margin");
}
