//! Propagation benchmarks: transfers (a) and (b), with and without the STM, and the batched
//! (SIMD lanes) final states, reported per propagation.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use moonhop_benches::cases;
use moonhop_core::Tolerances;
use moonhop_core::batch::final_states;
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

    // Batched: BATCH copies of each transfer through the lane-parallel loop, one thread.
    const BATCH: usize = 64;
    let mut g = c.benchmark_group("propagate_batch");
    g.throughput(Throughput::Elements(BATCH as u64));
    for case in cases() {
        let y0s = vec![case.departure.state_se_rot(); BATCH];
        let tofs = vec![case.tof_s; BATCH];
        g.bench_function(format!("{}/state", case.name), |b| {
            b.iter(|| final_states(black_box(&y0s), black_box(&tofs), &tol).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
