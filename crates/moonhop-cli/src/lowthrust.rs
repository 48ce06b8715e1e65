//! `moonhop lowthrust fly`: an arc table of thrust arcs flown from a release in DE421 with the
//! Moon's gravity (`moonhop_ephem::thrust_track::fly_release`), the Sun optionally moved along
//! its apparent orbit (Horyu-VI's configurations).

use crate::ephem::open;
use crate::error::InputError;
use moonhop_ephem::arc_table;
use moonhop_ephem::oem::{OemHeader, thrust_arc_segments, write_oem_file};
use moonhop_ephem::sampling::Sampling;
use moonhop_ephem::shadow::Occulter;
use moonhop_ephem::thrust::{FlightStatus, Segment, Settings, Spacecraft, ThrustFrame};
use moonhop_ephem::thrust_track::{Impact, ReleaseFlight, fly_release};
use moonhop_ephem::time::{from_tdb_seconds, parse_tdb_seconds, to_utc_string};
use std::path::PathBuf;

/// Low-thrust trajectories: thrust arcs flown from a release.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Fly an arc table (durations and ICRF angles, as Horyu-VI's paper prints them) from a
    /// release in DE421 with the Moon's gravity; print the arcs as flown, the close approaches
    /// to the Moon and the propellant.
    Fly(FlyArgs),
    /// Design a loose lunar capture from a guess arc table: multiple shooting over the arcs cut
    /// into segments, solved by sequential convex programming with Clarabel in DE421 with the
    /// Moon's gravity; print the status, the propellant, the end's elements and the design.
    Capture(CaptureArgs),
}

/// The spacecraft presets of `moonhop_ephem::thrust::Spacecraft`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// 14 kg wet, 1.5 kg of propellant, 0.65 mN at 1,200 s, solar-electric.
    LunahMap,
    /// 20 kg, the 3 kg tank, 600 uN at 1,000 s, solar-electric.
    HoryuVi,
}

