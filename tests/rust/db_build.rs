//! The build driver on small configs: determinism across thread counts, resume, shards and
//! merge, refusals, and validation of what it built.

use moonhop_db::build::{BuildOptions, BuildSummary, build, merge, part_path, parts_dir};
use moonhop_db::config::{BuildConfig, Shard};
use moonhop_db::io::{self, FileKind};
use moonhop_db::schema::rows_identical;
use moonhop_db::{DbError, validate};
use moonhop_families::Status;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("moonhop-db-build").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One work item: v∞ 1.2 km/s outward, TOF ≤ 60 d, one seed scan at theta0 = 0 (~2 s).
fn one_item() -> BuildConfig {
    BuildConfig {
        vinf_kms: vec![1.2],
        departures: vec!["o".into()],
        max_tof_days: 60.0,
        seed_theta0_deg: vec![0.0],
        mirror_seeds: false,
        ..BuildConfig::default()
    }
}

/// Two work items (both departures), TOF ≤ 40 d.
fn two_items() -> BuildConfig {
    BuildConfig { departures: vec!["i".into(), "o".into()], max_tof_days: 40.0, ..one_item() }
}

fn opts(threads: usize) -> BuildOptions {
    BuildOptions { threads, ..BuildOptions::default() }
}

fn run(cfg: &BuildConfig, out: &Path, o: &BuildOptions) -> BuildSummary {
    build(cfg, out, o).unwrap_or_else(|e| panic!("build {}: {e}", out.display()))
}

#[test]
fn regress_one_and_two_threads_build_identical_databases() {
    let d = scratch("determinism");
    let cfg = one_item();
    let (a, b) = (d.join("t1.parquet"), d.join("t2.parquet"));
    let sa = run(&cfg, &a, &opts(1));
    let sb = run(&cfg, &b, &opts(2));
    assert!(sa.info.rows > 50, "{} rows", sa.info.rows);
    assert_eq!(sa.info.clone().with_path(&b), sb.info);
    assert!(rows_identical(&io::read(&a).unwrap().rows, &io::read(&b).unwrap().rows));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "files differ byte-wise");
    // The parts directory is gone after a build without keep_parts.
    assert!(!parts_dir(&a).exists());
}

trait WithPath {
    fn with_path(self, p: &Path) -> Self;
}

impl WithPath for moonhop_db::Info {
    fn with_path(mut self, p: &Path) -> Self {
        self.path = p.display().to_string();
        self
    }
}

#[test]
fn regress_a_resumed_build_recomputes_only_missing_items() {
    let d = scratch("resume");
    let cfg = two_items();
    let out = d.join("db.parquet");
    let keep = BuildOptions { keep_parts: true, ..opts(2) };
    let s1 = run(&cfg, &out, &keep);
    assert_eq!((s1.items_computed, s1.items_reused, s1.items_total), (2, 0, 2));
    let first = std::fs::read(&out).unwrap();
    let part0 = std::fs::read(part_path(&parts_dir(&out), 0)).unwrap();
    // Same config, output present: nothing to do.
    let s2 = run(&cfg, &out, &keep);
    assert!(s2.up_to_date);
    assert_eq!(s2.items_computed, 0);
    // Lose the output and one part (as if killed before the end): only that item is computed.
    std::fs::remove_file(&out).unwrap();
    std::fs::remove_file(part_path(&parts_dir(&out), 1)).unwrap();
    // A temporary left by a killed writer is ignored and cleaned up.
    std::fs::write(parts_dir(&out).join("item-1.parquet.tmp-999999"), b"partial").unwrap();
    let s3 = run(&cfg, &out, &opts(2));
    assert_eq!((s3.items_computed, s3.items_reused), (1, 1));
    assert_eq!(std::fs::read(&out).unwrap(), first, "resumed build differs");
    assert!(!parts_dir(&out).exists());
    // Item 0's part was reused as it was; its metadata says so.
    let m = io::read_metadata(&out).unwrap();
    assert_eq!((m.kind, m.items.clone()), (FileKind::Database, vec![0, 1]));
    assert!(!part0.is_empty());
}

