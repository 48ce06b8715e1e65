//! Parquet files of the database: metadata keys, atomic writes, reads with classified errors.
//!
//! A write goes to `PATH.tmp-<pid>` in the destination's directory, is fsynced, then renamed
//! over `PATH` (and the directory fsynced): a reader sees the old file or the new one, never a
//! partial one, whatever kills the writer.

use crate::config::{BuildConfig, Shard};
use crate::error::{DbError, Result, io_err, table_err};
use crate::schema::{self, SCHEMA_VERSION};
use moonhop_families::Transfer;
use parquet::file::reader::FileReader;
use parquet::file::serialized_reader::SerializedFileReader;
use parquet::file::writer::SerializedFileWriter;
use serde::Serialize;
use std::fs::File;
use std::path::{Path, PathBuf};

/// Metadata key: schema version (decimal integer).
pub const KEY_SCHEMA_VERSION: &str = "schema_version";
/// Metadata key: version of the moonhop that wrote the file.
pub const KEY_MOONHOP_VERSION: &str = "moonhop_version";
/// Metadata key: the model constants, JSON object.
pub const KEY_CONSTANTS: &str = "constants";
/// Metadata key: integration and convergence tolerances, JSON object.
pub const KEY_TOLERANCES: &str = "tolerances";
/// Metadata key: the full build config, TOML.
pub const KEY_CONFIG: &str = "config";
/// Metadata key: SHA-256 of the canonical config.
pub const KEY_CONFIG_HASH: &str = "config_hash";
/// Metadata key: `database`, `shard` or `part`.
pub const KEY_KIND: &str = "kind";
/// Metadata key: ids of the work items the file holds, JSON array.
pub const KEY_ITEMS: &str = "items";
/// Metadata key: `K/N` for a shard file.
pub const KEY_SHARD: &str = "shard";

/// What a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// Every work item of its config.
    Database,
    /// The items of one shard.
    Shard,
    /// One work item (inside a build's parts directory).
    Part,
}

impl FileKind {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Database => "database",
            Self::Shard => "shard",
            Self::Part => "part",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [Self::Database, Self::Shard, Self::Part].into_iter().find(|k| k.as_str() == s)
    }
}

/// The file-level metadata of a database, shard or part.
#[derive(Debug, Clone, PartialEq)]
pub struct Metadata {
    /// Schema version of the file.
    pub schema_version: u32,
    /// moonhop version that wrote it.
    pub moonhop_version: String,
    /// Model constants, JSON.
    pub constants: String,
    /// Tolerances, JSON.
    pub tolerances: String,
    /// The build config.
    pub config: BuildConfig,
    /// Hash of the config.
    pub config_hash: String,
    /// What the file holds.
    pub kind: FileKind,
    /// Work item ids in the file, ascending.
    pub items: Vec<u64>,
    /// The shard, for a shard file.
    pub shard: Option<Shard>,
}

#[derive(Serialize)]
struct TolerancesJson {
    rtol: f64,
    atol_km: f64,
    atol_kms: f64,
    max_steps: usize,
    miss_tol_km: f64,
}

impl Metadata {
    /// Metadata of a file written by this moonhop for `config`.
    pub fn new(config: &BuildConfig, kind: FileKind, items: Vec<u64>, shard: Option<Shard>) -> Self {
        let consts: serde_json::Map<String, serde_json::Value> =
            moonhop_core::constants::all().into_iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect();
        let t = config.tolerances();
        let tol = TolerancesJson { rtol: t.rtol, atol_km: t.atol_km, atol_kms: t.atol_kms, max_steps: t.max_steps, miss_tol_km: config.miss_tol_km };
        Self {
            schema_version: SCHEMA_VERSION,
            moonhop_version: env!("CARGO_PKG_VERSION").to_string(),
            constants: serde_json::to_string(&consts).unwrap_or_default(),
            tolerances: serde_json::to_string(&tol).unwrap_or_default(),
            config: config.clone(),
            config_hash: config.hash(),
            kind,
            items,
            shard,
        }
    }

