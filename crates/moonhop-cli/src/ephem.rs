//! `moonhop phase`, `moonhop windows` and `moonhop flyby`: real dates and the DE421 ephemeris.
//!
//! The kernel is `--ephemeris PATH`, else `$MOONHOP_EPHEMERIS`, else
//! `skyfield_data/data/de421.bsp` on the `sys.path` of the active Python (`$VIRTUAL_ENV`'s
//! interpreter, else `python3`): `pip install skyfield-data` provides it.

use crate::tables::{LEVEL_MATCH_KMS, rows_of};
use crate::error::InputError;
use moonhop_chains::segments::BranchIndex;
use moonhop_db::{DbError, query};
use moonhop_ephem::time::{from_tdb_seconds, parse_tdb_seconds, to_utc_string};
use moonhop_ephem::windows::{WindowEnd, windows};
use moonhop_ephem::{Ephemeris, kernel};
use std::path::{Path, PathBuf};

/// Print the Moon's solar phase (theta0 of SPEC §8, deg) at dates, from DE421.
#[derive(Debug, clap::Args)]
pub struct PhaseArgs {
    /// ISO 8601 dates, UTC unless they carry an offset (2022-11-08T10:59:00Z, 2022-11-08).
    #[arg(required = true, value_name = "DATE")]
    pub dates: Vec<String>,
    /// The DE421 kernel (default: $MOONHOP_EPHEMERIS, then skyfield-data's de421.bsp).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Print the date intervals in which families of a database exist (their launch windows).
#[derive(Debug, clap::Args)]
pub struct WindowsArgs {
    /// The database (Parquet).
    pub db: PathBuf,
    /// Family name, glob (B*ii) or regex (re:^B+ii$).
    #[arg(long, value_name = "PATTERN", allow_hyphen_values = true)]
    pub family: String,
    /// The table level, km/s.
    #[arg(long, allow_hyphen_values = true)]
    pub vinf_kms: f64,
    /// First date (ISO 8601 UTC).
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub from: String,
    /// Last date (ISO 8601 UTC).
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub to: String,
    /// The DE421 kernel (default: $MOONHOP_EPHEMERIS, then skyfield-data's de421.bsp).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Fly a release (a geocentric state or Keplerian elements at an epoch) in DE421 with the
/// Moon's gravity to its first lunar flyby, and print the flyby.
/// A release given as a state or as elements (one of the two), the commands' shared flags.
#[derive(Debug, clap::Args)]
pub struct ReleaseArgs {
    /// The geocentric ICRF state "x,y,z,vx,vy,vz" (km, km/s).
    #[arg(long, value_name = "X,Y,Z,VX,VY,VZ", allow_hyphen_values = true, conflicts_with = "release_elements", required_unless_present = "release_elements")]
    pub release_state: Option<String>,
    /// Keplerian elements about the Earth, EME2000: "a,e,i,raan,argp,nu" (km, deg; a < 0 with e > 1).
    #[arg(long, value_name = "A,E,I,RAAN,ARGP,NU", allow_hyphen_values = true, requires = "mu")]
    pub release_elements: Option<String>,
    /// The Earth's GM the elements were written with, km^3/s^2 (Horyu-VI's: 398600.4418).
    #[arg(long, value_name = "MU", allow_hyphen_values = true, requires = "release_elements")]
    pub mu: Option<f64>,
}

impl ReleaseArgs {
    /// The release at `t0` (TDB s), its errors named by the flags.
    pub fn at(&self, t0: f64) -> anyhow::Result<moonhop_ephem::release::Release> {
        release_of(t0, self.release_state.as_deref(), self.release_elements.as_deref(), self.mu)
    }