#[test]
fn regress_shards_merged_equal_the_full_build() {
    let d = scratch("shards");
    let cfg = two_items();
    let full = d.join("full.parquet");
    run(&cfg, &full, &opts(2));
    let (s1, s2) = (d.join("s1.parquet"), d.join("s2.parquet"));
    let r1 = run(&cfg, &s1, &BuildOptions { shard: Some(Shard { k: 1, n: 2 }), ..opts(2) });
    let r2 = run(&cfg, &s2, &BuildOptions { shard: Some(Shard { k: 2, n: 2 }), ..opts(2) });
    assert_eq!((r1.items_total, r2.items_total), (1, 1));
    let m1 = io::read_metadata(&s1).unwrap();
    assert_eq!((m1.kind, m1.shard, m1.items), (FileKind::Shard, Some(Shard { k: 1, n: 2 }), vec![0]));
    let merged = d.join("merged.parquet");
    let info = merge(&merged, &[s2.clone(), s1.clone()]).unwrap();
    assert_eq!(info.rows, r1.info.rows + r2.info.rows);
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(&full).unwrap(), "merged differs from full build");
    // Refusals: overlap, incomplete, output among the inputs.
    assert!(matches!(merge(&d.join("m2.parquet"), &[s1.clone(), s1.clone(), s2.clone()]), Err(DbError::Merge { .. })));
    match merge(&d.join("m3.parquet"), std::slice::from_ref(&s1)) {
        Err(DbError::Merge { reason }) => assert!(reason.contains("incomplete"), "{reason}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(merge(&s1, &[s1.clone(), s2.clone()]), Err(DbError::Merge { .. })));
    assert!(matches!(merge(&d.join("m4.parquet"), &[]), Err(DbError::Merge { .. })));
    assert!(!d.join("m2.parquet").exists() && !d.join("m3.parquet").exists());
    // A shard spec beyond the item count is refused.
    assert!(matches!(
        build(&cfg, &d.join("s3.parquet"), &BuildOptions { shard: Some(Shard { k: 3, n: 3 }), ..opts(1) }),
        Err(DbError::InvalidArgument { name: "--shard", .. })
    ));
}

/// Very small configs (TOF ≤ 25 d) for the refusal tests.
fn quick(tof: f64) -> BuildConfig {
    BuildConfig { departures: vec!["i".into(), "o".into()], max_tof_days: tof, lat_step_deg: 0.2, ..one_item() }
}

#[test]
fn merge_refuses_shards_of_different_configs() {
    let d = scratch("merge-mismatch");
    let (a, b) = (quick(25.0), quick(20.0));
    let (s1, s2) = (d.join("a1.parquet"), d.join("b2.parquet"));
    run(&a, &s1, &BuildOptions { shard: Some(Shard { k: 1, n: 2 }), ..opts(1) });
    run(&b, &s2, &BuildOptions { shard: Some(Shard { k: 2, n: 2 }), ..opts(1) });
    match merge(&d.join("m.parquet"), &[s1, s2]) {
        Err(e @ DbError::Merge { .. }) => assert!(e.to_string().contains("config"), "{e}"),
        other => panic!("{other:?}"),
    }
    assert!(!d.join("m.parquet").exists());
}

#[test]
fn a_different_config_is_refused_without_force() {
    let d = scratch("force");
    let (a, b) = (quick(25.0), quick(20.0));
    let out = d.join("db.parquet");
    run(&a, &out, &BuildOptions { keep_parts: true, ..opts(1) });
    let before = std::fs::read(&out).unwrap();
    match build(&b, &out, &opts(1)) {
        Err(DbError::ConfigMismatch { found, expected, .. }) => {
            assert_eq!((found, expected), (a.hash(), b.hash()));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(std::fs::read(&out).unwrap(), before, "output damaged by a refused build");
    // The parts directory of another config is refused too.
    std::fs::remove_file(&out).unwrap();
    assert!(matches!(build(&b, &out, &opts(1)), Err(DbError::ConfigMismatch { .. })));
    // With force, the other config's parts are discarded and the output replaced.
    let s = run(&b, &out, &BuildOptions { force: true, ..opts(1) });
    assert_eq!(s.items_computed, 2);
    assert_eq!(io::read_metadata(&out).unwrap().config_hash, b.hash());
    // An output that is not a database is refused without force.
    let junk = d.join("junk.parquet");
    std::fs::write(&junk, b"precious").unwrap();
    assert!(matches!(build(&a, &junk, &opts(1)), Err(DbError::InvalidArgument { name: "--out", .. })));
    assert_eq!(std::fs::read(&junk).unwrap(), b"precious");
    // A missing output directory is an error before any work.
    assert!(matches!(build(&a, &d.join("no/such/dir/db.parquet"), &opts(1)), Err(DbError::NotFound { .. })));
}

#[test]
fn max_revs_drops_long_rows_and_validate_passes_on_a_build() {
    let d = scratch("maxrevs");
    let mut cfg = quick(25.0);
    cfg.max_tof_days = 60.0;
    let all = d.join("all.parquet");
    run(&cfg, &all, &opts(2));
    cfg.max_revs = Some(0);
    let few = d.join("few.parquet");
    run(&cfg, &few, &opts(2));
    let all = io::read(&all).unwrap();
    let few = io::read(&few).unwrap();
    assert!(all.rows.iter().any(|t| t.revs > 0));
    assert!(few.rows.iter().all(|t| t.revs == 0));
    assert_eq!(few.rows.len(), all.rows.iter().filter(|t| t.revs == 0).count());
    // Branch ids follow the work item: item * 1_000_000 + k.
    for t in &all.rows {
        let item = t.branch_id / 1_000_000;
        assert_eq!(item, if t.departure == moonhop_core::Subscript::Inward { 0 } else { 1 });
    }
    // Re-propagation at a tighter tolerance: every converged row still meets the Moon.
    let r = validate::validate(&all, 2).unwrap();
    assert!(r.passed, "{}", r.to_text());
    assert_eq!(r.checked, all.rows.len());
    let m = r.miss_km.unwrap();
    assert!(m.median <= m.q99 && m.q99 <= m.max && m.max <= cfg.miss_tol_km);
    assert!(r.jacobi_drift_km2_s2.unwrap().max < 1e-6);
    assert!(r.rtol <= 1e-14);
    // A row that does not meet the Moon fails validation.
    let mut bad = all.clone();
    let i = bad.rows.iter().position(|t| t.status == Status::Converged).unwrap();
    bad.rows[i].tof_days += 0.01;
    let r = validate::validate(&bad, 1).unwrap();
    assert!(!r.passed);
    assert_eq!(r.over_tolerance, 1);
    // Info: coverage within [0, 360] per family, rows add up.
    let info = moonhop_db::info::info(&all);
    assert_eq!(info.table.iter().map(|f| f.rows).sum::<usize>(), all.rows.len());
    assert!(info.table.iter().all(|f| (0.0..=360.0).contains(&f.theta0_coverage_deg)));
    assert!(info.table.iter().all(|f| f.tof_min_days <= f.tof_max_days && f.tof_max_days <= 60.0 * 1.02));
}

#[test]
fn regress_a_second_build_of_a_locked_output_is_refused() {
    use moonhop_db::build::{OutputLock, lock_path};
    let d = scratch("lock");
    let out = d.join("db.parquet");
    let held = OutputLock::acquire(&out).unwrap();
    // A second lock of the same output, also from this process, is refused at once.
    assert!(matches!(OutputLock::acquire(&out), Err(DbError::Locked { .. })));
    let e = build(&quick(10.0), &out, &opts(1)).unwrap_err();
    assert!(matches!(e, DbError::Locked { .. }), "{e}");
    assert!(!e.is_input_error());
    assert!(e.to_string().contains("another moonhop build is writing it"), "{e}");
    assert!(!out.exists() && !parts_dir(&out).exists());
    drop(held);
    assert!(!lock_path(&out).exists(), "the lock file is removed with the lock");
    run(&quick(10.0), &out, &opts(1));
    assert!(!lock_path(&out).exists());
}

#[test]
fn regress_an_output_that_names_no_file_is_refused_before_any_work() {
    // `--out ''` used to compute every item and then fail to rename the result.
    for out in ["", ".", "/"] {
        let e = build(&quick(10.0), Path::new(out), &opts(1)).unwrap_err();
        assert!(matches!(e, DbError::InvalidArgument { name: "--out", .. }), "{out:?}: {e}");
    }
    let d = scratch("out-is-a-dir");
    let e = build(&quick(10.0), &d, &opts(1)).unwrap_err();
    assert!(matches!(e, DbError::InvalidArgument { name: "--out", .. }), "{e}");
}
