//! Low thrust (SPEC §10): spacecraft, typed arc tables and thrust flights from a release
//! (`moonhop_ephem::thrust`, `arc_table`, `thrust_track`). Conversions, GIL release and error
//! mapping only; the work is in `moonhop-ephem`.

use crate::ephem::{Ephemeris, release_of};
use crate::errors::{Failure, guarded};
use moonhop_ephem::arc_table::{self, Arc};
use moonhop_ephem::sampling::Sampling;
use moonhop_ephem::shadow::Occulter;
use moonhop_ephem::thrust::{FlightStatus, Segment, Settings, Spacecraft, ThrustFrame};
use moonhop_ephem::thrust_track::{Impact, fly_release};
use moonhop_ephem::time::{from_tdb_seconds, to_utc_string};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// (wet_mass_kg, thrust_n, isp_s, propellant_kg, solar_electric).
type Craft = (f64, f64, f64, f64, bool);

fn utc(tdb_s: f64) -> String {
    to_utc_string(from_tdb_seconds(tdb_s))
}

fn craft(c: Craft) -> Spacecraft {
    Spacecraft { wet_mass_kg: c.0, thrust_n: c.1, isp_s: c.2, propellant_kg: c.3, solar_electric: c.4 }
}

fn frame_name(f: ThrustFrame) -> &'static str {
    match f {
        ThrustFrame::Icrf => "icrf",
        ThrustFrame::EarthVelocity => "earth_velocity",
        ThrustFrame::MoonVelocity => "moon_velocity",
    }
}

fn body_name(b: Occulter) -> &'static str {
    match b {
        Occulter::Earth => "earth",
        Occulter::Moon => "moon",
    }
}

/// The spacecraft constants of `moonhop_ephem::thrust::Spacecraft` (`"lunah_map"`,
/// `"horyu_vi"`): (wet_mass_kg, thrust_n, isp_s, propellant_kg, solar_electric).
#[pyfunction]
pub fn spacecraft_preset(py: Python<'_>, name: &str) -> PyResult<Craft> {
    let s = match name {
        "lunah_map" => Spacecraft::LUNAH_MAP,
        "horyu_vi" => Spacecraft::HORYU_VI,
        other => return Err(crate::errors::invalid_input(py, format!("invalid spacecraft {other:?}: expected lunah_map or horyu_vi"))),
    };
    Ok((s.wet_mass_kg, s.thrust_n, s.isp_s, s.propellant_kg, s.solar_electric))
}

/// Checks a spacecraft (`Spacecraft::validate`) and returns its dry mass (kg), exhaust speed
/// (km/s) and mass flow at full throttle (kg/s).
#[pyfunction]
pub fn spacecraft_check(py: Python<'_>, c: Craft) -> PyResult<(f64, f64, f64)> {
    let s = craft(c);
    guarded(|| Ok(s.validate()?)).map_err(|f| f.into_pyerr(py))?;
    Ok((s.dry_mass_kg(), s.exhaust_speed_kms(), s.mass_flow_kg_s()))
}

/// The Δv of thrusting from the spacecraft's wet mass down to `m_kg`, km/s
/// (`Spacecraft::delta_v_kms`).
#[pyfunction]
pub fn spacecraft_delta_v(c: Craft, m_kg: f64) -> f64 {
    craft(c).delta_v_kms(m_kg)
}

