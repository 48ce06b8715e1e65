//! The build driver: work items, resumable parts, shards and merging.
//!
//! Flow: `build` → validate the config → check `out` and `<out>.parts/` against the config hash
//! → compute every work item of this shard without a valid part (in parallel, each written
//! atomically to `<out>.parts/item-<id>.parquet` as soon as it is done) → read all parts of the
//! shard in id order → sort → write `out` atomically. A build killed at any point resumes on
//! re-run: finished parts are reused, only missing items are computed.
//!
//! A build (and a merge) holds an exclusive lock on `<out>.lock` from its first look at `out`
//! to its last write: a second build of the same `out` refuses at once ([`DbError::Locked`])
//! instead of racing the first over its parts. The lock is `flock(2)`, which the kernel
//! releases when its process dies, so a killed build never leaves a stale lock behind.

use crate::config::{BRANCH_ID_STRIDE, BuildConfig, Shard, WorkItem};
use crate::error::{DbError, Result, io_err};
use crate::info::{self, Info};
use crate::io::{self, FileKind, Metadata};
use crate::schema::sort_rows;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use moonhop_families::Transfer;
use moonhop_families::continuation::build_level_in;
use moonhop_families::rounds::{Rounds, Task};
use std::collections::BTreeSet;
use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run a build.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BuildOptions {
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Build only this shard's items.
    pub shard: Option<Shard>,
    /// Replace an output, and discard parts, that belong to a different config.
    pub force: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Keep `<out>.parts/` after the output is written (it is removed otherwise).
    pub keep_parts: bool,
}

/// What a build did.
#[derive(Debug, Clone)]
pub struct BuildSummary {
    /// The file written (or found up to date).
    pub out: PathBuf,
    /// Work items of this shard.
    pub items_total: usize,
    /// Items computed by this run.
    pub items_computed: usize,
    /// Items taken from parts of an earlier run.
    pub items_reused: usize,
    /// True when `out` already held this build and nothing was done.
    pub up_to_date: bool,
    /// Wall time of this run, s.
    pub wall_s: f64,
    /// Contents of the output.
    pub info: Info,
}

/// The parts directory of an output: `<out>.parts`.
pub fn parts_dir(out: &Path) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    out.with_file_name(format!("{name}.parts"))
}

/// The part file of work item `id`.
pub fn part_path(dir: &Path, id: u64) -> PathBuf {
    dir.join(format!("item-{id}.parquet"))
}

/// The lock file of an output: `<out>.lock`.
pub fn lock_path(out: &Path) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    out.with_file_name(format!("{name}.lock"))
}

/// The exclusive lock of a build on its output, released (and its file removed) on drop.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    // Held open: closing it (or the death of the process) releases the lock.
    _file: File,
}

