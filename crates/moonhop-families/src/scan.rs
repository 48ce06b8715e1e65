//! Latitude scans and seeds (SPEC §4.1–4.2), and the direct solve built on them.
//!
//! One scan propagates every latitude of a grid once, to the longest TOF wanted, and records
//! every lunar-orbit crossing and every closest approach to the Moon; intervals of the grid whose
//! two ends' events cannot be paired (an Earth-impact edge, a closest approach without a partner)
//! are bisected a few times ([`scan_with`]). Seeds are
//! - closest approaches within [`ScanConfig::seed_dist_km`] of the Moon that are local minima of
//!   the distance among the matched approaches of the neighbouring latitudes;
//! - sign changes of the signed impact parameter `b` between closest approaches of neighbouring
//!   latitudes, matched by time both ways (each is the other's nearest in time);
//! - sign changes of the along-orbit phase error between matched crossings of the same direction.
//!
//! Every seed is corrected; duplicates (the same transfer from two seeds) are merged.

use crate::corrector::{CorrectorConfig, Status, correct_in};
use crate::rounds::{Engine, Rounds, Task, join_all};
use crate::error::{Result, invalid};
use crate::transfer::Transfer;
use moonhop_core::constants::{A_MOON, R_EARTH, SECONDS_PER_DAY};
use moonhop_core::propagate::{Approach, Crossing, EventConfig, Stop, TABLE_RTOL, propagate_events};
use moonhop_core::{Departure, Subscript, Tolerances};
use rayon::prelude::*;

/// Longest TOF a scan accepts, days.
pub const MAX_TOF_DAYS: f64 = 400.0;
/// Finest latitude grid a scan accepts, deg.
pub const MIN_LAT_STEP_DEG: f64 = 1e-3;
/// Impact altitudes must lie below this, km: from `A_MOON - R_EARTH` up every transfer (each
/// starts on the lunar orbit) would count as an Earth impact and a solve would be empty.
pub const MAX_IMPACT_ALT_KM: f64 = A_MOON - R_EARTH;
/// Default relative tolerance of a scan's propagations. A scan only brackets transfers (sign
/// changes between latitudes 0.05 deg apart, closest approaches within 50,000 km); the corrector
/// then converges each seed at its own tolerance, so the scan does not need the corrector's.
pub const SCAN_RTOL: f64 = 1e-10;

/// Settings of a scan and of the solve built on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanConfig {
    /// Latitude grid step, deg.
    pub lat_step_deg: f64,
    /// Longest TOF, days.
    pub max_tof_days: f64,
    /// Closest approaches nearer than this seed a correction, km.
    pub seed_dist_km: f64,
    /// Perigees below `R_EARTH + impact_alt_km` are Earth impacts, km.
    pub impact_alt_km: f64,
    /// Largest time difference for matching events of neighbouring latitudes, days.
    pub match_days: f64,
    /// Relative tolerance of the scan's propagations (the corrections use `corrector.tol`).
    pub rtol: f64,
    /// Bisection levels of the refinement of grid intervals whose ends' events cannot be paired
    /// ([`scan_with`]; 0: none): refined samples come within `lat_step_deg / 2^refine_levels`
    /// of what they refine.
    pub refine_levels: u32,
    /// Corrector settings (its `max_tof_s` is set from `max_tof_days`).
    pub corrector: CorrectorConfig,
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self {
            lat_step_deg: 0.05,
            max_tof_days: 200.0,
            seed_dist_km: 50_000.0,
            impact_alt_km: 100.0,
            match_days: 3.0,
            rtol: SCAN_RTOL,
            refine_levels: REFINE_LEVELS,
            corrector: CorrectorConfig::default(),
        }
    }
}

