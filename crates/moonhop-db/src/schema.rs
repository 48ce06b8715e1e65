//! The on-disk schema of a database (see `SCHEMA.md`): one row per solution, the conversion
//! `Transfer <-> DataFrame`, and the deterministic row order.
//!
//! Only this module knows column names and types; the rest of the crate works on
//! [`Transfer`] values.

use crate::error::{Result, table_err};
use moonhop_core::Subscript;
use moonhop_families::{Status, Transfer};
use polars::prelude::*;
use serde::Serialize;
use std::cmp::Ordering;

/// Version of the on-disk contract. Bump it on any change to columns, types or metadata keys
/// that an older reader would misread.
pub const SCHEMA_VERSION: u32 = 2;

/// The columns, in file order, with their types.
pub fn columns() -> Vec<(&'static str, DataType)> {
    use DataType::*;
    vec![
        ("name", String),
        ("branch_id", UInt64),
        ("branch_seq", UInt32),
        ("revs", UInt32),
        ("rev_days", List(Box::new(Float64))),
        ("vinf_kms", Float64),
        ("theta0_deg", Float64),
        ("departure", String),
        ("lat0_deg", Float64),
        ("tof_days", Float64),
        ("vinf_f_kms", Float64),
        ("arrival", String),
        ("lat_f_deg", Float64),
        ("theta_f_deg", Float64),
        ("miss_km", Float64),
        ("perigee_km", Float64),
        ("apogee_km", Float64),
        ("apogee_angle_deg", Float64),
        ("jacobi", Float64),
        ("mirrored", Boolean),
        ("status", String),
        ("iterations", UInt32),
    ]
}

/// Every corrector status; `status` holds [`Status::as_str`] of one of them.
pub const STATUSES: [Status; 6] =
    [Status::Converged, Status::MaxIterations, Status::Singular, Status::IntegrationFailed, Status::EarthImpact, Status::OutOfRange];

/// Position of a status in [`STATUSES`]: the exhaustive match makes a new engine status a
/// compile error here until the schema gives it a place.
pub const fn status_index(s: Status) -> usize {
    match s {
        Status::Converged => 0,
        Status::MaxIterations => 1,
        Status::Singular => 2,
        Status::IntegrationFailed => 3,
        Status::EarthImpact => 4,
        Status::OutOfRange => 5,
    }
}

/// Parses a stored status name.
pub fn parse_status(s: &str) -> Option<Status> {
    STATUSES.iter().copied().find(|st| st.as_str() == s)
}

/// The row order of every database: (vinf_kms, departure, name, branch_id, theta0_deg,
/// tof_days), then the remaining identifying fields so that the order is total.
pub fn row_order(a: &Transfer, b: &Transfer) -> Ordering {
    a.vinf_kms
        .total_cmp(&b.vinf_kms)
        .then(a.departure.cmp(&b.departure))
        .then_with(|| a.name.cmp(&b.name))
        .then(a.branch_id.cmp(&b.branch_id))
        .then(a.theta0_deg.total_cmp(&b.theta0_deg))
        .then(a.tof_days.total_cmp(&b.tof_days))
        .then(a.lat0_deg.total_cmp(&b.lat0_deg))
        .then(a.mirrored.cmp(&b.mirrored))
}

/// Sorts rows into the database order.
pub fn sort_rows(rows: &mut [Transfer]) {
    rows.sort_by(row_order);
}

fn sub_str(s: Subscript) -> String {
    s.as_char().to_string()
}

/// Builds the table of `rows` (in the given order). A NaN `apogee_angle_deg` (no apogee above
/// the lunar orbit) is stored as null.
pub fn to_dataframe(rows: &[Transfer]) -> Result<DataFrame> {
    let n = rows.len();
    let f = |name: &str, get: &dyn Fn(&Transfer) -> f64| Column::new(name.into(), rows.iter().map(get).collect::<Vec<f64>>());
    let mut rev = ListPrimitiveChunkedBuilder::<Float64Type>::new(
        "rev_days".into(),
        n,
        rows.iter().map(|t| t.rev_days.len()).sum(),
        DataType::Float64,
    );
    for t in rows {
        rev.append_slice(&t.rev_days);
    }
    let cols = vec![
        Column::new("name".into(), rows.iter().map(|t| t.name.as_str()).collect::<Vec<&str>>()),
        Column::new("branch_id".into(), rows.iter().map(|t| t.branch_id).collect::<Vec<u64>>()),
        Column::new("branch_seq".into(), rows.iter().map(|t| t.branch_seq).collect::<Vec<u32>>()),
        Column::new("revs".into(), rows.iter().map(|t| t.revs).collect::<Vec<u32>>()),
        rev.finish().into_series().into_column(),
        f("vinf_kms", &|t| t.vinf_kms),
        f("theta0_deg", &|t| t.theta0_deg),
        Column::new("departure".into(), rows.iter().map(|t| sub_str(t.departure)).collect::<Vec<String>>()),
        f("lat0_deg", &|t| t.lat0_deg),
        f("tof_days", &|t| t.tof_days),
        f("vinf_f_kms", &|t| t.vinf_f_kms),
        Column::new("arrival".into(), rows.iter().map(|t| sub_str(t.arrival)).collect::<Vec<String>>()),
        f("lat_f_deg", &|t| t.lat_f_deg),
        f("theta_f_deg", &|t| t.theta_f_deg),
        f("miss_km", &|t| t.miss_km),
        f("perigee_km", &|t| t.perigee_km),
        f("apogee_km", &|t| t.apogee_km),
        Column::new(
            "apogee_angle_deg".into(),
            rows.iter().map(|t| (!t.apogee_angle_deg.is_nan()).then_some(t.apogee_angle_deg)).collect::<Vec<Option<f64>>>(),
        ),
        f("jacobi", &|t| t.jacobi),
        Column::new("mirrored".into(), rows.iter().map(|t| t.mirrored).collect::<Vec<bool>>()),
        Column::new("status".into(), rows.iter().map(|t| t.status.as_str()).collect::<Vec<&str>>()),
        Column::new("iterations".into(), rows.iter().map(|t| t.iterations).collect::<Vec<u32>>()),
    ];
    DataFrame::new(n, cols).map_err(table_err)
}

