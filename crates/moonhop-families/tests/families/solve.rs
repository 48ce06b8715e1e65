//! The direct solve against transfers solved independently (heyoka) and determinism.

use moonhop_core::{Departure, Subscript};
use moonhop_families::scan::{ScanConfig, Seed, same_transfer, scan, seeds, solve, solve_from_seeds};
use moonhop_families::Status;

fn cfg(max_tof_days: f64) -> ScanConfig {
    ScanConfig { max_tof_days, ..ScanConfig::default() }
}

#[test]
fn val_heyoka_solve_finds_the_reference_transfers() {
    let t = std::time::Instant::now();
    for (sub, lat, tof) in [(Subscript::Outward, -18.971629169184, 81.058874902232), (Subscript::Inward, -33.085975799239, 78.923854927461)] {
        let dep = Departure::new(1.2, 60f64.to_radians(), sub, 0.0).unwrap();
        let sols = solve(&dep, &cfg(120.0)).unwrap();
        for s in &sols {
            eprintln!("{:>10} {:?} lat {:>12.7} tof {:>9.4} vf {:.3} peri {:>9.0} {:?}", s.name, s.departure, s.lat0_deg, s.tof_days, s.vinf_f_kms, s.perigee_km, s.status);
        }
        let hit = sols.iter().find(|s| (s.lat0_deg - lat).abs() < 1e-6 && (s.tof_days - tof).abs() < 1e-6);
        assert!(hit.is_some(), "reference transfer lat {lat} tof {tof} not found among {} solutions", sols.len());
        assert!(sols.iter().all(|s| matches!(s.status, Status::Converged | Status::EarthImpact)));
    }
    eprintln!("elapsed {:?}", t.elapsed());
}

fn with_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    moonhop_families::threads::on_pool(Some(n), f).unwrap()
}

#[test]
fn the_solve_filter_drops_impacts_and_long_transfers_only() {
    use moonhop_families::{Report, SolveFilter, Transfer};
    let dep = Departure::new(1.2, 1.0, Subscript::Inward, 0.0).unwrap();
    let row = |status: Status, revs: u32| {
        let r = Report { status, lat_rad: 0.1, tof_s: 1e6, miss_km: 0.0, iterations: 3 };
        Transfer { revs, ..Transfer::unsolved(&dep, &r) }
    };
    let all = vec![row(Status::Converged, 0), row(Status::EarthImpact, 0), row(Status::Converged, 2), row(Status::EarthImpact, 3)];
    let kept = |f: SolveFilter| f.apply(all.clone()).iter().map(|t| (t.status, t.revs)).collect::<Vec<_>>();
    assert_eq!(kept(SolveFilter { keep_impacts: true, max_revs: None }).len(), 4);
    assert_eq!(kept(SolveFilter::default()), [(Status::Converged, 0), (Status::Converged, 2)]);
    assert_eq!(kept(SolveFilter { keep_impacts: true, max_revs: Some(2) }), [(Status::Converged, 0), (Status::EarthImpact, 0), (Status::Converged, 2)]);
    assert_eq!(kept(SolveFilter { keep_impacts: false, max_revs: Some(0) }), [(Status::Converged, 0)]);
}

#[test]
fn solve_is_bit_identical_with_one_and_two_threads() {
    let dep = Departure::new(0.9, 200f64.to_radians(), Subscript::Inward, 0.0).unwrap();
    let c = ScanConfig { lat_step_deg: 0.1, ..cfg(90.0) };
    let one = with_threads(1, || solve(&dep, &c).unwrap());
    let two = with_threads(2, || solve(&dep, &c).unwrap());
    assert!(!one.is_empty());
    assert_eq!(one, two);
}

#[test]
fn bad_scan_inputs_are_errors() {
    let dep = Departure::new(1.0, 0.0, Subscript::Inward, 0.0).unwrap();
    for bad in [
        ScanConfig { lat_step_deg: 0.0, ..cfg(50.0) },
        ScanConfig { lat_step_deg: f64::NAN, ..cfg(50.0) },
        ScanConfig { lat_step_deg: 1e-5, ..cfg(50.0) },
        cfg(0.0),
        cfg(-3.0),
        cfg(1e4),
        cfg(f64::INFINITY),
    ] {
        assert!(matches!(solve(&dep, &bad), Err(moonhop_families::FamilyError::InvalidInput { .. })), "{bad:?}");
    }
}

/// Only the local minima of the approach distance along the latitudes seed a correction; every
/// closest approach within `seed_dist_km` (the former rule, rebuilt here from the scan's samples)
/// finds no transfer more, with many times the corrections.
#[test]
fn thinned_approach_seeds_lose_no_transfer() {
    let c = ScanConfig { lat_step_deg: 0.1, ..cfg(100.0) };
    let (mut n_few, mut n_every) = (0, 0);
    for (vinf, th, sub) in [(0.3, 30.0, Subscript::Outward), (0.6, 100.0, Subscript::Inward), (1.2, 250.0, Subscript::Outward)] {
        let dep = Departure::new(vinf, f64::to_radians(th), sub, 0.0).unwrap();
        let samples = scan(&dep, &c).unwrap();
        let thinned = seeds(&samples, &c);
        let mut every: Vec<Seed> = samples
            .iter()
            .flat_map(|s| s.approaches.iter().filter(|a| a.dist_km < c.seed_dist_km).map(|a| Seed { lat_rad: s.lat_rad, tof_s: a.t_s }))
            .collect();
        every.extend(thinned.iter().copied());
        let (few, all) = (solve_from_seeds(&dep, &thinned, &c), solve_from_seeds(&dep, &every, &c));
        eprintln!("v-inf {vinf} theta0 {th}: {} seeds give {} transfers, {} seeds {}", thinned.len(), few.len(), every.len(), all.len());
        assert!(few.len() >= 5);
        (n_few, n_every) = (n_few + thinned.len(), n_every + every.len());
        for t in &all {
            assert!(few.iter().any(|u| same_transfer(t, u)), "{} lat {} tof {} found only by every approach", t.name, t.lat0_deg, t.tof_days);
        }
        assert_eq!(few.len(), all.len());
    }
    assert!(4 * n_few < n_every, "{n_few} seeds against {n_every}");
}
