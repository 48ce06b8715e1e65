//! Chains that fly: the model search's candidates flown in DE421 from a date, ranked by what
//! they really cost (SPEC §8, "a chain flies").
//!
//! The model search ([`moonhop_chains::search`], milliseconds) proposes candidates in its
//! order ([`POOL_PER_TRIED`] times as many as may be flown). Each is first screened in the
//! model ([`moonhop_chains::screen`], in parallel): its legs continued to their exact speeds and
//! phases, and dropped when a leg has no solution there, passes through the Moon's sphere of
//! influence mid-leg, lies near the end of its family's coverage, or a flyby leaves the
//! altitude band. Those that pass are ranked by the objective on their exact legs (ties by the
//! model's order) and flown in that order, their exact legs as the start of the
//! re-convergence; when they run out before [`Settings::max_tried`] flights, those it dropped
//! follow in the model's order (the screen orders the flights, it never makes fewer of them).
//! They are flown in that order, as many at a time as there are threads (each worker takes
//! the next candidate as soon as its flight ends): each chain's legs re-converged one after the other with a massless Moon
//! ([`crate::chain::patched_on_table`]), then, when none was lost, the chain flown with the
//! Moon's gravity ([`crate::shoot::shoot`]). A candidate that loses a leg or is infeasible with
//! gravity is kept apart with the reason, and so is one that flies but not as a chain of lunar
//! encounters: a flyby or its last periapsis outside the Moon's sphere of influence
//! ([`Settings::max_encounter_alt_km`]: there the Earth's pull dominates, a "flyby" is no
//! hyperbola about the Moon and a capture burn means nothing), or the same trajectory as
//! a cheaper chain that flies (two candidates re-converged onto one chain, [`same_flight`]).
//! The flights stop at the first candidate with which [`Settings::want`] of those before it fly
//! (every one before it flown; flights other workers had begun past it are dropped), or after
//! [`Settings::max_tried`]: the result depends on the candidates' order alone, not on the
//! thread count. The candidates that
//! fly are then ranked by their real cost ([`real_cost`]), ties by the model's order.

use moonhop_chains::exact::Settings as ExactSettings;
use moonhop_chains::flyby::CaptureOrbit;
use moonhop_chains::screen::{Planned, ScreenSettings, Screened, Screener};
use moonhop_chains::search::{DEFAULT_MAX_ALT_KM, FoundChain, Objective, SearchOptions};
use moonhop_chains::segments::BranchIndex;
use moonhop_core::constants::{R_MOON, moon_soi_km};
use rayon::prelude::*;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};

use crate::chain::{Patched, patched_on_table};
use crate::leg::{Settings as LegSettings, TableLeg};
use crate::release::{FirstFlyby, Release};
use crate::shoot::{NodeKind, Settings as ShootSettings, Shot, Status as ShotStatus, shoot, shoot_from_release};
use crate::time::TdbSeconds;
use crate::{EphemError, Ephemeris, Result};

/// The most revolutions of one leg among the candidates of a search that flies them (the CLI's
/// and Python's default with a date). Measured from the model searches of 5 dates
/// (2022-11-16, 2025-03-01, 2026-07-15, 2028-01-10, 2029-09-20) from 0.6 and 1.2 km/s, 40
/// candidates each, legs of any revolutions: of the escape candidates whose longest leg has at
/// most 3 revolutions, 33 of 247 flew with gravity (13 %); of those with 4 or more, 2 of 150
/// (1.3 %). Legs that loop near the Moon's distance many times (the `AAAAAAAAAAAAii` legs the
/// `max_vinf` ranking puts first) are the ones whose DE421 re-convergence fails: the real
/// Moon's ±5 % distance swing moves each loop's encounter.
pub const DEFAULT_MAX_LEG_REVS: usize = 3;

/// The most legs of the candidates of a capture search (`min_vinf`) that flies them (the
/// CLI's, Python's and the sweep's default with a date; the other objectives keep the search's
/// 3). Measured with `scripts/chains_that_fly.py` (11 dates 2022-2030): candidates of 3 legs
/// flew with gravity in 15 of 258 capture flights (6 %), of 2 legs in 4 of 32, of 1 leg in 6
/// of 9, and the capture searches from 0.6 km/s returned 5 chains that fly in 1 of 11 calls.
/// With at most 2 legs the same calls at 2022-11-16, 2025-02-03 and 2026-03-07 returned 5, 5
/// and 5 (were 3, 0 and 2), best real costs 228, 283 and 307 m/s (were 228, none and 204).
pub const DEFAULT_MAX_CAPTURE_LEGS: usize = 2;

