//! Dates and the DE421 ephemeris (issue 12): the kernel, the solar phase of dates and the
//! launch windows of a family. Conversions, GIL release and error mapping only; the work is
//! in `moonhop-ephem`.

use crate::chains::ChainIndex;
use crate::errors::{Failure, guarded};
use crate::{Outcome, put_f64};
use moonhop_ephem::time::{parse_tdb_seconds, to_utc_string, from_tdb_seconds};
use moonhop_ephem::{EphemError, Ephemeris as Kernel};
use numpy::{PyArray1, PyReadonlyArray1};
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
        | EphemError::InvalidInput { .. } => Failure::Input(msg),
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
