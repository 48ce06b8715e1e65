//! The minimum-delta-v chain optimiser (SPEC §9).
//!
//! A chain is a fixed sequence of legs, each of a given family, from a start (an encounter
//! with an incoming v-infinity vector, or a release at a given speed in any direction) at a
//! solar phase. Unknowns `x`: each leg's departure v-infinity `vinf_k` (the first one fixed for
//! a release) and, optionally, a shift of the start's epoch inside a window. Leg `k + 1`
//! departs at leg `k`'s arrival phase (`theta0_{k+1} = theta0_k + (wM - wS) T_k`); each leg is
//! the corrected transfer of its family at `(vinf_k, theta0_k)` ([`crate::leg`]).
//!
//! Objective: the sum of the powered-flyby impulses `|s_j|` ([`crate::flyby`]) with periapsis
//! altitude `>= h_min`; optionally plus the capture burn into a lunar orbit at the last
//! arrival, or subject to a floor on the last arrival speed (an escape).
//!
//! Sequential convex programming with exact penalties (an l1 merit): at the current chain,
//! every `s_j`, bend excess `g_j` (bend minus the largest bend at `h_min`) and the last
//! arrival speed are linearised with the leg sensitivities; the subproblem
//!
//! ```text
//! min  sum t_j + M_b sum sigma_j + M_e sigma_e + cap'(x) dx + dx' B dx / 2
//! s.t. (t_j, s_j + ds_j dx) in SOC(2)           (t_j >= |linearised impulse|)
//!      g_j + dg_j dx <= sigma_j, sigma_j >= 0  (altitude, softened)
//!      X - (p + dp dx) <= sigma_e, sigma_e >= 0 (escape floor, softened)
//!      |dx_i| <= trust_i, bounds on vinf and the epoch window
//! ```
//!
//! is a second-order-cone program solved with Clarabel, with the quadratic term
//! `dx' B dx / 2` of a damped-BFGS estimate `B` of the Lagrangian's curvature in `x` (updated
//! from every evaluated trial point with the subproblem's multipliers; zero until the first
//! pair), so that a minimum that is not at a vertex of the linearised model is reached without
//! zig-zagging along the trust region's corners. Every leg is then re-corrected at the new
//! point and the step is accepted or the trust region shrunk by the ratio of the true to the
//! predicted decrease of the merit. Outcomes are data ([`Status`]), and the best point found is
//! always returned.

use crate::error::{ChainError, Result, finite, invalid, non_negative, positive};
use crate::flyby::{CaptureOrbit, Flyby, flyby_unchecked};
use crate::leg::{Leg, LegFailure, continue_leg, continue_leg_within, fraction_reached, solve_leg};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus, SupportedConeT,
};
use moonhop_core::Subscript;
use moonhop_core::constants::{R_MOON, SECONDS_PER_DAY, w_synodic};
use moonhop_families::CorrectorConfig;

/// Penalty on the bend excess, km/s per rad (above the multipliers seen, ~1 km/s per rad).
const PENALTY_BEND: f64 = 10.0;
/// Penalty on the escape speed shortfall, per km/s.
const PENALTY_ESCAPE: f64 = 10.0;
/// Trust radius of the epoch variable, days per km/s of the v-infinity trust radius.
const EPOCH_TRUST_DAYS_PER_KMS: f64 = 20.0;
/// Predicted decreases of the merit below this (km/s) are within the noise of the leg
/// corrections and of the conic solver.
const NOISE_KMS: f64 = 1e-8;
/// Most corrections spent continuing one leg to a trial point; a step the continuation
/// cannot follow within them is rejected (the trust region shrinks) rather than chased.
const TRIAL_SOLVES: usize = 24;
/// Violations below this (rad, km/s) count as satisfied.
const FEASIBILITY_TOL: f64 = 1e-7;
/// A step that a leg cannot follow, predicted to gain less than this (km/s, 0.1 m/s), ends the
/// run at the edge of that leg's family (see [`Solution::edge_leg`]). Near a fold in
/// v-infinity a leg's arrival moves as the square root of the distance `d` to the fold, and
/// so does the merit: `m(v) = m_f + c sqrt(d)`, whose slope `c / (2 sqrt(d))` grows without
/// bound. A step of size `s >= d` that the leg cannot follow is predicted to gain
/// `P = s c / (2 sqrt(d)) >= c sqrt(d) / 2`: what is left before the fold is at most `2 P`.
/// Measured on a capture whose last leg ends at such a fold (`BBii > Eii` from theta0 180 deg,
/// 0.9 km/s): the merit crept 0.6 m/s over 30 iterations of steps below 1e-7 km/s, each
/// trial across the fold lost, and the trust region collapsed there; it now stops where less
/// than 0.2 m/s was left.
const EDGE_KMS: f64 = 1e-4;

