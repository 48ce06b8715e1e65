//! `moonhop chain`: chains of database legs linked by lunar flybys (crate `moonhop-chains`).

use moonhop_chains::flyby;
use moonhop_chains::search::{self, FoundChain, Objective, SearchOptions, Start};
use moonhop_chains::screen::ScreenSettings;
use moonhop_chains::segments::{BranchIndex, Hit};
use moonhop_chains::ChainError;
use moonhop_core::Subscript;
use moonhop_core::constants::R_MOON;
use moonhop_chains::exact::Settings as ExactSettings;
use moonhop_core::Tolerances;
use moonhop_db::{DbError, query};
use moonhop_ephem::chain::{Patched, patched_on_table};
use moonhop_ephem::fly::{Flown, Outcome, Settings as FlySettings, table_legs};
use moonhop_ephem::leg::Settings as LegSettings;
use moonhop_ephem::shoot::{Settings as ShootSettings, Shot};
use std::path::PathBuf;

use crate::tables::{LEVEL_MATCH_KMS, rows_of};

/// Arguments of `moonhop chain`.
#[derive(Debug, Clone, clap::Args)]
pub struct ChainArgs {
    /// Database file.
    pub db: PathBuf,
    /// Start at an encounter: the Moon's solar phase angle there, deg.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub theta_deg: Option<f64>,
    /// The encounter's v-infinity, km/s: a release in any direction (without --vinf-local).
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub vinf_kms: Option<f64>,
    /// The encounter's incoming v-infinity vector in the Moon's (Rhat, Vhat) basis, km/s.
    #[arg(long, value_name = "R,V", allow_hyphen_values = true)]
    pub vinf_local: Option<String>,
    /// Start after a family leg: its name (the leg interpolated on its branch; the shortest
    /// when several).
    #[arg(long, value_name = "NAME", allow_hyphen_values = true)]
    pub start_family: Option<String>,
    /// The start leg's departure v-infinity: a table level, km/s.
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub start_vinf_kms: Option<f64>,
    /// The start leg's theta0, deg.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub start_theta0_deg: Option<f64>,
    /// Most legs after the start [default: 3; with --date and the flights, 2 for min_vinf:
    /// moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS says why].
    #[arg(long, allow_hyphen_values = true)]
    pub max_legs: Option<usize>,
    /// Fewest legs of a chain shown.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    pub min_legs: usize,
    /// max_vinf, min_vinf, min_tof or min_dv.
    #[arg(long, default_value = "max_vinf", allow_hyphen_values = true)]
    pub objective: String,
    /// Lowest flyby periapsis altitude, km.
    #[arg(long, default_value_t = 100.0, allow_hyphen_values = true)]
    pub min_alt_km: f64,
    /// Highest flyby periapsis altitude, km (`inf` for none): far above it a flyby is no
    /// hyperbola (moonhop_chains::search::DEFAULT_MAX_ALT_KM).
    #[arg(long, default_value_t = moonhop_chains::search::DEFAULT_MAX_ALT_KM, allow_hyphen_values = true)]
    pub max_alt_km: f64,
    /// Largest speed mismatch of a ballistic flyby, km/s.
    #[arg(long, default_value_t = 0.15, allow_hyphen_values = true)]
    pub vinf_tol_kms: f64,
    /// Powered flybys: largest periapsis impulse of one flyby, km/s.
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub max_dv_kms: Option<f64>,
    /// Powered flybys: largest sum of a chain's impulses, km/s.
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub max_total_dv_kms: Option<f64>,
    /// Largest total TOF of a chain, days.
    #[arg(long, value_name = "DAYS", allow_hyphen_values = true)]
    pub max_tof_days: Option<f64>,
    /// Largest TOF of a single leg, days.
    #[arg(long, value_name = "DAYS", allow_hyphen_values = true)]
    pub max_leg_tof_days: Option<f64>,
    /// Allowed leg families: a pattern as `moonhop query --family` (whole-name glob or regex);
    /// repeat the flag for a list (any of them matches).
    #[arg(long, value_name = "PATTERN", allow_hyphen_values = true)]
    pub families: Vec<String>,
    /// Chains shown.
    #[arg(long, default_value_t = 10, allow_hyphen_values = true)]
    pub top: usize,
    /// Partial chains kept per depth.
    #[arg(long, default_value_t = 200, allow_hyphen_values = true)]
    pub beam: usize,
    /// Start at the Moon at a real date (ISO 8601 UTC) instead of --theta-deg: its DE421 solar
    /// phase. The model search's candidates are then flown in DE421 from that date (legs
    /// re-converged with a massless Moon, then the chain with the Moon's gravity, from a release
    /// --min-alt-km above the Moon), and the --top chains that fly are shown, best first by
    /// their real cost (moonhop_ephem::fly), with the reasons the others were dropped.
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub date: Option<String>,
    /// Start from a release state (a launcher's deployment) at --date instead of at the Moon:
    /// the geocentric ICRF state "x,y,z,vx,vy,vz" (km, km/s). It is flown in DE421 with the
    /// Moon's gravity to its first lunar flyby (as `moonhop flyby`), the chains are searched from
    /// that flyby's incoming v-infinity, and each is flown from the release state itself with a
    /// correction manoeuvre there (shown as the deployment's impulse, counted in the cost).
    #[arg(long, value_name = "X,Y,Z,VX,VY,VZ", allow_hyphen_values = true, conflicts_with = "release_elements")]
    pub release_state: Option<String>,
    /// As --release-state, from Keplerian elements about the Earth, EME2000: "a,e,i,raan,argp,nu"
    /// (km, deg), with --mu.
    #[arg(long, value_name = "A,E,I,RAAN,ARGP,NU", allow_hyphen_values = true, requires = "mu")]
    pub release_elements: Option<String>,
    /// The Earth's GM --release-elements were written with, km^3/s^2.
    #[arg(long, value_name = "MU", allow_hyphen_values = true, requires = "release_elements")]
    pub mu: Option<f64>,
    /// DE421 kernel for --date (default: $MOONHOP_EPHEMERIS, then skyfield-data's).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
    /// With --date: the model search only (the chains at the date's phase, not flown).
    #[arg(long)]
    pub model_only: bool,
    /// With --date: every chain of the model search flown in DE421 with a massless Moon only
    /// (patched-conic flybys, the cost on top of the model), none with the Moon's gravity.
    #[arg(long)]
    pub patched_only: bool,
    /// With --date: fly the model search's candidates as it ranked them, without the model
    /// screen (moonhop_chains::screen) that drops those that cannot fly and ranks the rest on
    /// their exact legs.
    #[arg(long)]
    pub no_screen: bool,
    /// Most revolutions of one leg (default with the flights of --date: 3,
    /// moonhop_ephem::fly::DEFAULT_MAX_LEG_REVS; else any).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub max_leg_revs: Option<usize>,
    /// With --date: most candidates of the model search flown before giving up on --top that fly.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub max_tried: Option<usize>,
    /// With --date: write each chain that flies as a CCSDS OEM file (KVN, EARTH, ICRF, TDB; one
    /// segment per leg) in this directory, `chain-K.oem` for the K-th shown.
    #[arg(long, value_name = "DIR", allow_hyphen_values = true)]
    pub oem_dir: Option<PathBuf>,
    /// With --date: capture at the last encounter into an orbit of this periapsis altitude, km.
    #[arg(long, value_name = "KM", allow_hyphen_values = true)]
    pub capture_alt_km: Option<f64>,
    /// Print a JSON array of chains instead of tables.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn bad(flag: &'static str, value: impl std::fmt::Display, reason: impl Into<String>) -> anyhow::Error {
    DbError::InvalidArgument { name: flag, value: value.to_string(), reason: reason.into() }.into()
}

