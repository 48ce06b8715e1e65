//! Continuation of transfers in theta0 (SPEC §4.4) with pseudo-arclength on
//! `X = (lat_deg, tof_days, theta0_deg)`, and the driver that seeds, traces, reseeds and mirrors
//! one (v-infinity, departure) level.
//!
//! Predictor: `X + ds t`, `t` the unit null vector of the 2×3 Jacobian of `F = r(T) - rM(T)`,
//! oriented along the previous tangent. Corrector: Newton on `[F(X); t.(X - X_pred)] = 0`; once
//! an iterate is within 1e-2 km of the Moon and converging quadratically, its Newton
//! step is taken without a further evaluation and the point's description measures the miss.
//! Step control: the step grows after easy corrections and halves after failures; a correction
//! that lands farther than [`ContinuationConfig::max_jump`] × ds from the predictor is refused,
//! which keeps the branch from jumping silently to a neighbouring one (SPEC §7).
//!
//! Work that is not done twice: a branch's two directions are walked in the same rounds and, on
//! a closed curve, stop where they meet; the seeds of one scan are traced together and a walk
//! that passes through another seed stops the later one of the two ([`trace_seeds_in`]); each
//! point's description runs in the same round as the first correction of the next step.

use crate::corrector::{CorrectorConfig, Report, Status};
use crate::residual::Eval;
use crate::rounds::{Engine, Rounds, Task, join2, join_all};
use crate::error::Result;
use crate::scan::{ScanConfig, solve_from_seeds_in};
use crate::transfer::Transfer;
use moonhop_core::constants::{R_EARTH, SECONDS_PER_DAY};
use moonhop_core::frames::wrap180_deg;
use moonhop_core::{Departure, Subscript};
use nalgebra::{Matrix3, Vector3};

/// Settings of a continuation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuationConfig {
    /// First arclength step (scaled units: deg, days, deg).
    pub ds_init: f64,
    /// Smallest step before the branch is declared lost.
    pub ds_min: f64,
    /// Largest step; it bounds the theta0 spacing of the stored points.
    pub ds_max: f64,
    /// Largest distance between predictor and corrected point, in units of ds.
    pub max_jump: f64,
    /// Points per branch and direction.
    pub max_points: usize,
    /// Newton iterations per corrected point.
    pub max_iterations: u32,
}

impl Default for ContinuationConfig {
    fn default() -> Self {
        Self { ds_init: 0.5, ds_min: 1e-3, ds_max: 1.0, max_jump: 0.5, max_points: 1500, max_iterations: 8 }
    }
}

/// Why one direction of a branch ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BranchEnd {
    /// The branch came back to its start.
    Closed,
    /// The step fell below the minimum.
    Lost,
    /// The TOF left (0, max].
    TofRange,
    /// A member passes below the Earth-impact radius.
    EarthImpact,
    /// The point budget ran out.
    MaxPoints,
}

impl BranchEnd {
    /// The name stored in databases.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Closed => "closed",
            Self::Lost => "lost",
            Self::TofRange => "tof_range",
            Self::EarthImpact => "earth_impact",
            Self::MaxPoints => "max_points",
        }
    }
}

/// A traced branch: its members in arclength order.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// Stable id.
    pub id: u64,
    /// Members, from the backward end to the forward end.
    pub members: Vec<Transfer>,
    /// How the backward and the forward directions ended.
    pub ends: [BranchEnd; 2],
}

type X = Vector3<f64>;

/// The departure and TOF of a point X, or `None` outside the domain (|lat| > 90°, TOF ≤ 0).
fn point(vinf: f64, sub: Subscript, x: &X) -> Option<(Departure, f64)> {
    if x[0].abs() > 90.0 || !(x[1] > 0.0) {
        return None;
    }
    let dep = Departure::new(vinf, x[2].to_radians(), sub, x[0].to_radians()).ok()?;
    Some((dep, x[1] * SECONDS_PER_DAY))
}

/// Residual (km) and Jacobian rows in the scaled units of X (deg, days, deg).
fn scaled(e: &Eval) -> ([f64; 2], [X; 2]) {
    let (dl, dt, dth) = (std::f64::consts::PI / 180.0, SECONDS_PER_DAY, std::f64::consts::PI / 180.0);
    let rows = [
        X::new(e.d_lat[0] * dl, e.d_tof[0] * dt, e.d_theta0[0] * dth),
        X::new(e.d_lat[1] * dl, e.d_tof[1] * dt, e.d_theta0[1] * dth),
    ];
    (e.f, rows)
}

/// A difference of points with its theta0 component taken in [-180, 180) deg.
fn theta_wrapped(mut d: X) -> X {
    d[2] = wrap180_deg(d[2]);
    d
}

/// A walk of `arclength` has come back to a point `d` away (theta0 modulo 360): more than three
/// largest steps along the curve, closer than three quarters of one.
fn comes_back(d: X, arclength: f64, ds_max: f64) -> bool {
    arclength > 3.0 * ds_max && theta_wrapped(d).norm() < 0.75 * ds_max
}

/// Points a predictor extrapolates through: the walk's last accepted points.
const PREDICTOR_POINTS: usize = 5;

/// Newton's first iterate for the next point, `ds` along the walk from `x` (the last of `hist`,
/// which holds the walk's last points with their arclength): the polynomial through the last
/// [`PREDICTOR_POINTS`] points, extrapolated in arclength and moved onto the step's hyperplane
/// `t.(X - x) = ds` (the corrector's constraint, so the step is `ds` along the tangent whatever
/// the first iterate), or the tangent step `x + t ds` itself while fewer points are known or
/// where the polynomial strays more than a quarter step from it. Along the branches of a
/// paper-scale level (v-infinity 1.2 km/s, inward, ds = 1) the quartic lands about ten thousand
/// times nearer the curve than the tangent step (median latitude error 5e-8 deg against 7e-4 deg;
/// the cubic 8e-7), so that Newton's first step from it usually converges (see
/// [`PREDICTED_STEP_SAFETY`]).
fn predict(hist: &std::collections::VecDeque<(f64, X)>, x: &X, t: &X, ds: f64) -> X {
    let lin = x + t * ds;
    if hist.len() < PREDICTOR_POINTS {
        return lin;
    }
    let pts: Vec<&(f64, X)> = hist.iter().rev().take(PREDICTOR_POINTS).collect();
    let s = pts[0].0 + ds;
    let mut p = X::zeros();
    for (i, (si, xi)) in pts.iter().map(|q| (q.0, q.1)).enumerate() {
        let w: f64 = pts.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, q)| (s - q.0) / (si - q.0)).product();
        p += xi * w;
    }
    let p = p - t * t.dot(&(p - lin));
    if !p.iter().all(|v| v.is_finite()) || (p - lin).norm() > 0.25 * ds { lin } else { p }
}

