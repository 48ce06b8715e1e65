//! Re-correction of transfers from guesses (`correct`), optionally continued in v-infinity from
//! the level of the guess to another one: what `Database.transfer` and `Chain.refine` run.
//!
//! Every entry is independent and corrected in parallel with the GIL released. An entry whose
//! correction fails is not an error: it comes back with its status (`max_iterations`,
//! `singular`, `integration_failed`, `out_of_range`) and NaN in the columns it could not fill.
//! Only bad arguments raise.

use crate::errors::{Failure, guarded};
use crate::{
    Outcome, bad, check_finite, check_lat, check_positive, check_threads, on_pool, put_f64,
    tolerances,
};
use moonhop_core::constants::{R_EARTH, SECONDS_PER_DAY};
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::corrector::correct as newton;
use moonhop_families::transfer::describe;
use moonhop_families::{CorrectorConfig, Report, Status, Transfer};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

/// Smallest v-infinity step of the continuation before it gives up, km/s.
const MIN_VINF_STEP_KMS: f64 = 1e-4;

/// One entry: the departure guess and where to continue it.
#[derive(Debug, Clone, Copy)]
struct Entry {
    dep: Departure,
    tof_s: f64,
    vinf_to_kms: f64,
}

/// The outcome of one entry: the last correction, its description when it has one, and the
/// v-infinity steps taken.
struct Outcome1 {
    report: Report,
    dep: Departure,
    transfer: Option<Transfer>,
    steps: u32,
}

fn described(dep: Departure, report: Report, tol: &Tolerances, impact_km: f64) -> Outcome1 {
    let transfer = if report.status == Status::Converged {
        describe(&dep, &report, tol, impact_km)
    } else {
        None
    };
    let report = match (&transfer, report.status) {
        // A converged solution that cannot be re-propagated with events: report it as such.
        (None, Status::Converged) => Report {
            status: Status::IntegrationFailed,
            ..report
        },
        _ => report,
    };
    Outcome1 {
        report,
        dep,
        transfer,
        steps: 0,
    }
}