/// The most legs of a search from a date that flies its candidates, by objective
/// ([`DEFAULT_MAX_CAPTURE_LEGS`] for `min_vinf`, the search's default otherwise).
pub fn default_max_legs(objective: Objective) -> usize {
    match objective {
        Objective::MinVinf => DEFAULT_MAX_CAPTURE_LEGS,
        _ => SearchOptions::default().max_legs,
    }
}

/// Candidates the model search proposes per candidate that may be flown
/// ([`Settings::max_tried`]) when the screen is on: it drops most of them. At the Artemis I
/// date (2022-11-16T06:47:44Z), from 0.6 and 1.2 km/s, escapes and captures, the screen
/// dropped 272 to 297 of the 320 candidates; with 4 per flight (160 candidates) the escape and
/// the capture from 1.2 km/s found 4 and 3 of the 5 chains asked for, with 8 all 5.
pub const POOL_PER_TRIED: usize = 8;

/// Options of [`fly`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Chains that fly wanted.
    pub want: usize,
    /// Most candidates flown.
    pub max_tried: usize,
    /// The capture orbit of the `min_vinf` cost: a burn at the last periapsis into an orbit of
    /// this apoapsis altitude (km), the periapsis where the chain arrives.
    pub capture_apo_alt_km: f64,
    /// The model screen of the candidates before they are flown (`None`: every candidate flown
    /// as the search gave it, in its order).
    pub screen: Option<ScreenSettings>,
    /// Highest periapsis altitude of a flyby or of the last periapsis with gravity, km: the
    /// Moon's sphere of influence by default (a chain flown above it is [`Outcome::OutsideSoi`]).
    /// The model's flyby band (`SearchOptions::max_alt_km`, 30,000 km) is narrower: there the
    /// patched conics must hold; with the Moon's gravity flown, a periapsis the shooting moved
    /// up to the sphere's edge is still a lunar encounter. Of the 41 flights of 17 searches
    /// (the first of `scripts/chains_that_fly.py`) whose periapses rose above 30,000 km, 28
    /// stayed inside the sphere (31,000-63,000 km up) and 13 left it (70,000-528,000 km).
    pub max_encounter_alt_km: f64,
    pub legs: LegSettings,
    pub shoot: ShootSettings,
}

impl Default for Settings {
    fn default() -> Self {
        let shoot = ShootSettings::default();
        Self {
            want: 5,
            max_tried: 40,
            capture_apo_alt_km: 10_000.0,
            screen: Some(ScreenSettings::new(shoot.min_alt_km, DEFAULT_MAX_ALT_KM)),
            max_encounter_alt_km: moon_soi_km() - R_MOON,
            legs: LegSettings::default(),
            shoot,
        }
    }
}

impl Settings {
    /// The defaults for the candidates of a search with `opt`: its altitude band for the screen,
    /// the flights released at its lowest altitude, `want` chains that fly.
    pub fn for_search(opt: &SearchOptions, want: usize) -> Self {
        let d = Self::default();
        Self {
            want,
            screen: Some(ScreenSettings::for_search(opt)),
            shoot: ShootSettings { min_alt_km: opt.min_alt_km, start_alt_km: opt.min_alt_km, ..d.shoot },
            ..d
        }
    }

    /// The settings' own checks (an `InvalidInput` naming the field).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("want", self.want), ("max_tried", self.max_tried)] {
            if v == 0 {
                return Err(EphemError::InvalidInput { name, value: "0".into(), reason: "must be at least 1" });
            }
        }
        if !(self.max_encounter_alt_km >= self.shoot.min_alt_km) {
            return Err(EphemError::InvalidInput {
                name: "max_encounter_alt_km",
                value: self.max_encounter_alt_km.to_string(),
                reason: "must be at least min_alt_km",
            });
        }
        if !(self.capture_apo_alt_km.is_finite() && self.capture_apo_alt_km >= 0.0) {
            return Err(EphemError::InvalidInput {
                name: "capture_apo_alt_km",
                value: self.capture_apo_alt_km.to_string(),
                reason: "must be finite and >= 0",
            });
        }
        self.shoot.validate()
    }

    /// Candidates to ask the model search for: [`POOL_PER_TRIED`] per flight with the screen,
    /// one per flight without.
    pub fn pool(&self) -> usize {
        self.max_tried.saturating_mul(if self.screen.is_some() { POOL_PER_TRIED } else { 1 })
    }
}