fn tangent(rows: &[X; 2], prev: &X) -> Option<X> {
    let t = rows[0].cross(&rows[1]);
    let n = t.norm();
    if !(n > 0.0) || !n.is_finite() {
        return None;
    }
    let t = t / n;
    Some(if t.dot(prev) < 0.0 { -t } else { t })
}

/// A corrected continuation point: where, after how many Newton iterations, the Jacobian rows
/// of the last evaluated iterate (the next tangent's), and whether the point itself was
/// evaluated (`verified`) or is the last Newton step from an iterate that already converged
/// quadratically (its description's propagation measures its miss); `from_miss` is the miss of
/// that last evaluated iterate, `quadratic` the ratio `miss_{i+1} / miss_i^2` of the last two
/// evaluated iterates when there were two.
#[derive(Clone, Copy)]
struct Step {
    x: X,
    iterations: u32,
    rows: [X; 2],
    verified: bool,
    from_miss: f64,
    quadratic: Option<f64>,
}

/// A Newton step from an iterate at most this far from the Moon (km), after a step that cut the
/// miss a hundredfold, lands far inside the corrector's tolerance, so it is not evaluated again
/// before its description (whose propagation measures the miss; Newton goes on when it is too
/// large). Measured on the paper-scale level v-infinity 0.3 km/s, inward: the iterate's miss is
/// at most 1e-2 km in half of the steps, and every one of those 14,589 steps met the 1e-4 km
/// tolerance.
const UNVERIFIED_STEP_MAX_MISS_KM: f64 = 1e-2;

/// Newton's step from an iterate of miss `m` also goes unevaluated when the walk's measured
/// quadratic constant `k` (the miss after a step over the square of the miss before, measured
/// on the walk's last points) predicts a miss `k m^2` below this fraction of the corrector's
/// tolerance, for `m` up to [`PREDICTED_STEP_MAX_MISS_KM`]: along a smooth branch the predictor's
/// miss and Newton's constant change slowly from point to point, so most points then take one
/// evaluation instead of two. The description still measures every such point's miss, and
/// Newton goes on from it when the prediction failed.
const PREDICTED_STEP_SAFETY: f64 = 1e-2;
/// Largest miss of an iterate whose step is taken on the quadratic prediction, km.
const PREDICTED_STEP_MAX_MISS_KM: f64 = 100.0;

/// Newton on the augmented system `[F(X); t.(X - X_pred)] = 0` from `x` (the predictor, or a
/// point to verify after `it0` iterations); `None` when it fails. With `allow_unverified`, the
/// last step of a quadratically converging run, or one that the walk's quadratic constant
/// `k_walk` predicts to converge ([`PREDICTED_STEP_SAFETY`]), is returned without its
/// evaluation.
#[allow(clippy::too_many_arguments)]
async fn correct_arclength(
    r: &Rounds,
    vinf: f64,
    sub: Subscript,
    x: &X,
    xp: &X,
    t: &X,
    cc: &CorrectorConfig,
    (it0, max_it, allow_unverified, k_walk): (u32, u32, bool, f64),
) -> Option<Step> {
    let mut x = *x;
    let mut last_miss = f64::INFINITY;
    let mut quadratic = None;
    for it in it0..=max_it {
        let (dep, tof) = point(vinf, sub, &x)?;
        let (f, rows) = scaled(&r.eval(dep, tof).await?);
        let miss = f[0].hypot(f[1]);
        if last_miss.is_finite() && last_miss > 0.0 {
            quadratic = Some(miss / (last_miss * last_miss));
        }
        if miss < cc.miss_tol_km {
            return Some(Step { x, iterations: it, rows, verified: true, from_miss: miss, quadratic });
        }
        if it == max_it {
            return None;
        }
        let m = Matrix3::from_rows(&[rows[0].transpose(), rows[1].transpose(), t.transpose()]);
        let rhs = Vector3::new(-f[0], -f[1], -t.dot(&(x - xp)));
        let dx = m.lu().solve(&rhs)?;
        if !dx.iter().all(|v| v.is_finite()) {
            return None;
        }
        x += dx;
        let converging = miss <= UNVERIFIED_STEP_MAX_MISS_KM && miss < 1e-2 * last_miss;
        let predicted = miss <= PREDICTED_STEP_MAX_MISS_KM && k_walk * miss * miss < PREDICTED_STEP_SAFETY * cc.miss_tol_km;
        if allow_unverified && (converging || predicted) {
            return Some(Step { x, iterations: it + 1, rows, verified: false, from_miss: miss, quadratic });
        }
        last_miss = miss;
    }
    None
}

struct Traced {
    members: Vec<Transfer>,
    end: BranchEnd,
    /// Where a walk from beyond the TOF range stepped into it ([`Walk::entry_tof_s`]).
    entry: Option<X>,
}

/// The last accepted point of each direction of one branch, so that on a closed curve the two
/// walks stop where they meet instead of each walking the whole curve.
#[derive(Default)]
struct Frontier {
    x: Option<X>,
    t: X,
    arclength: f64,
    met: bool,
}

/// Seeds traced in the same rounds: when the walk of one passes through another, the later of
/// the two in the list stops (its branch is the earlier one's, and would be dropped at the end).
struct Claims<'a> {
    seeds: &'a [Transfer],
    cancelled: std::cell::RefCell<Vec<bool>>,
}

