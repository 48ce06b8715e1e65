//! The DE421 phase against sky events, kernel discovery and every error variant.
//!
//! These tests need `de421.bsp`: `scripts/test.sh` installs `skyfield-data` into `.venv` and
//! exports `MOONHOP_EPHEMERIS`; otherwise it is looked for in the active Python environment.
//! Without it the tests fail (they do not skip).

use moonhop_ephem::kernel::{self, find_kernel_with};
use moonhop_ephem::time::parse_tdb_seconds;
use moonhop_ephem::{EphemError, Ephemeris};
use std::path::{Path, PathBuf};

/// Largest distance of a total lunar eclipse's greatest eclipse from phase 0 (full Moon), deg.
const ECLIPSE_TOL_DEG: f64 = 1.0;

fn kernel_path() -> PathBuf {
    let mut dirs = kernel::python_search_dirs();
    // The worktree's own venv, for `cargo test` run by hand after scripts/test.sh.
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/lib");
    if let Ok(rd) = std::fs::read_dir(&venv) {
        dirs.extend(rd.flatten().map(|e| e.path().join("site-packages")));
    }
    match kernel::find_kernel(None, &dirs) {
        Ok(p) => p,
        Err(e) => panic!("these tests need de421.bsp: {e}"),
    }
}

fn eph() -> Ephemeris {
    Ephemeris::open(&kernel_path()).unwrap()
}

fn dist_deg(a: f64, b: f64) -> f64 {
    ((a - b + 180.0).rem_euclid(360.0) - 180.0).abs()
}

/// Greatest eclipse of total lunar eclipses (NASA eclipse catalogue, F. Espenak): the Moon is
/// opposite the Sun, phase 0; a total solar eclipse has the Moon in front of the Sun, 180.
#[test]
fn val_eclipses_phase() {
    let e = eph();
    for (date, expect) in [
        ("2022-11-08T10:59:11Z", 0.0),
        ("2021-05-26T11:18:43Z", 0.0),
        ("2018-07-27T20:21:44Z", 0.0),
        ("1982-07-06T07:31:44Z", 0.0),
        ("2024-04-08T18:17:16Z", 180.0),
        ("2017-08-21T18:25:32Z", 180.0),
    ] {
        let p = e.phase_deg(parse_tdb_seconds(date).unwrap()).unwrap();
        assert!(dist_deg(p, expect) < ECLIPSE_TOL_DEG, "{date}: phase {p} deg, expected {expect}");
    }
}

/// The phase goes round once per mean synodic month (29.530589 d, Meeus, Astronomical
/// Algorithms ch. 49), always forward.
#[test]
fn val_synodic_month() {
    let e = eph();
    let t0 = parse_tdb_seconds("2010-01-01T00:00:00Z").unwrap();
    let (p0, mut acc, mut prev) = (e.phase_deg(t0).unwrap(), 0.0, e.phase_deg(t0).unwrap());
    let step = 3600.0 * 6.0;
    let n = (100.0 * 29.530_589 * 86_400.0 / step) as usize;
    for k in 1..=n {
        let p = e.phase_deg(t0 + k as f64 * step).unwrap();
        let d = (p - prev + 180.0).rem_euclid(360.0) - 180.0;
        assert!(d > 0.0, "phase must increase");
        acc += d;
        prev = p;
    }
    // Over 100 mean synodic months the phase advances 36,000 deg, give or take the
    // eccentricity's +-6 deg at each end (and the 6-hour sampling).
    assert!((acc - 36_000.0).abs() < 15.0, "advance {acc} deg over 100 synodic months (from {p0})");
}

