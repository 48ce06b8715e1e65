//! `moonhop._moonhop`: the compiled core of the `moonhop` Python package.
//!
//! A thin layer over `moonhop-core`: it converts arguments (degrees, days) to the core's units
//! (rad, s), validates every input before any work starts, releases the GIL around the
//! integrations ([`Python::detach`]) and maps every Rust error onto the exception hierarchy of
//! [`errors`]. Results are dicts of numpy arrays; the pure-Python package builds DataFrames.
//!
//! Units at this edge: km, km/s, days, degrees; STMs are those of the `eci` state
//! `(x_km, y_km, vx_kms, vy_kms)`, `stm_ij = d final_i / d initial_j`.

mod build;
mod chains;
mod correct;
mod ephem;
mod errors;
mod lowthrust;
mod oem;
mod pattern;
mod tables;

use errors::{Failure, IntegrationError, MoonhopError, guarded};
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_core::frames::{se_rot_to, stm_se_rot_to_eci};
use moonhop_core::propagate::{FinalEci, final_eci, sample, sample_stm, tof_s_from_days};
use moonhop_families::threads::{MAX_THREADS, par_map_indices};
use moonhop_core::{Departure, Frame, Subscript, Tolerances, jacobi::jacobi};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt};

/// Fewest samples of a trajectory (its two ends).
const MIN_POINTS: i64 = 2;
/// Most samples of a trajectory.
const MAX_POINTS: i64 = 1_000_000;

type Outcome<T> = Result<T, Failure>;

fn bad(name: &str, value: impl std::fmt::Display, reason: &str) -> Failure {
    Failure::Input(format!("invalid {name} = {value}: {reason}"))
}

fn check_finite(name: &str, v: f64) -> Outcome<f64> {
    if v.is_finite() { Ok(v) } else { Err(bad(name, v, "must be finite")) }
}

fn check_positive(name: &str, v: f64) -> Outcome<f64> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(bad(name, v, "must be positive and finite")) }
}

fn check_lat(name: &str, v: f64) -> Outcome<f64> {
    check_finite(name, v)?;
    if (-90.0..=90.0).contains(&v) { Ok(v) } else { Err(bad(name, v, "must lie in [-90, 90]")) }
}

/// The departure conditions shared by every entry of a call.
#[derive(Debug, Clone, Copy)]
struct Leg {
    vinf_kms: f64,
    theta0_rad: f64,
    subscript: Subscript,
}

impl Leg {
    fn new(vinf_kms: f64, theta0_deg: f64, departure: &str) -> Outcome<Self> {
        check_positive("vinf_kms", vinf_kms)?;
        check_finite("theta0_deg", theta0_deg)?;
        let subscript = Subscript::parse(departure)?;
        Ok(Self { vinf_kms, theta0_rad: theta0_deg.to_radians(), subscript })
    }

    /// The departure at `lat_deg` (already checked).
    fn at(&self, lat_deg: f64) -> Outcome<Departure> {
        Ok(Departure::new(self.vinf_kms, self.theta0_rad, self.subscript, lat_deg.to_radians())?)
    }
}

fn check_threads(threads: Option<i64>) -> Outcome<Option<usize>> {
    match threads {
        None => Ok(None),
        Some(n) if n >= 1 && n.unsigned_abs() <= MAX_THREADS as u64 => Ok(Some(n as usize)),
        Some(n) => Err(bad("threads", n, &format!("must lie in [1, {MAX_THREADS}]"))),
    }
}

fn tolerances(rtol: Option<f64>) -> Outcome<Tolerances> {
    let mut tol = Tolerances::default();
    if let Some(r) = rtol {
        if !(r.is_finite() && r > 0.0 && r < 1.0) {
            return Err(bad("rtol", r, "must lie in (0, 1)"));
        }
        tol = Tolerances::with_rtol(r);
    }
    tol.validate()?;
    Ok(tol)
}

/// A sampled trajectory in its output frame.
struct Trajectory {
    t_days: Vec<f64>,
    states: Vec<[f64; 4]>,
    stms: Option<Vec<[[f64; 4]; 4]>>,
    steps: usize,
}

