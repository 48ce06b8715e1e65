//! The on-disk schema of a database (see `SCHEMA.md`): one row per solution, the conversion
//! `Transfer <-> Parquet columns` with the encodings every file is written with, and the
//! deterministic row order.
//!
//! Only this module knows column names and types; the rest of the crate works on
//! [`Transfer`] values.

use crate::error::{Result, table_err};
use moonhop_core::Subscript;
use moonhop_families::{Status, Transfer};
use parquet::basic::{Compression, ConvertedType, Encoding, LogicalType, Type as Physical, ZstdLevel};
use parquet::column::reader::{ColumnReader, ColumnReaderImpl};
use parquet::data_type::{ByteArray, ByteArrayType, DataType as ParquetType, DoubleType, Int32Type, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::reader::FileReader;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnDescriptor, ColumnPath, SchemaDescriptor, Type};
use std::cmp::Ordering;
use std::sync::Arc;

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

    /// The declaration of a column of this type in Parquet's message-type syntax: strings as
    /// UTF-8 byte arrays, unsigned integers with their logical type, the list as the standard
    /// three-level `LIST`.
    fn declaration(self, name: &str, nullable: bool) -> String {
        let rep = if nullable { "optional" } else { "required" };
        match self {
            Self::Str => format!("{rep} binary {name} (STRING);"),
            Self::U64 => format!("{rep} int64 {name} (INTEGER(64,false));"),
            Self::U32 => format!("{rep} int32 {name} (INTEGER(32,false));"),
            Self::F64 => format!("{rep} double {name};"),
            Self::Bool => format!("{rep} boolean {name};"),
            Self::ListF64 => format!("{rep} group {name} (LIST) {{ repeated group list {{ required double element; }} }}"),
        }
    }

    /// The type a stored leaf column holds, if it is one of these: its physical and logical
    /// types, and whether it repeats. Files written by other Parquet writers (polars, arrow)
    /// with the same logical types read as well; nullability is checked value by value.
    fn of_leaf(leaf: &ColumnDescriptor, root: &Type) -> Option<Self> {
        let logical = leaf.logical_type_ref();
        let unsigned = |bits: i8| matches!(logical, Some(LogicalType::Integer(t)) if t.bit_width == bits && !t.is_signed);
        match (leaf.max_rep_level(), root.is_group(), leaf.physical_type()) {
            (1, true, Physical::DOUBLE) => Some(Self::ListF64),
            (0, false, Physical::BYTE_ARRAY) if matches!(logical, Some(LogicalType::String)) || leaf.converted_type() == ConvertedType::UTF8 => {
                Some(Self::Str)
            }
            (0, false, Physical::INT64) if unsigned(64) || leaf.converted_type() == ConvertedType::UINT_64 => Some(Self::U64),
            (0, false, Physical::INT32) if unsigned(32) || leaf.converted_type() == ConvertedType::UINT_32 => Some(Self::U32),
            (0, false, Physical::DOUBLE) => Some(Self::F64),
            (0, false, Physical::BOOLEAN) => Some(Self::Bool),
            _ => None,
        }
    }

    /// How its values are encoded: floats byte-stream-split (their bytes, split by
    /// significance, compress apart: the paper-scale database takes 30 MB instead of 36 with
    /// zstd alone), everything else the writer's default (`None`): a dictionary for the few
    /// distinct names, statuses, counts and ids, bit-packing for booleans.
    fn encoding(self) -> Option<Encoding> {
        match self {
            Self::F64 | Self::ListF64 => Some(Encoding::BYTE_STREAM_SPLIT),
            Self::Str | Self::U64 | Self::U32 | Self::Bool => None,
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

/// The columns, in file order, with their types.
pub fn columns() -> Vec<(&'static str, ColumnType)> {
    COLUMNS.iter().map(|c| (c.name, c.ty)).collect()
}

/// The Parquet schema of a database file, from [`COLUMNS`].
pub fn message_type() -> String {
    let fields: Vec<String> = COLUMNS.iter().map(|c| c.ty.declaration(c.name, c.nullable)).collect();
    format!("message moonhop {{ {} }}", fields.join(" "))
}

/// The zstd level of every file: 9 takes the paper-scale database from 32.1 MB (level 3) to
/// 29.9 MB, at a fraction of a second more per write.
const ZSTD_LEVEL: i32 = 9;

/// The writer options of every database file: zstd, each column's [`ColumnType::encoding`],
/// statistics per column chunk only (no reader of a database filters pages), and the file's
/// key/value metadata.
pub fn writer_properties(key_values: Vec<(String, String)>) -> Result<WriterProperties> {
    let level = ZstdLevel::try_new(ZSTD_LEVEL).map_err(table_err)?;
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_key_value_metadata(Some(key_values.into_iter().map(|(k, v)| KeyValue::new(k, v)).collect()));
    for c in &COLUMNS {
        if let Some(e) = c.ty.encoding() {
            let path = match c.ty {
                ColumnType::ListF64 => ColumnPath::new(vec![c.name.to_string(), "list".into(), "element".into()]),
                _ => ColumnPath::from(c.name),
            };
            b = b.set_column_dictionary_enabled(path.clone(), false).set_column_encoding(path, e);
        }
    }
    Ok(b.build())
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

/// Writes `rows` (in the given order) as one row group of `w`, the columns of [`COLUMNS`] by
/// [`cell`]. A NaN in a nullable column (`apogee_angle_deg`: no apogee above the lunar orbit)
/// is stored as null. No rows, no row group.
pub fn write_rows<W: std::io::Write + Send>(rows: &[Transfer], w: &mut SerializedFileWriter<W>) -> Result<()> {
    if rows.is_empty() {
        return Ok(());
    }
    let mut group = w.next_row_group().map_err(table_err)?;
    for c in &COLUMNS {
        let v = cells(rows, c);
        if v.len() != rows.len() {
            return Err(crate::error::DbError::Table(format!("column '{}' has no value for every row", c.name)));
        }
        let mut col = group.next_column().map_err(table_err)?.ok_or_else(|| table_err(format!("no column '{}' in the schema", c.name)))?;
        let written = match c.ty {
            ColumnType::Str => {
                let x: Vec<ByteArray> = v.iter().filter_map(|x| if let Cell::Str(s) = x { Some(ByteArray::from(s.as_bytes().to_vec())) } else { None }).collect();
                col.typed::<ByteArrayType>().write_batch(&x, None, None)
            }
            // Unsigned integers are stored in the signed physical types, bit for bit.
            ColumnType::U64 => {
                let x: Vec<i64> = v.iter().filter_map(|x| if let Cell::U64(u) = x { Some(*u as i64) } else { None }).collect();
                col.typed::<Int64Type>().write_batch(&x, None, None)
            }
            ColumnType::U32 => {
                let x: Vec<i32> = v.iter().filter_map(|x| if let Cell::U32(u) = x { Some(*u as i32) } else { None }).collect();
                col.typed::<Int32Type>().write_batch(&x, None, None)
            }
            ColumnType::Bool => {
                let x: Vec<bool> = v.iter().filter_map(|x| if let Cell::Bool(b) = x { Some(*b) } else { None }).collect();
                col.typed::<parquet::data_type::BoolType>().write_batch(&x, None, None)
            }
            ColumnType::F64 => {
                let f: Vec<f64> = v.iter().filter_map(|x| if let Cell::F64(f) = x { Some(*f) } else { None }).collect();
                if c.nullable {
                    let def: Vec<i16> = f.iter().map(|x| i16::from(!x.is_nan())).collect();
                    let present: Vec<f64> = f.into_iter().filter(|x| !x.is_nan()).collect();
                    col.typed::<DoubleType>().write_batch(&present, Some(&def), None)
                } else {
                    col.typed::<DoubleType>().write_batch(&f, None, None)
                }
            }
            ColumnType::ListF64 => {
                let (mut x, mut def, mut rep) = (Vec::new(), Vec::new(), Vec::new());
                for l in v.iter().filter_map(|x| if let Cell::ListF64(l) = x { Some(*l) } else { None }) {
                    if l.is_empty() {
                        def.push(0);
                        rep.push(0);
                    }
                    for (k, e) in l.iter().enumerate() {
                        x.push(*e);
                        def.push(1);
                        rep.push(i16::from(k > 0));
                    }
                }
                col.typed::<DoubleType>().write_batch(&x, Some(&def), Some(&rep))
            }
        };
        written.map_err(table_err)?;
        col.close().map_err(table_err)?;
    }
    group.close().map_err(table_err)?;
    Ok(())
}

/// Why a Parquet file's rows cannot be read: its columns are not a database's (`Foreign`) or
/// its bytes do not decode (`Corrupt`).
#[derive(Debug)]
pub enum ReadError {
    /// A column is missing, has another type, or holds a value no row can have.
    Foreign(String),
    /// The decoder failed.
    Corrupt(String),
}

fn corrupt(e: impl std::fmt::Display) -> ReadError {
    ReadError::Corrupt(e.to_string().replace('\n', " "))
}

/// The leaf column of each of [`COLUMNS`] in a file's schema, checked for its type; the error
/// names the first problem.
fn leaves(schema: &SchemaDescriptor) -> std::result::Result<Vec<usize>, String> {
    COLUMNS
        .iter()
        .map(|c| {
            let found: Vec<usize> = (0..schema.num_columns()).filter(|&i| schema.get_column_root(i).name() == c.name).collect();
            let &[i] = found.as_slice() else {
                return Err(if found.is_empty() { format!("missing column '{}'", c.name) } else { format!("column '{}' is nested, expected {}", c.name, c.ty.as_str()) });
            };
            match ColumnType::of_leaf(&schema.column(i), schema.get_column_root(i)) {
                Some(t) if t == c.ty => Ok(i),
                Some(t) => Err(format!("column '{}' has type {}, expected {}", c.name, t.as_str(), c.ty.as_str())),
                None => Err(format!("column '{}' has Parquet type {}, expected {}", c.name, schema.column(i).physical_type(), c.ty.as_str())),
            }
        })
        .collect()
}

/// Checks that a file's schema has every column with its type; the error names the first problem.
pub fn check_columns(schema: &SchemaDescriptor) -> std::result::Result<(), String> {
    leaves(schema).map(|_| ())
}

/// Every value, definition level and repetition level of one column chunk of `rows` rows.
fn read_leaf<T: ParquetType>(mut r: ColumnReaderImpl<T>, rows: usize) -> std::result::Result<(Vec<T::T>, Vec<i16>, Vec<i16>), ReadError> {
    let (mut values, mut def, mut rep) = (Vec::new(), Vec::new(), Vec::new());
    let mut got = 0;
    while got < rows {
        let (records, _, _) = r.read_records(rows - got, Some(&mut def), Some(&mut rep), &mut values).map_err(corrupt)?;
        if records == 0 {
            return Err(ReadError::Corrupt(format!("a column chunk ends after {got} of its {rows} rows")));
        }
        got += records;
    }
    Ok((values, def, rep))
}

/// The optional values of a flat column from its present values and definition levels.
fn flat<T>(values: Vec<T>, def: &[i16], max_def: i16, rows: usize) -> std::result::Result<Vec<Option<T>>, ReadError> {
    let out: Vec<Option<T>> = if max_def == 0 {
        values.into_iter().map(Some).collect()
    } else {
        let mut it = values.into_iter();
        def.iter().map(|&d| if d == max_def { it.next() } else { None }).collect()
    };
    if out.len() == rows { Ok(out) } else { Err(ReadError::Corrupt(format!("a column holds {} values for {rows} rows", out.len()))) }
}

/// The lists of a list column (a null list is `None`; a null element is an error).
fn lists(values: Vec<f64>, def: &[i16], rep: &[i16], leaf: &ColumnDescriptor, name: &str) -> std::result::Result<Vec<Option<Vec<f64>>>, ReadError> {
    let max_def = leaf.max_def_level();
    let repeated = max_def - i16::from(leaf.self_type().is_optional());
    let mut it = values.into_iter();
    let mut out: Vec<Option<Vec<f64>>> = Vec::new();
    for (&d, &r) in def.iter().zip(rep) {
        if r == 0 {
            out.push(if d >= repeated - 1 { Some(Vec::new()) } else { None });
        }
        let row = out.len().saturating_sub(1);
        match out.last_mut() {
            Some(Some(l)) if d == max_def => l.push(it.next().ok_or_else(|| corrupt("a list column has fewer values than levels"))?),
            Some(Some(_)) if d >= repeated => return Err(ReadError::Foreign(format!("null inside '{name}' at row {row}"))),
            Some(_) => {}
            None => return Err(corrupt("a list column starts inside a list")),
        }
    }
    Ok(out)
}

/// One column read from a file.
enum Data {
    Str(Vec<Option<String>>),
    U64(Vec<Option<u64>>),
    U32(Vec<Option<u32>>),
    F64(Vec<Option<f64>>),
    Bool(Vec<Option<bool>>),
    List(Vec<Option<Vec<f64>>>),
}

fn read_column(reader: ColumnReader, ty: ColumnType, leaf: &ColumnDescriptor, name: &str, rows: usize) -> std::result::Result<Data, ReadError> {
    let max_def = leaf.max_def_level();
    let mismatch = || ReadError::Corrupt(format!("column '{name}' does not decode as its declared type"));
    Ok(match (ty, reader) {
        (ColumnType::Str, ColumnReader::ByteArrayColumnReader(r)) => {
            let (v, d, _) = read_leaf(r, rows)?;
            let s = flat(v, &d, max_def, rows)?;
            let mut out = Vec::with_capacity(rows);
            for (i, x) in s.into_iter().enumerate() {
                out.push(match x {
                    Some(b) => Some(String::from_utf8(b.data().to_vec()).map_err(|_| ReadError::Foreign(format!("column '{name}' is not UTF-8 at row {i}")))?),
                    None => None,
                });
            }
            Data::Str(out)
        }
        (ColumnType::U64, ColumnReader::Int64ColumnReader(r)) => {
            let (v, d, _) = read_leaf(r, rows)?;
            Data::U64(flat(v, &d, max_def, rows)?.into_iter().map(|x| x.map(|x| x as u64)).collect())
        }
        (ColumnType::U32, ColumnReader::Int32ColumnReader(r)) => {
            let (v, d, _) = read_leaf(r, rows)?;
            Data::U32(flat(v, &d, max_def, rows)?.into_iter().map(|x| x.map(|x| x as u32)).collect())
        }
        (ColumnType::F64, ColumnReader::DoubleColumnReader(r)) => {
            let (v, d, _) = read_leaf(r, rows)?;
            Data::F64(flat(v, &d, max_def, rows)?)
        }
        (ColumnType::Bool, ColumnReader::BoolColumnReader(r)) => {
            let (v, d, _) = read_leaf(r, rows)?;
            Data::Bool(flat(v, &d, max_def, rows)?)
        }
        (ColumnType::ListF64, ColumnReader::DoubleColumnReader(r)) => {
            let (v, d, rep) = read_leaf(r, rows)?;
            let l = lists(v, &d, &rep, leaf, name)?;
            if l.len() != rows {
                return Err(ReadError::Corrupt(format!("column '{name}' holds {} lists for {rows} rows", l.len())));
            }
            Data::List(l)
        }
        _ => return Err(mismatch()),
    })
}

/// Reads the rows of a file whose schema has the columns of [`COLUMNS`] (checked first; other
/// columns are ignored). Errors name the column and row of a value that cannot be a row.
pub fn read_rows<R: FileReader>(file: &R) -> std::result::Result<Vec<Transfer>, ReadError> {
    let schema = file.metadata().file_metadata().schema_descr_ptr();
    let leaf_of = leaves(&schema).map_err(ReadError::Foreign)?;
    let mut data: Vec<Data> = Vec::new();
    for g in 0..file.num_row_groups() {
        let group = file.get_row_group(g).map_err(corrupt)?;
        let rows = usize::try_from(group.metadata().num_rows()).map_err(|_| corrupt("a row group has a negative row count"))?;
        for (k, (c, &i)) in COLUMNS.iter().zip(&leaf_of).enumerate() {
            let d = read_column(group.get_column_reader(i).map_err(corrupt)?, c.ty, &schema.column(i), c.name, rows)?;
            match (data.get_mut(k), d) {
                (None, d) => data.push(d),
                (Some(Data::Str(a)), Data::Str(b)) => a.extend(b),
                (Some(Data::U64(a)), Data::U64(b)) => a.extend(b),
                (Some(Data::U32(a)), Data::U32(b)) => a.extend(b),
                (Some(Data::F64(a)), Data::F64(b)) => a.extend(b),
                (Some(Data::Bool(a)), Data::Bool(b)) => a.extend(b),
                (Some(Data::List(a)), Data::List(b)) => a.extend(b),
                _ => return Err(corrupt("row groups disagree on a column's type")),
            }
        }
    }
    if data.is_empty() {
        return Ok(Vec::new());
    }
    from_columns(data).map_err(ReadError::Foreign)
}

/// The rows of the columns read in [`COLUMNS`] order; each field is taken by its column's name,
/// so that the order of [`COLUMNS`] is the only one.
fn from_columns(data: Vec<Data>) -> std::result::Result<Vec<Transfer>, String> {
    let mut cols: std::collections::HashMap<&'static str, Data> = COLUMNS.iter().map(|c| c.name).zip(data).collect();
    let mut column = |name: &'static str| cols.remove(name).ok_or_else(|| format!("missing column '{name}'")).map(|d| (d, name));
    fn req<T>(name: &str, v: Vec<Option<T>>) -> std::result::Result<Vec<T>, String> {
        v.into_iter().enumerate().map(|(i, x)| x.ok_or_else(|| format!("null in column '{name}' at row {i}"))).collect()
    }
    macro_rules! take {
        ($name:literal, $variant:ident) => {{
            match column($name)? {
                (Data::$variant(v), name) => req(name, v)?,
                (_, name) => return Err(format!("column '{name}' has another type")),
            }
        }};
    }
    let name: Vec<String> = take!("name", Str);
    let branch_id: Vec<u64> = take!("branch_id", U64);
    let branch_seq: Vec<u32> = take!("branch_seq", U32);
    let revs: Vec<u32> = take!("revs", U32);
    let mut rev_days: Vec<Vec<f64>> = take!("rev_days", List);
    let vinf: Vec<f64> = take!("vinf_kms", F64);
    let theta0: Vec<f64> = take!("theta0_deg", F64);
    let departure: Vec<String> = take!("departure", Str);
    let lat0: Vec<f64> = take!("lat0_deg", F64);
    let tof: Vec<f64> = take!("tof_days", F64);
    let vinf_f: Vec<f64> = take!("vinf_f_kms", F64);
    let arrival: Vec<String> = take!("arrival", Str);
    let lat_f: Vec<f64> = take!("lat_f_deg", F64);
    let theta_f: Vec<f64> = take!("theta_f_deg", F64);
    let miss: Vec<f64> = take!("miss_km", F64);
    let perigee: Vec<f64> = take!("perigee_km", F64);
    let apogee: Vec<f64> = take!("apogee_km", F64);
    let apogee_angle: Vec<f64> = match column("apogee_angle_deg")? {
        (Data::F64(v), _) => v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect(),
        (_, name) => return Err(format!("column '{name}' has another type")),
    };
    let jacobi: Vec<f64> = take!("jacobi", F64);
    let mirrored: Vec<bool> = take!("mirrored", Bool);
    let status: Vec<String> = take!("status", Str);
    let iterations: Vec<u32> = take!("iterations", U32);
    let n = name.len();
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

/// Parses [`message_type`] into the schema a writer takes.
pub fn parquet_schema() -> Result<Arc<Type>> {
    parquet::schema::parser::parse_message_type(&message_type()).map(Arc::new).map_err(table_err)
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
