//! Database builds from Python: `build_plan`, `build` and `merge` over the `moonhop-db` build
//! driver (the same code as `moonhop build` and `moonhop merge`).
//!
//! A config comes either as the path of a TOML file (`config_path`) or as a JSON document
//! (`config_json`, what `moonhop.build` makes of a dict); exactly one of the two. Both are
//! parsed into the same `BuildConfig` (unknown keys are errors) and validated before any work
//! starts. The builds run with the GIL released; every error is mapped by
//! [`Failure::from_db`].

use crate::errors::{Failure, guarded};
use moonhop_db::info::Info;
use moonhop_db::{BuildConfig, BuildOptions, Shard};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

type Outcome<T> = Result<T, Failure>;

/// Parses and validates the config given as a TOML file or a JSON document.
fn load_config(config_path: Option<&Path>, config_json: Option<&str>) -> Outcome<BuildConfig> {
    match (config_path, config_json) {
        (Some(p), None) => Ok(BuildConfig::from_file(p)?),
        (None, Some(text)) => {
            let cfg: BuildConfig = serde_json::from_str(text).map_err(|e| Failure::Input(format!("config: {e}")))?;
            cfg.validate()?;
            Ok(cfg)
        }
        (None, None) => Err(Failure::Input("give a build config: config_path or config_json".into())),
        (Some(_), Some(_)) => Err(Failure::Input("give config_path or config_json, not both".into())),
    }
}

/// Fails with `NotFound` when the directory that would hold `out` does not exist.
fn check_parent(out: &Path) -> Outcome<()> {
    match out.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(parent) if !parent.is_dir() => {
            Err(Failure::NotFound("No such directory".into(), parent.display().to_string()))
        }
        _ => Ok(()),
    }
}

fn put_info(d: &Bound<'_, PyDict>, info: &Info) -> PyResult<()> {
    d.set_item("config_hash", &info.config_hash)?;
    d.set_item("kind", &info.kind)?;
    d.set_item("shard", info.shard.clone())?;
    d.set_item("items", info.items.clone())?;
    d.set_item("rows", info.rows)?;
    d.set_item("converged", info.converged)?;
    d.set_item("families", info.families)?;
    let names: BTreeSet<&str> = info.table.iter().map(|f| f.name.as_str()).collect();
    d.set_item("names", names.into_iter().collect::<Vec<&str>>())?;
    d.set_item("branches", info.branches)?;
    d.set_item("vinf_levels_kms", info.vinf_levels_kms.clone())?;
    d.set_item("schema_version", info.schema_version)?;
    d.set_item("moonhop_version", &info.moonhop_version)?;
    Ok(())
}

/// Parses and validates a build config and checks an output path, without building.
///
/// Returns a dict: `config_hash` (SHA-256 hex of the canonical config, as stored in the
/// database), `config_json` (the canonical JSON, every key, defaults filled in), `config_toml`,
/// `work_items` (list of `(id, vinf_kms, departure)` in build order) and `out_status`:
/// `"absent"`, `"up_to_date"` (`out` already holds this build) or `"replace"` (it exists and
/// `force` is true). Raises as `build` would for a bad config or an `out` of another config.
#[pyfunction]
#[pyo3(signature = (out, config_path=None, config_json=None, force=false))]
pub fn build_plan<'py>(
    py: Python<'py>,
    out: PathBuf,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    force: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (config, status) = py
        .detach(|| {
            guarded(|| {
                let config = load_config(config_path.as_deref(), config_json.as_deref())?;
                check_parent(&out)?;
                let status = moonhop_db::output_status(&config, &out, None, force)?.as_str();
                Ok((config, status))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("config_hash", config.hash())?;
    d.set_item("config_json", config.canonical_json())?;
    d.set_item("config_toml", config.to_toml())?;
    let items: Vec<(u64, f64, String)> =
        config.work_items().iter().map(|it| (it.id, it.vinf_kms, it.departure.as_char().to_string())).collect();
    d.set_item("work_items", items)?;
    d.set_item("out_status", status)?;
    Ok(d)
}

/// Builds the database of a config (or one shard `"K/N"` of it) into `out` with the
/// resumable build driver of `moonhop build`: finished work items are kept in `OUT.parts/`
/// until `out` is written, so an interrupted build resumes; `out` of another config is refused
/// unless `force`. `threads`: worker threads (default one per core); `progress`: draw a
/// progress bar on stderr when it is a terminal.
///
/// Returns a dict: `out`, `up_to_date`, `items_total`, `items_computed`, `items_reused`,
/// `wall_s` (s), and the contents of `out`: `config_hash`, `kind`, `shard`, `items`, `rows`,
/// `converged`, `families`, `names`, `branches`, `vinf_levels_kms`, `schema_version`,
/// `moonhop_version`.
#[pyfunction]
#[pyo3(signature = (out, config_path=None, config_json=None, threads=None, shard=None, force=false, progress=true, keep_parts=false))]
#[allow(clippy::too_many_arguments)]
pub fn build<'py>(
    py: Python<'py>,
    out: PathBuf,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    threads: Option<i64>,
    shard: Option<String>,
    force: bool,
    progress: bool,
    keep_parts: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let threads = crate::check_threads(threads).map_err(|f| f.into_pyerr(py))?;
    let summary = py
        .detach(|| {
            guarded(|| {
                let config = load_config(config_path.as_deref(), config_json.as_deref())?;
                let shard = shard.as_deref().map(Shard::parse).transpose()?;
                check_parent(&out)?;
                let opts = BuildOptions { threads: threads.unwrap_or(0), shard, force, progress, keep_parts };
                Ok(moonhop_db::build(&config, &out, &opts)?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("out", summary.out.display().to_string())?;
    d.set_item("up_to_date", summary.up_to_date)?;
    d.set_item("items_total", summary.items_total)?;
    d.set_item("items_computed", summary.items_computed)?;
    d.set_item("items_reused", summary.items_reused)?;
    d.set_item("wall_s", summary.wall_s)?;
    put_info(&d, &summary.info)?;
    Ok(d)
}

/// Combines the shard files of one build into the full database at `out` (`moonhop merge`):
/// refuses shards of different configs, overlapping shards and an incomplete set, and an `out`
/// of another config. Returns a dict with the contents of `out` as `build` does (no `wall_s`).
#[pyfunction]
pub fn merge<'py>(py: Python<'py>, out: PathBuf, shards: Vec<PathBuf>) -> PyResult<Bound<'py, PyDict>> {
    let info = py
        .detach(|| {
            guarded(|| {
                check_parent(&out)?;
                Ok(moonhop_db::merge(&out, &shards)?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("out", out.display().to_string())?;
    put_info(&d, &info)?;
    Ok(d)
}