impl OutputLock {
    /// Takes the lock of `out`, or fails with [`DbError::Locked`] when another process holds it.
    pub fn acquire(out: &Path) -> Result<Self> {
        let path = lock_path(out);
        loop {
            let file = OpenOptions::new().create(true).truncate(false).write(true).open(&path).map_err(io_err(&path))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => return Err(DbError::Locked { out: out.to_path_buf(), lock: path }),
                Err(TryLockError::Error(e)) => return Err(io_err(&path)(e)),
            }
            // The previous holder removes the file when it is done: the lock is ours only if
            // the path still names the file we locked (else another process may lock a new one).
            if same_file(&file, &path) {
                return Ok(Self { path, _file: file });
            }
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still held, so that no one locks a file that is about to go away.
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// Checks that `out` can name the output file: not empty, not a directory.
fn check_out_path(out: &Path) -> Result<()> {
    let bad = |reason: &str| DbError::InvalidArgument { name: "--out", value: out.display().to_string(), reason: reason.into() };
    if out.as_os_str().is_empty() || out.file_name().is_none() {
        return Err(bad("must name a file"));
    }
    if out.is_dir() {
        return Err(bad("is a directory"));
    }
    Ok(())
}

/// Removes the temporaries of `out` (`<out>.tmp-<pid>`) that killed writers left behind (call
/// with the lock held, so that none of them is being written).
fn remove_stale_temporaries(out: &Path) {
    let (Some(name), Some(dir)) = (out.file_name(), out.parent()) else { return };
    let prefix = format!("{}.tmp-", name.to_string_lossy());
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn part_id(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("item-")?.strip_suffix(".parquet")?.parse().ok()
}

/// Computes the rows of one work item: every branch of the level, branch ids
/// `id * 1_000_000 + k`, rows with more than `max_revs` revolutions dropped, sorted.
pub fn compute_item(config: &BuildConfig, item: &WorkItem) -> Result<Vec<Transfer>> {
    let r = Rounds::new(config.engine(), config.tolerances());
    r.block_on(compute_item_in(&r, config, item))
}

/// [`compute_item`] as a task of [`Rounds`], so that the work items of a build advance together
/// (their propagations share the rounds' batches).
pub async fn compute_item_in(r: &Rounds, config: &BuildConfig, item: &WorkItem) -> Result<Vec<Transfer>> {
    let level = config.level_config();
    let branches = build_level_in(r, item.vinf_kms, item.departure, &level, item.id * BRANCH_ID_STRIDE).await?;
    let mut rows: Vec<Transfer> = branches
        .into_iter()
        .flat_map(|b| b.members)
        .filter(|t| moonhop_families::SolveFilter { keep_impacts: true, max_revs: config.max_revs }.keeps(t))
        .collect();
    sort_rows(&mut rows);
    Ok(rows)
}

/// Work items under way at once per thread of a build: enough that each round of propagations
/// fills the integrator's lanes, few enough that a long build saves its items one after another.
pub const ITEMS_UNDER_WAY_PER_THREAD: usize = 3;

/// Most worker threads a build or a validation accepts.
pub use moonhop_families::threads::MAX_THREADS;

/// A pool of `threads` workers (0: one per core), at most [`MAX_THREADS`].
pub(crate) fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    use moonhop_families::threads::PoolError;
    moonhop_families::threads::pool(threads, "moonhop-build").map_err(|e| match e {
        PoolError::TooMany { .. } => {
            DbError::InvalidArgument { name: "--threads", value: threads.to_string(), reason: e.to_string() }
        }
        PoolError::Spawn { .. } => DbError::Table(e.to_string()),
    })
}

/// What an existing output file means for a build: the rules of `moonhop build`, public so
/// that `moonhop.build_plan` (Python) reports them without building.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputStatus {
    /// No file there.
    Absent,
    /// The file already holds this very build (same config hash, kind, shard and items).
    UpToDate,
    /// A file that `force` replaces.
    Replace,
}

impl OutputStatus {
    /// `absent`, `up_to_date` or `replace`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Absent => "absent",
            Self::UpToDate => "up_to_date",
            Self::Replace => "replace",
        }
    }
}

/// Is `meta` the output of this build (same config, kind, shard and items)?
fn is_this_output(meta: &Metadata, hash: &str, shard: Option<Shard>, ids: &[u64]) -> bool {
    let shard = shard.filter(|s| s.n > 1);
    let kind = if shard.is_some() { FileKind::Shard } else { FileKind::Database };
    meta.config_hash == hash && meta.kind == kind && meta.shard == shard && meta.items == ids
}

/// What the existing `out` means for the build of `config` (or of its `shard`): up to date,
/// absent, or replaced (`force`); without `force`, a file of another config, of other items or
/// that is not a moonhop database is refused.
pub fn output_status(config: &BuildConfig, out: &Path, shard: Option<Shard>, force: bool) -> Result<OutputStatus> {
    let ids: Vec<u64> =
        config.work_items().into_iter().filter(|it| shard.is_none_or(|s| s.owns(it.id))).map(|it| it.id).collect();
    check_output(out, &config.hash(), shard, &ids, force)
}

/// [`output_status`] for the work items `ids` of a config of hash `hash`.
fn check_output(out: &Path, hash: &str, shard: Option<Shard>, ids: &[u64], force: bool) -> Result<OutputStatus> {
    if !out.exists() {
        return Ok(OutputStatus::Absent);
    }
    match io::read_metadata(out) {
        Ok(meta) if is_this_output(&meta, hash, shard, ids) && !force => Ok(OutputStatus::UpToDate),
        Ok(_) if force => Ok(OutputStatus::Replace),
        Ok(meta) if meta.config_hash != hash => {
            Err(DbError::ConfigMismatch { path: out.to_path_buf(), found: meta.config_hash, expected: hash.to_string() })
        }
        Ok(meta) => Err(DbError::InvalidArgument {
            name: "--out",
            value: out.display().to_string(),
            reason: format!(
                "exists with this config but holds {} (items {:?}); use --force to replace it",
                meta.shard.map(|s| format!("shard {s}")).unwrap_or_else(|| format!("a {}", meta.kind.as_str())),
                meta.items
            ),
        }),
        Err(_) if force => Ok(OutputStatus::Replace),
        Err(e) => Err(DbError::InvalidArgument {
            name: "--out",
            value: out.display().to_string(),
            reason: format!("exists and is not a moonhop database ({e}); use --force to replace it"),
        }),
    }
}