/// `n` equally spaced times from 0 to `tof_days` inclusive (the last one exactly `tof_days`).
fn sample_times_days(tof_days: f64, n: usize) -> Vec<f64> {
    let last = n - 1;
    (0..n).map(|k| if k == last { tof_days } else { tof_days * k as f64 / last as f64 }).collect()
}

fn trajectory(
    dep: &Departure,
    tof_days: f64,
    n: usize,
    frame: Frame,
    stm: bool,
    tol: &Tolerances,
) -> Outcome<Trajectory> {
    let t_days = sample_times_days(tof_days, n);
    let t_s: Vec<f64> = t_days.iter().map(|d| d * SECONDS_PER_DAY).collect();
    let y0 = dep.state_se_rot();
    let th = dep.theta0_rad;
    if stm {
        let (v, stats) = sample_stm(&y0, &t_s, tol)?;
        let states = v.iter().zip(&t_s).map(|((s, _), &t)| se_rot_to(frame, th, t, s)).collect();
        let stms = v.iter().zip(&t_s).map(|((_, phi), &t)| stm_se_rot_to_eci(t, phi)).collect();
        Ok(Trajectory { t_days, states, stms: Some(stms), steps: stats.accepted })
    } else {
        let (v, stats) = sample(&y0, &t_s, tol)?;
        let states = v.iter().zip(&t_s).map(|(s, &t)| se_rot_to(frame, th, t, s)).collect();
        Ok(Trajectory { t_days, states, stms: None, steps: stats.accepted })
    }
}

/// Runs `f` on a local pool of `threads` workers, or on rayon's global pool.
fn on_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Outcome<T> {
    moonhop_families::threads::on_pool(threads, f).map_err(|e| Failure::Internal(e.to_string()))
}

/// A latitude or TOF argument: one value for every entry, or one per entry.
enum Column {
    Scalar(f64),
    Array(Vec<f64>),
}

impl Column {
    fn extract(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Self> {
        if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
            return Ok(Self::Array(a.as_array().iter().copied().collect()));
        }
        if !obj.is_instance_of::<PyBool>() && (obj.is_instance_of::<PyFloat>() || obj.is_instance_of::<PyInt>()) {
            return Ok(Self::Scalar(obj.extract::<f64>()?));
        }
        Err(PyTypeError::new_err(format!(
            "{name} must be a float or a 1-D float64 numpy array, not {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".to_string())
        )))
    }

    fn len(&self) -> Option<usize> {
        match self {
            Self::Scalar(_) => None,
            Self::Array(v) => Some(v.len()),
        }
    }

    fn into_vec(self, n: usize) -> Vec<f64> {
        match self {
            Self::Scalar(x) => vec![x; n],
            Self::Array(v) => v,
        }
    }
}

/// Broadcasts `lat` and `tof` to one common length.
fn broadcast(lat: Column, tof: Column) -> Outcome<(Vec<f64>, Vec<f64>)> {
    let n = match (lat.len(), tof.len()) {
        (Some(a), Some(b)) if a != b => {
            return Err(Failure::Input(format!("lat_deg and tof_days must have equal lengths, got {a} and {b}")));
        }
        (Some(a), _) => a,
        (None, Some(b)) => b,
        (None, None) => 1,
    };
    Ok((lat.into_vec(n), tof.into_vec(n)))
}

fn put_f64<'py>(d: &Bound<'py, PyDict>, name: &str, v: Vec<f64>) -> PyResult<()> {
    d.set_item(name, PyArray1::from_vec(d.py(), v))
}

fn put_stm<'py>(d: &Bound<'py, PyDict>, stms: &[[[f64; 4]; 4]]) -> PyResult<()> {
    for i in 0..4 {
        for j in 0..4 {
            put_f64(d, &format!("stm_{i}{j}"), stms.iter().map(|m| m[i][j]).collect())?;
        }
    }
    Ok(())
}

fn put_states<'py>(d: &Bound<'py, PyDict>, states: &[[f64; 4]]) -> PyResult<()> {
    for (k, name) in ["x_km", "y_km", "vx_kms", "vy_kms"].into_iter().enumerate() {
        put_f64(d, name, states.iter().map(|s| s[k]).collect())?;
    }
    Ok(())
}