/// Where a chain starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// An encounter with this incoming v-infinity vector (local basis, km/s): the first
    /// flyby is costed.
    Vector([f64; 2]),
    /// A release at this speed, km/s, in any direction: the first leg departs at it, uncosted.
    Speed(f64),
}

/// A leg of the sequence: its family (departure subscript) and a guess of the transfer near
/// the chain, e.g. a database row or an interpolated branch point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegGuess {
    pub subscript: Subscript,
    /// v-infinity of the guess, km/s.
    pub vinf_kms: f64,
    /// Solar phase of the guess, rad.
    pub theta0_rad: f64,
    /// Latitude, rad.
    pub lat_rad: f64,
    /// Time of flight, s.
    pub tof_s: f64,
}

/// A fixed sequence to optimise.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The Moon's solar phase at the start, rad.
    pub theta_start_rad: f64,
    pub start: Start,
    pub legs: Vec<LegGuess>,
    /// Lowest periapsis altitude of every flyby, km.
    pub min_alt_km: f64,
    /// Add the capture burn into this orbit at the last arrival.
    pub capture: Option<CaptureOrbit>,
    /// Require the last arrival v-infinity to be at least this, km/s.
    pub min_final_vinf_kms: Option<f64>,
    /// Let the start's epoch move inside `[lo, hi]` days (the phase moves with it at `wM - wS`).
    pub epoch_window_days: Option<(f64, f64)>,
}

/// Settings of the optimiser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Most SCP iterations (subproblems solved).
    pub max_iterations: u32,
    /// Initial trust radius on every v-infinity, km/s.
    pub trust_kms: f64,
    /// Below this trust radius the optimiser stops, km/s.
    pub min_trust_kms: f64,
    /// Converged when the predicted decrease of the merit is below this, km/s.
    pub tol_kms: f64,
    /// Bounds of every departure v-infinity, km/s.
    pub vinf_min_kms: f64,
    pub vinf_max_kms: f64,
    /// The corrector of every leg.
    pub corrector: CorrectorConfig,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            // Long chains creep along curved valleys of the merit (captures of 4 legs: 117
            // and 172 iterations, 29 m/s and 1.4 m/s below where 100 left them).
            max_iterations: 300,
            trust_kms: 0.05,
            min_trust_kms: 1e-10,
            tol_kms: 1e-10,
            vinf_min_kms: 0.05,
            vinf_max_kms: 4.0,
            corrector: CorrectorConfig { miss_tol_km: 1e-5, ..CorrectorConfig::default() },
        }
    }
}

/// How an optimisation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// The predicted decrease fell below the tolerance at a feasible point.
    Converged,
    /// Converged, but an altitude or the escape floor is still violated: no feasible point
    /// was found near this chain.
    Infeasible,
    /// The trust region shrank to nothing before convergence (steps kept failing).
    TrustRegionCollapsed,
    /// The iteration budget ran out.
    MaxIterations,
    /// A leg could not be solved at the start point (its family does not reach the chain's
    /// phase or speed).
    LegLost,
}

impl Status {
    /// The name used in tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::Infeasible => "infeasible",
            Self::TrustRegionCollapsed => "trust_region_collapsed",
            Self::MaxIterations => "max_iterations",
            Self::LegLost => "leg_lost",
        }
    }
}

/// The result: always the best point found.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub status: Status,
    /// Subproblems solved.
    pub iterations: u32,
    /// The legs at the best point (only those solved, when a leg was lost).
    pub legs: Vec<Leg>,
    /// The flybys: before leg `k` for `k = 0` (a start with a vector) and every `k >= 1`.
    pub flybys: Vec<(usize, Flyby)>,
    /// Capture burn at the last arrival, km/s (when asked).
    pub capture_dv_kms: Option<f64>,
    /// Sum of the flyby impulses (plus the capture burn), km/s.
    pub total_dv_kms: f64,
    /// Shift of the start's epoch, days.
    pub epoch_shift_days: f64,
    /// The lost leg and the corrector's status (status `LegLost`).
    pub lost_leg: Option<(usize, LegFailure)>,
    /// The leg that could not follow the last step, when the run stopped there: the step
    /// promised a decrease of less than 1e-4 km/s (see `EDGE_KMS`) and the leg's continuation
    /// failed on the way (its family folds or ends in v-infinity or phase within the step, or
    /// its correction needed more than the trial's budget). The point is then the best of the
    /// chain's families within about 2e-4 km/s, and the status `Converged` (or `Infeasible`
    /// when a constraint is still violated).
    pub edge_leg: Option<usize>,
    /// The merit after each accepted step, km/s (the first entry is the start point).
    pub merit_history: Vec<f64>,
}

