//! The on-disk contract: round trips, metadata, classified read errors, config validation,
//! query patterns. No trajectory is computed here (rows are made up).

use moonhop_core::Subscript;
use moonhop_db::config::{BuildConfig, Shard};
use moonhop_db::io::{self, FileKind, Metadata};
use moonhop_db::query::{self, Query};
use moonhop_db::schema::{self, SCHEMA_VERSION, STATUSES, rows_identical};
use moonhop_db::{DbError, info};
use moonhop_families::{Status, Transfer};
use parquet::column::writer::ColumnWriter;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("moonhop-db-schema").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn row(k: usize) -> Transfer {
    let revs = (k % 3) as u32;
    Transfer {
        name: ["Aoo", "ABio", "CCDoi"][k % 3].to_string(),
        branch_id: 1_000_000 + (k as u64 % 4),
        branch_seq: k as u32,
        revs,
        rev_days: (0..=revs).map(|j| 10.0 + j as f64 + k as f64 * 1e-3).collect(),
        vinf_kms: [0.6, 1.2][k % 2],
        theta0_deg: (k as f64 * 7.3).rem_euclid(360.0),
        departure: if k % 2 == 0 { Subscript::Inward } else { Subscript::Outward },
        lat0_deg: -12.345678901234 + k as f64 * 0.1,
        tof_days: 30.0 + k as f64 * 0.25,
        vinf_f_kms: 0.7 + 1e-3 * k as f64,
        arrival: if k % 5 == 0 { Subscript::Inward } else { Subscript::Outward },
        lat_f_deg: 3.25,
        theta_f_deg: 123.0,
        miss_km: 1e-5 * k as f64,
        perigee_km: 250_000.0,
        apogee_km: 900_000.0,
        // No apogee above the lunar orbit: NaN, stored as null.
        apogee_angle_deg: if k % 4 == 0 { f64::NAN } else { 45.0 + k as f64 },
        jacobi: -1.0 / 3.0 + k as f64 * 1e-12,
        mirrored: k % 7 == 0,
        status: STATUSES[k % STATUSES.len()],
        iterations: k as u32 % 9,
    }
}

fn rows(n: usize) -> Vec<Transfer> {
    let mut v: Vec<Transfer> = (0..n).map(row).collect();
    schema::sort_rows(&mut v);
    v
}

/// The file's key/value metadata as any Parquet reader sees it.
fn raw_key_values(p: &Path) -> Vec<(String, String)> {
    let r = SerializedFileReader::new(std::fs::File::open(p).unwrap()).unwrap();
    let kv = r.metadata().file_metadata().key_value_metadata().cloned().unwrap_or_default();
    kv.into_iter().map(|k| (k.key, k.value.unwrap_or_default())).collect()
}

/// The top-level column names of a file, in order.
fn raw_column_names(p: &Path) -> Vec<String> {
    let r = SerializedFileReader::new(std::fs::File::open(p).unwrap()).unwrap();
    r.metadata().file_metadata().schema().get_fields().iter().map(|f| f.name().to_string()).collect()
}

/// The rows of a file through the Parquet crate's record reader (not the crate's column
/// decoder): each a list of (column, field).
fn raw_records(p: &Path) -> Vec<Vec<(String, Field)>> {
    let r = SerializedFileReader::new(std::fs::File::open(p).unwrap()).unwrap();
    r.get_row_iter(None).unwrap().map(|row| row.unwrap().into_columns()).collect()
}

/// Writes a file of `n` rows with the schema `message` (Parquet message-type syntax) and the
/// key/value metadata `kv`, every value a constant of its column's physical type.
fn write_raw(p: &Path, message: &str, kv: Vec<(String, String)>, n: usize) {
    let schema = Arc::new(parquet::schema::parser::parse_message_type(message).unwrap());
    let kv = kv.into_iter().map(|(k, v)| parquet::file::metadata::KeyValue::new(k, v)).collect();
    let props = Arc::new(parquet::file::properties::WriterProperties::builder().set_key_value_metadata(Some(kv)).build());
    let mut w = SerializedFileWriter::new(std::fs::File::create(p).unwrap(), schema, props).unwrap();
    let mut g = w.next_row_group().unwrap();
    while let Some(mut c) = g.next_column().unwrap() {
        let defs = vec![1i16; n];
        let reps = vec![0i16; n];
        let written = match c.untyped() {
            ColumnWriter::ByteArrayColumnWriter(w) => w.write_batch(&vec!["x".into(); n], Some(&defs), Some(&reps)),
            ColumnWriter::Int32ColumnWriter(w) => w.write_batch(&vec![1; n], Some(&defs), Some(&reps)),
            ColumnWriter::Int64ColumnWriter(w) => w.write_batch(&vec![1; n], Some(&defs), Some(&reps)),
            ColumnWriter::DoubleColumnWriter(w) => w.write_batch(&vec![1.0; n], Some(&defs), Some(&reps)),
            ColumnWriter::BoolColumnWriter(w) => w.write_batch(&vec![false; n], Some(&defs), Some(&reps)),
            _ => unreachable!("no such column in these tests"),
        };
        written.unwrap();
        c.close().unwrap();
    }
    g.close().unwrap();
    w.close().unwrap();
}

