//! Tests of the batched integrator: exact solutions, agreement with the sequential stepper,
//! per-job errors, every instruction set this CPU has.

use moonhop_ode::batch::{BatchJob, Isa, LANES, LANES_AVX512, integrate_batch, integrate_batch_with};
use moonhop_ode::test_models::{Blowup, Harmonic, Kepler, NanAfterOne};
use moonhop_ode::{OdeError, Options, integrate};

/// Instruction sets to test: the portable loops always, the others where the CPU has them.
fn isas() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2Fma, Isa::Avx512].into_iter().filter(|i| i.is_available()).collect()
}

/// Error allowed against the exact harmonic solution at rtol = atol = 1e-12 (about 50 periods).
const HARMONIC_TOL: f64 = 1e-9;

#[test]
fn harmonic_lanes_match_exact_solution() {
    let sys = Harmonic { omega: 2.0 };
    let opts = Options::new(1e-12, [1e-12; 2]);
    // 37 jobs: not a multiple of any lane count; forward, backward and empty spans (the first
    // three alone exercise the narrow loops of small batches).
    let jobs: Vec<BatchJob<2>> = (0..37)
        .map(|k| {
            let t_end = match k % 5 {
                0 => 0.0,
                1 => -3.0 - k as f64,
                _ => 1.0 + 4.0 * k as f64,
            };
            BatchJob { t0: 0.0, y0: [1.0 + 0.1 * k as f64, -0.5 + 0.05 * k as f64], t_end }
        })
        .collect();
    for (isa, n) in isas().into_iter().flat_map(|i| [(i, 3), (i, jobs.len())]) {
        let jobs = &jobs[..n];
        let out = integrate_batch_with(isa, &sys, jobs, &opts).unwrap();
        assert_eq!(out.len(), jobs.len());
        for (job, r) in jobs.iter().zip(&out) {
            let (y, stats) = r.as_ref().unwrap();
            let ex = sys.exact(job.y0, job.t_end);
            let err = (y[0] - ex[0]).abs().max((y[1] - ex[1]).abs());
            assert!(err < HARMONIC_TOL, "{isa:?} t_end {}: error {err}", job.t_end);
            if job.t_end == 0.0 {
                assert_eq!(*y, job.y0);
                assert_eq!(stats.accepted, 0);
            } else {
                assert!(stats.accepted > 0);
            }
        }
    }
}

#[test]
fn kepler_lanes_agree_with_sequential_stepper() {
    let sys = Kepler { mu: 1.0 };
    let opts = Options::new(1e-11, [1e-11; 4]);
    // Eccentricities 0 to 0.9 (the stiff periapsis passes need many more steps than the
    // circular orbits, so lanes finish at very different rounds and are refilled).
    let jobs: Vec<BatchJob<4>> = (0..23)
        .map(|k| {
            let e = 0.9 * k as f64 / 22.0;
            BatchJob { t0: 0.0, y0: [1.0 - e, 0.0, 0.0, ((1.0 + e) / (1.0 - e)).sqrt()], t_end: 20.0 + k as f64 }
        })
        .collect();
    for isa in isas() {
        let out = integrate_batch(&sys, &jobs, &opts).unwrap();
        let out_isa = integrate_batch_with(isa, &sys, &jobs, &opts).unwrap();
        for (k, job) in jobs.iter().enumerate() {
            let (ys, st) = integrate(sys, job.t0, job.y0, job.t_end, opts).unwrap();
            for r in [&out[k], &out_isa[k]] {
                let (yb, sb) = r.as_ref().unwrap();
                let d = (0..4).map(|i| (yb[i] - ys[i]).abs()).fold(0.0, f64::max);
                assert!(d < 1e-8, "{isa:?} job {k}: |batch - sequential| = {d}");
                // Same controller: the step counts agree up to a rare flip of a decision at err ~ 1.
                assert!(sb.accepted.abs_diff(st.accepted) <= 2, "{isa:?} job {k}: {sb:?} vs {st:?}");
            }
        }
    }
}

#[test]
fn failing_jobs_do_not_disturb_the_others() {
    // y' = y^2 from y0 blows up at t = 1/y0: y0 = 1 to t = 2 fails, y0 = 0.1 to t = 1 succeeds.
    let opts = Options::new(1e-10, [1e-10]);
    let jobs: Vec<BatchJob<1>> = (0..2 * LANES_AVX512 + 3)
        .map(|k| {
            if k % 3 == 1 {
                BatchJob { t0: 0.0, y0: [1.0], t_end: 2.0 }
            } else {
                BatchJob { t0: 0.0, y0: [0.1], t_end: 1.0 }
            }
        })
        .collect();
    for isa in isas() {
        let out = integrate_batch_with(isa, &Blowup, &jobs, &opts).unwrap();
        for (k, r) in out.iter().enumerate() {
            if k % 3 == 1 {
                assert!(
                    matches!(r, Err(OdeError::StepSizeTooSmall { .. } | OdeError::NonFiniteState { .. })),
                    "{isa:?} job {k}: {r:?}"
                );
            } else {
                let (y, _) = r.as_ref().unwrap();
                let exact = 1.0 / (1.0 / 0.1 - 1.0);
                assert!((y[0] - exact).abs() < 1e-9, "{isa:?} job {k}: {} vs {exact}", y[0]);
            }
        }
    }
}

