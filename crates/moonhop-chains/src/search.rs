//! Beam search of chains of table legs linked by lunar flybys (SPEC §5, §7).
//!
//! A chain starts at an encounter: the Moon's solar phase, an epoch, and either the incoming
//! v-infinity vector (local basis) or a speed alone (a release: the first leg may depart in
//! any direction). Leg k + 1 departs where leg k arrives: its theta0 is leg k's arrival phase
//! `theta0_k + (wM - wS) TOF_k` ([`moonhop_core::globe::solar_phase`]) and the epochs add up.
//!
//! At every encounter the search interpolates each family's branch segments
//! ([`crate::segments`]) at the exact arrival phase, for every table level that the flyby can
//! reach, and keeps the legs whose flyby is acceptable:
//!
//! - **ballistic** (no budget): the level lies within `vinf_tol_kms` of the arrival speed and
//!   the bend between the two vectors is at most [`flyby::max_bend_rad`] at the mean speed
//!   and the lowest periapsis, and at least the bend at the highest periapsis (`max_alt_km`,
//!   [`DEFAULT_MAX_ALT_KM`]: a smaller bend needs a periapsis where the flyby is no
//!   hyperbola) (refinement later removes the speed mismatch);
//! - **powered** (`max_dv_kms` and/or `max_total_dv_kms`): the two-speed powered flyby
//!   ([`flyby::flyby`]) has its periapsis between the lowest and the highest one and an
//!   impulse within the per-flyby budget, and the chain's impulses sum to at most the total budget. Levels are
//!   tried when the cheapest impulse between the two speeds (the flyby that bends the most,
//!   periapsis at the lowest radius) fits the budget.
//!
//! Chains grow breadth first; the `beam` best partial chains per depth by the objective go on
//! (with a beam at least the number of partial chains the search is exhaustive). Objectives:
//! final arrival v-infinity up (`max_vinf`) or down (`min_vinf`), total TOF down (`min_tof`),
//! estimated total impulse down (`min_dv`: the powered-flyby impulse of every flyby, at the
//! lowest periapsis where the bend needs a lower one). Ties: the shorter total TOF, then the
//! order of generation; the returned chains: score, then fewer legs, then TOF.
//!
//! # Pruning by the Tisserand-like invariant (SPEC §7)
//!
//! With a requested final v-infinity window `[lo, hi]`, only chains whose last arrival speed
//! lies in it are returned, and a partial chain is dropped when no continuation can end in
//! it. A leg conserves `K = c v sin(lat) + v^2/2` (`c = (wM - wS) aM`,
//! [`moonhop_core::jacobi::encounter_invariant`]) to within [`INVARIANT_TOL_KM2_S2`]. A leg
//! departing at speed `L` in any direction has `K0` in `[L^2/2 - cL, L^2/2 + cL]`
//! (`sin(lat)` in [-1, 1]); it arrives at a speed `v` whose own range of `K` must meet
//! `K0 ± eps`, so
//!
//! ```text
//! v <= c + sqrt((L + c)^2 + 2 eps)
//! v >= -c + sqrt((L - c)^2 - 2 eps)   (0 when (L - c)^2 <= 2 eps + c^2 - c^2, i.e. L <= 2c nearly)
//! ```
//!
//! (the lower bound is positive only when `L^2/2 - cL - eps > 0`). Each flyby then moves the
//! speed onto a table level: within `vinf_tol_kms` (ballistic) or where the cheapest impulse
//! fits the budget (powered). Iterating these maps over the remaining legs gives a superset
//! of the reachable final speeds, so a partial chain whose superset misses `[lo, hi]` has no
//! descendant in the window: the prune never drops a chain the exhaustive search would
//! return (test: `pruning_keeps_every_chain_that_ends_in_the_window`). Bends are not used
//! (every direction is allowed after a flyby), which keeps the bound safe but loose: since
//! `v <= L + 2c + ...`, with levels below `2c ≈ 1.9 km/s` it only removes chains aiming
//! more than ~`2c` above what the remaining legs can depart at, and never for low targets.

use crate::error::{ChainError, Result, invalid, non_negative};
use crate::flyby;
use crate::segments::{BranchIndex, Hit};
use moonhop_core::constants::{A_MOON, R_MOON, SECONDS_PER_DAY, w_synodic};
use moonhop_core::globe::{Departure, Subscript, solar_phase};