fn small_config() -> BuildConfig {
    BuildConfig { vinf_kms: vec![1.2], departures: vec!["o".into()], max_tof_days: 60.0, seed_theta0_deg: vec![0.0], ..BuildConfig::default() }
}

fn meta() -> Metadata {
    Metadata::new(&small_config(), FileKind::Database, vec![0], None)
}

#[test]
fn regress_rows_survive_a_parquet_round_trip() {
    let d = scratch("roundtrip");
    let p = d.join("db.parquet");
    let v = rows(50);
    io::write(&p, &v, &meta()).unwrap();
    let back = io::read(&p).unwrap();
    assert!(rows_identical(&v, &back.rows));
    // NaN aside, the structs compare equal too.
    for (a, b) in v.iter().zip(&back.rows) {
        if !a.apogee_angle_deg.is_nan() {
            assert_eq!(a, b);
        }
    }
    // Through the Parquet crate's record reader as well: the values, and a null where the
    // NaN was.
    let records = raw_records(&p);
    assert_eq!(records.len(), v.len());
    for (t, r) in v.iter().zip(&records) {
        let get = |name: &str| &r.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(get("name"), &Field::Str(t.name.clone()));
        assert_eq!(get("branch_id"), &Field::ULong(t.branch_id));
        assert_eq!(get("revs"), &Field::UInt(t.revs));
        assert_eq!(get("lat0_deg"), &Field::Double(t.lat0_deg));
        assert_eq!(get("mirrored"), &Field::Bool(t.mirrored));
        match get("rev_days") {
            Field::ListInternal(l) => {
                let d: Vec<f64> = l.elements().iter().map(|e| if let Field::Double(x) = e { *x } else { panic!("{e:?}") }).collect();
                assert_eq!(d, t.rev_days);
            }
            other => panic!("rev_days is {other:?}"),
        }
        if t.apogee_angle_deg.is_nan() {
            assert_eq!(get("apogee_angle_deg"), &Field::Null);
        } else {
            assert_eq!(get("apogee_angle_deg"), &Field::Double(t.apogee_angle_deg));
        }
    }
    assert!(v.iter().any(|t| t.apogee_angle_deg.is_nan()));
}

#[test]
fn regress_an_empty_database_round_trips_with_its_schema() {
    let d = scratch("empty");
    let p = d.join("db.parquet");
    io::write(&p, &[], &meta()).unwrap();
    let r = SerializedFileReader::new(std::fs::File::open(&p).unwrap()).unwrap();
    assert_eq!(r.metadata().file_metadata().num_rows(), 0);
    schema::check_columns(r.metadata().file_metadata().schema_descr()).unwrap();
    assert!(io::read(&p).unwrap().rows.is_empty());
}

#[test]
fn every_status_has_a_stored_name_that_parses_back() {
    for (i, s) in STATUSES.iter().enumerate() {
        assert_eq!(schema::status_index(*s), i);
        assert_eq!(schema::parse_status(s.as_str()), Some(*s));
    }
    assert_eq!(schema::parse_status("exploded"), None);
    assert_eq!(schema::parse_status(Status::Converged.as_str()), Some(Status::Converged));
}