impl ScanConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        let s = self.lat_step_deg;
        if !(s.is_finite() && s > 0.0) {
            return Err(invalid("lat_step_deg", s, "must be positive and finite"));
        }
        if s < MIN_LAT_STEP_DEG {
            return Err(invalid("lat_step_deg", s, format!("finer than {MIN_LAT_STEP_DEG} deg would not finish")));
        }
        if s > 10.0 {
            return Err(invalid("lat_step_deg", s, "must be at most 10 deg"));
        }
        let t = self.max_tof_days;
        if !(t.is_finite() && t > 0.0 && t <= MAX_TOF_DAYS) {
            return Err(invalid("max_tof_days", t, format!("must lie in (0, {MAX_TOF_DAYS}]")));
        }
        if !(self.seed_dist_km.is_finite() && self.seed_dist_km > 0.0) {
            return Err(invalid("seed_dist_km", self.seed_dist_km, "must be positive"));
        }
        if !(self.impact_alt_km.is_finite() && self.impact_alt_km >= -R_EARTH) {
            return Err(invalid("impact_alt_km", self.impact_alt_km, "must be finite and above the Earth's centre"));
        }
        if self.impact_alt_km >= MAX_IMPACT_ALT_KM {
            return Err(invalid("impact_alt_km", self.impact_alt_km, "must lie below the lunar orbit (A_MOON - R_EARTH)"));
        }
        let c = &self.corrector;
        if !(c.miss_tol_km.is_finite() && c.miss_tol_km > 0.0) {
            return Err(invalid("miss_tol_km", c.miss_tol_km, "must be positive"));
        }
        c.tol.validate()?;
        let r = self.rtol;
        if !(r.is_finite() && TABLE_RTOL.contains(&r)) {
            return Err(invalid("scan_rtol", r, format!("must lie in [{:e}, {:e}]", TABLE_RTOL.start(), TABLE_RTOL.end())));
        }
        if self.refine_levels > MAX_REFINE_LEVELS {
            return Err(invalid("scan_refine_levels", f64::from(self.refine_levels), format!("must be at most {MAX_REFINE_LEVELS}")));
        }
        Ok(())
    }

    /// Tolerances of the scan's propagations: [`Self::rtol`], the corrector's step budget.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances { max_steps: self.corrector.tol.max_steps, ..Tolerances::with_rtol(self.rtol) }
    }

    fn impact_radius_km(&self) -> f64 {
        R_EARTH + self.impact_alt_km
    }

    fn corrector(&self) -> CorrectorConfig {
        CorrectorConfig { max_tof_s: self.max_tof_days * SECONDS_PER_DAY * 1.02, ..self.corrector }
    }
}

/// What one latitude of a scan saw.
#[derive(Debug, Clone, PartialEq)]
pub struct LatSample {
    /// Departure latitude, rad.
    pub lat_rad: f64,
    /// Lunar-orbit crossings.
    pub crossings: Vec<Crossing>,
    /// Closest approaches to the Moon.
    pub approaches: Vec<Approach>,
    /// Earth impact time, s, if any.
    pub impact_s: Option<f64>,
    /// False when the propagation failed (recorded, not followed).
    pub ok: bool,
}

/// A starting guess for the corrector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seed {
    /// Latitude, rad.
    pub lat_rad: f64,
    /// TOF, s.
    pub tof_s: f64,
}

/// The latitude grid of a scan, rad: from -90° + step/2 up, symmetric, excluding the poles.
pub fn lat_grid(step_deg: f64) -> Vec<f64> {
    let n = (180.0 / step_deg).floor() as usize;
    let start = -90.0 + 0.5 * (180.0 - (n as f64 - 1.0) * step_deg);
    (0..n).map(|k| (start + k as f64 * step_deg).to_radians()).collect()
}

/// Propagates every latitude of the grid (in parallel, results in grid order).
pub fn scan(dep: &Departure, cfg: &ScanConfig) -> Result<Vec<LatSample>> {
    scan_with(dep, cfg, Engine::Scalar)
}

