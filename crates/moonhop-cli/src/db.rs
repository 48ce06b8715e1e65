//! `moonhop build | merge | info | query | validate`: the family database (crate `moonhop-db`).

use crate::error::InputError;
use anyhow::{Context, bail};
use moonhop_core::Subscript;
use moonhop_db::query::{self, Query};
use moonhop_db::{BuildConfig, BuildOptions, Shard, schema};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

/// Where `moonhop build` writes without `--out`.
pub const DEFAULT_OUT: &str = "data/moonhop-default.parquet";

/// Arguments of `moonhop build`.
#[derive(Debug, Clone, clap::Args)]
pub struct BuildArgs {
    /// Build configuration (TOML); default: the built-in config, identical to
    /// data/default-build.toml.
    #[arg(long, value_name = "FILE", allow_hyphen_values = true)]
    pub config: Option<PathBuf>,
    /// Output database (Parquet); its directory is created if it does not exist. Finished work
    /// items are kept in OUT.parts/ until the end, so an interrupted build resumes where it
    /// stopped.
    #[arg(long, value_name = "PATH", default_value = DEFAULT_OUT, allow_hyphen_values = true)]
    pub out: PathBuf,
    /// Worker threads [default: one per core].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Build only work items with id % N == K-1 into a shard file (combine with `moonhop merge`).
    #[arg(long, value_name = "K/N", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// Replace an output (and discard parts) built with a different config.
    #[arg(long)]
    pub force: bool,
    /// Keep OUT.parts/ after the output is written.
    #[arg(long)]
    pub keep_parts: bool,
}

/// Arguments of `moonhop merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// Output database.
    pub out: PathBuf,
    /// Shard files of one build (every shard exactly once).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
}

/// Arguments of `moonhop info`.
#[derive(Debug, Clone, clap::Args)]
pub struct InfoArgs {
    /// Database file.
    pub db: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `moonhop query`.
#[derive(Debug, Clone, clap::Args)]
pub struct QueryArgs {
    /// Database file.
    pub db: PathBuf,
    /// Family name pattern, matched against the whole name: a glob (`Doo`, `*oo`, `B?io`,
    /// `[BC]Doo`), or a regular expression when it starts with `re:` or holds one of
    /// ^$.+()|{}\ (`re:B+ii`, `re:.*Do.*`). Repeat the flag for a list (any of them matches).
    #[arg(long, value_name = "PATTERN", allow_hyphen_values = true)]
    pub family: Vec<String>,
    /// Departure v-infinity level, km/s, in (0, 5] (matched within 1e-9).
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub vinf_kms: Option<f64>,
    /// theta0 range LO:HI, degrees (either end may be empty; the ends are taken mod 360 and
    /// LO > HI wraps through 0, e.g. 350:10; a range of 360 or more is the whole circle).
    #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
    pub theta0_deg: Option<String>,
    /// Time-of-flight range LO:HI, days, 0 <= LO <= HI (either end may be empty).
    #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
    pub tof_days: Option<String>,
    /// Departure subscript: i or o.
    #[arg(long, value_name = "i|o", allow_hyphen_values = true)]
    pub departure: Option<String>,
    /// Arrival subscript: i or o.
    #[arg(long, value_name = "i|o", allow_hyphen_values = true)]
    pub arrival: Option<String>,
    /// Row status: converged, max_iterations, singular, integration_failed, earth_impact or
    /// out_of_range (the `status` column), or `all` for every row.
    #[arg(long, value_name = "STATUS", default_value = query::DEFAULT_STATUS_NAME, allow_hyphen_values = true)]
    pub status: String,
    /// Print a JSON envelope instead of a table: signature, schema_version, model, config_hash,
    /// count, fields (name, type, unit) and data (one array per row, in field order).
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `moonhop validate`.
#[derive(Debug, Clone, clap::Args)]
pub struct ValidateArgs {
    /// Database file.
    pub db: PathBuf,
    /// Worker threads [default: one per core].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

fn threads(n: Option<usize>) -> anyhow::Result<usize> {
    match n {
        Some(n) if n == 0 || n > moonhop_db::build::MAX_THREADS => {
            Err(InputError::new("--threads", n, format!("must lie in [1, {}]", moonhop_db::build::MAX_THREADS)).into())
        }
        Some(n) => Ok(n),
        None => Ok(0),
    }
}

pub(crate) fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        // A closed pipe (`| head`) is not an error of ours.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to stdout"),
    }
}

/// `moonhop build`.
pub fn run_build(args: &BuildArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => BuildConfig::from_file(p).context("invalid --config")?,
        None => BuildConfig::default(),
    };
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let opts = BuildOptions {
        threads: threads(args.threads)?,
        shard,
        force: args.force,
        progress: std::io::stderr().is_terminal(),
        keep_parts: args.keep_parts,
    };
    config.validate()?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating the output directory {}", dir.display()))?;
    }
    let s = moonhop_db::build(&config, &args.out, &opts)?;
    let i = &s.info;
    let levels: Vec<String> = i.vinf_levels_kms.iter().map(|v| v.to_string()).collect();
    let what = if s.up_to_date { "up to date" } else { "wrote" };
    print(&format!(
        "{what} {}: {} rows ({} converged), {} families, {} branches, v-infinity levels [{}] km/s\n\
         theta0 coverage: {:.1} deg summed over {} (family, level) pairs, {} full circles\n\
         work items: {} computed, {} reused of {}; wall time {:.1} s\n",
        s.out.display(),
        i.rows,
        i.converged,
        i.families,
        i.branches,
        levels.join(", "),
        i.theta0_coverage_total_deg,
        i.table.len(),
        i.full_circle,
        s.items_computed,
        s.items_reused,
        s.items_total,
        s.wall_s
    ))
}

