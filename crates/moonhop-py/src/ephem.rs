//! Dates and the DE421 ephemeris (SPEC §8): the kernel, the solar phase of dates and the
//! launch windows of a family. Conversions, GIL release and error mapping only; the work is
//! in `moonhop-ephem`.

use crate::chains::ChainIndex;
use crate::errors::{Failure, guarded};
use crate::{Outcome, put_f64};
use moonhop_ephem::time::{parse_tdb_seconds, to_utc_string, from_tdb_seconds};
use moonhop_ephem::{EphemError, Ephemeris as Kernel};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Tolerance on v-infinity when matching a table level, km/s.
const LEVEL_TOL_KMS: f64 = 1e-9;

/// Classifies an ephemeris error, every variant explicitly.
pub fn from_ephem(e: &EphemError) -> Failure {
    let msg = e.to_string();
    match e {
        EphemError::KernelNotFound { .. } => Failure::NotFound(msg, "de421.bsp".into()),
        EphemError::KernelMissing { path } => Failure::NotFound(msg, path.display().to_string()),
        EphemError::ForeignKernel { .. }
        | EphemError::UnparsableDate { .. }
        | EphemError::OutOfRange { .. }
        | EphemError::InvalidInput { .. }
        | EphemError::PhaseMismatch { .. } => Failure::Input(msg),
        EphemError::Integration { .. } => Failure::Integration(msg),
        EphemError::Write { .. } => Failure::Io(msg),
    }
}

impl From<EphemError> for Failure {
    fn from(e: EphemError) -> Self {
        from_ephem(&e)
    }
}

/// An opened DE kernel (`moonhop.dates.ephemeris()` keeps one per path).
#[pyclass(name = "Ephemeris", module = "moonhop._moonhop", frozen)]
pub struct Ephemeris {
    kernel: Kernel,
}

impl Ephemeris {
    /// The opened kernel (for the other modules of the binding).
    pub(crate) fn kernel(&self) -> &Kernel {
        &self.kernel
    }
}

#[pymethods]
impl Ephemeris {
    /// Opens the kernel at `path`, else the one named by `MOONHOP_EPHEMERIS`, else
    /// `skyfield_data/data/de421.bsp` under the first of `search_dirs` that has it.
    #[new]
    #[pyo3(signature = (path=None, search_dirs=Vec::new()))]
    fn new(py: Python<'_>, path: Option<PathBuf>, search_dirs: Vec<PathBuf>) -> PyResult<Self> {
        let kernel = py
            .detach(|| guarded(|| Ok(Kernel::discover(path.as_deref(), &search_dirs)?)))
            .map_err(|f| f.into_pyerr(py))?;
        Ok(Self { kernel })
    }

    /// The kernel's path.
    #[getter]
    fn path(&self) -> String {
        self.kernel.path().display().to_string()
    }

    /// The first and last dates covered (ISO 8601 UTC).
    #[getter]
    fn range_utc(&self) -> (String, String) {
        let (a, b) = self.kernel.range_tdb_s();
        (to_utc_string(from_tdb_seconds(a)), to_utc_string(from_tdb_seconds(b)))
    }
}


/// The solar phase (deg) at Unix times in nanoseconds (UTC) (`Ephemeris::phase_deg_unix_ns`).
#[pyfunction]
pub fn phase_unix_ns<'py>(py: Python<'py>, eph: &Bound<'py, Ephemeris>, ns: PyReadonlyArray1<'py, i64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let ns = ns.as_array().to_vec();
    let k = &eph.get().kernel;
    let out = py
        .detach(|| {
            guarded(|| k.phase_deg_unix_ns(&ns).map_err(Failure::from))
        })
        .map_err(|f| f.into_pyerr(py))?;
    Ok(PyArray1::from_vec(py, out))
}

