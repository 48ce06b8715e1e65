//! The on-disk schema of a database (see `SCHEMA.md`): one row per solution, the conversion
//! `Transfer <-> DataFrame`, and the deterministic row order.
//!
//! Only this module knows column names and types; the rest of the crate works on
//! [`Transfer`] values.

use crate::error::{Result, table_err};
use moonhop_core::Subscript;
use moonhop_families::{Status, Transfer};
use polars::prelude::*;
use std::cmp::Ordering;

/// Version of the on-disk contract. Bump it on any change to columns, types or metadata keys
/// that an older reader would misread.
pub const SCHEMA_VERSION: u32 = 2;

/// The storage type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    /// UTF-8 string.
    Str,
    /// Unsigned 64-bit integer.
    U64,
    /// Unsigned 32-bit integer.
    U32,
    /// 64-bit float.
    F64,
    /// Boolean.
    Bool,
    /// List of 64-bit floats.
    ListF64,
}

impl ColumnType {
    /// The name of the type in `SCHEMA.md` and `_moonhop.schema()`: `str`, `u64`, `u32`, `f64`,
    /// `bool`, `list[f64]`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Str => "str",
            Self::U64 => "u64",
            Self::U32 => "u32",
            Self::F64 => "f64",
            Self::Bool => "bool",
            Self::ListF64 => "list[f64]",
        }
    }

    /// The Parquet (polars) type.
    pub fn dtype(self) -> DataType {
        match self {
            Self::Str => DataType::String,
            Self::U64 => DataType::UInt64,
            Self::U32 => DataType::UInt32,
            Self::F64 => DataType::Float64,
            Self::Bool => DataType::Boolean,
            Self::ListF64 => DataType::List(Box::new(DataType::Float64)),
        }
    }
}

/// One column of the schema: its name (units in it), type, unit, whether it may hold nulls, and
/// what it means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Col {
    /// Column name.
    pub name: &'static str,
    /// Storage type.
    pub ty: ColumnType,
    /// Unit (`km`, `km/s`, `d`, `deg`, `km^2/s^2`), empty for names, counts and flags.
    pub unit: &'static str,
    /// May hold nulls (every other column is non-null).
    pub nullable: bool,
    /// What it holds.
    pub description: &'static str,
}

/// The columns, in file order: the one list that the writer, the reader, `SCHEMA.md` (a test
/// compares its table with [`markdown_table`]), the `--json` envelopes and the Python side
/// (`_moonhop.schema()`) follow.
pub const COLUMNS: [Col; 22] = [
    Col { name: "name", ty: ColumnType::Str, unit: "", nullable: false, description: "family name, one letter per revolution then departure and arrival subscripts (SPEC §3), e.g. `BDoo`" },
    Col { name: "branch_id", ty: ColumnType::U64, unit: "", nullable: false, description: "id of the continuation branch that produced the row: `item * 1_000_000 + k` (work item, then branch in seed order)" },
    Col { name: "branch_seq", ty: ColumnType::U32, unit: "", nullable: false, description: "position of the row along its branch, from the backward end (0, 1, 2, …): consecutive members of a branch are neighbours on the continuation curve, so interpolating between them follows the family through folds in theta0 (where sorting by `theta0_deg` would not) and across 360°" },
    Col { name: "revs", ty: ColumnType::U32, unit: "", nullable: false, description: "revolutions: letters in the name minus one" },
    Col { name: "rev_days", ty: ColumnType::ListF64, unit: "d", nullable: false, description: "duration of each revolution, days (sums to `tof_days`)" },
    Col { name: "vinf_kms", ty: ColumnType::F64, unit: "km/s", nullable: false, description: "departure v-infinity, km/s (one of the config's levels, exactly)" },
    Col { name: "theta0_deg", ty: ColumnType::F64, unit: "deg", nullable: false, description: "solar phase angle at departure, deg, in [0, 360)" },
    Col { name: "departure", ty: ColumnType::Str, unit: "", nullable: false, description: "`i` (inward, lon = -90°) or `o` (outward, lon = +90°)" },
    Col { name: "lat0_deg", ty: ColumnType::F64, unit: "deg", nullable: false, description: "departure latitude on the v-infinity globe, deg" },
    Col { name: "tof_days", ty: ColumnType::F64, unit: "d", nullable: false, description: "time of flight, days" },
    Col { name: "vinf_f_kms", ty: ColumnType::F64, unit: "km/s", nullable: false, description: "arrival v-infinity, km/s" },
    Col { name: "arrival", ty: ColumnType::Str, unit: "", nullable: false, description: "arrival subscript, `i` or `o`" },
    Col { name: "lat_f_deg", ty: ColumnType::F64, unit: "deg", nullable: false, description: "arrival latitude, deg" },
    Col { name: "theta_f_deg", ty: ColumnType::F64, unit: "deg", nullable: false, description: "solar phase angle at arrival, deg, in [0, 360)" },
    Col { name: "miss_km", ty: ColumnType::F64, unit: "km", nullable: false, description: "miss distance at arrival after correction, km, measured on the propagation that describes the row (a build's corrector iterates to a tenth of the config's `miss_tol_km`, so that a re-propagation at a tighter tolerance still meets `miss_tol_km`)" },
    Col { name: "perigee_km", ty: ColumnType::F64, unit: "km", nullable: false, description: "lowest perigee (or end-point radius), km" },
    Col { name: "apogee_km", ty: ColumnType::F64, unit: "km", nullable: false, description: "highest apogee, km" },
    Col { name: "apogee_angle_deg", ty: ColumnType::F64, unit: "deg", nullable: true, description: "angle of the highest apogee in `se-rot` from the Earth→Sun direction, counter-clockwise, deg; null when no apogee lies above the lunar orbit" },
    Col { name: "jacobi", ty: ColumnType::F64, unit: "km^2/s^2", nullable: false, description: "Jacobi constant (SPEC §1), km²/s²" },
    Col { name: "mirrored", ty: ColumnType::Bool, unit: "", nullable: false, description: "true for a 180° image never re-corrected in the full model (the build re-corrects every mirrored seed, so its databases hold none)" },
    Col { name: "status", ty: ColumnType::Str, unit: "", nullable: false, description: "corrector outcome: `converged`, `earth_impact` (converged, but the perigee is below `R_EARTH + impact_alt_km`), `max_iterations`, `singular`, `integration_failed`, `out_of_range`" },
    Col { name: "iterations", ty: ColumnType::U32, unit: "", nullable: false, description: "Newton iterations of the last correction" },
];