/// `moonhop merge`.
pub fn run_merge(args: &MergeArgs) -> anyhow::Result<()> {
    let i = moonhop_db::merge(&args.out, &args.shards)?;
    print(&format!(
        "wrote {}: {} rows, {} families from {} shards\n",
        args.out.display(),
        i.rows,
        i.families,
        args.shards.len()
    ))
}

/// `moonhop info`.
pub fn run_info(args: &InfoArgs) -> anyhow::Result<()> {
    let db = moonhop_db::read(&args.db)?;
    let info = moonhop_db::info::info(&db);
    if args.json { print(&(serde_json::to_string_pretty(&info)? + "\n")) } else { print(&info.to_table()) }
}

fn subscript(flag: &str, s: &Option<String>) -> anyhow::Result<Option<Subscript>> {
    s.as_deref().map(|v| Subscript::parse(v).with_context(|| format!("invalid {flag}"))).transpose()
}

/// `moonhop query`.
pub fn run_query(args: &QueryArgs) -> anyhow::Result<()> {
    let q = Query {
        family: if args.family.is_empty() { None } else { Some(query::family_patterns("--family", &args.family)?) },
        vinf_kms: args.vinf_kms,
        theta0_deg: args.theta0_deg.as_deref().map(|s| query::parse_range("--theta0-deg", s)).transpose()?,
        tof_days: args.tof_days.as_deref().map(|s| query::parse_range("--tof-days", s)).transpose()?,
        departure: subscript("--departure", &args.departure)?,
        arrival: subscript("--arrival", &args.arrival)?,
        status: query::status_filter("--status", &args.status)?,
    };
    q.validate()?;
    let db = moonhop_db::read(&args.db)?;
    let rows = q.apply(&db.rows);
    if rows.is_empty() {
        eprintln!("note: no rows of {} match the filters", args.db.display());
    }
    if args.json {
        let out = schema::envelope("moonhop query", Some(&db.meta.config_hash), &rows);
        print(&(serde_json::to_string(&out)? + "\n"))
    } else {
        print(&query::to_table(&rows))
    }
}

/// `moonhop validate`: fails (after printing the report) when a converged row misses by more
/// than the database's `miss_tol_km`.
pub fn run_validate(args: &ValidateArgs) -> anyhow::Result<()> {
    let db = moonhop_db::read(&args.db)?;
    let r = moonhop_db::validate::validate(&db, threads(args.threads)?)?;
    if args.json {
        print(&(serde_json::to_string_pretty(&r)? + "\n"))?;
    } else {
        print(&r.to_text())?;
    }
    if !r.passed {
        bail!(
            "validate: {} converged rows miss by more than {} km and {} rows failed to propagate",
            r.over_tolerance,
            r.miss_tol_km,
            r.propagation_failures
        );
    }
    Ok(())
}
