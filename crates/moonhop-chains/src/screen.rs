//! A model chain screened before it is flown in the real ephemeris (SPEC §8): what the tables
//! can already tell about a candidate that would not fly.
//!
//! A candidate of [`crate::search`] links table legs on their levels: a leg arriving at
//! 0.42 km/s is followed by a leg of the 0.30 km/s level when the two speeds are within the
//! search's `vinf_tol_kms`. [`Screener`] continues every leg to the exact speed and phase it
//! departs with ([`BranchIndex::transfer`]: leg 0 at the start's speed and phase, each later
//! leg at the previous leg's exact arrival speed and phase, the same family and departure, the
//! solution nearest the candidate's TOF), so that its flybys are ballistic and its final
//! v-infinity is the one the model really gives; then [`Screener::screen`] rejects the
//! candidate when
//!
//! - a leg has no solution at its exact speed and phase (the candidate lived on the level
//!   mismatch alone);
//! - a flyby's periapsis, at the exact speeds, is outside `[min_alt_km, max_alt_km]`;
//! - a leg passes through the Moon's sphere of influence before its arrival (a local minimum
//!   of the distance to the Moon inside [`moonhop_core::constants::moon_soi_km`]): the table
//!   leg ignores the Moon's gravity there, and the leg flown with it is another trajectory;
//! - a leg after the first lies within `end_margin_deg` of theta0 of the end of its family's
//!   coverage at the level ([`BranchIndex::coverage`]): the real Moon's phase at a later
//!   flyby wanders by up to ~±6 deg from the model's, so the family need not exist at the real
//!   phase (the first leg departs at the real phase of the start, a date or a release).
//!
//! [`END_MARGIN_DEG`] says how the rules were measured.

use std::collections::HashMap;
use std::fmt;
use std::sync::Mutex;

use moonhop_core::constants::{SECONDS_PER_DAY, moon_soi_km};
use moonhop_core::propagate::{EventConfig, propagate_events};
use moonhop_core::{Departure, Subscript, Tolerances};
use moonhop_families::{FamilyPattern, Transfer};

use crate::exact::{Request, Settings as ExactSettings};
use crate::flyby::flyby;
use crate::search::{Objective, SearchOptions, vinf_local};
use crate::segments::BranchIndex;

/// Default margin to the end of a family's theta0 coverage, deg. Measured on the default
/// database from the model searches of 4 dates (2022-11-16, 2025-08-19, 2027-06-09,
/// 2029-04-28), escapes and captures from 0.6 and 1.2 km/s, 40 candidates each, all flown in
/// DE421: of the escapes whose legs all lie at least 3 deg inside their coverage, 37 of 182
/// flew (20 %); of the others, 13 of 138 (9 %). The same candidates: those whose legs pass
/// through the Moon's sphere of influence mid-leg flew 10 % of the time against 20 %; those
/// without an exact-speed solution 10 % against 25 %; the three rules together leave 41
/// escapes of which 18 flew (44 %). The margin is not asked of the first leg: at 2022-11-16
/// from 1.2 km/s, `Doi > AAii > BBBoi`, its first leg 2.04 deg from the end of `Doi`'s
/// coverage, flies (a capture at 0.25 km/s).
pub const END_MARGIN_DEG: f64 = 3.0;

/// What the screen checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenSettings {
    /// Flyby periapsis altitude band at the exact speeds, km.
    pub min_alt_km: f64,
    pub max_alt_km: f64,
    /// Radius of the Moon's sphere of influence, km (a local minimum of the distance inside it
    /// before the arrival rejects the leg; `0` turns the rule off).
    pub soi_km: f64,
    /// Margin to the end of the family's coverage, deg (`0` turns the rule off).
    pub end_margin_deg: f64,
    /// Continue each later leg to the previous leg's arrival speed (ballistic flybys); false
    /// keeps each leg's own level speed (powered flybys, whose impulses change the speed).
    pub exact_speed: bool,
}

impl ScreenSettings {
    /// The defaults with the search's altitude band.
    pub fn new(min_alt_km: f64, max_alt_km: f64) -> Self {
        Self { min_alt_km, max_alt_km, soi_km: moon_soi_km(), end_margin_deg: END_MARGIN_DEG, exact_speed: true }
    }

    /// The defaults for the candidates of a search with `opt`: its altitude band, and exact
    /// speeds when its flybys are ballistic (no `max_dv_kms`, or 0).
    pub fn for_search(opt: &SearchOptions) -> Self {
        Self { exact_speed: opt.max_dv_kms.is_none_or(|d| d == 0.0), ..Self::new(opt.min_alt_km, opt.max_alt_km) }
    }
}