/// What became of one candidate.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Flown with the Moon's gravity (`converged` or `max_iterations`), at this real cost
    /// ([`real_cost`]: smaller is better).
    Flies { cost: f64 },
    /// A leg did not re-converge in DE421 with a massless Moon (the reason in the patched
    /// chain's `lost_reason`); never flown with gravity.
    LegLost { leg: usize },
    /// No flyable chain with the Moon's gravity near the patched one.
    Infeasible,
    /// A flight failed (an integration error: a trial through the Earth or the Moon).
    Failed { reason: String },
    /// Dropped by the model screen before any flight (the rule's name and the reason).
    Screened { rule: &'static str, reason: String },
    /// Flown with gravity, but a periapsis (`node`, a flyby or the end) lies `alt_km` up, above
    /// [`Settings::max_encounter_alt_km`]: no lunar encounter there.
    OutsideSoi { node: NodeKind, alt_km: f64 },
    /// Flown with gravity onto the same trajectory ([`same_flight`]) as the candidate of model
    /// rank `of_rank`, which costs no more.
    Duplicate { of_rank: usize },
}

impl Outcome {
    /// Every outcome's name, in the order of [`Flown::counts`].
    pub const NAMES: [&'static str; 7] = ["flies", "leg_lost", "infeasible", "outside_soi", "duplicate", "failed", "screened"];

    /// The outcome's name in tables (one of [`Outcome::NAMES`]).
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Flies { .. } => "flies",
            Outcome::LegLost { .. } => "leg_lost",
            Outcome::Infeasible => "infeasible",
            Outcome::OutsideSoi { .. } => "outside_soi",
            Outcome::Duplicate { .. } => "duplicate",
            Outcome::Failed { .. } => "failed",
            Outcome::Screened { .. } => "screened",
        }
    }
}

/// One candidate tried.
#[derive(Debug, Clone, PartialEq)]
pub struct Tried {
    /// Its position in the model search's order.
    pub rank: usize,
    pub outcome: Outcome,
    /// The legs re-converged with a massless Moon (absent when that flight failed).
    pub patched: Patched,
    /// With gravity (absent when a leg was lost or a flight failed).
    pub shot: Option<Shot>,
}

impl Tried {
    /// Why the candidate is not among the chains that fly, in words (empty when it flies).
    pub fn reason(&self) -> String {
        match &self.outcome {
            Outcome::LegLost { leg } => format!("leg {leg} lost in DE421: {}", self.patched.lost_reason.as_deref().unwrap_or("")),
            Outcome::Infeasible => "infeasible with the Moon's gravity (no flyable chain near the patched one)".to_string(),
            Outcome::Failed { reason } => format!("flight failed: {reason}"),
            Outcome::Screened { rule, reason } => format!("screened in the model ({rule}): {reason}"),
            Outcome::OutsideSoi { node, alt_km } => {
                format!("flown with the Moon's gravity, its {} periapsis is {alt_km:.0} km up, outside the Moon's sphere of influence: no lunar encounter there", node.name())
            }
            Outcome::Duplicate { of_rank } => format!("flies the trajectory of model rank {of_rank}, which costs no more"),
            Outcome::Flies { .. } => String::new(),
        }
    }
}

/// The result of [`fly`].
#[derive(Debug, Clone, PartialEq)]
pub struct Flown {
    /// Every candidate looked at: those flown, in the order they were flown (the screen's), then
    /// those the screen dropped that no flight reached, in the model's order.
    pub tried: Vec<Tried>,
    /// Indices into `tried` of the chains that fly, best first by real cost (at most `want`).
    pub best: Vec<usize>,
    /// Candidates the model search proposed.
    pub candidates: usize,
}