impl Claims<'_> {
    fn cancelled(&self, k: usize) -> bool {
        self.cancelled.borrow()[k]
    }

    /// The segment `a`–`b` of seed `k`'s walk against every other live seed.
    fn claim(&self, k: usize, a: &Transfer, b: &Transfer) {
        let mut c = self.cancelled.borrow_mut();
        let seg = Branch { id: 0, members: vec![a.clone(), b.clone()], ends: [BranchEnd::Lost; 2] };
        for (j, seed) in self.seeds.iter().enumerate() {
            if c[k] {
                return;
            }
            if j != k && !c[j] && branch_contains(&seg, seed) {
                c[j.max(k)] = true;
            }
        }
    }
}

/// Where a walk stands among the other walks of its round: its branch's other direction and,
/// when several seeds are traced together, the claims on them.
struct Company<'a> {
    frontiers: &'a std::cell::RefCell<[Frontier; 2]>,
    dir: usize,
    claims: Option<(&'a Claims<'a>, usize)>,
}

/// Settings of one walk.
struct Walk<'a> {
    vinf: f64,
    sub: Subscript,
    cc: &'a CorrectorConfig,
    cfg: &'a ContinuationConfig,
    max_tof_s: f64,
    impact_radius_km: f64,
    /// A walk that starts beyond the table's TOF range: it ends at its first point with a TOF
    /// at most this (s), which it returns as [`Traced::entry`] ([`approach_in`]).
    entry_tof_s: Option<f64>,
}

async fn trace_direction(r: &Rounds, w: &Walk<'_>, start: &Transfer, sign: f64, company: &Company<'_>) -> Traced {
    let (cc, cfg) = (w.cc, w.cfg);
    let (dir, other) = (company.dir, 1 - company.dir);
    let x0 = X::new(start.lat0_deg, start.tof_days, start.theta0_deg);
    let mut x = x0;
    let mut prev_t = X::new(0.0, 0.0, sign);
    let mut ds = cfg.ds_init;
    let mut members = Vec::new();
    let mut arclength = 0.0;
    // The Jacobian rows at x: evaluated once at the start, then those of the corrector's last
    // iterate (at x, or one converged Newton step from it).
    let mut rows = match point(w.vinf, w.sub, &x) {
        Some((dep, tof)) => r.eval(dep, tof).await.map(|e| scaled(&e).1),
        None => None,
    };
    // Newton's quadratic constant as last measured on this walk (none yet: infinite).
    let k_walk = std::cell::Cell::new(f64::INFINITY);
    let correct = |x: X, xp: X, t: X, it0: u32, allow_unverified: bool, k: f64| async move {
        correct_arclength(r, w.vinf, w.sub, &x, &xp, &t, cc, (it0, cfg.max_iterations, allow_unverified, k)).await
    };
    // The first correction of a step, when it ran alongside the last point's description.
    let mut first: Option<Option<Step>> = None;
    // The walk's last points and their arclength, for the predictor.
    let mut hist = std::collections::VecDeque::from([(0.0, x0)]);
    loop {
        if company.frontiers.borrow()[other].met {
            return Traced { members, end: BranchEnd::Closed, entry: None };
        }
        if company.claims.is_some_and(|(c, k)| c.cancelled(k)) {
            return Traced { members, end: BranchEnd::Lost, entry: None };
        }
        if members.len() >= cfg.max_points {
            return Traced { members, end: BranchEnd::MaxPoints, entry: None };
        }
        let Some(t) = rows.as_ref().and_then(|rows| tangent(rows, &prev_t)) else {
            return Traced { members, end: BranchEnd::Lost, entry: None };
        };
        if let Some(e) = w.entry_tof_s
            && !heading_in(&x, &t, e / SECONDS_PER_DAY, cfg.ds_max * cfg.max_points.saturating_sub(members.len()) as f64)
        {
            return Traced { members, end: BranchEnd::MaxPoints, entry: None };
        }
        let jump_ok = |s: &Step, xp: &X, ds: f64| (s.x - xp).norm() <= cfg.max_jump * ds;
        let step = loop {
            if ds < cfg.ds_min {
                break None;
            }
            let xp = x + t * ds;
            let got = match first.take() {
                Some(got) => got,
                None => correct(predict(&hist, &x, &t, ds), xp, t, 0, true, k_walk.get()).await,
            };
            match got {
                Some(s) if jump_ok(&s, &xp, ds) => break Some((s, xp)),
                _ => ds *= 0.5,
            }
        };
        let Some((mut s, xp)) = step else {
            return Traced { members, end: BranchEnd::Lost, entry: None };
        };
        let mut verify = !s.verified;
        let (tr, grown) = loop {
            let xn = s.x;
            if let Some(k) = s.quadratic {
                k_walk.set(k);
            }
            if w.entry_tof_s.is_some_and(|e| xn[1] > 0.0 && xn[1] * SECONDS_PER_DAY <= e) {
                return Traced { members, end: BranchEnd::TofRange, entry: Some(xn) };
            }
            if !(xn[1] > 0.0) || xn[1] * SECONDS_PER_DAY > w.max_tof_s {
                let last = members.last().unwrap_or(start);
                if xn[1] > 0.0
                    && last.status == Status::Converged
                    && let Some(edge) = tof_edge(r, w, &x, &xn, &t).await
                {
                    if let Some((c, k)) = company.claims {
                        c.claim(k, last, &edge);
                    }
                    members.push(edge);
                }
                return Traced { members, end: BranchEnd::TofRange, entry: None };
            }
            let Some((dep, tof_s)) = point(w.vinf, w.sub, &xn) else {
                return Traced { members, end: BranchEnd::Lost, entry: None };
            };
            let rep = Report { status: Status::Converged, lat_rad: dep.lat_rad, tof_s, miss_km: f64::NAN, iterations: s.iterations };
            // The description of this point and the first correction of the next step go in the
            // same rounds; the correction is the one the next pass of the loop runs first (same
            // tangent, same step), dropped when the branch ends here or the point moves.
            // The step grows after an easy correction.
            let grown = if ds <= cfg.ds_max && s.iterations <= 3 { (ds * 1.5).min(cfg.ds_max) } else { ds };
            let next_t = tangent(&s.rows, &t);
            let described = r.describe(dep, rep, w.impact_radius_km);
            let (tr, next) = match next_t {
                Some(nt) if members.len() + 1 < cfg.max_points && grown >= cfg.ds_min => {
                    let mut h = hist.clone();
                    h.push_back((arclength + (xn - x).norm(), xn));
                    let xq = xn + nt * grown;
                    let (tr, got) = join2(described, correct(predict(&h, &xn, &nt, grown), xq, nt, 0, true, k_walk.get())).await;
                    (tr, Some(got))
                }
                _ => (described.await, None),
            };
            let Some(tr) = tr else {
                return Traced { members, end: BranchEnd::Lost, entry: None };
            };
            if verify && s.from_miss > 0.0 {
                // The unevaluated step's miss, measured by the description.
                k_walk.set(tr.miss_km / (s.from_miss * s.from_miss));
            }
            if !verify || tr.miss_km < cc.miss_tol_km {
                first = next;
                break (tr, grown);
            }
            // The unevaluated last step missed the tolerance: Newton goes on from it.
            verify = false;
            match correct(xn, xp, t, s.iterations, false, f64::INFINITY).await {
                Some(v) if jump_ok(&v, &xp, ds) => s = v,
                _ => return Traced { members, end: BranchEnd::Lost, entry: None },
            }
        };
        let xn = s.x;
        let x_prev = x;
        rows = Some(s.rows);
        arclength += (xn - x).norm();
        hist.push_back((arclength, xn));
        if hist.len() > PREDICTOR_POINTS {
            hist.pop_front();
        }
        prev_t = t;
        x = xn;
        ds = grown;
        // Back at the start (theta0 modulo 360): the branch is a closed curve.
        if comes_back(x - x0, arclength, cfg.ds_max) {
            return Traced { members, end: BranchEnd::Closed, entry: None };
        }
        // Or where the other direction stands, walking towards this one: the curve is closed
        // and the two walks cover it; this point is kept and the walks end.
        let met = {
            let mut f = company.frontiers.borrow_mut();
            let o = &f[other];
            let met = o.x.is_some_and(|xo| {
                comes_back(x - xo, arclength + o.arclength, cfg.ds_max) && t.dot(&o.t) < -0.5
            });
            f[dir] = Frontier { x: Some(x), t, arclength, met };
            met
        };
        let impact = tr.status == Status::EarthImpact;
        if impact {
            let last = members.last().unwrap_or(start);
            if last.status == Status::Converged
                && let Some(edge) = impact_edge(r, w, (&x_prev, last), (&xn, &tr), &t).await
            {
                if let Some((c, k)) = company.claims {
                    c.claim(k, last, &edge);
                }
                members.push(edge);
            }
        }
        if let Some((c, k)) = company.claims {
            c.claim(k, members.last().unwrap_or(start), &tr);
        }
        members.push(tr);
        if impact {
            return Traced { members, end: BranchEnd::EarthImpact, entry: None };
        }
        if met {
            return Traced { members, end: BranchEnd::Closed, entry: None };
        }
        if let Some(e) = w.entry_tof_s
            && !approaching(&members, e / SECONDS_PER_DAY, cfg.max_points)
        {
            return Traced { members, end: BranchEnd::MaxPoints, entry: None };
        }
    }
}

