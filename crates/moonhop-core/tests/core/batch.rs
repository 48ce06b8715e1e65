//! Tests of the batched final states: agreement with the scalar path (itself validated
//! against scipy and heyoka), the Jacobi integral per lane, reversibility, per-entry errors.

use crate::common::{CASE_A, CASE_B};
use moonhop_core::batch::{SunEarthLanes, final_states, final_states_from, final_states_stm_with, final_states_tangents_with, final_states_with};
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::dynamics::SunEarth;
use moonhop_core::jacobi::jacobi_reduced;
use moonhop_core::propagate::{EventConfig, final_state, final_state_stm, propagate_events};
use moonhop_core::{CoreError, Departure, Subscript, Tolerances};
use moonhop_ode::batch::{BatchSystem, Fused, Isa, Unfused};
use moonhop_ode::{OdeError, OdeSystem};

/// Final-position agreement required between the batched and the scalar path, km.
const AGREE_KM: f64 = 1e-6;
/// Relative drift of the reduced Jacobi integral allowed per lane.
const JACOBI_REL_TOL: f64 = 1e-10;
/// Relative agreement of the lane right-hand side with the scalar one.
const RHS_REL_TOL: f64 = 1e-14;

fn isas() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2Fma, Isa::Avx512].into_iter().filter(|i| i.is_available()).collect()
}

