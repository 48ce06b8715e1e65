//! Completeness of the direct solve against an independent brute-force scan with scipy's DOP853
//! (`scripts/reference/brute_force_scan.py`, output and provenance in `data/reference/`).

use moonhop_core::constants::R_EARTH;
use moonhop_core::{Departure, Subscript};
use moonhop_families::rounds::{Engine, Rounds};
use moonhop_families::scan::{ScanConfig, solve_in};

/// Agreement required on lat0, deg, and on TOF, days.
const LAT_TOL_DEG: f64 = 1e-6;
const TOF_TOL_DAYS: f64 = 1e-6;

pub(crate) struct Ref {
    pub(crate) sub: Subscript,
    pub(crate) lat0_deg: f64,
    pub(crate) tof_days: f64,
    pub(crate) perigee_km: f64,
}

fn reference() -> Vec<Ref> {
    read_reference(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/reference/bruteforce_vinf1.2_theta60.csv"))
}

pub(crate) fn read_reference(path: &str) -> Vec<Ref> {
    let text = std::fs::read_to_string(path).expect("reference CSV");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (cd, cl, ct, cp) = (col("departure"), col("lat0_deg"), col("tof_days"), col("perigee_km"));
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Ref {
                sub: Subscript::parse(f[cd]).unwrap(),
                lat0_deg: f[cl].parse().unwrap(),
                tof_days: f[ct].parse().unwrap(),
                perigee_km: f[cp].parse().unwrap(),
            }
        })
        .collect()
}

/// With either integrator of the rounds (the build's batched one and the scalar one).
#[test]
fn val_scipy_solve_finds_every_brute_force_transfer() {
    for engine in [Engine::Scalar, Engine::Batched] {
        solve_finds_every_brute_force_transfer(engine);
    }
}

fn solve_finds_every_brute_force_transfer(engine: Engine) {
    let refs = reference();
    let cfg = ScanConfig { max_tof_days: 120.0, ..ScanConfig::default() };
    let impact_km = R_EARTH + cfg.impact_alt_km;
    let mut missed = Vec::new();
    let mut extra = 0;
    let mut compared = 0;
    for sub in Subscript::BOTH {
        let r = Rounds::new(engine, cfg.corrector.tol);
        let found = r.block_on(solve_in(&r, &Departure::new(1.2, 60f64.to_radians(), sub, 0.0).unwrap(), &cfg)).unwrap();
        // The engine does not follow trajectories through the Earth (perigee below R_E + 100 km).
        for r in refs.iter().filter(|r| r.sub == sub && r.perigee_km >= impact_km && r.tof_days <= 120.0) {
            compared += 1;
            let hit = found
                .iter()
                .any(|t| (t.lat0_deg - r.lat0_deg).abs() < LAT_TOL_DEG && (t.tof_days - r.tof_days).abs() < TOF_TOL_DAYS);
            if !hit {
                missed.push((sub, r.lat0_deg, r.tof_days));
            }
        }
        extra += found
            .iter()
            .filter(|t| {
                !refs.iter().any(|r| {
                    r.sub == sub && (t.lat0_deg - r.lat0_deg).abs() < LAT_TOL_DEG && (t.tof_days - r.tof_days).abs() < TOF_TOL_DAYS
                })
            })
            .count();
    }
    eprintln!("compared {compared} brute-force transfers; missed {}; found {extra} the brute force did not", missed.len());
    assert!(compared > 10);
    assert!(missed.is_empty(), "missed: {missed:?}");
}

/// Long-TOF cases of `data/reference/bruteforce-tof195/` (v-infinity km/s, theta0 deg,
/// departure): TOF up to 195 d, where a transfer's latitude window is a sliver next to Earth-impact
/// bands and closest approaches that move by days per grid step. Before the scan's refinement
/// the solve missed four of them (TOF 170, 175, 185 and 190 d).
const LONG_TOF_CASES: [(f64, f64, &str); 3] = [(2.1, 290.0, "o"), (0.3, 20.0, "o"), (0.6, 65.0, "i")];

#[test]
fn val_scipy_solve_finds_every_brute_force_transfer_up_to_195_days() {
    let cfg = ScanConfig { max_tof_days: 200.0, ..ScanConfig::default() };
    let impact_km = R_EARTH + cfg.impact_alt_km;
    let mut missed = Vec::new();
    let mut compared = 0;
    for (vinf, theta0, sub) in LONG_TOF_CASES {
        let path = format!("{}/../../data/reference/bruteforce-tof195/vinf{vinf}_theta{theta0}_{sub}.csv", env!("CARGO_MANIFEST_DIR"));
        let refs = read_reference(&path);
        let sub = Subscript::parse(sub).unwrap();
        let r = Rounds::new(Engine::Batched, cfg.corrector.tol);
        let found = r.block_on(solve_in(&r, &Departure::new(vinf, theta0.to_radians(), sub, 0.0).unwrap(), &cfg)).unwrap();
        for r in refs.iter().filter(|r| r.sub == sub && r.perigee_km >= impact_km && r.tof_days <= 195.0) {
            compared += 1;
            // The long transfers are converged to 1e-3 km by both: lat0 agrees to ~1e-9 deg.
            let hit = found.iter().any(|t| (t.lat0_deg - r.lat0_deg).abs() < 1e-4 && (t.tof_days - r.tof_days).abs() < 1e-3);
            if !hit {
                missed.push((vinf, theta0, r.lat0_deg, r.tof_days));
            }
        }
    }
    assert!(compared > 200, "{compared} reference transfers");
    assert!(missed.is_empty(), "missed {} of {compared}: {missed:?}", missed.len());
}