#[test]
fn metadata_holds_version_constants_tolerances_and_config() {
    let d = scratch("metadata");
    let p = d.join("db.parquet");
    let cfg = small_config();
    io::write(&p, &rows(3), &Metadata::new(&cfg, FileKind::Database, vec![0], None)).unwrap();
    // Raw key/value pairs, as any Parquet reader sees them.
    let kv = raw_key_values(&p);
    let get = |k: &str| kv.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone()).unwrap_or_else(|| panic!("no key {k}"));
    assert_eq!(get("schema_version"), SCHEMA_VERSION.to_string());
    assert_eq!(get("moonhop_version"), env!("CARGO_PKG_VERSION"));
    let consts: serde_json::Value = serde_json::from_str(&get("constants")).unwrap();
    assert_eq!(consts["mu_earth_km3_s2"], serde_json::json!(moonhop_core::constants::MU_EARTH));
    assert_eq!(consts["a_moon_km"], serde_json::json!(moonhop_core::constants::A_MOON));
    let tol: serde_json::Value = serde_json::from_str(&get("tolerances")).unwrap();
    assert_eq!(tol["rtol"], serde_json::json!(cfg.rtol));
    assert_eq!(tol["miss_tol_km"], serde_json::json!(cfg.miss_tol_km));
    assert_eq!(BuildConfig::from_toml_str(&get("config")).unwrap(), cfg);
    assert_eq!(get("config_hash"), cfg.hash());
    assert_eq!(get("kind"), "database");
    assert_eq!(get("items"), "[0]");
    // And through the crate's reader.
    let m = io::read_metadata(&p).unwrap();
    assert_eq!(m, Metadata::new(&cfg, FileKind::Database, vec![0], None));
    // The columns, in order, with their types.
    let names = raw_column_names(&p);
    let want: Vec<String> = schema::columns().iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(names, want);
}

#[test]
fn a_missing_file_is_not_found() {
    let d = scratch("missing");
    assert!(matches!(io::read(&d.join("nope.parquet")), Err(DbError::NotFound { .. })));
    assert!(matches!(io::read_metadata(&d.join("nope.parquet")), Err(DbError::NotFound { .. })));
}

#[test]
fn garbage_empty_truncated_files_and_directories_are_corrupt() {
    let d = scratch("corrupt");
    let garbage = d.join("garbage.parquet");
    std::fs::write(&garbage, b"this is not a parquet file, just some text\n".repeat(20)).unwrap();
    assert!(matches!(io::read(&garbage), Err(DbError::Corrupt { .. })), "{:?}", io::read(&garbage).err());
    let empty = d.join("empty.parquet");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(io::read(&empty), Err(DbError::Corrupt { .. })));
    let good = d.join("good.parquet");
    io::write(&good, &rows(200), &meta()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 1, 8] {
        let t = d.join(format!("trunc-{cut}.parquet"));
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let e = io::read(&t).err();
        assert!(matches!(e, Some(DbError::Corrupt { .. })), "cut {cut}: {e:?}");
    }
    assert!(matches!(io::read(&d), Err(DbError::Corrupt { .. })));
}

