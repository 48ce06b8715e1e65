//! Launch windows: the best chain that flies from each date of a range (a launch slip of days
//! to weeks), for each objective asked (the best escape, highest real final v-infinity; the
//! best capture, lowest real impulses plus capture burn).
//!
//! Each (date, objective) is one job: the date's solar phase in DE421, the model search from
//! an encounter at it with the release speed ([`moonhop_chains::search`], asked for
//! [`Settings::pool`](crate::fly::Settings::pool) candidates, legs of at most
//! [`DEFAULT_MAX_LEG_REVS`] revolutions and of at most [`default_max_legs`] legs unless the
//! options say otherwise), then [`fly`]: the
//! screen, the flights with the Moon's gravity, the chains that fly ranked by their real cost.
//! The first of them is the date's answer. Jobs run in parallel (rayon) and are independent:
//! a row depends only on its date, objective and the settings, so a sweep split in any way (over
//! threads, or over machines by the Python package's Dask path) gives the same rows. A job
//! whose search or flights fail keeps its row, with the error.

use moonhop_chains::exact::Settings as ExactSettings;
use moonhop_chains::search::{Objective, SearchOptions, Start, search};
use moonhop_chains::segments::BranchIndex;
use moonhop_core::constants::SECONDS_PER_DAY;
use rayon::prelude::*;

use crate::fly::{DEFAULT_MAX_LEG_REVS, Outcome, Settings as FlySettings, default_max_legs, fly, table_legs};
use crate::shoot::NodeKind;
use crate::time::{TdbSeconds, from_tdb_seconds, tdb_seconds};
use hifitime::{TimeScale, Unit};
use crate::{EphemError, Ephemeris, Result};

/// The columns of a sweep's rows as the CLI (`--csv`, `--json`) and the Python package
/// (`moonhop.chains.launch_window`) give them: [`Row`]'s fields with [`Best`]'s flattened
/// (`names` joined by ` > `), `date` in UTC.
pub const COLUMNS: [&str; 16] = [
    "date", "tdb_s", "theta_deg", "objective", "candidates", "tried", "fly", "screened", "names", "model_rank", "real_cost", "final_vinf_kms",
    "dv_kms", "tof_days", "end_alt_km", "error",
];

/// Most dates of one sweep.
pub const MAX_DATES: usize = 10_000;

/// The dates of a sweep: `from`, then every `step_days` of UTC (the same clock time each day
/// for whole days, leap seconds counted) while at most `to` (TDB seconds).
pub fn dates(from: TdbSeconds, to: TdbSeconds, step_days: f64) -> Result<Vec<TdbSeconds>> {
    let bad = |name, value: f64, reason| EphemError::InvalidInput { name, value: value.to_string(), reason };
    if !(step_days.is_finite() && step_days > 0.0) {
        return Err(bad("step_days", step_days, "must be positive and finite"));
    }
    if !(to >= from) {
        return Err(bad("to", to, "must not come before the first date"));
    }
    let n = ((to - from) / (step_days * SECONDS_PER_DAY) + 1e-9).floor() as usize + 1;
    if n > MAX_DATES {
        return Err(bad("step_days", step_days, "gives more than 10,000 dates (moonhop_ephem::sweep::MAX_DATES)"));
    }
    let utc = from_tdb_seconds(from).to_time_scale(TimeScale::UTC);
    Ok((0..n)
        .map(|k| tdb_seconds(utc + Unit::Day * (k as f64 * step_days)))
        .take_while(|&t| t <= to + 1e-3)
        .collect())
}

/// The best chain that flies from one date.
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    /// Its legs' family names.
    pub names: Vec<String>,
    /// Its rank in the model search (0 the first).
    pub model_rank: usize,
    /// [`crate::fly::real_cost`] (smaller is better).
    pub real_cost: f64,
    /// The osculating v-infinity at the last periapsis, km/s.
    pub final_vinf_kms: f64,
    /// The impulses of the flight (release, flybys), km/s.
    pub dv_kms: f64,
    /// Time from the date to the last periapsis, days.
    pub tof_days: f64,
    /// Altitude of the last periapsis, km.
    pub end_alt_km: f64,
}

/// One (date, objective) of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub tdb_s: TdbSeconds,
    /// The date's solar phase, deg.
    pub theta_deg: f64,
    pub objective: Objective,
    /// Candidates the search proposed, flown, that fly, and dropped by the screen.
    pub candidates: usize,
    pub tried: usize,
    pub fly: usize,
    pub screened: usize,
    /// The best chain that flies (`None`: none flew, or `error`).
    pub best: Option<Best>,
    /// Why the job failed (the search or the flights).
    pub error: Option<String>,
}