/// Does a walk from beyond the TOF range, at `x` with tangent `t`, head into the range (TOF at
/// most `entry_days`) within the arclength `left`? Along its tangent, the TOF must come down and
/// reach the range within it.
fn heading_in(x: &X, t: &X, entry_days: f64, left: f64) -> bool {
    -t[1] > 0.0 && x[1] - entry_days <= -t[1] * left
}

/// Points over which a walk from beyond the TOF range measures how fast it comes down
/// ([`approaching`]).
pub const APPROACH_WINDOW_POINTS: usize = 8;

/// Does a walk from beyond the TOF range (its members so far) still come down towards the
/// range, at most `entry_days`, fast enough to get there within `max_points`? The TOF's descent
/// per point over the last [`APPROACH_WINDOW_POINTS`] points, kept up, must bring it into the
/// range within the points left. Many branches beyond the range keep their TOF for tens of
/// degrees of theta0 (the many-revolution families AAAAAAAAio ... at v-infinity 0.9 km/s change
/// by 0.1 d over 60 deg): a walk along one stops after the window instead of the whole budget.
fn approaching(members: &[Transfer], entry_days: f64, max_points: usize) -> bool {
    let n = members.len();
    if n < APPROACH_WINDOW_POINTS {
        return true;
    }
    let now = members[n - 1].tof_days;
    let rate = (members[n - APPROACH_WINDOW_POINTS].tof_days - now) / (APPROACH_WINDOW_POINTS - 1) as f64;
    rate > 0.0 && now - entry_days <= rate * max_points.saturating_sub(n) as f64
}

/// A branch that ends at an Earth impact gets a last converged member whose perigee lies at
/// most this far above the impact radius (km), see [`impact_edge`].
pub const IMPACT_EDGE_KM: f64 = 1.0;
/// Corrections spent locating an Earth-impact end ([`impact_edge`]).
const IMPACT_EDGE_ITERATIONS: usize = 8;