impl Flown {
    /// How many candidates ended in each outcome, in the order of [`Outcome::NAMES`].
    pub fn counts(&self) -> [(&'static str, usize); 7] {
        Outcome::NAMES.map(|n| (n, self.count(n)))
    }

    /// How many candidates ended in the outcome named `name` (one of [`Outcome::NAMES`]).
    pub fn count(&self, name: &str) -> usize {
        self.tried.iter().filter(|t| t.outcome.name() == name).count()
    }

    /// Candidates flown (every one but those the screen dropped that no flight reached).
    pub fn flown(&self) -> usize {
        self.tried.iter().filter(|t| !matches!(t.outcome, Outcome::Screened { .. })).count()
    }
}

/// Two chains flown with gravity are the same flight when their lunar periapses (release,
/// flybys, end) pair up, each within [`SAME_FLIGHT_S`] and [`SAME_FLIGHT_KM`] of the other.
/// Distinct chains of one search differ by days at their later periapses; candidates whose
/// legs re-converge onto one DE421 chain (two table families continued into the same flown one)
/// meet within minutes and a few km.
pub fn same_flight(a: &Shot, b: &Shot) -> bool {
    let peri = |s: &Shot| s.nodes.iter().filter(|n| n.kind != NodeKind::Free && n.kind != NodeKind::Deploy).copied().collect::<Vec<_>>();
    let (pa, pb) = (peri(a), peri(b));
    pa.len() == pb.len()
        && pa.iter().zip(&pb).all(|(x, y)| {
            let d = (0..3).map(|k| (x.y_in[k] - y.y_in[k]).powi(2)).sum::<f64>().sqrt();
            x.kind == y.kind && (x.tdb_s - y.tdb_s).abs() <= SAME_FLIGHT_S && d <= SAME_FLIGHT_KM
        })
}

/// [`same_flight`]'s epoch tolerance, s.
pub const SAME_FLIGHT_S: f64 = 3600.0;
/// [`same_flight`]'s position tolerance (geocentric, at each periapsis), km.
pub const SAME_FLIGHT_KM: f64 = 500.0;

/// A candidate's legs as the DE421 re-convergence takes them.
pub fn table_legs(c: &FoundChain) -> Vec<TableLeg> {
    c.legs
        .iter()
        .map(|l| TableLeg {
            name: l.name.clone(),
            vinf_kms: l.vinf_kms,
            departure: l.departure,
            theta0_deg: l.theta0_deg,
            lat0_deg: l.lat0_deg,
            tof_days: l.tof_days,
            vinf_f_kms: l.vinf_f_kms,
        })
        .collect()
}

/// The real cost of a chain flown with gravity, by the search's objective (smaller is
/// better): `max_vinf`, minus the osculating v-infinity at the last periapsis (km/s);
/// `min_vinf`, the impulses plus the burn at the last periapsis into the orbit of that
/// periapsis and `capture_apo_alt_km` (km/s; none when the arrival is already slower);
/// `min_dv`, the impulses (km/s); `min_tof`, the time from release to the last periapsis (s).
/// A chain flown from a release state counts its correction manoeuvre with the impulses.
pub fn real_cost(shot: &Shot, objective: Objective, capture_apo_alt_km: f64) -> f64 {
    let Some(end) = shot.periapses.iter().rev().find(|p| p.kind == NodeKind::End) else { return f64::INFINITY };
    match objective {
        Objective::MaxVinf => -end.vinf_in_kms,
        Objective::MinVinf => {
            let burn = CaptureOrbit::new(end.alt_km, capture_apo_alt_km.max(end.alt_km))
                .map_or(f64::INFINITY, |o| o.dv_from_periapsis_speed_kms(end.speed_in_kms).max(0.0));
            shot.total_dv_kms + burn
        }
        Objective::MinDv => shot.total_dv_kms,
        Objective::MinTof => end.tdb_s - shot.nodes.first().map_or(end.tdb_s, |n| n.tdb_s),
    }
}

/// One candidate flown.
#[allow(clippy::too_many_arguments)]
fn fly_one(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    t0: TdbSeconds,
    rank: usize,
    legs: &[TableLeg],
    objective: Objective,
    set: &Settings,
    deploy: Option<(&Release, &FirstFlyby)>,
) -> Result<Tried> {
    let patched = patched_on_table(eph, index, exact, t0, legs, set.shoot.min_alt_km, &set.legs)?;
    if let Some(leg) = patched.lost_leg {
        return Ok(Tried { rank, outcome: Outcome::LegLost { leg }, patched, shot: None });
    }
    let shot = match deploy {
        None => shoot(eph, t0, &patched, &set.shoot)?,
        Some((r, f)) => shoot_from_release(eph, r, f, &patched, &set.shoot)?,
    };
    let high = shot.periapses.iter().filter(|p| matches!(p.kind, NodeKind::Flyby | NodeKind::End)).find(|p| p.alt_km > set.max_encounter_alt_km);
    let outcome = match (shot.status, high) {
        (ShotStatus::Infeasible, _) => Outcome::Infeasible,
        (_, Some(p)) => Outcome::OutsideSoi { node: p.kind, alt_km: p.alt_km },
        _ => Outcome::Flies { cost: real_cost(&shot, objective, set.capture_apo_alt_km) },
    };
    Ok(Tried { rank, outcome, patched, shot: Some(shot) })
}

/// Flies the model search's `candidates` (best first, each its legs: [`table_legs`] of a
/// [`FoundChain`]) from `t0` until `set.want` fly or
/// `set.max_tried` were tried (see the module docs). Bad settings are errors; a candidate that
/// does not fly, or whose flight fails, is an outcome.
pub fn fly(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    t0: TdbSeconds,
    candidates: &[Vec<TableLeg>],
    objective: Objective,
    set: &Settings,
) -> Result<Flown> {
    fly_with(eph, index, exact, t0, candidates, objective, set, None)
}

/// [`fly`] for the candidates of a search from a release's first flyby `flyby`
/// ([`crate::release::first_periapsis`] of `release`; the candidates start at its date): each
/// flown from the release state itself ([`shoot_from_release`]), its correction manoeuvre costed.
pub fn fly_from_release(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    release: &Release,
    flyby: &FirstFlyby,
    candidates: &[Vec<TableLeg>],
    objective: Objective,
    set: &Settings,
) -> Result<Flown> {
    fly_with(eph, index, exact, flyby.tdb_s, candidates, objective, set, Some((release, flyby)))
}

/// A candidate's legs as the screen takes them.
fn planned(legs: &[TableLeg]) -> Vec<Planned> {
    legs.iter()
        .map(|l| Planned { name: l.name.clone(), departure: l.departure, vinf_kms: l.vinf_kms, theta0_deg: l.theta0_deg, tof_days: l.tof_days })
        .collect()
}

/// Exact legs as the re-convergence takes them.
fn exact_legs(s: &Screened) -> Vec<TableLeg> {
    s.legs.iter().map(TableLeg::from).collect()
}

/// A candidate waiting for its flight: its model rank, the legs to fly and, for one the
/// screen dropped, what it says when no flight reaches it.
struct Queued {
    rank: usize,
    legs: Vec<TableLeg>,
    screened: Option<Tried>,
}

/// The candidates in the order they are flown: without a screen, all of them as the search
/// gave them; with it (screened in parallel), first those that pass, by their exact score,
/// ties by model rank, with their exact legs, then those it dropped, in the model's order with
/// their table legs (flown only when the others ran out before `max_tried` flights: the
/// screen orders the flights, it never makes fewer of them).
fn flight_order(
    index: &BranchIndex,
    exact: &ExactSettings,
    candidates: &[Vec<TableLeg>],
    objective: Objective,
    screen: Option<&ScreenSettings>,
) -> Vec<Queued> {
    let Some(sc) = screen else {
        return candidates.iter().enumerate().map(|(rank, c)| Queued { rank, legs: c.clone(), screened: None }).collect();
    };
    let screener = Screener::new(index, exact, *sc);
    let screened: Vec<_> = candidates.par_iter().map(|c| screener.screen(None, &planned(c), objective)).collect();
    let mut pass: Vec<(f64, Queued)> = Vec::new();
    let mut out = Vec::new();
    for (rank, r) in screened.into_iter().enumerate() {
        match r {
            Ok(s) => pass.push((s.score, Queued { rank, legs: exact_legs(&s), screened: None })),
            Err(why) => out.push(Queued {
                rank,
                legs: candidates[rank].clone(),
                screened: Some(Tried {
                    rank,
                    outcome: Outcome::Screened { rule: why.name(), reason: why.to_string() },
                    patched: no_patch(),
                    shot: None,
                }),
            }),
        }
    }
    pass.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.rank.cmp(&b.1.rank)));
    pass.into_iter().map(|(_, q)| q).chain(out).collect()
}

