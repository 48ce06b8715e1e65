//! End-to-end tests of `moonhop phase` and `moonhop windows` (need de421.bsp: scripts/test.sh
//! exports MOONHOP_EPHEMERIS; else the worktree's .venv with skyfield-data). They fail without it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A total lunar eclipse's greatest eclipse lies within this of phase 0 (full Moon), deg.
const ECLIPSE_TOL_DEG: f64 = 1.0;

pub(crate) fn kernel() -> PathBuf {
    if let Some(p) = std::env::var_os("MOONHOP_EPHEMERIS").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/lib");
    let found = std::fs::read_dir(&lib)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path().join("site-packages/skyfield_data/data/de421.bsp"))
        .find(|p| p.is_file());
    found.unwrap_or_else(|| panic!("these tests need de421.bsp: set MOONHOP_EPHEMERIS or `pip install skyfield-data` into .venv"))
}

pub(crate) fn moonhop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_moonhop")).args(args).output().expect("the moonhop binary runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = moonhop(args);
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

pub(crate) fn fails_with(args: &[&str], code: i32, needle: &str) {
    let out = moonhop(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
}

fn db() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/moonhop-default.parquet").display().to_string()
}

#[test]
fn val_phase_of_eclipses() {
    let k = kernel();
    let k = k.to_str().unwrap();
    // Greatest eclipse of total lunar eclipses (NASA eclipse catalogue, F. Espenak).
    let v = json(&["phase", "2022-11-08T10:59:11Z", "2021-05-26T11:18:43Z", "--ephemeris", k, "--json"]);
    let th = v["theta0_deg"].as_array().unwrap();
    assert_eq!(th.len(), 2);
    for t in th {
        let t = t.as_f64().unwrap();
        assert!(t.min(360.0 - t) < ECLIPSE_TOL_DEG, "{t}");
    }
    assert_eq!(v["utc"][0], "2022-11-08T10:59:11.000Z");
    let table = moonhop(&["phase", "2022-11-08", "--ephemeris", k]);
    assert!(table.status.success());
    assert!(String::from_utf8_lossy(&table.stdout).contains("2022-11-08T00:00:00.000Z"));
}

#[test]
fn phase_bad_input() {
    let k = kernel();
    let k = k.to_str().unwrap();
    fails_with(&["phase", "2022-13-01", "--ephemeris", k], 2, "invalid date");
    fails_with(&["phase", "1850-01-01", "--ephemeris", k], 2, "outside the ephemeris kernel's range");
    fails_with(&["phase", "2022-11-08", "--ephemeris", "/nonexistent/de421.bsp"], 2, "pip install skyfield-data");
    let foreign = std::env::temp_dir().join(format!("moonhop-cli-foreign-{}.bsp", std::process::id()));
    std::fs::write(&foreign, "hello").unwrap();
    fails_with(&["phase", "2022-11-08", "--ephemeris", foreign.to_str().unwrap()], 2, "not a usable DE421 kernel");
    std::fs::remove_file(&foreign).unwrap();
    // No kernel anywhere: an empty environment variable path and no Python on PATH.
    let out = Command::new(env!("CARGO_BIN_EXE_moonhop"))
        .args(["phase", "2022-11-08"])
        .env_remove("MOONHOP_EPHEMERIS")
        .env_remove("VIRTUAL_ENV")
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no DE421 kernel found") && err.contains("pip install skyfield-data"), "{err}");
}

#[test]
fn windows_json_and_phases() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let d = db();
    let v = json(&[
        "windows", &d, "--family", "ABBio", "--vinf-kms", "0.9", "--from", "2026-01-01", "--to", "2026-04-01", "--ephemeris", k, "--json",
    ]);
    let w = v["windows"].as_array().unwrap();
    assert!(!w.is_empty());
    let mut last = f64::NEG_INFINITY;
    for x in w {
        let (a, b) = (&x["start"], &x["end"]);
        let (ta, tb) = (a["tdb_s"].as_f64().unwrap(), b["tdb_s"].as_f64().unwrap());
        assert!(tb > ta && ta >= last, "{x}");
        last = ta;
        assert_eq!(x["name"], "ABBio");
        // Each end's phase is the phase of its date (the `phase` subcommand).
        for e in [a, b] {
            let p = json(&["phase", e["utc"].as_str().unwrap(), "--ephemeris", k, "--json"]);
            let diff = (p["theta0_deg"][0].as_f64().unwrap() - e["theta0_deg"].as_f64().unwrap() + 180.0).rem_euclid(360.0) - 180.0;
            // The printed date is rounded to the millisecond: 1.4e-7 deg of phase.
            assert!(diff.abs() < 1e-5, "{diff}");
        }
    }
}