/// Scans the parts directory: returns the ids with a valid part of this config; removes stale
/// temporaries, and (with `force`) parts of other configs.
fn scan_parts(dir: &Path, hash: &str, force: bool) -> Result<BTreeSet<u64>> {
    let mut ok = BTreeSet::new();
    if !dir.exists() {
        return Ok(ok);
    }
    if !dir.is_dir() {
        return Err(DbError::InvalidArgument { name: "--out", value: dir.display().to_string(), reason: "exists and is not a directory".into() });
    }
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(io_err(dir))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.contains(".tmp-") {
            // A write that never finished (the writer was killed).
            let _ = std::fs::remove_file(&p);
            continue;
        }
        let Some(id) = part_id(&p) else { continue };
        match io::read_metadata(&p) {
            Ok(meta) if meta.config_hash == hash && meta.kind == FileKind::Part && meta.items == [id] => {
                ok.insert(id);
            }
            Ok(meta) if !force && meta.config_hash != hash => {
                return Err(DbError::ConfigMismatch { path: dir.to_path_buf(), found: meta.config_hash, expected: hash.to_string() });
            }
            // Unreadable or foreign parts, or other configs under --force: recompute.
            _ => {
                std::fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
    }
    Ok(ok)
}

fn progress_bar(n: usize, visible: bool) -> ProgressBar {
    let target = if visible { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
    let pb = ProgressBar::with_draw_target(Some(n as u64), target);
    if let Ok(style) = ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} work items {msg}") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb
}

/// Builds the database of `config` (or one shard of it) into `out`. See the module docs.
pub fn build(config: &BuildConfig, out: &Path, opts: &BuildOptions) -> Result<BuildSummary> {
    let start = Instant::now();
    config.validate()?;
    let hash = config.hash();
    let items: Vec<WorkItem> =
        config.work_items().into_iter().filter(|it| opts.shard.is_none_or(|s| s.owns(it.id))).collect();
    let ids: Vec<u64> = items.iter().map(|it| it.id).collect();
    if items.is_empty() {
        return Err(DbError::InvalidArgument {
            name: "--shard",
            value: opts.shard.map(|s| s.to_string()).unwrap_or_default(),
            reason: format!("this config has only {} work items", config.work_items().len()),
        });
    }
    check_out_path(out)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            return Err(DbError::NotFound { path: parent.to_path_buf() });
        }
    }
    let _lock = OutputLock::acquire(out)?;
    remove_stale_temporaries(out);
    let shard = opts.shard.filter(|s| s.n > 1);
    if check_output(out, &hash, shard, &ids, opts.force)? == OutputStatus::UpToDate {
        let db = io::read(out)?;
        if !opts.keep_parts {
            // Parts left by a build killed between writing `out` and removing them.
            let dir = parts_dir(out);
            for id in &ids {
                let _ = std::fs::remove_file(part_path(&dir, *id));
            }
            let _ = std::fs::remove_dir(&dir);
        }
        return Ok(BuildSummary {
            out: out.to_path_buf(),
            items_total: items.len(),
            items_computed: 0,
            items_reused: items.len(),
            up_to_date: true,
            wall_s: start.elapsed().as_secs_f64(),
            info: info::info(&db),
        });
    }
    let dir = parts_dir(out);
    let done = scan_parts(&dir, &hash, opts.force)?;
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let todo: Vec<&WorkItem> = items.iter().filter(|it| !done.contains(&it.id)).collect();
    let reused = items.len() - todo.len();

    let pb = progress_bar(items.len(), opts.progress);
    pb.inc(reused as u64);
    // Items advance in the same rounds, at most `ITEMS_UNDER_WAY_PER_THREAD` per thread at once;
    // each part is written as its item finishes, so a killed build keeps the items it finished.
    let mut results: Vec<Result<()>> = Vec::with_capacity(todo.len());
    pool(opts.threads)?.install(|| {
        let r = Rounds::new(config.engine(), config.tolerances());
        let tasks: Vec<Task<'_, Result<Vec<Transfer>>>> =
            todo.iter().map(|item| Box::pin(compute_item_in(&r, config, item)) as Task<'_, _>).collect();
        let under_way = ITEMS_UNDER_WAY_PER_THREAD * rayon::current_num_threads().max(1);
        r.run_at_most(tasks, under_way, |k, rows| {
            let item = todo[k];
            results.push(rows.and_then(|rows| {
                let meta = Metadata::new(config, FileKind::Part, vec![item.id], None);
                io::write(&part_path(&dir, item.id), &rows, &meta)?;
                pb.inc(1);
                Ok(())
            }));
        });
    });
    pb.finish_and_clear();
    results.into_iter().collect::<Result<Vec<()>>>()?;

    let mut rows = Vec::new();
    for id in &ids {
        let part = io::read(&part_path(&dir, *id))?;
        rows.extend(part.rows);
    }
    sort_rows(&mut rows);
    let kind = if shard.is_some() { FileKind::Shard } else { FileKind::Database };
    let meta = Metadata::new(config, kind, ids.clone(), shard);
    io::write(out, &rows, &meta)?;
    if !opts.keep_parts {
        for id in &ids {
            let _ = std::fs::remove_file(part_path(&dir, *id));
        }
        let _ = std::fs::remove_dir(&dir);
    }
    let db = io::Database { path: out.to_path_buf(), meta, rows };
    Ok(BuildSummary {
        out: out.to_path_buf(),
        items_total: items.len(),
        items_computed: todo.len(),
        items_reused: reused,
        up_to_date: false,
        wall_s: start.elapsed().as_secs_f64(),
        info: info::info(&db),
    })
}

