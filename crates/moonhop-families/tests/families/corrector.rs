//! Each corrector status is reachable, and converged results are true transfers.

use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::corrector::{CorrectorConfig, Status, correct};
use moonhop_families::transfer::describe;

const LAT_A: f64 = -18.971629169184;
const TOF_A: f64 = 81.058874902232;

fn dep(lat_deg: f64) -> Departure {
    Departure::new(1.2, 60f64.to_radians(), Subscript::Outward, lat_deg.to_radians()).unwrap()
}

#[test]
fn val_heyoka_converges_from_a_grid_seed_to_the_reference() {
    // A seed 0.03 deg and half a day off (a 0.05 deg grid cannot do better).
    let r = correct(&dep(LAT_A + 0.03), (TOF_A - 0.5) * SECONDS_PER_DAY, &CorrectorConfig::default());
    assert_eq!(r.status, Status::Converged, "{r:?}");
    assert!(r.miss_km < 1e-3);
    assert!((r.lat_rad.to_degrees() - LAT_A).abs() < 1e-6, "{}", r.lat_rad.to_degrees());
    assert!((r.tof_s / SECONDS_PER_DAY - TOF_A).abs() < 1e-6);
    assert!(r.iterations >= 1 && r.iterations <= 10);
}

#[test]
fn max_iterations_status() {
    let c = CorrectorConfig { max_iterations: 1, ..CorrectorConfig::default() };
    let r = correct(&dep(LAT_A + 0.03), (TOF_A - 0.5) * SECONDS_PER_DAY, &c);
    assert_eq!(r.status, Status::MaxIterations, "{r:?}");
}

#[test]
fn integration_failed_status() {
    let c = CorrectorConfig { tol: Tolerances { max_steps: 5, ..Tolerances::default() }, ..CorrectorConfig::default() };
    let r = correct(&dep(LAT_A), TOF_A * SECONDS_PER_DAY, &c);
    assert_eq!(r.status, Status::IntegrationFailed, "{r:?}");
}

#[test]
fn out_of_range_status_when_tof_bound_blocks_the_step() {
    // The solution sits half a day later than the guess; a bound 1 s after the guess forbids
    // every step (and every halving of it) towards it.
    let guess = (TOF_A - 0.5) * SECONDS_PER_DAY;
    let c = CorrectorConfig { max_tof_s: guess + 1.0, ..CorrectorConfig::default() };
    let r = correct(&dep(LAT_A), guess, &c);
    assert_eq!(r.status, Status::OutOfRange, "{r:?}");
}

#[test]
fn earth_impact_status_from_a_low_perigee() {
    let r = correct(&dep(LAT_A + 0.03), (TOF_A - 0.5) * SECONDS_PER_DAY, &CorrectorConfig::default());
    // Transfer (a) never comes closer than the lunar orbit; an impact radius beyond it flags it.
    let t = describe(&dep(0.0), &r, &Tolerances::default(), 400_000.0).unwrap();
    assert_eq!(t.status, Status::EarthImpact);
    let t = describe(&dep(0.0), &r, &Tolerances::default(), 6_478.137).unwrap();
    assert_eq!(t.status, Status::Converged);
    assert_eq!(t.name, "Coi");
    assert_eq!(t.revs, 0);
    assert!(t.apogee_km > 1.4e6 && t.apogee_km < 1.8e6, "{}", t.apogee_km);
}

#[test]
fn singular_status_where_the_family_has_ended() {
    // A Boi-like transfer at theta0 245.355 deg exists at v-infinity 0.58 km/s and ends (a fold
    // in v-infinity) near 0.579 km/s: at 0.57 km/s no transfer lies near the guess, Newton
    // stalls at a local minimum of the miss and no line-search step lowers it.
    let th = 245.35547978533734f64.to_radians();
    let at = |v: f64| Departure::new(v, th, Subscript::Outward, (-2.0285f64).to_radians()).unwrap();
    let cfg = CorrectorConfig { miss_tol_km: 1e-4, tol: Tolerances::with_rtol(1e-13), ..CorrectorConfig::default() };
    let ok = correct(&at(0.58), 48.43 * SECONDS_PER_DAY, &cfg);
    assert_eq!(ok.status, Status::Converged, "{ok:?}");
    let r = correct(&at(0.57), 48.43 * SECONDS_PER_DAY, &cfg);
    assert_eq!(r.status, Status::Singular, "{r:?}");
    assert!(r.miss_km > 100.0, "{r:?}");
}

#[test]
fn a_guess_continued_in_vinf_is_a_transfer_at_the_new_level() {
    use moonhop_core::constants::R_EARTH;
    use moonhop_families::vinf::{Guess, correct_all};
    let cfg = CorrectorConfig { miss_tol_km: 1e-4, ..CorrectorConfig::default() };
    let g = |to: f64| Guess { dep: dep(LAT_A + 0.03), tof_s: (TOF_A - 0.5) * SECONDS_PER_DAY, vinf_to_kms: to };
    let out = correct_all(&[g(1.2), g(1.23), g(1.17)], &cfg, 0.02, R_EARTH + 100.0);
    assert_eq!(out[0].steps, 0);
    assert!((out[0].transfer.lat0_deg - LAT_A).abs() < 1e-6);
    for (o, v) in out.iter().zip([1.2, 1.23, 1.17]) {
        let t = &o.transfer;
        assert_eq!(t.status, Status::Converged, "{t:?}");
        assert_eq!(t.vinf_kms, v);
        // Independent of the corrector: a plain propagation of the row meets the Moon.
        let d = Departure::new(v, 60f64.to_radians(), Subscript::Outward, t.lat0_deg.to_radians()).unwrap();
        let end = moonhop_core::propagate::final_eci(&d, t.tof_days * SECONDS_PER_DAY, false, &cfg.tol).unwrap();
        assert!(end.miss_km < 1e-3, "miss {} km at {v}", end.miss_km);
    }
    assert!(out[1].steps >= 2 && out[2].steps >= 2, "0.03 km/s takes at least two steps of 0.02");
    // Not a guess of a transfer: the row keeps the status and NaN where nothing was computed.
    let c1 = CorrectorConfig { max_iterations: 1, ..cfg };
    let bad = correct_all(&[g(1.25)], &c1, 0.02, R_EARTH + 100.0);
    assert_eq!(bad[0].transfer.status, Status::MaxIterations);
    assert!(bad[0].transfer.vinf_f_kms.is_nan() && bad[0].transfer.name.is_empty());
}