/// Largest change of the invariant `K` along one leg, km^2/s^2: SPEC §7's ±0.009 (the
/// shipped database's converged rows reach 0.0088), plus a margin for interpolation between
/// branch members.
pub const INVARIANT_TOL_KM2_S2: f64 = 0.01;
/// Slack of the speed-window test of a level, km/s (levels are stored values).
const LEVEL_SLACK_KMS: f64 = 1e-12;

/// What a search ranks by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Highest final arrival v-infinity.
    MaxVinf,
    /// Lowest final arrival v-infinity.
    MinVinf,
    /// Shortest total time of flight.
    MinTof,
    /// Lowest estimated total flyby impulse.
    MinDv,
}

impl Objective {
    /// Every objective, in the order of [`Objective::as_str`].
    pub const ALL: [Objective; 4] = [Objective::MaxVinf, Objective::MinVinf, Objective::MinTof, Objective::MinDv];

    /// Parses `max_vinf`, `min_vinf`, `min_tof` or `min_dv`.
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|o| o.as_str() == s).ok_or_else(|| ChainError::UnknownObjective(s.to_string()))
    }

    /// The objective's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Objective::MaxVinf => "max_vinf",
            Objective::MinVinf => "min_vinf",
            Objective::MinTof => "min_tof",
            Objective::MinDv => "min_dv",
        }
    }
}

/// Where a chain starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// Solar phase of the Moon at the encounter, deg.
    pub theta_deg: f64,
    /// Epoch of the encounter on the chain's clock, days.
    pub epoch_days: f64,
    /// Incoming v-infinity vector (local basis, km/s); `None` for a release.
    pub vinf_local_kms: Option<[f64; 2]>,
    /// Speed of a release, km/s (ignored with a vector).
    pub vinf_kms: f64,
}

impl Start {
    /// The start encounter after a leg that arrives at phase `theta_f_deg` with
    /// (`vinf_f_kms`, `lat_f_deg`, `arrival`), at `epoch_days`.
    pub fn after_arrival(theta_f_deg: f64, vinf_f_kms: f64, lat_f_deg: f64, arrival: Subscript, epoch_days: f64) -> Self {
        let v = vinf_local(vinf_f_kms, lat_f_deg, arrival);
        Start { theta_deg: theta_f_deg, epoch_days, vinf_local_kms: Some(v), vinf_kms: vinf_f_kms }
    }
}

/// The highest flyby periapsis altitude a search accepts by default, km. A patched-conic
/// flyby is a hyperbola only where the Moon's pull dominates (SPEC §5): the Earth's tidal
/// acceleration relative to the Moon, `2 muE r / aM^3`, is `2 (muE/muM) (r/aM)^3` of the
/// Moon's `muM / r^2`, 9 % at 30,000 km altitude (r = 31,737 km) and 90 % at the sphere of
/// influence (66,183 km from the centre). Far flybys are what the tables' ranking favours
/// (the smallest bends give the freest choice of the next leg), and none of them exists with
/// the real Moon's gravity: at the Artemis I date the escapes' flybys at 50,000-308,000 km
/// above the Moon never flew.
pub const DEFAULT_MAX_ALT_KM: f64 = 30_000.0;

/// Options of [`search`] (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOptions {
    /// Most and fewest legs of a returned chain (after the start).
    pub max_legs: usize,
    pub min_legs: usize,
    /// Lowest flyby periapsis altitude, km.
    pub min_alt_km: f64,
    /// Highest flyby periapsis altitude, km ([`DEFAULT_MAX_ALT_KM`]; `f64::INFINITY` for none):
    /// a ballistic flyby's periapsis is the one its bend needs at the mean speed, a powered
    /// flyby's the two-speed one.
    pub max_alt_km: f64,
    /// Largest speed mismatch of a ballistic flyby, km/s.
    pub vinf_tol_kms: f64,
    /// Largest total TOF of the legs and largest TOF of one leg, days.
    pub max_tof_days: Option<f64>,
    pub max_leg_tof_days: Option<f64>,
    /// Allowed family names (`None`: every family).
    pub families: Option<Vec<String>>,
    /// Most revolutions of one leg (`None`: any; letters of its name minus one).
    pub max_leg_revs: Option<usize>,
    pub objective: Objective,
    /// Chains returned.
    pub top: usize,
    /// Partial chains kept per depth.
    pub beam: usize,
    /// With `max_vinf` (`min_vinf`), only legs that raise (lower) the speed.
    pub monotone: bool,
    /// Budget of one powered flyby and of the whole chain, km/s.
    pub max_dv_kms: Option<f64>,
    pub max_total_dv_kms: Option<f64>,
    /// Requested window of the final arrival v-infinity, km/s.
    pub min_final_vinf_kms: Option<f64>,
    pub max_final_vinf_kms: Option<f64>,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            max_legs: 3,
            min_legs: 1,
            min_alt_km: 100.0,
            max_alt_km: DEFAULT_MAX_ALT_KM,
            vinf_tol_kms: 0.15,
            max_tof_days: None,
            max_leg_tof_days: None,
            families: None,
            max_leg_revs: None,
            objective: Objective::MaxVinf,
            top: 10,
            beam: 200,
            monotone: false,
            max_dv_kms: None,
            max_total_dv_kms: None,
            min_final_vinf_kms: None,
            max_final_vinf_kms: None,
        }
    }
}

