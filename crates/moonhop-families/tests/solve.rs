//! The direct solve against transfers solved independently (heyoka) and determinism.

use moonhop_core::{Departure, Subscript};
use moonhop_families::scan::{ScanConfig, solve};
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