/// The last converged transfer before a walk's step ran into the Earth: between the converged
/// point `a` and the impacting point `b` of one step, the point where the perigee falls to the
/// impact radius, by regula falsi (Illinois) on the perigee along the chord, each trial point
/// corrected on the hyperplane through it normal to the step's tangent `t`. Returns the last
/// trial that stays clear of the Earth (status converged), once within [`IMPACT_EDGE_KM`] of
/// the radius or after [`IMPACT_EDGE_ITERATIONS`] corrections; `None` when no trial did.
///
/// Without it a branch ended one step (up to `ds_max`, 1 deg of theta0) inside the impact band,
/// and the transfers clear of the Earth within that last step were in no segment of the table
/// (seen: BBoi at v-infinity 1.8 km/s, departure o, theta0 20 deg, perigee 2.4 km above the
/// radius, between the branch's impact member at 19.79 deg and its next member at 20.79 deg).
async fn impact_edge(r: &Rounds, w: &Walk<'_>, (a, ta): (&X, &Transfer), (b, tb): (&X, &Transfer), t: &X) -> Option<Transfer> {
    let clear = |tr: &Transfer| tr.perigee_km - w.impact_radius_km;
    let found = edge_search(r, w, a, b, t, clear(ta), clear(tb), IMPACT_EDGE_KM, async |s: Step| {
        let (dep, tof_s) = point(w.vinf, w.sub, &s.x)?;
        let rep = Report { status: Status::Converged, lat_rad: dep.lat_rad, tof_s, miss_km: f64::NAN, iterations: s.iterations };
        let tr = r.describe(dep, rep, w.impact_radius_km).await?;
        Some((clear(&tr), tr))
    })
    .await;
    found.filter(|tr| tr.status == Status::Converged)
}

/// Regula falsi (Illinois) along the chord from `a` (where the function is `ga >= 0`) to `b`
/// (`gb < 0`) of one walk step: each trial point is corrected on the hyperplane through it
/// normal to the step's tangent `t` and `eval`ed (the function's value there and what it
/// describes); the last trial with a value >= 0 is returned once within `tol` of 0 or after
/// [`IMPACT_EDGE_ITERATIONS`] corrections, `None` when no trial had one.
#[allow(clippy::too_many_arguments)]
async fn edge_search<T>(r: &Rounds, w: &Walk<'_>, a: &X, b: &X, t: &X, ga: f64, gb: f64, tol: f64, eval: impl AsyncFn(Step) -> Option<(f64, T)>) -> Option<T> {
    let (mut la, mut ga, mut lb, mut gb) = (0.0, ga, 1.0, gb);
    if !(ga >= 0.0 && gb < 0.0) {
        return None;
    }
    let mut best = None;
    // Which end the last trial replaced (Illinois: an end kept twice has its value halved).
    let mut last_side = 0;
    for _ in 0..IMPACT_EDGE_ITERATIONS {
        let lam = ((la * gb - lb * ga) / (gb - ga)).clamp(la + 0.01 * (lb - la), lb - 0.01 * (lb - la));
        let xp = a + (b - a) * lam;
        let Some(s) = correct_arclength(r, w.vinf, w.sub, &xp, &xp, t, w.cc, (0, w.cfg.max_iterations, false, f64::INFINITY)).await else {
            break;
        };
        let Some((g, found)) = eval(s).await else { break };
        if g >= 0.0 {
            best = Some(found);
            if g <= tol {
                break;
            }
            if last_side == -1 {
                gb *= 0.5;
            }
            (la, ga, last_side) = (lam, g, -1);
        } else {
            if last_side == 1 {
                ga *= 0.5;
            }
            (lb, gb, last_side) = (lam, g, 1);
        }
    }
    best
}

/// A branch that leaves the TOF range gets a last converged member at most this far below the
/// longest TOF (days), see [`tof_edge`].
pub const TOF_EDGE_DAYS: f64 = 0.01;

/// The last transfer before a walk's step left the TOF range: between the point `a` and the
/// point `b` past `max_tof` of one step, the point where the TOF reaches `max_tof`, by regula
/// falsi (Illinois) on the TOF along the chord as in [`impact_edge`]; described once within
/// [`TOF_EDGE_DAYS`] of it or after [`IMPACT_EDGE_ITERATIONS`] corrections; `None` when no trial
/// stayed in the range or the last one is not converged clear of the Earth.
///
/// Without it a branch ended up to one step (1 d of TOF) short of the longest TOF, and the
/// transfers in that last step were in no segment of the table (seen: BCBoi at v-infinity
/// 0.6 km/s, departure o, theta0 155 deg, TOF 179.986 d, the branch's last member at 155.81 deg
/// and 179.912 d).
async fn tof_edge(r: &Rounds, w: &Walk<'_>, a: &X, b: &X, t: &X) -> Option<Transfer> {
    let max_days = w.max_tof_s / SECONDS_PER_DAY;
    let room = |x: &X| max_days - x[1];
    let (x, iterations) = edge_search(r, w, a, b, t, room(a), room(b), TOF_EDGE_DAYS, async |s: Step| Some((room(&s.x), (s.x, s.iterations)))).await?;
    let (dep, tof_s) = point(w.vinf, w.sub, &x)?;
    let rep = Report { status: Status::Converged, lat_rad: dep.lat_rad, tof_s, miss_km: f64::NAN, iterations };
    let tr = r.describe(dep, rep, w.impact_radius_km).await?;
    (tr.status == Status::Converged).then_some(tr)
}

/// The branch through a converged transfer, traced both ways, as a task of [`Rounds`].
pub async fn trace_in(r: &Rounds, start: &Transfer, id: u64, scan: &ScanConfig, cfg: &ContinuationConfig) -> Branch {
    trace_claimed(r, start, id, scan, cfg, None).await
}