impl SearchOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        for (name, v, lo) in [("max_legs", self.max_legs, 1), ("min_legs", self.min_legs, 1), ("top", self.top, 1), ("beam", self.beam, 1)] {
            if v < lo {
                return Err(invalid(name, v as f64, "must be an integer >= 1"));
            }
        }
        if self.min_legs > self.max_legs {
            return Err(invalid("min_legs", self.min_legs as f64, format!("larger than max_legs = {}", self.max_legs)));
        }
        non_negative("min_alt_km", self.min_alt_km)?;
        if !(self.max_alt_km >= self.min_alt_km) {
            return Err(invalid("max_alt_km", self.max_alt_km, format!("must be at least min_alt_km = {}", self.min_alt_km)));
        }
        non_negative("vinf_tol_kms", self.vinf_tol_kms)?;
        for (name, v) in [("max_tof_days", self.max_tof_days), ("max_leg_tof_days", self.max_leg_tof_days)] {
            if let Some(x) = v {
                crate::error::positive(name, x)?;
            }
        }
        for (name, v) in [
            ("max_dv_kms", self.max_dv_kms),
            ("max_total_dv_kms", self.max_total_dv_kms),
            ("min_final_vinf_kms", self.min_final_vinf_kms),
            ("max_final_vinf_kms", self.max_final_vinf_kms),
        ] {
            if let Some(x) = v {
                non_negative(name, x)?;
            }
        }
        if let (Some(lo), Some(hi)) = (self.min_final_vinf_kms, self.max_final_vinf_kms) {
            if lo > hi {
                return Err(invalid("max_final_vinf_kms", hi, format!("below min_final_vinf_kms = {lo}")));
            }
        }
        Ok(())
    }

    fn powered(&self) -> bool {
        self.max_dv_kms.is_some() || self.max_total_dv_kms.is_some()
    }

    fn window(&self) -> Option<(f64, f64)> {
        (self.min_final_vinf_kms.is_some() || self.max_final_vinf_kms.is_some())
            .then(|| (self.min_final_vinf_kms.unwrap_or(0.0), self.max_final_vinf_kms.unwrap_or(f64::INFINITY)))
    }
}

/// One leg of a found chain (database units).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLeg {
    /// The table row that starts the leg's segment (name, branch id, arrival subscript).
    pub row: usize,
    pub name: String,
    pub branch_id: u64,
    /// Departure level, km/s.
    pub vinf_kms: f64,
    pub theta0_deg: f64,
    pub departure: Subscript,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
    pub arrival: Subscript,
    pub lat_f_deg: f64,
    /// Arrival solar phase, deg in [0, 360).
    pub theta_f_deg: f64,
    /// Departure epoch, days.
    pub epoch_days: f64,
    /// Estimated impulse of the flyby before this leg, km/s (0 without one).
    pub flyby_dv_kms: f64,
}

/// One chain found by [`search`].
#[derive(Debug, Clone, PartialEq)]
pub struct FoundChain {
    pub legs: Vec<ChainLeg>,
    /// The objective's value (smaller is better: `-v` for `max_vinf`).
    pub score: f64,
    /// Total TOF, days.
    pub tof_days: f64,
    /// Estimated total impulse, km/s.
    pub dv_kms: f64,
}