/// Checks that `df` has every column with its type; the error names the first problem.
pub fn check_columns(df: &DataFrame) -> std::result::Result<(), String> {
    for (name, dtype) in columns() {
        match df.column(name) {
            Err(_) => return Err(format!("missing column '{name}'")),
            Ok(c) if c.dtype() != &dtype => return Err(format!("column '{name}' has type {}, expected {dtype}", c.dtype())),
            Ok(_) => {}
        }
    }
    Ok(())
}

/// Reads rows back from a table with the schema's columns (checked with [`check_columns`]
/// first). Errors name the column and row of a value that cannot be a row.
pub fn from_dataframe(df: &DataFrame) -> std::result::Result<Vec<Transfer>, String> {
    check_columns(df)?;
    let n = df.height();
    let col = |name: &str| df.column(name).map_err(|e| e.to_string());
    let f64s = |name: &str| -> std::result::Result<Vec<Option<f64>>, String> {
        Ok(col(name)?.f64().map_err(|e| e.to_string())?.iter().collect())
    };
    let req = |name: &'static str, v: Vec<Option<f64>>| -> std::result::Result<Vec<f64>, String> {
        v.into_iter().enumerate().map(|(i, x)| x.ok_or_else(|| format!("null in column '{name}' at row {i}"))).collect()
    };
    let strs = |name: &'static str| -> std::result::Result<Vec<String>, String> {
        col(name)?
            .str()
            .map_err(|e| e.to_string())?
            .iter()
            .enumerate()
            .map(|(i, x)| x.map(str::to_string).ok_or_else(|| format!("null in column '{name}' at row {i}")))
            .collect()
    };
    let u32s = |name: &'static str| -> std::result::Result<Vec<u32>, String> {
        col(name)?
            .u32()
            .map_err(|e| e.to_string())?
            .iter()
            .enumerate()
            .map(|(i, x)| x.ok_or_else(|| format!("null in column '{name}' at row {i}")))
            .collect()
    };
    let name = strs("name")?;
    let branch_id: Vec<u64> = col("branch_id")?
        .u64()
        .map_err(|e| e.to_string())?
        .iter()
        .enumerate()
        .map(|(i, x)| x.ok_or_else(|| format!("null in column 'branch_id' at row {i}")))
        .collect::<std::result::Result<_, _>>()?;
    let branch_seq = u32s("branch_seq")?;
    let revs = u32s("revs")?;
    let mut rev_days = Vec::with_capacity(n);
    for (i, s) in col("rev_days")?.list().map_err(|e| e.to_string())?.series_iter().enumerate() {
        let s = s.ok_or_else(|| format!("null in column 'rev_days' at row {i}"))?;
        let v: Option<Vec<f64>> = s.f64().map_err(|e| e.to_string())?.iter().collect();
        rev_days.push(v.ok_or_else(|| format!("null inside 'rev_days' at row {i}"))?);
    }
    let vinf = req("vinf_kms", f64s("vinf_kms")?)?;
    let theta0 = req("theta0_deg", f64s("theta0_deg")?)?;
    let departure = strs("departure")?;
    let lat0 = req("lat0_deg", f64s("lat0_deg")?)?;
    let tof = req("tof_days", f64s("tof_days")?)?;
    let vinf_f = req("vinf_f_kms", f64s("vinf_f_kms")?)?;
    let arrival = strs("arrival")?;
    let lat_f = req("lat_f_deg", f64s("lat_f_deg")?)?;
    let theta_f = req("theta_f_deg", f64s("theta_f_deg")?)?;
    let miss = req("miss_km", f64s("miss_km")?)?;
    let perigee = req("perigee_km", f64s("perigee_km")?)?;
    let apogee = req("apogee_km", f64s("apogee_km")?)?;
    let apogee_angle: Vec<f64> = f64s("apogee_angle_deg")?.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect();
    let jacobi = req("jacobi", f64s("jacobi")?)?;
    let mirrored: Vec<bool> = col("mirrored")?
        .bool()
        .map_err(|e| e.to_string())?
        .iter()
        .enumerate()
        .map(|(i, x)| x.ok_or_else(|| format!("null in column 'mirrored' at row {i}")))
        .collect::<std::result::Result<_, _>>()?;
    let status = strs("status")?;
    let iterations = u32s("iterations")?;
    let sub = |name: &str, i: usize, s: &str| Subscript::parse(s).map_err(|_| format!("bad {name} '{s}' at row {i}"));
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(Transfer {
            name: name[i].clone(),
            branch_id: branch_id[i],
            branch_seq: branch_seq[i],
            revs: revs[i],
            rev_days: std::mem::take(&mut rev_days[i]),
            vinf_kms: vinf[i],
            theta0_deg: theta0[i],
            departure: sub("departure", i, &departure[i])?,
            lat0_deg: lat0[i],
            tof_days: tof[i],
            vinf_f_kms: vinf_f[i],
            arrival: sub("arrival", i, &arrival[i])?,
            lat_f_deg: lat_f[i],
            theta_f_deg: theta_f[i],
            miss_km: miss[i],
            perigee_km: perigee[i],
            apogee_km: apogee[i],
            apogee_angle_deg: apogee_angle[i],
            jacobi: jacobi[i],
            mirrored: mirrored[i],
            status: parse_status(&status[i]).ok_or_else(|| format!("unknown status '{}' at row {i}", status[i]))?,
            iterations: iterations[i],
        });
    }
    Ok(out)
}

