//! Physics tests of the model against independent references: the analytic Kepler solution,
//! the Jacobi integral, time reversibility, central finite differences, bisection, and
//! transfers solved independently with heyoka.

use crate::common::{CASE_A, CASE_B};
use moonhop_core::constants::{A_MOON, MU_EARTH, SECONDS_PER_DAY};
use moonhop_core::dynamics::SunEarth;
use moonhop_core::frames::{self, Frame};
use moonhop_core::globe::{decompose_arrival, moon_se_rot};
use moonhop_core::jacobi::{jacobi, jacobi_reduced};
use moonhop_core::propagate::{self, EventConfig, Stop};
use moonhop_core::{CoreError, Departure, Subscript, Tolerances};
use moonhop_ode::{integrate, Options};

/// Miss distance allowed for the reference transfers, km.
const MISS_TOL_KM: f64 = 1e-3;
/// Relative drift of the (reduced) Jacobi integral allowed over 200 days.
const JACOBI_REL_TOL: f64 = 1e-10;

fn tol() -> Tolerances {
    Tolerances::default()
}

fn miss(case: &crate::common::Case) -> (f64, usize) {
    let d = case.departure();
    let (s, stats) = propagate::final_state(&d.state_se_rot(), case.tof_s(), &tol()).unwrap();
    let m = moon_se_rot(d.theta0_rad, case.tof_s());
    ((s[0] - m[0]).hypot(s[1] - m[1]), stats.accepted)
}

#[test]
fn val_heyoka_reference_transfers_end_at_the_moon() {
    for case in [&CASE_A, &CASE_B] {
        let (m, steps) = miss(case);
        eprintln!("miss {m:.3e} km in {steps} steps");
        assert!(m < MISS_TOL_KM, "miss {m} km");
    }
}

/// Position on a Kepler ellipse after `t` seconds, by Kepler's equation.
fn kepler_exact(mu: f64, s0: [f64; 4], t: f64) -> [f64; 2] {
    let r0 = s0[0].hypot(s0[1]);
    let v2 = s0[2] * s0[2] + s0[3] * s0[3];
    let a = 1.0 / (2.0 / r0 - v2 / mu);
    let h = s0[0] * s0[3] - s0[1] * s0[2];
    let ex = (s0[3] * h) / mu - s0[0] / r0;
    let ey = (-s0[2] * h) / mu - s0[1] / r0;
    let e = ex.hypot(ey);
    let argp = ey.atan2(ex);
    let nu0 = s0[1].atan2(s0[0]) - argp;
    let e_anom0 = 2.0 * ((1.0 - e).sqrt() * (nu0 / 2.0).sin()).atan2((1.0 + e).sqrt() * (nu0 / 2.0).cos());
    let n = (mu / (a * a * a)).sqrt();
    let m = e_anom0 - e * e_anom0.sin() + n * t;
    let mut ea = m;
    for _ in 0..50 {
        ea -= (ea - e * ea.sin() - m) / (1.0 - e * ea.cos());
    }
    let (xp, yp) = (a * (ea.cos() - e), a * (1.0 - e * e).sqrt() * ea.sin());
    let (sw, cw) = argp.sin_cos();
    [cw * xp - sw * yp, sw * xp + cw * yp]
}

#[test]
fn kepler_two_body_matches_analytic_solution() {
    // An eccentric lunar-distance orbit (perigee ~ 10,000 km), ten revolutions.
    let s0 = [A_MOON, 0.0, 0.0, 0.3];
    let t = 60.0 * SECONDS_PER_DAY;
    let (s, _) = integrate(SunEarth::two_body(), 0.0, s0, t, tol().options()).unwrap();
    let ex = kepler_exact(MU_EARTH, s0, t);
    let err = (s[0] - ex[0]).hypot(s[1] - ex[1]);
    assert!(err < 1e-3, "position error {err} km");
}

#[test]
fn jacobi_conserved_over_200_days() {
    let t_end = 200.0 * SECONDS_PER_DAY;
    for case in [&CASE_A, &CASE_B] {
        let d = case.departure();
        let y0 = d.state_se_rot();
        let times: Vec<f64> = (0..=400).map(|k| t_end * k as f64 / 400.0).collect();
        let (states, _) = propagate::sample(&y0, &times, &tol()).unwrap();
        let c0 = jacobi_reduced(&y0);
        let worst = states.iter().map(|s| (jacobi_reduced(s) - c0).abs()).fold(0.0, f64::max);
        let rmin = states.iter().map(|s| s[0].hypot(s[1])).fold(f64::INFINITY, f64::min);
        eprintln!("C = {c0:.6}, worst drift {worst:.2e}, sampled r_min {rmin:.0} km");
        assert!(worst / c0.abs() < JACOBI_REL_TOL, "relative drift {}", worst / c0.abs());
        // The full constant differs by 2 muS/aS only.
        assert!((jacobi(&y0) - c0 - 2.0 * moonhop_core::constants::MU_SUN / moonhop_core::constants::A_SUN).abs() < 1e-9);
    }
}