/// Why a candidate was screened out; `leg` counts from 0.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// No solution of the leg's family at its exact speed and phase.
    NoExactLeg { leg: usize, why: String },
    /// The flyby before `leg` would have its periapsis outside the altitude band.
    FlybyAltitude { leg: usize, alt_km: f64 },
    /// The leg passes `dist_km` from the Moon `t_days` after its departure.
    MidLegPass { leg: usize, dist_km: f64, t_days: f64 },
    /// The leg is `margin_deg` from the end of its family's coverage.
    NearCoverageEnd { leg: usize, margin_deg: f64 },
}

impl Rejection {
    /// The rule's name in tables: `no_exact_leg`, `flyby_altitude`, `mid_leg_pass`,
    /// `near_coverage_end`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::NoExactLeg { .. } => "no_exact_leg",
            Self::FlybyAltitude { .. } => "flyby_altitude",
            Self::MidLegPass { .. } => "mid_leg_pass",
            Self::NearCoverageEnd { .. } => "near_coverage_end",
        }
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoExactLeg { leg, why } => write!(f, "leg {leg} has no solution at its exact speed and phase: {why}"),
            Self::FlybyAltitude { leg, alt_km } => write!(f, "the flyby before leg {leg} would be {alt_km:.0} km up at the exact speeds"),
            Self::MidLegPass { leg, dist_km, t_days } => {
                write!(f, "leg {leg} passes {dist_km:.0} km from the Moon {t_days:.2} d after its departure, inside its sphere of influence")
            }
            Self::NearCoverageEnd { leg, margin_deg } => write!(f, "leg {leg} lies {margin_deg:.2} deg from the end of its family's coverage"),
        }
    }
}

/// One leg of a candidate as the screen takes it: family, departure subscript, departure speed
/// (km/s) and phase (deg), TOF (days).
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub name: String,
    pub departure: Subscript,
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub tof_days: f64,
}

/// A candidate that passed: its legs at the exact speeds and phases, and the objective's value
/// on them (smaller is better, as [`crate::search::FoundChain::score`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Screened {
    pub legs: Vec<Transfer>,
    pub score: f64,
}

/// The objective's value of exact legs (smaller is better); `dv_kms` the chain's impulses.
pub fn score(legs: &[Transfer], objective: Objective, dv_kms: f64) -> f64 {
    let last = legs.last().map_or(f64::NAN, |l| l.vinf_f_kms);
    match objective {
        Objective::MaxVinf => -last,
        Objective::MinVinf => last,
        Objective::MinTof => legs.iter().map(|l| l.tof_days).sum(),
        Objective::MinDv => dv_kms,
    }
}

/// One leg continued to its exact speed and phase, with what the per-leg rules need: the leg,
/// its mid-leg pass (distance km, time days) and its coverage margin (deg).
#[derive(Debug, Clone)]
struct LegCheck {
    leg: Transfer,
    pass: Option<(f64, f64)>,
    margin_deg: f64,
}

/// The inputs of one leg's continuation: family, departure, speed, phase and TOF (as bits).
type LegKey = (String, Subscript, u64, u64, u64);

/// The screen of a batch of candidates (see the module docs). Candidates of one search share
/// most of their legs (the same first leg, the same second leg from it), so each leg is
/// continued once for every distinct start it has: a memo on the continuation's inputs, the
/// same answer whatever order or thread asks first.
pub struct Screener<'a> {
    index: &'a BranchIndex,
    exact: &'a ExactSettings,
    set: ScreenSettings,
    memo: Mutex<HashMap<LegKey, Result<LegCheck, String>>>,
}

impl<'a> Screener<'a> {
    pub fn new(index: &'a BranchIndex, exact: &'a ExactSettings, set: ScreenSettings) -> Self {
        Self { index, exact, set, memo: Mutex::new(HashMap::new()) }
    }

