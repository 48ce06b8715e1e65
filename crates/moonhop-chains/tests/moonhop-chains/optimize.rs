//! The chain optimiser on chains built by construction.
//!
//! A two-leg chain with an exactly ballistic solution: leg 0 is transfer (a) (v-infinity
//! 1.2 km/s, theta0 60 deg, `o`); leg 1 is a transfer found by a direct solve at leg 0's exact
//! arrival speed and phase whose departure vector leg 0's arrival can be bent into above
//! 100 km; the start encounter's incoming vector is leg 0's departure vector turned by 5 deg.
//! At `x* = (1.2, |a_0|)` both flybys are ballistic (total 0), so the optimum is known without
//! the optimiser: started off `x*` it must come back to it.

use moonhop_chains::flyby::{self, CaptureOrbit};
use moonhop_chains::leg::{Leg, solve_leg};
use moonhop_chains::optimize::{LegGuess, Problem, Settings, Start, Status, optimize};
use moonhop_chains::ChainError;
use moonhop_core::constants::{R_MOON, SECONDS_PER_DAY, w_synodic};
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::scan::{ScanConfig, solve};
use moonhop_families::{CorrectorConfig, Status as LegStatus};

const MIN_ALT_KM: f64 = 100.0;
/// Total impulse of a chain optimised onto its ballistic solution, km/s.
const BALLISTIC_DV_KMS: f64 = 1e-6;

fn corrector() -> CorrectorConfig {
    CorrectorConfig { miss_tol_km: 1e-6, tol: Tolerances::with_rtol(1e-12), ..CorrectorConfig::default() }
}

fn settings() -> Settings {
    Settings { corrector: corrector(), ..Settings::default() }
}

fn rotate(v: [f64; 2], ang: f64) -> [f64; 2] {
    let (s, c) = ang.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

struct Fixture {
    theta_start: f64,
    u: [f64; 2],
    legs: [Leg; 2],
}

fn fixture() -> Fixture {
    let c = corrector();
    let theta0 = 60f64.to_radians();
    let leg0 = solve_leg(Subscript::Outward, 1.2, theta0, -18.971629169184f64.to_radians(),
                         81.058874902232 * SECONDS_PER_DAY, &c).unwrap();
    let a0 = leg0.arrival_local;
    let v1 = a0[0].hypot(a0[1]);
    let theta1 = theta0 + w_synodic() * leg0.tof_s;
    let scan = ScanConfig { max_tof_days: 60.0, lat_step_deg: 0.2, corrector: c, ..ScanConfig::default() };
    let rp_min = R_MOON + MIN_ALT_KM;
    let mut pick = None;
    'outer: for sub in Subscript::BOTH {
        let found = solve(&Departure::new(v1, theta1, sub, 0.0).unwrap(), &scan).unwrap();
        for t in found.iter().filter(|t| t.status == LegStatus::Converged) {
            let leg = solve_leg(sub, v1, theta1, t.lat0_deg.to_radians(), t.tof_days * SECONDS_PER_DAY, &c).unwrap();
            let f = flyby::flyby(a0, leg.departure_local(), MIN_ALT_KM).unwrap();
            if f.feasible && f.bend_rad < 0.8 * flyby::max_bend_rad(v1, rp_min) {
                pick = Some(leg);
                break 'outer;
            }
        }
    }
    let leg1 = pick.expect("a second leg reachable by a ballistic flyby");
    Fixture { theta_start: theta0, u: rotate(leg0.departure_local(), 5f64.to_radians()), legs: [leg0, leg1] }
}

fn guess(l: &Leg, dv: f64) -> LegGuess {
    // Phases as a table holds them, in [0, 2 pi): the optimiser must take each to its turn.
    LegGuess { subscript: l.subscript, vinf_kms: l.vinf_kms + dv, theta0_rad: l.theta0_rad.rem_euclid(std::f64::consts::TAU), lat_rad: l.lat_rad, tof_s: l.tof_s }
}

fn problem(fx: &Fixture, dv: [f64; 2]) -> Problem {
    Problem {
        theta_start_rad: fx.theta_start,
        start: Start::Vector(fx.u),
        legs: vec![guess(&fx.legs[0], dv[0]), guess(&fx.legs[1], dv[1])],
        min_alt_km: MIN_ALT_KM,
        capture: None,
        min_final_vinf_kms: None,
        epoch_window_days: None,
    }
}

#[test]
fn ballistic_chain_optimises_to_zero_and_perturbed_chains_come_back() {
    let fx = fixture();
    let v_star = [fx.legs[0].vinf_kms, fx.legs[1].vinf_kms];
    // Leg 0 is sensitive (its TOF moves by ~18 d per km/s, so leg 1's phase by ~210 deg per
    // km/s): its speed is perturbed by thousandths of a km/s, leg 1's by hundredths.
    for dv in [[0.0, 0.0], [0.003, -0.03], [-0.004, 0.02], [0.0, 0.06]] {
        let sol = optimize(&problem(&fx, dv), &settings()).unwrap();
        assert_eq!(sol.status, Status::Converged, "start {dv:?}: {sol:?}");
        assert!(sol.total_dv_kms < BALLISTIC_DV_KMS, "start {dv:?}: total {} km/s", sol.total_dv_kms);
        for k in 0..2 {
            assert!((sol.legs[k].vinf_kms - v_star[k]).abs() < 1e-6, "start {dv:?}, leg {k}: {} vs {}", sol.legs[k].vinf_kms, v_star[k]);
        }
        // The merit never increases along accepted steps.
        assert!(sol.merit_history.windows(2).all(|w| w[1] <= w[0]), "{:?}", sol.merit_history);
        // Every flyby's impulse recomputed from its two vectors.
        for (k, f) in &sol.flybys {
            let vin = if *k == 0 { fx.u } else { sol.legs[k - 1].arrival_local };
            let again = flyby::powered_dv_kms(vin, sol.legs[*k].departure_local(), MIN_ALT_KM).unwrap();
            assert!((again - f.dv_kms).abs() < 1e-12);
        }
    }
}