    /// [`release_error`] for these flags.
    pub fn error(&self, e: moonhop_ephem::EphemError) -> anyhow::Error {
        release_error(e, self.release_state.as_deref(), self.release_elements.as_deref(), self.mu)
    }
}

#[derive(Debug, clap::Args)]
pub struct FlybyArgs {
    /// The release's date, ISO 8601 (UTC unless it names a time scale: "2017-12-15T14:56:42.2 TDB").
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub epoch: String,
    #[command(flatten)]
    pub release: ReleaseArgs,
    /// The longest flight searched, days.
    #[arg(long, value_name = "N", default_value_t = 60.0, allow_hyphen_values = true)]
    pub max_days: f64,
    /// The DE421 kernel (default: $MOONHOP_EPHEMERIS, then skyfield-data's de421.bsp).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn open(explicit: Option<&Path>) -> anyhow::Result<Ephemeris> {
    // Asking Python for its path only when it is needed.
    let dirs = if explicit.is_some() || std::env::var_os(kernel::ENV_VAR).is_some_and(|v| !v.is_empty()) {
        Vec::new()
    } else {
        kernel::python_search_dirs()
    };
    Ok(Ephemeris::discover(explicit, &dirs)?)
}

/// `moonhop phase`.
pub fn run_phase(args: &PhaseArgs) -> anyhow::Result<()> {
    let t: Vec<f64> = args.dates.iter().map(|d| parse_tdb_seconds(d)).collect::<Result<_, _>>()?;
    let eph = open(args.ephemeris.as_deref())?;
    let mut phase = vec![0.0; t.len()];
    eph.phase_deg_into(&t, &mut phase)?;
    let utc: Vec<String> = t.iter().map(|&x| to_utc_string(from_tdb_seconds(x))).collect();
    if args.json {
        let out = serde_json::json!({
            "ephemeris": eph.path().display().to_string(),
            "date": args.dates,
            "utc": utc,
            "tdb_s": t,
            "theta0_deg": phase,
        });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut s = format!("{:<26} {:>12}\n", "utc", "theta0_deg");
    for (u, p) in utc.iter().zip(&phase) {
        s += &format!("{u:<26} {p:>12.6}\n");
    }
    crate::db::print(&s)
}

fn end_json(e: &WindowEnd) -> serde_json::Value {
    serde_json::json!({
        "utc": to_utc_string(from_tdb_seconds(e.tdb_s)),
        "tdb_s": e.tdb_s,
        "theta0_deg": e.theta0_deg,
        "at_boundary": e.at_boundary,
        "lat0_deg": e.lat0_deg,
        "tof_days": e.tof_days,
        "vinf_f_kms": e.vinf_f_kms,
        "lat_f_deg": e.lat_f_deg,
        "branch_id": e.branch_id,
    })
}

/// `moonhop windows`.
pub fn run_windows(args: &WindowsArgs) -> anyhow::Result<()> {
    if !args.vinf_kms.is_finite() {
        return Err(InputError::new("--vinf-kms", args.vinf_kms, "must be finite").into());
    }
    let re = query::family_pattern(&args.family).map_err(|e| match e {
        DbError::InvalidArgument { value, reason, .. } => anyhow::Error::from(InputError::new("--family", value, reason)),
        other => other.into(),
    })?;
    let from = parse_tdb_seconds(&args.from).map_err(|e| InputError::new("--from", &args.from, e.to_string()))?;
    let to = parse_tdb_seconds(&args.to).map_err(|e| InputError::new("--to", &args.to, e.to_string()))?;
    if !(to > from) {
        return Err(InputError::new("--to", &args.to, "must come after --from").into());
    }
    let db = moonhop_db::read(&args.db)?;
    let index = BranchIndex::new(rows_of(&db))?;
    let levels = || index.levels_kms.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ");
    let level = index
        .level_index(args.vinf_kms, LEVEL_MATCH_KMS)
        .ok_or_else(|| InputError::new("--vinf-kms", args.vinf_kms, format!("not a table level (levels: {})", levels())))?;
    let names: Vec<String> = index.names.iter().filter(|n| re.is_match(n)).cloned().collect();
    if names.is_empty() {
        return Err(InputError::new("--family", &args.family, "no family of the database matches it").into());
    }
    let eph = open(args.ephemeris.as_deref())?;
    for (flag, text, t) in [("--from", &args.from, from), ("--to", &args.to, to)] {
        eph.check_epoch(t).map_err(|e| InputError::new(flag, text, e.to_string()))?;
    }
    let found = windows(&eph, &index, level, &names, from, to)?;
    if args.json {
        let w: Vec<serde_json::Value> = found
            .iter()
            .map(|w| {
                serde_json::json!({
                    "name": w.name,
                    "departure": w.departure.as_char().to_string(),
                    "duration_days": (w.end.tdb_s - w.start.tdb_s) / 86_400.0,
                    "start": end_json(&w.start),
                    "end": end_json(&w.end),
                })
            })
            .collect();
        let out = serde_json::json!({ "ephemeris": eph.path().display().to_string(), "vinf_kms": index.levels_kms[level], "windows": w });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    if found.is_empty() {
        eprintln!("note: no window in this date range");
    }
    let mut s = format!(
        "{:<8} {:<24} {:<24} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "name", "start_utc", "end_utc", "days", "lat0_a", "tof_a", "vinf_f_a", "lat0_b", "tof_b", "vinf_f_b"
    );
    for w in &found {
        let (a, b) = (&w.start, &w.end);
        s += &format!(
            "{:<8} {:<24} {:<24} {:>8.3} {:>9.4} {:>9.3} {:>9.4} {:>9.4} {:>9.3} {:>9.4}\n",
            w.name,
            to_utc_string(from_tdb_seconds(a.tdb_s)),
            to_utc_string(from_tdb_seconds(b.tdb_s)),
            (b.tdb_s - a.tdb_s) / 86_400.0,
            a.lat0_deg,
            a.tof_days,
            a.vinf_f_kms,
            b.lat0_deg,
            b.tof_days,
            b.vinf_f_kms
        );
    }
    crate::db::print(&s)
}

/// Six comma-separated numbers of `flag`.
fn six(flag: &str, text: &str) -> Result<[f64; 6], InputError> {
    let bad = || InputError::new(flag, text, "expected 6 comma-separated numbers");
    let v: Vec<f64> = text.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    <[f64; 6]>::try_from(v).map_err(|_| bad())
}

/// The release of `--release-state` or `--release-elements` with `--mu` at `t0` (the flags of
/// `moonhop flyby` and `moonhop chain`).
pub(crate) fn release_of(t0: f64, state: Option<&str>, elements: Option<&str>, mu: Option<f64>) -> anyhow::Result<moonhop_ephem::release::Release> {
    use moonhop_ephem::release::{Elements, Release};
    Ok(match (state, elements, mu) {
        (Some(s), None, _) => {
            let y = six("--release-state", s)?;
            Release::from_state(t0, [y[0], y[1], y[2]], [y[3], y[4], y[5]])?
        }
        (None, Some(e), Some(mu)) => {
            if !(mu.is_finite() && mu > 0.0) {
                return Err(InputError::new("--mu", mu, "must be finite and > 0").into());
            }
            let x = six("--release-elements", e)?;
            let el = Elements { a_km: x[0], e: x[1], i_deg: x[2], raan_deg: x[3], argp_deg: x[4], nu_deg: x[5] };
            Release::from_elements(t0, &el, mu)?
        }
        // clap requires exactly one of the two, and --mu with the elements.
        _ => return Err(InputError::new("--release-state", "", "give exactly one of --release-state and --release-elements (with --mu)").into()),
    })
}

/// A flight's verdict on a release (an impact, no flyby) as the error of the flags that gave
/// it; other errors unchanged.
pub(crate) fn release_error(e: moonhop_ephem::EphemError, state: Option<&str>, elements: Option<&str>, mu: Option<f64>) -> anyhow::Error {
    match e {
        moonhop_ephem::EphemError::InvalidInput { name: "release", value, reason } => {
            let (flag, given) = match (state, elements) {
                (Some(s), _) => ("--release-state".to_string(), s.to_string()),
                (None, e) => ("--release-elements".to_string(), format!("{} (--mu {})", e.unwrap_or(""), mu.map_or(String::new(), |m| format!("{m:e}")))),
            };
            InputError::new(flag, given, format!("{value}: {reason}")).into()
        }
        other => other.into(),
    }
}

/// `moonhop flyby`.
pub fn run_flyby(args: &FlybyArgs) -> anyhow::Result<()> {
    use moonhop_ephem::release::{Settings, first_periapsis};
    let t0 = parse_tdb_seconds(&args.epoch).map_err(|e| InputError::new("--epoch", &args.epoch, e.to_string()))?;
    let max = moonhop_ephem::release::MAX_DAYS;
    if !(args.max_days.is_finite() && args.max_days > 0.0 && args.max_days <= max) {
        return Err(InputError::new("--max-days", format!("{:e}", args.max_days), format!("must be finite, > 0 and at most {max}")).into());
    }
    let release = args.release.at(t0)?;
    let eph = open(args.ephemeris.as_deref())?;
    let f = first_periapsis(&eph, &release, &Settings { max_days: args.max_days, ..Settings::default() })
        .map_err(|e| args.release.error(e))?;
    let date = to_utc_string(from_tdb_seconds(f.tdb_s));
    let days = f.since_release_s / 86_400.0;
    if args.json {
        let out = serde_json::json!({
            "ephemeris": eph.path().display().to_string(),
            "release": {
                "utc": to_utc_string(from_tdb_seconds(release.tdb_s)),
                "tdb_s": release.tdb_s,
                "state": release.state(),
            },
            "flyby": {
                "utc": date,
                "tdb_s": f.tdb_s,
                "since_release_days": days,
                "state": [f.r_km[0], f.r_km[1], f.r_km[2], f.v_kms[0], f.v_kms[1], f.v_kms[2]],
                "moon_state": [f.rho_km[0], f.rho_km[1], f.rho_km[2], f.u_kms[0], f.u_kms[1], f.u_kms[2]],
                "alt_km": f.alt_km,
                "speed_kms": f.speed_kms,
                "ecc": f.ecc,
                "captured": f.captured,
                "vinf_kms": f.vinf_kms,
                "vinf_in_icrf_kms": f.vinf_in_icrf_kms,
                "vinf_in_moon_frame_kms": f.vinf_in_moon_frame_kms,
                "vinf_local_kms": f.vinf_local_kms,
                "lat_f_deg": f.lat_f_deg,
                "arrival": f.arrival.as_char().to_string(),
                "beta_f_deg": f.beta_f_deg,
                "b_t_km": f.b_t_km,
                "b_r_km": f.b_r_km,
                "incl_lunar_equator_deg": f.incl_lunar_equator_deg,
                "incl_ecliptic_deg": f.incl_ecliptic_deg,
                "theta_deg": f.theta_deg,
            },
        });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    if f.captured {
        eprintln!("note: the release is captured by the Moon at its first periapsis (eccentricity {:.6} < 1): no v-infinity", f.ecc);
    }
    let rows: Vec<(&str, String)> = vec![
        ("release_utc", to_utc_string(from_tdb_seconds(release.tdb_s))),
        ("flyby_utc", date),
        ("since_release_days", format!("{days:.6}")),
        ("alt_km", format!("{:.3}", f.alt_km)),
        ("speed_kms", format!("{:.6}", f.speed_kms)),
        ("ecc", format!("{:.6}", f.ecc)),
        ("vinf_kms", format!("{:.6}", f.vinf_kms)),
        ("b_t_km", format!("{:.3}", f.b_t_km)),
        ("b_r_km", format!("{:.3}", f.b_r_km)),
        ("vinf_local_kms", format!("{:.6}, {:.6}", f.vinf_local_kms[0], f.vinf_local_kms[1])),
        ("arrival", f.arrival.as_char().to_string()),
        ("lat_f_deg", format!("{:.4}", f.lat_f_deg)),
        ("beta_f_deg", format!("{:.4}", f.beta_f_deg)),
        ("theta_deg", format!("{:.4}", f.theta_deg)),
        ("incl_lunar_equator_deg", format!("{:.3}", f.incl_lunar_equator_deg)),
        ("incl_ecliptic_deg", format!("{:.3}", f.incl_ecliptic_deg)),
    ];
    let s: String = rows.iter().map(|(k, v)| format!("{k:<24} {v}\n")).collect();
    crate::db::print(&s)
}