/// One evaluated chain.
#[derive(Debug, Clone)]
struct Point {
    x: Vec<f64>,
    legs: Vec<Leg>,
    flybys: Vec<(usize, Flyby)>,
    capture: Option<(f64, f64)>,
    merit: f64,
}

/// A chain's linearised subproblem without its trust region (see [`Optimizer::model`]).
struct Model {
    /// Linear costs of the variables `dx | t | sigma | sigma_e`.
    q: Vec<f64>,
    /// Rows of the nonnegative cone (`b - A z >= 0`).
    nonneg: Vec<(Vec<f64>, f64)>,
    /// The two rows of each flyby's second-order cone.
    socs: Vec<[(Vec<f64>, f64); 2]>,
    /// The merit's constant part (the capture burn at the point).
    constant: f64,
}

/// Damped BFGS update (Powell's modification, Nocedal & Wright, Procedure 18.2) of the
/// curvature `b` from the step `s` and the change `y` of the Lagrangian's gradient; keeps `b`
/// positive definite. Before the first update (`started` false) `b` is first set to the scaled
/// identity `(y.y / s.y) I`. Returns whether `b` was updated.
fn bfgs_update(b: &mut [Vec<f64>], s: &[f64], y: &[f64], started: bool) -> bool {
    let n = s.len();
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(p, q)| p * q).sum::<f64>();
    let ss = dot(s, s);
    let sy = dot(s, y);
    if !(ss > 0.0) || !sy.is_finite() {
        return false;
    }
    if !started {
        if !(sy > 0.0) {
            return false;
        }
        let scale = dot(y, y) / sy;
        for (i, r) in b.iter_mut().enumerate() {
            r.iter_mut().for_each(|v| *v = 0.0);
            r[i] = scale;
        }
    }
    let bs: Vec<f64> = (0..n).map(|i| dot(&b[i], s)).collect();
    let sbs = dot(s, &bs);
    if !(sbs > 0.0) {
        return false;
    }
    let theta = if sy >= 0.2 * sbs { 1.0 } else { 0.8 * sbs / (sbs - sy) };
    let r: Vec<f64> = (0..n).map(|i| theta * y[i] + (1.0 - theta) * bs[i]).collect();
    let sr = dot(s, &r);
    if !(sr > 0.0) {
        return false;
    }
    for i in 0..n {
        for j in 0..n {
            b[i][j] += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
        }
    }
    true
}

/// Where each unknown lives.
struct Layout {
    /// Index of leg k's v-infinity in x, if free.
    vinf: Vec<Option<usize>>,
    /// Index of the epoch shift (days), if free.
    epoch: Option<usize>,
    n: usize,
}

fn validate(p: &Problem, s: &Settings) -> Result<()> {
    finite("theta_start", p.theta_start_rad)?;
    if p.legs.is_empty() {
        return Err(ChainError::NoLegs);
    }
    non_negative("min_alt_km", p.min_alt_km)?;
    match p.start {
        Start::Vector(v) => {
            finite("start vinf_local", v[0])?;
            finite("start vinf_local", v[1])?;
            positive("start vinf_kms", v[0].hypot(v[1]))?;
        }
        Start::Speed(v) => {
            positive("start vinf_kms", v)?;
        }
    }
    for g in &p.legs {
        positive("leg vinf_kms", g.vinf_kms)?;
        finite("leg theta0", g.theta0_rad)?;
        finite("leg lat", g.lat_rad)?;
        if g.lat_rad.abs() > std::f64::consts::FRAC_PI_2 {
            return Err(invalid("leg lat_deg", g.lat_rad.to_degrees(), "must lie in [-90, 90]"));
        }
        positive("leg tof", g.tof_s)?;
    }
    if let Some(x) = p.min_final_vinf_kms {
        positive("min_final_vinf_kms", x)?;
    }
    if let Some((lo, hi)) = p.epoch_window_days {
        finite("epoch window start", lo)?;
        finite("epoch window end", hi)?;
        if !(lo <= 0.0 && 0.0 <= hi) {
            return Err(invalid("epoch window", lo, format!("must contain 0 (got [{lo}, {hi}] days)")));
        }
    }
    positive("trust_kms", s.trust_kms)?;
    positive("tol_kms", s.tol_kms)?;
    positive("vinf_min_kms", s.vinf_min_kms)?;
    if !(s.vinf_max_kms > s.vinf_min_kms) {
        return Err(invalid("vinf_max_kms", s.vinf_max_kms, "must exceed vinf_min_kms"));
    }
    Ok(())
}

