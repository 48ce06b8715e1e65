//! Ephemeris files of flown trajectories: dense samples (`moonhop_ephem::sampling`) and CCSDS
//! OEM messages (`moonhop_ephem::oem`). Conversions, GIL release and error mapping only.

use crate::ephem::Ephemeris;
use crate::errors::{Failure, guarded};
use moonhop_core::Tolerances;
use moonhop_ephem::oem::{Interpolation, OemHeader, OemSegment, write_oem_file};
use moonhop_ephem::sampling::{Sampling, sample_leg, sample_nodes};
use moonhop_ephem::shoot::{Node, NodeKind};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use std::path::PathBuf;

type Arc<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

fn sampling(step_fraction: Option<f64>, max_step_s: Option<f64>) -> Sampling {
    let d = Sampling::default();
    Sampling { step_fraction: step_fraction.unwrap_or(d.step_fraction), max_step_s: max_step_s.unwrap_or(d.max_step_s) }
}

fn arc<'py>(py: Python<'py>, a: Vec<(f64, [f64; 6])>) -> PyResult<Arc<'py>> {
    let n = a.len();
    let t = PyArray1::from_vec(py, a.iter().map(|x| x.0).collect());
    let y = PyArray1::from_vec(py, a.into_iter().flat_map(|x| x.1).collect()).reshape([n, 6])?;
    Ok((t, y))
}

/// The default sampling of `moonhop_ephem::sampling::Sampling`: (step_fraction, max_step_s).
#[pyfunction]
pub fn sampling_defaults() -> (f64, f64) {
    let d = Sampling::default();
    (d.step_fraction, d.max_step_s)
}

/// A chain flown with the Moon's gravity, from its nodes (kinds, TDB s, states arriving and
/// leaving), sampled densely (`moonhop_ephem::sampling::sample_nodes`): one (tdb_s, states
/// (n, 6)) arc per leg.
#[pyfunction]
#[pyo3(signature = (eph, kinds, tdb_s, y_in, y_out, step_fraction=None, max_step_s=None))]
#[allow(clippy::too_many_arguments)]
pub fn gravity_samples<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    kinds: Vec<String>,
    tdb_s: Vec<f64>,
    y_in: Vec<[f64; 6]>,
    y_out: Vec<[f64; 6]>,
    step_fraction: Option<f64>,
    max_step_s: Option<f64>,
) -> PyResult<Vec<Arc<'py>>> {
    let k = eph.get().kernel();
    let arcs = py
        .detach(|| {
            guarded(|| {
                let n = kinds.len();
                if tdb_s.len() != n || y_in.len() != n || y_out.len() != n {
                    return Err(Failure::Input(format!("invalid nodes: {n} kinds, {} epochs, {} and {} states", tdb_s.len(), y_in.len(), y_out.len())));
                }
                let nodes = kinds
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        let kind = match s.as_str() {
                            "release" => NodeKind::Start,
                            "flyby" => NodeKind::Flyby,
                            "end" => NodeKind::End,
                            "free" => NodeKind::Free,
                            "deployment" => NodeKind::Deploy,
                            other => return Err(Failure::Input(format!("invalid node kind {other:?} (expected deployment, release, flyby, end or free)"))),
                        };
                        Ok(Node { kind, tdb_s: tdb_s[i], y_in: y_in[i], y_out: y_out[i] })
                    })
                    .collect::<Result<Vec<_>, Failure>>()?;
                Ok(sample_nodes(k, &nodes, &sampling(step_fraction, max_step_s), &Tolerances::default())?)
            })
        })
        .map_err(|f| f.into_pyerr(py))?;
    arcs.into_iter().map(|a| arc(py, a)).collect()
}

/// A leg flown in DE421 from `y0` (geocentric ICRF) at `tdb_s` for `tof_s`, with or without
/// the Moon's gravity, sampled densely (`moonhop_ephem::sampling::sample_leg`): (tdb_s, states).
#[pyfunction]
#[pyo3(signature = (eph, tdb_s, y0, tof_s, moon_gravity=false, step_fraction=None, max_step_s=None))]
#[allow(clippy::too_many_arguments)]
pub fn leg_samples<'py>(
    py: Python<'py>,
    eph: &Bound<'py, Ephemeris>,
    tdb_s: f64,
    y0: [f64; 6],
    tof_s: f64,
    moon_gravity: bool,
    step_fraction: Option<f64>,
    max_step_s: Option<f64>,
) -> PyResult<Arc<'py>> {
    let k = eph.get().kernel();
    let a = py
        .detach(|| guarded(|| Ok(sample_leg(k, tdb_s, y0, tof_s, moon_gravity, &sampling(step_fraction, max_step_s), &Tolerances::default())?)))
        .map_err(|f| f.into_pyerr(py))?;
    arc(py, a)
}

/// Writes a CCSDS OEM 2.0 KVN file (`moonhop_ephem::oem::write_oem_file`): `segments` a list
/// of (tdb_s, states (n, 6) km, km/s), `segment_comments` one list of comment lines per
/// segment (or none), epochs TDB; `interpolation` "LAGRANGE", "HERMITE" or None.
#[pyfunction]
#[pyo3(signature = (path, segments, object_name, object_id, center_name="EARTH".to_string(), ref_frame="ICRF".to_string(), originator="moonhop".to_string(), comments=Vec::new(), segment_comments=None, interpolation=Some("LAGRANGE".to_string()), interpolation_degree=7, creation_date=None))]
#[allow(clippy::too_many_arguments)]
pub fn write_oem(
    py: Python<'_>,
    path: PathBuf,
    segments: Vec<(Vec<f64>, Vec<[f64; 6]>)>,
    object_name: String,
    object_id: String,
    center_name: String,
    ref_frame: String,
    originator: String,
    comments: Vec<String>,
    segment_comments: Option<Vec<Vec<String>>>,
    interpolation: Option<String>,
    interpolation_degree: u32,
    creation_date: Option<String>,
) -> PyResult<()> {
    py.detach(|| {
        guarded(|| {
            let interpolation = match interpolation.as_deref().map(str::to_ascii_uppercase).as_deref() {
                None => None,
                Some("LAGRANGE") => Some(Interpolation::Lagrange(interpolation_degree)),
                Some("HERMITE") => Some(Interpolation::Hermite(interpolation_degree)),
                Some(other) => return Err(Failure::Input(format!("invalid interpolation {other:?} (expected LAGRANGE, HERMITE or None)"))),
            };
            if let Some(c) = &segment_comments
                && c.len() != segments.len()
            {
                return Err(Failure::Input(format!("invalid segment_comments: {} lists for {} segments", c.len(), segments.len())));
            }
            let mut header = OemHeader { originator, object_name, object_id, center_name, ref_frame, interpolation, comments, ..OemHeader::new("", "") };
            if let Some(d) = creation_date {
                header.creation_date = d;
            }
            let segs = segments
                .into_iter()
                .enumerate()
                .map(|(k, (t, y))| {
                    if t.len() != y.len() {
                        return Err(Failure::Input(format!("invalid segment {k}: {} epochs and {} states", t.len(), y.len())));
                    }
                    let comments = segment_comments.as_ref().map(|c| c[k].clone()).unwrap_or_default();
                    Ok(OemSegment { comments, states: t.into_iter().zip(y).collect(), useable: None })
                })
                .collect::<Result<Vec<_>, Failure>>()?;
            Ok(write_oem_file(&path, &header, &segs)?)
        })
    })
    .map_err(|f| f.into_pyerr(py))
}
