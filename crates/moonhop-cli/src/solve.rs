//! `moonhop solve`: every transfer of one geometry (the "Lambert-like" query).

use crate::error::{InputError, under_flag};
use anyhow::Context;
use moonhop_core::{Departure, Subscript};
use moonhop_db::{query, schema};
use moonhop_families::{FamilyError, ScanConfig, SolveFilter, solve};

/// Arguments of `moonhop solve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Departure v-infinity, km/s.
    #[arg(long, allow_hyphen_values = true)]
    pub vinf_kms: f64,
    /// Solar phase angle of the Moon at departure, deg.
    #[arg(long, allow_hyphen_values = true)]
    pub theta0_deg: f64,
    /// Departure subscript: i (inward) or o (outward).
    #[arg(long, allow_hyphen_values = true)]
    pub departure: String,
    /// Longest time of flight, days.
    #[arg(long, allow_hyphen_values = true)]
    pub max_tof_days: f64,
    /// Latitude grid step of the scan, deg.
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    pub lat_step_deg: f64,
    /// Drop transfers with more revolutions.
    #[arg(long, allow_hyphen_values = true)]
    pub max_revs: Option<u32>,
    /// Perigees below this altitude are Earth impacts, km.
    #[arg(long, default_value_t = 100.0, allow_hyphen_values = true)]
    pub impact_alt_km: f64,
    /// Keep transfers that pass below the impact altitude (status earth_impact).
    #[arg(long)]
    pub keep_impacts: bool,
    /// Print a JSON envelope (as `moonhop query --json`) instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn input(flag: &'static str, value: f64, reason: &'static str) -> InputError {
    InputError::new(flag, value, reason)
}

/// Runs the solve and prints the transfers, sorted by TOF.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if !(args.vinf_kms.is_finite() && args.vinf_kms > 0.0) {
        return Err(input("--vinf-kms", args.vinf_kms, "must be positive and finite").into());
    }
    if !args.theta0_deg.is_finite() {
        return Err(input("--theta0-deg", args.theta0_deg, "must be finite").into());
    }
    let sub = Subscript::parse(&args.departure).context("invalid --departure")?;
    let cfg = ScanConfig {
        lat_step_deg: args.lat_step_deg,
        max_tof_days: args.max_tof_days,
        impact_alt_km: args.impact_alt_km,
        ..ScanConfig::default()
    };
    if let Err(e) = cfg.validate() {
        return Err(match e {
            FamilyError::InvalidInput { name, value, reason } => {
                InputError::of_setting(name, value, reason).into()
            }
            FamilyError::Core(c) => c.into(),
            other @ FamilyError::InvalidPattern { .. } => anyhow::Error::new(other),
        });
    }
    let dep = Departure::new(args.vinf_kms, args.theta0_deg.to_radians(), sub, 0.0).map_err(under_flag)?;
    let rows = solve(&dep, &cfg).map_err(|e| anyhow::anyhow!(e))?;
    let rows = SolveFilter { keep_impacts: args.keep_impacts, max_revs: args.max_revs }.apply(rows);
    let refs: Vec<_> = rows.iter().collect();
    let out = if args.json {
        serde_json::to_string(&schema::envelope("moonhop solve", None, &refs))? + "\n"
    } else {
        query::to_table(&refs)
    };
    use std::io::Write;
    let mut so = std::io::stdout().lock();
    // A closed pipe (e.g. `| head`) is not an error.
    let _ = so.write_all(out.as_bytes());
    Ok(())
}
