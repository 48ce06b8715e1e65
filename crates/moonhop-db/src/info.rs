//! What a database holds: families × v-infinity levels with row counts, theta0 coverage and
//! TOF range (the paper's Figure 8 as a table).
//!
//! Coverage of a family at one level: the theta0 of its converged rows, sorted on the circle;
//! every gap between neighbours of at most `2 ds_max` (twice the continuation step bound, which
//! bounds the theta0 spacing of a traced branch) counts as covered; the sum is in degrees,
//! at most 360.

use crate::io::Database;
use moonhop_families::Status;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// One family at one v-infinity level.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FamilyLevel {
    /// Family name.
    pub name: String,
    /// Departure v-infinity, km/s.
    pub vinf_kms: f64,
    /// Rows (every status).
    pub rows: usize,
    /// Rows with status `converged`.
    pub converged: usize,
    /// Distinct branches.
    pub branches: usize,
    /// theta0 covered by converged rows, deg.
    pub theta0_coverage_deg: f64,
    /// Shortest TOF, days.
    pub tof_min_days: f64,
    /// Longest TOF, days.
    pub tof_max_days: f64,
}

/// Summary of a database file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Info {
    /// File.
    pub path: String,
    /// Schema version.
    pub schema_version: u32,
    /// Writer's moonhop version.
    pub moonhop_version: String,
    /// Config hash.
    pub config_hash: String,
    /// `database`, `shard` or `part`.
    pub kind: String,
    /// `K/N` for a shard.
    pub shard: Option<String>,
    /// Work items held.
    pub items: Vec<u64>,
    /// Rows.
    pub rows: usize,
    /// Rows with status `converged`.
    pub converged: usize,
    /// Distinct family names.
    pub families: usize,
    /// Distinct branches.
    pub branches: usize,
    /// v-infinity levels present, km/s.
    pub vinf_levels_kms: Vec<f64>,
    /// Largest theta0 gap counted as covered, deg.
    pub coverage_gap_deg: f64,
    /// Sum of the families' coverage over all levels, deg.
    pub theta0_coverage_total_deg: f64,
    /// (family, level) pairs whose coverage is the full circle (≥ 359°).
    pub full_circle: usize,
    /// One entry per (family, level), sorted by name then level.
    pub table: Vec<FamilyLevel>,
}

/// theta0 covered by the points `theta_deg` (any order, any range), counting gaps ≤ `max_gap`.
pub fn coverage_deg(theta_deg: &[f64], max_gap: f64) -> f64 {
    let mut t: Vec<f64> = theta_deg.iter().map(|x| x.rem_euclid(360.0)).filter(|x| x.is_finite()).collect();
    if t.len() < 2 {
        return 0.0;
    }
    t.sort_by(f64::total_cmp);
    let mut sum: f64 = t.windows(2).map(|w| w[1] - w[0]).filter(|g| *g <= max_gap).sum();
    let wrap = t[0] + 360.0 - t[t.len() - 1];
    if wrap <= max_gap {
        sum += wrap;
    }
    sum.min(360.0)
}

/// Summarises a database.
pub fn info(db: &Database) -> Info {
    let gap = 2.0 * db.meta.config.ds_max;
    #[derive(Default)]
    struct Acc {
        rows: usize,
        theta: Vec<f64>,
        branches: BTreeSet<u64>,
        tof_min: f64,
        tof_max: f64,
    }
    // Key: (name, vinf bits) — levels are exact config values, so bits identify them.
    let mut groups: BTreeMap<(String, u64), Acc> = BTreeMap::new();
    for t in &db.rows {
        let a = groups.entry((t.name.clone(), t.vinf_kms.to_bits())).or_insert_with(|| Acc {
            tof_min: f64::INFINITY,
            tof_max: f64::NEG_INFINITY,
            ..Acc::default()
        });
        a.rows += 1;
        a.branches.insert(t.branch_id);
        a.tof_min = a.tof_min.min(t.tof_days);
        a.tof_max = a.tof_max.max(t.tof_days);
        if t.status == Status::Converged {
            a.theta.push(t.theta0_deg);
        }
    }
    let mut table: Vec<FamilyLevel> = groups
        .into_iter()
        .map(|((name, vb), a)| FamilyLevel {
            name,
            vinf_kms: f64::from_bits(vb),
            rows: a.rows,
            converged: a.theta.len(),
            branches: a.branches.len(),
            theta0_coverage_deg: coverage_deg(&a.theta, gap),
            tof_min_days: a.tof_min,
            tof_max_days: a.tof_max,
        })
        .collect();
    table.sort_by(|a, b| a.name.cmp(&b.name).then(a.vinf_kms.total_cmp(&b.vinf_kms)));
    let mut levels: Vec<f64> = db.rows.iter().map(|t| t.vinf_kms).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let names: BTreeSet<&str> = db.rows.iter().map(|t| t.name.as_str()).collect();
    let branches: BTreeSet<u64> = db.rows.iter().map(|t| t.branch_id).collect();
    Info {
        path: db.path.display().to_string(),
        schema_version: db.meta.schema_version,
        moonhop_version: db.meta.moonhop_version.clone(),
        config_hash: db.meta.config_hash.clone(),
        kind: db.meta.kind.as_str().to_string(),
        shard: db.meta.shard.map(|s| s.to_string()),
        items: db.meta.items.clone(),
        rows: db.rows.len(),
        converged: db.rows.iter().filter(|t| t.status == Status::Converged).count(),
        families: names.len(),
        branches: branches.len(),
        vinf_levels_kms: levels,
        coverage_gap_deg: gap,
        theta0_coverage_total_deg: table.iter().map(|f| f.theta0_coverage_deg).sum(),
        full_circle: table.iter().filter(|f| f.theta0_coverage_deg >= 359.0).count(),
        table,
    }
}

impl Info {
    /// The human-readable report: a header, then one line per (family, level).
    pub fn to_table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let levels: Vec<String> = self.vinf_levels_kms.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(s, "{}: moonhop {}, schema {}, config {}", self.path, self.kind, self.schema_version, short(&self.config_hash));
        if let Some(sh) = &self.shard {
            let _ = writeln!(s, "shard {sh}, work items {:?}", self.items);
        }
        let _ = writeln!(
            s,
            "{} rows ({} converged), {} families, {} branches, v-infinity levels [{}] km/s, written by moonhop {}",
            self.rows,
            self.converged,
            self.families,
            self.branches,
            levels.join(", "),
            self.moonhop_version
        );
        let _ = writeln!(
            s,
            "theta0 coverage (gaps <= {} deg count): {:.1} deg summed over families and levels, {} full circles",
            self.coverage_gap_deg, self.theta0_coverage_total_deg, self.full_circle
        );
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "{:<12} {:>8} {:>7} {:>9} {:>8} {:>10} {:>9} {:>9}",
            "family", "vinf_kms", "rows", "converged", "branches", "theta0_cov", "tof_min_d", "tof_max_d"
        );
        for f in &self.table {
            let _ = writeln!(
                s,
                "{:<12} {:>8} {:>7} {:>9} {:>8} {:>10.1} {:>9.2} {:>9.2}",
                f.name, f.vinf_kms, f.rows, f.converged, f.branches, f.theta0_coverage_deg, f.tof_min_days, f.tof_max_days
            );
        }
        s
    }
}

fn short(h: &str) -> &str {
    &h[..12.min(h.len())]
}
