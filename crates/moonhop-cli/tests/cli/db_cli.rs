//! End-to-end tests of `moonhop build | merge | info | query | validate`: a build killed with
//! SIGKILL resumes from its parts, errors are one line, failed runs leave outputs alone.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn moonhop() -> Command {
    Command::new(env!("CARGO_BIN_EXE_moonhop"))
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("moonhop-db-cli").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    moonhop().args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "moonhop {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs a command that must fail with one line `error: ...` on stderr (no panic trace).
fn fails(args: &[&str]) -> String {
    let o = run(args);
    assert!(!o.status.success(), "moonhop {args:?} succeeded");
    let err = String::from_utf8(o.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("error: "), "{err:?}");
    assert!(!err.contains("panicked"), "{err:?}");
    err
}

/// Six work items of a few seconds in all (TOF ≤ 40 d, one seed scan each).
const SIX_ITEMS: &str = "vinf_kms = [0.8, 1.0, 1.2]
departures = [\"i\", \"o\"]
max_tof_days = 40.0
seed_theta0_deg = [0.0]
lat_step_deg = 0.1
mirror_seeds = false
";

/// A one-item config of about a second.
const ONE_ITEM: &str = "vinf_kms = [1.2]
departures = [\"o\"]
max_tof_days = 30.0
seed_theta0_deg = [0.0]
lat_step_deg = 0.2
mirror_seeds = false
";

fn finished_parts(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else { return vec![] };
    rd.filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "parquet") && !p.to_string_lossy().contains(".tmp-"))
        .collect()
}

/// The rows of a `--json` envelope as objects (field names as keys), after checking the
/// envelope: its count, its fields (every database column, with units) and the config hash.
fn records(text: &str, config_hash: Option<&str>) -> Vec<serde_json::Map<String, serde_json::Value>> {
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    assert_eq!(v["schema_version"], moonhop_db::SCHEMA_VERSION);
    assert!(v["model"].as_str().unwrap().contains("CR3BP"));
    if let Some(h) = config_hash {
        assert_eq!(v["config_hash"], h);
    }
    let fields: Vec<&str> = v["fields"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap()).collect();
    let want: Vec<&str> = moonhop_db::schema::columns().iter().map(|(n, _)| *n).collect();
    assert_eq!(fields, want);
    assert_eq!(v["fields"][5]["unit"], "km/s", "vinf_kms");
    let data = v["data"].as_array().unwrap();
    assert_eq!(v["count"].as_u64().unwrap() as usize, data.len());
    data.iter()
        .map(|row| fields.iter().zip(row.as_array().unwrap()).map(|(f, x)| (f.to_string(), x.clone())).collect())
        .collect()
}

#[test]
fn regress_a_killed_build_resumes_from_its_parts() {
    let d = scratch("kill");
    let cfg = d.join("six.toml");
    std::fs::write(&cfg, SIX_ITEMS).unwrap();
    let cfg_s = cfg.to_str().unwrap();
    let out = d.join("db.parquet");
    let out_s = out.to_str().unwrap();
    let parts = d.join("db.parquet.parts");

    let mut child = moonhop()
        .args(["build", "--config", cfg_s, "--out", out_s, "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while finished_parts(&parts).is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no part appeared");
        assert!(child.try_wait().unwrap().is_none(), "build ended before its first part was seen");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let survivors = finished_parts(&parts);
    assert!(!survivors.is_empty());
    assert!(survivors.len() < 6, "every item finished before the kill");
    assert!(!out.exists(), "output written before all items were done");

    let stdout = ok(&["build", "--config", cfg_s, "--out", out_s, "--threads", "2"]);
    let reused = format!("{} reused of 6", survivors.len());
    assert!(stdout.contains(&reused), "{stdout}");
    assert!(out.exists() && !parts.exists());

    // The same bytes as an uninterrupted build.
    let fresh = d.join("fresh.parquet");
    ok(&["build", "--config", cfg_s, "--out", fresh.to_str().unwrap()]);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&fresh).unwrap());

    // A re-run with the same config finds it up to date.
    assert!(ok(&["build", "--config", cfg_s, "--out", out_s]).starts_with("up to date"));
}