/// The candidates `queue` flown in their order until `want` fly: as many workers as rayon has
/// threads, each taking the next candidate not yet taken; the flights stop at the first
/// candidate with which `want` of those before it (itself included) fly ([`mark_duplicate`]
/// applied in the same order). Returns those, every one flown: the flights other workers had
/// started past it are dropped, so the result depends on the order alone, not on the threads.
fn fly_in_order(queue: &[Queued], want: usize, fly: &(dyn Fn(&Queued) -> Tried + Sync)) -> Vec<Tried> {
    struct Done {
        slots: Vec<Option<Tried>>,
        /// The leading slots filled and looked at, and the chains that fly among them.
        settled: usize,
        fly: usize,
    }
    let next = AtomicUsize::new(0);
    let stop = AtomicUsize::new(usize::MAX);
    let done = Mutex::new(Done { slots: (0..queue.len()).map(|_| None).collect(), settled: 0, fly: 0 });
    let workers = rayon::current_num_threads().clamp(1, queue.len().max(1));
    rayon::scope(|sc| {
        for _ in 0..workers {
            sc.spawn(|_| {
                loop {
                    let i = next.fetch_add(1, AtomicOrdering::SeqCst);
                    if i >= queue.len() || i > stop.load(AtomicOrdering::SeqCst) {
                        break;
                    }
                    let t = fly(&queue[i]);
                    let mut d = done.lock().unwrap_or_else(|p| p.into_inner());
                    d.slots[i] = Some(t);
                    while d.fly < want && d.settled < queue.len() && d.slots[d.settled].is_some() {
                        let j = d.settled;
                        let mut prefix: Vec<Tried> = d.slots[..=j].iter_mut().map(|x| x.take().expect("settled")).collect();
                        mark_duplicate(&mut prefix);
                        d.fly = prefix.iter().filter(|t| matches!(t.outcome, Outcome::Flies { .. })).count();
                        for (x, t) in d.slots.iter_mut().zip(prefix) {
                            *x = Some(t);
                        }
                        d.settled = j + 1;
                        if d.fly >= want {
                            stop.store(j, AtomicOrdering::SeqCst);
                        }
                    }
                }
            });
        }
    });
    let d = done.into_inner().unwrap_or_else(|p| p.into_inner());
    d.slots.into_iter().take(d.settled).map(|t| t.expect("settled")).collect()
}

