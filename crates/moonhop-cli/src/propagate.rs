//! `moonhop propagate`: one departure from the Moon to its final state and arrival.

use crate::error::{InputError, under_flag};
use anyhow::Context;
use moonhop_core::globe::decompose_arrival;
use moonhop_core::jacobi::jacobi;
use moonhop_core::propagate::{final_eci, tof_s_from_days};
use moonhop_core::{Departure, Subscript, Tolerances};
use serde::Serialize;

/// Arguments of `moonhop propagate` (km/s, degrees, days).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Hyperbolic excess speed at departure, km/s (> 0).
    #[arg(long, value_name = "KM_S", allow_hyphen_values = true)]
    pub vinf_kms: f64,
    /// Solar phase angle of the Moon at departure (0 = full Moon), degrees.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub theta0_deg: f64,
    /// Departure direction: i (inward, lon = -90 deg) or o (outward, lon = +90 deg).
    #[arg(long, value_name = "i|o", allow_hyphen_values = true)]
    pub departure: String,
    /// Latitude on the v-infinity globe, degrees, in [-90, 90].
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub lat_deg: f64,
    /// Time of flight, days, in (0, 12427.57] (2^30 s, the longest propagation of the model).
    #[arg(long, value_name = "DAYS", allow_hyphen_values = true)]
    pub tof_days: f64,
    /// Relative tolerance of the integrator, in (0, 1) [default: 1e-12].
    #[arg(long, value_name = "R", allow_hyphen_values = true)]
    pub rtol: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The result, as printed (`eci` final state, arrival on the v-infinity globe).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub departure: String,
    pub lat_deg: f64,
    pub tof_days: f64,
    pub rtol: f64,
    pub x_km: f64,
    pub y_km: f64,
    pub vx_kms: f64,
    pub vy_kms: f64,
    /// Distance from the Moon's centre at `tof_days`, km.
    pub miss_km: f64,
    /// |v - vM| at `tof_days`, km/s.
    pub vinf_f_kms: f64,
    /// Arrival subscript: `o` if v-infinity points away from the Earth, else `i`.
    pub arrival: String,
    pub lat_f_deg: f64,
    /// Solar phase angle of the Moon at arrival, degrees, in [0, 360).
    pub theta_f_deg: f64,
    /// Accepted integrator steps.
    pub steps: usize,
    /// Jacobi constant of the departure state, km^2/s^2.
    pub jacobi_km2_s2: f64,
}

fn bad(flag: &'static str, value: f64, reason: &'static str) -> InputError {
    InputError::new(flag, value, reason)
}

fn check_positive(flag: &'static str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(bad(flag, v, "must be positive and finite")) }
}

/// Validates the arguments and builds the departure, the TOF in seconds and the tolerances.
pub fn prepare(args: &Args) -> anyhow::Result<(Departure, f64, Tolerances)> {
    check_positive("--vinf-kms", args.vinf_kms)?;
    if !args.theta0_deg.is_finite() {
        return Err(bad("--theta0-deg", args.theta0_deg, "must be finite").into());
    }
    if !(args.lat_deg.is_finite() && (-90.0..=90.0).contains(&args.lat_deg)) {
        return Err(bad("--lat-deg", args.lat_deg, "must be finite and lie in [-90, 90]").into());
    }
    let tof_s = tof_s_from_days(args.tof_days).map_err(under_flag)?;
    let mut tol = Tolerances::default();
    if let Some(r) = args.rtol {
        if !(r.is_finite() && r > 0.0 && r < 1.0) {
            return Err(bad("--rtol", r, "must lie in (0, 1)").into());
        }
        tol = Tolerances::with_rtol(r);
        tol.validate().map_err(under_flag)?;
    }
    let sub = Subscript::parse(&args.departure).context("invalid --departure")?;
    let dep = Departure::new(args.vinf_kms, args.theta0_deg.to_radians(), sub, args.lat_deg.to_radians()).map_err(under_flag)?;
    Ok((dep, tof_s, tol))
}

/// Propagates the departure of `args` and decomposes its arrival.
pub fn compute(args: &Args) -> anyhow::Result<Report> {
    let (dep, tof_s, tol) = prepare(args)?;
    let y0 = dep.state_se_rot();
    let end = final_eci(&dep, tof_s, false, &tol).context("propagation failed")?;
    let s = end.state;
    let arr = decompose_arrival(dep.theta0_rad, tof_s, &s);
    Ok(Report {
        vinf_kms: args.vinf_kms,
        theta0_deg: args.theta0_deg,
        departure: dep.subscript.as_char().to_string(),
        lat_deg: args.lat_deg,
        tof_days: args.tof_days,
        rtol: tol.rtol,
        x_km: s[0],
        y_km: s[1],
        vx_kms: s[2],
        vy_kms: s[3],
        miss_km: end.miss_km,
        vinf_f_kms: arr.vinf_kms,
        arrival: arr.subscript.as_char().to_string(),
        lat_f_deg: arr.lat_rad.to_degrees(),
        theta_f_deg: arr.theta_rad.to_degrees(),
        steps: end.steps,
        jacobi_km2_s2: jacobi(&y0),
    })
}

/// Renders a report as aligned `name value` lines (rounded; `--json` keeps every digit).
pub fn to_text(r: &Report) -> String {
    let rows: [(&str, String); 13] = [
        (
            "departure",
            format!("vinf {} km/s, theta0 {} deg, {}, lat {} deg", r.vinf_kms, r.theta0_deg, r.departure, r.lat_deg),
        ),
        ("tof_days", r.tof_days.to_string()),
        ("x_km", format!("{:.6}", r.x_km)),
        ("y_km", format!("{:.6}", r.y_km)),
        ("vx_kms", format!("{:.12}", r.vx_kms)),
        ("vy_kms", format!("{:.12}", r.vy_kms)),
        ("miss_km", format!("{:.3e}", r.miss_km)),
        ("vinf_f_kms", format!("{:.12}", r.vinf_f_kms)),
        ("arrival", r.arrival.clone()),
        ("lat_f_deg", format!("{:.9}", r.lat_f_deg)),
        ("theta_f_deg", format!("{:.9}", r.theta_f_deg)),
        ("steps", format!("{} (rtol {:e})", r.steps, r.rtol)),
        ("jacobi_km2_s2", format!("{:.12}", r.jacobi_km2_s2)),
    ];
    let mut out = String::from("final state in eci at tof_days; arrival on the v-infinity globe\n");
    for (k, v) in &rows {
        out.push_str(&format!("{k:<14} {v}\n"));
    }
    out
}

/// Runs `moonhop propagate`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let report = compute(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", to_text(&report));
    }
    Ok(())
}