/// The CLI flag of a search option (for errors from `moonhop-chains`).
fn flag_of(name: &str) -> &'static str {
    match name {
        "max_legs" => "--max-legs",
        "min_legs" => "--min-legs",
        "top" => "--top",
        "beam" => "--beam",
        "min_alt_km" => "--min-alt-km",
        "max_alt_km" => "--max-alt-km",
        "vinf_tol_kms" => "--vinf-tol-kms",
        "max_dv_kms" => "--max-dv-kms",
        "max_total_dv_kms" => "--max-total-dv-kms",
        "max_tof_days" => "--max-tof-days",
        "max_leg_tof_days" => "--max-leg-tof-days",
        "theta_deg" => "--theta-deg",
        "vinf_local_kms" => "--vinf-local",
        _ => "--vinf-kms",
    }
}

pub(crate) fn from_chain(e: ChainError) -> anyhow::Error {
    match e {
        ChainError::InvalidInput { name, value, reason } => bad(flag_of(name), value, reason),
        ChainError::UnknownObjective(o) => bad("--objective", o, "expected one of max_vinf, min_vinf, min_tof, min_dv"),
        other => other.into(),
    }
}

fn finite(flag: &'static str, v: f64) -> anyhow::Result<f64> {
    if v.is_finite() { Ok(v) } else { Err(bad(flag, v, "must be finite")) }
}

fn parse_vector(s: &str) -> anyhow::Result<[f64; 2]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Vec<f64> = parts.iter().filter_map(|p| p.parse::<f64>().ok()).filter(|x| x.is_finite()).collect();
    if parts.len() != 2 || nums.len() != 2 {
        return Err(bad("--vinf-local", s, "expected two finite numbers R,V (km/s)"));
    }
    if nums[0] == 0.0 && nums[1] == 0.0 {
        return Err(bad("--vinf-local", s, "must not be zero"));
    }
    Ok([nums[0], nums[1]])
}

/// The start leg of `--start-family` and the encounter after it.
fn start_leg(index: &BranchIndex, name: &str, vinf_kms: f64, theta0_deg: f64) -> anyhow::Result<(Hit, Subscript, usize, Start)> {
    finite("--start-theta0-deg", theta0_deg)?;
    let levels = || index.levels_kms.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ");
    let level = index
        .level_index(vinf_kms, LEVEL_MATCH_KMS)
        .ok_or_else(|| bad("--start-vinf-kms", vinf_kms, format!("not a table level (levels: {})", levels())))?;
    if !index.names.iter().any(|n| n == name) {
        return Err(bad("--start-family", name, "no such family in the database"));
    }
    let mask = index.name_mask(&[name]);
    let mut best: Option<(Hit, Subscript)> = None;
    for dep in Subscript::BOTH {
        for h in index.at(level, dep, theta0_deg, Some(&mask)) {
            let key = |x: &Hit| (x.tof_days, index.rows.branch_id[x.row]);
            if best.as_ref().is_none_or(|(b, _)| key(&h).partial_cmp(&key(b)).is_some_and(|o| o.is_lt())) {
                best = Some((h, dep));
            }
        }
    }
    let (h, dep) = best.ok_or_else(|| bad("--start-theta0-deg", theta0_deg, format!("family {name} has no leg there at {vinf_kms} km/s")))?;
    let arrival = index.rows.arrival[h.row];
    let theta_f = search::arrival_phase_deg(theta0_deg, h.tof_days);
    let start = Start::after_arrival(theta_f, h.vinf_f_kms, h.lat_f_deg, arrival, h.tof_days);
    Ok((h, dep, level, start))
}