#[test]
fn jacobi_formula_matches_direct_evaluation() {
    // The cancellation-free form against the textbook expression in extended precision terms:
    // differences of the direct form are dominated by its own round-off (~2e-13 of 1774).
    let s = CASE_B.departure().state_se_rot();
    let (x, y) = (s[0], s[1]);
    let w = moonhop_core::constants::w_sun();
    let a = moonhop_core::constants::A_SUN;
    let mu_s = moonhop_core::constants::MU_SUN;
    let direct = w * w * (x * x + y * y) + 2.0 * MU_EARTH / x.hypot(y) + 2.0 * mu_s / (x + a).hypot(y)
        + 2.0 * mu_s * x / (a * a)
        - (s[2] * s[2] + s[3] * s[3]);
    assert!((jacobi(&s) - direct).abs() < 1e-9, "{} vs {direct}", jacobi(&s));
}

#[test]
fn forward_backward_reversibility() {
    for case in [&CASE_A, &CASE_B] {
        let y0 = case.departure().state_se_rot();
        let (y1, _) = propagate::final_state(&y0, case.tof_s(), &tol()).unwrap();
        let (y2, _) = propagate::final_state(&y1, -case.tof_s(), &tol()).unwrap();
        let dr = (y2[0] - y0[0]).hypot(y2[1] - y0[1]);
        let dv = (y2[2] - y0[2]).hypot(y2[3] - y0[3]);
        assert!(dr < 2e-3 && dv < 1e-8, "dr {dr} km, dv {dv} km/s");
    }
}

#[test]
fn stm_matches_central_differences() {
    for case in [&CASE_A, &CASE_B] {
        let y0 = case.departure().state_se_rot();
        let t = case.tof_s();
        let tight = Tolerances { rtol: 1e-13, atol_km: 1e-8, atol_kms: 1e-14, ..tol() };
        let (_, phi, _) = propagate::final_state_stm(&y0, t, &tight).unwrap();
        let steps = [1.0, 1.0, 1e-6, 1e-6];
        for j in 0..4 {
            let mut yp = y0;
            let mut ym = y0;
            yp[j] += steps[j];
            ym[j] -= steps[j];
            let (sp, _) = propagate::final_state(&yp, t, &tight).unwrap();
            let (sm, _) = propagate::final_state(&ym, t, &tight).unwrap();
            let col: Vec<f64> = (0..4).map(|i| (sp[i] - sm[i]) / (2.0 * steps[j])).collect();
            let norm = col.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = (0..4).map(|i| (col[i] - phi[i][j]).powi(2)).sum::<f64>().sqrt();
            eprintln!("column {j}: relative error {:.2e}", err / norm);
            assert!(err / norm < 1e-6, "column {j}: relative error {}", err / norm);
        }
    }
}

#[test]
fn stm_frame_conversion_matches_differences_in_eci() {
    let case = &CASE_A;
    let t = 20.0 * SECONDS_PER_DAY;
    let e0 = case.departure().state_eci();
    let y0 = frames::eci_to_se_rot(0.0, &e0);
    let (_, phi, _) = propagate::final_state_stm(&y0, t, &tol()).unwrap();
    let phi_eci = frames::stm_se_rot_to_eci(t, &phi);
    let h = [1e-2, 1e-2, 1e-8, 1e-8];
    for j in 0..4 {
        let f = |sign: f64| {
            let mut e = e0;
            e[j] += sign * h[j];
            let (s, _) = propagate::final_state(&frames::eci_to_se_rot(0.0, &e), t, &tol()).unwrap();
            frames::se_rot_to_eci(t, &s)
        };
        let (p, m) = (f(1.0), f(-1.0));
        let col: Vec<f64> = (0..4).map(|i| (p[i] - m[i]) / (2.0 * h[j])).collect();
        let norm = col.iter().map(|v| v * v).sum::<f64>().sqrt();
        let err = (0..4).map(|i| (col[i] - phi_eci[i][j]).powi(2)).sum::<f64>().sqrt();
        assert!(err / norm < 1e-6, "column {j}: {}", err / norm);
    }
}

