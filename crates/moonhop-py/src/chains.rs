//! Flybys and the chain optimiser of `moonhop-chains`: conversions (degrees, days, the local
//! basis as `(n, 2)` arrays) and the GIL released around the optimisation.

use crate::errors::{Failure, guarded};
use crate::pattern::FamilyPattern;
use crate::{Outcome, bad, check_finite, check_threads, on_pool, put_f64, tolerances};
use moonhop_chains::ChainError;
use moonhop_chains::exact::{Candidate, Request, Settings, Solution};
use moonhop_chains::flyby::{self, CaptureOrbit};
use moonhop_chains::optimize::{self, LegGuess, Problem, Start, optimize};
use moonhop_core::Subscript;
use moonhop_core::constants::{R_EARTH, R_MOON, SECONDS_PER_DAY};
use moonhop_families::transfer::describe;
use moonhop_families::{CorrectorConfig, Report, Status, Transfer};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) fn from_chain(e: ChainError) -> Failure {
    match e {
        ChainError::Core(c) => Failure::from(c),
        other => Failure::Input(other.to_string()),
    }
}

fn pairs(name: &str, v: &PyReadonlyArray2<'_, f64>) -> Outcome<Vec<[f64; 2]>> {
    let a = v.as_array();
    if a.ncols() != 2 {
        return Err(bad(name, format!("an array of shape {:?}", a.shape()), "expected shape (n, 2)"));
    }
    Ok(a.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

/// Angles between the vectors of two `(n, 2)` arrays, rad (no checks: any finite values).
#[pyfunction]
pub fn bend<'py>(py: Python<'py>, a: PyReadonlyArray2<'py, f64>, b: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (a, b) = (pairs("a", &a), pairs("b", &b));
    let (a, b) = a.and_then(|a| b.map(|b| (a, b))).map_err(|f| f.into_pyerr(py))?;
    if a.len() != b.len() {
        return Err(bad("b", format!("{} vectors", b.len()), &format!("expected {}", a.len())).into_pyerr(py));
    }
    Ok(PyArray1::from_vec(py, a.iter().zip(&b).map(|(u, v)| flyby::bend_rad(*u, *v)).collect()))
}

/// The flyby columns of every pair `(vinf_in[k], vinf_out[k])` (local basis, km/s; the lists
/// have equal lengths): `mismatch_kms`, `bend_rad`, `max_bend_mean_rad` and `rp_mean_km` (the
/// ballistic test's one-speed formulas at the mean speed), `ballistic` (that test within
/// `vinf_tol_kms`), `max_bend_rad` and `rp_km` (the two-speed powered flyby at `min_alt_km`),
/// `dv_kms` (its periapsis impulse, NaN where the bend needs a lower periapsis).
#[pyfunction]
#[pyo3(signature = (vinf_in, vinf_out, min_alt_km=100.0, vinf_tol_kms=1e-3))]
pub fn flybys<'py>(
    py: Python<'py>,
    vinf_in: PyReadonlyArray2<'py, f64>,
    vinf_out: PyReadonlyArray2<'py, f64>,
    min_alt_km: f64,
    vinf_tol_kms: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let rows = (|| -> Outcome<Vec<flyby::Flyby>> {
        let a = pairs("vinf_in", &vinf_in)?;
        let b = pairs("vinf_out", &vinf_out)?;
        if a.len() != b.len() {
            return Err(bad("vinf_out", format!("{} vectors", b.len()), &format!("expected {}", a.len())));
        }
        a.iter().zip(&b).map(|(u, v)| flyby::flyby(*u, *v, min_alt_km).map_err(from_chain)).collect()
    })()
    .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&flyby::Flyby) -> f64| -> Vec<f64> { rows.iter().map(f).collect() };
    put_f64(&d, "mismatch_kms", col(&|f| f.mismatch_kms()))?;
    put_f64(&d, "bend_rad", col(&|f| f.bend_rad))?;
    put_f64(&d, "max_bend_mean_rad", col(&|f| f.max_bend_mean_rad()))?;
    put_f64(&d, "rp_mean_km", col(&|f| f.rp_mean_km()))?;
    d.set_item("ballistic", PyArray1::from_vec(py, rows.iter().map(|f| f.ballistic(vinf_tol_kms)).collect::<Vec<bool>>()))?;
    put_f64(&d, "max_bend_rad", col(&|f| f.max_bend_rad))?;
    put_f64(&d, "rp_km", col(&|f| f.rp_km))?;
    put_f64(&d, "dv_kms", col(&|f| f.dv_or_nan()))?;
    Ok(d)
}