/// Combines shard files of one build into the full database at `out`. Refuses shards of
/// different configs, shards that overlap, and an incomplete set.
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<Info> {
    let merr = |reason: String| DbError::Merge { reason };
    if shards.is_empty() {
        return Err(merr("no shard files given".into()));
    }
    check_out_path(out)?;
    let _lock = OutputLock::acquire(out)?;
    remove_stale_temporaries(out);
    let mut dbs = Vec::with_capacity(shards.len());
    for p in shards {
        if out.exists() && p.canonicalize().ok() == out.canonicalize().ok() {
            return Err(merr(format!("output {} is also an input", out.display())));
        }
        dbs.push(io::read(p)?);
    }
    let first = &dbs[0];
    let mut owner: std::collections::BTreeMap<u64, &Path> = Default::default();
    for db in &dbs {
        if db.meta.config_hash != first.meta.config_hash {
            return Err(merr(format!(
                "{} was built with config {} but {} with config {}",
                db.path.display(),
                &db.meta.config_hash[..12.min(db.meta.config_hash.len())],
                first.path.display(),
                &first.meta.config_hash[..12.min(first.meta.config_hash.len())]
            )));
        }
        for id in &db.meta.items {
            if let Some(other) = owner.insert(*id, &db.path) {
                return Err(merr(format!("work item {id} is in both {} and {}", other.display(), db.path.display())));
            }
        }
    }
    let config = first.meta.config.clone();
    let first_hash = first.meta.config_hash.clone();
    let all: Vec<u64> = config.work_items().iter().map(|it| it.id).collect();
    let missing: Vec<u64> = all.iter().copied().filter(|id| !owner.contains_key(id)).collect();
    if !missing.is_empty() {
        return Err(merr(format!("incomplete: work items {missing:?} of {} are in none of the shards", all.len())));
    }
    if let Some(extra) = owner.keys().find(|id| !all.contains(id)) {
        return Err(merr(format!("work item {extra} is not an item of the shards' config")));
    }
    if out.exists() {
        match io::read_metadata(out) {
            Ok(m) if m.config_hash == first_hash => {}
            Ok(m) => {
                return Err(DbError::ConfigMismatch { path: out.to_path_buf(), found: m.config_hash, expected: first_hash });
            }
            Err(e) => return Err(merr(format!("{} exists and is not a moonhop database ({e})", out.display()))),
        }
    }
    drop(owner);
    let mut rows: Vec<Transfer> = dbs.into_iter().flat_map(|d| d.rows).collect();
    sort_rows(&mut rows);
    let meta = Metadata::new(&config, FileKind::Database, all, None);
    io::write(out, &rows, &meta)?;
    Ok(info::info(&io::Database { path: out.to_path_buf(), meta, rows }))
}