/// The solar phase (deg) at ISO 8601 dates (UTC unless they say otherwise).
#[pyfunction]
pub fn phase_dates<'py>(py: Python<'py>, eph: &Bound<'py, Ephemeris>, dates: Vec<String>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let k = &eph.get().kernel;
    let out = py
        .detach(|| {
            guarded(|| {
                let t = dates.iter().map(|d| parse_tdb_seconds(d)).collect::<Result<Vec<f64>, _>>()?;
                let mut out = vec![0.0; t.len()];
                k.phase_deg_into(&t, &mut out)?;
                Ok(out)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    Ok(PyArray1::from_vec(py, out))
}

/// The launch windows of the families `names` at the table level `vinf_kms` between two
/// dates (ISO 8601): one entry per window, as columns.
#[pyfunction]
#[pyo3(signature = (eph, index, names, vinf_kms, start, end))]
pub fn family_windows<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    index: &Bound<'py, ChainIndex>,
    names: Vec<String>,
    vinf_kms: f64,
    start: String,
    end: String,
) -> PyResult<Bound<'py, PyDict>> {
    let k = &eph.get().kernel;
    let idx = &index.get().index;
    let found = py
        .detach(|| {
            guarded(|| -> Outcome<_> {
                let level = idx.level_index(vinf_kms, LEVEL_TOL_KMS).ok_or_else(|| {
                    Failure::Input(format!(
                        "invalid vinf_kms = {vinf_kms}: not a level of the table (levels: {:?})",
                        idx.levels_kms
                    ))
                })?;
                let (a, b) = (parse_tdb_seconds(&start)?, parse_tdb_seconds(&end)?);
                Ok(moonhop_ephem::windows::windows(k, idx, level, &names, a, b)?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("name", found.iter().map(|w| w.name.as_str()).collect::<Vec<&str>>())?;
    d.set_item("departure", found.iter().map(|w| w.departure.as_char().to_string()).collect::<Vec<String>>())?;
    for (side, pick) in [("start", true), ("end", false)] {
        let ends: Vec<&moonhop_ephem::windows::WindowEnd> = found.iter().map(|w| if pick { &w.start } else { &w.end }).collect();
        d.set_item(format!("{side}_utc"), ends.iter().map(|e| to_utc_string(from_tdb_seconds(e.tdb_s))).collect::<Vec<String>>())?;
        put_f64(&d, &format!("{side}_tdb_s"), ends.iter().map(|e| e.tdb_s).collect())?;
        put_f64(&d, &format!("{side}_theta0_deg"), ends.iter().map(|e| e.theta0_deg).collect())?;
        d.set_item(format!("{side}_at_boundary"), ends.iter().map(|e| e.at_boundary).collect::<Vec<bool>>())?;
        put_f64(&d, &format!("{side}_lat0_deg"), ends.iter().map(|e| e.lat0_deg).collect())?;
        put_f64(&d, &format!("{side}_tof_days"), ends.iter().map(|e| e.tof_days).collect())?;
        put_f64(&d, &format!("{side}_vinf_f_kms"), ends.iter().map(|e| e.vinf_f_kms).collect())?;
        put_f64(&d, &format!("{side}_lat_f_deg"), ends.iter().map(|e| e.lat_f_deg).collect())?;
        d.set_item(format!("{side}_branch_id"), ends.iter().map(|e| e.branch_id).collect::<Vec<u64>>())?;
    }
    Ok(d)
}

fn subscript(s: &str) -> Outcome<moonhop_core::Subscript> {
    moonhop_core::Subscript::parse(s).map_err(|e| Failure::Input(e.to_string()))
}

fn same_len(name: &str, n: usize, m: usize) -> Outcome<()> {
    if n == m { Ok(()) } else { Err(Failure::Input(format!("{name} has {m} entries, expected {n} (one per leg)"))) }
}

/// Table legs from their columns (all as long as `names`).
fn table_legs(
    names: &[String],
    vinf_kms: &[f64],
    departures: &[String],
    theta0_deg: &[f64],
    lat0_deg: &[f64],
    tof_days: &[f64],
    vinf_f_kms: &[f64],
) -> Outcome<Vec<moonhop_ephem::leg::TableLeg>> {
    let n = names.len();
    for (name, m) in [("vinf_kms", vinf_kms.len()), ("departures", departures.len()), ("theta0_deg", theta0_deg.len()),
        ("lat0_deg", lat0_deg.len()), ("tof_days", tof_days.len()), ("vinf_f_kms", vinf_f_kms.len())] {
        same_len(name, n, m)?;
    }
    (0..n)
        .map(|i| {
            Ok(moonhop_ephem::leg::TableLeg {
                name: names[i].clone(),
                vinf_kms: vinf_kms[i],
                departure: subscript(&departures[i])?,
                theta0_deg: theta0_deg[i],
                lat0_deg: lat0_deg[i],
                tof_days: tof_days[i],
                vinf_f_kms: vinf_f_kms[i],
            })
        })
        .collect()
}

fn put_vec3(py: Python<'_>, d: &Bound<'_, PyDict>, key: &str, v: Vec<[f64; 3]>) -> PyResult<()> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    let a = PyArray1::from_vec(py, flat).reshape([v.len(), 3])?;
    d.set_item(key, a)
}

/// Table legs re-converged in DE421 (massless Moon) at their departure dates (ISO 8601), in
/// parallel (`moonhop_ephem::leg::reconverge_many`): one entry per leg, as columns.
#[pyfunction]
#[pyo3(signature = (eph, dates, names, vinf_kms, departures, theta0_deg, lat0_deg, tof_days, vinf_f_kms, miss_tol_km=None))]
#[allow(clippy::too_many_arguments)]
pub fn ephemeris_legs<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    dates: Vec<String>,
    names: Vec<String>,
    vinf_kms: Vec<f64>,
    departures: Vec<String>,
    theta0_deg: Vec<f64>,
    lat0_deg: Vec<f64>,
    tof_days: Vec<f64>,
    vinf_f_kms: Vec<f64>,
    miss_tol_km: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_ephem::leg::{Settings, reconverge_many};
    let k = &eph.get().kernel;
    let legs = py
        .detach(|| {
            guarded(|| {
                same_len("names", dates.len(), names.len())?;
                let mut set = Settings::default();
                if let Some(m) = miss_tol_km {
                    if !(m.is_finite() && m > 0.0) {
                        return Err(Failure::Input(format!("invalid miss_tol_km = {m}: must be finite and > 0")));
                    }
                    set.miss_tol_km = m;
                }
                let legs = table_legs(&names, &vinf_kms, &departures, &theta0_deg, &lat0_deg, &tof_days, &vinf_f_kms)?;
                let dates = dates.iter().map(|d| parse_tdb_seconds(d)).collect::<Result<Vec<_>, _>>()?;
                let input: Vec<_> = dates.into_iter().zip(legs).collect();
                Ok(reconverge_many(k, &input, &set)?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    leg_columns(py, &legs)
}

/// States (n, 6: km, km/s, geocentric ICRF) at `times_s` seconds after `date` of the
/// trajectory from `r0_km`, `v0_kms` in DE421, with or without the Moon's gravity; and the
/// Moon's states at the same times.
#[pyfunction]
#[pyo3(signature = (eph, date, r0_km, v0_kms, times_s, moon_gravity=false))]
#[allow(clippy::type_complexity)]
pub fn ephemeris_states<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    date: String,
    r0_km: [f64; 3],
    v0_kms: [f64; 3],
    times_s: Vec<f64>,
    moon_gravity: bool,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
    use moonhop_ephem::bodies::{Bodies, RealBodies};
    use moonhop_ephem::propagate::{Force, states_at};
    let k = &eph.get().kernel;
    let (states, moon) = py
        .detach(|| {
            guarded(|| {
                let t0 = parse_tdb_seconds(&date)?;
                let last = times_s.iter().copied().fold(0.0, f64::max);
                let real = RealBodies::new(k, t0, last / 86_400.0)?;
                let f = Force { bodies: &real, gm: real.gm(), moon_gravity };
                let y0 = [r0_km[0], r0_km[1], r0_km[2], v0_kms[0], v0_kms[1], v0_kms[2]];
                let s = states_at(&f, y0, &times_s, &moonhop_core::Tolerances::default())?;
                let m: Vec<[f64; 6]> = times_s
                    .iter()
                    .map(|t| {
                        let g = real.geometry(*t).moon;
                        [g.r_km[0], g.r_km[1], g.r_km[2], g.v_kms[0], g.v_kms[1], g.v_kms[2]]
                    })
                    .collect();
                Ok((s, m))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let arr = |v: Vec<[f64; 6]>| -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = v.len();
        Ok(PyArray1::from_vec(py, v.into_iter().flatten().collect()).reshape([n, 6])?)
    };
    Ok((arr(states)?, arr(moon)?))
}

/// The first date (ISO 8601 UTC) at or after `after` whose solar phase is `theta0_deg`.
#[pyfunction]
pub fn next_date_with_phase(py: Python<'_>, eph: &Bound<'_, Ephemeris>, after: String, theta0_deg: f64) -> PyResult<String> {
    let k = &eph.get().kernel;
    py.detach(|| {
        guarded(|| {
            let t = moonhop_ephem::windows::next_date_with_phase(k, parse_tdb_seconds(&after)?, theta0_deg)?;
            Ok(to_utc_string(from_tdb_seconds(t)))
        })
    })
    .map_err(|f| f.into_pyerr(py))
}

fn leg_columns<'py>(py: Python<'py>, legs: &[moonhop_ephem::leg::EphemerisLeg]) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_ephem::leg::Method;
    let d = PyDict::new(py);
    let col = |f: fn(&moonhop_ephem::leg::EphemerisLeg) -> f64| -> Vec<f64> { legs.iter().map(f).collect() };
    d.set_item("date", legs.iter().map(|l| to_utc_string(from_tdb_seconds(l.departure_tdb_s))).collect::<Vec<_>>())?;
    put_f64(&d, "tdb_s", legs.iter().map(|l| l.departure_tdb_s).collect())?;
    d.set_item("arrival_date", legs.iter().map(|l| to_utc_string(from_tdb_seconds(l.departure_tdb_s + l.tof_days * 86_400.0))).collect::<Vec<_>>())?;
    d.set_item("status", legs.iter().map(|l| l.status.name()).collect::<Vec<_>>())?;
    d.set_item("method", legs.iter().map(|l| if l.method == Method::Direct { "direct" } else { "homotopy" }).collect::<Vec<_>>())?;
    d.set_item("homotopy_steps", legs.iter().map(|l| match l.method { Method::Homotopy { steps } => steps, Method::Direct => 0 }).collect::<Vec<_>>())?;
    d.set_item("name", legs.iter().map(|l| l.name.clone()).collect::<Vec<_>>())?;
    d.set_item("flown_name", legs.iter().map(|l| l.flown_name.clone()).collect::<Vec<_>>())?;
    d.set_item("arrival", legs.iter().map(|l| l.arrival.as_char().to_string()).collect::<Vec<_>>())?;
    d.set_item("iterations", legs.iter().map(|l| l.iterations).collect::<Vec<_>>())?;
    for (key, f) in [
        ("lat0_deg", (|l| l.lat0_deg) as fn(&moonhop_ephem::leg::EphemerisLeg) -> f64),
        ("beta_deg", |l| l.beta_deg),
        ("tof_days", |l| l.tof_days),
        ("miss_km", |l| l.miss_km),
        ("vinf_f_kms", |l| l.vinf_f_kms),
        ("lat_f_deg", |l| l.lat_f_deg),
        ("beta_f_deg", |l| l.beta_f_deg),
        ("min_perigee_km", |l| l.min_perigee_km),
        ("theta_f_deg", |l| l.theta_f_deg),
        ("d_lat0_deg", |l| l.d_lat0_deg),
        ("d_tof_days", |l| l.d_tof_days),
        ("d_vinf_f_kms", |l| l.d_vinf_f_kms),
    ] {
        put_f64(&d, key, col(f))?;
    }
    put_vec3(py, &d, "r0_km", legs.iter().map(|l| l.r0_km).collect())?;
    put_vec3(py, &d, "v0_kms", legs.iter().map(|l| l.v0_kms).collect())?;
    put_vec3(py, &d, "vinf_f_icrf_kms", legs.iter().map(|l| l.vinf_f_icrf_kms).collect())?;
    Ok(d)
}

/// A model chain at a start date in DE421: its legs re-converged one after the other
/// (massless Moon), patched-conic flybys between them (`moonhop_ephem::chain::patched`; with
/// the table's `index`, every later leg its family's table leg at the real arrival phase,
/// `patched_on_table`, re-corrected with the table's `rtol` and miss tolerance).
/// Returns {"legs": columns, "flybys": columns, "lost_leg": int or None, "lost_reason": str or None}.
/// With `gravity`, a chain whose every leg re-converged is then flown with the Moon's gravity
/// (`moonhop_ephem::shoot::shoot`: released at a periapsis `start_alt_km` above the Moon,
/// captured at `capture_alt_km` when given) and "shot" holds the result (else None).
#[pyfunction]
#[pyo3(signature = (eph, start, names, vinf_kms, departures, theta0_deg, lat0_deg, tof_days, vinf_f_kms, min_alt_km, index=None, rtol=None, miss_tol_km=None, gravity=false, start_alt_km=None, capture_alt_km=None, segment_days=None, samples_per_segment=40))]
#[allow(clippy::too_many_arguments)]
pub fn ephemeris_chain<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    start: String,
    names: Vec<String>,
    vinf_kms: Vec<f64>,
    departures: Vec<String>,
    theta0_deg: Vec<f64>,
    lat0_deg: Vec<f64>,
    tof_days: Vec<f64>,
    vinf_f_kms: Vec<f64>,
    min_alt_km: f64,
    index: Option<&Bound<'py, ChainIndex>>,
    rtol: Option<f64>,
    miss_tol_km: Option<f64>,
    gravity: bool,
    start_alt_km: Option<f64>,
    capture_alt_km: Option<f64>,
    segment_days: Option<f64>,
    samples_per_segment: usize,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_ephem::chain::{patched, patched_on_table};
    use moonhop_ephem::leg::Settings;
    use moonhop_ephem::shoot::{Settings as ShootSettings, shoot};
    let k = &eph.get().kernel;
    let table = index.map(|i| &i.get().index);
    let (p, shot) = py
        .detach(|| {
            guarded(|| {
                let legs = table_legs(&names, &vinf_kms, &departures, &theta0_deg, &lat0_deg, &tof_days, &vinf_f_kms)?;
                let t0 = parse_tdb_seconds(&start)?;
                let p = match table {
                    Some(ix) => {
                        let exact = crate::chains::table_settings(rtol, miss_tol_km)?;
                        patched_on_table(k, ix, &exact, t0, &legs, min_alt_km, &Settings::default())?
                    }
                    None => patched(k, t0, &legs, min_alt_km, &Settings::default())?,
                };
                if !gravity || p.lost_leg.is_some() {
                    return Ok((p, None));
                }
                let d = ShootSettings::default();
                let set = ShootSettings {
                    min_alt_km,
                    start_alt_km: start_alt_km.unwrap_or(min_alt_km),
                    capture_alt_km,
                    segment_days: segment_days.unwrap_or(d.segment_days),
                    ..d
                };
                let shot = shoot(k, t0, &p, &set)?;
                let path = shot.trajectory(k, samples_per_segment, &set.tol)?;
                Ok((p, Some((shot, path))))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    patched_dict(py, &p, shot.as_ref().map(|(s, path)| (s, path.as_slice())))
}

/// A chain flown in DE421 (`Patched`), and with the Moon's gravity when `shot` is given, as
/// the dict of [`ephemeris_chain`].
fn patched_dict<'py>(
    py: Python<'py>,
    p: &moonhop_ephem::chain::Patched,
    shot: Option<(&moonhop_ephem::shoot::Shot, &[(f64, [f64; 6])])>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("shot", shot.map(|(s, path)| shot_dict(py, s, path)).transpose()?)?;
    d.set_item("legs", leg_columns(py, &p.legs)?)?;
    d.set_item("table_theta0_deg", p.table_legs.iter().map(|l| l.theta0_deg).collect::<Vec<_>>())?;
    let fb = PyDict::new(py);
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    fb.set_item("date", p.flybys.iter().map(|f| to_utc_string(from_tdb_seconds(f.tdb_s))).collect::<Vec<_>>())?;
    put_f64(&fb, "tdb_s", p.flybys.iter().map(|f| f.tdb_s).collect())?;
    put_f64(&fb, "vinf_in_kms", p.flybys.iter().map(|f| norm(f.vin)).collect())?;
    put_f64(&fb, "vinf_out_kms", p.flybys.iter().map(|f| norm(f.vout)).collect())?;
    put_f64(&fb, "bend_deg", p.flybys.iter().map(|f| f.bend_deg).collect())?;
    put_f64(&fb, "alt_km", p.flybys.iter().map(|f| f.alt_km).collect())?;
    put_f64(&fb, "dv_kms", p.flybys.iter().map(|f| f.dv_kms).collect())?;
    fb.set_item("feasible", p.flybys.iter().map(|f| f.feasible).collect::<Vec<_>>())?;
    put_f64(&fb, "incl_lunar_equator_deg", p.flybys.iter().map(|f| f.incl_lunar_equator_deg).collect())?;
    put_f64(&fb, "incl_ecliptic_deg", p.flybys.iter().map(|f| f.incl_ecliptic_deg).collect())?;
    put_vec3(py, &fb, "vinf_in_icrf_kms", p.flybys.iter().map(|f| f.vin).collect())?;
    put_vec3(py, &fb, "vinf_out_icrf_kms", p.flybys.iter().map(|f| f.vout).collect())?;
    d.set_item("flybys", fb)?;
    d.set_item("lost_leg", p.lost_leg)?;
    d.set_item("lost_reason", p.lost_reason.clone())?;
    d.set_item("total_dv_kms", p.flyby_dv_kms())?;
    Ok(d)
}

/// A chain flown with the Moon's gravity, as columns: "periapses" (one row per lunar
/// periapsis), "nodes" (the shooting's nodes: epoch, kind, ICRF states in and out) and
/// "trajectory" (epoch, ICRF state), with the status and the totals.
fn shot_dict<'py>(py: Python<'py>, s: &moonhop_ephem::shoot::Shot, path: &[(f64, [f64; 6])]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", s.status.name())?;
    d.set_item("newton_steps", s.newton_steps)?;
    d.set_item("scp_steps", s.scp_steps)?;
    d.set_item("total_dv_kms", s.total_dv_kms)?;
    d.set_item("deploy_dv_kms", s.deploy_dv_kms)?;
    d.set_item("restored_dv_kms", s.restored_dv_kms)?;
    d.set_item("max_pos_defect_km", s.max_pos_defect_km)?;
    d.set_item("max_vel_defect_kms", s.max_vel_defect_kms)?;
    d.set_item("gravity_ramp", s.gravity_ramp)?;
    let p = PyDict::new(py);
    let pa = &s.periapses;
    p.set_item("kind", pa.iter().map(|x| x.kind.name()).collect::<Vec<_>>())?;
    p.set_item("date", pa.iter().map(|x| to_utc_string(from_tdb_seconds(x.tdb_s))).collect::<Vec<_>>())?;
    put_f64(&p, "tdb_s", pa.iter().map(|x| x.tdb_s).collect())?;
    put_f64(&p, "alt_km", pa.iter().map(|x| x.alt_km).collect())?;
    put_f64(&p, "dv_kms", pa.iter().map(|x| x.dv_kms).collect())?;
    put_f64(&p, "speed_in_kms", pa.iter().map(|x| x.speed_in_kms).collect())?;
    put_f64(&p, "speed_out_kms", pa.iter().map(|x| x.speed_out_kms).collect())?;
    put_f64(&p, "vinf_in_kms", pa.iter().map(|x| x.vinf_in_kms).collect())?;
    put_f64(&p, "vinf_out_kms", pa.iter().map(|x| x.vinf_out_kms).collect())?;
    put_f64(&p, "incl_lunar_equator_deg", pa.iter().map(|x| x.incl_lunar_equator_deg).collect())?;
    put_f64(&p, "incl_ecliptic_deg", pa.iter().map(|x| x.incl_ecliptic_deg).collect())?;
    put_f64(&p, "b_t_km", pa.iter().map(|x| x.b_t_km).collect())?;
    put_f64(&p, "b_r_km", pa.iter().map(|x| x.b_r_km).collect())?;
    d.set_item("periapses", p)?;
    let n = PyDict::new(py);
    n.set_item("kind", s.nodes.iter().map(|x| x.kind.name()).collect::<Vec<_>>())?;
    n.set_item("date", s.nodes.iter().map(|x| to_utc_string(from_tdb_seconds(x.tdb_s))).collect::<Vec<_>>())?;
    put_f64(&n, "tdb_s", s.nodes.iter().map(|x| x.tdb_s).collect())?;
    n.set_item("y_in", PyArray1::from_vec(py, s.nodes.iter().flat_map(|x| x.y_in).collect()).reshape([s.nodes.len(), 6])?)?;
    n.set_item("y_out", PyArray1::from_vec(py, s.nodes.iter().flat_map(|x| x.y_out).collect()).reshape([s.nodes.len(), 6])?)?;
    d.set_item("nodes", n)?;
    let t = PyDict::new(py);
    put_f64(&t, "tdb_s", path.iter().map(|x| x.0).collect())?;
    t.set_item("y", PyArray1::from_vec(py, path.iter().flat_map(|x| x.1).collect()).reshape([path.len(), 6])?)?;
    d.set_item("trajectory", t)?;
    Ok(d)
}

/// Geocentric ICRF positions (n, 3; km) at TDB epochs in the real `se-rot` frame
/// (`moonhop_ephem::orientation::to_se_rot`: Sun on -x, z the Earth-Sun orbit's normal).
#[pyfunction]
pub fn ephemeris_se_rot<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    tdb_s: Vec<f64>,
    r_km: Vec<[f64; 3]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let k = &eph.get().kernel;
    let out = py
        .detach(|| guarded(|| Ok(moonhop_ephem::orientation::to_se_rot(k, &tdb_s, &r_km)?)))
        .map_err(|f| f.into_pyerr(py))?;
    let n = out.len();
    Ok(PyArray1::from_vec(py, out.into_iter().flatten().collect()).reshape([n, 3])?)
}

/// The model search's candidate chains flown from the date `start` (`moonhop_ephem::fly::fly`):
/// legs as the columns of `ephemeris_chain`, `chain` the candidate of each leg (best first,
/// consecutive). Each candidate's legs re-converged in DE421 with a massless Moon (every later
/// leg its family's table leg at the real arrival phase), then flown with the Moon's gravity
/// (released `min_alt_km` above the Moon, captured at `capture_alt_km` when given), in order
/// until `want` fly or `max_tried` were tried. Returns {"candidates": int, "best": indices into
/// "tried" of the chains that fly, best first by real cost, "tried": [{"rank", "outcome"
/// (`moonhop_ephem::fly::Outcome::NAMES`), "cost" (NaN unless it flies), "reason", "ephemeris"
/// (the dict of `ephemeris_chain`; "shot" with its trajectory for the chains in "best" only)}],
/// "counts": {"candidates", "tried" (flown), "fly" and every other outcome: how many}}.
/// With `release_tdb_s` and `release_state` (a release whose first lunar flyby is at `start`,
/// found within `release_max_days`), every candidate is flown from the release state itself
/// (`moonhop_ephem::fly::fly_from_release`: a correction manoeuvre at the release, costed).
/// With `screen` (the default) the candidates are first screened in the model
/// (`moonhop_chains::screen`, the search's altitude band `min_alt_km`..`max_alt_km` and, when
/// `max_dv_kms` makes its flybys powered, no exact speeds) and flown in the screen's order;
/// those dropped follow in "tried" with outcome "screened".
#[pyfunction]
#[pyo3(signature = (eph, start, index, chain, names, vinf_kms, departures, theta0_deg, lat0_deg, tof_days, vinf_f_kms, objective, want, min_alt_km, max_tried=None, capture_alt_km=None, rtol=None, miss_tol_km=None, samples_per_segment=40, release_tdb_s=None, release_state=None, release_max_days=60.0, screen=true, max_alt_km=None, max_dv_kms=None))]
#[allow(clippy::too_many_arguments)]
pub fn fly_chains<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    start: String,
    index: &Bound<'py, ChainIndex>,
    chain: Vec<i64>,
    names: Vec<String>,
    vinf_kms: Vec<f64>,
    departures: Vec<String>,
    theta0_deg: Vec<f64>,
    lat0_deg: Vec<f64>,
    tof_days: Vec<f64>,
    vinf_f_kms: Vec<f64>,
    objective: &str,
    want: usize,
    min_alt_km: f64,
    max_tried: Option<usize>,
    capture_alt_km: Option<f64>,
    rtol: Option<f64>,
    miss_tol_km: Option<f64>,
    samples_per_segment: usize,
    release_tdb_s: Option<f64>,
    release_state: Option<[f64; 6]>,
    release_max_days: f64,
    screen: bool,
    max_alt_km: Option<f64>,
    max_dv_kms: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_chains::search::SearchOptions;
    use moonhop_ephem::fly::{Outcome as FlyOutcome, Settings as FlySettings, fly, fly_from_release};
    use moonhop_ephem::release::{Release, Settings as ReleaseSettings, first_periapsis};
    let k = &eph.get().kernel;
    let ix = &index.get().index;
    let flown = py
        .detach(|| {
            guarded(|| {
                same_len("chain", names.len(), chain.len())?;
                let legs = table_legs(&names, &vinf_kms, &departures, &theta0_deg, &lat0_deg, &tof_days, &vinf_f_kms)?;
                let mut candidates: Vec<Vec<moonhop_ephem::leg::TableLeg>> = Vec::new();
                for (i, l) in legs.into_iter().enumerate() {
                    if i == 0 || chain[i] != chain[i - 1] {
                        candidates.push(Vec::new());
                    }
                    candidates.last_mut().expect("pushed above").push(l);
                }
                let objective = moonhop_chains::search::Objective::parse(objective).map_err(crate::chains::from_chain)?;
                let t0 = parse_tdb_seconds(&start)?;
                let exact = crate::chains::table_settings(rtol, miss_tol_km)?;
                let o = SearchOptions::default();
                let d = FlySettings::for_search(&SearchOptions { min_alt_km, max_alt_km: max_alt_km.unwrap_or(o.max_alt_km), max_dv_kms, ..o }, want);
                let mut set = FlySettings { max_tried: max_tried.unwrap_or(d.max_tried), ..d };
                set.shoot.capture_alt_km = capture_alt_km;
                if !screen {
                    set.screen = None;
                }
                let f = match (release_tdb_s, release_state) {
                    (None, None) => fly(k, ix, &exact, t0, &candidates, objective, &set)?,
                    (Some(tr), Some(y)) => {
                        let rel = Release::from_state(tr, [y[0], y[1], y[2]], [y[3], y[4], y[5]])?;
                        let fb = first_periapsis(k, &rel, &ReleaseSettings { max_days: release_max_days, ..ReleaseSettings::default() })?;
                        if (fb.tdb_s - t0).abs() > 1.0 {
                            return Err(Failure::Input(format!("invalid start {start}: the release's first flyby is at TDB {} s, not there", fb.tdb_s)));
                        }
                        fly_from_release(k, ix, &exact, &rel, &fb, &candidates, objective, &set)?
                    }
                    _ => return Err(Failure::Input("invalid release: release_tdb_s and release_state go together".into())),
                };
                // The sampled trajectories of the chains returned (an infeasible shot's last
                // iterate need not fly end to end).
                let paths = f
                    .tried
                    .iter()
                    .enumerate()
                    .map(|(i, t)| match (&t.shot, f.best.contains(&i)) {
                        (Some(s), true) => s.trajectory(k, samples_per_segment, &set.shoot.tol).map(Some),
                        _ => Ok(None),
                    })
                    .collect::<moonhop_ephem::Result<Vec<_>>>()?;
                Ok((f, paths))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let (f, paths) = flown;
    let d = PyDict::new(py);
    d.set_item("candidates", f.candidates)?;
    d.set_item("best", f.best.clone())?;
    // `moonhop_ephem::fly::Flown::counts`: every outcome's count, and the candidates flown.
    let counts = PyDict::new(py);
    counts.set_item("candidates", f.candidates)?;
    counts.set_item("tried", f.flown())?;
    for (name, n) in f.counts() {
        counts.set_item(if name == "flies" { "fly" } else { name }, n)?;
    }
    d.set_item("counts", counts)?;
    let tried = pyo3::types::PyList::empty(py);
    for (t, path) in f.tried.iter().zip(&paths) {
        let e = PyDict::new(py);
        e.set_item("rank", t.rank)?;
        e.set_item("outcome", t.outcome.name())?;
        e.set_item("cost", match t.outcome { FlyOutcome::Flies { cost } => cost, _ => f64::NAN })?;
        e.set_item("reason", t.reason())?;
        let shot = t.shot.as_ref().zip(path.as_ref()).map(|(s, p)| (s, p.as_slice()));
        e.set_item("ephemeris", patched_dict(py, &t.patched, shot)?)?;
        tried.append(e)?;
    }
    d.set_item("tried", tried)?;
    Ok(d)
}

/// The dates of a launch window (`moonhop_ephem::sweep::dates`): `start` (ISO 8601), then
/// every `step_days` up to `end`, as TDB seconds.
#[pyfunction]
pub fn sweep_dates(py: Python<'_>, start: String, end: String, step_days: f64) -> PyResult<Vec<f64>> {
    guarded(|| {
        let (a, b) = (parse_tdb_seconds(&start)?, parse_tdb_seconds(&end)?);
        Ok(moonhop_ephem::sweep::dates(a, b, step_days).map_err(|e| match e {
            EphemError::InvalidInput { name: "to", value, reason } => EphemError::InvalidInput { name: "end", value, reason },
            other => other,
        })?)
    })
    .map_err(|f| f.into_pyerr(py))
}

/// A launch window (`moonhop_ephem::sweep::sweep`): for each date (TDB s) and objective, the
/// best chain that flies from an encounter at the date's phase with speed `vinf_kms`. Returns
/// the columns of `moonhop_ephem::sweep::COLUMNS` (row order: date-major), with a progress bar
/// on stderr when `progress` and stderr is a terminal.
#[pyfunction]
#[pyo3(signature = (eph, index, tdb_s, vinf_kms, objectives, max_legs=None, want=5, max_tried=None, min_alt_km=100.0, rtol=None, miss_tol_km=None, progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn sweep_window<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    index: &Bound<'py, ChainIndex>,
    tdb_s: Vec<f64>,
    vinf_kms: f64,
    objectives: Vec<String>,
    max_legs: Option<usize>,
    want: usize,
    max_tried: Option<usize>,
    min_alt_km: f64,
    rtol: Option<f64>,
    miss_tol_km: Option<f64>,
    progress: bool,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_chains::search::{Objective, SearchOptions};
    use moonhop_ephem::fly::Settings as FlySettings;
    use std::io::IsTerminal;
    let k = &eph.get().kernel;
    let ix = &index.get().index;
    let rows = py
        .detach(|| {
            guarded(|| {
                let objectives = objectives.iter().map(|o| Objective::parse(o)).collect::<Result<Vec<_>, _>>().map_err(crate::chains::from_chain)?;
                let opt = SearchOptions { max_legs: max_legs.unwrap_or(SearchOptions::default().max_legs), min_alt_km, ..SearchOptions::default() };
                opt.validate().map_err(crate::chains::from_chain)?;
                let d = FlySettings::for_search(&opt, want);
                let set = FlySettings { max_tried: max_tried.unwrap_or(d.max_tried), ..d };
                let exact = crate::chains::table_settings(rtol, miss_tol_km)?;
                let n = (tdb_s.len() * objectives.len()) as u64;
                let target = if progress && std::io::stderr().is_terminal() { indicatif::ProgressDrawTarget::stderr() } else { indicatif::ProgressDrawTarget::hidden() };
                let pb = indicatif::ProgressBar::with_draw_target(Some(n), target);
                let rows = moonhop_ephem::sweep::sweep(k, ix, &exact, &tdb_s, vinf_kms, &objectives, max_legs, &opt, &set, &|| pb.inc(1))?;
                pb.finish_and_clear();
                Ok(rows)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&moonhop_ephem::sweep::Row) -> Option<f64>| rows.iter().map(|r| f(r).unwrap_or(f64::NAN)).collect::<Vec<f64>>();
    d.set_item("date", rows.iter().map(|r| moonhop_ephem::time::to_utc_string(moonhop_ephem::time::from_tdb_seconds(r.tdb_s))).collect::<Vec<_>>())?;
    d.set_item("tdb_s", col(&|r| Some(r.tdb_s)))?;
    d.set_item("theta_deg", col(&|r| Some(r.theta_deg)))?;
    d.set_item("objective", rows.iter().map(|r| r.objective.as_str()).collect::<Vec<_>>())?;
    d.set_item("candidates", rows.iter().map(|r| r.candidates).collect::<Vec<_>>())?;
    d.set_item("tried", rows.iter().map(|r| r.tried).collect::<Vec<_>>())?;
    d.set_item("fly", rows.iter().map(|r| r.fly).collect::<Vec<_>>())?;
    d.set_item("screened", rows.iter().map(|r| r.screened).collect::<Vec<_>>())?;
    d.set_item("names", rows.iter().map(|r| r.best.as_ref().map(|b| b.names.join(" > "))).collect::<Vec<_>>())?;
    d.set_item("model_rank", rows.iter().map(|r| r.best.as_ref().map(|b| b.model_rank)).collect::<Vec<_>>())?;
    d.set_item("real_cost", col(&|r| r.best.as_ref().map(|b| b.real_cost)))?;
    d.set_item("final_vinf_kms", col(&|r| r.best.as_ref().map(|b| b.final_vinf_kms)))?;
    d.set_item("dv_kms", col(&|r| r.best.as_ref().map(|b| b.dv_kms)))?;
    d.set_item("tof_days", col(&|r| r.best.as_ref().map(|b| b.tof_days)))?;
    d.set_item("end_alt_km", col(&|r| r.best.as_ref().map(|b| b.end_alt_km)))?;
    d.set_item("error", rows.iter().map(|r| r.error.clone()).collect::<Vec<_>>())?;
    Ok(d)
}

/// Candidates the model search should propose for flights of at most `max_tried` (default
/// `moonhop_ephem::fly::Settings`'s) candidates, with or without the model screen
/// (`moonhop_ephem::fly::Settings::pool`).
#[pyfunction]
#[pyo3(signature = (max_tried=None, screen=true))]
pub fn fly_pool(max_tried: Option<usize>, screen: bool) -> usize {
    let d = moonhop_ephem::fly::Settings::default();
    moonhop_ephem::fly::Settings { max_tried: max_tried.unwrap_or(d.max_tried), screen: if screen { d.screen } else { None }, ..d }.pool()
}

/// The release at `epoch` (ISO 8601, UTC unless it names a time scale) of exactly one of
/// `state` (geocentric ICRF, km, km/s) or `elements` with `mu_km3_s2`
/// (`moonhop_ephem::release::Release::from_state` / `from_elements`).
pub(crate) fn release_of(epoch: &str, state: Option<[f64; 6]>, elements: Option<[f64; 6]>, mu_km3_s2: Option<f64>) -> Result<moonhop_ephem::release::Release, Failure> {
    use moonhop_ephem::release::{Elements, Release};
    let t0 = parse_tdb_seconds(epoch)?;
    Ok(match (state, elements, mu_km3_s2) {
        (Some(s), None, None) => Release::from_state(t0, [s[0], s[1], s[2]], [s[3], s[4], s[5]])?,
        (Some(_), None, Some(_)) => return Err(Failure::Input("invalid mu_km3_s2: it goes with elements, not with a state".into())),
        (None, Some(e), Some(mu)) => {
            let el = Elements { a_km: e[0], e: e[1], i_deg: e[2], raan_deg: e[3], argp_deg: e[4], nu_deg: e[5] };
            Release::from_elements(t0, &el, mu)?
        }
        (None, Some(_), None) => return Err(Failure::Input("invalid mu_km3_s2 = None: elements need the mu they were written with".into())),
        (Some(_), Some(_), _) | (None, None, _) => return Err(Failure::Input("invalid release: give exactly one of state and elements".into())),
    })
}

/// A release flown in DE421 with the Moon's gravity to its first lunar periapsis inside the
/// Moon's sphere of influence (`moonhop_ephem::release::first_periapsis`). The release is at
/// `epoch` (ISO 8601, UTC unless it names a time scale: `... TDB`), given as exactly one of
/// `state` (x, y, z km, vx, vy, vz km/s, geocentric ICRF) or `elements` (a km, e, i, RAAN,
/// argument of perigee, true anomaly deg, EME2000) with `mu_km3_s2`. Returns the flyby's
/// fields (see `moonhop.ephemeris.FirstFlyby`) as a dict, the release's state under
/// "release_state" and its epoch under "release_tdb_s" / "release_date".
#[pyfunction]
#[pyo3(signature = (eph, epoch, state=None, elements=None, mu_km3_s2=None, max_days=60.0))]
pub fn first_flyby<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    epoch: String,
    state: Option<[f64; 6]>,
    elements: Option<[f64; 6]>,
    mu_km3_s2: Option<f64>,
    max_days: f64,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_ephem::release::{Settings, first_periapsis};
    let k = &eph.get().kernel;
    let (rel, f) = py
        .detach(|| {
            guarded(|| {
                let rel = release_of(&epoch, state, elements, mu_km3_s2)?;
                let set = Settings { max_days, ..Settings::default() };
                let f = first_periapsis(k, &rel, &set)?;
                Ok((rel, f))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("release_date", to_utc_string(from_tdb_seconds(rel.tdb_s)))?;
    d.set_item("release_tdb_s", rel.tdb_s)?;
    d.set_item("release_state", rel.state().to_vec())?;
    d.set_item("date", to_utc_string(from_tdb_seconds(f.tdb_s)))?;
    d.set_item("tdb_s", f.tdb_s)?;
    d.set_item("since_release_days", f.since_release_s / 86_400.0)?;
    let cat = |a: [f64; 3], b: [f64; 3]| vec![a[0], a[1], a[2], b[0], b[1], b[2]];
    d.set_item("state", cat(f.r_km, f.v_kms))?;
    d.set_item("moon_state", cat(f.rho_km, f.u_kms))?;
    for (key, v) in [
        ("alt_km", f.alt_km),
        ("speed_kms", f.speed_kms),
        ("ecc", f.ecc),
        ("vinf_kms", f.vinf_kms),
        ("lat_f_deg", f.lat_f_deg),
        ("beta_f_deg", f.beta_f_deg),
        ("b_t_km", f.b_t_km),
        ("b_r_km", f.b_r_km),
        ("incl_lunar_equator_deg", f.incl_lunar_equator_deg),
        ("incl_ecliptic_deg", f.incl_ecliptic_deg),
        ("theta_deg", f.theta_deg),
    ] {
        d.set_item(key, v)?;
    }
    d.set_item("captured", f.captured)?;
    d.set_item("arrival", f.arrival.as_char().to_string())?;
    d.set_item("vinf_in_icrf_kms", f.vinf_in_icrf_kms.to_vec())?;
    d.set_item("vinf_in_moon_frame_kms", f.vinf_in_moon_frame_kms.to_vec())?;
    d.set_item("vinf_local_kms", f.vinf_local_kms.to_vec())?;
    Ok(d)
}