#[test]
fn a_capture_burn_pulls_the_last_arrival_down() {
    // One leg from the start vector, plus a capture burn: the optimiser trades a powered
    // flyby at the start against a lower arrival speed. The result costs no more than the
    // ballistic start point, and the first-order optimality of a one-variable problem holds:
    // moving the departure speed either way raises the total.
    let fx = fixture();
    let orbit = CaptureOrbit::new(100.0, 10_000.0).unwrap();
    let mut p = problem(&fx, [0.0, 0.0]);
    p.legs.truncate(1);
    p.capture = Some(orbit);
    let s = settings();
    let sol = optimize(&p, &s).unwrap();
    assert_eq!(sol.status, Status::Converged, "{sol:?}");
    let a = fx.legs[0].arrival_local;
    let ballistic = orbit.dv_kms(a[0].hypot(a[1])).0;
    assert!(sol.total_dv_kms <= ballistic + 1e-9, "{} vs {}", sol.total_dv_kms, ballistic);
    let total_at = |v: f64| {
        let l = solve_leg(Subscript::Outward, v, fx.theta_start, sol.legs[0].lat_rad, sol.legs[0].tof_s, &s.corrector).unwrap();
        let fb = flyby::flyby(fx.u, l.departure_local(), MIN_ALT_KM).unwrap();
        let b = l.arrival_local;
        fb.dv_kms + orbit.dv_kms(b[0].hypot(b[1])).0
    };
    let v = sol.legs[0].vinf_kms;
    let best = total_at(v);
    assert!((best - sol.total_dv_kms).abs() < 1e-9);
    for h in [1e-3, -1e-3] {
        assert!(total_at(v + h) >= best - 1e-9, "moving by {h} lowers the total: {} < {best}", total_at(v + h));
    }
}

#[test]
fn an_escape_floor_is_met() {
    let fx = fixture();
    let a1 = fx.legs[1].arrival_local;
    let floor = a1[0].hypot(a1[1]) + 0.02;
    let mut p = problem(&fx, [0.0, 0.0]);
    p.min_final_vinf_kms = Some(floor);
    let sol = optimize(&p, &settings()).unwrap();
    assert!(matches!(sol.status, Status::Converged | Status::Infeasible), "{sol:?}");
    if sol.status == Status::Converged {
        let a = sol.legs[1].arrival_local;
        assert!(a[0].hypot(a[1]) >= floor - 1e-7);
    }
}

#[test]
fn outcomes_are_data_and_bad_input_is_an_error() {
    let fx = fixture();
    // Max iterations: one subproblem from a perturbed start.
    let s1 = Settings { max_iterations: 1, ..settings() };
    let sol = optimize(&problem(&fx, [0.03, -0.04]), &s1).unwrap();
    assert_eq!(sol.status, Status::MaxIterations);
    assert_eq!(sol.legs.len(), 2);
    // A leg whose guess is nowhere near a transfer: lost at the start point, with its status.
    let mut p = problem(&fx, [0.0, 0.0]);
    // 1,000 days: the corrector's 5-day steps cannot bring it back within its iterations.
    p.legs[1].tof_s = 1000.0 * SECONDS_PER_DAY;
    let sol = optimize(&p, &settings()).unwrap();
    assert_eq!(sol.status, Status::LegLost);
    assert_eq!(sol.lost_leg.map(|l| l.0), Some(1));
    assert_eq!(sol.legs.len(), 1);
    // An infeasible altitude: the start vector reversed needs a bend no flyby gives, and the
    // departure speed may only move by 0.01 km/s.
    let mut p = problem(&fx, [0.0, 0.0]);
    let d0 = fx.legs[0].departure_local();
    p.start = Start::Vector([-d0[0], -d0[1]]);
    p.legs.truncate(1);
    let narrow = Settings { vinf_min_kms: 1.19, vinf_max_kms: 1.21, ..settings() };
    let sol = optimize(&p, &narrow).unwrap();
    assert_eq!(sol.status, Status::Infeasible, "{sol:?}");
    assert!(sol.flybys[0].1.bend_excess_rad > 1.0 && !sol.flybys[0].1.feasible);
    // Bad input.
    let mut p = problem(&fx, [0.0, 0.0]);
    p.legs.clear();
    assert_eq!(optimize(&p, &settings()).unwrap_err(), ChainError::NoLegs);
    let mut p = problem(&fx, [0.0, 0.0]);
    p.min_alt_km = -1.0;
    assert!(optimize(&p, &settings()).is_err());
    let mut p = problem(&fx, [0.0, 0.0]);
    p.start = Start::Vector([f64::NAN, 0.0]);
    assert!(optimize(&p, &settings()).is_err());
    let mut p = problem(&fx, [0.0, 0.0]);
    p.legs[0].vinf_kms = 0.0;
    assert!(optimize(&p, &settings()).is_err());
}
