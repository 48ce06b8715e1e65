//! Continuation in theta0: every member is an independent, re-propagated solution.

use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::globe::moon_se_rot;
use moonhop_core::propagate::final_state;
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::continuation::{ContinuationConfig, holes, trace};
use moonhop_families::scan::{ScanConfig, solve};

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
        let d = Departure::new(m.vinf_kms, m.theta0_deg.to_radians(), m.departure, m.lat0_deg.to_radians()).unwrap();
        let tof = m.tof_days * SECONDS_PER_DAY;
        let (s, _) = final_state(&d.state_se_rot(), tof, &Tolerances::default()).unwrap();
        let moon = moon_se_rot(d.theta0_rad, tof);
        let miss = (s[0] - moon[0]).hypot(s[1] - moon[1]);
        assert!(miss < 1e-3, "member at theta0 {} misses by {miss} km", m.theta0_deg);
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
