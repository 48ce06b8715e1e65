//! The build configuration of a database (TOML), its validation, its canonical hash, and the
//! work items it defines.
//!
//! Every key is optional in a file: a missing key takes its value from
//! [`BuildConfig::default`], which is the configuration in `data/default-build.toml`.
//! Unknown keys are errors.

use crate::error::{DbError, Result, config_err, io_err};
use moonhop_core::constants::R_EARTH;
use moonhop_core::propagate::TABLE_RTOL;
use moonhop_core::{Subscript, Tolerances};
use moonhop_families::continuation::{ContinuationConfig, LevelConfig};
use moonhop_families::rounds::Engine;
use moonhop_families::{CorrectorConfig, ScanConfig};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Longest TOF a build accepts, days (the scan's limit).
pub const MAX_TOF_DAYS: f64 = moonhop_families::scan::MAX_TOF_DAYS;
/// Largest departure v-infinity a build accepts, km/s.
pub const MAX_VINF_KMS: f64 = 5.0;
/// The corrector iterates until the miss is below `miss_tol_km * CONVERGE_FRACTION`, so that a
/// row still meets `miss_tol_km` when re-propagated at a tighter tolerance (the build's own
/// integration error at arrival is up to 5e-4 km at rtol 2e-14 over 180 days, `data/default-build.toml`).
pub const CONVERGE_FRACTION: f64 = 0.1;
/// Default of [`BuildConfig::seed_tof_margin_days`], days.
pub const DEFAULT_SEED_TOF_MARGIN_DAYS: f64 = 20.0;
/// Branch ids of work item `k` are `k * BRANCH_ID_STRIDE + j`.
pub const BRANCH_ID_STRIDE: u64 = 1_000_000;

/// Settings of a database build. Field order is the canonical order of the config hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuildConfig {
    /// Departure v-infinity levels, km/s, in build order.
    pub vinf_kms: Vec<f64>,
    /// Departure subscripts, `"i"` and/or `"o"`, in build order.
    pub departures: Vec<String>,
    /// Longest time of flight, days.
    pub max_tof_days: f64,
    /// Rows with more revolutions than this are dropped (no limit when absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_revs: Option<u32>,
    /// theta0 of the seed scans, deg, in order.
    pub seed_theta0_deg: Vec<f64>,
    /// Latitude grid step of the seed scans, deg.
    pub lat_step_deg: f64,
    /// Every converged row misses the Moon by less than this, km, also when re-propagated at a
    /// tighter tolerance (`moonhop validate`); the corrector iterates to a tenth of it
    /// ([`CONVERGE_FRACTION`]).
    pub miss_tol_km: f64,
    /// Relative tolerance of the integrator.
    pub rtol: f64,
    /// Relative tolerance of the seed scans' propagations (they only bracket transfers; every
    /// seed is then converged at `rtol`).
    pub scan_rtol: f64,
    /// Bisection levels of the seed scans' refinement of grid intervals whose ends' events cannot
    /// be paired (0: none; `moonhop_families::scan::scan_with`).
    pub scan_refine_levels: u32,
    /// Perigees below `R_EARTH + impact_alt_km` are Earth impacts, km.
    pub impact_alt_km: f64,
    /// Also seed from the 180° images of the seeds (re-corrected in the full model).
    pub mirror_seeds: bool,
    /// Extra seed scans in the middle of the widest theta0 holes left by the seeds (0: none).
    pub reseed_scans: usize,
    /// The seed and reseed scans reach this far past `max_tof_days`, days (0: not at all); a
    /// branch they meet only there is walked in theta0 until it enters the range, and traced
    /// from there (`moonhop_families::continuation::LevelConfig::seed_tof_margin_days`).
    pub seed_tof_margin_days: f64,
    /// Largest continuation step (scaled units: deg of latitude, days, deg of theta0); it bounds
    /// the theta0 spacing of a branch's rows.
    pub ds_max: f64,
    /// How the corrections and continuation steps propagate: `"batched"` (the lane-parallel
    /// integrator; bytes reproducible on one instruction set) or `"scalar"` (one propagation at
    /// a time; bytes reproducible on every machine).
    pub integrator: String,
}

impl Default for BuildConfig {
    /// The configuration of `data/default-build.toml` (a test checks that they agree).
    fn default() -> Self {
        Self {
            vinf_kms: vec![0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1],
            departures: vec!["i".into(), "o".into()],
            max_tof_days: 180.0,
            max_revs: None,
            seed_theta0_deg: vec![0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0],
            lat_step_deg: 0.05,
            miss_tol_km: 1e-3,
            rtol: 2e-14,
            scan_rtol: moonhop_families::scan::SCAN_RTOL,
            scan_refine_levels: moonhop_families::scan::REFINE_LEVELS,
            impact_alt_km: 100.0,
            mirror_seeds: true,
            reseed_scans: 4,
            seed_tof_margin_days: DEFAULT_SEED_TOF_MARGIN_DAYS,
            ds_max: 1.0,
            integrator: "batched".into(),
        }
    }
}