#[test]
fn non_finite_right_hand_side_is_an_error_of_its_job() {
    let opts = Options::new(1e-10, [1e-10]);
    let jobs = [
        BatchJob { t0: 0.0, y0: [0.0], t_end: 2.0 },
        BatchJob { t0: 0.0, y0: [0.0], t_end: 0.5 },
        BatchJob { t0: 1.5, y0: [0.0], t_end: 2.0 }, // f(t0) is already NaN
    ];
    for isa in isas() {
        let out = integrate_batch_with(isa, &NanAfterOne, &jobs, &opts).unwrap();
        assert!(matches!(out[0], Err(OdeError::NonFiniteState { t }) if t <= 1.0 + 1e-9), "{:?}", out[0]);
        assert!((out[1].as_ref().unwrap().0[0] - 0.5).abs() < 1e-12);
        assert!(matches!(out[2], Err(OdeError::NonFiniteState { t }) if t == 1.5), "{:?}", out[2]);
    }
}

#[test]
fn step_budget_and_bad_jobs_are_reported_per_job() {
    let sys = Harmonic { omega: 1.0 };
    let mut opts = Options::new(1e-12, [1e-12; 2]);
    opts.max_steps = 40;
    let jobs = [
        BatchJob { t0: 0.0, y0: [1.0, 0.0], t_end: 1.0 }, // a few steps: succeeds
        BatchJob { t0: 0.0, y0: [1.0, 0.0], t_end: 500.0 }, // needs thousands of steps
        BatchJob { t0: 0.0, y0: [f64::NAN, 0.0], t_end: 1.0 },
        BatchJob { t0: 0.0, y0: [1.0, 0.0], t_end: f64::INFINITY },
    ];
    for isa in isas() {
        let out = integrate_batch_with(isa, &sys, &jobs, &opts).unwrap();
        assert!(out[0].is_ok(), "{:?}", out[0]);
        assert!(matches!(out[1], Err(OdeError::MaxStepsExceeded { max_steps: 40, .. })), "{:?}", out[1]);
        assert!(matches!(out[2], Err(OdeError::NonFiniteInitialState { index: 0, .. })), "{:?}", out[2]);
        assert!(matches!(out[3], Err(OdeError::InvalidTimeSpan { .. })), "{:?}", out[3]);
    }
}

#[test]
fn empty_batch_and_invalid_options() {
    let sys = Harmonic { omega: 1.0 };
    let opts = Options::new(1e-12, [1e-12; 2]);
    assert!(integrate_batch(&sys, &[], &opts).unwrap().is_empty());
    let bad = Options::new(-1.0, [1e-12; 2]);
    let job = [BatchJob { t0: 0.0, y0: [1.0, 0.0], t_end: 1.0 }];
    assert!(matches!(integrate_batch(&sys, &job, &bad), Err(OdeError::InvalidTolerance { name: "rtol", .. })));
}

#[test]
fn instruction_sets_report_lanes_and_fall_back() {
    assert_eq!(Isa::Portable.lanes(), LANES);
    assert_eq!(Isa::Avx512.lanes(), LANES_AVX512);
    assert!(Isa::Portable.is_available());
    assert!(Isa::detect().is_available());
    // Whatever is asked, a result comes back (an unavailable set falls back to portable).
    let sys = Harmonic { omega: 1.0 };
    let job = [BatchJob { t0: 0.0, y0: [1.0, 0.0], t_end: 1.0 }];
    for isa in [Isa::Portable, Isa::Avx2Fma, Isa::Avx512] {
        let out = integrate_batch_with(isa, &sys, &job, &Options::new(1e-12, [1e-12; 2])).unwrap();
        assert!((out[0].as_ref().unwrap().0[0] - 1f64.cos()).abs() < 1e-10);
    }
}

#[test]
fn regress_result_does_not_depend_on_batch_composition() {
    // Per-lane arithmetic is elementwise: a job gives the same bits alone (narrow loops), in a
    // small batch and in a large one, at any position.
    let sys = Kepler { mu: 1.0 };
    let opts = Options::new(1e-11, [1e-11; 4]);
    let job = |e: f64, t: f64| BatchJob { t0: 0.0, y0: [1.0 - e, 0.0, 0.0, ((1.0 + e) / (1.0 - e)).sqrt()], t_end: t };
    let probe = job(0.6, 17.0);
    for isa in isas() {
        let alone = integrate_batch_with(isa, &sys, &[probe], &opts).unwrap().remove(0).unwrap();
        for n in [5, LANES, LANES_AVX512 + 3, 3 * LANES_AVX512] {
            let mut jobs: Vec<BatchJob<4>> = (0..n).map(|k| job(0.05 * (k % 15) as f64, 5.0 + k as f64)).collect();
            jobs[n / 2] = probe;
            let out = integrate_batch_with(isa, &sys, &jobs, &opts).unwrap();
            assert_eq!(out[n / 2].as_ref().unwrap(), &alone, "{isa:?} batch of {n}");
        }
    }
}