/// The columns, in file order, with their Parquet types.
pub fn columns() -> Vec<(&'static str, DataType)> {
    COLUMNS.iter().map(|c| (c.name, c.ty.dtype())).collect()
}

/// The value of one column of a row (see [`cell`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Cell<'a> {
    /// A string column.
    Str(std::borrow::Cow<'a, str>),
    /// A `u64` column.
    U64(u64),
    /// A `u32` column.
    U32(u32),
    /// A float column; NaN is null in a nullable column.
    F64(f64),
    /// A boolean column.
    Bool(bool),
    /// A list column.
    ListF64(&'a [f64]),
}

/// The value of column `name` of `t` (`None` for a name that is not a column): the one
/// mapping of [`Transfer`] fields onto columns.
pub fn cell<'a>(t: &'a Transfer, name: &str) -> Option<Cell<'a>> {
    use std::borrow::Cow::{Borrowed, Owned};
    Some(match name {
        "name" => Cell::Str(Borrowed(&t.name)),
        "branch_id" => Cell::U64(t.branch_id),
        "branch_seq" => Cell::U32(t.branch_seq),
        "revs" => Cell::U32(t.revs),
        "rev_days" => Cell::ListF64(&t.rev_days),
        "vinf_kms" => Cell::F64(t.vinf_kms),
        "theta0_deg" => Cell::F64(t.theta0_deg),
        "departure" => Cell::Str(Owned(sub_str(t.departure))),
        "lat0_deg" => Cell::F64(t.lat0_deg),
        "tof_days" => Cell::F64(t.tof_days),
        "vinf_f_kms" => Cell::F64(t.vinf_f_kms),
        "arrival" => Cell::Str(Owned(sub_str(t.arrival))),
        "lat_f_deg" => Cell::F64(t.lat_f_deg),
        "theta_f_deg" => Cell::F64(t.theta_f_deg),
        "miss_km" => Cell::F64(t.miss_km),
        "perigee_km" => Cell::F64(t.perigee_km),
        "apogee_km" => Cell::F64(t.apogee_km),
        "apogee_angle_deg" => Cell::F64(t.apogee_angle_deg),
        "jacobi" => Cell::F64(t.jacobi),
        "mirrored" => Cell::Bool(t.mirrored),
        "status" => Cell::Str(Borrowed(t.status.as_str())),
        "iterations" => Cell::U32(t.iterations),
        _ => return None,
    })
}

/// The values of column `c` of `rows`, by [`cell`] (every name of [`COLUMNS`] has one).
pub fn cells<'a>(rows: &'a [Transfer], c: &Col) -> Vec<Cell<'a>> {
    rows.iter().filter_map(|t| cell(t, c.name)).collect()
}