    /// Leg `p` continued to `vinf` (km/s) and `theta` (deg), from the memo when it is there.
    fn leg(&self, p: &Planned, vinf: f64, theta: f64) -> Result<LegCheck, String> {
        let key = (p.name.clone(), p.departure, vinf.to_bits(), theta.to_bits(), p.tof_days.to_bits());
        if let Some(r) = self.memo.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return r.clone();
        }
        let r = (|| {
            let pat = FamilyPattern::new(&p.name).map_err(|e| e.to_string())?;
            let req = Request { families: &pat, vinf_kms: vinf, theta0_deg: theta, departure: Some(p.departure) };
            let leg = self.index.transfer(&req, &p.name, Some(p.tof_days), self.exact).map_err(|e| e.to_string())?.transfer;
            let pass = match self.set.soi_km > 0.0 {
                true => {
                    let dep = Departure::new(leg.vinf_kms, leg.theta0_deg.to_radians(), leg.departure, leg.lat0_deg.to_radians()).map_err(|e| e.to_string())?;
                    mid_leg_pass(&dep, leg.tof_days * SECONDS_PER_DAY, &self.exact.corrector.tol, self.set.soi_km)
                }
                false => None,
            };
            let margin_deg = match self.set.end_margin_deg > 0.0 {
                true => coverage_margin_deg(self.index, &leg.name, leg.vinf_kms, leg.departure, leg.theta0_deg),
                false => 360.0,
            };
            Ok(LegCheck { leg, pass, margin_deg })
        })();
        self.memo.lock().unwrap_or_else(|e| e.into_inner()).insert(key, r.clone());
        r
    }

    /// Screens the candidate `legs` (see the module docs); `start` is the v-infinity vector the
    /// chain arrives with before its first leg (local basis, km/s), when there is one.
    pub fn screen(&self, start: Option<[f64; 2]>, legs: &[Planned], objective: Objective) -> Result<Screened, Rejection> {
        let set = &self.set;
        let mut out: Vec<Transfer> = Vec::with_capacity(legs.len());
        let mut dv = 0.0;
        for (k, p) in legs.iter().enumerate() {
            let (vinf, theta) = match out.last() {
                Some(prev) if set.exact_speed => (prev.vinf_f_kms, prev.theta_f_deg),
                Some(prev) => (p.vinf_kms, prev.theta_f_deg),
                None => (p.vinf_kms, p.theta0_deg),
            };
            let c = self.leg(p, vinf, theta).map_err(|why| Rejection::NoExactLeg { leg: k, why })?;
            let t = c.leg;
            let vin = match out.last() {
                Some(prev) => Some(vinf_local(prev.vinf_f_kms, prev.lat_f_deg, prev.arrival)),
                None => start,
            };
            if let Some(vin) = vin {
                let vout = vinf_local(t.vinf_kms, t.lat0_deg, t.departure);
                // The periapsis the bend needs (below the band when no allowed periapsis gives it).
                let (alt, impulse) = flyby(vin, vout, set.min_alt_km).map_or((f64::NAN, 0.0), |f| (f.alt_km(), f.dv_kms));
                if !(alt >= set.min_alt_km && alt <= set.max_alt_km) {
                    return Err(Rejection::FlybyAltitude { leg: k, alt_km: alt });
                }
                dv += impulse;
            }
            if let Some((dist_km, t_days)) = c.pass {
                return Err(Rejection::MidLegPass { leg: k, dist_km, t_days });
            }
            // Leg 0 departs at the real phase of the start (a date, a release): no wander there.
            if k > 0 && c.margin_deg < set.end_margin_deg {
                return Err(Rejection::NearCoverageEnd { leg: k, margin_deg: c.margin_deg });
            }
            out.push(t);
        }
        let score = score(&out, objective, dv);
        Ok(Screened { legs: out, score })
    }
}

/// The first local minimum of the distance to the Moon inside `soi_km` before the end, `tof_s`
/// after the departure `dep` (distance km, time days); `None` when there is none or the leg
/// cannot be flown again.
fn mid_leg_pass(dep: &Departure, tof_s: f64, tol: &Tolerances, soi_km: f64) -> Option<(f64, f64)> {
    let cfg = EventConfig { impact_radius_km: 0.0, approaches: true, starts_at_moon: true };
    let log = propagate_events(&dep.state_se_rot(), dep.theta0_rad, tof_s, tol, &cfg).ok()?;
    // The arrival itself (the distance falling to zero at the end) is no local minimum before it.
    log.approaches.iter().find(|a| a.dist_km < soi_km && a.t_s < tof_s * (1.0 - 1e-9)).map(|a| (a.dist_km, a.t_s / SECONDS_PER_DAY))
}

/// How far (deg) `theta0_deg` lies inside the nearest end of the coverage of family `name`
/// with `departure` at the level nearest `vinf_kms`; 360 for a family that covers every
/// phase, 0 outside its coverage.
fn coverage_margin_deg(index: &BranchIndex, name: &str, vinf_kms: f64, departure: Subscript, theta0_deg: f64) -> f64 {
    let Some(level) = index.nearest_level(vinf_kms) else { return 0.0 };
    let mask = index.name_mask(&[name]);
    let arcs = index.coverage(level, Some(departure), Some(&mask));
    let th = theta0_deg.rem_euclid(360.0);
    arcs.iter()
        .filter(|a| a.contains(th))
        .map(|a| if a.len_deg >= 360.0 { 360.0 } else { wrap(th - a.start_deg).min(a.len_deg - wrap(th - a.start_deg)) })
        .fold(0.0, f64::max)
}

