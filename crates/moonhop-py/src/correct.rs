//! Re-correction of transfers from guesses (`correct`), optionally continued in v-infinity from
//! the level of the guess to another one: what `Chain.refine` and the optimiser's start guesses
//! run (`Database.transfer` goes through `ChainIndex.transfer`, `moonhop_chains::exact`).
//!
//! The algorithm is `moonhop_families::vinf` (correction, continuation in v-infinity, the rows
//! of failed entries); this module checks the arguments, releases the GIL and converts. An
//! entry whose correction fails is not an error: it comes back with its status
//! (`max_iterations`, `singular`, `integration_failed`, `out_of_range`) and NaN in the columns
//! it could not fill. Only bad arguments raise.

use crate::errors::{Failure, guarded};
use crate::{
    Outcome, bad, check_finite, check_lat, check_positive, check_threads, on_pool, put_f64,
    tolerances,
};
use moonhop_core::constants::{R_EARTH, SECONDS_PER_DAY};
use moonhop_core::{Departure, Subscript};
use moonhop_families::vinf::{Corrected, Guess, correct_all};
use moonhop_families::{CorrectorConfig, Transfer};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn same_len(name: &str, n: usize, v: &[f64]) -> Outcome<()> {
    if v.len() == n {
        Ok(())
    } else {
        Err(bad(
            name,
            format!("an array of length {}", v.len()),
            &format!("expected length {n}"),
        ))
    }
}

/// Corrects every entry `(vinf_kms[k], theta0_deg[k], departure[k], lat_deg[k], tof_days[k])`
/// (a guess: latitude deg, TOF days) to a transfer that meets the Moon, Newton on (latitude,
/// TOF) at fixed v-infinity and theta0 (SPEC §4), until the miss is below `miss_tol_km`.
/// With `vinf_to_kms`, each converged entry is then continued in v-infinity to `vinf_to_kms[k]`
/// (km/s) with steps of at most `max_step_kms`. Returns a dict of columns: the database columns
/// (see SCHEMA.md; `status` is the outcome of the last correction, NaN where an entry has no
/// solution) plus `vinf_steps` (continuation steps taken).
#[pyfunction]
#[pyo3(signature = (vinf_kms, theta0_deg, departure, lat_deg, tof_days, vinf_to_kms=None, max_step_kms=0.02, miss_tol_km=1e-4, max_iterations=25, rtol=None, impact_alt_km=100.0, threads=None))]
#[allow(clippy::too_many_arguments)]
pub fn correct<'py>(
    py: Python<'py>,
    vinf_kms: Vec<f64>,
    theta0_deg: Vec<f64>,
    departure: Vec<String>,
    lat_deg: Vec<f64>,
    tof_days: Vec<f64>,
    vinf_to_kms: Option<Vec<f64>>,
    max_step_kms: f64,
    miss_tol_km: f64,
    max_iterations: i64,
    rtol: Option<f64>,
    impact_alt_km: f64,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    let checked = (|| -> Outcome<_> {
        let n = vinf_kms.len();
        same_len("theta0_deg", n, &theta0_deg)?;
        same_len("lat_deg", n, &lat_deg)?;
        same_len("tof_days", n, &tof_days)?;
        if departure.len() != n {
            return Err(bad(
                "departure",
                format!("a list of length {}", departure.len()),
                &format!("expected length {n}"),
            ));
        }
        if let Some(v) = &vinf_to_kms {
            same_len("vinf_to_kms", n, v)?;
        }
        check_positive("max_step_kms", max_step_kms)?;
        check_positive("miss_tol_km", miss_tol_km)?;
        check_finite("impact_alt_km", impact_alt_km)?;
        if impact_alt_km < 0.0 {
            return Err(bad("impact_alt_km", impact_alt_km, "must be >= 0"));
        }
        if !(1..=1000).contains(&max_iterations) {
            return Err(bad(
                "max_iterations",
                max_iterations,
                "must lie in [1, 1000]",
            ));
        }
        let threads = check_threads(threads)?;
        let tol = tolerances(rtol)?;
        let mut entries = Vec::with_capacity(n);
        for k in 0..n {
            let entry = || -> Outcome<Guess> {
                check_positive("vinf_kms", vinf_kms[k])?;
                check_finite("theta0_deg", theta0_deg[k])?;
                check_lat("lat_deg", lat_deg[k])?;
                check_positive("tof_days", tof_days[k])?;
                let to = match &vinf_to_kms {
                    Some(v) => check_positive("vinf_to_kms", v[k])?,
                    None => vinf_kms[k],
                };
                let sub = Subscript::parse(&departure[k])?;
                let dep = Departure::new(
                    vinf_kms[k],
                    theta0_deg[k].to_radians(),
                    sub,
                    lat_deg[k].to_radians(),
                )?;
                Ok(Guess {
                    dep,
                    tof_s: tof_days[k] * SECONDS_PER_DAY,
                    vinf_to_kms: to,
                })
            };
            entries.push(entry().map_err(|f| f.context(&format!("entry {k}")))?);
        }
        let cfg = CorrectorConfig {
            miss_tol_km,
            max_iterations: max_iterations as u32,
            tol,
            ..CorrectorConfig::default()
        };
        Ok((entries, cfg, threads, R_EARTH + impact_alt_km))
    })();
    let (entries, cfg, threads, impact_km) = checked.map_err(|f| f.into_pyerr(py))?;
    let out: Vec<Corrected> = py
        .detach(|| guarded(|| on_pool(threads, || correct_all(&entries, &cfg, max_step_kms, impact_km))))
        .map_err(|f: Failure| f.into_pyerr(py))?;
    let rows: Vec<Transfer> = out.iter().map(|o| o.transfer.clone()).collect();
    let d = transfers_dict(py, &rows)?;
    d.set_item(
        "vinf_steps",
        out.iter().map(|o| o.steps).collect::<Vec<u32>>(),
    )?;
    Ok(d)
}

/// The database columns of `rows` as a dict, in the order of `moonhop_db::schema::COLUMNS`
/// (numpy arrays for floats, lists otherwise; NaN where a float is missing).
pub fn transfers_dict<'py>(py: Python<'py>, rows: &[Transfer]) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_db::schema::{COLUMNS, Cell, ColumnType, cells};
    let d = PyDict::new(py);
    for c in &COLUMNS {
        let v = cells(rows, c);
        match c.ty {
            ColumnType::F64 => put_f64(&d, c.name, v.iter().map(|x| if let Cell::F64(f) = x { *f } else { f64::NAN }).collect())?,
            ColumnType::Str => d.set_item(c.name, v.iter().map(|x| if let Cell::Str(s) = x { s.to_string() } else { String::new() }).collect::<Vec<_>>())?,
            ColumnType::U64 => d.set_item(c.name, v.iter().map(|x| if let Cell::U64(u) = x { *u } else { 0 }).collect::<Vec<u64>>())?,
            ColumnType::U32 => d.set_item(c.name, v.iter().map(|x| if let Cell::U32(u) = x { *u } else { 0 }).collect::<Vec<u32>>())?,
            ColumnType::Bool => d.set_item(c.name, v.iter().map(|x| matches!(x, Cell::Bool(true))).collect::<Vec<bool>>())?,
            ColumnType::ListF64 => {
                d.set_item(c.name, v.iter().map(|x| if let Cell::ListF64(l) = x { l.to_vec() } else { Vec::new() }).collect::<Vec<_>>())?
            }
        }
    }
    Ok(d)
}