/// Optimises the chain. Bad input is an error; every outcome of a well-posed problem is a
/// [`Solution`] with its [`Status`].
pub fn optimize(problem: &Problem, settings: &Settings) -> Result<Solution> {
    validate(problem, settings)?;
    let n_legs = problem.legs.len();
    let mut vinf = Vec::with_capacity(n_legs);
    let mut n = 0;
    for k in 0..n_legs {
        if k == 0 && matches!(problem.start, Start::Speed(_)) {
            vinf.push(None);
        } else {
            vinf.push(Some(n));
            n += 1;
        }
    }
    let epoch = problem.epoch_window_days.map(|_| {
        n += 1;
        n - 1
    });
    let layout = Layout { vinf, epoch, n };
    let opt = Optimizer { p: problem, s: settings, layout };
    Ok(opt.run())
}

struct Optimizer<'a> {
    p: &'a Problem,
    s: &'a Settings,
    layout: Layout,
}

/// Derivatives of one leg's quantities with respect to x.
struct LegDerivs {
    /// d a_k / dx (two rows).
    darr: [Vec<f64>; 2],
    /// d d_k / dx: the departure vector.
    ddep: [Vec<f64>; 2],
}

impl Optimizer<'_> {
    fn speed(&self, k: usize, x: &[f64]) -> f64 {
        match (self.layout.vinf[k], self.p.start) {
            (Some(i), _) => x[i],
            (None, Start::Speed(v)) => v,
            (None, Start::Vector(_)) => unreachable!("only a release fixes a speed"),
        }
    }

    fn theta_start(&self, x: &[f64]) -> f64 {
        let shift = self.layout.epoch.map_or(0.0, |i| x[i]);
        self.p.theta_start_rad + w_synodic() * shift * SECONDS_PER_DAY
    }

    /// The flybys and the merit of a chain of solved legs.
    fn finish(&self, x: Vec<f64>, legs: Vec<Leg>) -> Point {
        let rp_min = R_MOON + self.p.min_alt_km;
        let mut flybys = Vec::new();
        if let Start::Vector(u) = self.p.start {
            flybys.push((0, flyby_unchecked(u, legs[0].departure_local(), rp_min)));
        }
        for k in 1..legs.len() {
            flybys.push((k, flyby_unchecked(legs[k - 1].arrival_local, legs[k].departure_local(), rp_min)));
        }
        let last = legs[legs.len() - 1].arrival_local;
        let p_last = last[0].hypot(last[1]);
        let capture = self.p.capture.map(|c| c.dv_kms(p_last));
        let mut merit = 0.0;
        for (_, f) in &flybys {
            merit += f.dv_kms + PENALTY_BEND * f.bend_excess_rad.max(0.0);
        }
        if let Some((dv, _)) = capture {
            merit += dv;
        }
        if let Some(floor) = self.p.min_final_vinf_kms {
            merit += PENALTY_ESCAPE * (floor - p_last).max(0.0);
        }
        Point { x, legs, flybys, capture, merit }
    }

    /// The start point: every guess corrected at its own (vinf, theta0), then continued to
    /// the chain's speed and phase.
    fn start_point(&self) -> std::result::Result<Point, (usize, LegFailure, Vec<Leg>)> {
        let mut x = vec![0.0; self.layout.n];
        for (k, g) in self.p.legs.iter().enumerate() {
            if let Some(i) = self.layout.vinf[k] {
                x[i] = g.vinf_kms.clamp(self.s.vinf_min_kms, self.s.vinf_max_kms);
            }
        }
        let mut legs: Vec<Leg> = Vec::with_capacity(self.p.legs.len());
        let mut theta = self.theta_start(&x);
        for (k, g) in self.p.legs.iter().enumerate() {
            let v = self.speed(k, &x);
            // The guess's phase taken to the turn of the chain's (phases are not reduced).
            let tau = std::f64::consts::TAU;
            let theta_guess = g.theta0_rad + tau * ((theta - g.theta0_rad) / tau).round();
            let leg = solve_leg(g.subscript, g.vinf_kms, theta_guess, g.lat_rad, g.tof_s, &self.s.corrector)
                .and_then(|at_guess| continue_leg(&at_guess, v, theta, &self.s.corrector));
            match leg {
                Ok(l) => {
                    theta = l.theta0_rad + w_synodic() * l.tof_s;
                    legs.push(l);
                }
                Err(e) => return Err((k, e, legs)),
            }
        }
        Ok(self.finish(x, legs))
    }

    /// The chain at `x`, each leg continued from `base`'s; or, when a leg cannot follow, that
    /// leg and the fraction of its way that it reached.
    fn point_at(&self, x: Vec<f64>, base: &Point) -> std::result::Result<Point, (usize, f64)> {
        let mut legs: Vec<Leg> = Vec::with_capacity(base.legs.len());
        let mut theta = self.theta_start(&x);
        for (k, b) in base.legs.iter().enumerate() {
            let v = self.speed(k, &x);
            // One correction from the first-order prediction (with continuation's guard
            // against a branch jump), continuation in steps only where that fails.
            let (lat, tof) = b.predict(v, theta);
            let direct = solve_leg(b.subscript, v, theta, lat, tof, &self.s.corrector)
                .ok()
                .filter(|l| crate::leg::accepts(b, l, lat, tof));
            let l = match direct {
                Some(l) => l,
                None => continue_leg_within(b, v, theta, &self.s.corrector, TRIAL_SOLVES)
                    .map_err(|(_, reached)| (k, fraction_reached(b, &reached, v, theta)))?,
            };
            theta = l.theta0_rad + w_synodic() * l.tof_s;
            legs.push(l);
        }
        Ok(self.finish(x, legs))
    }

    /// Chain rule through the phase recursion.
    fn derivatives(&self, pt: &Point) -> Vec<LegDerivs> {
        let n = self.layout.n;
        let mut dtheta = vec![0.0; n];
        if let Some(i) = self.layout.epoch {
            dtheta[i] = w_synodic() * SECONDS_PER_DAY;
        }
        let mut out = Vec::with_capacity(pt.legs.len());
        for (k, l) in pt.legs.iter().enumerate() {
            let mut dv = vec![0.0; n];
            if let Some(i) = self.layout.vinf[k] {
                dv[i] = 1.0;
            }
            let lin = |c: [f64; 2]| -> Vec<f64> { (0..n).map(|i| c[0] * dv[i] + c[1] * dtheta[i]).collect() };
            let dlat = lin(l.dlat);
            let dtof = lin(l.dtof);
            let darr = [lin(l.darr[0]), lin(l.darr[1])];
            let (dd_v, dd_lat) = (l.ddeparture_dvinf(), l.ddeparture_dlat());
            let ddep = [0, 1].map(|c| (0..n).map(|i| dd_v[c] * dv[i] + dd_lat[c] * dlat[i]).collect::<Vec<f64>>());
            let next: Vec<f64> = (0..n).map(|i| dtheta[i] + w_synodic() * dtof[i]).collect();
            dtheta = next;
            out.push(LegDerivs { darr, ddep });
        }
        out
    }

    /// The linearised problem at `pt`: costs and the constraint rows (without the trust
    /// region), in Clarabel's form `A z + s = b`, `s` in the cones.
    fn model(&self, pt: &Point) -> Model {
        let n = self.layout.n;
        let d = self.derivatives(pt);
        let nf = pt.flybys.len();
        let esc = self.p.min_final_vinf_kms.is_some();
        // Variables: dx (n) | t (nf) | sigma (nf) | sigma_e (esc).
        let nz = n + 2 * nf + usize::from(esc);
        let (it, isg, ise) = (n, n + nf, n + 2 * nf);
        let mut q = vec![0.0; nz];
        let mut nonneg: Vec<(Vec<f64>, f64)> = Vec::new();
        let mut socs: Vec<[(Vec<f64>, f64); 2]> = Vec::new();
        let row = || vec![0.0; nz];
        let combine = |ga: [f64; 2], da: &[Vec<f64>; 2], gb: [f64; 2], db: Option<&[Vec<f64>; 2]>| -> Vec<f64> {
            (0..n)
                .map(|i| ga[0] * da[0][i] + ga[1] * da[1][i] + db.map_or(0.0, |db| gb[0] * db[0][i] + gb[1] * db[1][i]))
                .collect()
        };
        let zero2 = [vec![0.0; n], vec![0.0; n]];
        for (j, (k, f)) in pt.flybys.iter().enumerate() {
            let g = f.gradients();
            // The incoming vector: the previous leg's arrival, or the fixed start vector.
            let din = if *k == 0 { &zero2 } else { &d[k - 1].darr };
            let ds = combine(g.ds_da, din, g.ds_db, Some(&d[*k].ddep));
            let dg = combine(g.dg_da, din, g.dg_db, Some(&d[*k].ddep));
            q[it + j] = 1.0;
            q[isg + j] = PENALTY_BEND;
            // (t_j, s + ds dx) in SOC: rows A z + s_cone = b.
            let mut r0 = row();
            r0[it + j] = -1.0;
            let mut r1 = row();
            for i in 0..n {
                r1[i] = -ds[i];
            }
            socs.push([(r0, 0.0), (r1, g.s)]);
            // g + dg dx - sigma <= 0.
            let mut rb = row();
            rb[..n].copy_from_slice(&dg);
            rb[isg + j] = -1.0;
            nonneg.push((rb, -g.g));
            let mut rs = row();
            rs[isg + j] = -1.0;
            nonneg.push((rs, 0.0));
        }
        let last = pt.legs.len() - 1;
        let a = pt.legs[last].arrival_local;
        let p_last = a[0].hypot(a[1]);
        let dp = combine([a[0] / p_last, a[1] / p_last], &d[last].darr, [0.0; 2], None);
        let mut constant = 0.0;
        if let Some((dv, slope)) = pt.capture {
            for i in 0..n {
                q[i] += slope * dp[i];
            }
            constant += dv;
        }
        if let Some(floor) = self.p.min_final_vinf_kms {
            q[ise] = PENALTY_ESCAPE;
            let mut r = row();
            for i in 0..n {
                r[i] = -dp[i];
            }
            r[ise] = -1.0;
            nonneg.push((r, p_last - floor));
            let mut rs = row();
            rs[ise] = -1.0;
            nonneg.push((rs, 0.0));
        }
        Model { q, nonneg, socs, constant }
    }

    /// The gradient in `x` of the subproblem's Lagrangian with the multipliers `y` (Clarabel's
    /// dual `z`, model rows first), evaluated on the model at some point: `q + A^T y` restricted
    /// to the `dx` columns. Differences of it between two points give the curvature.
    fn lagrangian_gradient(&self, m: &Model, y: &[f64]) -> Vec<f64> {
        let n = self.layout.n;
        let mut g = m.q[..n].to_vec();
        let soc_rows = m.socs.iter().flat_map(|s| s.iter());
        for ((r, _), yr) in m.nonneg.iter().chain(soc_rows).zip(y) {
            for i in 0..n {
                g[i] += yr * r[i];
            }
        }
        g
    }

    /// Solves the convex subproblem `m` at `pt` with trust radius `trust` (km/s) and the
    /// curvature `hess` (n x n, positive semi-definite) of the Lagrangian in `x`; returns the
    /// step, the model's merit and the multipliers of the model's rows (in
    /// [`Optimizer::lagrangian_gradient`]'s order).
    fn subproblem(&self, pt: &Point, m: &Model, trust: f64, hess: &[Vec<f64>]) -> Option<(Vec<f64>, f64, Vec<f64>)> {
        let n = self.layout.n;
        let nz = m.q.len();
        let row = || vec![0.0; nz];
        let mut nonneg = m.nonneg.clone();
        // Trust region and bounds.
        for k in 0..pt.legs.len() {
            if let Some(i) = self.layout.vinf[k] {
                let v = pt.x[i];
                let up = trust.min(self.s.vinf_max_kms - v).max(0.0);
                let dn = trust.min(v - self.s.vinf_min_kms).max(0.0);
                let mut r = row();
                r[i] = 1.0;
                nonneg.push((r, up));
                let mut r = row();
                r[i] = -1.0;
                nonneg.push((r, dn));
            }
        }
        if let (Some(i), Some((lo, hi))) = (self.layout.epoch, self.p.epoch_window_days) {
            let e = pt.x[i];
            let t = trust * EPOCH_TRUST_DAYS_PER_KMS;
            let mut r = row();
            r[i] = 1.0;
            nonneg.push((r, t.min(hi - e).max(0.0)));
            let mut r = row();
            r[i] = -1.0;
            nonneg.push((r, t.min(e - lo).max(0.0)));
        }
        // The curvature, plus a tiny proximal term that keeps the step unique where the
        // model is flat.
        let mut pdiag = vec![vec![0.0; nz]; nz];
        for i in 0..n {
            for j in 0..n {
                pdiag[i][j] = hess[i][j];
            }
            pdiag[i][i] += 1e-9;
        }
        let mut a_rows: Vec<Vec<f64>> = Vec::new();
        let mut b = Vec::new();
        for (r, bi) in &nonneg {
            a_rows.push(r.clone());
            b.push(*bi);
        }
        let mut cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(nonneg.len())];
        for s in &m.socs {
            for (r, bi) in s {
                a_rows.push(r.clone());
                b.push(*bi);
            }
            cones.push(SecondOrderConeT(2));
        }
        // Clarabel reads the upper triangle of P.
        let pm = CscMatrix::from(&pdiag).to_triu();
        let am = CscMatrix::from(&a_rows);
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: 1e-12,
            tol_gap_rel: 1e-12,
            tol_feas: 1e-12,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&pm, &m.q, &am, &b, &cones, settings).ok()?;
        solver.solve();
        if !matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return None;
        }
        let z = &solver.solution.x;
        let dx = &z[..n];
        // The model's merit (without the proximal term).
        let mut model = m.constant;
        for i in 0..nz {
            model += m.q[i] * z[i];
        }
        for i in 0..n {
            for j in 0..n {
                model += 0.5 * dx[i] * hess[i][j] * dx[j];
            }
        }
        // Multipliers of the model's rows: its nonnegative rows come first, then (after the
        // trust rows) the cones.
        let y = &solver.solution.z;
        let k = m.nonneg.len();
        let mut duals = y[..k].to_vec();
        duals.extend_from_slice(&y[nonneg.len()..]);
        Some((dx.to_vec(), model, duals))
    }

    fn run(&self) -> Solution {
        let mut pt = match self.start_point() {
            Ok(p) => p,
            Err((k, e, legs)) => {
                return Solution {
                    status: Status::LegLost,
                    iterations: 0,
                    legs,
                    flybys: Vec::new(),
                    capture_dv_kms: None,
                    total_dv_kms: f64::NAN,
                    epoch_shift_days: 0.0,
                    lost_leg: Some((k, e)),
                    edge_leg: None,
                    merit_history: Vec::new(),
                };
            }
        };
        let mut history = vec![pt.merit];
        let mut trust = self.s.trust_kms;
        let mut iterations = 0;
        let n = self.layout.n;
        // Quasi-Newton curvature of the Lagrangian in x (damped BFGS); none until a first
        // pair of points has been seen, so the first subproblem is linear.
        let mut hess = vec![vec![0.0; n]; n];
        let mut curved = false;
        let mut model = self.model(&pt);
        let mut edge_leg = None;
        let status = loop {
            if iterations >= self.s.max_iterations {
                break Status::MaxIterations;
            }
            if trust < self.s.min_trust_kms {
                break Status::TrustRegionCollapsed;
            }
            iterations += 1;
            let Some((dx, predicted_merit, duals)) = self.subproblem(&pt, &model, trust, &hess) else {
                trust *= 0.25;
                continue;
            };
            let predicted = pt.merit - predicted_merit;
            let stationary = if self.violation(&pt) <= FEASIBILITY_TOL { Status::Converged } else { Status::Infeasible };
            if predicted <= self.s.tol_kms {
                break stationary;
            }
            let x: Vec<f64> = pt.x.iter().zip(&dx).map(|(a, b)| a + b).collect();
            let step = dx.iter().take(n).fold(0.0f64, |m, v| m.max(v.abs()));
            let (trial, reached, failed_leg) = match self.point_at(x, &pt) {
                Ok(t) => (Some(t), 1.0, None),
                Err((k, f)) => (None, f, Some(k)),
            };
            let trial_model = trial.as_ref().map(|t| self.model(t));
            // Curvature from every evaluated trial point, accepted or not.
            if let (Some(t), Some(tm)) = (&trial, &trial_model) {
                let g1 = self.lagrangian_gradient(tm, &duals);
                let g0 = self.lagrangian_gradient(&model, &duals);
                let sv: Vec<f64> = t.x.iter().zip(&pt.x).map(|(a, b)| a - b).collect();
                let yv: Vec<f64> = g1.iter().zip(&g0).map(|(a, b)| a - b).collect();
                curved |= bfgs_update(&mut hess, &sv, &yv, curved);
            }
            let trial_lost = trial.is_none();
            match (trial, trial_model) {
                (Some(next), Some(next_model)) if pt.merit - next.merit >= 0.1 * predicted => {
                    let ratio = (pt.merit - next.merit) / predicted;
                    pt = next;
                    model = next_model;
                    history.push(pt.merit);
                    if ratio > 0.75 && step >= 0.5 * trust {
                        trust = (trust * 2.0).min(1.0);
                    }
                }
                // NOTE: below `NOISE_KMS` a predicted decrease cannot be told from the
                // corrector's and the conic solver's own errors: a rejected step there ends
                // the run where it stands.
                _ if predicted <= NOISE_KMS => break stationary,
                // The point sits at the edge of a leg's family (a fold in v-infinity, where
                // the leg's sensitivities grow without bound and the model keeps promising a
                // decrease across it): what is left to gain there is below 0.2 m/s.
                _ if trial_lost && predicted <= EDGE_KMS => {
                    edge_leg = failed_leg;
                    break stationary;
                }
                // A leg that could not follow the step (its family folds or ends there): the
                // next step stays inside the part of the way that it reached.
                _ if trial_lost => trust = step.min(trust) * (0.8 * reached).clamp(0.25, 0.5),
                _ => trust = 0.5 * step.min(trust),
            }
        };
        let total = pt.flybys.iter().map(|(_, f)| f.dv_kms).sum::<f64>() + pt.capture.map_or(0.0, |c| c.0);
        Solution {
            status,
            iterations,
            epoch_shift_days: self.layout.epoch.map_or(0.0, |i| pt.x[i]),
            capture_dv_kms: pt.capture.map(|c| c.0),
            total_dv_kms: total,
            flybys: pt.flybys,
            legs: pt.legs,
            lost_leg: None,
            edge_leg,
            merit_history: history,
        }
    }

    /// Largest constraint violation at a point (bend excess, rad; escape shortfall, km/s).
    fn violation(&self, pt: &Point) -> f64 {
        let mut v = pt.flybys.iter().map(|(_, f)| f.bend_excess_rad.max(0.0)).fold(0.0, f64::max);
        if let Some(floor) = self.p.min_final_vinf_kms {
            let a = pt.legs[pt.legs.len() - 1].arrival_local;
            v = v.max(floor - a[0].hypot(a[1]));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::bfgs_update;

    fn mul(b: &[Vec<f64>], s: &[f64]) -> Vec<f64> {
        b.iter().map(|r| r.iter().zip(s).map(|(p, q)| p * q).sum()).collect()
    }

    /// On a quadratic with Hessian `a`, each update meets the secant equation `B s = y` of its
    /// step; negative curvature is damped and `B` stays symmetric positive definite.
    #[test]
    fn bfgs_meets_the_secant_equation_and_stays_positive_definite() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 2.0]];
        let mut b = vec![vec![0.0; 3]; 3];
        let mut started = false;
        let steps = [[1.0, 0.0, 0.0], [0.3, 1.0, 0.0], [0.1, -0.4, 1.0], [0.5, 0.5, 0.5]];
        for s in steps {
            let y: Vec<f64> = a.iter().map(|r| r.iter().zip(&s).map(|(p, q)| p * q).sum()).collect();
            started |= bfgs_update(&mut b, &s, &y, started);
            let bs = mul(&b, &s);
            for i in 0..3 {
                assert!((bs[i] - y[i]).abs() < 1e-12, "secant: {bs:?} vs {y:?}");
            }
        }
        // Negative curvature along a step is damped, not copied: B stays positive definite
        // (its leading minors stay positive).
        bfgs_update(&mut b, &[1.0, 1.0, 0.0], &[-5.0, -5.0, 0.0], true);
        let m1 = b[0][0];
        let m2 = b[0][0] * b[1][1] - b[0][1] * b[1][0];
        let m3 = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
            + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
        assert!(m1 > 0.0 && m2 > 0.0 && m3 > 0.0, "B = {b:?}");
        // Symmetric.
        for i in 0..3 {
            for j in 0..3 {
                assert!((b[i][j] - b[j][i]).abs() < 1e-12);
            }
        }
    }
}