/// An angle in [0, 360), deg.
fn wrap(x: f64) -> f64 {
    x.rem_euclid(360.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segments::tests::{push_member, table};
    use moonhop_core::globe::moon_se_rot;
    use moonhop_core::propagate::sample;

    /// The smallest sampled distance to the Moon over the interior of a flight (km, days),
    /// every `step_days`, from 1 d after the departure to 1 d before the end: an independent
    /// look at what `mid_leg_pass` finds from its events.
    fn sampled_min(dep: &Departure, tof_days: f64, tol: &Tolerances, step_days: f64) -> (f64, f64) {
        let n = ((tof_days - 2.0) / step_days) as usize;
        let times: Vec<f64> = (0..=n).map(|k| (1.0 + k as f64 * step_days) * SECONDS_PER_DAY).collect();
        let (states, _) = sample(&dep.state_se_rot(), &times, tol).unwrap();
        times
            .iter()
            .zip(&states)
            .map(|(&t, y)| {
                let m = moon_se_rot(dep.theta0_rad, t);
                ((y[0] - m[0]).hypot(y[1] - m[1]), t / SECONDS_PER_DAY)
            })
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a })
    }

    /// Over a fan of departures, `mid_leg_pass` reports a pass exactly when the sampled
    /// distance dips inside the sphere of influence mid-flight, at the sampled minimum's place
    /// and depth (the sampled minimum can only lie above the true one).
    #[test]
    fn mid_leg_passes_match_the_sampled_distance() {
        let tol = Tolerances::with_rtol(1e-12);
        let soi = moon_soi_km();
        let (mut with, mut without) = (0, 0);
        for k in 0..24 {
            let lat = (-80.0 + 7.0 * k as f64).to_radians();
            let dep = Departure::new(1.0, 30f64.to_radians(), Subscript::Inward, lat).unwrap();
            let tof_days = 40.0;
            let (d, t) = sampled_min(&dep, tof_days, &tol, 0.005);
            // Far from the threshold either way, so that sampling cannot decide it.
            if (d - soi).abs() < 2_000.0 {
                continue;
            }
            match mid_leg_pass(&dep, tof_days * SECONDS_PER_DAY, &tol, soi) {
                Some((dist, t_days)) if d < soi => {
                    with += 1;
                    // The first pass inside may come before the deepest sampled one.
                    if (t_days - t).abs() < 0.5 {
                        assert!(dist <= d + 1e-6 && d - dist < 50.0, "lat {k}: {dist} km vs sampled {d} km");
                    } else {
                        assert!(t_days < t && dist < soi, "lat {k}: pass at {t_days} d, sampled at {t} d");
                    }
                }
                None if d > soi => without += 1,
                other => panic!("lat {k}: sampled minimum {d} km at {t} d, mid_leg_pass {other:?}"),
            }
        }
        assert!(with >= 2 && without >= 2, "the fan must hold both kinds: {with} with, {without} without");
    }

    /// The margin to the nearest end of the family's coverage, on a table whose coverage is
    /// known: Bii inward members every 1 deg from 10 to 30 deg (one arc [10, 30]).
    #[test]
    fn coverage_margin_is_the_distance_to_the_nearer_end() {
        let mut t = table(0.0, 1.0, 0);
        for j in 0..21 {
            push_member(&mut t, "Bii", 7, j, 0.9, 10.0 + j as f64, Subscript::Inward, 20.0);
        }
        let idx = BranchIndex::new(t).unwrap();
        let m = |th: f64, dep: Subscript, name: &str| coverage_margin_deg(&idx, name, 0.92, dep, th);
        assert!((m(12.5, Subscript::Inward, "Bii") - 2.5).abs() < 1e-9);
        assert!((m(26.0, Subscript::Inward, "Bii") - 4.0).abs() < 1e-9);
        assert_eq!(m(40.0, Subscript::Inward, "Bii"), 0.0);
        // Another departure or family: nothing covered.
        assert_eq!(m(20.0, Subscript::Outward, "Bii"), 0.0);
        assert_eq!(m(20.0, Subscript::Inward, "Cii"), 0.0);
    }
}