/// Largest bend (rad) at each speed `vinf_kms` (km/s) with periapsis altitude `min_alt_km`.
#[pyfunction]
#[pyo3(signature = (vinf_kms, min_alt_km))]
pub fn max_bend<'py>(py: Python<'py>, vinf_kms: PyReadonlyArray1<'py, f64>, min_alt_km: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let rp = R_MOON + min_alt_km;
    Ok(PyArray1::from_vec(py, vinf_kms.as_array().iter().map(|&v| flyby::max_bend_rad(v, rp)).collect()))
}

/// Burn at periapsis (km/s) from a hyperbola of excess speed `vinf_kms` (each) into the lunar
/// orbit of periapsis and apoapsis altitudes `peri_alt_km`, `apo_alt_km` (`CaptureOrbit::dv_kms`).
#[pyfunction]
pub fn capture_dv<'py>(py: Python<'py>, vinf_kms: PyReadonlyArray1<'py, f64>, peri_alt_km: f64, apo_alt_km: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let orbit = CaptureOrbit::new(peri_alt_km, apo_alt_km).map_err(|e| from_chain(e).into_pyerr(py))?;
    Ok(PyArray1::from_vec(py, vinf_kms.as_array().iter().map(|&v| orbit.dv_kms(v).0).collect()))
}

/// The row of a leg of the optimised chain (its full description, or the departure with NaN).
fn leg_row(leg: &moonhop_chains::leg::Leg, tol: &moonhop_core::Tolerances, impact_km: f64) -> Transfer {
    let dep = leg.departure();
    let report = Report { status: Status::Converged, lat_rad: leg.lat_rad, tof_s: leg.tof_s, miss_km: leg.miss_km, iterations: 0 };
    describe(&dep, &report, tol, impact_km)
        .unwrap_or_else(|| Transfer { status: Status::IntegrationFailed, ..Transfer::unsolved(&dep, &report) })
}