#[test]
fn windows_bad_input() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let d = db();
    let base = |v: &str, fam: &str, from: &str, to: &str| -> Vec<String> {
        ["windows", &d, "--family", fam, "--vinf-kms", v, "--from", from, "--to", to, "--ephemeris", k].iter().map(|s| s.to_string()).collect()
    };
    let run = |a: Vec<String>, needle: &str| fails_with(&a.iter().map(String::as_str).collect::<Vec<_>>(), 2, needle);
    run(base("0.75", "Dii", "2026-01-01", "2026-02-01"), "not a table level");
    run(base("0.6", "Zzz", "2026-01-01", "2026-02-01"), "no family");
    run(base("0.6", "Dii", "2026-02-01", "2026-01-01"), "must come after --from");
    run(base("0.6", "Dii", "2026-02-30", "2026-03-01"), "invalid --from");
    run(base("NaN", "Dii", "2026-01-01", "2026-02-01"), "--vinf-kms");
    run(base("0.6", "Dii", "1850-01-01", "2026-02-01"), "outside the ephemeris kernel's range");
}

/// `moonhop chain --date --patched-only`: the search starts at the date's phase and every chain
/// is flown in DE421 from the date, each leg departing when the previous one arrives; JSON and
/// tables agree.
#[test]
fn chain_date_flies_in_de421() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let d = db();
    let date = "2022-11-16T06:47:44Z";
    let phase = json(&["phase", date, "--ephemeris", k, "--json"])["theta0_deg"][0].as_f64().unwrap();
    let v = json(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--max-legs", "2", "--top", "3", "--ephemeris", k, "--patched-only", "--json"]);
    let chains = v["chains"].as_array().unwrap();
    assert!(!chains.is_empty());
    for c in chains {
        assert!((c["legs"][0]["theta0_deg"].as_f64().unwrap() - phase).abs() < 1e-9);
        let e = &c["ephemeris"];
        let legs = e["legs"].as_array().unwrap();
        assert!(legs[0]["date"].as_str().unwrap().starts_with("2022-11-16T06:47:44"));
        for w in legs.windows(2) {
            let t = w[0]["tdb_s"].as_f64().unwrap() + w[0]["tof_days"].as_f64().unwrap() * 86_400.0;
            assert!((w[1]["tdb_s"].as_f64().unwrap() - t).abs() < 1e-6);
            // The later leg is the family's table leg at the real arrival phase.
            let drift = (w[1]["table_theta0_deg"].as_f64().unwrap() - w[0]["theta_f_deg"].as_f64().unwrap() + 180.0).rem_euclid(360.0) - 180.0;
            assert!(drift.abs() < 1e-6, "{drift}");
        }
        let fb = e["flybys"].as_array().unwrap();
        assert_eq!(fb.len(), legs.len() - 1);
        let total: f64 = fb.iter().map(|f| f["dv_kms"].as_f64().unwrap()).sum();
        assert!((e["total_dv_kms"].as_f64().unwrap() - total).abs() < 1e-12);
    }
    let text = String::from_utf8(moonhop(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--max-legs", "2", "--top", "1", "--ephemeris", k, "--patched-only"]).stdout).unwrap();
    assert!(text.contains("in DE421:") && text.contains("solar phase"), "{text}");
    fails_with(&["chain", &d, "--date", date, "--theta-deg", "10", "--vinf-kms", "0.6", "--ephemeris", k], 2, "--date");
    fails_with(&["chain", &d, "--theta-deg", "10", "--vinf-kms", "0.6", "--ephemeris", k], 2, "--ephemeris");
    fails_with(&["chain", &d, "--date", "2022-13-45", "--vinf-kms", "0.6", "--ephemeris", k], 2, "invalid date");
    fails_with(&["chain", &d, "--date", "2070-01-01", "--vinf-kms", "0.6", "--ephemeris", k], 2, "outside");
}

/// `moonhop chain --date`: the candidates flown with the Moon's gravity from a release 100 km
/// above the Moon, what flies returned; the flags' errors.
#[test]
fn chain_date_gravity_flies_with_the_moons_gravity() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let d = db();
    let date = "2022-11-16T06:47:44Z";
    let args = ["chain", &d, "--date", date, "--vinf-kms", "1.2", "--max-legs", "1", "--min-legs", "1", "--families", "Coo", "--top", "1", "--ephemeris", k];
    let mut with_json = args.to_vec();
    with_json.push("--json");
    let v = json(&with_json);
    let c = &v["chains"][0];
    assert_eq!(c["legs"][0]["name"], "Coo");
    let g = &c["ephemeris"]["gravity"];
    assert_ne!(g["status"], "infeasible", "{g}");
    let p = g["periapses"].as_array().unwrap();
    assert_eq!(p.iter().map(|x| x["kind"].as_str().unwrap()).collect::<Vec<_>>(), ["release", "end"]);
    assert!(p[0]["date"].as_str().unwrap().starts_with("2022-11-16T06:47:44"));
    assert!((p[0]["alt_km"].as_f64().unwrap() - 100.0).abs() < 1e-6);
    assert!((p[0]["vinf_in_kms"].as_f64().unwrap() - 1.2).abs() < 1e-9);
    assert!(p[1]["alt_km"].as_f64().unwrap() >= 100.0 - 1e-6);
    let total: f64 = p.iter().map(|x| x["dv_kms"].as_f64().unwrap()).sum();
    assert!((g["total_dv_kms"].as_f64().unwrap() - total).abs() < 1e-12);
    // The flights' summary: every candidate tried is counted once, each dropped one says why.
    let f = &v["flights"];
    let tried = f["tried"].as_u64().unwrap();
    assert!(tried >= 1 && tried <= f["candidates"].as_u64().unwrap());
    assert_eq!(tried, ["fly", "leg_lost", "infeasible", "outside_soi", "duplicate", "failed"].iter().map(|k| f[*k].as_u64().unwrap()).sum::<u64>());
    for x in v["dropped"].as_array().unwrap() {
        assert!(!x["reason"].as_str().unwrap().is_empty(), "{x}");
    }
    let text = String::from_utf8(moonhop(&args).stdout).unwrap();
    assert!(text.contains("candidates flown") && text.contains("screened out in the model") && text.contains("with the Moon's gravity"), "{text}");
    // The chain as a CCSDS OEM file.
    let dir = std::env::temp_dir().join(format!("moonhop-oem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut with_oem = args.to_vec();
    let dir_s = dir.to_str().unwrap().to_string();
    with_oem.extend(["--oem-dir", dir_s.as_str()]);
    let out = moonhop(&with_oem);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let oem = std::fs::read_to_string(dir.join("chain-0.oem")).unwrap();
    assert!(oem.starts_with("CCSDS_OEM_VERS") && oem.contains("REF_FRAME") && oem.contains("TDB"), "{oem}");
    std::fs::remove_dir_all(&dir).unwrap();
    fails_with(&["chain", &d, "--vinf-kms", "0.6", "--theta-deg", "10", "--model-only"], 2, "--model-only");
    fails_with(&["chain", &d, "--vinf-kms", "0.6", "--theta-deg", "10", "--max-tried", "3"], 2, "--max-tried");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--model-only", "--patched-only"], 2, "--patched-only");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--max-tried", "0"], 2, "--max-tried");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--model-only", "--capture-alt-km", "100"], 2, "--capture-alt-km");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--capture-alt-km", "NaN"], 2, "--capture-alt-km");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--capture-alt-km", "50"], 2, "--capture-alt-km");
    fails_with(&["chain", &d, "--date", date, "--vinf-kms", "0.6", "--ephemeris", k, "--oem-dir", "/nonexistent/dir"], 2, "--oem-dir");
    fails_with(&["chain", &d, "--vinf-kms", "0.6", "--theta-deg", "10", "--max-alt-km", "50"], 2, "--max-alt-km");
}