/// The column table of `SCHEMA.md` (Markdown), made from [`COLUMNS`].
pub fn markdown_table() -> String {
    let mut s = String::from("| column | type | unit | meaning |\n| --- | --- | --- | --- |\n");
    for c in &COLUMNS {
        let ty = if c.nullable { format!("{}, nullable", c.ty.as_str()) } else { c.ty.as_str().to_string() };
        s.push_str(&format!("| `{}` | {} | {} | {} |\n", c.name, ty, c.unit, c.description));
    }
    s
}

/// The model every database row lives in (SPEC §1), named in the `--json` envelopes.
pub const MODEL: &str = "planar Sun-Earth CR3BP, Earth-centred, massless Moon on a circular orbit (SPEC §1)";

/// The rows as a JSON envelope in the manner of JPL's three-body API: `signature` (source and
/// version), `schema_version`, `model`, `config_hash` (null without a database), `count`,
/// `fields` (name, type, unit, nullable, description, from [`COLUMNS`]) and `data` (one array a
/// row, in field order; NaN is null).
pub fn envelope(source: &str, config_hash: Option<&str>, rows: &[&Transfer]) -> serde_json::Value {
    use serde_json::{Value, json};
    let fields: Vec<Value> = COLUMNS
        .iter()
        .map(|c| json!({"name": c.name, "type": c.ty.as_str(), "unit": c.unit, "nullable": c.nullable, "description": c.description}))
        .collect();
    let data: Vec<Value> = rows
        .iter()
        .map(|t| {
            Value::Array(
                COLUMNS
                    .iter()
                    .filter_map(|c| cell(t, c.name))
                    .map(|v| match v {
                        Cell::Str(x) => Value::from(x.into_owned()),
                        Cell::U64(x) => Value::from(x),
                        Cell::U32(x) => Value::from(x),
                        Cell::F64(x) => Value::from(x),
                        Cell::Bool(x) => Value::from(x),
                        Cell::ListF64(x) => Value::from(x.to_vec()),
                    })
                    .collect(),
            )
        })
        .collect();
    json!({
        "signature": {"source": source, "version": env!("CARGO_PKG_VERSION")},
        "schema_version": SCHEMA_VERSION,
        "model": MODEL,
        "config_hash": config_hash,
        "count": rows.len(),
        "fields": fields,
        "data": data,
    })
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

/// Builds the table of `rows` (in the given order), the columns of [`COLUMNS`] by [`cell`]. A
/// NaN in a nullable column (`apogee_angle_deg`: no apogee above the lunar orbit) is stored as
/// null.
pub fn to_dataframe(rows: &[Transfer]) -> Result<DataFrame> {
    let n = rows.len();
    let mut cols = Vec::with_capacity(COLUMNS.len());
    for c in &COLUMNS {
        let v = cells(rows, c);
        let name: PlSmallStr = c.name.into();
        let column = match c.ty {
            ColumnType::Str => Column::new(name, v.iter().filter_map(|x| if let Cell::Str(s) = x { Some(s.as_ref()) } else { None }).collect::<Vec<&str>>()),
            ColumnType::U64 => Column::new(name, v.iter().filter_map(|x| if let Cell::U64(u) = x { Some(*u) } else { None }).collect::<Vec<u64>>()),
            ColumnType::U32 => Column::new(name, v.iter().filter_map(|x| if let Cell::U32(u) = x { Some(*u) } else { None }).collect::<Vec<u32>>()),
            ColumnType::Bool => Column::new(name, v.iter().filter_map(|x| if let Cell::Bool(b) = x { Some(*b) } else { None }).collect::<Vec<bool>>()),
            ColumnType::F64 => {
                let f: Vec<f64> = v.iter().filter_map(|x| if let Cell::F64(f) = x { Some(*f) } else { None }).collect();
                if c.nullable {
                    Column::new(name, f.iter().map(|x| (!x.is_nan()).then_some(*x)).collect::<Vec<Option<f64>>>())
                } else {
                    Column::new(name, f)
                }
            }
            ColumnType::ListF64 => {
                let lists: Vec<&[f64]> = v.iter().filter_map(|x| if let Cell::ListF64(l) = x { Some(*l) } else { None }).collect();
                let mut b = ListPrimitiveChunkedBuilder::<Float64Type>::new(name, n, lists.iter().map(|l| l.len()).sum(), DataType::Float64);
                for l in &lists {
                    b.append_slice(l);
                }
                b.finish().into_series().into_column()
            }
        };
        if column.len() != n {
            return Err(crate::error::DbError::Table(format!("column '{}' has no value for every row", c.name)));
        }
        cols.push(column);
    }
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
