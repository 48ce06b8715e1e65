//! `moonhop sweep`: a launch window, the best chain that flies from each date of a range
//! (`moonhop_ephem::sweep`).

use std::io::IsTerminal;
use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use moonhop_chains::exact::Settings as ExactSettings;
use moonhop_chains::search::{Objective, SearchOptions};
use moonhop_chains::segments::BranchIndex;
use moonhop_core::Tolerances;
use moonhop_ephem::fly::Settings as FlySettings;
use moonhop_ephem::sweep::{COLUMNS, Row, dates, sweep};
use moonhop_ephem::time::{from_tdb_seconds, parse_tdb_seconds, to_utc_string};

use crate::chain::{bad, from_chain};
use crate::tables::rows_of;

/// Arguments of `moonhop sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The database (Parquet) whose legs make the chains.
    pub db: PathBuf,
    /// First date of the window (ISO 8601, UTC unless it names a time scale).
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub from: String,
    /// Last date of the window (the dates run from --from every --step-days up to it).
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub to: String,
    /// Days between two dates.
    #[arg(long, value_name = "DAYS", default_value_t = 1.0, allow_hyphen_values = true)]
    pub step_days: f64,
    /// Release v-infinity at each date, km/s.
    #[arg(long, value_name = "KMS", allow_hyphen_values = true)]
    pub vinf_kms: f64,
    /// Objectives, comma-separated: max_vinf (the best escape), min_vinf (the best capture),
    /// min_tof, min_dv.
    #[arg(long, value_name = "LIST", default_value = "max_vinf,min_vinf")]
    pub objectives: String,
    /// Most legs of a chain [default: 3 for max_vinf, 2 for min_vinf:
    /// moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS says why].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub max_legs: Option<usize>,
    /// Chains that must fly at a date before its best is chosen among them.
    #[arg(long, value_name = "N", default_value_t = 5, allow_hyphen_values = true)]
    pub top: usize,
    /// Most candidates flown at a date.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub max_tried: Option<usize>,
    /// Lowest flyby (and release) periapsis altitude, km.
    #[arg(long, value_name = "KM", default_value_t = 100.0, allow_hyphen_values = true)]
    pub min_alt_km: f64,
    /// DE421 kernel (default: $MOONHOP_EPHEMERIS, then skyfield-data's).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
    /// Also write the rows as CSV to this file.
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub csv: Option<PathBuf>,
    /// Print the rows as a JSON array instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let objectives: Vec<Objective> =
        args.objectives.split(',').map(|s| Objective::parse(s.trim()).map_err(|_| bad("--objectives", s, "expected max_vinf, min_vinf, min_tof or min_dv"))).collect::<anyhow::Result<_>>()?;
    let eph = crate::ephem::open(args.ephemeris.as_deref())?;
    let (from, to) = (parse_tdb_seconds(&args.from)?, parse_tdb_seconds(&args.to)?);
    let dates = dates(from, to, args.step_days).map_err(|e| match e {
        moonhop_ephem::EphemError::InvalidInput { name: "to", reason, .. } => bad("--to", &args.to, reason),
        moonhop_ephem::EphemError::InvalidInput { value, reason, .. } => bad("--step-days", value, reason),
        other => other.into(),
    })?;
    let opt = SearchOptions { max_legs: args.max_legs.unwrap_or(SearchOptions::default().max_legs), min_alt_km: args.min_alt_km, ..SearchOptions::default() };
    opt.validate().map_err(from_chain)?;
    let d = FlySettings::for_search(&opt, args.top);
    let set = FlySettings { max_tried: args.max_tried.unwrap_or(d.max_tried), ..d };
    if let Err(moonhop_ephem::EphemError::InvalidInput { name, value, reason }) = set.validate() {
        return Err(bad(if name == "want" { "--top" } else { "--max-tried" }, value, reason));
    }
    let db = moonhop_db::read(&args.db)?;
    let index = BranchIndex::new(rows_of(&db))?;
    let exact = ExactSettings::for_table(Tolerances::with_rtol(db.meta.config.rtol), Some(db.meta.config.miss_tol_km)).map_err(from_chain)?;
    let n = dates.len() * objectives.len();
    let target = if std::io::stderr().is_terminal() { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
    let pb = ProgressBar::with_draw_target(Some(n as u64), target);
    if let Ok(style) = ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} dates x objectives") {
        pb.set_style(style.progress_chars("=> "));
    }
    let rows = sweep(&eph, &index, &exact, &dates, args.vinf_kms, &objectives, args.max_legs, &opt, &set, &|| pb.inc(1))
        .map_err(|e| match e {
            moonhop_ephem::EphemError::InvalidInput { name: "vinf_kms", value, reason } => bad("--vinf-kms", value, reason),
            other => other.into(),
        })?;
    pb.finish_and_clear();
    let records: Vec<Vec<serde_json::Value>> = rows.iter().map(record).collect();
    if let Some(path) = &args.csv {
        let mut text = COLUMNS.join(",") + "\n";
        for r in &records {
            let cells: Vec<String> = r.iter().map(csv_cell).collect();
            text.push_str(&(cells.join(",") + "\n"));
        }
        std::fs::write(path, text).map_err(|e| bad("--csv", path.display(), e.to_string()))?;
    }
    if args.json {
        let out: Vec<serde_json::Value> =
            records.iter().map(|r| serde_json::Value::Object(COLUMNS.iter().map(|c| c.to_string()).zip(r.iter().cloned()).collect())).collect();
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut text = format!(
        "{:<24} {:>8} {:<9} {:>3} {:>6} {:>10} {:>10} {:>9} {:>8}  chain\n",
        "date", "theta", "objective", "fly", "tried", "real_cost", "final_vinf", "dv_m_s", "tof_d"
    );
    for (r, rec) in rows.iter().zip(&records) {
        let head = format!("{:<24} {:>8.3} {:<9} {:>3} {:>6}", rec[0].as_str().unwrap_or(""), r.theta_deg, r.objective.as_str(), r.fly, r.tried);
        text.push_str(&match &r.best {
            Some(b) => format!(
                "{head} {:>10.4} {:>10.4} {:>9.1} {:>8.2}  {}\n",
                b.real_cost,
                b.final_vinf_kms,
                1000.0 * b.dv_kms,
                b.tof_days,
                b.names.join(" > ")
            ),
            None => format!("{head}  {}\n", r.error.as_deref().unwrap_or("no chain flies")),
        });
    }
    crate::db::print(&text)
}

/// One row as the values of [`COLUMNS`] (the date in UTC).
fn record(r: &Row) -> Vec<serde_json::Value> {
    use serde_json::Value as V;
    let b = r.best.as_ref();
    let num = |x: Option<f64>| x.and_then(serde_json::Number::from_f64).map_or(V::Null, V::Number);
    vec![
        V::String(to_utc_string(from_tdb_seconds(r.tdb_s))),
        num(Some(r.tdb_s)),
        num(Some(r.theta_deg)),
        V::String(r.objective.as_str().into()),
        r.candidates.into(),
        r.tried.into(),
        r.fly.into(),
        r.screened.into(),
        b.map_or(V::Null, |b| V::String(b.names.join(" > "))),
        b.map_or(V::Null, |b| b.model_rank.into()),
        num(b.map(|b| b.real_cost)),
        num(b.map(|b| b.final_vinf_kms)),
        num(b.map(|b| b.dv_kms)),
        num(b.map(|b| b.tof_days)),
        num(b.map(|b| b.end_alt_km)),
        r.error.clone().map_or(V::Null, V::String),
    ]
}

fn csv_cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) if s.contains([',', '"', '\n']) => format!("\"{}\"", s.replace('"', "\"\"")),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