/// One unit of build work: a (v-infinity level, departure) pair; `id` is its index in config
/// order (levels outer, departures inner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkItem {
    /// Index in config order.
    pub id: u64,
    /// Departure v-infinity, km/s.
    pub vinf_kms: f64,
    /// Departure subscript.
    pub departure: Subscript,
}

fn finite_in(key: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<()> {
    if !v.is_finite() {
        return Err(config_err(key, format!("{v} is not finite")));
    }
    if !(lo..=hi).contains(&v) {
        return Err(config_err(key, format!("{v} {what}")));
    }
    Ok(())
}

impl BuildConfig {
    /// Parses a TOML document (unknown keys are errors) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: Self = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text.get(..s.start).unwrap_or(text).matches('\n').count() + 1);
            let msg = e.message().replace('\n', " ");
            match line {
                Some(l) => config_err(format!("line {l}"), msg),
                None => config_err("toml", msg),
            }
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn from_file(path: &Path) -> Result<Self> {
        if path.is_dir() {
            return Err(DbError::Config { key: path.display().to_string(), reason: "is a directory, not a TOML file".into() });
        }
        let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => DbError::NotFound { path: path.to_path_buf() },
            _ => io_err(path)(e),
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            DbError::Config { key, reason } => DbError::Config { key: format!("{}: {key}", path.display()), reason },
            other => other,
        })
    }

    /// Checks every key; the error names the key.
    pub fn validate(&self) -> Result<()> {
        if self.vinf_kms.is_empty() {
            return Err(config_err("vinf_kms", "must list at least one level"));
        }
        for (i, &v) in self.vinf_kms.iter().enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return Err(config_err("vinf_kms", format!("{v} must be positive and finite")));
            }
            if v > MAX_VINF_KMS {
                return Err(config_err("vinf_kms", format!("{v} is above {MAX_VINF_KMS} km/s")));
            }
            if self.vinf_kms[..i].contains(&v) {
                return Err(config_err("vinf_kms", format!("{v} is listed twice")));
            }
        }
        if self.departures.is_empty() {
            return Err(config_err("departures", "must list \"i\", \"o\" or both"));
        }
        for (i, d) in self.departures.iter().enumerate() {
            if Subscript::parse(d).is_err() {
                return Err(config_err("departures", format!("unknown departure {d:?}: expected \"i\" or \"o\"")));
            }
            if self.departures[..i].contains(d) {
                return Err(config_err("departures", format!("{d:?} is listed twice")));
            }
        }
        finite_in("max_tof_days", self.max_tof_days, f64::MIN_POSITIVE, MAX_TOF_DAYS, &format!("must lie in (0, {MAX_TOF_DAYS}]"))?;
        if self.seed_theta0_deg.is_empty() {
            return Err(config_err("seed_theta0_deg", "must list at least one theta0"));
        }
        for &t in &self.seed_theta0_deg {
            if !t.is_finite() {
                return Err(config_err("seed_theta0_deg", format!("{t} is not finite")));
            }
        }
        finite_in("lat_step_deg", self.lat_step_deg, moonhop_families::scan::MIN_LAT_STEP_DEG, 10.0, "must lie in [0.001, 10]")?;
        finite_in("miss_tol_km", self.miss_tol_km, f64::MIN_POSITIVE, 1e3, "must lie in (0, 1000]")?;
        let (lo, hi) = (*TABLE_RTOL.start(), *TABLE_RTOL.end());
        let rtol_range = format!("must lie in [{lo:e}, {hi:e}]");
        finite_in("rtol", self.rtol, lo, hi, &rtol_range)?;
        finite_in("scan_rtol", self.scan_rtol, lo, hi, &rtol_range)?;
        let max_levels = moonhop_families::scan::MAX_REFINE_LEVELS;
        if self.scan_refine_levels > max_levels {
            return Err(config_err("scan_refine_levels", format!("{} is more than {max_levels}", self.scan_refine_levels)));
        }
        // Up to the scan's limit, which refuses the end point itself (the backstop below).
        let max_alt = moonhop_families::scan::MAX_IMPACT_ALT_KM;
        finite_in("impact_alt_km", self.impact_alt_km, -R_EARTH, max_alt, "must lie in [-R_EARTH, A_MOON - R_EARTH)")?;
        let ds_min = ContinuationConfig::default().ds_min;
        finite_in("ds_max", self.ds_max, ds_min, 10.0, &format!("must lie in [{ds_min}, 10]"))?;
        if self.reseed_scans > 64 {
            return Err(config_err("reseed_scans", format!("{} is more than 64", self.reseed_scans)));
        }
        let room = MAX_TOF_DAYS - self.max_tof_days;
        finite_in("seed_tof_margin_days", self.seed_tof_margin_days, 0.0, room, &format!("must lie in [0, {room}] (max_tof_days plus it at most {MAX_TOF_DAYS})"))?;
        if !["batched", "scalar"].contains(&self.integrator.as_str()) {
            return Err(config_err("integrator", format!("{:?} is neither \"batched\" nor \"scalar\"", self.integrator)));
        }
        // Backstop: the engine's own checks.
        self.level_config().scan.validate().map_err(|e| config_err("scan", e.to_string()))?;
        Ok(())
    }

    /// The departure subscripts, parsed (call after [`Self::validate`]).
    pub fn subscripts(&self) -> Vec<Subscript> {
        self.departures.iter().filter_map(|d| Subscript::parse(d).ok()).collect()
    }

    /// The work items, in config order.
    pub fn work_items(&self) -> Vec<WorkItem> {
        let subs = self.subscripts();
        let mut out = Vec::new();
        for &v in &self.vinf_kms {
            for &s in &subs {
                out.push(WorkItem { id: out.len() as u64, vinf_kms: v, departure: s });
            }
        }
        out
    }

    /// Integration tolerances of the build.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances::with_rtol(self.rtol)
    }

    /// The integrator of the corrections and continuation steps (call after [`Self::validate`]).
    pub fn engine(&self) -> Engine {
        if self.integrator == "scalar" { Engine::Scalar } else { Engine::Batched }
    }

    /// The engine's level settings for this config.
    pub fn level_config(&self) -> LevelConfig {
        let scan = ScanConfig {
            lat_step_deg: self.lat_step_deg,
            max_tof_days: self.max_tof_days,
            impact_alt_km: self.impact_alt_km,
            rtol: self.scan_rtol,
            refine_levels: self.scan_refine_levels,
            corrector: CorrectorConfig { miss_tol_km: self.miss_tol_km * CONVERGE_FRACTION, tol: self.tolerances(), ..CorrectorConfig::default() },
            ..ScanConfig::default()
        };
        let d = ContinuationConfig::default();
        let continuation = ContinuationConfig { ds_max: self.ds_max, ds_init: d.ds_init.min(self.ds_max), ..d };
        LevelConfig {
            scan,
            continuation,
            seed_theta0_deg: self.seed_theta0_deg.clone(),
            mirror_seeds: self.mirror_seeds,
            reseed_scans: self.reseed_scans,
            seed_tof_margin_days: self.seed_tof_margin_days,
        }
    }

    /// The config as TOML (what the database metadata records).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The canonical form: compact JSON with fields in declaration order and shortest
    /// round-trip floats.
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// SHA-256 of the canonical form, hex: two configs that build the same database have the
    /// same hash.
    pub fn hash(&self) -> String {
        hex(&Sha256::digest(self.canonical_json().as_bytes()))
    }
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A shard of a build: `k` of `n`, 1-based (`--shard K/N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based index.
    pub k: u64,
    /// Number of shards.
    pub n: u64,
}

impl Shard {
    /// Parses `K/N` with `1 <= K <= N`.
    pub fn parse(s: &str) -> Result<Self> {
        let bad = |reason: &str| DbError::InvalidArgument { name: "--shard", value: s.to_string(), reason: reason.to_string() };
        let (k, n) = s.split_once('/').ok_or_else(|| bad("expected K/N, e.g. 1/2"))?;
        let k: u64 = k.trim().parse().map_err(|_| bad("K is not a whole number"))?;
        let n: u64 = n.trim().parse().map_err(|_| bad("N is not a whole number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(bad("need 1 <= K <= N"));
        }
        Ok(Self { k, n })
    }

    /// Does this shard build item `id`?
    pub fn owns(&self, id: u64) -> bool {
        id % self.n == self.k - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A build's tolerances and a scan's accept the same range: its ends, not a hair beyond.
    #[test]
    fn build_and_scan_accept_the_same_rtol() {
        let (lo, hi) = (*TABLE_RTOL.start(), *TABLE_RTOL.end());
        for (r, ok) in [(lo, true), (hi, true), (1e-12, true), (lo * 0.9, false), (hi * 1.1, false), (f64::NAN, false)] {
            let rtol = BuildConfig { rtol: r, ..BuildConfig::default() };
            assert_eq!(rtol.validate().is_ok(), ok, "rtol {r}");
            let scan = BuildConfig { scan_rtol: r, ..BuildConfig::default() };
            assert_eq!(scan.validate().is_ok(), ok, "scan_rtol {r}");
            let mut level = BuildConfig::default().level_config();
            level.scan.rtol = r;
            assert_eq!(level.scan.validate().is_ok(), ok, "the scan's own rtol {r}");
        }
    }

    /// The seed scans' margin past `max_tof_days` keeps their TOF within `MAX_TOF_DAYS`.
    #[test]
    fn seed_tof_margin_days_stays_within_the_longest_tof() {
        let room = MAX_TOF_DAYS - BuildConfig::default().max_tof_days;
        for (m, ok) in [(0.0, true), (20.0, true), (room, true), (room + 1e-9, false), (-1.0, false), (f64::NAN, false), (f64::INFINITY, false)] {
            let cfg = BuildConfig { seed_tof_margin_days: m, ..BuildConfig::default() };
            assert_eq!(cfg.validate().is_ok(), ok, "seed_tof_margin_days {m}");
        }
        let at_max = BuildConfig { max_tof_days: MAX_TOF_DAYS, seed_tof_margin_days: 0.0, ..BuildConfig::default() };
        assert!(at_max.validate().is_ok());
        assert!(BuildConfig { seed_tof_margin_days: 1.0, ..at_max }.validate().is_err());
    }
}