/// Horyu-VI's release elements (Eq. (1) of its trajectory paper) and the GM they use.
const HORYU_ELEMENTS: &str = "206076.92,0.9667,28.61,65.96,47.92,148.41";
const HORYU_MU: &str = "398600.4418";
/// GM of the Moon in DE421, km^3/s^2 (Folkner et al. 2009).
const GM_MOON_DE421: f64 = 4902.800076;

/// `moonhop flyby`: Horyu-VI's elements released 2 h after the paper's epoch (which hits the
/// Moon in DE421) fly by the Moon; the reported periapsis is one (rho . u = 0, the altitude
/// |rho| - R_MOON, v-infinity from the energy, the local vector of that magnitude), the same
/// release given as its state flies to the same flyby, and the table prints it.
#[test]
fn flyby_of_a_release_is_a_lunar_periapsis() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let epoch = "2017-12-15T16:56:42.2 TDB";
    let v = json(&["flyby", "--epoch", epoch, "--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU, "--ephemeris", k, "--json"]);
    let f = &v["flyby"];
    let num = |x: &serde_json::Value| x.as_f64().unwrap();
    let m: Vec<f64> = f["moon_state"].as_array().unwrap().iter().map(num).collect();
    let (r, s) = ((m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt(), (m[3] * m[3] + m[4] * m[4] + m[5] * m[5]).sqrt());
    assert!((m[0] * m[3] + m[1] * m[4] + m[2] * m[5]).abs() < 1e-4 * r * s);
    assert!((r - 1737.4 - num(&f["alt_km"])).abs() < 1e-9 && num(&f["alt_km"]) > 0.0);
    let vinf = (s * s - 2.0 * GM_MOON_DE421 / r).sqrt();
    assert!((vinf - num(&f["vinf_kms"])).abs() < 1e-9);
    let l: Vec<f64> = f["vinf_local_kms"].as_array().unwrap().iter().map(num).collect();
    assert!((l[0].hypot(l[1]) - vinf).abs() < 1e-9);
    assert!(num(&f["since_release_days"]) > 3.0 && num(&f["since_release_days"]) < 6.0);
    let y: Vec<String> = v["release"]["state"].as_array().unwrap().iter().map(|x| format!("{:e}", num(x))).collect();
    let w = json(&["flyby", "--epoch", epoch, "--release-state", &y.join(","), "--ephemeris", k, "--json"]);
    assert_eq!(w["flyby"]["utc"], f["utc"]);
    assert!((num(&w["flyby"]["alt_km"]) - num(&f["alt_km"])).abs() < 1e-6);
    let table = moonhop(&["flyby", "--epoch", epoch, "--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU, "--ephemeris", k]);
    assert!(table.status.success());
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(text.contains(f["utc"].as_str().unwrap()) && text.contains("vinf_kms") && text.contains("b_r_km"), "{text}");
}

#[test]
fn flyby_bad_input() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let el = ["--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU];
    let with = |extra: &[&str]| -> Vec<String> { ["flyby"].iter().chain(extra).chain(["--ephemeris", k].iter()).map(|s| s.to_string()).collect() };
    let run = |a: Vec<String>, needle: &str| fails_with(&a.iter().map(String::as_str).collect::<Vec<_>>(), 2, needle);
    // The paper's own epoch: DE421 puts the first periapsis below the Moon's surface.
    run(with(&[&["--epoch", "2017-12-15T14:56:42.2 TDB"], &el[..]].concat()), "impacts the Moon before any lunar flyby");
    run(with(&[&["--epoch", "2017-13-15"], &el[..]].concat()), "invalid --epoch");
    run(with(&["--epoch", "2017-12-15", "--release-state", "1,2,3"]), "invalid --release-state");
    run(with(&["--epoch", "2017-12-15", "--release-state", "6000,0,0,0,8,0"]), "lies inside the Earth");
    run(with(&["--epoch", "2017-12-15", "--release-elements", "206076.92,1,28.61,65.96,47.92,148.41", "--mu", HORYU_MU]), "a parabola");
    run(with(&["--epoch", "2017-12-15", "--release-elements", "206076.92,1.2,28.61,65.96,47.92,148.41", "--mu", HORYU_MU]), "invalid a_km");
    run(with(&["--epoch", "2017-12-15", "--release-elements", HORYU_ELEMENTS, "--mu", "0"]), "invalid --mu");
    run(with(&["--epoch", "2017-12-15", "--release-elements", HORYU_ELEMENTS]), "--mu");
    run(with(&["--epoch", "2017-12-15"]), "--release-state");
    run(with(&[&["--epoch", "2017-12-15", "--max-days", "0"], &el[..]].concat()), "invalid --max-days");
    run(with(&["--epoch", "2017-12-15", "--release-elements", "7000,0.001,28.6,0,0,0", "--mu", HORYU_MU, "--max-days", "1"]), "closest approach to the Moon");
}

/// `moonhop chain --date --release-elements`: the chain starts at the release's first flyby (the
/// one `moonhop flyby` finds) and is flown from the release state, its correction manoeuvre
/// counted with the impulses; the flags' errors.
#[test]
fn chain_from_a_release_is_flown_from_the_release_state() {
    let k = kernel();
    let k = k.to_str().unwrap();
    let d = db();
    let epoch = "2017-12-15T16:56:42.2 TDB";
    let v = json(&["chain", &d, "--date", epoch, "--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU, "--max-legs", "2", "--top", "1", "--ephemeris", k, "--json"]);
    let f = json(&["flyby", "--epoch", epoch, "--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU, "--ephemeris", k, "--json"]);
    assert_eq!(v["start"]["first_flyby"]["date"], f["flyby"]["utc"], "{}", v["start"]);
    let g = &v["chains"][0]["ephemeris"]["gravity"];
    assert_ne!(g["status"], "infeasible", "{g}");
    let p = g["periapses"].as_array().unwrap();
    assert_eq!(p[0]["kind"], "flyby");
    let deploy = g["deploy_dv_kms"].as_f64().unwrap();
    let total: f64 = p.iter().map(|x| x["dv_kms"].as_f64().unwrap()).sum::<f64>() + deploy;
    assert!(deploy > 0.0 && (g["total_dv_kms"].as_f64().unwrap() - total).abs() < 1e-12, "{g}");
    let el = ["--release-elements", HORYU_ELEMENTS, "--mu", HORYU_MU, "--ephemeris", k];
    fails_with(&[&["chain", &d], &el[..]].concat(), 2, "needs --date");
    fails_with(&[&["chain", &d, "--date", epoch, "--vinf-kms", "0.8"], &el[..]].concat(), 2, "--vinf-kms");
    fails_with(&["chain", &d, "--date", epoch, "--release-state", "6000,0,0,0,8,0", "--ephemeris", k], 2, "lies inside the Earth");
}

/// The flights of `moonhop chain --date` run one per thread in the screen's order and stop at
/// the candidate with which `--top` fly: the same answer, to the byte, on 1 and on 3 threads (a
/// candidate is dropped only by its own flight's outcome, whatever finished first; from 1.2
/// km/s, 2 of the first 4 candidates fly).
#[test]
fn chain_date_flights_do_not_depend_on_the_threads() {
    let k = kernel();
    let d = db();
    let args = ["chain", &d, "--date", "2022-11-16T06:47:44Z", "--vinf-kms", "1.2", "--max-legs", "2", "--top", "2", "--ephemeris", k.to_str().unwrap(), "--json"];
    let run = |threads: &str| Command::new(env!("CARGO_BIN_EXE_moonhop")).args(args).env("RAYON_NUM_THREADS", threads).output().expect("runs");
    let (one, three) = (run("1"), run("3"));
    assert!(one.status.success() && three.status.success(), "{}", String::from_utf8_lossy(&one.stderr));
    let v: serde_json::Value = serde_json::from_slice(&one.stdout).unwrap();
    // Enough flights for the order to matter: more than the threads, some that do not fly.
    let f = &v["flights"];
    assert!(f["tried"].as_u64().unwrap() > 3 && f["fly"].as_u64().unwrap() == 2, "{f}");
    assert_eq!(String::from_utf8_lossy(&one.stdout), String::from_utf8_lossy(&three.stdout));
}
