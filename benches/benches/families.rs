//! Family-engine benchmarks on one core: a full latitude scan, one correction, continuation.

use criterion::{Criterion, criterion_group, criterion_main};
use moonhop_benches::cases;
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_families::continuation::{ContinuationConfig, trace};
use moonhop_families::corrector::{CorrectorConfig, correct};
use moonhop_families::scan::{ScanConfig, scan, solve};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let case = &cases()[0];
    let dep = case.departure;
    let mut g = c.benchmark_group("families");
    g.sample_size(10);
    let cfg = ScanConfig { lat_step_deg: 0.05, max_tof_days: 200.0, ..ScanConfig::default() };
    g.bench_function("scan_3600_lats_200d_1core", |b| b.iter(|| pool.install(|| scan(black_box(&dep), &cfg).unwrap())));
    let seed = dep.with_lat(dep.lat_rad + 0.03f64.to_radians());
    g.bench_function("correct_from_0.03deg", |b| {
        b.iter(|| correct(black_box(&seed), case.tof_s - 0.5 * SECONDS_PER_DAY, &CorrectorConfig::default()))
    });
    let scfg = ScanConfig { max_tof_days: 120.0, ..ScanConfig::default() };
    let start = solve(&dep, &scfg).unwrap().into_iter().find(|t| (t.tof_days * SECONDS_PER_DAY - case.tof_s).abs() < 60.0).unwrap();
    let ccfg = ContinuationConfig { max_points: 20, ..ContinuationConfig::default() };
    // Two directions of 20 points each: divide by 40 for the cost of one point.
    g.bench_function("continuation_40_points_1core", |b| b.iter(|| pool.install(|| trace(black_box(&start), 1, &scfg, &ccfg))));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