/// Optimises a fixed sequence of legs for minimum total impulse (SPEC §9).
///
/// The start: the Moon's solar phase `theta_start_deg` and either the incoming vector
/// `start_vinf_local` (km/s, local basis; the first flyby is costed) or, without it, a
/// release at `start_vinf_kms` (the first leg departs at that speed). The legs: a guess each
/// (`departure`, `vinf_kms`, `theta0_deg`, `lat0_deg`, `tof_days`). Options: lowest flyby
/// altitude `min_alt_km`; `capture_orbit_km = (periapsis, apoapsis)` altitudes of a capture at
/// the last arrival; `min_final_vinf_kms` (an escape floor); `epoch_window_days = (lo, hi)`
/// (the start may move in time). Returns a dict: `status`, `iterations`, `total_dv_kms`,
/// `capture_dv_kms` (NaN without a capture), `epoch_shift_days`, `lost_leg` (-1 if none) and
/// `lost_status`, `edge_leg` (the leg whose family ends at the point where the run stopped, -1
/// if none; `moonhop_chains::optimize::Solution::edge_leg`), `merit_history`, `legs` (the database columns of each leg) and `flybys`
/// (`leg`, `vinf_in_r_kms`, `vinf_in_v_kms`, `vinf_out_r_kms`, `vinf_out_v_kms`, `bend_rad`,
/// `max_bend_rad`, `rp_km`, `dv_kms`, `feasible`).
#[pyfunction]
#[pyo3(signature = (theta_start_deg, start_vinf_kms, start_vinf_local, departure, vinf_kms, theta0_deg, lat0_deg, tof_days, min_alt_km=100.0, capture_orbit_km=None, min_final_vinf_kms=None, epoch_window_days=None, max_iterations=None, trust_kms=0.05, miss_tol_km=1e-5, rtol=None, impact_alt_km=100.0))]
#[allow(clippy::too_many_arguments)]
pub fn optimize_chain<'py>(
    py: Python<'py>,
    theta_start_deg: f64,
    start_vinf_kms: f64,
    start_vinf_local: Option<Vec<f64>>,
    departure: Vec<String>,
    vinf_kms: Vec<f64>,
    theta0_deg: Vec<f64>,
    lat0_deg: Vec<f64>,
    tof_days: Vec<f64>,
    min_alt_km: f64,
    capture_orbit_km: Option<(f64, f64)>,
    min_final_vinf_kms: Option<f64>,
    epoch_window_days: Option<(f64, f64)>,
    max_iterations: Option<i64>,
    trust_kms: f64,
    miss_tol_km: f64,
    rtol: Option<f64>,
    impact_alt_km: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let checked = (|| -> Outcome<(Problem, optimize::Settings)> {
        check_finite("theta_start_deg", theta_start_deg)?;
        let n = departure.len();
        for (name, v) in [("vinf_kms", &vinf_kms), ("theta0_deg", &theta0_deg), ("lat0_deg", &lat0_deg), ("tof_days", &tof_days)] {
            if v.len() != n {
                return Err(bad(name, format!("a list of length {}", v.len()), &format!("expected length {n}")));
            }
        }
        let start = match start_vinf_local.as_deref() {
            Some([r, v]) => Start::Vector([*r, *v]),
            Some(other) => return Err(bad("start_vinf_local", format!("{other:?}"), "expected 2 numbers")),
            None => Start::Speed(start_vinf_kms),
        };
        let mut legs = Vec::with_capacity(n);
        for k in 0..n {
            legs.push(LegGuess {
                subscript: Subscript::parse(&departure[k]).map_err(|e| Failure::from(e).context(&format!("leg {k}")))?,
                vinf_kms: vinf_kms[k],
                theta0_rad: theta0_deg[k].to_radians(),
                lat_rad: lat0_deg[k].to_radians(),
                tof_s: tof_days[k] * SECONDS_PER_DAY,
            });
        }
        let capture = match capture_orbit_km {
            Some((p, a)) => Some(CaptureOrbit::new(p, a).map_err(from_chain)?),
            None => None,
        };
        let defaults = optimize::Settings::default();
        let max_iterations = max_iterations.unwrap_or(i64::from(defaults.max_iterations));
        if !(1..=10_000).contains(&max_iterations) {
            return Err(bad("max_iterations", max_iterations, "must lie in [1, 10000]"));
        }
        if !(miss_tol_km.is_finite() && miss_tol_km > 0.0) {
            return Err(bad("miss_tol_km", miss_tol_km, "must be positive and finite"));
        }
        if !(impact_alt_km.is_finite() && impact_alt_km >= 0.0) {
            return Err(bad("impact_alt_km", impact_alt_km, "must be finite and >= 0"));
        }
        let tol = tolerances(rtol)?;
        let problem = Problem {
            theta_start_rad: theta_start_deg.to_radians(),
            start,
            legs,
            min_alt_km,
            capture,
            min_final_vinf_kms,
            epoch_window_days,
        };
        let settings = optimize::Settings {
            max_iterations: max_iterations as u32,
            trust_kms,
            corrector: CorrectorConfig { miss_tol_km, tol, ..CorrectorConfig::default() },
            ..defaults
        };
        Ok((problem, settings))
    })();
    let (problem, settings) = checked.map_err(|f| f.into_pyerr(py))?;
    let impact_km = R_EARTH + impact_alt_km;
    let (sol, rows) = py
        .detach(|| {
            guarded(|| {
                let sol = optimize(&problem, &settings).map_err(from_chain)?;
                let rows: Vec<Transfer> = sol.legs.iter().map(|l| leg_row(l, &settings.corrector.tol, impact_km)).collect();
                Ok((sol, rows))
            })
        })
        .map_err(|f: Failure| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("status", sol.status.as_str())?;
    d.set_item("iterations", sol.iterations)?;
    d.set_item("total_dv_kms", sol.total_dv_kms)?;
    d.set_item("capture_dv_kms", sol.capture_dv_kms.unwrap_or(f64::NAN))?;
    d.set_item("epoch_shift_days", sol.epoch_shift_days)?;
    d.set_item("lost_leg", sol.lost_leg.map_or(-1, |l| l.0 as i64))?;
    d.set_item("lost_status", sol.lost_leg.map_or("", |l| l.1.as_str()))?;
    d.set_item("edge_leg", sol.edge_leg.map_or(-1, |l| l as i64))?;
    d.set_item("merit_history", sol.merit_history.clone())?;
    d.set_item("legs", crate::correct::transfers_dict(py, &rows)?)?;
    let fb = PyDict::new(py);
    let col = |f: &dyn Fn(&flyby::Flyby) -> f64| -> Vec<f64> { sol.flybys.iter().map(|(_, x)| f(x)).collect() };
    fb.set_item("leg", sol.flybys.iter().map(|(k, _)| *k as i64).collect::<Vec<i64>>())?;
    put_f64(&fb, "vinf_in_r_kms", col(&|f| f.vin[0]))?;
    put_f64(&fb, "vinf_in_v_kms", col(&|f| f.vin[1]))?;
    put_f64(&fb, "vinf_out_r_kms", col(&|f| f.vout[0]))?;
    put_f64(&fb, "vinf_out_v_kms", col(&|f| f.vout[1]))?;
    put_f64(&fb, "bend_rad", col(&|f| f.bend_rad))?;
    put_f64(&fb, "max_bend_rad", col(&|f| f.max_bend_rad))?;
    put_f64(&fb, "rp_km", col(&|f| f.rp_km))?;
    put_f64(&fb, "dv_kms", col(&|f| f.dv_kms))?;
    fb.set_item("feasible", sol.flybys.iter().map(|(_, f)| f.feasible).collect::<Vec<bool>>())?;
    d.set_item("flybys", fb)?;
    Ok(d)
}

