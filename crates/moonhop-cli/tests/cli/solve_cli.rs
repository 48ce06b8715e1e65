//! `moonhop solve` end to end: transfer (b), solved independently with heyoka, is found once;
//! bad input is a one-line error with exit code 2.

use std::process::Command;

fn moonhop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_moonhop")).args(args).output().unwrap()
}

#[test]
fn val_heyoka_solve_json_contains_transfer_b_once() {
    let out = moonhop(&["solve", "--vinf-kms", "1.2", "--theta0-deg", "60", "--departure", "i", "--max-tof-days", "100", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The envelope of `moonhop query --json`: fields, then one array per row.
    let fields: Vec<String> = v["fields"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap().to_string()).collect();
    let rows: Vec<serde_json::Value> = v["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| serde_json::Value::Object(fields.iter().cloned().zip(r.as_array().unwrap().iter().cloned()).collect()))
        .collect();
    assert_eq!(v["count"].as_u64().unwrap() as usize, rows.len());
    let hits: Vec<_> = rows
        .iter()
        .filter(|r| {
            (r["lat0_deg"].as_f64().unwrap() + 33.085975799239).abs() < 1e-6
                && (r["tof_days"].as_f64().unwrap() - 78.923854927461).abs() < 1e-6
        })
        .collect();
    assert_eq!(hits.len(), 1, "{rows:?}");
    assert_eq!(hits[0]["name"], "ABBio");
    assert!(rows.iter().all(|r| r["status"] == "converged" && r["miss_km"].as_f64().unwrap() < 1e-3));
}

#[test]
fn solve_bad_input_is_one_line_exit_2() {
    for args in [
        vec!["--vinf-kms", "0", "--theta0-deg", "0", "--departure", "i", "--max-tof-days", "50"],
        vec!["--vinf-kms", "nan", "--theta0-deg", "0", "--departure", "i", "--max-tof-days", "50"],
        vec!["--vinf-kms", "1", "--theta0-deg", "inf", "--departure", "i", "--max-tof-days", "50"],
        vec!["--vinf-kms", "1", "--theta0-deg", "0", "--departure", "x", "--max-tof-days", "50"],
        vec!["--vinf-kms", "1", "--theta0-deg", "0", "--departure", "o", "--max-tof-days", "-5"],
        vec!["--vinf-kms", "1", "--theta0-deg", "0", "--departure", "o", "--max-tof-days", "5000"],
        vec!["--vinf-kms", "1", "--theta0-deg", "0", "--departure", "o", "--max-tof-days", "50", "--lat-step-deg", "0"],
        vec!["--vinf-kms", "1", "--theta0-deg", "0", "--departure", "o", "--max-tof-days", "50", "--lat-step-deg", "1e-6"],
    ] {
        let mut full = vec!["solve"];
        full.extend(args.iter().copied());
        let out = moonhop(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.starts_with("error: ") && !err.contains("panicked"), "{err}");
    }
}