fn steps_i64(steps: usize) -> i64 {
    i64::try_from(steps).unwrap_or(i64::MAX)
}

/// Propagates one departure and samples it at `n_points` equally spaced times.
///
/// Returns a dict of numpy arrays `t_days` (days), `x_km`, `y_km` (km), `vx_kms`, `vy_kms`
/// (km/s) in `frame` (`eci`, `se-rot`, `moon-rot`), with `stm_00`..`stm_33` (the `eci` STM
/// from departure to each time) when `stm` is true, plus the scalars `jacobi` (km^2/s^2, of
/// the departure state) and `steps` (accepted integrator steps).
#[pyfunction]
#[pyo3(
    signature = (vinf_kms, theta0_deg, departure, lat_deg, tof_days, n_points=200, frame="eci".to_string(), stm=false, rtol=None),
    text_signature = "(vinf_kms, theta0_deg, departure, lat_deg, tof_days, n_points=200, frame='eci', stm=False, rtol=None)"
)]
#[allow(clippy::too_many_arguments)]
fn propagate<'py>(
    py: Python<'py>,
    vinf_kms: f64,
    theta0_deg: f64,
    departure: String,
    lat_deg: f64,
    tof_days: f64,
    n_points: i64,
    frame: String,
    stm: bool,
    rtol: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let checked = (|| -> Outcome<_> {
        let leg = Leg::new(vinf_kms, theta0_deg, &departure)?;
        check_lat("lat_deg", lat_deg)?;
        tof_s_from_days(tof_days)?;
        if !(MIN_POINTS..=MAX_POINTS).contains(&n_points) {
            return Err(bad("n_points", n_points, "must lie in [2, 1000000]"));
        }
        let frame = Frame::parse(&frame)?;
        if stm && frame != Frame::Eci {
            return Err(Failure::Input(format!(
                "stm=True needs frame='eci' (the STM is that of the eci state), got frame='{}'",
                frame.name()
            )));
        }
        let tol = tolerances(rtol)?;
        let dep = leg.at(lat_deg)?;
        Ok((dep, frame, tol, n_points as usize))
    })();
    let (dep, frame, tol, n) = checked.map_err(|f| f.into_pyerr(py))?;

    let traj =
        py.detach(|| guarded(|| trajectory(&dep, tof_days, n, frame, stm, &tol))).map_err(|f| f.into_pyerr(py))?;

    let d = PyDict::new(py);
    put_f64(&d, "t_days", traj.t_days)?;
    put_states(&d, &traj.states)?;
    if let Some(stms) = &traj.stms {
        put_stm(&d, stms)?;
    }
    d.set_item("jacobi", jacobi(&dep.state_se_rot()))?;
    d.set_item("steps", steps_i64(traj.steps))?;
    Ok(d)
}