/// Where a low-thrust flight starts and with what: the release, the arc table, the Sun's
/// configuration, the spacecraft and the kernel (shared by `fly` and `capture`).
#[derive(Debug, clap::Args)]
pub struct Source {
    /// The release's date, ISO 8601 (UTC unless it names a time scale: "2017-12-15T14:56:42.2 TDB").
    #[arg(long, value_name = "DATE", allow_hyphen_values = true)]
    pub date: String,
    #[command(flatten)]
    pub release: crate::ephem::ReleaseArgs,
    /// The arc table: one arc per line, "duration_days alpha_deg beta_deg [throttle]" (ICRF angles).
    #[arg(long, value_name = "FILE", allow_hyphen_values = true, conflicts_with = "horyu_table", required_unless_present = "horyu_table")]
    pub arcs: Option<PathBuf>,
    /// Horyu-VI's Table 1, 2 or 3 as its trajectory paper prints it.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub horyu_table: Option<i64>,
    /// Move the Sun along its apparent orbit by this step of true anomaly from its DE421
    /// position at the release, deg (Horyu-VI's Table 1: -30).
    #[arg(long, value_name = "D", default_value_t = 0.0, allow_hyphen_values = true)]
    pub sun_shift_deg: f64,
    /// A spacecraft preset (default: horyu-vi, unless the engine is given by the flags below).
    #[arg(long, value_enum, allow_hyphen_values = true, conflicts_with_all = ["thrust_n", "isp_s", "mass_kg", "propellant_kg"])]
    pub spacecraft: Option<Preset>,
    /// The engine's thrust, N (with --isp-s, --mass-kg and --propellant-kg; solar-electric).
    #[arg(long, value_name = "N", allow_hyphen_values = true, requires_all = ["isp_s", "mass_kg", "propellant_kg"])]
    pub thrust_n: Option<f64>,
    /// The specific impulse, s.
    #[arg(long, value_name = "S", allow_hyphen_values = true, requires = "thrust_n")]
    pub isp_s: Option<f64>,
    /// The wet mass at release, kg.
    #[arg(long, value_name = "KG", allow_hyphen_values = true, requires = "thrust_n")]
    pub mass_kg: Option<f64>,
    /// The propellant that may be used, kg.
    #[arg(long, value_name = "KG", allow_hyphen_values = true, requires = "thrust_n")]
    pub propellant_kg: Option<f64>,
    /// The DE421 kernel (default: $MOONHOP_EPHEMERIS, then skyfield-data's de421.bsp).
    #[arg(long, value_name = "PATH", allow_hyphen_values = true)]
    pub ephemeris: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct FlyArgs {
    #[command(flatten)]
    pub source: Source,
    /// A coast flown after the last arc, days.
    #[arg(long, value_name = "N", default_value_t = 0.0, allow_hyphen_values = true)]
    pub coast_after_days: f64,
    /// Write the trajectory as a CCSDS OEM file (KVN, EARTH, ICRF, TDB; one segment per arc;
    /// no mass: an OEM carries states only).
    #[arg(long, value_name = "FILE")]
    pub oem: Option<PathBuf>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct CaptureArgs {
    #[command(flatten)]
    pub source: Source,
    /// The capture's periapsis altitude above the Moon's mean radius, km.
    #[arg(long, value_name = "KM", default_value_t = 200.0, allow_hyphen_values = true)]
    pub periapsis_alt_km: f64,
    /// The largest osculating eccentricity about the Moon at that periapsis (below 1).
    #[arg(long, value_name = "E", default_value_t = 0.95, allow_hyphen_values = true)]
    pub max_eccentricity: f64,
    /// An inclination band to the lunar equator, "LO,HI" deg (Horyu-VI's equatorial orbit: 0,30).
    #[arg(long, value_name = "LO,HI", allow_hyphen_values = true)]
    pub incl_band_deg: Option<String>,
    /// Cut the arcs into segments of at most this many days (the multiple-shooting nodes).
    #[arg(long, value_name = "D", default_value_t = 2.0, allow_hyphen_values = true)]
    pub segment_days: f64,
    /// Iterations (convex steps) at most.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub max_iterations: usize,
    /// Minimise the time of flight instead of the propellant.
    #[arg(long)]
    pub min_time: bool,
    /// Write the design as an arc table (for `moonhop lowthrust fly --arcs FILE`).
    #[arg(long, value_name = "FILE")]
    pub out_arcs: Option<PathBuf>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

impl Source {
    /// The release's epoch (TDB s) of `--date`.
    fn epoch(&self) -> anyhow::Result<f64> {
        Ok(parse_tdb_seconds(&self.date).map_err(|e| InputError::new("--date", &self.date, e.to_string()))?)
    }

    /// A flight's or a design's error in terms of these flags: the release's position, the
    /// Sun's step (not finite, or moving the Sun outside the kernel), then the release's own.
    fn error(&self, e: moonhop_ephem::EphemError) -> anyhow::Error {
        match e {
            moonhop_ephem::EphemError::InvalidInput { name: "release position", value, reason } => {
                let flag = if self.release.release_state.is_some() { "--release-state" } else { "--release-elements" };
                InputError::new(flag, value, reason).into()
            }
            moonhop_ephem::EphemError::OutOfRange { date, start, end } if date.contains("where the Sun moved") => {
                InputError::new("--sun-shift-deg", self.sun_shift_deg, format!("moves the Sun to {date}, outside the kernel's range {start} to {end}")).into()
            }
            moonhop_ephem::EphemError::InvalidInput { name: "sun_shift_deg", value, reason } => InputError::new("--sun-shift-deg", value, reason).into(),
            other => self.release.error(other),
        }
    }
}

fn utc(tdb_s: f64) -> String {
    to_utc_string(from_tdb_seconds(tdb_s))
}

fn body(b: Occulter) -> &'static str {
    match b {
        Occulter::Earth => "earth",
        Occulter::Moon => "moon",
    }
}

/// The spacecraft of the flags.
fn spacecraft(args: &Source) -> anyhow::Result<Spacecraft> {
    let sc = match (args.spacecraft, args.thrust_n) {
        (Some(Preset::LunahMap), _) => Spacecraft::LUNAH_MAP,
        (Some(Preset::HoryuVi), _) | (None, None) => Spacecraft::HORYU_VI,
        (None, Some(thrust_n)) => Spacecraft {
            thrust_n,
            isp_s: args.isp_s.unwrap_or(f64::NAN),
            wet_mass_kg: args.mass_kg.unwrap_or(f64::NAN),
            propellant_kg: args.propellant_kg.unwrap_or(f64::NAN),
            solar_electric: true,
        },
    };
    sc.validate().map_err(|e| match e {
        moonhop_ephem::EphemError::InvalidInput { name, value, reason } => {
            let flag = match name {
                "wet_mass_kg" => "--mass-kg",
                "thrust_n" => "--thrust-n",
                "isp_s" => "--isp-s",
                _ => "--propellant-kg",
            };
            anyhow::Error::from(InputError::new(flag, value, reason))
        }
        other => other.into(),
    })?;
    Ok(sc)
}

/// The arcs of `--arcs FILE` or `--horyu-table N`.
fn arcs(args: &Source) -> anyhow::Result<Vec<arc_table::Arc>> {
    let (flag, given, text) = match (&args.arcs, args.horyu_table) {
        (Some(p), _) => {
            let text = std::fs::read_to_string(p).map_err(|e| InputError::new("--arcs", p.display(), format!("cannot be read: {e}")))?;
            ("--arcs", p.display().to_string(), text)
        }
        (None, Some(n)) => {
            let text = match n {
                1 => arc_table::HORYU_VI_TABLE_1,
                2 => arc_table::HORYU_VI_TABLE_2,
                3 => arc_table::HORYU_VI_TABLE_3,
                _ => return Err(InputError::new("--horyu-table", n, "Horyu-VI's paper prints Tables 1, 2 and 3").into()),
            };
            ("--horyu-table", n.to_string(), text.to_string())
        }
        (None, None) => return Err(InputError::new("--arcs", "", "give --arcs FILE or --horyu-table N").into()),
    };
    let arcs = arc_table::parse(&text).map_err(|e| InputError::new(flag, &given, e.to_string()))?;
    if arcs.is_empty() {
        return Err(InputError::new(flag, given, "has no arc").into());
    }
    Ok(arcs)
}

fn status(f: &ReleaseFlight) -> &'static str {
    match (f.track.impact, f.track.flight.status) {
        (Some(Impact::Moon), _) => "moon_impact",
        (Some(Impact::Earth), _) => "earth_impact",
        (None, FlightStatus::PropellantExhausted { .. }) => "propellant_exhausted",
        (None, FlightStatus::Completed) => "completed",
    }
}

/// `moonhop lowthrust`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Fly(a) => run_fly(a),
        Command::Capture(a) => run_capture(a),
    }
}