/// The v-infinity vector (local basis, km/s) of speed `vinf_kms` at latitude `lat_deg`
/// ([`Departure::vinf_local`]).
pub fn vinf_local(vinf_kms: f64, lat_deg: f64, subscript: Subscript) -> [f64; 2] {
    Departure { vinf_kms, theta0_rad: 0.0, subscript, lat_rad: lat_deg.to_radians() }.vinf_local()
}

/// The Moon's solar phase (deg, [0, 360)) `tof_days` after phase `theta_deg`.
pub fn arrival_phase_deg(theta_deg: f64, tof_days: f64) -> f64 {
    let th = solar_phase(theta_deg.to_radians(), tof_days * SECONDS_PER_DAY).to_degrees();
    if th >= 360.0 { th - 360.0 } else { th }
}

/// The cheapest powered-flyby impulse (km/s) between speeds `p` and `q` with periapsis radius
/// at least `rp_min_km`: the flyby that bends the most (periapsis at `rp_min_km`; the impulse
/// grows with the periapsis radius).
fn cheapest_dv_kms(p: f64, q: f64, rp_min_km: f64) -> f64 {
    if p == q {
        return 0.0;
    }
    let b = flyby::two_speed_bend_rad(p, q, rp_min_km);
    let alt = rp_min_km - R_MOON;
    flyby::flyby([p, 0.0], [q * b.cos(), q * b.sin()], alt).map_or(f64::INFINITY, |f| f.dv_kms)
}

/// Arrival speeds (km/s) one leg departing at `level_kms` can reach: `[lo, hi]` (module docs).
fn leg_speed_range(level_kms: f64) -> (f64, f64) {
    let c = w_synodic() * A_MOON;
    let eps = INVARIANT_TOL_KM2_S2;
    let hi = c + ((level_kms + c).powi(2) + 2.0 * eps).sqrt();
    let k_lo = 0.5 * level_kms * level_kms - c * level_kms - eps;
    let lo = if k_lo > 0.0 { -c + (c * c + 2.0 * k_lo).sqrt() } else { 0.0 };
    (lo, hi)
}

// A partial chain kept by the search (an arena of nodes): its last leg and the state at its
// last encounter.
#[derive(Debug, Clone)]
struct Node {
    parent: Option<usize>,
    leg: Option<ChainLeg>,
    theta: f64,
    epoch: f64,
    vin: Option<[f64; 2]>,
    vmag: f64,
    tof: f64,
    dv: f64,
    depth: usize,
}

// A candidate leg at one depth, compact: most are discarded by the beam.
#[derive(Debug, Clone, Copy)]
struct Child {
    parent: usize,
    row: usize,
    level: usize,
    dep: Subscript,
    lat0_deg: f64,
    tof_days: f64,
    vinf_f_kms: f64,
    lat_f_deg: f64,
    /// Total TOF and impulse of the chain with this leg.
    tof: f64,
    dv: f64,
    /// `dv` is exact (else a lower bound, refined on demand for `min_dv`).
    dv_exact: bool,
    flyby_dv: f64,
}

fn score(objective: Objective, vmag: f64, tof: f64, dv: f64) -> f64 {
    match objective {
        Objective::MaxVinf => -vmag,
        Objective::MinVinf => vmag,
        Objective::MinTof => tof,
        Objective::MinDv => dv,
    }
}

impl Node {
    fn score(&self, objective: Objective) -> f64 {
        score(objective, self.vmag, self.tof, self.dv)
    }
}

impl Child {
    fn score(&self, objective: Objective) -> f64 {
        score(objective, self.vinf_f_kms, self.tof, self.dv)
    }
}

struct Searcher<'a> {
    index: &'a BranchIndex,
    opt: &'a SearchOptions,
    mask: Option<Vec<bool>>,
    rp_min_km: f64,
    rp_max_km: f64,
    /// Per-flyby and total budgets (powered mode).
    budget: Option<(f64, f64)>,
}