    /// The key/value pairs stored in the file.
    pub fn to_key_values(&self) -> Vec<(String, String)> {
        let mut kv = vec![
            (KEY_SCHEMA_VERSION, self.schema_version.to_string()),
            (KEY_MOONHOP_VERSION, self.moonhop_version.clone()),
            (KEY_CONSTANTS, self.constants.clone()),
            (KEY_TOLERANCES, self.tolerances.clone()),
            (KEY_CONFIG, self.config.to_toml()),
            (KEY_CONFIG_HASH, self.config_hash.clone()),
            (KEY_KIND, self.kind.as_str().to_string()),
            (KEY_ITEMS, serde_json::to_string(&self.items).unwrap_or_default()),
        ];
        if let Some(s) = self.shard {
            kv.push((KEY_SHARD, s.to_string()));
        }
        kv.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// Reads the metadata back; a file without `schema_version` is foreign, one with a newer
    /// version is from the future.
    pub fn from_key_values(path: &Path, kv: &[(String, Option<String>)]) -> Result<Self> {
        let get = |k: &str| kv.iter().find(|(key, _)| key == k).and_then(|(_, v)| v.clone());
        let foreign = |reason: String| DbError::Foreign { path: path.to_path_buf(), reason };
        let version = get(KEY_SCHEMA_VERSION).ok_or_else(|| foreign("no 'schema_version' in the file metadata".into()))?;
        let schema_version: u32 = version.trim().parse().map_err(|_| foreign(format!("schema_version '{version}' is not a number")))?;
        if schema_version > SCHEMA_VERSION {
            return Err(DbError::FutureSchema { path: path.to_path_buf(), found: schema_version, supported: SCHEMA_VERSION });
        }
        if schema_version == 0 {
            return Err(foreign("schema_version 0".into()));
        }
        let need = |k: &str| get(k).ok_or_else(|| foreign(format!("no '{k}' in the file metadata")));
        let config_text = need(KEY_CONFIG)?;
        let config = BuildConfig::from_toml_str(&config_text).map_err(|e| foreign(format!("its build config does not load: {e}")))?;
        let kind_s = need(KEY_KIND)?;
        let kind = FileKind::parse(&kind_s).ok_or_else(|| foreign(format!("unknown kind '{kind_s}'")))?;
        let items_s = need(KEY_ITEMS)?;
        let items: Vec<u64> = serde_json::from_str(&items_s).map_err(|_| foreign(format!("bad items '{items_s}'")))?;
        let shard = match get(KEY_SHARD) {
            Some(s) => Some(Shard::parse(&s).map_err(|_| foreign(format!("bad shard '{s}'")))?),
            None => None,
        };
        Ok(Self {
            schema_version,
            moonhop_version: need(KEY_MOONHOP_VERSION)?,
            constants: need(KEY_CONSTANTS)?,
            tolerances: need(KEY_TOLERANCES)?,
            config,
            config_hash: need(KEY_CONFIG_HASH)?,
            kind,
            items,
            shard,
        })
    }
}

/// A database (or shard or part) read from disk.
#[derive(Debug, Clone)]
pub struct Database {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its metadata.
    pub meta: Metadata,
    /// Its rows, in file order.
    pub rows: Vec<Transfer>,
}

/// The temporary sibling a write goes through: `PATH.tmp-<pid>`.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    path.with_file_name(format!("{name}.tmp-{}", std::process::id()))
}

/// Writes `rows` (in the given order) with `meta` to `path`, atomically, with the schema's
/// encodings and compression ([`schema::writer_properties`]).
pub fn write(path: &Path, rows: &[Transfer], meta: &Metadata) -> Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let f = File::create(&tmp).map_err(io_err(&tmp))?;
        let props = schema::writer_properties(meta.to_key_values())?;
        let context = |e: parquet::errors::ParquetError| table_err(format!("writing {}: {e}", path.display()));
        let mut w = SerializedFileWriter::new(f, schema::parquet_schema()?, std::sync::Arc::new(props)).map_err(context)?;
        schema::write_rows(rows, &mut w)?;
        let f = w.into_inner().map_err(context)?;
        f.sync_all().map_err(io_err(&tmp))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io_err(path))?;
        sync_parent(path);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Fsyncs the directory holding `path` so that a rename survives a crash (best effort).
pub(crate) fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

fn open(path: &Path) -> Result<File> {
    if path.is_dir() {
        return Err(DbError::Corrupt { path: path.to_path_buf(), reason: "is a directory".into() });
    }
    File::open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => DbError::NotFound { path: path.to_path_buf() },
        _ => io_err(path)(e),
    })
}

fn corrupt(path: &Path, reason: impl std::fmt::Display) -> DbError {
    DbError::Corrupt { path: path.to_path_buf(), reason: reason.to_string().replace('\n', " ") }
}

/// Panics inside the Parquet decoder while [`guarded`] runs: counted so that the panic hook
/// stays quiet about them (they become [`DbError::Corrupt`]).
static GUARDED_READS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Runs a read of `path`, turning a panic of the Parquet decoder (a damaged file can make it
/// assert) into [`DbError::Corrupt`]. The panic hook keeps quiet about panics raised in the
/// decoder's code while such a read runs; every other panic is reported as before.
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    use std::sync::atomic::Ordering::SeqCst;
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_decoder = info.location().is_some_and(|l| l.file().contains("parquet"));
            if !(in_decoder && GUARDED_READS.load(SeqCst) > 0) {
                previous(info);
            }
        }));
    });
    GUARDED_READS.fetch_add(1, SeqCst);
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED_READS.fetch_sub(1, SeqCst);
    match out {
        Ok(r) => r,
        Err(p) => {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned());
            Err(corrupt(path, format!("the Parquet decoder failed ({})", msg.unwrap_or_else(|| "no message".into()))))
        }
    }
}

fn reader(path: &Path) -> Result<SerializedFileReader<File>> {
    let f = open(path)?;
    guarded(path, || SerializedFileReader::new(f).map_err(|e| corrupt(path, e)))
}

fn reader_metadata(path: &Path, reader: &SerializedFileReader<File>) -> Result<Metadata> {
    let kv: Vec<(String, Option<String>)> =
        reader.metadata().file_metadata().key_value_metadata().iter().flat_map(|v| v.iter()).map(|k| (k.key.clone(), k.value.clone())).collect();
    Metadata::from_key_values(path, &kv)
}

/// Reads only the metadata of a file.
pub fn read_metadata(path: &Path) -> Result<Metadata> {
    reader_metadata(path, &reader(path)?)
}

/// Reads a database, shard or part: its metadata, then its columns (checked against the
/// schema), then its rows.
pub fn read(path: &Path) -> Result<Database> {
    let r = reader(path)?;
    let meta = reader_metadata(path, &r)?;
    let rows = guarded(path, || {
        schema::read_rows(&r).map_err(|e| match e {
            schema::ReadError::Foreign(reason) => DbError::Foreign { path: path.to_path_buf(), reason },
            schema::ReadError::Corrupt(reason) => corrupt(path, reason),
        })
    })?;
    Ok(Database { path: path.to_path_buf(), meta, rows })
}