/// Default bisection levels of a scan's refinement ([`ScanConfig::refine_levels`]).
pub const REFINE_LEVELS: u32 = 4;
/// Most bisection levels a scan accepts (2^-12 of the grid step).
pub const MAX_REFINE_LEVELS: u32 = 12;
/// A closest approach nearer than this that has no partner at the neighbouring latitude has
/// the interval between them refined (see [`scan_with`]), km.
pub const REFINE_DIST_KM: f64 = 500_000.0;

/// [`scan`] with the propagations of `engine`.
///
/// After the grid, intervals between neighbouring latitudes where the events of the two ends
/// cannot be paired are bisected [`ScanConfig::refine_levels`] times, keeping every half that is still such
/// an interval; the refined samples join the grid's in latitude order, so that [`seeds`]
/// brackets between them as between grid latitudes. Such intervals are
/// - the edge of an Earth-impact band: one end stops at an impact and the other has closest
///   approaches after it (a latitude below the impact radius is not followed, so those
///   approaches have no partner; at long TOF the perigee changes fast with latitude and
///   transfers clear of the Earth lie next to such bands: seen, a 175-day transfer 0.022 deg
///   from a latitude that hits the Earth at 93 d, its other neighbour 68,855 km from the Moon);
/// - an approach within [`REFINE_DIST_KM`] without a mutual match (within `match_days`) at the
///   other end: at long TOF the time of a closest approach moves by days per 0.05 deg, and the
///   approaches appear and vanish in pairs, so two transfers can lie between two latitudes whose
///   approaches are 7 d apart and of the same sign of `b` (seen at v-infinity 0.3 km/s, TOF 185
///   and 190 d, the approaches 193,409 and 322,871 km from the Moon).
// NOTE: following impacted latitudes instead (to a 100 km radius) found the impact-edge transfer
// too but made the scan ~9 times slower at v-infinity 1.2 km/s: those latitudes circle the Earth
// with low perigees for the rest of the TOF. The refinement adds ~3-10 % to a scan's propagations.
pub fn scan_with(dep: &Departure, cfg: &ScanConfig, engine: Engine) -> Result<Vec<LatSample>> {
    cfg.validate()?;
    let tol = cfg.tolerances();
    let t_end = cfg.max_tof_days * SECONDS_PER_DAY;
    let max_dt = cfg.match_days * SECONDS_PER_DAY;
    let ev = EventConfig { impact_radius_km: cfg.impact_radius_km(), approaches: true, starts_at_moon: true };
    let run = |lats: &[f64]| propagate_lats(dep, lats, t_end, &tol, &ev, engine);
    let mut samples = run(&lat_grid(cfg.lat_step_deg));
    let needs = |a: &LatSample, b: &LatSample| needs_refinement(a, b, t_end, max_dt);
    let mut open: Vec<(LatSample, LatSample)> =
        samples.windows(2).filter(|w| needs(&w[0], &w[1])).map(|w| (w[0].clone(), w[1].clone())).collect();
    let mut refined: Vec<LatSample> = Vec::new();
    for _ in 0..cfg.refine_levels {
        if open.is_empty() {
            break;
        }
        let mids: Vec<f64> = open.iter().map(|(a, b)| 0.5 * (a.lat_rad + b.lat_rad)).collect();
        let mut next = Vec::new();
        for ((a, b), m) in open.into_iter().zip(run(&mids)) {
            if needs(&a, &m) {
                next.push((a, m.clone()));
            }
            if needs(&m, &b) {
                next.push((m.clone(), b));
            }
            refined.push(m);
        }
        open = next;
    }
    if !refined.is_empty() {
        samples.extend(refined);
        samples.sort_by(|a, b| a.lat_rad.total_cmp(&b.lat_rad));
    }
    Ok(samples)
}