/// Propagates one departure per entry of `lat_deg` / `tof_days` (equal lengths, or a scalar
/// broadcast to the other's length) to its final `eci` state, in parallel, in input order.
///
/// Returns a dict of numpy arrays `lat_deg`, `tof_days`, `x_km`, `y_km`, `vx_kms`, `vy_kms`,
/// `miss_km` (distance to the Moon at `tof_days`, km) and `steps` (int64), with
/// `stm_00`..`stm_33` (the `eci` STM) when `stm` is true. `threads` sets the size of a local
/// worker pool (default: rayon's global pool). A failed entry raises, naming its index.
#[pyfunction]
#[pyo3(signature = (vinf_kms, theta0_deg, departure, lat_deg, tof_days, stm=false, threads=None, rtol=None, simd=true))]
#[allow(clippy::too_many_arguments)]
fn propagate_final<'py>(
    py: Python<'py>,
    vinf_kms: f64,
    theta0_deg: f64,
    departure: String,
    lat_deg: &Bound<'py, PyAny>,
    tof_days: &Bound<'py, PyAny>,
    stm: bool,
    threads: Option<i64>,
    rtol: Option<f64>,
    simd: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let lat = Column::extract("lat_deg", lat_deg)?;
    let tof = Column::extract("tof_days", tof_days)?;
    let checked = (|| -> Outcome<_> {
        let leg = Leg::new(vinf_kms, theta0_deg, &departure)?;
        let threads = check_threads(threads)?;
        let tol = tolerances(rtol)?;
        let (lats, tofs) = broadcast(lat, tof)?;
        let mut deps = Vec::with_capacity(lats.len());
        for (i, (&la, &tf)) in lats.iter().zip(&tofs).enumerate() {
            let entry = || -> Outcome<Departure> {
                check_lat("lat_deg", la)?;
                tof_s_from_days(tf)?;
                leg.at(la)
            };
            deps.push(entry().map_err(|f| f.context(&format!("entry {i}")))?);
        }
        Ok((deps, lats, tofs, threads, tol))
    })();
    let (deps, lats, tofs, threads, tol) = checked.map_err(|f| f.into_pyerr(py))?;

    let rows: Vec<FinalEci> = py
        .detach(|| {
            guarded(|| {
                let tofs_s: Vec<f64> = tofs.iter().map(|d| d * SECONDS_PER_DAY).collect();
                let results: Vec<moonhop_core::Result<FinalEci>> = if stm || !simd {
                    on_pool(threads, || par_map_indices(deps.len(), |k| final_eci(&deps[k], tofs_s[k], stm, &tol)))?
                } else {
                    // Without the STM: the lane-parallel integrator, in the fixed chunks of
                    // `batch::chunks` (the result does not depend on the number of threads).
                    let ranges = moonhop_core::batch::chunks(deps.len());
                    let chunks = on_pool(threads, || {
                        par_map_indices(ranges.len(), |c| {
                            let r = ranges[c].clone();
                            moonhop_core::batch::final_eci_from(&deps[r.clone()], &tofs_s[r], &tol)
                        })
                    })?;
                    let mut all = Vec::with_capacity(deps.len());
                    for c in chunks {
                        all.extend(c?);
                    }
                    all
                };
                results
                    .into_iter()
                    .enumerate()
                    .map(|(i, r)| r.map_err(|e| Failure::from(e).context(&format!("entry {i}"))))
                    .collect()
            })
        })
        .map_err(|f| f.into_pyerr(py))?;

    let d = PyDict::new(py);
    put_f64(&d, "lat_deg", lats)?;
    put_f64(&d, "tof_days", tofs)?;
    put_states(&d, &rows.iter().map(|r| r.state).collect::<Vec<_>>())?;
    put_f64(&d, "miss_km", rows.iter().map(|r| r.miss_km).collect())?;
    d.set_item("steps", PyArray1::from_vec(py, rows.iter().map(|r| steps_i64(r.steps)).collect()))?;
    if stm {
        let stms: Vec<[[f64; 4]; 4]> = rows.iter().map(|r| r.stm.unwrap_or([[f64::NAN; 4]; 4])).collect();
        put_stm(&d, &stms)?;
    }
    Ok(d)
}

