//! Propagation benchmarks: transfers (a) and (b), with and without the STM.

use criterion::{Criterion, criterion_group, criterion_main};
use moonhop_benches::cases;
use moonhop_core::Tolerances;
use moonhop_core::propagate::{final_state, final_state_stm};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let tol = Tolerances::default();
    let mut g = c.benchmark_group("propagate");
    for case in cases() {
        let y0 = case.departure.state_se_rot();
        g.bench_function(format!("{}/state", case.name), |b| {
            b.iter(|| final_state(black_box(&y0), black_box(case.tof_s), &tol).unwrap())
        });
        g.bench_function(format!("{}/stm", case.name), |b| {
            b.iter(|| final_state_stm(black_box(&y0), black_box(case.tof_s), &tol).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