impl Searcher<'_> {
    /// Can a flyby from speed `v` depart at level `l` (with a per-flyby budget in powered mode)?
    fn level_ok(&self, v: f64, l: f64, budget: Option<f64>) -> bool {
        match budget {
            None => (l - v).abs() <= self.opt.vinf_tol_kms + LEVEL_SLACK_KMS,
            Some(b) => cheapest_dv_kms(v, l, self.rp_min_km) <= b + LEVEL_SLACK_KMS,
        }
    }

    /// Levels (indices) a flyby from speed `v` can depart at, with `left` km/s of total budget.
    fn levels(&self, v: f64, has_vector: bool, left: f64) -> impl Iterator<Item = usize> + '_ {
        let budget = self.budget.filter(|_| has_vector).map(|(per, _)| per.min(left));
        self.index.levels_kms.iter().enumerate().filter_map(move |(k, &l)| self.level_ok(v, l, budget).then_some(k))
    }

    /// `reach[r][k]`: can a leg departing at level `k`, followed by `r - 1` more legs, end in
    /// `window` (a superset test, module docs; the total budget is not used, which keeps it one)?
    fn reach_table(&self, window: (f64, f64), max_r: usize) -> Vec<Vec<bool>> {
        let levels = &self.index.levels_kms;
        let per = self.budget.map(|(per, _)| per);
        let range: Vec<(f64, f64)> = levels.iter().map(|&l| leg_speed_range(l)).collect();
        let mut reach = vec![vec![false; levels.len()]; max_r + 1];
        reach[1] = range.iter().map(|&(a, b)| a <= window.1 && b >= window.0).collect();
        for r in 2..=max_r {
            for k in 0..levels.len() {
                let (a, b) = range[k];
                reach[r][k] = (0..levels.len()).any(|j| {
                    let l = levels[j];
                    reach[r - 1][j] && self.level_ok(l.clamp(a, b), l, per)
                });
            }
        }
        reach
    }

    /// Can a chain at speed `v` after its last arrival end in the window within `legs` more
    /// legs (`reach` from [`Self::reach_table`])?
    fn can_reach(&self, v: f64, legs: usize, reach: &[Vec<bool>]) -> bool {
        let per = self.budget.map(|(per, _)| per);
        self.index.levels_kms.iter().enumerate().any(|(k, &l)| reach[legs][k] && self.level_ok(v, l, per))
    }

    fn children(&self, nodes: &[Node], at: usize, hits: &mut Vec<Hit>, out: &mut Vec<Child>) {
        let node = &nodes[at];
        let opt = self.opt;
        let rows = &self.index.rows;
        let tof_cap = opt.max_tof_days.unwrap_or(f64::INFINITY);
        let leg_cap = opt.max_leg_tof_days.unwrap_or(f64::INFINITY);
        let (per, total) = self.budget.unwrap_or((f64::INFINITY, f64::INFINITY));
        for level in self.levels(node.vmag, node.vin.is_some(), total - node.dv) {
            let lv = self.index.levels_kms[level];
            let max_bend = flyby::mean_speed_max_bend_rad(node.vmag, lv, self.rp_min_km);
            // The least bend: the one whose periapsis is the highest allowed.
            let min_bend = flyby::mean_speed_max_bend_rad(node.vmag, lv, self.rp_max_km);
            // Ballistic min_dv: a lower bound now, the exact impulse only for the candidates
            // that can make the beam (see `select`).
            let lazy = self.budget.is_none() && opt.objective == Objective::MinDv && node.vin.is_some();
            let lower = if lazy { cheapest_dv_kms(node.vmag, lv, self.rp_min_km) } else { 0.0 };
            for dep in Subscript::BOTH {
                hits.clear();
                self.index.segments(level, dep).at(rows, node.theta, self.mask.as_deref(), hits);
                for h in hits.iter() {
                    if !(node.tof + h.tof_days <= tof_cap && h.tof_days <= leg_cap) {
                        continue;
                    }
                    if opt.monotone
                        && ((opt.objective == Objective::MaxVinf && !(h.vinf_f_kms > lv))
                            || (opt.objective == Objective::MinVinf && !(h.vinf_f_kms < lv)))
                    {
                        continue;
                    }
                    let mut dv = 0.0;
                    if let Some(vin) = node.vin {
                        let vout = vinf_local(lv, h.lat0_deg, dep);
                        let bend = flyby::bend_rad(vin, vout);
                        if self.budget.is_some() {
                            // Cheap rejection first: more bend than the lowest periapsis gives.
                            if bend > flyby::two_speed_bend_rad(node.vmag, lv, self.rp_min_km) {
                                continue;
                            }
                            let Ok(f) = flyby::flyby(vin, vout, opt.min_alt_km) else { continue };
                            if !(f.rp_km <= self.rp_max_km) {
                                continue;
                            }
                            dv = f.dv_or_nan();
                            if !(dv <= per && node.dv + dv <= total) {
                                continue;
                            }
                        } else if !(bend <= max_bend && bend >= min_bend) {
                            continue;
                        }
                    }
                    out.push(Child {
                        parent: at,
                        row: h.row,
                        level,
                        dep,
                        lat0_deg: h.lat0_deg,
                        tof_days: h.tof_days,
                        vinf_f_kms: h.vinf_f_kms,
                        lat_f_deg: h.lat_f_deg,
                        tof: node.tof + h.tof_days,
                        dv: node.dv + if lazy { lower } else { dv },
                        dv_exact: !lazy,
                        flyby_dv: dv,
                    });
                }
            }
        }
    }

    /// The exact impulse of a child's flyby (ballistic min_dv), stored in the child.
    fn refine_dv(&self, nodes: &[Node], c: &mut Child) {
        if c.dv_exact {
            return;
        }
        let p = &nodes[c.parent];
        let vout = vinf_local(self.index.levels_kms[c.level], c.lat0_deg, c.dep);
        let dv = p.vin.map_or(0.0, |vin| flyby::flyby(vin, vout, self.opt.min_alt_km).map_or(f64::INFINITY, |f| f.dv_kms));
        c.flyby_dv = dv;
        c.dv = p.dv + dv;
        c.dv_exact = true;
    }

    /// The `keep` best of `ids` by (score, total TOF, generation order), in that order. With
    /// lower bounds (ballistic min_dv), candidates are refined in the order of their bounds
    /// until no unrefined bound can beat the `keep`-th best exact score.
    fn select(&self, nodes: &[Node], children: &mut [Child], mut ids: Vec<usize>, keep: usize) -> Vec<usize> {
        let obj = self.opt.objective;
        let cmp = |c: &[Child], a: usize, b: usize| {
            let (x, y) = (&c[a], &c[b]);
            x.score(obj).total_cmp(&y.score(obj)).then(x.tof.total_cmp(&y.tof)).then(a.cmp(&b))
        };
        if ids.iter().any(|&k| !children[k].dv_exact) {
            ids.sort_unstable_by(|&a, &b| cmp(children, a, b));
            let mut kept: Vec<usize> = Vec::with_capacity(keep + 1);
            for &k in &ids {
                // `kept` is sorted: its last is the keep-th best exact score; every later
                // bound is at least this one.
                if kept.len() >= keep && !children[k].dv_exact && children[kept[keep - 1]].dv < children[k].dv {
                    break;
                }
                self.refine_dv(nodes, &mut children[k]);
                let at = kept.partition_point(|&j| cmp(children, j, k).is_lt());
                kept.insert(at, k);
                kept.truncate(keep);
            }
            return kept;
        }
        if ids.len() > keep {
            ids.select_nth_unstable_by(keep, |&a, &b| cmp(children, a, b));
            ids.truncate(keep);
        }
        ids.sort_unstable_by(|&a, &b| cmp(children, a, b));
        ids
    }

    /// Adds a chosen child to the arena; returns its index.
    fn push(&self, nodes: &mut Vec<Node>, c: &Child) -> usize {
        let rows = &self.index.rows;
        let p = &nodes[c.parent];
        let arrival = rows.arrival[c.row];
        let theta_f = arrival_phase_deg(p.theta, c.tof_days);
        let leg = ChainLeg {
            row: c.row,
            name: rows.name[c.row].clone(),
            branch_id: rows.branch_id[c.row],
            vinf_kms: self.index.levels_kms[c.level],
            theta0_deg: p.theta,
            departure: c.dep,
            lat0_deg: c.lat0_deg,
            tof_days: c.tof_days,
            vinf_f_kms: c.vinf_f_kms,
            arrival,
            lat_f_deg: c.lat_f_deg,
            theta_f_deg: theta_f,
            epoch_days: p.epoch,
            flyby_dv_kms: c.flyby_dv,
        };
        let node = Node {
            parent: Some(c.parent),
            theta: theta_f,
            epoch: p.epoch + c.tof_days,
            vin: Some(vinf_local(c.vinf_f_kms, c.lat_f_deg, arrival)),
            vmag: c.vinf_f_kms,
            tof: c.tof,
            dv: c.dv,
            depth: p.depth + 1,
            leg: Some(leg),
        };
        nodes.push(node);
        nodes.len() - 1
    }
}