/// Horyu-VI's arc table `n` (1, 2 or 3) as the paper prints it (`arc_table::HORYU_VI_TABLE_*`).
#[pyfunction]
pub fn horyu_vi_table(py: Python<'_>, n: i64) -> PyResult<&'static str> {
    match n {
        1 => Ok(arc_table::HORYU_VI_TABLE_1),
        2 => Ok(arc_table::HORYU_VI_TABLE_2),
        3 => Ok(arc_table::HORYU_VI_TABLE_3),
        other => Err(crate::errors::invalid_input(py, format!("invalid table = {other}: Horyu-VI's paper prints Tables 1, 2 and 3"))),
    }
}

/// The arcs of `rows` (duration_days, alpha_deg, beta_deg, throttle), each checked by
/// `Arc::validate` (an error names the row).
fn arcs_of(rows: &[[f64; 4]]) -> Result<Vec<Arc>, Failure> {
    rows.iter()
        .enumerate()
        .map(|(k, a)| {
            let arc = Arc { duration_days: a[0], alpha_deg: a[1], beta_deg: a[2], throttle: a[3] };
            arc.validate().map_err(|e| Failure::Input(format!("invalid arc table row {k}: {e}")))?;
            Ok(arc)
        })
        .collect()
}

/// The thrust segments of `rows` ([`arcs_of`], then `Arc::to_segment`).
fn segments_of(rows: &[[f64; 4]]) -> Result<Vec<Segment>, Failure> {
    Ok(arcs_of(rows)?.iter().map(Arc::to_segment).collect::<Result<Vec<Segment>, _>>()?)
}

/// An arc table from `text` (`arc_table::parse`) or from `rows` of (duration_days, alpha_deg,
/// beta_deg, throttle) (each checked by `Arc::validate`): a dict of its columns with each
/// arc's unit direction in ICRF (`dir_x`, `dir_y`, `dir_z`; `Arc::direction`).
#[pyfunction]
#[pyo3(signature = (text=None, rows=None))]
pub fn arc_table_columns<'py>(py: Python<'py>, text: Option<String>, rows: Option<Vec<[f64; 4]>>) -> PyResult<Bound<'py, PyDict>> {
    let arcs = guarded(|| match (text, rows) {
        (Some(t), None) => Ok(arc_table::parse(&t)?),
        (None, Some(r)) => arcs_of(&r),
        _ => Err(Failure::Input("invalid arc table: give exactly one of text and rows".into())),
    })
    .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("duration_days", arcs.iter().map(|a| a.duration_days).collect::<Vec<_>>())?;
    d.set_item("alpha_deg", arcs.iter().map(|a| a.alpha_deg).collect::<Vec<_>>())?;
    d.set_item("beta_deg", arcs.iter().map(|a| a.beta_deg).collect::<Vec<_>>())?;
    d.set_item("throttle", arcs.iter().map(|a| a.throttle).collect::<Vec<_>>())?;
    for (i, key) in ["dir_x", "dir_y", "dir_z"].into_iter().enumerate() {
        d.set_item(key, arcs.iter().map(|a| a.direction()[i]).collect::<Vec<_>>())?;
    }
    Ok(d)
}

/// The release at `epoch` of exactly one of `state` or `elements` with `mu_km3_s2`
/// (`moonhop_ephem::release::Release`): (tdb_s, date UTC, state).
#[pyfunction]
#[pyo3(signature = (epoch, state=None, elements=None, mu_km3_s2=None))]
pub fn release_state(py: Python<'_>, epoch: String, state: Option<[f64; 6]>, elements: Option<[f64; 6]>, mu_km3_s2: Option<f64>) -> PyResult<(f64, String, Vec<f64>)> {
    let r = guarded(|| release_of(&epoch, state, elements, mu_km3_s2)).map_err(|f| f.into_pyerr(py))?;
    Ok((r.tdb_s, utc(r.tdb_s), r.state().to_vec()))
}

/// `rows` (n, k) as a numpy array.
fn matrix<'py, const K: usize>(py: Python<'py>, rows: impl Iterator<Item = [f64; K]>) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = rows.flat_map(|r| r.into_iter()).collect();
    let n = flat.len() / K;
    Ok(PyArray1::from_vec(py, flat).reshape([n, K])?.into_any())
}