/// The last of `tried`, when it flies the same trajectory as an earlier chain that flies: the
/// dearer of the two (the later on a tie) becomes [`Outcome::Duplicate`] of the other.
fn mark_duplicate(tried: &mut [Tried]) {
    let Some((last, earlier)) = tried.split_last_mut() else { return };
    let (Outcome::Flies { cost }, Some(shot)) = (&last.outcome, &last.shot) else { return };
    let cost = *cost;
    for e in earlier.iter_mut() {
        let (Outcome::Flies { cost: c }, Some(s)) = (&e.outcome, &e.shot) else { continue };
        if same_flight(shot, s) {
            if cost < *c {
                e.outcome = Outcome::Duplicate { of_rank: last.rank };
            } else {
                last.outcome = Outcome::Duplicate { of_rank: e.rank };
            }
            return;
        }
    }
}

fn no_patch() -> Patched {
    Patched { legs: Vec::new(), table_legs: Vec::new(), flybys: Vec::new(), lost_leg: None, lost_reason: None }
}

#[allow(clippy::too_many_arguments)]
fn fly_with(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    t0: TdbSeconds,
    candidates: &[Vec<TableLeg>],
    objective: Objective,
    set: &Settings,
    deploy: Option<(&Release, &FirstFlyby)>,
) -> Result<Flown> {
    set.validate()?;
    let order = flight_order(index, exact, candidates, objective, set.screen.as_ref());
    let limit = order.len().min(set.max_tried);
    let mut tried = fly_in_order(&order[..limit], set.want, &|q: &Queued| {
        // A candidate whose flight fails is dropped with the error, not the whole search.
        fly_one(eph, index, exact, t0, q.rank, &q.legs, objective, set, deploy)
            .unwrap_or_else(|e| Tried { rank: q.rank, outcome: Outcome::Failed { reason: e.to_string() }, patched: no_patch(), shot: None })
    });
    let start = tried.len();
    let mut best: Vec<(f64, usize)> = tried
        .iter()
        .enumerate()
        .filter_map(|(i, t)| match t.outcome {
            Outcome::Flies { cost } => Some((cost, i)),
            _ => None,
        })
        .collect();
    best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    best.truncate(set.want);
    // Those the screen dropped and no flight reached, in the model's order.
    let mut dropped: Vec<Tried> = order.into_iter().skip(start).filter_map(|q| q.screened).collect();
    dropped.sort_by_key(|t| t.rank);
    tried.append(&mut dropped);
    Ok(Flown { tried, best: best.into_iter().map(|(_, i)| i).collect(), candidates: candidates.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shoot::{Node, Status};

    fn shot(epochs: &[f64], shift_km: f64) -> Shot {
        let kinds = [NodeKind::Start, NodeKind::Free, NodeKind::Flyby, NodeKind::End];
        let nodes = epochs
            .iter()
            .zip(kinds)
            .map(|(&t, kind)| {
                let y = [380_000.0 + shift_km, 1_000.0, -2_000.0, 0.1, 1.0, 0.0];
                Node { kind, tdb_s: t, y_in: y, y_out: y }
            })
            .collect();
        Shot {
            status: Status::Converged,
            newton_steps: 0,
            scp_steps: 0,
            periapses: Vec::new(),
            nodes,
            total_dv_kms: 0.0,
            deploy_dv_kms: 0.0,
            restored_dv_kms: 0.0,
            max_pos_defect_km: 0.0,
            max_vel_defect_kms: 0.0,
            gravity_ramp: false,
        }
    }

    fn tried(rank: usize, cost: f64, s: Shot) -> Tried {
        Tried { rank, outcome: Outcome::Flies { cost }, patched: no_patch(), shot: Some(s) }
    }

    #[test]
    fn the_same_flight_is_every_periapsis_close_in_time_and_place() {
        let t = [0.0, 4e5, 2e6, 5e6];
        let a = shot(&t, 0.0);
        assert!(same_flight(&a, &shot(&t, 0.9 * SAME_FLIGHT_KM)));
        assert!(!same_flight(&a, &shot(&t, 1.1 * SAME_FLIGHT_KM)));
        // The free node's epoch does not count; a periapsis's does.
        assert!(same_flight(&a, &shot(&[0.0, 9e5, 2e6, 5e6], 0.0)));
        assert!(!same_flight(&a, &shot(&[0.0, 4e5, 2e6, 5e6 + 1.1 * SAME_FLIGHT_S], 0.0)));
        // A chain of fewer periapses is another flight.
        let mut b = shot(&t, 0.0);
        b.nodes.remove(2);
        assert!(!same_flight(&a, &b));
    }

    #[test]
    fn of_two_flights_onto_one_trajectory_the_dearer_is_the_duplicate() {
        let t = [0.0, 4e5, 2e6, 5e6];
        let mut v = vec![tried(3, 0.2, shot(&t, 0.0)), tried(5, 0.1, shot(&[0.0, 4e5, 3e6, 6e6], 0.0)), tried(7, 0.15, shot(&t, 10.0))];
        mark_duplicate(&mut v[..2]);
        assert!(matches!(v[1].outcome, Outcome::Flies { .. }), "different flights");
        mark_duplicate(&mut v);
        assert_eq!(v[0].outcome, Outcome::Duplicate { of_rank: 7 });
        assert_eq!(v[2].outcome, Outcome::Flies { cost: 0.15 });
        // A later one that costs no less is the duplicate.
        v.push(tried(9, 0.15, shot(&t, -10.0)));
        mark_duplicate(&mut v);
        assert_eq!(v[3].outcome, Outcome::Duplicate { of_rank: 7 });
    }
}