/// Searches chains from `start` over the segments of `index` (module docs).
pub fn search(index: &BranchIndex, start: &Start, opt: &SearchOptions) -> Result<Vec<FoundChain>> {
    opt.validate()?;
    crate::error::finite("theta_deg", start.theta_deg)?;
    crate::error::finite("epoch_days", start.epoch_days)?;
    let vmag = match start.vinf_local_kms {
        Some(v) => {
            let m = v[0].hypot(v[1]);
            if !(m.is_finite() && m > 0.0) {
                return Err(invalid("vinf_local_kms", m, "must be finite and non-zero"));
            }
            m
        }
        None => crate::error::positive("vinf_kms", start.vinf_kms)?,
    };
    let mut mask = opt.families.as_ref().map(|f| index.name_mask(f));
    if let Some(cap) = opt.max_leg_revs {
        // Revolutions of a name: its letters minus one (SPEC §3).
        let allowed: Vec<&str> =
            index.names.iter().filter(|n| n.chars().take_while(char::is_ascii_uppercase).count() <= cap + 1).map(String::as_str).collect();
        let by_revs = index.name_mask(&allowed);
        mask = Some(match mask {
            Some(m) => m.iter().zip(&by_revs).map(|(a, b)| *a && *b).collect(),
            None => by_revs,
        });
    }
    let budget = opt.powered().then(|| {
        let total = opt.max_total_dv_kms.unwrap_or(f64::INFINITY);
        (opt.max_dv_kms.unwrap_or(total), total)
    });
    let s = Searcher { index, opt, mask, rp_min_km: R_MOON + opt.min_alt_km, rp_max_km: R_MOON + opt.max_alt_km, budget };
    let window = opt.window();
    let reach = window.map(|w| s.reach_table(w, opt.max_legs));
    let mut nodes = vec![Node {
        parent: None,
        leg: None,
        theta: start.theta_deg.rem_euclid(360.0),
        epoch: start.epoch_days,
        vin: start.vinf_local_kms,
        vmag,
        tof: 0.0,
        dv: 0.0,
        depth: 0,
    }];
    let mut frontier = vec![0usize];
    let mut done: Vec<usize> = Vec::new();
    let mut hits = Vec::new();
    let mut children: Vec<Child> = Vec::new();
    for depth in 0..opt.max_legs {
        children.clear();
        for &at in &frontier {
            s.children(&nodes, at, &mut hits, &mut children);
        }
        if children.is_empty() {
            break;
        }
        let left = opt.max_legs - (depth + 1);
        if depth + 1 >= opt.min_legs {
            let in_window = |c: &Child| window.is_none_or(|(lo, hi)| c.vinf_f_kms >= lo && c.vinf_f_kms <= hi);
            let ok: Vec<usize> = (0..children.len()).filter(|&k| in_window(&children[k])).collect();
            for k in s.select(&nodes, &mut children, ok, opt.top) {
                let id = s.push(&mut nodes, &children[k]);
                done.push(id);
            }
        }
        if left == 0 {
            break;
        }
        let next: Vec<usize> = match &reach {
            None => (0..children.len()).collect(),
            Some(r) => (0..children.len()).filter(|&k| s.can_reach(children[k].vinf_f_kms, left, r)).collect(),
        };
        frontier = s.select(&nodes, &mut children, next, opt.beam).iter().map(|&k| s.push(&mut nodes, &children[k])).collect();
    }
    let objective = opt.objective;
    // Fewer legs first among equal scores.
    done.sort_by(|&a, &b| {
        let (na, nb) = (&nodes[a], &nodes[b]);
        na.score(objective)
            .total_cmp(&nb.score(objective))
            .then(na.depth.cmp(&nb.depth))
            .then(na.tof.total_cmp(&nb.tof))
            .then(a.cmp(&b))
    });
    done.truncate(opt.top);
    Ok(done.iter().map(|&k| chain_of(&nodes, k, objective)).collect())
}