async fn trace_claimed(
    r: &Rounds,
    start: &Transfer,
    id: u64,
    scan: &ScanConfig,
    cfg: &ContinuationConfig,
    claims: Option<(&Claims<'_>, usize)>,
) -> Branch {
    trace_entering(r, start, id, scan, cfg, claims, None).await.0
}

/// [`trace_claimed`], and with `entry_tof_days` a walk from beyond the table's TOF range: each
/// direction ends where it first steps to a TOF at most `entry_tof_days`, and that point is
/// returned (backward direction first).
async fn trace_entering(
    r: &Rounds,
    start: &Transfer,
    id: u64,
    scan: &ScanConfig,
    cfg: &ContinuationConfig,
    claims: Option<(&Claims<'_>, usize)>,
    entry_tof_days: Option<f64>,
) -> (Branch, [Option<X>; 2]) {
    let cc = CorrectorConfig { max_iterations: cfg.max_iterations, ..scan.corrector };
    let w = Walk {
        vinf: start.vinf_kms,
        sub: start.departure,
        cc: &cc,
        cfg,
        max_tof_s: scan.max_tof_days * SECONDS_PER_DAY,
        impact_radius_km: R_EARTH + scan.impact_alt_km,
        entry_tof_s: entry_tof_days.map(|d| d * SECONDS_PER_DAY),
    };
    let frontiers = std::cell::RefCell::new([Frontier::default(), Frontier::default()]);
    let (c0, c1) = (Company { frontiers: &frontiers, dir: 0, claims }, Company { frontiers: &frontiers, dir: 1, claims });
    let (bwd, fwd) = join2(trace_direction(r, &w, start, -1.0, &c0), trace_direction(r, &w, start, 1.0, &c1)).await;
    let met = frontiers.borrow().iter().any(|f| f.met);
    let entries = [bwd.entry, fwd.entry];
    let mut members: Vec<Transfer> = bwd.members.into_iter().rev().collect();
    members.push(start.clone());
    if met || fwd.end != BranchEnd::Closed || bwd.end != BranchEnd::Closed {
        members.extend(fwd.members);
    } else {
        // Each walk went round the whole closed curve; keep the forward walk only.
        members = std::iter::once(start.clone()).chain(fwd.members).collect();
    }
    for (k, m) in members.iter_mut().enumerate() {
        m.branch_id = id;
        m.branch_seq = k as u32;
    }
    (Branch { id, members, ends: [bwd.end, fwd.end] }, entries)
}

/// Traces the branch through a converged transfer, both ways (scalar propagations).
pub fn trace(start: &Transfer, id: u64, scan: &ScanConfig, cfg: &ContinuationConfig) -> Branch {
    let r = Rounds::new(Engine::Scalar, scan.corrector.tol);
    r.block_on(trace_in(&r, start, id, scan, cfg))
}

/// Does a branch pass through `t` (same theta0, latitude and TOF within tolerance)?
pub fn branch_contains(branch: &Branch, t: &Transfer) -> bool {
    const LAT_TOL_DEG: f64 = 1e-3;
    const TOF_TOL_DAYS: f64 = 1e-3;
    // A closed branch also joins its last member to its first.
    let closed = branch.ends == [BranchEnd::Closed; 2] && branch.members.len() > 2;
    let wrap = closed.then(|| (&branch.members[branch.members.len() - 1], &branch.members[0]));
    let mut segments = branch.members.windows(2).map(|w| (&w[0], &w[1])).chain(wrap);
    segments.any(|(a, b)| {
        let dth = wrap180_deg(b.theta0_deg - a.theta0_deg);
        let rel = wrap180_deg(t.theta0_deg - a.theta0_deg);
        if dth == 0.0 {
            return rel.abs() < 1e-9 && (a.lat0_deg - t.lat0_deg).abs() < LAT_TOL_DEG;
        }
        let u = rel / dth;
        if !(-1e-9..=1.0 + 1e-9).contains(&u) {
            return false;
        }
        let lat = a.lat0_deg + u * (b.lat0_deg - a.lat0_deg);
        let tof = a.tof_days + u * (b.tof_days - a.tof_days);
        (lat - t.lat0_deg).abs() < LAT_TOL_DEG * (1.0 + 50.0 * (b.lat0_deg - a.lat0_deg).abs())
            && (tof - t.tof_days).abs() < TOF_TOL_DAYS * (1.0 + 50.0 * (b.tof_days - a.tof_days).abs())
    }) || branch.members.iter().any(|m| crate::scan::same_transfer(m, t))
}

/// The 180° image of a transfer, not re-corrected (flagged `mirrored`).
pub fn mirror(t: &Transfer) -> Transfer {
    Transfer {
        theta0_deg: (t.theta0_deg + 180.0).rem_euclid(360.0),
        theta_f_deg: (t.theta_f_deg + 180.0).rem_euclid(360.0),
        apogee_angle_deg: (t.apogee_angle_deg + 180.0).rem_euclid(360.0),
        mirrored: true,
        ..t.clone()
    }
}

/// Settings of a level build: where to scan for seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelConfig {
    /// Scan settings (grid, TOF range, corrector).
    pub scan: ScanConfig,
    /// Continuation settings.
    pub continuation: ContinuationConfig,
    /// theta0 values of the seed scans, deg, in order.
    pub seed_theta0_deg: Vec<f64>,
    /// Use 180° images of the seeds as further seeds.
    pub mirror_seeds: bool,
    /// Extra seed scans placed in the middle of the widest theta0 holes of the families found so
    /// far (largest first), after the configured seeds and the mirrored ones.
    pub reseed_scans: usize,
    /// The seed scans (and reseed scans) reach this far past the scan's `max_tof_days`, days
    /// (0: not at all). A transfer found there, beyond the table's range, on no walk yet, is
    /// walked in theta0 until its branch enters the range ([`APPROACH_MAX_POINTS`] points per
    /// direction at most), and the branch is traced from there; nothing beyond the range is kept.
    pub seed_tof_margin_days: f64,
}

/// Holes in the theta0 coverage of every family (name) of `branches`, widest first: centre and
/// width, deg. Members of one family closer than `join_deg` in theta0 cover the gap between them.
pub fn holes(branches: &[Branch], join_deg: f64) -> Vec<(f64, f64)> {
    let mut by_name: std::collections::BTreeMap<&str, Vec<f64>> = std::collections::BTreeMap::new();
    for b in branches {
        for m in &b.members {
            by_name.entry(m.name.as_str()).or_default().push(m.theta0_deg.rem_euclid(360.0));
        }
    }
    let mut out = Vec::new();
    for (_, mut th) in by_name {
        th.sort_by(f64::total_cmp);
        th.dedup();
        for (k, &a) in th.iter().enumerate() {
            let b = if k + 1 < th.len() { th[k + 1] } else { th[0] + 360.0 };
            if b - a > join_deg {
                out.push(((a + 0.5 * (b - a)).rem_euclid(360.0), b - a));
            }
        }
    }
    out.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.total_cmp(&y.0)));
    out
}