// --- Chain search over branch segments (moonhop_chains::segments, moonhop_chains::search) ---

/// The branch segments of a database, built once from its columns (`Database` keeps one,
/// so that a search does not rebuild them).
#[pyclass(name = "ChainIndex", module = "moonhop._moonhop", frozen)]
pub struct ChainIndex {
    pub(crate) index: moonhop_chains::segments::BranchIndex,
}

fn subscripts(name: &str, v: &[String]) -> Outcome<Vec<Subscript>> {
    v.iter().enumerate().map(|(i, s)| Subscript::parse(s).map_err(|e| Failure::from(e).context(&format!("{name}[{i}]")))).collect()
}

#[pymethods]
impl ChainIndex {
    /// Builds the segments of every (v-infinity level, departure) of a table given as
    /// columns (the database columns of the same names, every one of equal length).
    #[new]
    #[pyo3(signature = (name, branch_id, branch_seq, vinf_kms, theta0_deg, departure, lat0_deg, tof_days, vinf_f_kms, arrival, lat_f_deg, status))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        name: Vec<String>,
        branch_id: PyReadonlyArray1<'_, u64>,
        branch_seq: PyReadonlyArray1<'_, u32>,
        vinf_kms: PyReadonlyArray1<'_, f64>,
        theta0_deg: PyReadonlyArray1<'_, f64>,
        departure: Vec<String>,
        lat0_deg: PyReadonlyArray1<'_, f64>,
        tof_days: PyReadonlyArray1<'_, f64>,
        vinf_f_kms: PyReadonlyArray1<'_, f64>,
        arrival: Vec<String>,
        lat_f_deg: PyReadonlyArray1<'_, f64>,
        status: Vec<String>,
    ) -> PyResult<Self> {
        let f = |a: &PyReadonlyArray1<'_, f64>| a.as_array().to_vec();
        let rows = (|| -> Outcome<moonhop_chains::segments::BranchRows> {
            Ok(moonhop_chains::segments::BranchRows {
                branch_id: branch_id.as_array().to_vec(),
                branch_seq: branch_seq.as_array().to_vec(),
                vinf_kms: f(&vinf_kms),
                theta0_deg: f(&theta0_deg),
                departure: subscripts("departure", &departure)?,
                lat0_deg: f(&lat0_deg),
                tof_days: f(&tof_days),
                vinf_f_kms: f(&vinf_f_kms),
                arrival: subscripts("arrival", &arrival)?,
                lat_f_deg: f(&lat_f_deg),
                status: status
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        moonhop_db::schema::parse_status(s).ok_or_else(|| bad(&format!("status[{i}]"), format!("{s:?}"), "not a corrector status"))
                    })
                    .collect::<Outcome<Vec<Status>>>()?,
                name,
            })
        })()
        .map_err(|f| f.into_pyerr(py))?;
        let index = py
            .detach(|| guarded(|| moonhop_chains::segments::BranchIndex::new(rows).map_err(from_chain)))
            .map_err(|f| f.into_pyerr(py))?;
        Ok(Self { index })
    }

    /// Number of segments (every level and departure).
    fn __len__(&self) -> usize {
        self.index.n_segments()
    }

    /// The table level nearest `vinf_kms` (km/s; the lower of two equally near), None for a
    /// table without rows (`BranchIndex::nearest_level`).
    fn nearest_level(&self, vinf_kms: f64) -> Option<f64> {
        self.index.nearest_level(vinf_kms).map(|l| self.index.levels_kms[l])
    }

    /// The interpolated guesses at `theta0_deg` on the level nearest `vinf_kms` of the
    /// families `families` (`moonhop_chains::exact`, `BranchIndex::candidates`): columns
    /// `name`, `branch_id`, `departure`, `vinf_kms` (the level), `theta0_deg` (in [0, 360)),
    /// `lat0_deg`, `tof_days`, `vinf_f_kms`, `lat_f_deg`, `arrival`.
    #[pyo3(signature = (families, vinf_kms, theta0_deg, departure=None))]
    fn candidates<'py>(&self, py: Python<'py>, families: &Bound<'py, FamilyPattern>, vinf_kms: f64, theta0_deg: f64,
                       departure: Option<&str>) -> PyResult<Bound<'py, PyDict>> {
        let c = request(families, vinf_kms, theta0_deg, departure)
            .and_then(|req| self.index.candidates(&req).map_err(from_chain))
            .map_err(|f| f.into_pyerr(py))?;
        let rows = &self.index.rows;
        let col = |f: &dyn Fn(&Candidate) -> f64| -> Vec<f64> { c.iter().map(f).collect() };
        let d = PyDict::new(py);
        d.set_item("name", c.iter().map(|x| rows.name[x.row].as_str()).collect::<Vec<&str>>())?;
        d.set_item("branch_id", PyArray1::from_vec(py, c.iter().map(|x| rows.branch_id[x.row]).collect::<Vec<u64>>()))?;
        d.set_item("departure", c.iter().map(|x| x.departure.as_char().to_string()).collect::<Vec<String>>())?;
        put_f64(&d, "vinf_kms", col(&|x| x.level_kms))?;
        put_f64(&d, "theta0_deg", col(&|x| x.theta0_deg))?;
        put_f64(&d, "lat0_deg", col(&|x| x.lat0_deg))?;
        put_f64(&d, "tof_days", col(&|x| x.tof_days))?;
        put_f64(&d, "vinf_f_kms", col(&|x| x.vinf_f_kms))?;
        put_f64(&d, "lat_f_deg", col(&|x| x.lat_f_deg))?;
        d.set_item("arrival", c.iter().map(|x| rows.arrival[x.row].as_char().to_string()).collect::<Vec<String>>())?;
        Ok(d)
    }

    /// Every solution of the families `families` at exactly `vinf_kms` and `theta0_deg`
    /// (`BranchIndex::solutions`), corrected at the table's `rtol` and a tenth of its
    /// `miss_tol_km` on `threads` workers: the database columns plus `vinf_steps`.
    #[pyo3(signature = (families, vinf_kms, theta0_deg, departure=None, rtol=None, miss_tol_km=None, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn solutions<'py>(&self, py: Python<'py>, families: &Bound<'py, FamilyPattern>, vinf_kms: f64, theta0_deg: f64,
                      departure: Option<&str>, rtol: Option<f64>, miss_tol_km: Option<f64>,
                      threads: Option<i64>) -> PyResult<Bound<'py, PyDict>> {
        let checked = (|| -> Outcome<_> {
            Ok((request(families, vinf_kms, theta0_deg, departure)?, table_settings(rtol, miss_tol_km)?, check_threads(threads)?))
        })();
        let (req, settings, threads) = checked.map_err(|f| f.into_pyerr(py))?;
        let idx = &self.index;
        let sols = py
            .detach(|| guarded(|| on_pool(threads, || idx.solutions(&req, &settings).map_err(from_chain))?))
            .map_err(|f| f.into_pyerr(py))?;
        solutions_dict(py, &sols)
    }

    /// The one transfer of `BranchIndex::transfer` (TOF nearest `tof_days`, else the
    /// shortest) as a one-row dict of `solutions`' columns; `InvalidInputError` naming `family`
    /// and the theta0 arcs covered at the level when there is none.
    #[pyo3(signature = (families, family, vinf_kms, theta0_deg, departure=None, tof_days=None, rtol=None, miss_tol_km=None))]
    #[allow(clippy::too_many_arguments)]
    fn transfer<'py>(&self, py: Python<'py>, families: &Bound<'py, FamilyPattern>, family: &str, vinf_kms: f64,
                     theta0_deg: f64, departure: Option<&str>, tof_days: Option<f64>, rtol: Option<f64>,
                     miss_tol_km: Option<f64>) -> PyResult<Bound<'py, PyDict>> {
        let checked = (|| -> Outcome<_> { Ok((request(families, vinf_kms, theta0_deg, departure)?, table_settings(rtol, miss_tol_km)?)) })();
        let (req, settings) = checked.map_err(|f| f.into_pyerr(py))?;
        let idx = &self.index;
        let sol = py
            .detach(|| guarded(|| idx.transfer(&req, family, tof_days, &settings).map_err(from_chain)))
            .map_err(|f| f.into_pyerr(py))?;
        solutions_dict(py, std::slice::from_ref(&sol))
    }

    /// The table's v-infinity levels, km/s, ascending.
    #[getter]
    fn levels_kms(&self) -> Vec<f64> {
        self.index.levels_kms.clone()
    }

    /// A known leg's branch at another phase (`moonhop_chains::segments::BranchIndex::on_branch`):
    /// `(level_kms, lat0_deg, tof_days)`, or None where the branch does not reach `theta0_deg`.
    #[pyo3(signature = (vinf_kms, departure, theta0_deg, branch_id, lat0_deg, tof_days))]
    fn on_branch(
        &self,
        py: Python<'_>,
        vinf_kms: f64,
        departure: &str,
        theta0_deg: f64,
        branch_id: u64,
        lat0_deg: f64,
        tof_days: f64,
    ) -> PyResult<Option<(f64, f64, f64)>> {
        let dep = Subscript::parse(departure).map_err(|e| Failure::from(e).context("departure").into_pyerr(py))?;
        Ok(self
            .index
            .on_branch(vinf_kms, dep, theta0_deg, branch_id, lat0_deg, tof_days)
            .map(|(level, h)| (level, h.lat0_deg, h.tof_days)))
    }
}