#[test]
fn regress_moon_frame_orthonormal_and_not_velocity() {
    let e = eph();
    let g = e.geometry(parse_tdb_seconds("2022-11-08T10:59:00Z").unwrap()).unwrap();
    let f = g.moon_frame();
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for (a, b) in [(f.r_hat, f.v_hat), (f.r_hat, f.h_hat), (f.v_hat, f.h_hat)] {
        assert!(dot(a, b).abs() < 1e-14);
    }
    let r = dot(g.moon.r_km, g.moon.r_km).sqrt();
    assert!((356_000.0..407_000.0).contains(&r), "{r}");
    // Vhat is not the velocity direction on the eccentric orbit.
    let v = g.moon.v_kms;
    let vn = dot(v, v).sqrt();
    assert!(dot(f.v_hat, v) / vn < 1.0 - 1e-6);
    // Earth-Sun distance within 1.5 % of the AU.
    let s = dot(g.sun_r_km, g.sun_r_km).sqrt();
    assert!((s / 149_597_870.7 - 1.0).abs() < 0.02, "{s}");
}

#[test]
fn out_of_range_and_nan_are_errors() {
    let e = eph();
    for date in ["1850-01-01T00:00:00Z", "2100-01-01T00:00:00Z"] {
        let t = parse_tdb_seconds(date).unwrap();
        let err = e.phase_deg(t).unwrap_err();
        assert!(matches!(err, EphemError::OutOfRange { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains(&date[..4]) && msg.contains("1899") && msg.contains("2053"), "{msg}");
    }
    let err = e.phase_deg(f64::NAN).unwrap_err();
    assert!(matches!(err, EphemError::InvalidInput { .. }) && err.to_string().contains("NaN"), "{err}");
    let mut out = [0.0; 2];
    assert!(e.phase_deg_into(&[0.0, f64::INFINITY], &mut out).is_err());
    assert!(e.phase_deg_into(&[0.0], &mut out).is_err());
}

#[test]
fn foreign_and_missing_kernels_are_errors() {
    let dir = std::env::temp_dir().join(format!("moonhop-ephem-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = dir.join("notes.bsp");
    std::fs::write(&text, "not a kernel").unwrap();
    let truncated = dir.join("truncated.bsp");
    let bytes = std::fs::read(kernel_path()).unwrap();
    std::fs::write(&truncated, &bytes[..2048]).unwrap();
    let zeros = dir.join("zeros.bsp");
    let mut z = b"DAF/SPK ".to_vec();
    z.resize(8192, 0);
    std::fs::write(&zeros, &z).unwrap();
    for p in [&text, &truncated, &zeros] {
        let err = Ephemeris::open(p).unwrap_err();
        assert!(matches!(err, EphemError::ForeignKernel { .. }), "{}: {err}", p.display());
        assert!(err.to_string().contains("pip install skyfield-data"), "{err}");
    }
    let err = Ephemeris::open(&dir.join("absent.bsp")).unwrap_err();
    assert!(matches!(err, EphemError::KernelMissing { .. }), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn discovery_order() {
    let kp = kernel_path();
    let site = kp.parent().unwrap().parent().unwrap().parent().unwrap().to_path_buf();
    let other = PathBuf::from("/nonexistent-site");
    // Explicit beats the environment, the environment beats the search directories.
    assert_eq!(find_kernel_with(Some(&kp), Some("/nope.bsp".into()), &[]).unwrap(), kp);
    let e = find_kernel_with(None, Some("/nope.bsp".into()), &[site.clone()]).unwrap_err();
    assert!(matches!(e, EphemError::KernelMissing { .. }), "{e}");
    let found = find_kernel_with(None, None, &[other.clone(), site.clone()]).unwrap();
    assert_eq!(found, site.join(kernel::SKYFIELD_DATA_KERNEL));
    let e = find_kernel_with(None, None, &[other]).unwrap_err();
    assert!(matches!(e, EphemError::KernelNotFound { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("pip install skyfield-data") && msg.contains("/nonexistent-site") && !msg.contains('\n'), "{msg}");
}

#[test]
fn unparsable_date_is_an_error() {
    let e = parse_tdb_seconds("2022-11-08T10:99:00Z").unwrap_err();
    assert!(matches!(e, EphemError::UnparsableDate { .. }), "{e}");
}
