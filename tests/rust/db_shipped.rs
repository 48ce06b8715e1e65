//! The shipped database `data/moonhop-default.parquet`: built from the default config, and
//! complete against the independent scipy brute-force search of `data/reference/`.

use moonhop_core::Subscript;
use moonhop_core::constants::R_EARTH;
use moonhop_db::config::BuildConfig;
use moonhop_db::io::{self, FileKind};
use moonhop_families::{Status, Transfer};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Interpolating a branch linearly between members ≤ 2° apart in theta0 lands this close, deg.
const LAT_MATCH_DEG: f64 = 1e-2;
/// Same for the TOF, days.
const TOF_MATCH_DAYS: f64 = 1e-2;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(name)
}

#[test]
fn regress_the_shipped_database_is_the_default_build() {
    let m = io::read_metadata(&data("moonhop-default.parquet")).unwrap();
    assert_eq!(m.config, BuildConfig::default(), "rebuild data/moonhop-default.parquet after changing the default config");
    assert_eq!(m.kind, FileKind::Database);
    assert_eq!(m.items, (0..BuildConfig::default().work_items().len() as u64).collect::<Vec<_>>());
}

struct RefRow {
    departure: Subscript,
    lat0_deg: f64,
    tof_days: f64,
    perigee_km: f64,
}

fn reference() -> Vec<RefRow> {
    let text = std::fs::read_to_string(data("reference/bruteforce_vinf1.2_theta60.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap_or_else(|| panic!("no column {n}"));
    let (cd, cl, ct, cp) = (col("departure"), col("lat0_deg"), col("tof_days"), col("perigee_km"));
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            RefRow {
                departure: Subscript::parse(f[cd]).unwrap(),
                lat0_deg: f[cl].parse().unwrap(),
                tof_days: f[ct].parse().unwrap(),
                perigee_km: f[cp].parse().unwrap(),
            }
        })
        .collect()
}

/// (lat0, tof) of every branch segment crossing `theta0_deg`, interpolated linearly between
/// consecutive converged members of one (name, branch) at most `max_gap` apart.
fn crossings(rows: &[Transfer], vinf: f64, sub: Subscript, theta0_deg: f64, max_gap: f64) -> Vec<(f64, f64)> {
    let mut groups: BTreeMap<(&str, u64), Vec<&Transfer>> = BTreeMap::new();
    for t in rows.iter().filter(|t| t.vinf_kms == vinf && t.departure == sub && t.status == Status::Converged) {
        groups.entry((t.name.as_str(), t.branch_id)).or_default().push(t);
    }
    let mut out = Vec::new();
    for g in groups.values() {
        for w in g.windows(2) {
            let (a, b) = (w[0], w[1]);
            let gap = b.theta0_deg - a.theta0_deg;
            if a.theta0_deg <= theta0_deg && theta0_deg <= b.theta0_deg && gap <= max_gap && (a.tof_days - b.tof_days).abs() < 1.0 {
                let u = if gap > 0.0 { (theta0_deg - a.theta0_deg) / gap } else { 0.0 };
                out.push((a.lat0_deg + u * (b.lat0_deg - a.lat0_deg), a.tof_days + u * (b.tof_days - a.tof_days)));
            }
        }
    }
    out
}

#[test]
fn val_scipy_the_shipped_database_holds_every_brute_force_transfer_at_theta0_60() {
    let db = io::read(&data("moonhop-default.parquet")).unwrap();
    let cfg = &db.meta.config;
    // 60° is not a seed: every transfer there was reached by continuation.
    assert!(!cfg.seed_theta0_deg.contains(&60.0));
    assert!(cfg.vinf_kms.contains(&1.2) && cfg.max_tof_days >= 120.0);
    let impact_km = R_EARTH + cfg.impact_alt_km;
    let refs: Vec<RefRow> = reference().into_iter().filter(|r| r.perigee_km >= impact_km).collect();
    assert!(refs.len() >= 20, "{} reference transfers above the impact radius", refs.len());
    let mut missing = Vec::new();
    for sub in Subscript::BOTH {
        let found = crossings(&db.rows, 1.2, sub, 60.0, 2.0 * cfg.ds_max);
        for r in refs.iter().filter(|r| r.departure == sub) {
            let hit = found.iter().any(|(lat, tof)| (lat - r.lat0_deg).abs() < LAT_MATCH_DEG && (tof - r.tof_days).abs() < TOF_MATCH_DAYS);
            if !hit {
                missing.push(format!("{}: lat0 {} tof {}", sub.as_char(), r.lat0_deg, r.tof_days));
            }
        }
    }
    assert!(missing.is_empty(), "{} of {} reference transfers missing: {missing:#?}", missing.len(), refs.len());
}