/// An exact-transfer request (`moonhop_chains::exact::Request`; both departures without one).
fn request<'a>(families: &'a Bound<'_, FamilyPattern>, vinf_kms: f64, theta0_deg: f64, departure: Option<&str>) -> Outcome<Request<'a>> {
    let departure = departure.map(|d| Subscript::parse(d).map_err(|e| Failure::from(e).context("departure"))).transpose()?;
    Ok(Request { families: &families.get().pattern, vinf_kms, theta0_deg, departure })
}

/// The corrector settings of a table of tolerance `rtol` and miss tolerance `miss_tol_km`.
pub(crate) fn table_settings(rtol: Option<f64>, miss_tol_km: Option<f64>) -> Outcome<Settings> {
    Settings::for_table(tolerances(rtol)?, miss_tol_km).map_err(from_chain)
}

/// The database columns of `sols` plus `vinf_steps` (`branch_id` as a uint64 array).
fn solutions_dict<'py>(py: Python<'py>, sols: &[Solution]) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<Transfer> = sols.iter().map(|s| s.transfer.clone()).collect();
    let d = crate::correct::transfers_dict(py, &rows)?;
    d.set_item("branch_id", PyArray1::from_vec(py, rows.iter().map(|t| t.branch_id).collect::<Vec<u64>>()))?;
    d.set_item("vinf_steps", sols.iter().map(|s| s.vinf_steps).collect::<Vec<u32>>())?;
    Ok(d)
}

