//! Tests of the stepper on problems with known answers.

use moonhop_ode::dop853_tableau::{A, B, C, D, E3, E5, STAGES, STAGES_EXTENDED};
use moonhop_ode::test_models::{Blowup, Harmonic, Kepler, NanAfterOne};
use moonhop_ode::{integrate, roots, Dop853, OdeError, Options, StepOutcome};

/// Round-off allowance for the tableau checks.
const TABLEAU_TOL: f64 = 1e-14;

#[test]
fn tableau_rows_sum_to_nodes() {
    for s in 0..STAGES_EXTENDED {
        let sum: f64 = A[s][..s].iter().sum();
        assert!((sum - C[s]).abs() < TABLEAU_TOL, "row {s}: {sum} vs c = {}", C[s]);
    }
}

#[test]
fn tableau_satisfies_quadrature_order_conditions() {
    // sum_j b_j c_j^(q-1) = 1/q for q = 1..8 (the bushy-tree conditions of an order-8 method).
    for q in 1..=8 {
        let s: f64 = (0..STAGES).map(|j| B[j] * C[j].powi(q - 1)).sum();
        assert!((s - 1.0 / q as f64).abs() < 1e-13, "q = {q}: {s}");
    }
    // The error estimators vanish on constants: their weights sum to zero.
    assert!(E5.iter().sum::<f64>().abs() < TABLEAU_TOL);
    assert!(E3.iter().sum::<f64>().abs() < TABLEAU_TOL);
    // Dense-output rows are corrections: they vanish on constants too.
    for row in D {
        assert!(row.iter().sum::<f64>().abs() < 1e-11, "{:?}", row.iter().sum::<f64>());
    }
}

fn harmonic_opts(rtol: f64) -> Options<2> {
    Options::new(rtol, [rtol; 2])
}

#[test]
fn harmonic_oscillator_matches_exact_solution() {
    let sys = Harmonic { omega: 2.0 };
    let y0 = [1.0, 0.5];
    let t_end = 20.0;
    for (rtol, bound) in [(1e-8, 1e-6), (1e-12, 1e-10)] {
        let (y, stats) = integrate(sys, 0.0, y0, t_end, harmonic_opts(rtol)).unwrap();
        let ex = sys.exact(y0, t_end);
        let err = (y[0] - ex[0]).abs().max((y[1] - ex[1]).abs());
        assert!(err < bound, "rtol {rtol}: error {err}");
        assert!(stats.accepted > 0 && stats.rhs_evals >= 12 * stats.accepted);
    }
}

#[test]
fn tighter_tolerance_takes_more_steps_and_is_more_accurate() {
    let sys = Harmonic { omega: 1.0 };
    let y0 = [1.0, 0.0];
    let (ya, sa) = integrate(sys, 0.0, y0, 50.0, harmonic_opts(1e-6)).unwrap();
    let (yb, sb) = integrate(sys, 0.0, y0, 50.0, harmonic_opts(1e-12)).unwrap();
    let ex = sys.exact(y0, 50.0);
    assert!(sb.accepted > sa.accepted);
    assert!((yb[0] - ex[0]).abs() < (ya[0] - ex[0]).abs());
}

#[test]
fn backward_integration_returns_to_start() {
    let sys = Kepler { mu: 1.0 };
    let y0 = [1.0, 0.0, 0.0, 1.2];
    let opts = Options::new(1e-13, [1e-13; 4]);
    let (y1, _) = integrate(sys, 0.0, y0, 10.0, opts).unwrap();
    let (y2, _) = integrate(sys, 10.0, y1, 0.0, opts).unwrap();
    for i in 0..4 {
        assert!((y2[i] - y0[i]).abs() < 1e-9, "component {i}: {} vs {}", y2[i], y0[i]);
    }
}

#[test]
fn dense_output_matches_exact_solution_inside_steps() {
    let sys = Harmonic { omega: 1.0 };
    let y0 = [0.3, -1.0];
    let mut st = Dop853::new(sys, 0.0, y0, 10.0, harmonic_opts(1e-11)).unwrap();
    let mut worst: f64 = 0.0;
    loop {
        let out = st.step().unwrap();
        let (a, b) = (st.t_prev(), st.t());
        for k in 1..10 {
            let t = a + (b - a) * k as f64 / 10.0;
            let y = st.dense(t).unwrap();
            let ex = sys.exact(y0, t);
            worst = worst.max((y[0] - ex[0]).abs()).max((y[1] - ex[1]).abs());
        }
        if out == StepOutcome::ReachedEnd {
            break;
        }
    }
    assert!(worst < 1e-9, "dense output error {worst}");
    assert!(st.dense(11.0).is_err());
}