/// `moonhop chain`.
pub fn run_chain(args: &ChainArgs) -> anyhow::Result<()> {
    let objective = Objective::parse(&args.objective).map_err(from_chain)?;
    if args.date.is_some() && args.theta_deg.is_some() {
        return Err(bad("--date", args.date.as_deref().unwrap_or(""), "give --theta-deg or --date, not both"));
    }
    if args.date.is_none() && args.ephemeris.is_some() {
        return Err(bad("--ephemeris", args.ephemeris.as_ref().map_or(String::new(), |p| p.display().to_string()), "needs --date"));
    }
    if args.model_only && args.patched_only {
        return Err(bad("--patched-only", "true", "give --model-only or --patched-only, not both"));
    }
    for (flag, given) in [("--model-only", args.model_only), ("--patched-only", args.patched_only), ("--max-tried", args.max_tried.is_some()), ("--no-screen", args.no_screen)] {
        if given && args.date.is_none() {
            return Err(bad(flag, "given", "needs --date"));
        }
    }
    if let Some(d) = &args.oem_dir {
        if args.date.is_none() || args.model_only || args.patched_only {
            return Err(bad("--oem-dir", d.display(), "needs --date and the flights with gravity (not --model-only or --patched-only)"));
        }
        if !d.is_dir() {
            return Err(bad("--oem-dir", d.display(), "is not a directory"));
        }
    }
    // The flights with the Moon's gravity: the default with a date.
    let fly = args.date.is_some() && !args.model_only && !args.patched_only;
    if let Some(h) = args.capture_alt_km {
        if !fly {
            return Err(bad("--capture-alt-km", h, "needs --date and the flights with gravity (not --model-only or --patched-only)"));
        }
    }
    let mut fly_set = FlySettings::for_search(&SearchOptions { min_alt_km: args.min_alt_km, max_alt_km: args.max_alt_km, ..SearchOptions::default() }, args.top);
    fly_set.shoot.capture_alt_km = args.capture_alt_km;
    if let Some(n) = args.max_tried {
        fly_set.max_tried = n;
    }
    if fly {
        if let Err(moonhop_ephem::EphemError::InvalidInput { name, value, reason }) = fly_set.validate() {
            let flag = match name {
                "capture_alt_km" => "--capture-alt-km",
                "max_alt_km" => "--max-alt-km",
                "max_tried" => "--max-tried",
                "want" => "--top",
                _ => "--min-alt-km",
            };
            return Err(bad(flag, value, reason));
        }
    }
    let from_release = args.release_state.is_some() || args.release_elements.is_some();
    if from_release {
        if args.date.is_none() {
            return Err(bad("--release-state", "given", "needs --date (the release's epoch)"));
        }
        for (flag, given) in [("--vinf-kms", args.vinf_kms.is_some()), ("--vinf-local", args.vinf_local.is_some()), ("--start-family", args.start_family.is_some())] {
            if given {
                return Err(bad(flag, "given", "a chain from a release starts at the release's first flyby: give --release-state/--release-elements or this, not both"));
            }
        }
    }
    // The kernel and the date's phase, first: a bad date or no kernel fails before the search.
    // From a release, the date is the release's and the chain starts at its first lunar flyby.
    let mut release = None;
    let dated = match &args.date {
        Some(d) => {
            let eph = crate::ephem::open(args.ephemeris.as_deref())?;
            let mut t0 = moonhop_ephem::time::parse_tdb_seconds(d)?;
            if from_release {
                let r = crate::ephem::release_of(t0, args.release_state.as_deref(), args.release_elements.as_deref(), args.mu)?;
                let f = moonhop_ephem::release::first_periapsis(&eph, &r, &moonhop_ephem::release::Settings::default())
                    .map_err(|e| crate::ephem::release_error(e, args.release_state.as_deref(), args.release_elements.as_deref(), args.mu))?;
                if f.captured {
                    return Err(bad("--release-state", "given", format!("the release is captured by the Moon at its first periapsis on {} (eccentricity {:.6} < 1): no v-infinity to start a chain from", utc(f.tdb_s), f.ecc)));
                }
                t0 = f.tdb_s;
                release = Some((r, f));
            }
            let theta = eph.phase_deg(t0)?;
            Some((eph, t0, theta))
        }
        None => None,
    };
    let theta_arg = args.theta_deg.or(dated.as_ref().map(|d| d.2));
    let encounter = theta_arg.is_some() || args.vinf_kms.is_some() || args.vinf_local.is_some();
    let family = args.start_family.is_some() || args.start_vinf_kms.is_some() || args.start_theta0_deg.is_some();
    if encounter == family {
        return Err(bad(
            "--theta-deg",
            args.theta_deg.map_or("none".into(), |t| t.to_string()),
            "start at an encounter (--theta-deg with --vinf-kms or --vinf-local) or after a family leg \
             (--start-family, --start-vinf-kms, --start-theta0-deg), one of the two",
        ));
    }
    let families = if args.families.is_empty() {
        None
    } else {
        Some(query::family_patterns("--families", &args.families).map_err(|e| match e {
            DbError::InvalidArgument { value, reason, .. } => bad("--families", value, reason),
            other => other.into(),
        })?)
    };
    if !(args.max_alt_km >= args.min_alt_km) {
        // Name the flag that was moved from its default.
        return Err(if args.max_alt_km == moonhop_chains::search::DEFAULT_MAX_ALT_KM {
            bad("--min-alt-km", args.min_alt_km, format!("must be at most --max-alt-km = {}", args.max_alt_km))
        } else {
            bad("--max-alt-km", args.max_alt_km, format!("must be at least --min-alt-km = {}", args.min_alt_km))
        });
    }
    let vector = match &release {
        Some((_, f)) => Some(f.vinf_local_kms),
        None => args.vinf_local.as_deref().map(parse_vector).transpose()?,
    };
    let default_legs = if fly { moonhop_ephem::fly::default_max_legs(objective) } else { SearchOptions::default().max_legs };
    let opt = SearchOptions {
        max_legs: args.max_legs.unwrap_or(default_legs),
        min_legs: args.min_legs,
        min_alt_km: args.min_alt_km,
        max_alt_km: args.max_alt_km,
        vinf_tol_kms: args.vinf_tol_kms,
        families: None,
        objective,
        top: args.top,
        beam: args.beam,
        max_dv_kms: args.max_dv_kms,
        max_total_dv_kms: args.max_total_dv_kms,
        max_tof_days: args.max_tof_days,
        max_leg_tof_days: args.max_leg_tof_days,
        ..SearchOptions::default()
    };
    opt.validate().map_err(from_chain)?;
    fly_set.screen = (!args.no_screen).then(|| ScreenSettings::for_search(&opt));
    let start_enc = if encounter {
        let theta = finite("--theta-deg", theta_arg.ok_or_else(|| bad("--theta-deg", "none", "an encounter needs its phase (--theta-deg or --date)"))?)?;
        let speed = match (args.vinf_kms, vector) {
            (Some(v), _) if !(v.is_finite() && v > 0.0) => return Err(bad("--vinf-kms", v, "must be positive and finite")),
            (Some(v), Some(x)) if (x[0].hypot(x[1]) - v).abs() > 1e-9 * v.max(1.0) => {
                return Err(bad("--vinf-kms", v, format!("disagrees with |--vinf-local| = {}", x[0].hypot(x[1]))));
            }
            (_, Some(x)) => x[0].hypot(x[1]),
            (Some(v), None) => v,
            (None, None) => return Err(bad("--vinf-kms", "none", "an encounter needs --vinf-kms or --vinf-local")),
        };
        Some(Start { theta_deg: theta, epoch_days: 0.0, vinf_local_kms: vector, vinf_kms: speed })
    } else {
        None
    };
    let db = moonhop_db::read(&args.db)?;
    let index = BranchIndex::new(rows_of(&db))?;
    let mut start_row = None;
    let start = match start_enc {
        Some(s) => s,
        None => {
            let name = args.start_family.as_deref().ok_or_else(|| bad("--start-family", "none", "a start leg needs its family"))?;
            let v = args.start_vinf_kms.ok_or_else(|| bad("--start-vinf-kms", "none", "a start leg needs its level"))?;
            let t = args.start_theta0_deg.ok_or_else(|| bad("--start-theta0-deg", "none", "a start leg needs its theta0"))?;
            let (h, dep, level, s) = start_leg(&index, name, v, t)?;
            start_row = Some((name.to_string(), index.levels_kms[level], t.rem_euclid(360.0), dep, h, s));
            s
        }
    };
    let names: Option<Vec<String>> = families.map(|p| p.select(index.names.iter().map(String::as_str)));
    let top = if fly { fly_set.pool() } else { opt.top };
    let max_leg_revs = args.max_leg_revs.or(fly.then_some(moonhop_ephem::fly::DEFAULT_MAX_LEG_REVS));
    let opt = SearchOptions { families: names, top, max_leg_revs, ..opt };
    let found = search::search(&index, &start, &opt).map_err(from_chain)?;
    if found.is_empty() && !args.json {
        println!("note: no chain found from this start");
    }
    let start_json = start_row.as_ref().map(|(name, lv, th, dep, h, s)| {
        serde_json::json!({
            "name": name, "vinf_kms": lv, "theta0_deg": th, "departure": dep.as_char().to_string(),
            "lat0_deg": h.lat0_deg, "tof_days": h.tof_days, "vinf_f_kms": h.vinf_f_kms,
            "arrival": index.rows.arrival[h.row].as_char().to_string(), "lat_f_deg": h.lat_f_deg,
            "theta_f_deg": s.theta_deg, "branch_id": index.rows.branch_id[h.row],
        })
    });
    // The flights with the Moon's gravity: the candidates that fly, best first by real cost.
    if let (true, Some((eph, t0, theta))) = (fly, &dated) {
        let exact = ExactSettings::for_table(Tolerances::with_rtol(db.meta.config.rtol), Some(db.meta.config.miss_tol_km)).map_err(from_chain)?;
        let candidates: Vec<_> = found.iter().map(table_legs).collect();
        let flown = match &release {
            None => moonhop_ephem::fly::fly(eph, &index, &exact, *t0, &candidates, objective, &fly_set)?,
            Some((r, f)) => moonhop_ephem::fly::fly_from_release(eph, &index, &exact, r, f, &candidates, objective, &fly_set)?,
        };
        let start_json = match &release {
            Some((r, f)) => Some(release_json(r, f)),
            None => start_json,
        };
        return print_flown(args, &found, &start, &flown, start_json, eph, *theta);
    }
    // Each chain flown in DE421 from the date, with a massless Moon.
    let flown: Vec<Option<(Patched, Option<Shot>)>> = match &dated {
        Some((eph, t0, _)) => {
            let exact = ExactSettings::for_table(Tolerances::with_rtol(db.meta.config.rtol), Some(db.meta.config.miss_tol_km)).map_err(from_chain)?;
            let mut out = Vec::with_capacity(found.len());
            for c in &found {
                let p = if args.model_only {
                    None
                } else {
                    Some((patched_on_table(eph, &index, &exact, *t0, &table_legs(c), args.min_alt_km, &LegSettings::default())?, None))
                };
                out.push(p);
            }
            out
        }
        None => vec![None; found.len()],
    };
    if args.json {
        let chains: Vec<serde_json::Value> = found
            .iter()
            .zip(&flown)
            .map(|(c, e)| {
                let mut j = chain_json(c, &start, args.min_alt_km, args.vinf_tol_kms);
                if let Some((p, shot)) = e {
                    j["ephemeris"] = ephemeris_json(p);
                    if let Some(s) = shot {
                        j["ephemeris"]["gravity"] = gravity_json(s);
                    }
                }
                j
            })
            .collect();
        let out = serde_json::json!({ "start": start_json, "chains": chains });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut text = String::new();
    if let Some(s) = &start_json {
        text.push_str(&format!(
            "start leg {} at {} km/s, theta0 {:.4} deg: arrives {:.6} km/s at theta {:.4} deg after {:.4} d\n",
            s["name"].as_str().unwrap_or(""),
            s["vinf_kms"],
            s["theta0_deg"].as_f64().unwrap_or(f64::NAN),
            s["vinf_f_kms"].as_f64().unwrap_or(f64::NAN),
            s["theta_f_deg"].as_f64().unwrap_or(f64::NAN),
            s["tof_days"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    if let (Some(d), Some((eph, _, theta))) = (&args.date, &dated) {
        text.push_str(&format!("start {d}: solar phase {theta:.4} deg in {}\n", eph.path().display()));
    }
    for (k, (c, e)) in found.iter().zip(&flown).enumerate() {
        text.push_str(&chain_text(k, c, &start, args.min_alt_km, args.vinf_tol_kms));
        if let Some((p, shot)) = e {
            text.push_str(&ephemeris_text(p));
            if let Some(s) = shot {
                text.push_str(&gravity_text(s));
            }
        }
    }
    crate::db::print(&text)
}

/// The flights' result: the chains that fly, best first, each with its model tables, its
/// DE421 legs and its flight with gravity; then how many candidates were tried and why the
/// others were dropped.
fn print_flown(
    args: &ChainArgs,
    found: &[FoundChain],
    start: &Start,
    flown: &Flown,
    start_json: Option<serde_json::Value>,
    eph: &moonhop_ephem::Ephemeris,
    theta: f64,
) -> anyhow::Result<()> {
    let count = |name: &str| flown.count(name);
    let screened = count("screened");
    let mut written: Vec<String> = Vec::new();
    if let Some(dir) = &args.oem_dir {
        for (k, &i) in flown.best.iter().enumerate() {
            let t = &flown.tried[i];
            let Some(shot) = &t.shot else { continue };
            let segs = moonhop_ephem::oem::shot_segments(eph, shot, &moonhop_ephem::sampling::Sampling::default(), &ShootSettings::default().tol)?;
            let names: Vec<&str> = found[t.rank].legs.iter().map(|l| l.name.as_str()).collect();
            let mut header = moonhop_ephem::oem::OemHeader::new("MOONHOP", &format!("CHAIN-{k}"));
            header.comments = vec![format!("moonhop chain {k}: {} from {}", names.join(" > "), args.date.as_deref().unwrap_or(""))];
            let path = dir.join(format!("chain-{k}.oem"));
            moonhop_ephem::oem::write_oem_file(&path, &header, &segs)?;
            written.push(path.display().to_string());
        }
    }
    let mut summary = serde_json::json!({ "candidates": flown.candidates, "tried": flown.flown() });
    for (name, n) in flown.counts() {
        summary[if name == "flies" { "fly" } else { name }] = n.into();
    }
    if args.json {
        let chains: Vec<serde_json::Value> = flown
            .best
            .iter()
            .map(|&i| {
                let t = &flown.tried[i];
                let mut j = chain_json(&found[t.rank], start, args.min_alt_km, args.vinf_tol_kms);
                j["model_rank"] = t.rank.into();
                if let Outcome::Flies { cost } = t.outcome {
                    j["real_cost"] = cost.into();
                }
                j["ephemeris"] = ephemeris_json(&t.patched);
                if let Some(s) = &t.shot {
                    j["ephemeris"]["gravity"] = gravity_json(s);
                }
                j
            })
            .collect();
        let dropped: Vec<serde_json::Value> = flown
            .tried
            .iter()
            .filter(|t| !matches!(t.outcome, Outcome::Flies { .. }))
            .map(|t| {
                let names: Vec<&str> = found[t.rank].legs.iter().map(|l| l.name.as_str()).collect();
                serde_json::json!({ "model_rank": t.rank, "names": names, "outcome": t.outcome.name(), "reason": t.reason() })
            })
            .collect();
        let out = serde_json::json!({ "start": start_json, "chains": chains, "flights": summary, "dropped": dropped, "oem_files": written });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut text = String::new();
    if let Some(f) = start_json.as_ref().and_then(|j| j.get("first_flyby")) {
        text.push_str(&format!(
            "release {}: first lunar flyby {} at {:.1} km, v-inf {:.4} km/s (B.T {:.1} km, B.R {:.1} km), solar phase {theta:.4} deg in {}\n",
            args.date.as_deref().unwrap_or(""),
            f["date"].as_str().unwrap_or(""),
            f["alt_km"].as_f64().unwrap_or(f64::NAN),
            f["vinf_kms"].as_f64().unwrap_or(f64::NAN),
            f["b_t_km"].as_f64().unwrap_or(f64::NAN),
            f["b_r_km"].as_f64().unwrap_or(f64::NAN),
            eph.path().display()
        ));
    } else if let Some(d) = &args.date {
        text.push_str(&format!("start {d}: solar phase {theta:.4} deg in {}\n", eph.path().display()));
    }
    for (k, &i) in flown.best.iter().enumerate() {
        let t = &flown.tried[i];
        text.push_str(&chain_text(k, &found[t.rank], start, args.min_alt_km, args.vinf_tol_kms));
        text.push_str(&format!("  model rank {}\n", t.rank + 1));
        text.push_str(&ephemeris_text(&t.patched));
        if let Some(s) = &t.shot {
            text.push_str(&gravity_text(s));
        }
    }
    text.push_str(&format!(
        "flights: {} of {} candidates flown ({} screened out in the model): {} fly, {} lost a leg in DE421, {} infeasible with the Moon's gravity, \
         {} flew outside the Moon's sphere of influence, {} duplicated a cheaper chain, {} failed\n",
        flown.flown(),
        flown.candidates,
        screened,
        count("flies"),
        count("leg_lost"),
        count("infeasible"),
        count("outside_soi"),
        count("duplicate"),
        count("failed")
    ));
    if flown.best.len() < args.top {
        text.push_str(&format!(
            "note: {} of the --top {} fly (raise --max-tried, now {}, or widen the search)\n",
            flown.best.len(),
            args.top,
            args.max_tried.unwrap_or(FlySettings::default().max_tried)
        ));
    }
    for t in flown.tried.iter().filter(|t| !matches!(t.outcome, Outcome::Flies { .. })) {
        let names: Vec<&str> = found[t.rank].legs.iter().map(|l| l.name.as_str()).collect();
        text.push_str(&format!("  dropped: model rank {} {}: {}\n", t.rank + 1, names.join(" > "), t.reason()));
    }
    for w in &written {
        text.push_str(&format!("wrote {w}\n"));
    }
    crate::db::print(&text)
}

fn utc(tdb_s: f64) -> String {
    moonhop_ephem::time::to_utc_string(moonhop_ephem::time::from_tdb_seconds(tdb_s))
}

/// A chain flown in DE421 (`moonhop_ephem::chain::patched_on_table`), as JSON.
fn ephemeris_json(p: &Patched) -> serde_json::Value {
    let legs: Vec<serde_json::Value> = p
        .legs
        .iter()
        .zip(&p.table_legs)
        .enumerate()
        .map(|(k, (l, t))| {
            serde_json::json!({
                "leg": k, "date": utc(l.departure_tdb_s), "tdb_s": l.departure_tdb_s, "table_name": t.name,
                "table_theta0_deg": t.theta0_deg, "name": l.name, "flown_name": l.flown_name, "status": l.status.name(), "lat0_deg": l.lat0_deg,
                "beta_deg": l.beta_deg, "tof_days": l.tof_days, "miss_km": l.miss_km, "vinf_f_kms": l.vinf_f_kms,
                "lat_f_deg": l.lat_f_deg, "beta_f_deg": l.beta_f_deg, "theta_f_deg": l.theta_f_deg,
                "d_lat0_deg": l.d_lat0_deg, "d_tof_days": l.d_tof_days, "d_vinf_f_kms": l.d_vinf_f_kms,
                "r0_km": l.r0_km, "v0_kms": l.v0_kms, "vinf_f_icrf_kms": l.vinf_f_icrf_kms,
            })
        })
        .collect();
    let fb: Vec<serde_json::Value> = p
        .flybys
        .iter()
        .enumerate()
        .map(|(k, f)| {
            serde_json::json!({
                "leg": k + 1, "date": utc(f.tdb_s), "tdb_s": f.tdb_s, "bend_deg": f.bend_deg, "alt_km": f.alt_km,
                "dv_kms": f.dv_kms, "feasible": f.feasible, "incl_lunar_equator_deg": f.incl_lunar_equator_deg,
                "incl_ecliptic_deg": f.incl_ecliptic_deg, "vinf_in_icrf_kms": f.vin, "vinf_out_icrf_kms": f.vout,
            })
        })
        .collect();
    serde_json::json!({
        "legs": legs, "flybys": fb, "lost_leg": p.lost_leg, "lost_reason": p.lost_reason, "total_dv_kms": p.flyby_dv_kms(),
    })
}

/// A chain flown with the Moon's gravity (`moonhop_ephem::shoot`), as JSON.
/// A release and its first lunar flyby (the start of a chain from a release state).
fn release_json(r: &moonhop_ephem::release::Release, f: &moonhop_ephem::release::FirstFlyby) -> serde_json::Value {
    serde_json::json!({
        "release": { "date": utc(r.tdb_s), "tdb_s": r.tdb_s, "state": r.state() },
        "first_flyby": {
            "date": utc(f.tdb_s), "tdb_s": f.tdb_s, "alt_km": f.alt_km, "vinf_kms": f.vinf_kms,
            "vinf_local_kms": f.vinf_local_kms, "b_t_km": f.b_t_km, "b_r_km": f.b_r_km, "theta_deg": f.theta_deg,
        },
    })
}

fn gravity_json(s: &Shot) -> serde_json::Value {
    let peri: Vec<serde_json::Value> = s
        .periapses
        .iter()
        .map(|p| {
            serde_json::json!({
                "kind": p.kind.name(), "date": utc(p.tdb_s), "tdb_s": p.tdb_s, "alt_km": p.alt_km, "dv_kms": p.dv_kms,
                "vinf_in_kms": p.vinf_in_kms, "vinf_out_kms": p.vinf_out_kms,
                "incl_lunar_equator_deg": p.incl_lunar_equator_deg, "incl_ecliptic_deg": p.incl_ecliptic_deg,
            })
        })
        .collect();
    serde_json::json!({
        "status": s.status.name(), "total_dv_kms": s.total_dv_kms, "deploy_dv_kms": s.deploy_dv_kms, "restored_dv_kms": s.restored_dv_kms, "gravity_ramp": s.gravity_ramp,
        "max_pos_defect_km": s.max_pos_defect_km, "periapses": peri,
    })
}

/// A chain flown with the Moon's gravity, as text.
fn gravity_text(s: &Shot) -> String {
    let mut t = format!("  with the Moon's gravity: {}, impulses {:.2} m/s\n", s.status.name(), s.total_dv_kms * 1e3);
    if let Some(d) = s.nodes.first().filter(|n| n.kind == moonhop_ephem::shoot::NodeKind::Deploy) {
        t.push_str(&format!("    {:<8} {:<24}  correction manoeuvre {:.2} m/s\n", d.kind.name(), utc(d.tdb_s), s.deploy_dv_kms * 1e3));
    }
    for p in &s.periapses {
        t.push_str(&format!(
            "    {:<8} {:<24}  altitude {:>10.1} km  impulse {:>8.2} m/s  v-inf in {:.4} out {:.4} km/s\n",
            p.kind.name(),
            utc(p.tdb_s),
            p.alt_km,
            p.dv_kms * 1e3,
            p.vinf_in_kms,
            p.vinf_out_kms
        ));
    }
    t
}

/// A chain flown in DE421, as text under its model tables.
fn ephemeris_text(p: &Patched) -> String {
    let mut t = String::from("  in DE421:\n  leg  date                      name         status          tof_days   d_tof_d  beta_deg  vinf_f_kms\n");
    for (k, l) in p.legs.iter().enumerate() {
        t.push_str(&format!(
            "  {k:>3}  {:<24}  {:<11}  {:<14}  {:>9.4}  {:>8.4}  {:>8.3}  {:>10.6}\n",
            utc(l.departure_tdb_s),
            l.name,
            l.status.name(),
            l.tof_days,
            l.d_tof_days,
            l.beta_deg,
            l.vinf_f_kms
        ));
    }
    for (k, f) in p.flybys.iter().enumerate() {
        t.push_str(&format!(
            "  flyby before leg {}: bend {:.3} deg, periapsis altitude {:.1} km, impulse {:.2} m/s{}\n",
            k + 1,
            f.bend_deg,
            f.alt_km,
            f.dv_kms * 1e3,
            if f.feasible { "" } else { " (needs a lower periapsis)" }
        ));
    }
    match (&p.lost_reason, p.lost_leg) {
        (Some(r), _) => t.push_str(&format!("  lost: {r}\n")),
        (None, _) => t.push_str(&format!("  flyby impulses in DE421: {:.2} m/s\n", p.flyby_dv_kms() * 1e3)),
    }
    t
}

/// One flyby before leg `k` of a chain.
struct FlybyRow {
    leg: usize,
    theta_deg: f64,
    f: flyby::Flyby,
}

fn flybys(c: &FoundChain, start: &Start, min_alt_km: f64) -> Vec<FlybyRow> {
    let mut out = Vec::new();
    let mut vin = start.vinf_local_kms;
    for (k, l) in c.legs.iter().enumerate() {
        if let Some(a) = vin {
            let b = search::vinf_local(l.vinf_kms, l.lat0_deg, l.departure);
            if let Ok(f) = flyby::flyby(a, b, min_alt_km) {
                out.push(FlybyRow { leg: k, theta_deg: l.theta0_deg, f });
            }
        }
        vin = Some(search::vinf_local(l.vinf_f_kms, l.lat_f_deg, l.arrival));
    }
    out
}

/// A chain's legs and flybys. The flyby columns are those of Python's `Chain.flybys`: the
/// ballistic test of SPEC §5 within `vinf_tol_kms` (`feasible`, with the one-speed bend limit
/// and periapsis at the mean speed) and the two-speed powered flyby's impulse.
fn chain_json(c: &FoundChain, start: &Start, min_alt_km: f64, vinf_tol_kms: f64) -> serde_json::Value {
    let legs: Vec<serde_json::Value> = c
        .legs
        .iter()
        .enumerate()
        .map(|(k, l)| {
            serde_json::json!({
                "leg": k, "name": l.name, "vinf_kms": l.vinf_kms, "theta0_deg": l.theta0_deg,
                "departure": l.departure.as_char().to_string(), "lat0_deg": l.lat0_deg, "tof_days": l.tof_days,
                "vinf_f_kms": l.vinf_f_kms, "arrival": l.arrival.as_char().to_string(), "lat_f_deg": l.lat_f_deg,
                "theta_f_deg": l.theta_f_deg, "epoch_days": l.epoch_days, "branch_id": l.branch_id,
            })
        })
        .collect();
    let rows = flybys(c, start, min_alt_km);
    let fb: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "leg": r.leg, "theta_deg": r.theta_deg, "vinf_in_kms": r.f.vin_kms, "vinf_out_kms": r.f.vout_kms,
                "mismatch_kms": r.f.mismatch_kms(), "bend_deg": r.f.bend_rad.to_degrees(),
                "max_bend_deg": r.f.max_bend_mean_rad().to_degrees(), "rp_km": r.f.rp_mean_km(),
                "alt_km": r.f.rp_mean_km() - R_MOON, "feasible": r.f.ballistic(vinf_tol_kms),
                "powered_dv_kms": r.f.dv_or_nan(),
            })
        })
        .collect();
    serde_json::json!({
        "names": c.legs.iter().map(|l| l.name.as_str()).collect::<Vec<_>>(),
        "tof_days": c.tof_days,
        "vinf_final_kms": c.legs.last().map_or(f64::NAN, |l| l.vinf_f_kms),
        "total_dv_kms": total_dv_kms(&rows),
        "legs": legs,
        "flybys": fb,
    })
}

/// Sum of the powered-flyby impulses, km/s (NaN when a bend needs a lower periapsis).
fn total_dv_kms(rows: &[FlybyRow]) -> f64 {
    rows.iter().map(|r| r.f.dv_or_nan()).sum()
}

fn chain_text(k: usize, c: &FoundChain, start: &Start, min_alt_km: f64, vinf_tol_kms: f64) -> String {
    let names: Vec<&str> = c.legs.iter().map(|l| l.name.as_str()).collect();
    let vf = c.legs.last().map_or(f64::NAN, |l| l.vinf_f_kms);
    let fb = flybys(c, start, min_alt_km);
    let mut s = format!(
        "\nchain {k}: {} | {} legs, TOF {:.3} d, final v-infinity {:.6} km/s, flyby dv {:.1} m/s\n",
        names.join(" > "),
        c.legs.len(),
        c.tof_days,
        vf,
        total_dv_kms(&fb) * 1000.0
    );
    s.push_str(&format!(
        "{:>3} {:<10} {:>8} {:>10} {:>3} {:>10} {:>10} {:>10} {:>3} {:>10} {:>10} {:>10}\n",
        "leg", "name", "vinf_kms", "theta0_deg", "dep", "lat0_deg", "tof_days", "vinf_f_kms", "arr", "lat_f_deg", "theta_f_deg", "epoch_days"
    ));
    for (j, l) in c.legs.iter().enumerate() {
        s.push_str(&format!(
            "{:>3} {:<10} {:>8.3} {:>10.4} {:>3} {:>10.5} {:>10.4} {:>10.6} {:>3} {:>10.4} {:>10.4} {:>10.4}\n",
            j,
            l.name,
            l.vinf_kms,
            l.theta0_deg,
            l.departure.as_char(),
            l.lat0_deg,
            l.tof_days,
            l.vinf_f_kms,
            l.arrival.as_char(),
            l.lat_f_deg,
            l.theta_f_deg,
            l.epoch_days
        ));
    }
    if !fb.is_empty() {
        s.push_str(&format!(
            "{:>3} {:>10} {:>11} {:>12} {:>12} {:>9} {:>12} {:>10} {:>8} {:>9}\n",
            "leg", "theta_deg", "vinf_in_kms", "vinf_out_kms", "mismatch_kms", "bend_deg", "max_bend_deg", "alt_km", "feasible", "dv_m_s"
        ));
        for r in fb {
            s.push_str(&format!(
                "{:>3} {:>10.4} {:>11.6} {:>12.6} {:>12.6} {:>9.3} {:>12.3} {:>10.1} {:>8} {:>9.1}\n",
                r.leg,
                r.theta_deg,
                r.f.vin_kms,
                r.f.vout_kms,
                r.f.mismatch_kms(),
                r.f.bend_rad.to_degrees(),
                r.f.max_bend_mean_rad().to_degrees(),
                r.f.rp_mean_km() - R_MOON,
                r.f.ballistic(vinf_tol_kms),
                r.f.dv_or_nan() * 1000.0
            ));
        }
    }
    s
}