/// Corrects at the guess's v-infinity, then walks in v-infinity to `vinf_to_kms` with steps of
/// at most `max_step_kms` (secant predictor on (lat, TOF), halved on failure).
fn run(e: &Entry, cfg: &CorrectorConfig, max_step_kms: f64, impact_km: f64) -> Outcome1 {
    let first = newton(&e.dep, e.tof_s, cfg);
    if first.status != Status::Converged || e.vinf_to_kms == e.dep.vinf_kms {
        return described(e.dep.with_lat(first.lat_rad), first, &cfg.tol, impact_km);
    }
    // (vinf, lat, tof) of the last two solutions.
    let mut prev: Option<(f64, f64, f64)> = None;
    let mut cur = (e.dep.vinf_kms, first.lat_rad, first.tof_s);
    let mut last = first;
    let mut step = max_step_kms.min((e.vinf_to_kms - cur.0).abs());
    let mut steps = 0u32;
    while cur.0 != e.vinf_to_kms {
        let dir = (e.vinf_to_kms - cur.0).signum();
        let v = if (e.vinf_to_kms - cur.0).abs() <= step {
            e.vinf_to_kms
        } else {
            cur.0 + dir * step
        };
        let (lat, tof) = match prev {
            Some(p) if p.0 != cur.0 => {
                let u = (v - cur.0) / (cur.0 - p.0);
                (cur.1 + u * (cur.1 - p.1), cur.2 + u * (cur.2 - p.2))
            }
            _ => (cur.1, cur.2),
        };
        let r = match Departure::new(
            v,
            e.dep.theta0_rad,
            e.dep.subscript,
            lat.clamp(-1.5707, 1.5707),
        ) {
            Ok(d) => newton(&d, tof, cfg),
            Err(_) => Report {
                status: Status::OutOfRange,
                lat_rad: lat,
                tof_s: tof,
                miss_km: f64::NAN,
                iterations: 0,
            },
        };
        steps += 1;
        if r.status == Status::Converged {
            prev = Some(cur);
            cur = (v, r.lat_rad, r.tof_s);
            last = r;
            step = (step * 1.5).min(max_step_kms);
        } else {
            step *= 0.5;
            if step < MIN_VINF_STEP_KMS {
                let dep = Departure {
                    vinf_kms: v,
                    lat_rad: r.lat_rad,
                    ..e.dep
                };
                return Outcome1 {
                    report: r,
                    dep,
                    transfer: None,
                    steps,
                };
            }
        }
    }
    let dep = Departure {
        vinf_kms: cur.0,
        lat_rad: cur.1,
        ..e.dep
    };
    let mut out = described(dep, last, &cfg.tol, impact_km);
    out.steps = steps;
    out
}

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
            let entry = || -> Outcome<Entry> {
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
                Ok(Entry {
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
    let out: Vec<Outcome1> = py
        .detach(|| {
            guarded(|| {
                on_pool(threads, || {
                    entries
                        .par_iter()
                        .map(|e| run(e, &cfg, max_step_kms, impact_km))
                        .collect()
                })
            })
        })
        .map_err(|f: Failure| f.into_pyerr(py))?;
    let rows: Vec<Transfer> = out.iter().map(row_of).collect();
    let d = transfers_dict(py, &rows)?;
    d.set_item(
        "vinf_steps",
        out.iter().map(|o| o.steps).collect::<Vec<u32>>(),
    )?;
    Ok(d)
}

/// The row of an outcome; without a description, the departure and the corrector's last
/// iterate with NaN elsewhere.
fn row_of(o: &Outcome1) -> Transfer {
    if let Some(t) = &o.transfer {
        let mut t = t.clone();
        t.iterations = o.report.iterations;
        return t;
    }
    Transfer {
        name: String::new(),
        branch_id: 0,
        branch_seq: 0,
        revs: 0,
        rev_days: Vec::new(),
        vinf_kms: o.dep.vinf_kms,
        theta0_deg: o.dep.theta0_rad.to_degrees().rem_euclid(360.0),
        departure: o.dep.subscript,
        lat0_deg: o.report.lat_rad.to_degrees(),
        tof_days: o.report.tof_s / SECONDS_PER_DAY,
        vinf_f_kms: f64::NAN,
        arrival: o.dep.subscript,
        lat_f_deg: f64::NAN,
        theta_f_deg: f64::NAN,
        miss_km: o.report.miss_km,
        perigee_km: f64::NAN,
        apogee_km: f64::NAN,
        apogee_angle_deg: f64::NAN,
        jacobi: f64::NAN,
        mirrored: false,
        status: o.report.status,
        iterations: o.report.iterations,
    }
}

/// The database columns of `rows` as a dict (numpy arrays for numbers, lists for strings).
pub fn transfers_dict<'py>(py: Python<'py>, rows: &[Transfer]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let strs = |f: &dyn Fn(&Transfer) -> String| -> Vec<String> { rows.iter().map(f).collect() };
    d.set_item("name", strs(&|t| t.name.clone()))?;
    d.set_item(
        "branch_id",
        rows.iter().map(|t| t.branch_id).collect::<Vec<u64>>(),
    )?;
    d.set_item(
        "branch_seq",
        rows.iter().map(|t| t.branch_seq).collect::<Vec<u32>>(),
    )?;
    d.set_item("revs", rows.iter().map(|t| t.revs).collect::<Vec<u32>>())?;
    d.set_item(
        "rev_days",
        rows.iter()
            .map(|t| t.rev_days.clone())
            .collect::<Vec<Vec<f64>>>(),
    )?;
    let cols: [(&str, fn(&Transfer) -> f64); 12] = [
        ("vinf_kms", |t| t.vinf_kms),
        ("theta0_deg", |t| t.theta0_deg),
        ("lat0_deg", |t| t.lat0_deg),
        ("tof_days", |t| t.tof_days),
        ("vinf_f_kms", |t| t.vinf_f_kms),
        ("lat_f_deg", |t| t.lat_f_deg),
        ("theta_f_deg", |t| t.theta_f_deg),
        ("miss_km", |t| t.miss_km),
        ("perigee_km", |t| t.perigee_km),
        ("apogee_km", |t| t.apogee_km),
        ("apogee_angle_deg", |t| t.apogee_angle_deg),
        ("jacobi", |t| t.jacobi),
    ];
    for (name, f) in &cols {
        put_f64(&d, name, rows.iter().map(f).collect())?;
    }
    d.set_item("departure", strs(&|t| t.departure.as_char().to_string()))?;
    d.set_item("arrival", strs(&|t| t.arrival.as_char().to_string()))?;
    d.set_item(
        "mirrored",
        rows.iter().map(|t| t.mirrored).collect::<Vec<bool>>(),
    )?;
    d.set_item("status", strs(&|t| t.status.as_str().to_string()))?;
    d.set_item(
        "iterations",
        rows.iter().map(|t| t.iterations).collect::<Vec<u32>>(),
    )?;
    Ok(d)
}