/// Can the events of two neighbouring samples not be paired (see [`scan_with`])?
fn needs_refinement(a: &LatSample, b: &LatSample, t_end: f64, max_dt: f64) -> bool {
    if !(a.ok && b.ok) {
        return false;
    }
    let ends = |s: &LatSample| s.impact_s.unwrap_or(f64::INFINITY);
    let (early, late) = if ends(a) < ends(b) { (a, b) } else { (b, a) };
    let t_early = ends(early);
    if t_early < ends(late) && late.approaches.iter().any(|p| p.t_s > t_early && p.t_s <= t_end) {
        return true;
    }
    let ta: Vec<f64> = a.approaches.iter().map(|p| p.t_s).collect();
    let tb: Vec<f64> = b.approaches.iter().map(|p| p.t_s).collect();
    let m = mutual_matches(&ta, &tb, max_dt);
    let lonely = |s: &LatSample, side: fn(&(usize, usize)) -> usize| {
        s.approaches.iter().enumerate().any(|(i, p)| p.dist_km < REFINE_DIST_KM && p.t_s <= t_early.min(t_end) && !m.iter().any(|x| side(x) == i))
    };
    lonely(a, |x| x.0) || lonely(b, |x| x.1)
}

/// Propagates each latitude (in parallel, results in order).
fn propagate_lats(dep: &Departure, lats: &[f64], t_end: f64, tol: &Tolerances, ev: &EventConfig, engine: Engine) -> Vec<LatSample> {
    if engine == Engine::Scalar {
        return lats
            .par_iter()
            .map(|&lat| sample(lat, propagate_events(&dep.with_lat(lat).state_se_rot(), dep.theta0_rad, t_end, tol, ev)))
            .collect();
    }
    let chunks: Vec<&[f64]> = lats.chunks(crate::threads::chunk_len(lats.len())).collect();
    chunks
        .par_iter()
        .flat_map_iter(|lats| {
            let y0s: Vec<[f64; 4]> = lats.iter().map(|&l| dep.with_lat(l).state_se_rot()).collect();
            let logs = moonhop_core::batch::propagate_events_many(&y0s, &vec![dep.theta0_rad; lats.len()], &vec![t_end; lats.len()], tol, ev);
            let logs: Vec<_> = match logs {
                Ok(v) => v,
                Err(e) => lats.iter().map(|_| Err(e.clone())).collect(),
            };
            lats.iter().zip(logs).map(|(&l, log)| sample(l, log)).collect::<Vec<_>>()
        })
        .collect()
}

fn sample(lat_rad: f64, log: moonhop_core::Result<moonhop_core::propagate::EventLog>) -> LatSample {
    match log {
        Ok(log) => LatSample {
            lat_rad,
            crossings: log.crossings,
            approaches: log.approaches,
            impact_s: match log.stop {
                Stop::EarthImpact { t_s, .. } => Some(t_s),
                Stop::End => None,
            },
            ok: true,
        },
        Err(_) => LatSample { lat_rad, crossings: vec![], approaches: vec![], impact_s: None, ok: false },
    }
}

/// Index pairs of events matched by time both ways (each the other's nearest), within `max_dt`.
pub fn mutual_matches(a: &[f64], b: &[f64], max_dt: f64) -> Vec<(usize, usize)> {
    let nearest = |t: f64, v: &[f64]| -> Option<usize> {
        v.iter().enumerate().min_by(|x, y| (x.1 - t).abs().total_cmp(&(y.1 - t).abs())).map(|(i, _)| i)
    };
    let mut out = Vec::new();
    for (i, &ta) in a.iter().enumerate() {
        if let Some(j) = nearest(ta, b) {
            if (b[j] - ta).abs() <= max_dt && nearest(b[j], a) == Some(i) {
                out.push((i, j));
            }
        }
    }
    out
}