#[test]
fn event_located_on_dense_output_to_microseconds() {
    // x(t) = cos(t) crosses zero at pi/2 + k pi; locate the first two on the dense output.
    let sys = Harmonic { omega: 1.0 };
    let mut st = Dop853::new(sys, 0.0, [1.0, 0.0], 7.0, harmonic_opts(1e-12)).unwrap();
    let mut roots_found = Vec::new();
    loop {
        let out = st.step().unwrap();
        let (a, b) = (st.t_prev(), st.t());
        let (ga, gb) = (st.y_prev()[0], st.y()[0]);
        if ga.signum() != gb.signum() {
            let r = roots::brent(|t| st.dense(t).map(|y| y[0]), a, b, ga, gb, 1e-12).unwrap();
            roots_found.push(r);
        }
        if out == StepOutcome::ReachedEnd {
            break;
        }
    }
    let pi = std::f64::consts::PI;
    let expect = [pi / 2.0, 1.5 * pi];
    assert_eq!(roots_found.len(), expect.len(), "{roots_found:?}");
    for (r, e) in roots_found.iter().zip(expect) {
        assert!((r - e).abs() < 1e-9, "{r} vs {e}");
    }
}

#[test]
fn zero_length_span_is_immediately_finished() {
    let mut st = Dop853::new(Harmonic { omega: 1.0 }, 3.0, [1.0, 2.0], 3.0, harmonic_opts(1e-9)).unwrap();
    assert_eq!(st.step().unwrap(), StepOutcome::ReachedEnd);
    assert_eq!(st.y(), &[1.0, 2.0]);
}

#[test]
fn invalid_inputs_are_errors() {
    let sys = Harmonic { omega: 1.0 };
    let bad_rtol = Options::new(0.0, [1e-9; 2]);
    assert!(matches!(
        integrate(sys, 0.0, [1.0, 0.0], 1.0, bad_rtol),
        Err(OdeError::InvalidTolerance { name: "rtol", .. })
    ));
    let bad_atol = Options::new(1e-9, [1e-9, f64::NAN]);
    assert!(matches!(
        integrate(sys, 0.0, [1.0, 0.0], 1.0, bad_atol),
        Err(OdeError::InvalidTolerance { name: "atol", .. })
    ));
    let mut bad_h = harmonic_opts(1e-9);
    bad_h.h_init = Some(0.0);
    assert!(matches!(integrate(sys, 0.0, [1.0, 0.0], 1.0, bad_h), Err(OdeError::InvalidOption { .. })));
    let mut bad_hmax = harmonic_opts(1e-9);
    bad_hmax.h_max = -1.0;
    assert!(matches!(integrate(sys, 0.0, [1.0, 0.0], 1.0, bad_hmax), Err(OdeError::InvalidOption { .. })));
    let mut bad_budget = harmonic_opts(1e-9);
    bad_budget.max_steps = 0;
    assert!(matches!(integrate(sys, 0.0, [1.0, 0.0], 1.0, bad_budget), Err(OdeError::InvalidOption { .. })));
    assert!(matches!(
        integrate(sys, 0.0, [1.0, 0.0], f64::INFINITY, harmonic_opts(1e-9)),
        Err(OdeError::InvalidTimeSpan { .. })
    ));
    assert!(matches!(
        integrate(sys, 0.0, [f64::NAN, 0.0], 1.0, harmonic_opts(1e-9)),
        Err(OdeError::NonFiniteInitialState { index: 0, .. })
    ));
}

#[test]
fn step_budget_exhaustion_is_an_error() {
    let mut opts = harmonic_opts(1e-12);
    opts.max_steps = 5;
    let r = integrate(Harmonic { omega: 1.0 }, 0.0, [1.0, 0.0], 100.0, opts);
    assert!(matches!(r, Err(OdeError::MaxStepsExceeded { max_steps: 5, .. })), "{r:?}");
}

#[test]
fn singularity_gives_step_size_underflow() {
    // y' = y^2 from y(0) = 1 blows up at t = 1.
    let r = integrate(Blowup, 0.0, [1.0], 2.0, Options::new(1e-10, [1e-10]));
    assert!(
        matches!(r, Err(OdeError::StepSizeTooSmall { t, .. }) | Err(OdeError::NonFiniteState { t }) if (t - 1.0).abs() < 1e-3),
        "{r:?}"
    );
}

#[test]
fn nan_from_the_right_hand_side_is_reported() {
    let r = integrate(NanAfterOne, 0.0, [0.0], 2.0, Options::new(1e-10, [1e-10]));
    assert!(matches!(r, Err(OdeError::NonFiniteState { t }) if (t - 1.0).abs() < 1e-6), "{r:?}");
}