#[test]
fn frame_round_trips() {
    let e = CASE_B.departure().state_eci();
    for t in [0.0, 1e6, 5e6] {
        let back = frames::se_rot_to_eci(t, &frames::eci_to_se_rot(t, &e));
        for i in 0..4 {
            assert!((back[i] - e[i]).abs() <= 1e-12 * e[i].abs().max(1.0));
        }
    }
    // In moon-rot the Moon sits on +x at every time.
    let theta0 = 1.0;
    for t in [0.0, 3e5, 2e6] {
        let m = moon_se_rot(theta0, t);
        let mr = frames::se_rot_to(Frame::MoonRot, theta0, t, &m);
        assert!((mr[0] - A_MOON).abs() < 1e-8 && mr[1].abs() < 1e-8, "{mr:?}");
        assert!(mr[2].abs() < 1e-12 && mr[3].abs() < 1e-12, "{mr:?}");
    }
}

#[test]
fn departure_arrival_decomposition_round_trip() {
    for sub in Subscript::BOTH {
        for lat_deg in [-89.0, -33.0, 0.0, 12.5, 75.0] {
            for theta0_deg in [0.0, 60.0, 200.0] {
                let d = Departure::new(0.9, f64::to_radians(theta0_deg), sub, f64::to_radians(lat_deg)).unwrap();
                let a = decompose_arrival(d.theta0_rad, 0.0, &d.state_eci());
                assert_eq!(a.subscript, sub);
                assert!((a.vinf_kms - 0.9).abs() < 1e-12);
                assert!((a.lat_rad.to_degrees() - lat_deg).abs() < 1e-9, "{} vs {lat_deg}", a.lat_rad.to_degrees());
            }
        }
    }
}

#[test]
fn dstate_dlat_matches_central_difference() {
    let d = CASE_B.departure();
    let h = 1e-6;
    let p = d.with_lat(d.lat_rad + h).state_se_rot();
    let m = d.with_lat(d.lat_rad - h).state_se_rot();
    let g = d.dstate_dlat();
    for i in 0..4 {
        assert!(((p[i] - m[i]) / (2.0 * h) - g[i]).abs() < 1e-8, "{i}");
    }
}

/// Finds the times where |r| = aM by sampling every `dt` and bisecting each sign change with
/// fresh propagations from the start (no dense output of the stepper involved).
fn crossings_by_bisection(y0: &[f64; 4], t_end: f64, dt: f64) -> Vec<(f64, bool)> {
    let g = |t: f64| {
        let (s, _) = propagate::final_state(y0, t, &tol()).unwrap();
        s[0].hypot(s[1]) - A_MOON
    };
    let n = (t_end / dt) as usize;
    let times: Vec<f64> = (1..=n).map(|k| k as f64 * dt).collect();
    let (states, _) = propagate::sample(y0, &times, &tol()).unwrap();
    let vals: Vec<f64> = states.iter().map(|s| s[0].hypot(s[1]) - A_MOON).collect();
    let mut out = Vec::new();
    for k in 1..n {
        if vals[k - 1].signum() != vals[k].signum() {
            let (mut a, mut b) = (times[k - 1], times[k]);
            let ga = vals[k - 1];
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if g(m).signum() == ga.signum() {
                    a = m;
                } else {
                    b = m;
                }
            }
            out.push((0.5 * (a + b), vals[k] > 0.0));
        }
    }
    out
}

#[test]
fn crossing_events_match_bisection() {
    for case in [&CASE_A, &CASE_B] {
        let d = case.departure();
        let y0 = d.state_se_rot();
        let t_end = case.tof_s() - 0.5 * SECONDS_PER_DAY;
        let log = propagate::propagate_events(&y0, d.theta0_rad, t_end, &tol(), &EventConfig::departure()).unwrap();
        let reference = crossings_by_bisection(&y0, t_end, 0.02 * SECONDS_PER_DAY);
        assert_eq!(log.crossings.len(), reference.len(), "{:?} vs {reference:?}", log.crossings);
        for (c, (t, out)) in log.crossings.iter().zip(&reference) {
            assert_eq!(c.outward, *out);
            assert!((c.t_s - t).abs() < 1e-6, "crossing at {} vs {t} s", c.t_s);
        }
        assert_eq!(log.stop, Stop::End);
    }
}

#[test]
fn events_of_transfer_b_show_perigees_near_10600_km() {
    let d = CASE_B.departure();
    let log = propagate::propagate_events(&d.state_se_rot(), d.theta0_rad, CASE_B.tof_s(), &tol(), &EventConfig::departure())
        .unwrap();
    let perigees: Vec<f64> = log.apsides.iter().filter(|a| a.perigee).map(|a| a.r_km).collect();
    eprintln!("perigees {perigees:?}");
    assert!(!perigees.is_empty());
    let rmin = perigees.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(rmin > 9_000.0 && rmin < 12_000.0, "{rmin}");
    // The last closest approach is the arrival itself.
    let last = log.approaches.last().unwrap();
    assert!(last.dist_km < 1.0 && (last.t_s - CASE_B.tof_s()).abs() < 60.0, "{last:?}");
}