#[test]
fn subcommands_report_query_and_validate_a_database() {
    let d = scratch("report");
    let cfg = d.join("one.toml");
    std::fs::write(&cfg, ONE_ITEM).unwrap();
    let db = d.join("db.parquet");
    let db_s = db.to_str().unwrap();
    ok(&["build", "--config", cfg.to_str().unwrap(), "--out", db_s]);

    // The output's directory is created when missing (the README's `--out out/...`).
    let nested = d.join("new").join("dir").join("db.parquet");
    ok(&["build", "--config", cfg.to_str().unwrap(), "--out", nested.to_str().unwrap()]);
    assert_eq!(std::fs::read(&nested).unwrap(), std::fs::read(&db).unwrap());

    let info: serde_json::Value = serde_json::from_str(&ok(&["info", db_s, "--json"])).unwrap();
    let rows = info["rows"].as_u64().unwrap();
    assert!(rows > 10);
    assert_eq!(info["schema_version"], moonhop_db::SCHEMA_VERSION);
    assert!(!info["table"].as_array().unwrap().is_empty());
    let text = ok(&["info", db_s]);
    assert!(text.contains("family") && text.contains("theta0_cov"), "{text}");

    // Query: the converged rows by default, every row with `--status all`, in a JSON envelope
    // (fields with units, then data); filters narrow it.
    let all = records(&ok(&["query", db_s, "--json", "--status", "all"]), Some(info["config_hash"].as_str().unwrap()));
    assert_eq!(all.len() as u64, rows);
    assert!(all[0]["rev_days"].is_array() && all[0]["status"].is_string());
    let converged = records(&ok(&["query", db_s, "--json"]), None);
    assert_eq!(converged.len() as u64, info["converged"].as_u64().unwrap());
    assert!(converged.iter().all(|r| r["status"] == "converged"));
    let name = all[0]["name"].as_str().unwrap().to_string();
    let some = records(&ok(&["query", db_s, "--json", "--family", &name, "--theta0-deg", "0:180", "--tof-days", ":100"]), None);
    assert!(some.iter().all(|r| r["name"] == name.as_str() && r["theta0_deg"].as_f64().unwrap() <= 180.0));
    assert!(!some.is_empty());
    let table = ok(&["query", db_s, "--vinf-kms", "1.2", "--departure", "o", "--family", "*o?"]);
    assert!(table.lines().count() > 1, "{table}");

    // No match: an empty table (header only) and a note on stderr, success.
    let o = run(&["query", db_s, "--family", "ZZZoo"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8(o.stdout).unwrap().lines().count(), 1);
    assert!(String::from_utf8(o.stderr).unwrap().contains("no rows"));

    // Validate passes and reports quantiles.
    let v: serde_json::Value = serde_json::from_str(&ok(&["validate", db_s, "--json"])).unwrap();
    assert_eq!(v["passed"], true);
    assert!(v["miss_km"]["q99"].as_f64().unwrap() < 1e-3);
    assert!(ok(&["validate", db_s]).contains("passed"));
}

#[test]
fn failures_are_one_line_and_leave_outputs_alone() {
    let d = scratch("errors");
    let cfg = d.join("one.toml");
    std::fs::write(&cfg, ONE_ITEM).unwrap();
    let cfg_s = cfg.to_str().unwrap();
    let db = d.join("db.parquet");
    let db_s = db.to_str().unwrap();
    ok(&["build", "--config", cfg_s, "--out", db_s]);
    let before = std::fs::read(&db).unwrap();

    // A different config against the existing output: refused without --force.
    let other = d.join("other.toml");
    std::fs::write(&other, ONE_ITEM.replace("30.0", "25.0")).unwrap();
    let e = fails(&["build", "--config", other.to_str().unwrap(), "--out", db_s]);
    assert!(e.contains("--force"), "{e}");
    assert_eq!(std::fs::read(&db).unwrap(), before);
    ok(&["build", "--config", other.to_str().unwrap(), "--out", db_s, "--force"]);
    assert_ne!(std::fs::read(&db).unwrap(), before);

    // Config errors name the key.
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "vinf_kms = [0.0]\n").unwrap();
    assert!(fails(&["build", "--config", bad.to_str().unwrap(), "--out", db_s]).contains("vinf_kms"));
    std::fs::write(&bad, "vinf_kms = [1.0]\nwarp = true\n").unwrap();
    assert!(fails(&["build", "--config", bad.to_str().unwrap(), "--out", db_s]).contains("warp"));
    std::fs::write(&bad, "departures = []\n").unwrap();
    assert!(fails(&["build", "--config", bad.to_str().unwrap(), "--out", db_s]).contains("departures"));
    fails(&["build", "--config", d.join("none.toml").to_str().unwrap(), "--out", db_s]);
    fails(&["build", "--config", cfg_s, "--out", db_s, "--shard", "3/2"]);
    fails(&["build", "--config", cfg_s, "--out", db_s, "--threads", "0"]);

    // Reading: missing, corrupt, foreign files.
    assert!(fails(&["info", d.join("missing.parquet").to_str().unwrap()]).contains("no such file"));
    let junk = d.join("junk.parquet");
    std::fs::write(&junk, b"PAR1 not really").unwrap();
    assert!(fails(&["info", junk.to_str().unwrap()]).contains("not a readable Parquet file"));
    fails(&["query", junk.to_str().unwrap()]);
    fails(&["validate", junk.to_str().unwrap()]);
    // The junk file was not touched by a build that refused it.
    fails(&["build", "--config", cfg_s, "--out", junk.to_str().unwrap()]);
    assert_eq!(std::fs::read(&junk).unwrap(), b"PAR1 not really");

    // Bad query arguments.
    assert!(fails(&["query", db_s, "--family", "[BC"]).contains("--family"));
    assert!(fails(&["query", db_s, "--family", "re:("]).contains("--family"));
    assert!(fails(&["query", db_s, "--theta0-deg", "abc"]).contains("--theta0-deg"));
    assert!(fails(&["query", db_s, "--tof-days", "9:1"]).contains("--tof-days"));
    fails(&["query", db_s, "--departure", "x"]);
    for bad in ["", "x", "Converged", "any"] {
        let e = fails(&["query", db_s, "--status", bad]);
        assert!(e.contains("--status") && e.contains("converged, max_iterations") && e.contains(", all"), "{bad:?}: {e}");
        assert_eq!(run(&["query", db_s, "--status", bad]).status.code(), Some(2));
    }

    // Merge: a lone shard is incomplete.
    let s1 = d.join("s1.parquet");
    std::fs::write(&cfg, ONE_ITEM.replace("[\"o\"]", "[\"i\", \"o\"]")).unwrap();
    ok(&["build", "--config", cfg_s, "--out", s1.to_str().unwrap(), "--shard", "1/2"]);
    let merged = d.join("merged.parquet");
    assert!(fails(&["merge", merged.to_str().unwrap(), s1.to_str().unwrap()]).contains("incomplete"));
    assert!(!merged.exists());
    let s2 = d.join("s2.parquet");
    ok(&["build", "--config", cfg_s, "--out", s2.to_str().unwrap(), "--shard", "2/2"]);
    assert!(ok(&["merge", merged.to_str().unwrap(), s1.to_str().unwrap(), s2.to_str().unwrap()]).starts_with("wrote"));
}