fn count(name: &str, v: i64) -> Outcome<usize> {
    if v >= 1 { Ok(v as usize) } else { Err(bad(name, v, "expected an integer >= 1")) }
}

/// Beam search of chains over the segments of `index` (see `moonhop.chains.search`; the
/// rules are those of `moonhop_chains::search`). The start: the Moon's solar phase
/// `theta_deg`, `epoch_days`, and the incoming vector `vinf_local_kms` (local basis, km/s)
/// or a release speed `vinf_kms`. `families`: the allowed names (already resolved from a
/// pattern). Returns a dict of leg columns with a `chain` column (index of the chain, best
/// first) and per chain `score`, `tof_days_total`, `dv_kms_total`.
#[pyfunction]
#[pyo3(signature = (index, theta_deg, epoch_days=0.0, vinf_kms=None, vinf_local_kms=None, max_legs=3, min_legs=1, min_alt_km=100.0, vinf_tol_kms=0.15, max_tof_days=None, max_leg_tof_days=None, families=None, objective="max_vinf", top=10, beam=200, monotone=false, max_dv_kms=None, max_total_dv_kms=None, min_final_vinf_kms=None, max_final_vinf_kms=None, max_alt_km=None, max_leg_revs=None))]
#[allow(clippy::too_many_arguments)]
pub fn search_chains<'py>(
    py: Python<'py>,
    index: &Bound<'py, ChainIndex>,
    theta_deg: f64,
    epoch_days: f64,
    vinf_kms: Option<f64>,
    vinf_local_kms: Option<(f64, f64)>,
    max_legs: i64,
    min_legs: i64,
    min_alt_km: f64,
    vinf_tol_kms: f64,
    max_tof_days: Option<f64>,
    max_leg_tof_days: Option<f64>,
    families: Option<Vec<String>>,
    objective: &str,
    top: i64,
    beam: i64,
    monotone: bool,
    max_dv_kms: Option<f64>,
    max_total_dv_kms: Option<f64>,
    min_final_vinf_kms: Option<f64>,
    max_final_vinf_kms: Option<f64>,
    max_alt_km: Option<f64>,
    max_leg_revs: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_chains::search::{DEFAULT_MAX_ALT_KM, Objective, SearchOptions, Start, search};
    let checked = (|| -> Outcome<(Start, SearchOptions)> {
        let start = Start {
            theta_deg,
            epoch_days,
            vinf_local_kms: vinf_local_kms.map(|(r, v)| [r, v]),
            vinf_kms: vinf_kms.unwrap_or(f64::NAN),
        };
        let opt = SearchOptions {
            max_legs: count("max_legs", max_legs)?,
            min_legs: count("min_legs", min_legs)?,
            min_alt_km,
            max_alt_km: max_alt_km.unwrap_or(DEFAULT_MAX_ALT_KM),
            max_leg_revs: match max_leg_revs {
                Some(r) if r < 0 => return Err(bad("max_leg_revs", r, "must be >= 0")),
                r => r.map(|r| r as usize),
            },
            vinf_tol_kms,
            max_tof_days,
            max_leg_tof_days,
            families,
            objective: Objective::parse(objective).map_err(from_chain)?,
            top: count("top", top)?,
            beam: count("beam", beam)?,
            monotone,
            max_dv_kms,
            max_total_dv_kms,
            min_final_vinf_kms,
            max_final_vinf_kms,
        };
        Ok((start, opt))
    })();
    let (start, opt) = checked.map_err(|f| f.into_pyerr(py))?;
    let idx = &index.get().index;
    let found = py.detach(|| guarded(|| search(idx, &start, &opt).map_err(from_chain))).map_err(|f| f.into_pyerr(py))?;
    let legs: Vec<(usize, &moonhop_chains::search::ChainLeg)> =
        found.iter().enumerate().flat_map(|(c, ch)| ch.legs.iter().map(move |l| (c, l))).collect();
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&moonhop_chains::search::ChainLeg) -> f64| -> Vec<f64> { legs.iter().map(|(_, l)| f(l)).collect() };
    d.set_item("chain", legs.iter().map(|(c, _)| *c as i64).collect::<Vec<i64>>())?;
    d.set_item("name", legs.iter().map(|(_, l)| l.name.as_str()).collect::<Vec<&str>>())?;
    put_f64(&d, "vinf_kms", col(&|l| l.vinf_kms))?;
    put_f64(&d, "theta0_deg", col(&|l| l.theta0_deg))?;
    d.set_item("departure", legs.iter().map(|(_, l)| l.departure.as_char().to_string()).collect::<Vec<String>>())?;
    put_f64(&d, "lat0_deg", col(&|l| l.lat0_deg))?;
    put_f64(&d, "tof_days", col(&|l| l.tof_days))?;
    put_f64(&d, "vinf_f_kms", col(&|l| l.vinf_f_kms))?;
    d.set_item("arrival", legs.iter().map(|(_, l)| l.arrival.as_char().to_string()).collect::<Vec<String>>())?;
    put_f64(&d, "lat_f_deg", col(&|l| l.lat_f_deg))?;
    put_f64(&d, "theta_f_deg", col(&|l| l.theta_f_deg))?;
    put_f64(&d, "epoch_days", col(&|l| l.epoch_days))?;
    d.set_item("branch_id", legs.iter().map(|(_, l)| l.branch_id).collect::<Vec<u64>>())?;
    put_f64(&d, "flyby_dv_kms", col(&|l| l.flyby_dv_kms))?;
    put_f64(&d, "score", found.iter().map(|c| c.score).collect())?;
    put_f64(&d, "tof_days_total", found.iter().map(|c| c.tof_days).collect())?;
    put_f64(&d, "dv_kms_total", found.iter().map(|c| c.dv_kms).collect())?;
    Ok(d)
}
