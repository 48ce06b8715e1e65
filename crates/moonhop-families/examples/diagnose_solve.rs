//! Why does the direct solve miss a transfer? Prints, for each target (lat0 deg, TOF d) of one
//! geometry, what the scan saw at the grid latitudes around it (Earth impacts, closest approaches
//! and their signed impact parameter near the target's TOF), the seeds the scan made near it and
//! where each seed's correction went.
//!
//!     cargo run --release -p moonhop-families --example diagnose_solve -- VINF THETA0 SUB MAX_TOF LAT:TOF...

use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::{Departure, Subscript};
use moonhop_families::corrector::correct;
use moonhop_families::scan::{ScanConfig, lat_grid, mutual_matches, scan, seeds};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let vinf: f64 = a[1].parse().unwrap();
    let theta0: f64 = a[2].parse().unwrap();
    let sub = Subscript::parse(&a[3]).unwrap();
    let max_tof: f64 = a[4].parse().unwrap();
    let step: f64 = std::env::var("LAT_STEP").ok().map(|s| s.parse().unwrap()).unwrap_or(0.05);

    let cfg = ScanConfig { max_tof_days: max_tof, lat_step_deg: step, ..ScanConfig::default() };
    let dep = Departure::new(vinf, theta0.to_radians(), sub, 0.0).unwrap();
    let t0 = std::time::Instant::now();
    let samples = scan(&dep, &cfg).unwrap();
    let seeds = seeds(&samples, &cfg);
    let t_scan = t0.elapsed().as_secs_f64();
    let found = moonhop_families::solve(&dep, &cfg).unwrap();
    println!(
        "scan {t_scan:.2} s; solve {:.2} s: {} converged, {} earth impacts",
        t0.elapsed().as_secs_f64() - t_scan,
        found.iter().filter(|t| t.status == moonhop_families::Status::Converged).count(),
        found.iter().filter(|t| t.status == moonhop_families::Status::EarthImpact).count()
    );
    for t in &a[5..] {
        let (lat, tof) = t.split_once(':').unwrap();
        let (lat, tof): (f64, f64) = (lat.parse().unwrap(), tof.parse().unwrap());
        let hit = found.iter().any(|f| (f.lat0_deg - lat).abs() < 1e-4 && (f.tof_days - tof).abs() < 1e-3);
        println!("target {lat} {tof}: found {hit}");
    }
    let grid = lat_grid(cfg.lat_step_deg);
    println!("{} latitudes, {} samples, {} seeds", grid.len(), samples.len(), seeds.len());
    let ccfg = moonhop_families::CorrectorConfig { max_tof_s: max_tof * SECONDS_PER_DAY * 1.02, ..cfg.corrector };
    // intervals with an unmatched closest approach within D km (3-d mutual matching)
    for dmax in [1e5, 2e5, 5e5, 1e6] {
        let mut n = 0;
        for w in samples.windows(2) {
            if !(w[0].ok && w[1].ok) {
                continue;
            }
            let ta: Vec<f64> = w[0].approaches.iter().map(|p| p.t_s).collect();
            let tb: Vec<f64> = w[1].approaches.iter().map(|p| p.t_s).collect();
            let m = mutual_matches(&ta, &tb, cfg.match_days * SECONDS_PER_DAY);
            let ea = w[0].impact_s.unwrap_or(f64::INFINITY).min(w[1].impact_s.unwrap_or(f64::INFINITY));
            let ua = w[0].approaches.iter().enumerate().any(|(i, p)| p.dist_km < dmax && p.t_s < ea && !m.iter().any(|x| x.0 == i));
            let ub = w[1].approaches.iter().enumerate().any(|(j, p)| p.dist_km < dmax && p.t_s < ea && !m.iter().any(|x| x.1 == j));
            n += (ua || ub) as usize;
        }
        println!("intervals with an unmatched approach within {dmax:e} km: {n}");
    }
    for t in &a[5..] {
        let (lat, tof) = t.split_once(':').unwrap();
        let (lat, tof): (f64, f64) = (lat.parse().unwrap(), tof.parse().unwrap());
        println!("=== target lat0 {lat:.9} tof {tof:.6}");
        let k = samples.iter().position(|s| s.lat_rad.to_degrees() > lat).unwrap_or(samples.len());
        for s in &samples[k.saturating_sub(3)..(k + 3).min(samples.len())] {
            let near: Vec<String> = s
                .approaches
                .iter()
                .filter(|p| (p.t_s / SECONDS_PER_DAY - tof).abs() < 6.0)
                .map(|p| format!("t {:.3} d {:.0} b {:.0}", p.t_s / SECONDS_PER_DAY, p.dist_km, p.b_km))
                .collect();
            let cr: Vec<String> = s
                .crossings
                .iter()
                .filter(|c| (c.t_s / SECONDS_PER_DAY - tof).abs() < 6.0)
                .map(|c| format!("{}{:.3}/{:.3}", if c.outward { "o" } else { "i" }, c.t_s / SECONDS_PER_DAY, c.phase_err_rad))
                .collect();
            println!(
                "  lat {:.4} ok {} impact {:?} approaches [{}] crossings [{}]",
                s.lat_rad.to_degrees(),
                s.ok,
                s.impact_s.map(|t| t / SECONDS_PER_DAY),
                near.join("; "),
                cr.join(" ")
            );
        }
        for s in seeds.iter().filter(|s| (s.lat_rad.to_degrees() - lat).abs() < 0.2 && (s.tof_s / SECONDS_PER_DAY - tof).abs() < 8.0) {
            let rep = correct(&dep.with_lat(s.lat_rad), s.tof_s, &ccfg);
            println!(
                "  seed lat {:.6} tof {:.4} -> {:?} lat {:.9} tof {:.6} miss {:.2e} it {}",
                s.lat_rad.to_degrees(),
                s.tof_s / SECONDS_PER_DAY,
                rep.status,
                rep.lat_rad.to_degrees(),
                rep.tof_s / SECONDS_PER_DAY,
                rep.miss_km,
                rep.iterations
            );
        }
    }
}