fn shipped_db() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/moonhop-default.parquet").to_str().unwrap().to_string()
}

/// The `status` column of `moonhop query`'s table (its last column), one entry per row.
fn table_statuses(table: &str) -> Vec<String> {
    table.lines().skip(1).map(|l| l.split_whitespace().last().unwrap().to_string()).collect()
}

#[test]
fn query_keeps_converged_rows_unless_told_otherwise() {
    let db = shipped_db();
    let q = |extra: &[&str]| -> Vec<String> {
        let args: Vec<&str> = ["query", db.as_str(), "--family", "B*ii"].iter().copied().chain(extra.iter().copied()).collect();
        table_statuses(&ok(&args))
    };
    let default = q(&[]);
    let all = q(&["--status", "all"]);
    assert!(!default.is_empty() && default.iter().all(|s| s == "converged"));
    assert_eq!(q(&["--status", "converged"]), default);
    let others = all.iter().filter(|s| *s != "converged").count();
    assert!(others > 0, "the shipped B*ii rows are all converged: the test needs another pattern");
    assert_eq!(all.len(), default.len() + others);
    // Each status alone, every one the schema knows: together they are `--status all`.
    let mut total = 0;
    for st in moonhop_db::schema::STATUSES {
        let rows = q(&["--status", st.as_str()]);
        assert!(rows.iter().all(|s| s == st.as_str()), "{st:?}");
        assert_eq!(rows.len(), all.iter().filter(|s| *s == st.as_str()).count(), "{st:?}");
        total += rows.len();
    }
    assert_eq!(total, all.len());
    // The help lists every status and the default.
    let help = ok(&["query", "--help"]);
    for st in moonhop_db::schema::STATUSES {
        assert!(help.contains(st.as_str()), "--help does not list {}", st.as_str());
    }
    assert!(help.contains("[default: converged]"), "{help}");
}