/// `moonhop lowthrust fly`.
pub fn run_fly(args: &FlyArgs) -> anyhow::Result<()> {
    let t0 = args.source.epoch()?;
    if !(args.coast_after_days.is_finite() && args.coast_after_days >= 0.0 && args.coast_after_days <= moonhop_ephem::thrust_track::MAX_DAYS) {
        return Err(InputError::new("--coast-after-days", args.coast_after_days, "must be finite, >= 0 and at most 1000").into());
    }
    let sc = spacecraft(&args.source)?;
    let table = arcs(&args.source)?;
    let mut segments: Vec<Segment> = arc_table::to_segments(&table)?;
    if args.coast_after_days > 0.0 {
        segments.push(Segment::coast(args.coast_after_days * 86_400.0));
    }
    let release = args.source.release.at(t0)?;
    let eph = open(args.source.ephemeris.as_deref())?;
    let f = fly_release(&eph, &sc, &release, &segments, args.source.sun_shift_deg, &Settings::default(), &Sampling::default()).map_err(|e| match e {
        // A flight too long because of the coast.
        moonhop_ephem::EphemError::InvalidInput { name: "segments", value, reason } if args.coast_after_days > 0.0 => {
            InputError::new("--coast-after-days", args.coast_after_days, format!("makes the flight {value}: {reason}")).into()
        }
        other => args.source.error(other),
    })?;
    if let Some(path) = &args.oem {
        let samples: Vec<(f64, [f64; 6], usize)> = f.samples.iter().map(|s| (s.tdb_s, std::array::from_fn(|i| s.sample.y[i]), s.sample.segment)).collect();
        let mut header = OemHeader::new("MOONHOP", "MOONHOP");
        header.comments = vec![
            format!("moonhop lowthrust fly: arcs flown in DE421 with the Moon's gravity, Sun moved {} deg", args.source.sun_shift_deg),
            format!("propellant {:.6} kg; the mass is not in this file (an OEM carries states only)", sc.wet_mass_kg - f.track.flight.y[6]),
        ];
        write_oem_file(path, &header, &thrust_arc_segments(&samples))?;
    }
    let tr = &f.track;
    let used = sc.wet_mass_kg - tr.flight.y[6];
    let end_tdb = release.tdb_s + tr.flight.t_s;
    if args.json {
        let arcs: Vec<serde_json::Value> = tr
            .arcs
            .iter()
            .map(|a| {
                serde_json::json!({
                    "arc": a.segment + 1,
                    "start_utc": utc(release.tdb_s + a.t0_s),
                    "end_utc": utc(release.tdb_s + a.t1_s),
                    "start_tdb_s": release.tdb_s + a.t0_s,
                    "end_tdb_s": release.tdb_s + a.t1_s,
                    "thrusting": a.thrusting,
                    "shadow": a.shadow.map(body),
                    "throttle": if a.thrusting { a.throttle } else { 0.0 },
                    "frame": match a.frame { ThrustFrame::Icrf => "icrf", ThrustFrame::EarthVelocity => "earth_velocity", ThrustFrame::MoonVelocity => "moon_velocity" },
                    "direction_icrf": a.direction_icrf,
                })
            })
            .collect();
        let approaches: Vec<serde_json::Value> = tr
            .approaches
            .iter()
            .map(|p| {
                serde_json::json!({
                    "utc": utc(release.tdb_s + p.t_s),
                    "tdb_s": release.tdb_s + p.t_s,
                    "since_release_days": p.t_s / 86_400.0,
                    "distance_km": p.distance_km,
                    "alt_km": p.alt_km,
                    "ecc": p.ecc,
                    "vinf_kms": if p.vinf_kms.is_finite() { serde_json::json!(p.vinf_kms) } else { serde_json::Value::Null },
                    "impact": p.impact,
                    "inside_soi": p.inside_soi,
                    "state": p.y,
                })
            })
            .collect();
        let out = serde_json::json!({
            "ephemeris": eph.path().display().to_string(),
            "release": { "utc": utc(release.tdb_s), "tdb_s": release.tdb_s, "state": release.state() },
            "spacecraft": { "wet_mass_kg": sc.wet_mass_kg, "thrust_n": sc.thrust_n, "isp_s": sc.isp_s, "propellant_kg": sc.propellant_kg, "solar_electric": sc.solar_electric },
            "sun_shift_deg": args.source.sun_shift_deg,
            "theta_sm0_deg": f.theta_sm0_deg,
            "status": status(&f),
            "end": { "utc": utc(end_tdb), "tdb_s": end_tdb, "state": tr.flight.y, "tof_days": tr.flight.t_s / 86_400.0 },
            "propellant_kg": used,
            "delta_v_kms": sc.delta_v_kms(tr.flight.y[6]),
            "burn_days": tr.flight.burn_s / 86_400.0,
            "shadow_crossings": tr.flight.shadows.len(),
            "arcs": arcs,
            "approaches": approaches,
            "oem": args.oem.as_ref().map(|p| p.display().to_string()),
        });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut s = format!(
        "release {}; Sun moved {} deg (theta_sm0 {:+.3} deg); status {}\n",
        utc(release.tdb_s),
        args.source.sun_shift_deg,
        f.theta_sm0_deg,
        status(&f)
    );
    s += &format!("{:>3} {:<24} {:<24} {:>8} {:<14} {:>8} {:>8} {:>8}\n", "arc", "start_utc", "end_utc", "days", "engine", "dir_x", "dir_y", "dir_z");
    for a in &tr.arcs {
        let engine = match (a.thrusting, a.shadow) {
            (true, _) => "on".to_string(),
            (false, Some(b)) => format!("off ({} shadow)", body(b)),
            (false, None) => "coast".to_string(),
        };
        let d = a.direction_icrf;
        s += &format!(
            "{:>3} {:<24} {:<24} {:>8.3} {:<14} {:>8.4} {:>8.4} {:>8.4}\n",
            a.segment + 1,
            utc(release.tdb_s + a.t0_s),
            utc(release.tdb_s + a.t1_s),
            (a.t1_s - a.t0_s) / 86_400.0,
            engine,
            d[0],
            d[1],
            d[2]
        );
    }
    s += &format!("\n{:>3} {:<24} {:>8} {:>12} {:>12} {:>8} {:>9}\n", "#", "closest_utc", "day", "distance_km", "alt_km", "ecc", "vinf_kms");
    for (k, p) in tr.approaches.iter().enumerate() {
        s += &format!(
            "{:>3} {:<24} {:>8.3} {:>12.1} {:>12.1} {:>8.4} {:>9.4}{}\n",
            k + 1,
            utc(release.tdb_s + p.t_s),
            p.t_s / 86_400.0,
            p.distance_km,
            p.alt_km,
            p.ecc,
            p.vinf_kms,
            if p.impact { " (impact)" } else { "" }
        );
    }
    s += &format!(
        "\npropellant {:.4} kg of {} kg (delta-v {:.2} m/s); engine on {:.3} d of {:.3} d; {} shadow crossings; end {}\n",
        used,
        sc.propellant_kg,
        sc.delta_v_kms(tr.flight.y[6]) * 1e3,
        tr.flight.burn_s / 86_400.0,
        tr.flight.t_s / 86_400.0,
        tr.flight.shadows.len(),
        utc(end_tdb)
    );
    crate::db::print(&s)
}

/// `moonhop lowthrust capture`.
pub fn run_capture(args: &CaptureArgs) -> anyhow::Result<()> {
    use moonhop_ephem::shoot::lowthrust::{self as lt, Capture, Objective, Problem, Target};
    use std::io::IsTerminal;
    const DAY: f64 = 86_400.0;
    let src = &args.source;
    let t0 = src.epoch()?;
    let band = match &args.incl_band_deg {
        None => None,
        Some(t) => {
            let v: Vec<Option<f64>> = t.split(',').map(|x| x.trim().parse().ok()).collect();
            match v[..] {
                [Some(lo), Some(hi)] => Some((lo, hi)),
                _ => return Err(InputError::new("--incl-band-deg", t, "expected LO,HI in degrees").into()),
            }
        }
    };
    let sc = spacecraft(src)?;
    let table = arcs(src)?;
    let segments = arc_table::to_segments(&table)?;
    let plans = lt::plans_of(&segments, args.segment_days * DAY, lt::DESIGN_DURATION_BOUNDS).map_err(|e| match e {
        moonhop_ephem::EphemError::InvalidInput { name: "max_piece_s", reason, .. } => InputError::new("--segment-days", args.segment_days, reason).into(),
        other => anyhow::Error::from(other),
    })?;
    let release = src.release.at(t0)?;
    let eph = open(src.ephemeris.as_deref())?;
    let problem = Problem {
        spacecraft: sc,
        release,
        segments: plans,
        target: Target::Capture(Capture { periapsis_alt_km: args.periapsis_alt_km, max_eccentricity: args.max_eccentricity, incl_band_deg: band }),
        objective: if args.min_time { Objective::TimeOfFlight } else { Objective::Propellant },
        sun_shift_deg: src.sun_shift_deg,
        nodes: None,
    };
    let set = lt::Settings { max_iterations: args.max_iterations, ..lt::Settings::design() };
    let target = if std::io::stderr().is_terminal() { indicatif::ProgressDrawTarget::stderr() } else { indicatif::ProgressDrawTarget::hidden() };
    let pb = indicatif::ProgressBar::with_draw_target(Some(set.max_iterations as u64), target);
    let s = lt::solve_with(&eph, &problem, &set, |it| {
        pb.inc(1);
        pb.set_message(format!("largest row {:.3e} km, propellant {:.4} kg", it.max_defect_km, it.propellant_kg));
    })
    .map_err(|e| match e {
        moonhop_ephem::EphemError::InvalidInput { name: "periapsis_alt_km", value, reason } => InputError::new("--periapsis-alt-km", value, reason).into(),
        moonhop_ephem::EphemError::InvalidInput { name: "max_eccentricity", value, reason } => InputError::new("--max-eccentricity", value, reason).into(),
        moonhop_ephem::EphemError::InvalidInput { name: "incl_band_deg", value, reason } => InputError::new("--incl-band-deg", value, reason).into(),
        moonhop_ephem::EphemError::InvalidInput { name: "max_iterations", value, reason } => InputError::new("--max-iterations", value, reason).into(),
        other => src.error(other),
    })?;
    pb.finish_and_clear();
    let designed: Vec<arc_table::Arc> = s.segments.iter().map(arc_table::Arc::from_segment).collect::<Result<_, _>>()?;
    let mut text = String::from("# duration_days alpha_deg beta_deg throttle (ICRF): moonhop lowthrust capture\n");
    for a in &designed {
        text += &format!("{:.12} {:.12} {:.12} {:.12}\n", a.duration_days, a.alpha_deg, a.beta_deg, a.throttle);
    }
    if let Some(path) = &args.out_arcs {
        std::fs::write(path, &text).map_err(|e| InputError::new("--out-arcs", path.display(), format!("cannot be written: {e}")))?;
    }
    let end_tdb = release.tdb_s + s.tof_s;
    if args.json {
        let out = serde_json::json!({
            "ephemeris": eph.path().display().to_string(),
            "release": { "utc": utc(release.tdb_s), "tdb_s": release.tdb_s, "state": release.state() },
            "spacecraft": { "wet_mass_kg": sc.wet_mass_kg, "thrust_n": sc.thrust_n, "isp_s": sc.isp_s, "propellant_kg": sc.propellant_kg, "solar_electric": sc.solar_electric },
            "sun_shift_deg": src.sun_shift_deg,
            "status": s.status.name(),
            "iterations": s.iterations,
            "max_defect_km": s.max_defect_km,
            "propellant_kg": s.propellant_kg,
            "tof_days": s.tof_s / DAY,
            "end": { "utc": utc(end_tdb), "tdb_s": end_tdb, "alt_km": s.end.alt_km, "radial_speed_kms": s.end.radial_speed_kms, "eccentricity": s.end.eccentricity, "incl_lunar_equator_deg": s.end.incl_lunar_equator_deg },
            "arcs": designed.iter().map(|a| serde_json::json!({"duration_days": a.duration_days, "alpha_deg": a.alpha_deg, "beta_deg": a.beta_deg, "throttle": a.throttle})).collect::<Vec<_>>(),
            "out_arcs": args.out_arcs.as_ref().map(|p| p.display().to_string()),
        });
        return crate::db::print(&(serde_json::to_string(&out)? + "\n"));
    }
    let mut out = format!(
        "capture design from {}: status {} after {} iterations; largest row {:.3e} km\ntime of flight {:.3} d (end {}); propellant {:.4} kg of {} kg\nend: altitude {:.3} km, radial speed {:.4} m/s, e {:.4}, inclination to the lunar equator {:.2} deg\n\n",
        utc(release.tdb_s),
        s.status.name(),
        s.iterations,
        s.max_defect_km,
        s.tof_s / DAY,
        utc(end_tdb),
        s.propellant_kg,
        sc.propellant_kg,
        s.end.alt_km,
        s.end.radial_speed_kms * 1e3,
        s.end.eccentricity,
        s.end.incl_lunar_equator_deg
    );
    out += &text;
    crate::db::print(&out)
}