/// Every (date, objective) of `dates` x `objectives`, date-major (the order of the rows), in
/// parallel; `progress` is called once per finished job (from any thread). The search starts
/// at an encounter at each date's phase with speed `vinf_kms`; `opt` gives the rest of the
/// search (its `objective` and `top` are set per job, its `max_legs` by `max_legs` or else
/// [`default_max_legs`] of the job's objective), `set` the flights.
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    dates: &[TdbSeconds],
    vinf_kms: f64,
    objectives: &[Objective],
    max_legs: Option<usize>,
    opt: &SearchOptions,
    set: &FlySettings,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Row>> {
    set.validate()?;
    if !(vinf_kms.is_finite() && vinf_kms > 0.0) {
        return Err(EphemError::InvalidInput { name: "vinf_kms", value: vinf_kms.to_string(), reason: "must be positive and finite" });
    }
    for &t in dates {
        eph.check_epoch(t)?;
    }
    let jobs: Vec<(TdbSeconds, Objective)> = dates.iter().flat_map(|&t| objectives.iter().map(move |&o| (t, o))).collect();
    jobs.par_iter()
        .map(|&(t, objective)| {
            let o = SearchOptions { max_legs: max_legs.unwrap_or(default_max_legs(objective)), ..opt.clone() };
            let r = one(eph, index, exact, t, vinf_kms, objective, &o, set);
            progress();
            r
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn one(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    t: TdbSeconds,
    vinf_kms: f64,
    objective: Objective,
    opt: &SearchOptions,
    set: &FlySettings,
) -> Result<Row> {
    let theta_deg = eph.phase_deg(t)?;
    let mut row = Row { tdb_s: t, theta_deg, objective, candidates: 0, tried: 0, fly: 0, screened: 0, best: None, error: None };
    let start = Start { theta_deg, epoch_days: 0.0, vinf_local_kms: None, vinf_kms };
    let o = SearchOptions { objective, top: set.pool(), max_leg_revs: opt.max_leg_revs.or(Some(DEFAULT_MAX_LEG_REVS)), ..opt.clone() };
    let found = match search(index, &start, &o) {
        Ok(f) => f,
        Err(e) => {
            row.error = Some(e.to_string());
            return Ok(row);
        }
    };
    let candidates: Vec<_> = found.iter().map(table_legs).collect();
    let flown = match fly(eph, index, exact, t, &candidates, objective, set) {
        Ok(f) => f,
        Err(e) => {
            row.error = Some(e.to_string());
            return Ok(row);
        }
    };
    let count = |name: &str| flown.count(name);
    row.candidates = flown.candidates;
    row.screened = count("screened");
    row.tried = flown.flown();
    row.fly = count("flies");
    row.best = flown.best.first().and_then(|&i| {
        let tr = &flown.tried[i];
        let (Outcome::Flies { cost }, Some(shot)) = (&tr.outcome, &tr.shot) else { return None };
        let end = shot.periapses.iter().rev().find(|p| p.kind == NodeKind::End)?;
        Some(Best {
            names: found[tr.rank].legs.iter().map(|l| l.name.clone()).collect(),
            model_rank: tr.rank,
            real_cost: *cost,
            final_vinf_kms: end.vinf_in_kms,
            dv_kms: shot.total_dv_kms,
            tof_days: (end.tdb_s - t) / SECONDS_PER_DAY,
            end_alt_km: end.alt_km,
        })
    });
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dates_of_a_range() {
        // Whole UTC days: TDB steps of a day within the ~2 ms of TDB - TT's periodic terms.
        let d = dates(0.0, 3.0 * SECONDS_PER_DAY, 1.0).unwrap();
        assert_eq!(d.len(), 4);
        for (k, t) in d.iter().enumerate() {
            assert!((t - k as f64 * SECONDS_PER_DAY).abs() < 2e-3, "{k}: {t}");
            let text = crate::time::to_utc_string(from_tdb_seconds(*t));
            assert_eq!(&text[11..], &crate::time::to_utc_string(from_tdb_seconds(0.0))[11..], "{text}");
        }
        assert_eq!(dates(0.0, 2.5 * SECONDS_PER_DAY, 1.0).unwrap().len(), 3);
        assert_eq!(dates(5.0, 5.0, 0.5).unwrap(), vec![5.0]);
        for (to, step, name) in [(-1.0, 1.0, "to"), (1.0, 0.0, "step_days"), (1.0, f64::NAN, "step_days"), (1e12, 1e-3, "step_days")] {
            let e = dates(0.0, to, step).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