#[test]
fn chain_prints_tables_and_json_and_names_bad_flags() {
    let db = shipped_db();
    let text = ok(&["chain", &db, "--theta-deg", "0", "--vinf-kms", "0.9", "--max-legs", "2", "--top", "2"]);
    assert_eq!(text.matches("\nchain ").count(), 2, "{text}");
    assert!(text.contains("vinf_f_kms") && text.contains("dv_m_s"), "{text}");
    let out: serde_json::Value = serde_json::from_str(&ok(&[
        "chain", &db, "--theta-deg", "37", "--vinf-local", "0.3,-0.5", "--vinf-tol-kms", "0", "--max-dv-kms", "0.08",
        "--objective", "min_dv", "--json",
    ]))
    .unwrap();
    let chains = out["chains"].as_array().unwrap();
    assert!(!chains.is_empty());
    // Powered flybys within the budget, cheapest first.
    let totals: Vec<f64> = chains.iter().map(|c| c["total_dv_kms"].as_f64().unwrap()).collect();
    assert!(totals.windows(2).all(|w| w[0] <= w[1] + 1e-12), "{totals:?}");
    for c in chains {
        for f in c["flybys"].as_array().unwrap() {
            assert!(f["powered_dv_kms"].as_f64().unwrap() <= 0.08 + 1e-12);
        }
    }
    let base = ["chain", db.as_str(), "--theta-deg", "0", "--vinf-kms", "0.9"];
    for (extra, flag) in [
        (&["--max-legs", "0"][..], "--max-legs"),
        (&["--min-legs", "5"], "--min-legs"),
        (&["--objective", "fastest"], "--objective"),
        (&["--min-alt-km", "-1"], "--min-alt-km"),
        (&["--vinf-tol-kms", "nan"], "--vinf-tol-kms"),
        (&["--max-dv-kms", "-0.1"], "--max-dv-kms"),
        (&["--families", "[BC"], "--families"),
        (&["--vinf-local", "1"], "--vinf-local"),
        (&["--start-family", "Bii"], "--theta-deg"),
    ] {
        let args: Vec<&str> = base.iter().copied().chain(extra.iter().copied()).collect();
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = fails(&args);
        assert!(e.contains(flag), "{args:?}: {e}");
    }
    let e = fails(&["chain", &db, "--start-family", "Bii", "--start-vinf-kms", "0.8", "--start-theta0-deg", "60"]);
    assert!(e.contains("--start-vinf-kms") && e.contains("0.9"), "{e}");
    assert!(fails(&["chain", &db, "--start-family", "Zoo", "--start-vinf-kms", "0.9", "--start-theta0-deg", "60"]).contains("--start-family"));
}