/// One row as a JSON record (column names as keys; NaN becomes null).
#[derive(Debug, Clone, Serialize)]
pub struct Record<'a> {
    pub name: &'a str,
    pub branch_id: u64,
    pub branch_seq: u32,
    pub revs: u32,
    pub rev_days: &'a [f64],
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub departure: String,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
    pub arrival: String,
    pub lat_f_deg: f64,
    pub theta_f_deg: f64,
    pub miss_km: f64,
    pub perigee_km: f64,
    pub apogee_km: f64,
    pub apogee_angle_deg: Option<f64>,
    pub jacobi: f64,
    pub mirrored: bool,
    pub status: &'static str,
    pub iterations: u32,
}

impl<'a> From<&'a Transfer> for Record<'a> {
    fn from(t: &'a Transfer) -> Self {
        Self {
            name: &t.name,
            branch_id: t.branch_id,
            branch_seq: t.branch_seq,
            revs: t.revs,
            rev_days: &t.rev_days,
            vinf_kms: t.vinf_kms,
            theta0_deg: t.theta0_deg,
            departure: sub_str(t.departure),
            lat0_deg: t.lat0_deg,
            tof_days: t.tof_days,
            vinf_f_kms: t.vinf_f_kms,
            arrival: sub_str(t.arrival),
            lat_f_deg: t.lat_f_deg,
            theta_f_deg: t.theta_f_deg,
            miss_km: t.miss_km,
            perigee_km: t.perigee_km,
            apogee_km: t.apogee_km,
            apogee_angle_deg: (!t.apogee_angle_deg.is_nan()).then_some(t.apogee_angle_deg),
            jacobi: t.jacobi,
            mirrored: t.mirrored,
            status: t.status.as_str(),
            iterations: t.iterations,
        }
    }
}

/// Bit-for-bit equality of two row lists (NaN equal to itself), for determinism checks.
pub fn rows_identical(a: &[Transfer], b: &[Transfer]) -> bool {
    fn same(x: &Transfer, y: &Transfer) -> bool {
        let fx = [
            x.vinf_kms, x.theta0_deg, x.lat0_deg, x.tof_days, x.vinf_f_kms, x.lat_f_deg, x.theta_f_deg, x.miss_km, x.perigee_km,
            x.apogee_km, x.apogee_angle_deg, x.jacobi,
        ];
        let fy = [
            y.vinf_kms, y.theta0_deg, y.lat0_deg, y.tof_days, y.vinf_f_kms, y.lat_f_deg, y.theta_f_deg, y.miss_km, y.perigee_km,
            y.apogee_km, y.apogee_angle_deg, y.jacobi,
        ];
        x.name == y.name
            && x.branch_id == y.branch_id
            && x.branch_seq == y.branch_seq
            && x.revs == y.revs
            && x.rev_days.len() == y.rev_days.len()
            && x.rev_days.iter().zip(&y.rev_days).all(|(p, q)| p.to_bits() == q.to_bits())
            && fx.iter().zip(&fy).all(|(p, q)| p.to_bits() == q.to_bits())
            && x.departure == y.departure
            && x.arrival == y.arrival
            && x.mirrored == y.mirrored
            && x.status == y.status
            && x.iterations == y.iterations
    }
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same(x, y))
}