fn chain_of(nodes: &[Node], last: usize, objective: Objective) -> FoundChain {
    let mut legs = Vec::new();
    let mut at = Some(last);
    while let Some(k) = at {
        if let Some(leg) = &nodes[k].leg {
            legs.push(leg.clone());
        }
        at = nodes[k].parent;
    }
    legs.reverse();
    let n = &nodes[last];
    FoundChain { legs, score: n.score(objective), tof_days: n.tof, dv_kms: n.dv }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segments::tests::table;
    use moonhop_core::jacobi::encounter_invariant;

    fn index() -> BranchIndex {
        BranchIndex::new(table(0.0, 1.0, 40)).unwrap()
    }

    #[test]
    fn the_speed_range_bounds_the_invariant() {
        // At the bounds, the extreme K of the arrival speed meets the departure's K ± eps.
        let c = w_synodic() * A_MOON;
        for l in [0.6, 0.9, 1.2, 2.5] {
            let (lo, hi) = leg_speed_range(l);
            let k_max = encounter_invariant(l, std::f64::consts::FRAC_PI_2);
            let k_min = encounter_invariant(l, -std::f64::consts::FRAC_PI_2);
            assert!((encounter_invariant(hi, -std::f64::consts::FRAC_PI_2) - (k_max + INVARIANT_TOL_KM2_S2)).abs() < 1e-12);
            if lo > 0.0 {
                assert!((encounter_invariant(lo, std::f64::consts::FRAC_PI_2) - (k_min - INVARIANT_TOL_KM2_S2)).abs() < 1e-12);
            } else {
                assert!(k_min - INVARIANT_TOL_KM2_S2 <= 0.0);
            }
            assert!(hi > l + 2.0 * c - 1e-9);
        }
        assert!(leg_speed_range(2.5).0 > 0.0);
    }

    #[test]
    fn a_release_chains_legs_at_the_arrival_phases() {
        let idx = index();
        let start = Start { theta_deg: 5.5, epoch_days: 2.0, vinf_local_kms: None, vinf_kms: 0.9 };
        let opt = SearchOptions { max_legs: 1, vinf_tol_kms: 0.2, ..Default::default() };
        let found = search(&idx, &start, &opt).unwrap();
        assert_eq!(found.len(), 1);
        let leg = &found[0].legs[0];
        assert_eq!((leg.name.as_str(), leg.branch_id), ("Bii", 7));
        assert!((leg.tof_days - 15.5).abs() < 1e-12 && leg.epoch_days == 2.0);
        let rate_deg_day = w_synodic().to_degrees() * SECONDS_PER_DAY;
        assert!((leg.theta_f_deg - (5.5 + rate_deg_day * 15.5)).abs() < 1e-9);
        // The second leg would start at that phase, 0.8 km/s in, 0.9 km/s out: beyond 0.05.
        let opt = SearchOptions { max_legs: 2, min_legs: 2, vinf_tol_kms: 0.05, ..Default::default() };
        assert!(search(&idx, &start, &opt).unwrap().is_empty());
    }

    #[test]
    fn bad_options_name_the_option() {
        let idx = index();
        let start = Start { theta_deg: 0.0, epoch_days: 0.0, vinf_local_kms: None, vinf_kms: 0.9 };
        let cases = [
            (SearchOptions { max_legs: 0, ..Default::default() }, "max_legs"),
            (SearchOptions { min_legs: 4, ..Default::default() }, "min_legs"),
            (SearchOptions { min_alt_km: -1.0, ..Default::default() }, "min_alt_km"),
            (SearchOptions { max_dv_kms: Some(f64::NAN), ..Default::default() }, "max_dv_kms"),
            (SearchOptions { min_final_vinf_kms: Some(2.0), max_final_vinf_kms: Some(1.0), ..Default::default() }, "max_final_vinf_kms"),
        ];
        for (opt, name) in cases {
            let e = search(&idx, &start, &opt).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let e = search(&idx, &Start { vinf_kms: 0.0, ..start }, &SearchOptions::default()).unwrap_err();
        assert!(e.to_string().contains("vinf_kms"));
        assert!(Objective::parse("fastest").is_err());
        assert_eq!(Objective::parse("min_dv").unwrap(), Objective::MinDv);
    }

    #[test]
    fn cheapest_impulse_is_the_one_at_the_lowest_periapsis() {
        let rp = R_MOON + 100.0;
        let mu = moonhop_core::constants::MU_MOON;
        for (p, q) in [(0.9, 1.2), (1.2, 0.6), (0.5, 0.51)] {
            let expected = ((q * q + 2.0 * mu / rp) as f64).sqrt() - ((p * p + 2.0 * mu / rp) as f64).sqrt();
            assert!((cheapest_dv_kms(p, q, rp) - expected.abs()).abs() < 1e-9, "{p} {q}");
        }
    }
}
