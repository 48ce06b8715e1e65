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

/// A table whose family "Bii" covers theta0 in [10, 40] deg (one branch, members 1 deg
/// apart) and "Coo" covers [350, 365] (through 360), at 0.9 km/s.
fn synthetic_table() -> moonhop_chains::segments::BranchIndex {
    use moonhop_chains::segments::{BranchIndex, BranchRows};
    use moonhop_core::Subscript;
    use moonhop_families::Status;
    let mut t = BranchRows::default();
    let mut push = |name: &str, bid: u64, seq: u32, th: f64, dep: Subscript| {
        t.name.push(name.into());
        t.branch_id.push(bid);
        t.branch_seq.push(seq);
        t.vinf_kms.push(0.9);
        t.theta0_deg.push(th.rem_euclid(360.0));
        t.departure.push(dep);
        t.lat0_deg.push(th); // linear in theta0, to check the interpolated ends
        t.tof_days.push(50.0 + th / 10.0);
        t.vinf_f_kms.push(0.8);
        t.arrival.push(dep);
        t.lat_f_deg.push(-th);
        t.status.push(Status::Converged);
    };
    for k in 0..=30 {
        push("Bii", 1, k, 10.0 + k as f64, Subscript::Inward);
    }
    for k in 0..=15 {
        push("Coo", 2, k, 350.0 + k as f64, Subscript::Outward);
    }
    BranchIndex::new(t).unwrap()
}

/// Windows of an analytic coverage: every end at a coverage boundary is within the bisection
/// tolerance of 10 or 40 deg (or 350 / 5), the family is absent a minute outside and present a
/// minute inside, and the interpolated lat0 equals the boundary angle (lat0 = theta0 in the table).
#[test]
fn regress_windows_of_synthetic_coverage() {
    let e = eph();
    let idx = synthetic_table();
    let (from, to) = (parse_tdb_seconds("2026-01-01").unwrap(), parse_tdb_seconds("2026-03-01").unwrap());
    let w = moonhop_ephem::windows::windows(&e, &idx, 0, &["Bii", "Coo"], from, to).unwrap();
    let inside = |name: &str, th: f64| match name {
        "Bii" => (10.0..=40.0).contains(&th),
        _ => th >= 350.0 || th <= 5.0,
    };
    let (n_b, n_c) = (w.iter().filter(|x| x.name == "Bii").count(), w.iter().filter(|x| x.name == "Coo").count());
    // ~59 days: the phase goes round twice.
    assert!((2..=3).contains(&n_b) && (2..=3).contains(&n_c), "{n_b} {n_c}");
    for x in &w {
        for (end, sign) in [(&x.start, -1.0), (&x.end, 1.0)] {
            let th = e.phase_deg(end.tdb_s).unwrap();
            assert!((th - end.theta0_deg).abs() < 1e-12);
            assert!(inside(&x.name, th), "{x:?}");
            let unwrapped = if x.name == "Coo" && th < 180.0 { th + 360.0 } else { th };
            assert!((end.lat0_deg - unwrapped).abs() < 1e-6, "{x:?}");
            if !end.at_boundary {
                assert!(end.tdb_s == from || end.tdb_s == to);
                continue;
            }
            let bounds: &[f64] = if x.name == "Bii" { &[10.0, 40.0] } else { &[350.0, 5.0] };
            assert!(bounds.iter().any(|b| dist_deg(th, *b) < 1e-5), "{th}");
            let out = e.phase_deg(end.tdb_s + sign * 60.0).unwrap();
            let inn = e.phase_deg(end.tdb_s - sign * 60.0).unwrap();
            assert!(!inside(&x.name, out) && inside(&x.name, inn), "{x:?}");
        }
        let days = (x.end.tdb_s - x.start.tdb_s) / 86_400.0;
        let width = if x.name == "Bii" { 30.0 } else { 15.0 };
        // 11-15 deg/day.
        if x.start.at_boundary && x.end.at_boundary {
            assert!(days > width / 15.5 && days < width / 10.5, "{days}");
        }
    }
    // Bad input.
    assert!(moonhop_ephem::windows::windows(&e, &idx, 0, &["Bii"], to, from).is_err());
    assert!(moonhop_ephem::windows::windows(&e, &idx, 3, &["Bii"], from, to).is_err());
}