/// Seeds from a scan, in a deterministic order.
pub fn seeds(samples: &[LatSample], cfg: &ScanConfig) -> Vec<Seed> {
    let t_max = cfg.max_tof_days * SECONDS_PER_DAY;
    let max_dt = cfg.match_days * SECONDS_PER_DAY;
    let mut out = Vec::new();
    // Closest approaches matched to the neighbouring latitudes' (as for the sign changes of `b`):
    // along each such chain only the local minima of the distance seed a correction. A transfer
    // passes within `seed_dist_km` over tens of grid latitudes, and every one of them converges
    // to the same transfer.
    let approach_times = |s: &LatSample| -> Vec<f64> { s.approaches.iter().map(|a| a.t_s).collect() };
    let matched: Vec<Vec<(usize, usize)>> = samples
        .windows(2)
        .map(|w| match w[0].ok && w[1].ok {
            true => mutual_matches(&approach_times(&w[0]), &approach_times(&w[1]), max_dt),
            false => Vec::new(),
        })
        .collect();
    for (k, s) in samples.iter().enumerate() {
        for (i, a) in s.approaches.iter().enumerate() {
            if !(a.dist_km < cfg.seed_dist_km && a.t_s <= t_max) {
                continue;
            }
            let below = k.checked_sub(1).and_then(|b| matched[b].iter().find(|m| m.1 == i).map(|m| samples[b].approaches[m.0].dist_km));
            let above = matched.get(k).and_then(|m| m.iter().find(|m| m.0 == i).map(|m| samples[k + 1].approaches[m.1].dist_km));
            if below.is_none_or(|d| a.dist_km <= d) && above.is_none_or(|d| a.dist_km <= d) {
                out.push(Seed { lat_rad: s.lat_rad, tof_s: a.t_s });
            }
        }
    }
    for (w, pairs) in samples.windows(2).zip(&matched) {
        let (p, q) = (&w[0], &w[1]);
        if !(p.ok && q.ok) {
            continue;
        }
        let interp = |fa: f64, fb: f64, ta: f64, tb: f64| {
            let x = fa / (fa - fb);
            Seed { lat_rad: p.lat_rad + x * (q.lat_rad - p.lat_rad), tof_s: ta + x * (tb - ta) }
        };
        for &(i, j) in pairs {
            let (a, b) = (&p.approaches[i], &q.approaches[j]);
            if a.b_km.signum() != b.b_km.signum() {
                out.push(interp(a.b_km, b.b_km, a.t_s, b.t_s));
            }
        }
        for dir in [false, true] {
            let ca: Vec<&Crossing> = p.crossings.iter().filter(|c| c.outward == dir).collect();
            let cb: Vec<&Crossing> = q.crossings.iter().filter(|c| c.outward == dir).collect();
            let ta: Vec<f64> = ca.iter().map(|c| c.t_s).collect();
            let tb: Vec<f64> = cb.iter().map(|c| c.t_s).collect();
            for (i, j) in mutual_matches(&ta, &tb, max_dt) {
                let (a, b) = (ca[i], cb[j]);
                // A sign change through +-pi is the far side of the orbit, not the Moon.
                if a.phase_err_rad.signum() != b.phase_err_rad.signum() && (a.phase_err_rad - b.phase_err_rad).abs() < 1.0 {
                    out.push(interp(a.phase_err_rad, b.phase_err_rad, a.t_s, b.t_s));
                }
            }
        }
    }
    out.retain(|s| s.tof_s > 0.0 && s.tof_s <= t_max * 1.02);
    out
}

/// Are two transfers the same (lat to 1e-6 deg and TOF to 1e-6 day, at a converged miss)?
pub fn same_transfer(a: &Transfer, b: &Transfer) -> bool {
    a.departure == b.departure && (a.lat0_deg - b.lat0_deg).abs() < 1e-6 && (a.tof_days - b.tof_days).abs() < 1e-6
}

/// Every converged transfer for one geometry with TOF ≤ `max_tof_days`, sorted by TOF then
/// latitude, duplicates merged. Transfers that pass below the impact radius are kept with status
/// [`Status::EarthImpact`]; filter them if unwanted.
pub fn solve(dep: &Departure, cfg: &ScanConfig) -> Result<Vec<Transfer>> {
    let r = Rounds::new(Engine::Scalar, cfg.corrector.tol);
    r.block_on(solve_in(&r, dep, cfg))
}