#[test]
fn earth_impact_is_reported_not_followed() {
    // Straight down: a departure at lat -90 leaves against the Moon's motion at 1.0 km/s,
    // which leaves almost no angular momentum: the spacecraft falls onto the Earth.
    let d = Departure::new(1.0, 0.0, Subscript::Inward, -std::f64::consts::FRAC_PI_2 + 0.02).unwrap();
    let log = propagate::propagate_events(&d.state_se_rot(), 0.0, 30.0 * SECONDS_PER_DAY, &tol(), &EventConfig::departure())
        .unwrap();
    match log.stop {
        Stop::EarthImpact { t_s, r_km } => {
            assert!(r_km < moonhop_core::constants::R_EARTH + 100.0);
            assert!(t_s < 10.0 * SECONDS_PER_DAY);
        }
        Stop::End => panic!("expected an impact, perigees {:?}", log.apsides),
    }
}

#[test]
fn bad_inputs_are_errors() {
    assert!(matches!(Departure::new(0.0, 0.0, Subscript::Inward, 0.0), Err(CoreError::InvalidInput { name: "vinf_kms", .. })));
    assert!(matches!(Departure::new(f64::NAN, 0.0, Subscript::Inward, 0.0), Err(CoreError::InvalidInput { .. })));
    assert!(matches!(Departure::new(1.0, f64::INFINITY, Subscript::Inward, 0.0), Err(CoreError::InvalidInput { .. })));
    assert!(matches!(Departure::new(1.0, 0.0, Subscript::Inward, 1.6), Err(CoreError::InvalidInput { name: "lat_deg", .. })));
    assert!(matches!(Subscript::parse("x"), Err(CoreError::UnknownSubscript(_))));
    assert!(matches!(Frame::parse("icrf"), Err(CoreError::UnknownFrame(_))));
    let y0 = CASE_A.departure().state_se_rot();
    let bad = Tolerances { rtol: -1.0, ..tol() };
    assert!(matches!(propagate::final_state(&y0, 1e6, &bad), Err(CoreError::InvalidInput { name: "rtol", .. })));
    let bad = Tolerances { atol_km: 0.0, ..tol() };
    assert!(matches!(propagate::final_state(&y0, 1e6, &bad), Err(CoreError::InvalidInput { name: "atol_km", .. })));
    let bad = Tolerances { max_steps: 3, ..tol() };
    assert!(matches!(propagate::final_state(&y0, 1e7, &bad), Err(CoreError::Integration(moonhop_ode::OdeError::MaxStepsExceeded { .. }))));
    assert!(matches!(propagate::final_state(&y0, f64::NAN, &tol()), Err(CoreError::InvalidInput { .. })));
    assert!(matches!(propagate::sample(&y0, &[2.0, 1.0], &tol()), Err(CoreError::InvalidInput { name: "times", .. })));
    assert!(matches!(propagate::sample(&y0, &[-1.0], &tol()), Err(CoreError::InvalidInput { .. })));
    assert!(matches!(
        propagate::propagate_events(&y0, 0.0, -1.0, &tol(), &EventConfig::departure()),
        Err(CoreError::InvalidInput { name: "t_end", .. })
    ));
    let o: Options<4> = Options::new(1e-9, [1e-9; 4]);
    assert!(o.validate().is_ok());
}