/// Builds every branch of one (v-infinity, departure) level: seed scans at the configured theta0
/// values in order, each seed not already on a branch traced (in parallel, kept in seed order,
/// later seeds on an earlier branch dropped), then the mirrored seeds, then the reseed scans,
/// and last the branches that the seed and reseed scans meet only beyond the TOF range
/// ([`LevelConfig::seed_tof_margin_days`]), traced from where their walks entered it. `id_base`
/// numbers the branches. Propagations of corrections and continuation run on `engine`.
pub fn build_level(vinf_kms: f64, sub: Subscript, cfg: &LevelConfig, id_base: u64, engine: Engine) -> Result<Vec<Branch>> {
    let r = Rounds::new(engine, cfg.scan.corrector.tol);
    r.block_on(build_level_in(&r, vinf_kms, sub, cfg, id_base))
}

/// The branches of a level build so far, the walks from beyond the TOF range
/// ([`approach_in`]), the points where they entered the range (traced last), and the next
/// branch id.
struct LevelState {
    branches: Vec<Branch>,
    outside: Vec<Branch>,
    entries: Vec<X>,
    next_id: u64,
}

/// Points per direction of a walk from a transfer beyond the table's TOF range
/// ([`LevelConfig::seed_tof_margin_days`]) before it is given up. Such a walk needs at least one
/// point per day of TOF it comes down (the steps are at most `ds_max` = 1 in deg and days
/// combined); the branch of ADCio at v-infinity 0.9 km/s, departure i, in the table's range
/// between theta0 242.8 and 245.3 deg only, is met by the seed scan at 270 deg at 199.0 d,
/// some 25 deg of theta0 away.
pub const APPROACH_MAX_POINTS: usize = 64;

/// [`build_level`] as a task of [`Rounds`], so that several levels advance in the same rounds.
pub async fn build_level_in(r: &Rounds, vinf_kms: f64, sub: Subscript, cfg: &LevelConfig, id_base: u64) -> Result<Vec<Branch>> {
    cfg.scan.validate()?;
    let beyond = ScanConfig { max_tof_days: cfg.scan.max_tof_days + cfg.seed_tof_margin_days.max(0.0), ..cfg.scan };
    beyond.validate()?;
    let mut st = LevelState { branches: Vec::new(), outside: Vec::new(), entries: Vec::new(), next_id: id_base };
    let mut seeds_all: Vec<Transfer> = Vec::new();
    for &th in &cfg.seed_theta0_deg {
        let fresh = seed_scan(r, vinf_kms, sub, th, cfg, &beyond, &mut st).await?;
        seeds_all.extend(fresh);
    }
    if cfg.mirror_seeds {
        let points: Vec<X> = seeds_all.iter().map(mirror).map(|m| X::new(m.lat0_deg, m.tof_days, m.theta0_deg)).collect();
        let corrected = correct_points(r, vinf_kms, sub, &points, &cfg.scan).await;
        let fresh: Vec<Transfer> = corrected
            .into_iter()
            .filter(|s| s.status == Status::Converged && !st.branches.iter().any(|b| branch_contains(b, s)))
            .collect();
        add_branches(r, &mut st.branches, &mut st.next_id, fresh, cfg).await;
    }
    // Reseed in the widest holes; an angle already scanned is not scanned again.
    let join = 2.0 * cfg.continuation.ds_max.max(1.0);
    let mut tried: Vec<f64> = cfg.seed_theta0_deg.clone();
    let near = |t: f64, u: f64| wrap180_deg(t - u).abs() < 2.0;
    for _ in 0..cfg.reseed_scans {
        let Some(th) = holes(&st.branches, join)
            .into_iter()
            .map(|(c, _)| (c * 1e6).round() / 1e6)
            .find(|&c| !tried.iter().any(|&t| near(t, c)))
        else {
            break;
        };
        tried.push(th);
        seed_scan(r, vinf_kms, sub, th, cfg, &beyond, &mut st).await?;
    }
    // Last, the branches where the walks from beyond the range entered it: before the reseeds
    // they would move the holes, and the reseed scans with them.
    let entered: Vec<Transfer> = correct_points(r, vinf_kms, sub, &st.entries, &cfg.scan)
        .await
        .into_iter()
        .filter(|s| s.status == Status::Converged && !st.branches.iter().any(|b| branch_contains(b, s)))
        .collect();
    add_branches(r, &mut st.branches, &mut st.next_id, entered, cfg).await;
    Ok(st.branches)
}

/// One seed scan at `theta0_deg` (to the TOF of `beyond`): the branches through its transfers
/// in the TOF range that lie on no branch yet, and, in the same rounds, the walks from its
/// transfers beyond the range that lie on no walk yet ([`approach_in`]), whose points of entry
/// into the range are kept in `st` for the end of the level. Returns the scan's fresh transfers
/// in the range (the seeds that are mirrored).
async fn seed_scan(
    r: &Rounds,
    vinf_kms: f64,
    sub: Subscript,
    theta0_deg: f64,
    cfg: &LevelConfig,
    beyond: &ScanConfig,
    st: &mut LevelState,
) -> Result<Vec<Transfer>> {
    let dep = Departure::new(vinf_kms, theta0_deg.to_radians(), sub, 0.0)?;
    let max_days = cfg.scan.max_tof_days;
    let past_range = |s: &Transfer| beyond.max_tof_days > max_days && s.tof_days > max_days;
    let (past, fresh): (Vec<Transfer>, Vec<Transfer>) = crate::scan::solve_in(r, &dep, beyond)
        .await?
        .into_iter()
        .filter(|s| s.status == Status::Converged && !st.branches.iter().any(|b| branch_contains(b, s)))
        .partition(past_range);
    let LevelState { branches, outside, entries, next_id } = st;
    let ((), (walks, entered)) = join2(
        add_branches(r, branches, next_id, fresh.clone(), cfg),
        approach_in(r, &past, outside, beyond, max_days, &cfg.continuation),
    )
    .await;
    outside.extend(walks);
    entries.extend(entered);
    Ok(fresh)
}