fn pos_diff(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn lane_right_hand_side_matches_scalar_model() {
    // States from the Earth's surface to beyond the Hill sphere, on both sides of the Earth.
    let mut y = [[0.0; 8]; 4];
    let radii = [6_500.0, 10_600.0, 60_000.0, 384_400.0, 1.0e6, 1.6e6, 3.7e6, 2.0e5];
    for (l, r) in radii.iter().enumerate() {
        let a = 0.7 + 0.9 * l as f64;
        y[0][l] = r * a.cos();
        y[1][l] = r * a.sin();
        y[2][l] = 0.3 - 0.1 * l as f64;
        y[3][l] = 1.1 + 0.05 * l as f64;
    }
    let lanes = SunEarthLanes::new();
    let mut d_fused = [[0.0; 8]; 4];
    let mut d_plain = [[0.0; 8]; 4];
    lanes.rhs_lanes::<Fused, 8>(&[0.0; 8], &y, &mut d_fused);
    lanes.rhs_lanes::<Unfused, 8>(&[0.0; 8], &y, &mut d_plain);
    for l in 0..8 {
        let s = [y[0][l], y[1][l], y[2][l], y[3][l]];
        let mut d = [0.0; 4];
        SunEarth::new().rhs(0.0, &s, &mut d);
        for dl in [&d_fused, &d_plain] {
            for i in 0..4 {
                let rel = (dl[i][l] - d[i]).abs() / d[i].abs().max(1e-300);
                assert!(rel < RHS_REL_TOL, "lane {l} component {i}: {} vs {}", dl[i][l], d[i]);
            }
        }
    }
}

#[test]
fn benchmark_transfers_agree_with_scalar_path() {
    let tol = Tolerances::default();
    let deps = [CASE_A.departure(), CASE_B.departure()];
    let tofs = [CASE_A.tof_s(), CASE_B.tof_s()];
    for isa in isas() {
        let y0s: Vec<[f64; 4]> = deps.iter().map(Departure::state_se_rot).collect();
        let out = final_states_with(isa, &y0s, &tofs, &tol).unwrap();
        for k in 0..2 {
            let (ys, ss) = final_state(&y0s[k], tofs[k], &tol).unwrap();
            let (yb, sb) = out[k].as_ref().unwrap();
            let d = pos_diff(&ys, yb);
            eprintln!("{isa:?} transfer {k}: |batch - scalar| = {d:.2e} km, steps {} vs {}", sb.accepted, ss.accepted);
            assert!(d < AGREE_KM, "{isa:?} transfer {k}: {d} km");
            assert_eq!(sb.accepted, ss.accepted);
        }
    }
    // The convenience form from departures gives the same answer.
    let a = final_states_from(&deps, &tofs, &tol).unwrap();
    let b = final_states(&deps.map(|d| d.state_se_rot()), &tofs, &tol).unwrap();
    assert_eq!(a, b);
}

/// Varied latitudes, both departures and TOFs from 10 to 120 d, with transfer (b) (perigees at
/// ~10,600 km) among them; 21 entries, not a multiple of any lane count. Entries whose scalar
/// propagation passes below 9,000 km are left out of the comparison: close Earth passes amplify
/// rounding differences chaotically, which says nothing about either path.
#[test]
fn varied_batch_agrees_with_scalar_path_and_conserves_jacobi() {
    let tol = Tolerances::default();
    let mut deps = vec![CASE_B.departure()];
    let mut tofs = vec![CASE_B.tof_s()];
    for k in 0..20 {
        let sub = if k % 2 == 0 { Subscript::Outward } else { Subscript::Inward };
        let lat = (-80.0 + 8.0 * k as f64).to_radians();
        deps.push(Departure::new(0.6 + 0.05 * k as f64, (17.0 * k as f64).to_radians(), sub, lat).unwrap());
        tofs.push((10.0 + 5.5 * k as f64) * SECONDS_PER_DAY);
    }
    let y0s: Vec<[f64; 4]> = deps.iter().map(Departure::state_se_rot).collect();
    let mut compared = 0;
    let mut close_pass_compared = false;
    for isa in isas() {
        let out = final_states_with(isa, &y0s, &tofs, &tol).unwrap();
        assert_eq!(out.len(), 21);
        for k in 0..y0s.len() {
            let log = propagate_events(&y0s[k], deps[k].theta0_rad, tofs[k], &tol, &EventConfig::departure()).unwrap();
            let perigee = log.apsides.iter().filter(|a| a.perigee).map(|a| a.r_km).fold(f64::INFINITY, f64::min);
            let scalar = final_state(&y0s[k], tofs[k], &tol);
            let (yb, _) = out[k].as_ref().unwrap();
            // Jacobi integral conserved per lane (independent of the scalar path).
            let c0 = jacobi_reduced(&y0s[k]);
            let drift = (jacobi_reduced(yb) - c0).abs() / c0.abs();
            assert!(drift < JACOBI_REL_TOL, "{isa:?} entry {k}: Jacobi drift {drift:.2e}");
            if perigee < 9_000.0 {
                continue;
            }
            let (ys, _) = scalar.unwrap();
            let d = pos_diff(&ys, yb);
            assert!(d < AGREE_KM, "{isa:?} entry {k} (perigee {perigee:.0} km): {d:.2e} km");
            compared += 1;
            close_pass_compared |= perigee < 12_000.0;
        }
    }
    assert!(compared >= 15 * isas().len(), "only {compared} entries compared");
    assert!(close_pass_compared);
}

#[test]
fn forward_then_backward_returns_to_the_departure() {
    let tol = Tolerances::with_rtol(1e-13);
    let y0 = CASE_A.departure().state_se_rot();
    let fwd = final_states(&[y0; 3], &[CASE_A.tof_s(); 3], &tol).unwrap();
    let y1: Vec<[f64; 4]> = fwd.iter().map(|r| r.as_ref().unwrap().0).collect();
    let back = final_states(&y1, &[-CASE_A.tof_s(); 3], &tol).unwrap();
    for r in back {
        let d = pos_diff(&r.unwrap().0, &y0);
        assert!(d < 1e-3, "returned {d} km from the departure");
    }
}

#[test]
fn a_time_of_flight_beyond_max_tof_is_refused_per_entry() {
    use moonhop_core::propagate::MAX_TOF_S;
    let tol = Tolerances::default();
    let a = CASE_A.departure().state_se_rot();
    let tofs = [CASE_A.tof_s(), 2.0 * MAX_TOF_S, -2.0 * MAX_TOF_S, 1e300, CASE_A.tof_s()];
    let (ya, _) = final_state(&a, CASE_A.tof_s(), &tol).unwrap();
    for isa in isas() {
        let out = final_states_with(isa, &[a; 5], &tofs, &tol).unwrap();
        for k in [0, 4] {
            assert!(pos_diff(&out[k].as_ref().unwrap().0, &ya) < AGREE_KM, "{isa:?} entry {k}");
        }
        for k in 1..4 {
            match &out[k] {
                Err(e @ CoreError::InvalidInput { name: "tof", value, .. }) => {
                    assert_eq!(*value, tofs[k]);
                    assert!(e.to_string().contains("2^30 s"), "{e}");
                }
                other => panic!("{isa:?} entry {k}: {other:?}"),
            }
        }
    }
    let th = [0.0; 5];
    let logs = moonhop_core::batch::propagate_events_many(&[a; 5], &th, &tofs, &tol, &EventConfig::departure()).unwrap();
    assert!(logs[0].is_ok() && logs[4].is_ok());
    assert!(matches!(logs[1], Err(CoreError::InvalidInput { name: "tof", .. })), "{:?}", logs[1]);
    assert!(matches!(logs[3], Err(CoreError::InvalidInput { name: "tof", .. })), "{:?}", logs[3]);
    assert!(matches!(logs[2], Err(CoreError::InvalidInput { name: "t_end", .. })), "{:?}", logs[2]);
}

#[test]
fn a_failing_entry_leaves_the_others_intact() {
    // Transfer (a) takes 63 steps, (b) 407: a budget of 100 stops (b) only.
    let tol = Tolerances { max_steps: 100, ..Tolerances::default() };
    let a = CASE_A.departure().state_se_rot();
    let b = CASE_B.departure().state_se_rot();
    let y0s = [a, b, a, [f64::NAN, 0.0, 0.0, 1.0], a, b, a, a, a, a];
    let tofs = [
        CASE_A.tof_s(),
        CASE_B.tof_s(),
        CASE_A.tof_s(),
        1e6,
        f64::INFINITY,
        CASE_B.tof_s(),
        0.0,
        -1e5,
        CASE_A.tof_s(),
        CASE_A.tof_s(),
    ];
    let (ya, _) = final_state(&a, CASE_A.tof_s(), &tol).unwrap();
    for isa in isas() {
        let out = final_states_with(isa, &y0s, &tofs, &tol).unwrap();
        for k in [0, 2, 8, 9] {
            let d = pos_diff(&out[k].as_ref().unwrap().0, &ya);
            assert!(d < AGREE_KM, "{isa:?} entry {k}: {d} km");
        }
        for k in [1, 5] {
            assert!(
                matches!(out[k], Err(CoreError::Integration(OdeError::MaxStepsExceeded { max_steps: 100, .. }))),
                "{isa:?} entry {k}: {:?}",
                out[k]
            );
        }
        assert!(matches!(out[3], Err(CoreError::Integration(OdeError::NonFiniteInitialState { index: 0, .. }))));
        assert!(matches!(out[4], Err(CoreError::InvalidInput { name: "tof", .. })));
        assert_eq!(out[6].as_ref().unwrap().0, a);
        let (ys, _) = final_state(&a, -1e5, &tol).unwrap();
        assert!(pos_diff(&out[7].as_ref().unwrap().0, &ys) < AGREE_KM);
    }
}

#[test]
fn whole_call_errors_and_empty_batch() {
    let tol = Tolerances::default();
    assert!(final_states(&[], &[], &tol).unwrap().is_empty());
    let y0 = CASE_A.departure().state_se_rot();
    assert!(matches!(final_states(&[y0], &[], &tol), Err(CoreError::InvalidInput { name: "tofs_s.len", .. })));
    let bad = Tolerances { rtol: 0.0, ..tol };
    assert!(matches!(final_states(&[y0], &[1.0], &bad), Err(CoreError::InvalidInput { name: "rtol", .. })));
    let bad = Tolerances { max_steps: 0, ..tol };
    assert!(matches!(final_states(&[y0], &[1.0], &bad), Err(CoreError::InvalidInput { name: "max_steps", .. })));
}

#[test]
fn chunks_cover_every_entry_once_in_order() {
    use moonhop_core::batch::{CHUNK, chunks};
    assert!(chunks(0).is_empty());
    assert_eq!(chunks(1), [0..1]);
    assert_eq!(chunks(CHUNK), [0..CHUNK]);
    let c = chunks(2 * CHUNK + 7);
    assert_eq!(c, [0..CHUNK, CHUNK..2 * CHUNK, 2 * CHUNK..2 * CHUNK + 7]);
}

#[test]
fn batched_eci_ends_agree_with_the_scalar_path() {
    let deps: Vec<Departure> = (0..5)
        .map(|k| Departure::new(0.9 + 0.05 * k as f64, (20.0 * k as f64).to_radians(), Subscript::Outward, -0.2).unwrap())
        .collect();
    let tofs: Vec<f64> = (0..5).map(|k| (10.0 + 5.0 * k as f64) * SECONDS_PER_DAY).collect();
    let tol = Tolerances::default();
    let out = moonhop_core::batch::final_eci_from(&deps, &tofs, &tol).unwrap();
    for ((r, d), &t) in out.iter().zip(&deps).zip(&tofs) {
        let lane = r.as_ref().unwrap();
        let scalar = moonhop_core::propagate::final_eci(d, t, false, &tol).unwrap();
        // Integration accuracy, not bits (ARCHITECTURE "Batched propagation").
        assert!((lane.miss_km - scalar.miss_km).abs() < 1e-6, "{} vs {}", lane.miss_km, scalar.miss_km);
        assert!((lane.state[0] - scalar.state[0]).abs() < 1e-6);
    }
}

/// The batched STM against central differences of batched final states (a check independent
/// of either STM) and against the scalar STM, on transfers (a) and (b), every instruction set.
#[test]
fn batched_stm_matches_central_differences_and_the_scalar_stm() {
    let tol = Tolerances::with_rtol(1e-13);
    for case in [&CASE_A, &CASE_B] {
        let y0 = case.departure().state_se_rot();
        let t = case.tof_s();
        let (_, phi_scalar, _) = final_state_stm(&y0, t, &tol).unwrap();
        for isa in isas() {
            let (s, phi, st) = final_states_stm_with(isa, &[y0], &[t], &tol).unwrap().remove(0).unwrap();
            let (s4, st4) = final_states_with(isa, &[y0], &[t], &tol).unwrap().remove(0).unwrap();
            assert_eq!(st.accepted, st4.accepted, "the STM follows the state's steps");
            assert!(pos_diff(&s, &s4) < 1e-9, "{isa:?}: state with STM {s:?} vs without {s4:?}");
            // Central differences: steps of 1 m and 1 mm/s.
            let hs = [1e-3, 1e-3, 1e-6, 1e-6];
            for (j, &h) in hs.iter().enumerate() {
                let (mut yp, mut ym) = (y0, y0);
                yp[j] += h;
                ym[j] -= h;
                let out = final_states_with(isa, &[yp, ym], &[t, t], &tol).unwrap();
                let (p, m) = (out[0].as_ref().unwrap().0, out[1].as_ref().unwrap().0);
                for i in 0..4 {
                    let fd = (p[i] - m[i]) / (2.0 * h);
                    let scale = (0..4).map(|k| phi_scalar[i][k].abs() * hs[k] / h).fold(fd.abs(), f64::max);
                    let e = (phi[i][j] - fd).abs() / scale;
                    assert!(e < 1e-5, "{isa:?} {}: dS{i}/dS{j} {} vs differences {fd} (rel {e:.1e})", case.tof_days, phi[i][j]);
                    let e = (phi[i][j] - phi_scalar[i][j]).abs() / scale;
                    assert!(e < 1e-7, "{isa:?}: dS{i}/dS{j} {} vs scalar {} (rel {e:.1e})", phi[i][j], phi_scalar[i][j]);
                }
            }
        }
    }
}

/// Lanes never mix: an entry's result is bit for bit the same alone, among others of every
/// length, at any position of the batch (what lets batches of any grouping stay deterministic).
#[test]
fn an_entry_gives_the_same_bits_alone_and_in_any_batch() {
    let tol = Tolerances::with_rtol(1e-13);
    let y0 = CASE_B.departure().state_se_rot();
    let t = CASE_B.tof_s();
    let others: Vec<([f64; 4], f64)> = (0..37)
        .map(|k| {
            let d = Departure::new(0.6 + 0.03 * k as f64, (11.0 * k as f64).to_radians(), Subscript::Outward, (-60.0 + 3.0 * k as f64).to_radians()).unwrap();
            (d.state_se_rot(), (5.0 + 3.0 * k as f64) * SECONDS_PER_DAY)
        })
        .collect();
    for isa in isas() {
        let alone = final_states_stm_with(isa, &[y0], &[t], &tol).unwrap().remove(0).unwrap();
        let alone4 = final_states_with(isa, &[y0], &[t], &tol).unwrap().remove(0).unwrap();
        for (n, at) in [(3, 0), (8, 7), (17, 9), (38, 37)] {
            let mut y0s: Vec<[f64; 4]> = others.iter().take(n - 1).map(|o| o.0).collect();
            let mut tofs: Vec<f64> = others.iter().take(n - 1).map(|o| o.1).collect();
            y0s.insert(at, y0);
            tofs.insert(at, t);
            let got = final_states_stm_with(isa, &y0s, &tofs, &tol).unwrap().remove(at).unwrap();
            assert_eq!(got.0, alone.0, "{isa:?}: batch of {n}, at {at}");
            assert_eq!(got.1, alone.1, "{isa:?}: batch of {n}, at {at}");
            let got4 = final_states_with(isa, &y0s, &tofs, &tol).unwrap().remove(at).unwrap();
            assert_eq!(got4.0, alone4.0, "{isa:?}: batch of {n}, at {at}");
        }
    }
}

/// The two propagated tangents equal the scalar STM times the directions.
#[test]
fn batched_tangents_are_the_stm_applied_to_the_directions() {
    let tol = Tolerances::with_rtol(1e-13);
    for case in [&CASE_A, &CASE_B] {
        let dep = case.departure();
        let y0 = dep.state_se_rot();
        let dirs = [dep.dstate_dlat(), [-y0[1], y0[0], -y0[3], y0[2]]];
        let (_, phi, _) = final_state_stm(&y0, case.tof_s(), &tol).unwrap();
        for isa in isas() {
            let (_, u, _) = final_states_tangents_with(isa, &[y0], &[dirs], &[case.tof_s()], &tol).unwrap().remove(0).unwrap();
            for k in 0..2 {
                let want: Vec<f64> = (0..4).map(|i| (0..4).map(|j| phi[i][j] * dirs[k][j]).sum()).collect();
                let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for i in 0..4 {
                    let e = (u[k][i] - want[i]).abs() / scale;
                    assert!(e < 1e-7, "{isa:?} tangent {k} component {i}: {} vs {} ({e:.1e})", u[k][i], want[i]);
                }
            }
        }
    }
}

/// Events found on the batched integrator's steps (in the regularised time of
/// `moonhop_core::sundman`) agree with the scalar physical-time propagation's: the same
/// crossings, apsides, approaches and stops, at the same times (to 1e-3 s), on varied departures
/// including Earth impacts. Approaches are compared within 1e6 km of the Moon: farther out, on
/// escape orbits, the Moon's motion makes distance minima and maxima that can fall inside one
/// step and be seen by one step sequence and not by the other (the build seeds from approaches
/// within 50,000 km).
#[test]
fn batched_events_agree_with_the_scalar_events() {
    let tol = Tolerances::with_rtol(1e-13);
    let mut y0s = vec![CASE_A.departure().state_se_rot(), CASE_B.departure().state_se_rot()];
    let mut th = vec![CASE_A.departure().theta0_rad, CASE_B.departure().theta0_rad];
    for k in 0..30 {
        let sub = if k % 2 == 0 { Subscript::Outward } else { Subscript::Inward };
        let d = Departure::new(0.5 + 0.05 * k as f64, (23.0 * k as f64).to_radians(), sub, (-85.0 + 5.7 * k as f64).to_radians()).unwrap();
        y0s.push(d.state_se_rot());
        th.push(d.theta0_rad);
    }
    let t_end = 150.0 * SECONDS_PER_DAY;
    // Impacts below 12,000 km: transfer (b), perigees at ~10,600 km, is one.
    let cfg = EventConfig { impact_radius_km: 12_000.0, ..EventConfig::departure() };
    let got = moonhop_core::batch::propagate_events_many(&y0s, &th, &vec![t_end; y0s.len()], &tol, &cfg).unwrap();
    let (mut impacts, mut events) = (0, 0);
    for (k, g) in got.iter().enumerate() {
        let want = propagate_events(&y0s[k], th[k], t_end, &tol, &cfg).unwrap();
        let g = g.as_ref().unwrap();
        let perigee = want.apsides.iter().filter(|a| a.perigee).map(|a| a.r_km).fold(f64::INFINITY, f64::min);
        if perigee < 9_000.0 && !matches!(want.stop, moonhop_core::propagate::Stop::EarthImpact { .. }) {
            continue; // close Earth passes amplify rounding chaotically (see above)
        }
        let times = |v: &[f64], w: &[f64], what: &str| {
            assert_eq!(v.len(), w.len(), "entry {k}: {what} {v:?} vs {w:?}");
            for (a, b) in v.iter().zip(w) {
                assert!((a - b).abs() < 1e-3, "entry {k}: {what} at {a} s vs {b} s");
            }
        };
        times(&g.crossings.iter().map(|c| c.t_s).collect::<Vec<_>>(), &want.crossings.iter().map(|c| c.t_s).collect::<Vec<_>>(), "crossings");
        times(&g.apsides.iter().map(|c| c.t_s).collect::<Vec<_>>(), &want.apsides.iter().map(|c| c.t_s).collect::<Vec<_>>(), "apsides");
        let near = |v: &[moonhop_core::propagate::Approach]| v.iter().filter(|a| a.dist_km < 1e6).cloned().collect::<Vec<_>>();
        let (ga, wa) = (near(&g.approaches), near(&want.approaches));
        times(&ga.iter().map(|c| c.t_s).collect::<Vec<_>>(), &wa.iter().map(|c| c.t_s).collect::<Vec<_>>(), "approaches");
        for (a, b) in ga.iter().zip(&wa) {
            assert!((a.dist_km - b.dist_km).abs() < 1e-3 && (a.b_km - b.b_km).abs() < 1e-3, "entry {k}: {a:?} vs {b:?}");
        }
        assert_eq!(std::mem::discriminant(&g.stop), std::mem::discriminant(&want.stop), "entry {k}");
        assert!((g.t_s - want.t_s).abs() < 1e-3, "entry {k}: stopped at {} vs {}", g.t_s, want.t_s);
        assert!(pos_diff(&g.state, &want.state) < 1e-3, "entry {k}: end {:?} vs {:?}", g.state, want.state);
        impacts += matches!(want.stop, moonhop_core::propagate::Stop::EarthImpact { .. }) as usize;
        events += want.crossings.len() + want.apsides.len() + wa.len();
    }
    assert!(impacts >= 1, "no Earth impact among the entries");
    assert!(events >= 300, "only {events} events compared");
}


/// The regularised propagations (`moonhop_core::sundman`, behind `final_states_tangents`) end
/// as accurately as physical time at the same tolerance, in fewer steps: 26 transfers of
/// 60–180 d, against the scalar physical-time propagation at rtol 1e-15.
#[test]
fn sundman_steps_and_accuracy() {
    use moonhop_core::propagate::final_state;
    let tol = Tolerances::with_rtol(1e-13);
    let tight = Tolerances::with_rtol(1e-15);
    let (mut reg, mut phys) = (vec![], vec![]);
    let (mut reg_steps, mut phys_steps) = (0, 0);
    for k in 0..60 {
        let sub = if k % 2 == 0 { Subscript::Outward } else { Subscript::Inward };
        let d = Departure::new(0.6 + 0.01 * k as f64, (23.0 * k as f64).to_radians(), sub, (-60.0 + 2.0 * k as f64).to_radians()).unwrap();
        let y0 = d.state_se_rot();
        let t = (60.0 + 2.0 * k as f64) * SECONDS_PER_DAY;
        let Ok((want, _)) = final_state(&y0, t, &tight) else { continue };
        if want[0].hypot(want[1]) > 2e6 {
            continue; // escaped: not a transfer
        }
        let p = final_states(&[y0], &[t], &tol).unwrap().remove(0).unwrap();
        let dirs = [d.dstate_dlat(), [0.0; 4]];
        let r = final_states_tangents_with(moonhop_ode::batch::Isa::detect(), &[y0], &[dirs], &[t], &tol).unwrap().remove(0).unwrap();
        phys.push(pos_diff(&p.0, &want));
        reg.push(pos_diff(&r.0, &want));
        phys_steps += p.1.accepted;
        reg_steps += r.2.accepted;
    }
    assert!(reg.len() >= 20, "only {} transfers", reg.len());
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (mr, mp) = (median(&mut reg), median(&mut phys));
    let worst = reg.last().copied().unwrap_or(f64::NAN);
    eprintln!("regularised: median {mr:.2e} km, max {worst:.2e} km, {reg_steps} steps; physical: median {mp:.2e} km, {phys_steps} steps");
    assert!(mr <= mp, "median end error {mr:.2e} km regularised vs {mp:.2e} km physical");
    assert!(worst < 5e-5, "worst end error {worst:.2e} km");
    assert!((reg_steps as f64) * 1.3 < phys_steps as f64, "{reg_steps} regularised steps vs {phys_steps} physical");
}