#[test]
fn parquet_files_of_others_are_foreign() {
    let d = scratch("foreign");
    // A Parquet file with no moonhop metadata.
    let p = d.join("other.parquet");
    write_raw(&p, "message other { required double x; }", vec![], 3);
    let e = io::read(&p).err();
    assert!(matches!(e, Some(DbError::Foreign { .. })), "{e:?}");
    // Our metadata, but a column missing.
    let p2 = d.join("nocol.parquet");
    let schema = schema::message_type();
    let without = schema.replace("required double tof_days;", "");
    assert_ne!(without, schema);
    write_raw(&p2, &without, meta().to_key_values(), 4);
    match io::read(&p2) {
        Err(DbError::Foreign { reason, .. }) => assert!(reason.contains("missing column 'tof_days'"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // Our metadata, a column of the wrong type: strings, then signed integers where `revs`
    // holds unsigned ones.
    for (i, ty) in ["required binary revs (STRING);", "required int32 revs;"].iter().enumerate() {
        let p3 = d.join(format!("badtype-{i}.parquet"));
        let retyped = schema.replace("required int32 revs (INTEGER(32,false));", ty);
        assert_ne!(retyped, schema);
        write_raw(&p3, &retyped, meta().to_key_values(), 4);
        match io::read(&p3) {
            Err(DbError::Foreign { reason, .. }) => assert!(reason.contains("column 'revs'"), "{reason}"),
            other => panic!("{other:?}"),
        }
    }
    // Every column present with its type, written by another writer with constant values: the
    // types pass, and the first value no row can have is named.
    let p4 = d.join("constants.parquet");
    write_raw(&p4, &schema, meta().to_key_values(), 2);
    match io::read(&p4) {
        // "x" is no subscript: the reader names the column and row.
        Err(DbError::Foreign { reason, .. }) => assert!(reason.contains("bad departure 'x' at row 0"), "{reason}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn floats_are_byte_stream_split_and_the_rest_dictionary_encoded_with_zstd() {
    // The encodings SCHEMA.md ("Encoding") promises, read from the column chunks' metadata.
    use parquet::basic::{Compression, Encoding};
    let d = scratch("encodings");
    let p = d.join("db.parquet");
    io::write(&p, &rows(300), &meta()).unwrap();
    let r = SerializedFileReader::new(std::fs::File::open(&p).unwrap()).unwrap();
    assert_eq!(r.metadata().num_row_groups(), 1);
    let g = r.metadata().row_group(0);
    for c in g.columns() {
        let root = &c.column_path().parts()[0];
        let col = schema::COLUMNS.iter().find(|k| k.name == root).unwrap();
        let enc: Vec<Encoding> = c.encodings().collect();
        // (A file names its codec, not the level it was written at.)
        assert!(matches!(c.compression(), Compression::ZSTD(_)), "{root}: {:?}", c.compression());
        match col.ty {
            schema::ColumnType::F64 | schema::ColumnType::ListF64 => {
                assert!(enc.contains(&Encoding::BYTE_STREAM_SPLIT) && !enc.contains(&Encoding::RLE_DICTIONARY), "{root}: {enc:?}")
            }
            // Booleans are bit-packed, which no dictionary beats.
            schema::ColumnType::Bool => assert_eq!(enc, [Encoding::PLAIN], "{root}"),
            _ => assert!(enc.contains(&Encoding::RLE_DICTIONARY) || enc.contains(&Encoding::PLAIN_DICTIONARY), "{root}: {enc:?}"),
        }
    }
}

#[test]
fn damaged_bytes_never_crash_the_reader() {
    // Random bit flips and byte runs anywhere in a small database: each read returns rows or a
    // classified error (no panic escapes, no abort, no hang). xorshift, fixed seed.
    let d = scratch("damaged");
    let good = d.join("good.parquet");
    io::write(&good, &rows(120), &meta()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let (mut ok, mut corrupt, mut foreign) = (0, 0, 0);
    for k in 0..400 {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 8 {
            let i = (next() % b.len() as u64) as usize;
            if k % 2 == 0 {
                b[i] ^= 1 << (next() % 8);
            } else {
                // A run of one repeated byte (lengths, offsets and counts made large or zero).
                let v = next() as u8;
                let end = (i + 1 + (next() % 16) as usize).min(b.len());
                b[i..end].fill(v);
            }
        }
        let p = d.join("damaged.parquet");
        std::fs::write(&p, &b).unwrap();
        match io::read(&p) {
            Ok(db) => {
                assert!(db.rows.len() <= 120);
                ok += 1;
            }
            Err(DbError::Corrupt { .. }) => corrupt += 1,
            Err(DbError::Foreign { .. } | DbError::FutureSchema { .. }) => foreign += 1,
            Err(e) => panic!("damaged file {k}: unexpected error {e}"),
        }
    }
    // Most damage lands in the compressed pages and is caught; the counts show the test
    // reached all three outcomes.
    assert!(corrupt > 100 && ok + foreign > 0, "ok {ok}, corrupt {corrupt}, foreign {foreign}");
}

#[test]
fn a_newer_schema_is_refused_as_future() {
    let d = scratch("future");
    let p = d.join("future.parquet");
    let mut m = meta();
    m.schema_version = SCHEMA_VERSION + 1;
    io::write(&p, &rows(2), &m).unwrap();
    match io::read(&p) {
        Err(DbError::FutureSchema { found, supported, .. }) => {
            assert_eq!(found, SCHEMA_VERSION + 1);
            assert_eq!(supported, SCHEMA_VERSION);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_failed_write_leaves_the_existing_file_intact() {
    let d = scratch("atomic");
    let p = d.join("db.parquet");
    io::write(&p, &rows(5), &meta()).unwrap();
    let before = std::fs::read(&p).unwrap();
    // Make the temporary path unusable: the write must fail and leave `p` alone.
    std::fs::create_dir(io::temp_path(&p)).unwrap();
    assert!(matches!(io::write(&p, &rows(9), &meta()), Err(DbError::Io { .. })));
    assert_eq!(std::fs::read(&p).unwrap(), before);
    std::fs::remove_dir(io::temp_path(&p)).unwrap();
    // No temporary left behind by a good write.
    io::write(&p, &rows(9), &meta()).unwrap();
    let names: Vec<String> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["db.parquet"]);
}

fn config_err(text: &str) -> (String, String) {
    match BuildConfig::from_toml_str(text) {
        Err(e @ DbError::Config { .. }) => {
            let msg = e.to_string();
            assert!(!msg.contains('\n'), "not one line: {msg}");
            match e {
                DbError::Config { key, reason } => (key, reason),
                _ => unreachable!(),
            }
        }
        other => panic!("{text}: expected a config error, got {other:?}"),
    }
}

#[test]
fn config_errors_name_the_key() {
    let (key, reason) = config_err("vinf_kms = [1.2]\nspeed = 3\n");
    assert!(key.contains("line 2"), "{key}");
    assert!(reason.contains("unknown field") && reason.contains("speed"), "{reason}");
    assert_eq!(config_err("vinf_kms = [0.0]").0, "vinf_kms");
    assert_eq!(config_err("vinf_kms = [-1.0]").0, "vinf_kms");
    assert_eq!(config_err("vinf_kms = [inf]").0, "vinf_kms");
    assert_eq!(config_err("vinf_kms = [nan]").0, "vinf_kms");
    assert_eq!(config_err("vinf_kms = []").0, "vinf_kms");
    assert_eq!(config_err("vinf_kms = [1.2, 1.2]").0, "vinf_kms");
    assert_eq!(config_err("departures = []").0, "departures");
    let (k, r) = config_err("departures = [\"x\"]");
    assert_eq!(k, "departures");
    assert!(r.contains("\"x\""), "{r}");
    assert_eq!(config_err("max_tof_days = 0.0").0, "max_tof_days");
    assert_eq!(config_err("max_tof_days = 1000.0").0, "max_tof_days");
    assert_eq!(config_err("seed_theta0_deg = []").0, "seed_theta0_deg");
    assert_eq!(config_err("seed_theta0_deg = [nan]").0, "seed_theta0_deg");
    assert_eq!(config_err("lat_step_deg = 0.0").0, "lat_step_deg");
    assert_eq!(config_err("miss_tol_km = -1.0").0, "miss_tol_km");
    assert_eq!(config_err("rtol = 0.1").0, "rtol");
    assert_eq!(config_err("impact_alt_km = nan").0, "impact_alt_km");
    assert_eq!(config_err("ds_max = 0.0").0, "ds_max");
    // A type error and a syntax error name the line.
    assert!(config_err("vinf_kms = \"fast\"").0.starts_with("line 1"));
    assert!(config_err("vinf_kms = [1.2").0.starts_with("line"));
    // A missing file is NotFound, and a bad key in a file names the file.
    let d = scratch("configfile");
    assert!(matches!(BuildConfig::from_file(&d.join("nope.toml")), Err(DbError::NotFound { .. })));
    std::fs::write(d.join("bad.toml"), "departures = [\"q\"]\n").unwrap();
    let e = BuildConfig::from_file(&d.join("bad.toml")).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("departures"), "{e}");
}

#[test]
fn the_default_config_is_data_default_build_toml() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/default-build.toml");
    assert_eq!(BuildConfig::from_file(&p).unwrap(), BuildConfig::default());
    BuildConfig::default().validate().unwrap();
    // Missing keys take the default values.
    assert_eq!(BuildConfig::from_toml_str("").unwrap(), BuildConfig::default());
}

#[test]
fn config_toml_round_trips_and_the_hash_follows_the_content() {
    let mut c = small_config();
    c.max_revs = Some(2);
    assert_eq!(BuildConfig::from_toml_str(&c.to_toml()).unwrap(), c);
    assert_eq!(c.hash(), BuildConfig::from_toml_str(&c.to_toml()).unwrap().hash());
    let mut c2 = c.clone();
    c2.ds_max = 0.5;
    assert_ne!(c.hash(), c2.hash());
    assert_eq!(c.hash().len(), 64);
    // Work items: levels outer, departures inner, ids in order.
    let d = BuildConfig::default();
    let items = d.work_items();
    assert_eq!(items.len(), d.vinf_kms.len() * d.departures.len());
    assert!(items.iter().enumerate().all(|(i, it)| it.id == i as u64));
    assert_eq!((items[1].vinf_kms, items[1].departure), (d.vinf_kms[0], Subscript::Outward));
    // The level settings carry the config.
    let l = c.level_config();
    assert_eq!(l.scan.max_tof_days, 60.0);
    assert_eq!(l.continuation.ds_max, c.ds_max);
    assert!(l.scan.corrector.miss_tol_km < c.miss_tol_km);
    assert_eq!(l.scan.corrector.tol.rtol, c.rtol);
}

#[test]
fn shard_specs_parse_and_partition_the_items() {
    let s = Shard::parse("2/3").unwrap();
    assert_eq!((s.k, s.n), (2, 3));
    assert_eq!(s.to_string(), "2/3");
    assert_eq!((0..9).filter(|i| s.owns(*i)).collect::<Vec<_>>(), [1, 4, 7]);
    for bad in ["", "1", "0/2", "3/2", "a/2", "1/0", "1/b"] {
        assert!(matches!(Shard::parse(bad), Err(DbError::InvalidArgument { name: "--shard", .. })), "{bad}");
    }
}

#[test]
fn family_patterns_are_globs_or_regexes() {
    let m = |p: &str, name: &str| query::family_pattern(p).unwrap().is_match(name);
    assert!(m("Doo", "Doo"));
    assert!(!m("Doo", "BDoo"));
    assert!(m("*oo", "BDoo"));
    assert!(!m("*oo", "BDoi"));
    assert!(m("B?oo", "BDoo"));
    assert!(m("[BC]Doo", "CDoo"));
    assert!(!m("[!BC]Doo", "CDoo"));
    assert!(m("^B.*oo$", "BCDoo"));
    // A regex matches the whole name, as in Python (it used to be searched anywhere).
    assert!(!m("re:Do", "BDoo"));
    assert!(m("re:.*Do.*", "BDoo"));
    assert!(m("D(o|i)o", "Dio"));
    for bad in ["[BC", "(", "re:(", "]x", "[]"] {
        match query::family_pattern(bad) {
            Err(e @ DbError::InvalidArgument { name: "--family", .. }) => assert!(!e.to_string().contains('\n'), "{e}"),
            other => panic!("{bad}: {other:?}"),
        }
    }
}

#[test]
fn query_filters_combine() {
    let v = rows(40);
    let q = Query {
        family: Some(query::family_pattern("*oo").unwrap()),
        vinf_kms: Some(0.6 + 1e-12),
        ..Query::default()
    };
    let got = q.apply(&v);
    assert!(!got.is_empty());
    assert!(got.iter().all(|t| t.name.ends_with("oo") && t.vinf_kms == 0.6));
    let q = Query { theta0_deg: Some((350.0, 10.0)), tof_days: Some((30.0, 35.0)), ..Query::default() };
    for t in q.apply(&v) {
        assert!(t.theta0_deg >= 350.0 || t.theta0_deg <= 10.0);
        assert!((30.0..=35.0).contains(&t.tof_days));
    }
    let q = Query { departure: Some(Subscript::Inward), arrival: Some(Subscript::Inward), ..Query::default() };
    assert!(q.apply(&v).iter().all(|t| t.departure == Subscript::Inward && t.arrival == Subscript::Inward));
    assert_eq!(query::parse_range("--tof-days", "10:").unwrap(), (10.0, f64::INFINITY));
    assert_eq!(query::parse_range("--tof-days", ":-5").unwrap(), (f64::NEG_INFINITY, -5.0));
    assert!(query::parse_range("--tof-days", "10").is_err());
    assert!(query::parse_range("--tof-days", "a:b").is_err());
    assert!(Query { tof_days: Some((5.0, 1.0)), ..Query::default() }.validate().is_err());
    // The status: the converged rows by default, every row with None, one status by name.
    let conv = Query::default().apply(&v);
    assert_eq!(conv.len(), v.iter().filter(|t| t.status == Status::Converged).count());
    assert!(!conv.is_empty() && conv.len() < v.len());
    assert_eq!(query::DEFAULT_STATUS, Status::Converged);
    assert_eq!(query::DEFAULT_STATUS_NAME, "converged");
    assert_eq!(Query { status: None, ..Query::default() }.apply(&v).len(), v.len());
    assert_eq!(query::status_filter("--status", query::ALL_STATUSES).unwrap(), None);
    let mut total = 0;
    for st in STATUSES {
        let q = Query { status: query::status_filter("--status", st.as_str()).unwrap(), ..Query::default() };
        let got = q.apply(&v);
        assert!(!got.is_empty() && got.iter().all(|t| t.status == st), "{st:?}");
        total += got.len();
    }
    assert_eq!(total, v.len());
    for bad in ["", "done", "Converged", "any", "converged "] {
        match query::status_filter("--status", bad) {
            Err(e @ DbError::InvalidArgument { name: "--status", .. }) => {
                let text = e.to_string();
                assert!(!text.contains('\n'), "{text}");
                for st in STATUSES {
                    assert!(text.contains(st.as_str()), "{text}");
                }
                assert!(text.ends_with(", all"), "{text}");
                assert!(e.is_input_error());
            }
            other => panic!("{bad:?}: {other:?}"),
        }
    }
    // The table has a header even when empty.
    assert_eq!(query::to_table(&[]).lines().count(), 1);
}

#[test]
fn coverage_counts_small_gaps_only() {
    let c = |t: &[f64]| info::coverage_deg(t, 2.0);
    assert_eq!(c(&[]), 0.0);
    assert_eq!(c(&[10.0]), 0.0);
    assert_eq!(c(&[10.0, 11.0, 12.5]), 2.5);
    assert_eq!(c(&[10.0, 11.0, 20.0, 21.0]), 2.0);
    // Through 0 deg.
    assert_eq!(c(&[359.0, 0.5]), 1.5);
    let full: Vec<f64> = (0..360).map(f64::from).collect();
    assert_eq!(c(&full), 360.0);
}

#[test]
fn schema_md_holds_the_column_table() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/moonhop-db/SCHEMA.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let (start, end) = ("<!-- columns:", "<!-- end of columns -->");
    let a = text.find(start).expect("SCHEMA.md: no columns marker");
    let a = a + text[a..].find('\n').unwrap() + 1;
    let b = text.find(end).expect("SCHEMA.md: no end-of-columns marker");
    let table = schema::markdown_table();
    if std::env::var_os("MOONHOP_BLESS").is_some() {
        std::fs::write(&path, format!("{}{}{}", &text[..a], table, &text[b..])).unwrap();
        return;
    }
    assert_eq!(&text[a..b], table, "SCHEMA.md's column table differs from schema::COLUMNS (MOONHOP_BLESS=1 rewrites it)");
    // Every column is in the table once, in file order, and every name carries its unit.
    let names: Vec<&str> = table.lines().skip(2).map(|l| l.split('`').nth(1).unwrap()).collect();
    assert_eq!(names, schema::columns().iter().map(|(n, _)| *n).collect::<Vec<_>>());
    for c in &schema::COLUMNS {
        let suffix = match c.unit {
            "km" => "_km",
            "km/s" => "_kms",
            "deg" => "_deg",
            "d" => "_days",
            _ => "",
        };
        assert!(c.name.ends_with(suffix), "{} ({})", c.name, c.unit);
    }
}

#[test]
fn the_writer_and_the_json_envelope_follow_the_column_table() {
    let v = rows(5);
    let d = scratch("column-table");
    let p = d.join("db.parquet");
    io::write(&p, &v, &meta()).unwrap();
    let want: Vec<&str> = schema::columns().into_iter().map(|(n, _)| n).collect();
    assert_eq!(raw_column_names(&p), want);
    assert_eq!(io::read(&p).unwrap().rows.len(), 5);
    let refs: Vec<_> = v.iter().collect();
    let e = schema::envelope("test", Some("abc"), &refs);
    assert_eq!(e["count"], 5);
    assert_eq!(e["config_hash"], "abc");
    assert_eq!(e["fields"].as_array().unwrap().len(), schema::COLUMNS.len());
    let row0 = e["data"][0].as_array().unwrap();
    assert_eq!(row0.len(), schema::COLUMNS.len());
    assert_eq!(row0[0], v[0].name.as_str());
    assert_eq!(row0[6].as_f64().unwrap(), v[0].theta0_deg);
    assert_eq!(e["fields"][6]["name"], "theta0_deg");
    assert_eq!(e["fields"][6]["unit"], "deg");
    assert!(schema::cell(&v[0], "no_such_column").is_none());
}