/// Walks from transfers beyond the table's TOF range (`seeds`, in order; those on a walk of
/// `outside` are not walked again), in theta0 both ways with the TOF bound of `beyond`, each
/// direction until it steps into the range (TOF at most `max_days`), leaves `beyond`'s range,
/// hits the Earth, or has walked [`APPROACH_MAX_POINTS`] points. A walk that passes through a
/// later seed stops that one, as in [`trace_seeds_in`]. Returns the walks and the points where
/// they entered the range, in seed order (backward direction first).
async fn approach_in(
    r: &Rounds,
    seeds: &[Transfer],
    outside: &[Branch],
    beyond: &ScanConfig,
    max_days: f64,
    cfg: &ContinuationConfig,
) -> (Vec<Branch>, Vec<X>) {
    let cfg = ContinuationConfig { max_points: cfg.max_points.min(APPROACH_MAX_POINTS), ..*cfg };
    let on_walk: Vec<bool> = seeds.iter().map(|s| outside.iter().any(|k| branch_contains(k, s))).collect();
    let claims = Claims { seeds, cancelled: std::cell::RefCell::new(on_walk) };
    let none = || (Branch { id: 0, members: Vec::new(), ends: [BranchEnd::Lost; 2] }, [None, None]);
    let tasks: Vec<Task<'_, (Branch, [Option<X>; 2])>> = seeds
        .iter()
        .enumerate()
        .map(|(k, s)| match claims.cancelled(k) {
            true => Box::pin(std::future::ready(none())) as Task<'_, _>,
            false => Box::pin(trace_entering(r, s, 0, beyond, &cfg, Some((&claims, k)), Some(max_days))),
        })
        .collect();
    let mut walks = Vec::new();
    let mut entries = Vec::new();
    for (b, e) in join_all(tasks).await {
        if !b.members.is_empty() {
            walks.push(b);
        }
        entries.extend(e.into_iter().flatten());
    }
    (walks, entries)
}

/// Points `(lat0 deg, TOF d, theta0 deg)` near transfers, each corrected at its theta0 (in
/// parallel); the converged ones in order.
async fn correct_points(r: &Rounds, vinf_kms: f64, sub: Subscript, points: &[X], scan: &ScanConfig) -> Vec<Transfer> {
    let seeds: Vec<(Departure, f64)> = points
        .iter()
        .filter_map(|x| Departure::new(vinf_kms, x[2].to_radians(), sub, x[0].to_radians()).ok().map(|d| (d, x[1])))
        .collect();
    let tasks: Vec<Task<'_, Option<Transfer>>> = seeds
        .iter()
        .map(|(d, tof)| {
            let s = [crate::scan::Seed { lat_rad: d.lat_rad, tof_s: tof * SECONDS_PER_DAY }];
            Box::pin(async move { solve_from_seeds_in(r, d, &s, scan).await.into_iter().next() }) as Task<'_, _>
        })
        .collect();
    join_all(tasks).await.into_iter().flatten().collect()
}

async fn add_branches(r: &Rounds, branches: &mut Vec<Branch>, next_id: &mut u64, fresh: Vec<Transfer>, cfg: &LevelConfig) {
    for mut b in trace_seeds_in(r, &fresh, branches, &cfg.scan, &cfg.continuation).await {
        b.id = *next_id;
        for m in &mut b.members {
            m.branch_id = *next_id;
        }
        *next_id += 1;
        branches.push(b);
    }
}

/// The branches through `seeds` (in order) that are new: a seed on a branch of `kept` or on
/// the branch of an earlier seed gives none. The seeds are traced in the same rounds; when the
/// walk of one passes through another, the later of the two stops, so no branch is traced twice
/// (the walks of a branch's seeds cover its stretch between them once more at most). Ids are
/// left at 0.
pub async fn trace_seeds_in(r: &Rounds, seeds: &[Transfer], kept: &[Branch], scan: &ScanConfig, cfg: &ContinuationConfig) -> Vec<Branch> {
    let on_kept: Vec<bool> = seeds.iter().map(|s| kept.iter().any(|k| branch_contains(k, s))).collect();
    let claims = Claims { seeds, cancelled: std::cell::RefCell::new(on_kept) };
    let tasks: Vec<Task<'_, Branch>> = seeds
        .iter()
        .enumerate()
        .map(|(k, s)| match claims.cancelled(k) {
            true => Box::pin(std::future::ready(Branch { id: 0, members: Vec::new(), ends: [BranchEnd::Lost; 2] })) as Task<'_, Branch>,
            false => Box::pin(trace_claimed(r, s, 0, scan, cfg, Some((&claims, k)))),
        })
        .collect();
    let traced = join_all(tasks).await;
    let cancelled = claims.cancelled.into_inner();
    let mut out: Vec<Branch> = Vec::new();
    for ((seed, b), cancelled) in seeds.iter().zip(traced).zip(cancelled) {
        if !cancelled && !out.iter().chain(kept).any(|k| branch_contains(k, seed) || retraces(&b, k)) {
            out.push(b);
        }
    }
    out
}

/// Members of a branch sampled by [`retraces`].
const RETRACE_SAMPLE: usize = 16;

/// Does `b` walk the curve of `k` again? Three quarters of a sample of its members lie on `k`.
/// A seed can escape [`branch_contains`] of the branch it lies on where that branch bends fast
/// (its linear interpolation in theta0 between members misses the arc there), and its walk then
/// retraces the branch; the retraced copy is dropped.
fn retraces(b: &Branch, k: &Branch) -> bool {
    let n = b.members.len();
    if n < 4 || k.members.len() < 2 {
        return false;
    }
    let picks: Vec<&Transfer> = (0..RETRACE_SAMPLE.min(n)).map(|i| &b.members[i * n / RETRACE_SAMPLE.min(n)]).collect();
    let on = picks.iter().filter(|m| branch_contains(k, m)).count();
    4 * on >= 3 * picks.len()
}