/// [`solve`] as a task of [`Rounds`]: the scan runs at once (in parallel), the corrections of
/// its seeds in the rounds.
pub async fn solve_in(r: &Rounds, dep: &Departure, cfg: &ScanConfig) -> Result<Vec<Transfer>> {
    let samples = scan_with(dep, cfg, r.engine())?;
    let seeds = seeds(&samples, cfg);
    Ok(solve_from_seeds_in(r, dep, &seeds, cfg).await)
}

/// Corrects seeds (in parallel), describes and deduplicates the converged ones.
pub fn solve_from_seeds(dep: &Departure, seeds: &[Seed], cfg: &ScanConfig) -> Vec<Transfer> {
    let r = Rounds::new(Engine::Scalar, cfg.corrector.tol);
    r.block_on(solve_from_seeds_in(&r, dep, seeds, cfg))
}

/// [`solve_from_seeds`] as a task of [`Rounds`]: every seed's correction advances in the same
/// rounds.
pub async fn solve_from_seeds_in(r: &Rounds, dep: &Departure, seeds: &[Seed], cfg: &ScanConfig) -> Vec<Transfer> {
    let ccfg = &cfg.corrector();
    let t_max = cfg.max_tof_days * SECONDS_PER_DAY;
    let impact = cfg.impact_radius_km();
    let tasks: Vec<Task<'_, Option<Transfer>>> = seeds
        .iter()
        .map(|s| {
            Box::pin(async move {
                let rep = correct_in(r, &dep.with_lat(s.lat_rad), s.tof_s, ccfg).await;
                if rep.status != Status::Converged || rep.tof_s > t_max {
                    return None;
                }
                r.describe(*dep, rep, impact).await
            }) as Task<'_, Option<Transfer>>
        })
        .collect();
    let mut found: Vec<Transfer> = join_all(tasks).await.into_iter().flatten().collect();
    found.sort_by(|a, b| a.tof_days.total_cmp(&b.tof_days).then(a.lat0_deg.total_cmp(&b.lat0_deg)));
    let mut out: Vec<Transfer> = Vec::with_capacity(found.len());
    for t in found {
        match out.iter_mut().rev().take(8).find(|u| same_transfer(u, &t)) {
            // Keep the better-converged copy, so the result does not depend on seed order.
            Some(u) => {
                if t.miss_km < u.miss_km {
                    *u = t;
                }
            }
            None => out.push(t),
        }
    }
    out
}

/// Which solutions of [`solve`] a caller keeps (`moonhop solve`, `moonhop.solve`, the build's
/// `max_revs`): Earth impacts only with `keep_impacts`, at most `max_revs` revolutions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolveFilter {
    /// Keep transfers of status [`Status::EarthImpact`].
    pub keep_impacts: bool,
    /// Drop transfers with more revolutions.
    pub max_revs: Option<u32>,
}

impl SolveFilter {
    /// Does the filter keep `t`?
    pub fn keeps(&self, t: &Transfer) -> bool {
        (self.keep_impacts || t.status != Status::EarthImpact) && self.max_revs.is_none_or(|m| t.revs <= m)
    }

    /// The rows it keeps, in order.
    pub fn apply(&self, rows: impl IntoIterator<Item = Transfer>) -> Vec<Transfer> {
        rows.into_iter().filter(|t| self.keeps(t)).collect()
    }
}

/// Both departures at once (inward first).
pub fn solve_both(vinf_kms: f64, theta0_rad: f64, cfg: &ScanConfig) -> Result<Vec<Transfer>> {
    let mut all = Vec::new();
    for sub in Subscript::BOTH {
        all.extend(solve(&Departure::new(vinf_kms, theta0_rad, sub, 0.0)?, cfg)?);
    }
    Ok(all)
}
