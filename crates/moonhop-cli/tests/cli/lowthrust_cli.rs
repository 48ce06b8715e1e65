//! End-to-end tests of `moonhop lowthrust fly` (need de421.bsp: scripts/test.sh exports
//! MOONHOP_EPHEMERIS; else the worktree's .venv with skyfield-data). They fail without it.

use crate::ephem_cli::{fails_with, kernel, moonhop};

/// Horyu-VI's release (its trajectory paper's Eq. (1)) and the GM it was written with.
const EPOCH: &str = "2017-12-15T14:56:42.2 TDB";
const ELEMENTS: &str = "206076.92,0.9667,28.61,65.96,47.92,148.41";
const MU: &str = "398600.4418";
/// Horyu-VI's engine (its paper): 600 uN at Isp 1000 s; standard gravity, m/s^2.
const THRUST_N: f64 = 600e-6;
const ISP_S: f64 = 1000.0;
const G0: f64 = 9.80665;
/// Table 1's arcs as the paper prints them, days.
const TABLE_1_DAYS: [f64; 6] = [2.849, 18.899, 19.989, 22.069, 10.607, 7.126];

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Table 1 as printed with the Sun moved by -30 deg: every arc flown in sunlight at full
/// throttle, so the propellant is the mass flow `F / (Isp g0)` times the table's 81.539 d; the
/// arcs start and end where the table's durations put them; the OEM has one segment per arc
/// and says the mass is not in it; the text table prints the same arcs.
#[test]
fn val_horyu_table_1_propellant_is_the_mass_flow_times_the_table() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let oem = std::env::temp_dir().join(format!("moonhop-cli-lowthrust-{}.oem", std::process::id()));
    let base = ["lowthrust", "fly", "--date", EPOCH, "--release-elements", ELEMENTS, "--mu", MU, "--horyu-table", "1", "--sun-shift-deg", "-30", "--ephemeris", k];
    let out = moonhop(&[&base[..], &["--json", "--oem", oem.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "completed");
    let arcs = v["arcs"].as_array().unwrap();
    assert_eq!(arcs.len(), 6, "{}", v["arcs"]);
    let t0 = num(&v["release"]["tdb_s"]);
    let mut t = t0;
    for (a, days) in arcs.iter().zip(TABLE_1_DAYS) {
        assert!(a["thrusting"].as_bool().unwrap() && a["shadow"].is_null());
        assert!((num(&a["start_tdb_s"]) - t).abs() < 1e-6);
        t += days * 86_400.0;
        assert!((num(&a["end_tdb_s"]) - t).abs() < 1e-5, "{} vs {t}", a["end_tdb_s"]);
        let d: Vec<f64> = a["direction_icrf"].as_array().unwrap().iter().map(num).collect();
        assert!((d.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
    }
    let total_s: f64 = TABLE_1_DAYS.iter().sum::<f64>() * 86_400.0;
    let want_kg = THRUST_N / (ISP_S * G0) * total_s;
    assert!((num(&v["propellant_kg"]) - want_kg).abs() < 1e-9, "{} vs {want_kg}", v["propellant_kg"]);
    assert!((num(&v["end"]["tof_days"]) - 81.539).abs() < 1e-9);
    assert!(!v["approaches"].as_array().unwrap().is_empty());
    let text = std::fs::read_to_string(&oem).unwrap();
    std::fs::remove_file(&oem).unwrap();
    assert_eq!(text.matches("META_START").count(), 6);
    assert!(text.contains("the mass is not in this file"));
    let table = moonhop(&base);
    assert!(table.status.success());
    let s = String::from_utf8_lossy(&table.stdout);
    assert_eq!(s.lines().filter(|l| l.split_whitespace().nth(4) == Some("on")).count(), 6, "{s}");
    assert!(s.contains("propellant 0.4310 kg"), "{s}");
}

#[test]
fn lowthrust_bad_input() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let run = |extra: &[&str], needle: &str| {
        let args: Vec<&str> = ["lowthrust", "fly", "--ephemeris", k].iter().copied().chain(extra.iter().copied()).collect();
        fails_with(&args, 2, needle);
    };
    let rel = ["--date", EPOCH, "--release-elements", ELEMENTS, "--mu", MU];
    let engine = |t: &'static str, p: &'static str| ["--thrust-n", t, "--isp-s", "1000", "--mass-kg", "20", "--propellant-kg", p];
    run(&[&rel[..], &["--horyu-table", "1"], &engine("-6e-4", "3")[..]].concat(), "invalid --thrust-n = -0.0006: must be > 0");
    run(&[&rel[..], &["--horyu-table", "1"], &engine("6e-4", "25")[..]].concat(), "invalid --propellant-kg = 25");
    run(&[&rel[..], &["--horyu-table", "1", "--thrust-n", "6e-4", "--isp-s", "-1", "--mass-kg", "20", "--propellant-kg", "3"]].concat(), "invalid --isp-s = -1");
    run(&[&rel[..], &["--horyu-table", "4"]].concat(), "invalid --horyu-table = 4");
    run(&["--date", EPOCH, "--release-state", "6000,0,0,0,8,0", "--horyu-table", "1"], "lies inside the Earth");
    run(&["--date", "1850-01-01", "--release-state", "70000,0,0,0,2,0", "--horyu-table", "1"], "outside the ephemeris kernel's range");
    run(&["--date", "2053-10-01", "--release-state", "70000,0,0,0,2,0", "--horyu-table", "1"], "needed by a flight of");
    run(&[&rel[..], &["--horyu-table", "1", "--sun-shift-deg", "nan"]].concat(), "invalid --sun-shift-deg");
    let bad = std::env::temp_dir().join(format!("moonhop-cli-arcs-{}.txt", std::process::id()));
    std::fs::write(&bad, "1 2 3\n1 x 3\n").unwrap();
    run(&[&rel[..], &["--arcs", bad.to_str().unwrap()]].concat(), "line 2: \"1 x 3\": a field is not a number");
    std::fs::remove_file(&bad).unwrap();
    run(&[&rel[..], &["--arcs", "/nonexistent/arcs.txt"]].concat(), "invalid --arcs = /nonexistent/arcs.txt: cannot be read");
    // clap: both sources of arcs, a preset with an engine, neither release.
    run(&[&rel[..], &["--horyu-table", "1", "--arcs", "x"]].concat(), "cannot be used with");
    run(&[&rel[..], &["--horyu-table", "1", "--spacecraft", "lunah-map"], &engine("6e-4", "3")[..]].concat(), "cannot be used with");
    run(&["--date", EPOCH, "--horyu-table", "1"], "--release-state");
}

/// A state 1.5 d before the periapsis of an e = 0.9 lunar orbit 300 km up (DE421's Moon at
/// 2022-11-20 00:00 TDB plus the ellipse, in ICRF axes; `tests/python/test_lowthrust_capture.py`'s
/// small case), whose flight comes down to ~465 km.
const NEAR_MOON: &str = "-421374.87779218605,-49677.394676852055,1477.499296484418,0.18251473803260593,-0.9980858098630038,-0.46964539584622167";
const NEAR_MOON_EPOCH: &str = "2022-11-20T00:00:00 TDB";

/// `moonhop lowthrust capture` brings that periapsis to 420 km with LunaH-Map's engine from a
/// three-arc guess; its `--out-arcs` table flown by `moonhop lowthrust fly` (with a tenth of a
/// day of coast, so that the periapsis is a close approach) passes 420 km up (to 1 km), and the
/// text output prints the same status.
#[test]
fn val_capture_design_flies_to_its_periapsis() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let dir = std::env::temp_dir().join(format!("moonhop-cli-capture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let guess = dir.join("guess.txt");
    std::fs::write(&guess, "0.5 90 0 0.2\n0.5 90 0 0.2\n0.5 90 0 0.2\n").unwrap();
    let design = dir.join("design.txt");
    let base = [
        "lowthrust", "capture", "--date", NEAR_MOON_EPOCH, "--release-state", NEAR_MOON, "--arcs", guess.to_str().unwrap(), "--spacecraft", "lunah-map",
        "--periapsis-alt-km", "420", "--segment-days", "1", "--max-iterations", "600", "--ephemeris", k,
    ];
    let out = moonhop(&[&base[..], &["--json", "--out-arcs", design.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "converged", "{v}");
    assert!((num(&v["end"]["alt_km"]) - 420.0).abs() < 1e-2 && num(&v["end"]["eccentricity"]) <= 0.95, "{}", v["end"]);
    assert_eq!(v["arcs"].as_array().unwrap().len(), 3);
    let fly = moonhop(&["lowthrust", "fly", "--date", NEAR_MOON_EPOCH, "--release-state", NEAR_MOON, "--arcs", design.to_str().unwrap(), "--spacecraft", "lunah-map", "--coast-after-days", "0.1", "--json", "--ephemeris", k]);
    assert!(fly.status.success(), "{}", String::from_utf8_lossy(&fly.stderr));
    let f: serde_json::Value = serde_json::from_slice(&fly.stdout).unwrap();
    let ap = &f["approaches"][0];
    assert!((num(&ap["alt_km"]) - 420.0).abs() < 1.0, "{ap}");
    assert!((num(&ap["since_release_days"]) - num(&v["tof_days"])).abs() < 1e-3, "{ap} vs {}", v["tof_days"]);
    assert!((num(&f["propellant_kg"]) - num(&v["propellant_kg"])).abs() < 1e-6);
    let text = moonhop(&base);
    assert!(text.status.success() && String::from_utf8_lossy(&text.stdout).contains("status converged"));
    std::fs::remove_dir_all(&dir).ok();
}

/// Bad capture flags are one-line errors naming the flag.
#[test]
fn capture_bad_input_is_one_line() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let base = ["lowthrust", "capture", "--date", EPOCH, "--release-elements", ELEMENTS, "--mu", MU, "--horyu-table", "1", "--ephemeris", k];
    for (extra, needle) in [
        (&["--periapsis-alt-km", "-5"][..], "--periapsis-alt-km"),
        (&["--periapsis-alt-km", "1e6"][..], "sphere of influence"),
        (&["--max-eccentricity", "1.2"][..], "--max-eccentricity"),
        (&["--incl-band-deg", "40,30"][..], "--incl-band-deg"),
        (&["--incl-band-deg", "x"][..], "--incl-band-deg"),
        (&["--segment-days", "0"][..], "--segment-days"),
        (&["--max-iterations", "0"][..], "--max-iterations"),
    ] {
        fails_with(&[&base[..], extra].concat(), 2, needle);
    }
}