#[test]
fn propagations_longer_than_max_tof_are_bad_input() {
    use moonhop_core::propagate::{MAX_TOF_DAYS, MAX_TOF_S, check_tof_s, tof_s_from_days};
    // The bound: 2^30 s, the last power of two at which Brent's final bracket on an event
    // time, 4 eps t + EVENT_TIME_TOL_S, is within the promised 1e-6 s.
    assert_eq!(MAX_TOF_S, 2f64.powi(30));
    assert!(4.0 * f64::EPSILON * MAX_TOF_S + propagate::EVENT_TIME_TOL_S < 1e-6);
    assert!(4.0 * f64::EPSILON * 2.0 * MAX_TOF_S + propagate::EVENT_TIME_TOL_S > 1e-6);
    assert_eq!(MAX_TOF_DAYS * SECONDS_PER_DAY, MAX_TOF_S);
    fn too_long<T>(r: Result<T, CoreError>) -> String {
        let e = r.err().expect("refused");
        assert!(e.is_input_error(), "{e}");
        let text = e.to_string();
        // The message names the bound, in days as written at the edges.
        assert!(text.contains(&format!("{MAX_TOF_DAYS:.2} days")) && text.contains("2^30 s"), "{text}");
        text
    }
    let y0 = CASE_A.departure().state_se_rot();
    for t in [MAX_TOF_S * (1.0 + f64::EPSILON), -1.5 * MAX_TOF_S, 1e300 * SECONDS_PER_DAY] {
        too_long(check_tof_s(t));
        too_long(propagate::final_state(&y0, t, &tol()));
        too_long(propagate::final_state_stm(&y0, t, &tol()));
        too_long(propagate::final_eci(&CASE_A.departure(), t, false, &tol()));
        if t > 0.0 {
            too_long(propagate::sample(&y0, &[0.0, t], &tol()));
            too_long(propagate::sample_stm(&y0, &[t], &tol()));
            too_long(propagate::propagate_events(&y0, 0.0, t, &tol(), &EventConfig::departure()));
        }
    }
    // At the edges: days, named `tof_days` (the CLI's `--tof-days`, Python's `tof_days`).
    let e = too_long(tof_s_from_days(1e300));
    assert!(e.starts_with("invalid tof_days = "), "{e}");
    assert!(matches!(tof_s_from_days(0.0), Err(CoreError::InvalidInput { name: "tof_days", .. })));
    assert!(matches!(tof_s_from_days(f64::NAN), Err(CoreError::InvalidInput { name: "tof_days", .. })));
    assert_eq!(tof_s_from_days(MAX_TOF_DAYS).unwrap(), MAX_TOF_S);
    assert_eq!(tof_s_from_days(2.5).unwrap(), 2.5 * SECONDS_PER_DAY);
    // The bound itself propagates (transfer (a) escapes to the Sun: a thousand steps or so).
    let (_, stats) = propagate::final_state(&y0, MAX_TOF_S, &tol()).unwrap();
    assert!(stats.accepted < 5_000, "{} steps", stats.accepted);
}

#[test]
fn val_heyoka_final_eci_ends_at_the_moon_in_both_frames() {
    for case in [&CASE_A, &CASE_B] {
        let d = case.departure();
        let end = propagate::final_eci(&d, case.tof_s(), false, &tol()).unwrap();
        assert!(end.miss_km < MISS_TOL_KM, "miss {} km", end.miss_km);
        let (y, stats) = propagate::final_state(&d.state_se_rot(), case.tof_s(), &tol()).unwrap();
        let se_rot = moonhop_core::globe::miss_se_rot_km(d.theta0_rad, case.tof_s(), &y);
        // The same point seen in two frames: equal to rounding of ~4e5 km coordinates.
        assert!((se_rot - end.miss_km).abs() < 1e-6, "{se_rot} vs {}", end.miss_km);
        assert_eq!(end.steps, stats.accepted);
        assert!(end.stm.is_none());
        let with_stm = propagate::final_eci(&d, case.tof_s(), true, &tol()).unwrap();
        assert_eq!(with_stm.state, end.state, "the STM follows the state's steps");
        assert!(with_stm.stm.is_some());
    }
}

#[test]
fn errors_are_classified_input_integration_or_internal() {
    use moonhop_core::ErrorKind;
    use moonhop_ode::OdeError;
    let input = [
        CoreError::InvalidInput { name: "vinf_kms", value: -1.0, reason: "r" },
        CoreError::UnknownSubscript("x".into()),
        CoreError::UnknownFrame("y".into()),
        Departure::new(1.0, 0.0, Subscript::Inward, 0.0)
            .map(|d| propagate::final_state(&d.state_se_rot(), 1.0, &Tolerances { rtol: -1.0, ..tol() }))
            .unwrap()
            .unwrap_err(),
    ];
    for e in &input {
        assert_eq!(e.kind(), ErrorKind::Input, "{e}");
        assert!(e.is_input_error());
    }
    let budget = CoreError::Integration(OdeError::MaxStepsExceeded { t: 1.0, max_steps: 5 });
    assert_eq!(budget.kind(), ErrorKind::Integration);
    assert!(!budget.is_input_error());
    let tiny = CoreError::Integration(OdeError::StepSizeTooSmall { t: 1.0, h: 1e-300 });
    assert_eq!(tiny.kind(), ErrorKind::Integration);
    let outside = CoreError::Integration(OdeError::OutsideStep { t: 3.0, t_lo: 0.0, t_hi: 1.0 });
    assert_eq!(outside.kind(), ErrorKind::Internal);
}