/// Every converged transfer for one geometry (v-infinity, theta0, departure) with
/// TOF <= `max_tof_days`: a latitude scan (grid `lat_step_deg`, deg), seeds, the 2-D corrector,
/// duplicates merged. Returns a dict of columns (the database columns); transfers passing below
/// the Earth-impact radius (`impact_alt_km` above the surface) are kept with status
/// `earth_impact` unless `keep_impacts` is false. `max_revs` drops transfers with more revolutions.
#[pyfunction]
#[pyo3(signature = (vinf_kms, theta0_deg, departure, max_tof_days, lat_step_deg=0.05, max_revs=None, impact_alt_km=100.0, keep_impacts=false, threads=None))]
#[allow(clippy::too_many_arguments)]
fn solve<'py>(
    py: Python<'py>,
    vinf_kms: f64,
    theta0_deg: f64,
    departure: String,
    max_tof_days: f64,
    lat_step_deg: f64,
    max_revs: Option<i64>,
    impact_alt_km: f64,
    keep_impacts: bool,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_families::ScanConfig;
    let checked = (|| -> Outcome<_> {
        let leg = Leg::new(vinf_kms, theta0_deg, &departure)?;
        let threads = check_threads(threads)?;
        if let Some(r) = max_revs {
            if r < 0 {
                return Err(bad("max_revs", r, "must be >= 0"));
            }
        }
        let cfg = ScanConfig { lat_step_deg, max_tof_days, impact_alt_km, ..ScanConfig::default() };
        cfg.validate().map_err(Failure::from)?;
        Ok((leg.at(0.0)?, cfg, threads))
    })();
    let (dep, cfg, threads) = checked.map_err(|f| f.into_pyerr(py))?;
    let rows = py
        .detach(|| {
            guarded(|| {
                on_pool(threads, || moonhop_families::solve(&dep, &cfg))?.map_err(Failure::from)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    // A bound beyond u32 keeps every row, as the revolution count is a u32.
    let max_revs = max_revs.map(|m| u32::try_from(m).unwrap_or(u32::MAX));
    let rows = moonhop_families::SolveFilter { keep_impacts, max_revs }.apply(rows);
    correct::transfers_dict(py, &rows)
}

/// Returns the model constants by name (km, s, rad units in the names).
#[pyfunction]
fn constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (name, value) in moonhop_core::constants::all() {
        d.set_item(name, value)?;
    }
    Ok(d)
}

/// The compiled core of moonhop: solar-perturbed Moon-to-Moon transfers.
#[pymodule]
fn _moonhop(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MoonhopError", py.get_type::<MoonhopError>())?;
    m.add("InvalidInputError", errors::invalid_input_type(py)?)?;
    m.add("IntegrationError", py.get_type::<IntegrationError>())?;
    m.add("NotFoundError", errors::not_found_type(py)?)?;
    m.add_function(wrap_pyfunction!(build::build_plan, m)?)?;
    m.add_function(wrap_pyfunction!(build::build, m)?)?;
    m.add_function(wrap_pyfunction!(build::merge, m)?)?;
    m.add_function(wrap_pyfunction!(propagate, m)?)?;
    m.add_function(wrap_pyfunction!(propagate_final, m)?)?;
    m.add_function(wrap_pyfunction!(constants, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(correct::correct, m)?)?;
    m.add_function(wrap_pyfunction!(chains::bend, m)?)?;
    m.add_function(wrap_pyfunction!(chains::flybys, m)?)?;
    m.add_function(wrap_pyfunction!(chains::max_bend, m)?)?;
    m.add_function(wrap_pyfunction!(chains::capture_dv, m)?)?;
    m.add_function(wrap_pyfunction!(chains::optimize_chain, m)?)?;
    m.add_class::<chains::ChainIndex>()?;
    m.add("MISS_TOL_FRACTION", moonhop_chains::exact::MISS_TOL_FRACTION)?;
    m.add("FLY_MAX_LEG_REVS", moonhop_ephem::fly::DEFAULT_MAX_LEG_REVS)?;
    m.add("FLY_MAX_CAPTURE_LEGS", moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS)?;
    m.add("FLY_MAX_TRIED", moonhop_ephem::fly::Settings::default().max_tried)?;
    m.add_class::<pattern::FamilyPattern>()?;
    tables::register(m)?;
    m.add_function(wrap_pyfunction!(chains::search_chains, m)?)?;
    m.add_class::<ephem::Ephemeris>()?;
    m.add_function(wrap_pyfunction!(ephem::phase_unix_ns, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::phase_dates, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::family_windows, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::ephemeris_legs, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::ephemeris_states, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::next_date_with_phase, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::ephemeris_chain, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::fly_chains, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::fly_pool, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::sweep_window, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::sweep_dates, m)?)?;
    m.add("SWEEP_COLUMNS", moonhop_ephem::sweep::COLUMNS.to_vec())?;
    m.add_function(wrap_pyfunction!(ephem::ephemeris_se_rot, m)?)?;
    m.add_function(wrap_pyfunction!(ephem::first_flyby, m)?)?;
    m.add_function(wrap_pyfunction!(oem::sampling_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(oem::gravity_samples, m)?)?;
    m.add_function(wrap_pyfunction!(oem::leg_samples, m)?)?;
    m.add_function(wrap_pyfunction!(oem::write_oem, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::spacecraft_preset, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::spacecraft_check, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::spacecraft_delta_v, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::horyu_vi_table, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::arc_table_columns, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::release_state, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::fly_arcs, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::design_capture, m)?)?;
    m.add_function(wrap_pyfunction!(lowthrust::thrust_arc_segments, m)?)?;
    Ok(())
}