/// Flies an arc table (`rows` of duration_days, alpha_deg, beta_deg, throttle, then a coast of
/// `coast_after_days` when > 0) from the release at `tdb_s` with geocentric ICRF `state` with
/// the spacecraft `c` in DE421 with the Moon's gravity, the Sun moved by `sun_shift_deg`
/// (`moonhop_ephem::thrust_track::fly_release`). Returns a dict: `status`
/// (`completed`, `propellant_exhausted`, `moon_impact`, `earth_impact`), `theta_sm0_deg`,
/// `burn_s`, `end_tdb_s`, `end_state` (7), `samples`, `arcs`, `approaches`, `shadows` (dicts
/// of columns).
#[pyfunction]
#[pyo3(signature = (eph, c, tdb_s, state, rows, sun_shift_deg=0.0, coast_after_days=0.0, step_fraction=None, max_step_s=None))]
#[allow(clippy::too_many_arguments)]
pub fn fly_arcs<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    c: Craft,
    tdb_s: f64,
    state: [f64; 6],
    rows: Vec<[f64; 4]>,
    sun_shift_deg: f64,
    coast_after_days: f64,
    step_fraction: Option<f64>,
    max_step_s: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let k = eph.get().kernel();
    let sc = craft(c);
    let f = py
        .detach(|| {
            guarded(|| {
                let release = moonhop_ephem::release::Release::from_state(tdb_s, [state[0], state[1], state[2]], [state[3], state[4], state[5]])?;
                let mut segments = segments_of(&rows)?;
                if !(coast_after_days.is_finite() && coast_after_days >= 0.0) {
                    return Err(Failure::Input(format!("invalid coast_after_days = {coast_after_days}: must be finite and >= 0")));
                }
                if coast_after_days > 0.0 {
                    segments.push(Segment::coast(coast_after_days * 86_400.0));
                }
                let d = Sampling::default();
                let sampling = Sampling { step_fraction: step_fraction.unwrap_or(d.step_fraction), max_step_s: max_step_s.unwrap_or(d.max_step_s) };
                Ok(fly_release(k, &sc, &release, &segments, sun_shift_deg, &Settings::default(), &sampling)?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let t0 = f.release.tdb_s;
    let tr = &f.track;
    let d = PyDict::new(py);
    let status = match (tr.impact, tr.flight.status) {
        (Some(Impact::Moon), _) => "moon_impact",
        (Some(Impact::Earth), _) => "earth_impact",
        (None, FlightStatus::PropellantExhausted { .. }) => "propellant_exhausted",
        (None, FlightStatus::Completed) => "completed",
    };
    d.set_item("status", status)?;
    d.set_item("theta_sm0_deg", f.theta_sm0_deg)?;
    d.set_item("sun_shift_deg", f.sun_shift_deg)?;
    d.set_item("burn_s", tr.flight.burn_s)?;
    d.set_item("end_tdb_s", t0 + tr.flight.t_s)?;
    d.set_item("end_state", tr.flight.y.to_vec())?;

    let s = PyDict::new(py);
    s.set_item("tdb_s", PyArray1::from_vec(py, f.samples.iter().map(|p| p.tdb_s).collect()))?;
    s.set_item("date", f.samples.iter().map(|p| utc(p.tdb_s)).collect::<Vec<_>>())?;
    s.set_item("y", matrix(py, f.samples.iter().map(|p| p.sample.y))?)?;
    s.set_item("segment", f.samples.iter().map(|p| p.sample.segment).collect::<Vec<_>>())?;
    s.set_item("thrusting", f.samples.iter().map(|p| p.sample.thrusting).collect::<Vec<_>>())?;
    s.set_item("r_se_rot_km", matrix(py, f.samples.iter().map(|p| p.r_se_rot_km))?)?;
    s.set_item("thrust_kms2", PyArray1::from_vec(py, f.samples.iter().map(|p| p.thrust_kms2).collect()))?;
    s.set_item("sun_gradient_kms2", PyArray1::from_vec(py, f.samples.iter().map(|p| p.sun_gradient_kms2).collect()))?;
    d.set_item("samples", s)?;

    let a = PyDict::new(py);
    a.set_item("segment", tr.arcs.iter().map(|x| x.segment).collect::<Vec<_>>())?;
    a.set_item("start_tdb_s", tr.arcs.iter().map(|x| t0 + x.t0_s).collect::<Vec<_>>())?;
    a.set_item("end_tdb_s", tr.arcs.iter().map(|x| t0 + x.t1_s).collect::<Vec<_>>())?;
    a.set_item("start_date", tr.arcs.iter().map(|x| utc(t0 + x.t0_s)).collect::<Vec<_>>())?;
    a.set_item("end_date", tr.arcs.iter().map(|x| utc(t0 + x.t1_s)).collect::<Vec<_>>())?;
    a.set_item("thrusting", tr.arcs.iter().map(|x| x.thrusting).collect::<Vec<_>>())?;
    a.set_item("shadow", tr.arcs.iter().map(|x| x.shadow.map(body_name)).collect::<Vec<_>>())?;
    a.set_item("throttle", tr.arcs.iter().map(|x| if x.thrusting { x.throttle } else { 0.0 }).collect::<Vec<_>>())?;
    a.set_item("frame", tr.arcs.iter().map(|x| frame_name(x.frame)).collect::<Vec<_>>())?;
    for (i, key) in ["dir_x", "dir_y", "dir_z"].into_iter().enumerate() {
        a.set_item(key, tr.arcs.iter().map(|x| x.direction_icrf[i]).collect::<Vec<_>>())?;
    }
    d.set_item("arcs", a)?;

    let p = PyDict::new(py);
    p.set_item("tdb_s", tr.approaches.iter().map(|x| t0 + x.t_s).collect::<Vec<_>>())?;
    p.set_item("date", tr.approaches.iter().map(|x| utc(t0 + x.t_s)).collect::<Vec<_>>())?;
    p.set_item("since_release_days", tr.approaches.iter().map(|x| x.t_s / 86_400.0).collect::<Vec<_>>())?;
    p.set_item("distance_km", tr.approaches.iter().map(|x| x.distance_km).collect::<Vec<_>>())?;
    p.set_item("alt_km", tr.approaches.iter().map(|x| x.alt_km).collect::<Vec<_>>())?;
    p.set_item("ecc", tr.approaches.iter().map(|x| x.ecc).collect::<Vec<_>>())?;
    p.set_item("vinf_kms", tr.approaches.iter().map(|x| x.vinf_kms).collect::<Vec<_>>())?;
    p.set_item("impact", tr.approaches.iter().map(|x| x.impact).collect::<Vec<_>>())?;
    p.set_item("inside_soi", tr.approaches.iter().map(|x| x.inside_soi).collect::<Vec<_>>())?;
    p.set_item("state", tr.approaches.iter().map(|x| x.y.to_vec()).collect::<Vec<_>>())?;
    d.set_item("approaches", p)?;

    let sh = PyDict::new(py);
    let cr = &tr.flight.shadows;
    sh.set_item("tdb_s", cr.iter().map(|x| t0 + x.t_s).collect::<Vec<_>>())?;
    sh.set_item("date", cr.iter().map(|x| utc(t0 + x.t_s)).collect::<Vec<_>>())?;
    sh.set_item("segment", cr.iter().map(|x| x.segment).collect::<Vec<_>>())?;
    sh.set_item("entering", cr.iter().map(|x| x.entering).collect::<Vec<_>>())?;
    sh.set_item("body", cr.iter().map(|x| body_name(x.body)).collect::<Vec<_>>())?;
    d.set_item("shadows", sh)?;
    Ok(d)
}

/// A thrust flight's samples (`tdb_s`, states (n, 6), the segment flown from each) cut into
/// OEM segments, one per thrust segment (`moonhop_ephem::oem::thrust_arc_segments`): a list of
/// (tdb_s, states) and one list of comment lines per segment.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn thrust_arc_segments(py: Python<'_>, tdb_s: Vec<f64>, states: Vec<[f64; 6]>, segment: Vec<usize>) -> PyResult<(Vec<(Vec<f64>, Vec<[f64; 6]>)>, Vec<Vec<String>>)> {
    if tdb_s.len() != states.len() || segment.len() != states.len() {
        return Err(crate::errors::invalid_input(py, format!("invalid samples: {} epochs, {} states, {} segment indices", tdb_s.len(), states.len(), segment.len())));
    }
    let samples: Vec<(f64, [f64; 6], usize)> = tdb_s.into_iter().zip(states).zip(segment).map(|((t, y), k)| (t, y, k)).collect();
    let segs = moonhop_ephem::oem::thrust_arc_segments(&samples);
    let labels = segs.iter().map(|s| s.comments.clone()).collect();
    Ok((segs.into_iter().map(|s| s.states.into_iter().unzip()).collect(), labels))
}

/// Designs a low-thrust capture (`moonhop_ephem::shoot::lowthrust::solve_with`): from the
/// release at `tdb_s` with geocentric ICRF `state`, the spacecraft `c`, the guess `rows` (an
/// arc table: duration_days, alpha_deg, beta_deg, throttle) cut into segments of at most
/// `segment_days` (`plans_of`, each duration free within `duration_bounds` times its guess,
/// default `DESIGN_DURATION_BOUNDS`; the solve's settings default to `Settings::design()`), the
/// Sun moved by `sun_shift_deg`, to a periapsis `periapsis_alt_km` above the Moon with an
/// osculating eccentricity of at most `max_eccentricity` (and an inclination to the lunar
/// equator within `incl_band_deg`), minimising `objective` (`propellant` or `time_of_flight`).
/// `nodes`: a warm start (one state of 7 per segment). A spinner on stderr when `progress` and
/// stderr is a terminal. Returns a dict: `status`, `iterations`, `propellant_kg`, `tof_s`,
/// `final_mass_kg`, `max_defect_km`, `end` (the end's elements), `rows` (the design as an arc
/// table), `sigma`, `node_tdb_s`, `nodes` (n+1, 7) and `history` (columns).
#[pyfunction]
#[pyo3(signature = (eph, c, tdb_s, state, rows, sun_shift_deg=0.0, periapsis_alt_km=200.0, max_eccentricity=0.95, incl_band_deg=None,
    segment_days=2.0, duration_bounds=None, objective="propellant", max_iterations=None, max_trust=None, feas_tol_km=None,
    max_arc_days=None, min_coast_days=None, nodes=None, progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn design_capture<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    c: Craft,
    tdb_s: f64,
    state: [f64; 6],
    rows: Vec<[f64; 4]>,
    sun_shift_deg: f64,
    periapsis_alt_km: f64,
    max_eccentricity: f64,
    incl_band_deg: Option<(f64, f64)>,
    segment_days: f64,
    duration_bounds: Option<(f64, f64)>,
    objective: &str,
    max_iterations: Option<usize>,
    max_trust: Option<f64>,
    feas_tol_km: Option<f64>,
    max_arc_days: Option<f64>,
    min_coast_days: Option<f64>,
    nodes: Option<Vec<[f64; 7]>>,
    progress: bool,
) -> PyResult<Bound<'py, PyDict>> {
    use moonhop_ephem::shoot::lowthrust::{self as lt, Capture, Objective, Problem, Target};
    use std::io::IsTerminal;
    const DAY: f64 = 86_400.0;
    let k = eph.get().kernel();
    let sc = craft(c);
    let objective = match objective {
        "propellant" => Objective::Propellant,
        "time_of_flight" => Objective::TimeOfFlight,
        other => return Err(crate::errors::invalid_input(py, format!("invalid objective {other:?}: expected propellant or time_of_flight"))),
    };
    let (s, release) = py
        .detach(|| {
            guarded(|| {
                let release = moonhop_ephem::release::Release::from_state(tdb_s, [state[0], state[1], state[2]], [state[3], state[4], state[5]])?;
                let segments = segments_of(&rows)?;
                let plans = lt::plans_of(&segments, segment_days * DAY, duration_bounds.unwrap_or(lt::DESIGN_DURATION_BOUNDS))?;
                let problem = Problem {
                    spacecraft: sc,
                    release,
                    segments: plans,
                    target: Target::Capture(Capture { periapsis_alt_km, max_eccentricity, incl_band_deg }),
                    objective,
                    sun_shift_deg,
                    nodes,
                };
                let d = lt::Settings::design();
                let set = lt::Settings {
                    max_iterations: max_iterations.unwrap_or(d.max_iterations),
                    max_trust: max_trust.unwrap_or(d.max_trust),
                    feas_tol_km: feas_tol_km.unwrap_or(d.feas_tol_km),
                    max_arc_s: max_arc_days.map(|d| d * DAY),
                    min_coast_s: min_coast_days.map(|d| d * DAY),
                    ..d
                };
                let target = if progress && std::io::stderr().is_terminal() { indicatif::ProgressDrawTarget::stderr() } else { indicatif::ProgressDrawTarget::hidden() };
                let pb = indicatif::ProgressBar::with_draw_target(Some(set.max_iterations as u64), target);
                let s = lt::solve_with(k, &problem, &set, |it| {
                    pb.inc(1);
                    pb.set_message(format!("largest row {:.3e} km, propellant {:.4} kg", it.max_defect_km, it.propellant_kg));
                })?;
                pb.finish_and_clear();
                Ok((s, release))
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    let d = PyDict::new(py);
    d.set_item("status", s.status.name())?;
    d.set_item("iterations", s.iterations)?;
    d.set_item("propellant_kg", s.propellant_kg)?;
    d.set_item("final_mass_kg", s.final_mass_kg)?;
    d.set_item("tof_s", s.tof_s)?;
    d.set_item("max_defect_km", s.max_defect_km)?;
    d.set_item("release_tdb_s", release.tdb_s)?;
    let e = PyDict::new(py);
    e.set_item("alt_km", s.end.alt_km)?;
    e.set_item("radial_speed_kms", s.end.radial_speed_kms)?;
    e.set_item("eccentricity", s.end.eccentricity)?;
    e.set_item("incl_lunar_equator_deg", s.end.incl_lunar_equator_deg)?;
    d.set_item("end", e)?;
    let arcs = s.segments.iter().map(Arc::from_segment).collect::<Result<Vec<Arc>, _>>().map_err(|e| crate::errors::invalid_input(py, e.to_string()))?;
    d.set_item("rows", arcs.iter().map(|a| vec![a.duration_days, a.alpha_deg, a.beta_deg, a.throttle]).collect::<Vec<_>>())?;
    d.set_item("sigma", s.sigma.clone())?;
    d.set_item("node_tdb_s", s.nodes.iter().map(|n| n.0).collect::<Vec<_>>())?;
    d.set_item("nodes", matrix(py, s.nodes.iter().map(|n| n.1))?)?;
    let h = PyDict::new(py);
    h.set_item("merit", s.history.iter().map(|i| i.merit).collect::<Vec<_>>())?;
    h.set_item("max_defect_km", s.history.iter().map(|i| i.max_defect_km).collect::<Vec<_>>())?;
    h.set_item("propellant_kg", s.history.iter().map(|i| i.propellant_kg).collect::<Vec<_>>())?;
    h.set_item("trust_radius", s.history.iter().map(|i| i.trust_radius).collect::<Vec<_>>())?;
    h.set_item("accepted", s.history.iter().map(|i| i.accepted).collect::<Vec<_>>())?;
    h.set_item("worst_row", s.history.iter().map(|i| i.worst_row).collect::<Vec<_>>())?;
    d.set_item("history", h)?;
    Ok(d)
}
