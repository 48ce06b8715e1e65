//! End-to-end tests of the `moonhop` binary.
//!
//! The two reference transfers were solved independently with heyoka (Taylor integrator,
//! tol 1e-15; SPEC §7): propagating their (lat, TOF) must land on the Moon.

use std::process::{Command, Output};

/// Converged-transfer criterion of SPEC §4, km.
const MISS_TOL_KM: f64 = 1e-3;

/// Transfer (a): v∞ 1.2 km/s, θ0 60°, outward, 0 revolutions.
const TRANSFER_A: [&str; 10] = [
    "--vinf-kms",
    "1.2",
    "--theta0-deg",
    "60",
    "--departure",
    "o",
    "--lat-deg",
    "-18.971629169184",
    "--tof-days",
    "81.058874902232",
];
/// Transfer (b): v∞ 1.2 km/s, θ0 60°, inward, three perigee passes near 10,600 km.
const TRANSFER_B: [&str; 10] = [
    "--vinf-kms",
    "1.2",
    "--theta0-deg",
    "60",
    "--departure",
    "i",
    "--lat-deg",
    "-33.085975799239",
    "--tof-days",
    "78.923854927461",
];

fn moonhop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_moonhop")).args(args).output().expect("the moonhop binary runs")
}

fn propagate(args: &[String]) -> Output {
    let mut all = vec!["propagate"];
    all.extend(args.iter().map(String::as_str));
    moonhop(&all)
}

fn owned(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

fn propagate_json(args: &[String]) -> serde_json::Value {
    let mut args = args.to_vec();
    args.push("--json".into());
    let out = propagate(&args);
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1, "one JSON object on one line: {stdout}");
    serde_json::from_str(&stdout).expect("valid JSON")
}

/// `transfer` with `flag` set to `value` (replaced, or appended when absent).
fn with(transfer: &[&str], flag: &str, value: &str) -> Vec<String> {
    let mut args = owned(transfer);
    match args.iter().position(|a| a == flag) {
        Some(i) => args[i + 1] = value.to_string(),
        None => args.extend([flag.to_string(), value.to_string()]),
    }
    args
}

fn assert_one_line_error(out: &Output, code: i32, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{what}: exit code; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{what}: one line expected: {stderr}");
    assert!(stderr.starts_with("error: "), "{what}: {stderr}");
    assert!(out.stdout.is_empty(), "{what}: nothing on stdout");
}

#[test]
fn val_heyoka_transfer_a_lands_on_the_moon() {
    let v = propagate_json(&owned(&TRANSFER_A));
    let miss = v["miss_km"].as_f64().unwrap();
    assert!(miss < MISS_TOL_KM, "miss {miss} km");
    for key in ["x_km", "y_km", "vx_kms", "vy_kms", "vinf_f_kms", "lat_f_deg", "theta_f_deg", "jacobi_km2_s2"] {
        assert!(v[key].as_f64().is_some_and(f64::is_finite), "{key}: {}", v[key]);
    }
    assert!(v["steps"].as_u64().unwrap() > 0);
    assert!(matches!(v["arrival"].as_str(), Some("i" | "o")));
    // The final position is the Moon's: |r| = aM.
    let r = v["x_km"].as_f64().unwrap().hypot(v["y_km"].as_f64().unwrap());
    assert!((r - 384_400.0).abs() < MISS_TOL_KM, "|r| = {r} km");
    let theta_f = v["theta_f_deg"].as_f64().unwrap();
    assert!((0.0..360.0).contains(&theta_f));
}

#[test]
fn val_heyoka_transfer_b_lands_on_the_moon() {
    let v = propagate_json(&owned(&TRANSFER_B));
    let miss = v["miss_km"].as_f64().unwrap();
    assert!(miss < MISS_TOL_KM, "miss {miss} km");
    assert_eq!(v["departure"].as_str(), Some("i"));
}

#[test]
fn text_output_lists_every_quantity() {
    let out = propagate(&owned(&TRANSFER_A));
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for key in [
        "x_km",
        "y_km",
        "vx_kms",
        "vy_kms",
        "miss_km",
        "vinf_f_kms",
        "arrival",
        "lat_f_deg",
        "theta_f_deg",
        "steps",
        "jacobi_km2_s2",
    ] {
        assert!(text.lines().any(|l| l.starts_with(key)), "{key} missing from:\n{text}");
    }
}

#[test]
fn rtol_is_used_and_reported() {
    let loose = propagate_json(&with(&TRANSFER_A, "--rtol", "1e-8"));
    let tight = propagate_json(&owned(&TRANSFER_A));
    assert_eq!(loose["rtol"].as_f64(), Some(1e-8));
    assert!(loose["steps"].as_u64().unwrap() < tight["steps"].as_u64().unwrap());
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let cases: [(&str, &str); 11] = [
        ("--lat-deg", "95"),
        ("--lat-deg", "-90.5"),
        ("--vinf-kms", "-1"),
        ("--vinf-kms", "0"),
        ("--vinf-kms", "nan"),
        ("--departure", "x"),
        ("--tof-days", "nan"),
        ("--tof-days", "-3"),
        ("--tof-days", "inf"),
        ("--theta0-deg", "-inf"),
        ("--rtol", "0"),
    ];
    for (flag, value) in cases {
        let out = propagate(&with(&TRANSFER_A, flag, value));
        assert_one_line_error(&out, 2, &format!("{flag} {value}"));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(if flag == "--departure" { "departure" } else { flag }), "{stderr}");
    }
}

#[test]
fn too_long_a_time_of_flight_is_bad_input_naming_the_bound() {
    // 1e300 d ran the step budget out (exit 1); 1e7 d too. The bound is 2^30 s.
    let bound_days = moonhop_core::propagate::MAX_TOF_DAYS;
    for tof in ["1e300", "1e7", "12427.58"] {
        let out = propagate(&with(&TRANSFER_A, "--tof-days", tof));
        assert_one_line_error(&out, 2, &format!("--tof-days {tof}"));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("--tof-days") && stderr.contains(&format!("{bound_days:.2} days")), "{stderr}");
        assert!(stderr.contains("2^30 s"), "{stderr}");
    }
    // The bound itself is a valid time of flight (transfer (a) has long escaped to the Sun).
    let out = propagate_json(&with(&TRANSFER_A, "--tof-days", &bound_days.to_string()));
    assert_eq!(out["tof_days"].as_f64(), Some(bound_days));
}

#[test]
fn integration_failure_exits_1_with_one_line() {
    // A departure at rest in eci (v-infinity cancels the Moon's orbital velocity, lat -90 deg)
    // at full Moon falls straight at the Earth's centre: near-collisions, then a step-size
    // underflow at 179 d.
    let vinf = moonhop_core::constants::A_MOON * moonhop_core::constants::w_moon();
    let out = propagate(&owned(&[
        "--vinf-kms",
        &vinf.to_string(),
        "--theta0-deg",
        "0",
        "--departure",
        "o",
        "--lat-deg",
        "-90",
        "--tof-days",
        "400",
    ]));
    assert_one_line_error(&out, 1, "free fall onto the Earth");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("step size underflow"), "{stderr}");
    assert_eq!(stderr.matches("step size underflow").count(), 1, "cause repeated: {stderr}");
}

#[test]
fn usage_errors_do_not_panic() {
    for args in [vec!["propagate"], vec!["propagate", "--vinf-kms", "abc"], vec!["frobnicate"]] {
        let out = moonhop(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    }
}

#[test]
fn version_is_the_crate_version() {
    let out = moonhop(&["--version"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains(env!("CARGO_PKG_VERSION")));
}
