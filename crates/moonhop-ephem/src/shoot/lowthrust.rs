//! Low-thrust trajectories (SPEC §10): multiple shooting over zero-order-hold thrust segments
//! from a release, solved by sequential convex programming with Clarabel.
//!
//! **Transcription.** The release fixes the start: the state `y0 = (r, v, m0)` at the epoch
//! `t0` (geocentric ICRF, km, km/s; `m0` the wet mass). The trajectory is `N` segments
//! ([`SegmentPlan`]), each a thrust arc with a control `u_k` (throttle times direction,
//! constant in its [`ThrustFrame`]) or a coast (`u_k = 0`, fixed); segment `k` starts at node
//! `k` at `t_k = t0 + sum_{j<k} T_j`. The unknowns are the node states and masses
//! `x_1 .. x_N` (7 each, `x_N` the end), each arc's `u_k` (3) and throttle bound `sigma_k`,
//! and each segment's duration `T_k`, free within its bounds (so the final time is free). The
//! equality rows are
//!
//! ```text
//! F_k(x_k, u_k, T_k, t_k) - x_{k+1} = 0     7 rows per segment, x_0 = y0
//! e(x_N, t_N)                       = 0     the end condition
//! ```
//!
//! `F_k` the flight of segment `k` ([`crate::thrust::fly_segment`]: the SPEC §8 force with the
//! Moon's gravity, thrust and mass flow, a solar-electric engine off in the shadows), its
//! partials from [`fly_segment_sensitivities`]: `stm` in `x_k`, `du` in `u_k`, `d_duration` in
//! `T_k` and `d_start` in every earlier `T_j`; `-I` in `x_{k+1}`. Velocity rows are scaled by
//! `1e5` s and mass rows by [`MASS_ROW_KM_PER_KG`], so that every row reads in km.
//!
//! **Constraints** (exact in every convex step): `|u_k| <= sigma_k <= 1` (a second-order cone
//! of dimension 4 and a bound), `T_min,k <= T_k <= T_max,k` (an arc's longest duration at most
//! [`Settings::max_arc_s`], a coast's shortest at least [`Settings::min_coast_s`]: LunaH-Map's
//! 5 d and 0.5 d), `m_dry <= m_k <= m0` at every node (the propellant limit at the last).
//!
//! **End conditions** ([`Target`]): a fixed geocentric state `(r, v)` at the end (any epoch,
//! the mass free); or a loose lunar capture ([`Capture`]): at the end a periapsis about the
//! Moon, the rows `|rho| - (R_moon + h_p)` and `(rho . w) / |w|` (both km: the second is the
//! position along the velocity, zero at a periapsis, ~1 km per second of timing there and at
//! most the distance far from it; the radial speed times 1e5 s, tried first, weighed a second
//! of timing as ~130 km and a start 0.7 km/s off its periapsis as 70,000 km, and the solve
//! wandered) with `rho`, `w` the position and velocity relative to DE421's Moon at `t_N`, and the
//! inequalities `e <= e_max` (osculating eccentricity with DE421's Moon GM) and, where asked,
//! `i_min <= i <= i_max` (the angle of `rho x w` to the IAU lunar pole,
//! [`crate::orientation::moon_pole`]). Their partials are central differences of these closed
//! forms in `(r, v)` and in the end epoch (the Moon moving).
//!
//! **Objective** ([`Objective`]): the propellant's convex surrogate `P = (F/c) sum sigma_k T_k`
//! (kg, over the arcs), which is `m0 - m_N` where `sigma_k = |u_k|` and no arc passes a shadow
//! (there it counts the engine as running: an upper bound); or the time of flight `sum T_k`
//! (days).
//!
//! **Sequential convex programming.** Each iteration linearises the rows at the current point
//! and solves, with Clarabel,
//!
//! ```text
//! min  J(z) + dJ dz + dw' B dw / 2 + mu (sum_r t_r + sum_i s_i)
//!      t_r >= |c_r + G_r dz|,  s_i >= max(0, g_i + H_i dz),  the constraints above,
//!      |dw_j| <= Delta,  dw = dz / scale
//! ```
//!
//! an exact l1 penalty (weight [`Settings::penalty_per_km`]) on the defects `c` and on the
//! violated inequalities `g`, so that a start that misses its target by thousands of km still
//! gets a step, and `B` a Powell-damped BFGS estimate of the Lagrangian's curvature (from the
//! steps taken and the convex steps' multipliers; zero before the first pair). From a point
//! whose rows are all within [`RESTORE_FROM_KM`] the step is first restored to feasibility by
//! the shooting core's Levenberg-Marquardt restoration (the nodes, the durations and the
//! controls of the arcs below full throttle move; bounds held), then measured: a step is
//! accepted when the true merit `J + mu (|c|_1 + |g+|_1)`, every segment flown again, falls by
//! at least a tenth of the model's predicted decrease; the radius is then doubled above three
//! quarters of it and halved below a quarter, and quartered after a rejection (the core's
//! trust-region loop, shared with the impulsive chains). The solve ends when the predicted
//! decrease falls below [`Settings::opt_tol`] or the radius below [`MIN_TRUST`]: converged
//! when every row is within [`Settings::feas_tol_km`], else infeasible (or out of
//! propellant, [`Status::PropellantExceeded`]).
//!
//! NOTE: on the small problem of the tests (three segments over 4 d) the solve takes ~350
//! iterations: most steps near the optimum are cut by the trust radius, and some trials fail
//! their restoration at the rows' noise floor ([`RESTORE_TOL_KM`]).

use super::core::{self, Active, Cone, ConicProgram, Defects, Lin, LoopEnd, Row, Trial, TrustRadius, VEL_ROW_S};
use crate::bodies::{Bodies, Gm};
use crate::sun_moved::SunMoved;
use crate::ephemeris::{Ephemeris, Vec3, cross, dot, norm, sub};
use crate::error::{EphemError, Result};
use crate::orientation::{angle_deg, moon_pole};
use crate::propagate::Force;
use crate::release::{Release, invalid};
use crate::thrust::{self, Flight, STATE_LEN, Segment, Spacecraft, ThrustFrame, fly_segment};
use crate::thrust_stm::fly_segment_sensitivities;
use crate::time::TdbSeconds;
use moonhop_core::constants::{R_MOON, SECONDS_PER_DAY, moon_soi_km};
use rayon::prelude::*;

/// Mass rows are multiplied by this (km per kg), so that they read in km like the others: a
/// gram of mass defect weighs as 10 km. Lighter (100 km/kg was tried), the penalty let an
/// infeasible solve keep its nodes' masses above what the flights leave (a tank too small
/// for the target then stalled mid-tank instead of ending at the dry mass).
pub const MASS_ROW_KM_PER_KG: f64 = 1e4;
/// The eccentricity row of a capture, km per unit of eccentricity (about a velocity row's
/// weight at a periapsis 200 km up: `de = 2 rp v dv / mu`).
const ECC_ROW_KM: f64 = 1e4;
/// An inclination row, km per degree.
const INCL_ROW_KM_PER_DEG: f64 = 1e2;
/// Scales of the unknowns (the trust region's box, in which a radius of 1 is one scale).
const POS_SCALE_KM: f64 = 1e3;
const VEL_SCALE_KMS: f64 = 1e-2;
const MASS_SCALE_KG: f64 = 1e-1;
const CONTROL_SCALE: f64 = 1.0;
const DURATION_SCALE_S: f64 = 0.25 * SECONDS_PER_DAY;
/// First trust radius, scaled units.
const FIRST_TRUST: f64 = 0.5;
/// The solve ends below this trust radius.
pub const MIN_TRUST: f64 = 1e-9;
/// A step is accepted when the merit falls by this fraction of the predicted decrease.
const ACCEPT_RATIO: f64 = 0.1;
/// A step is restored to feasibility when the point it starts from has no row above this, km.
pub const RESTORE_FROM_KM: f64 = 1.0;
/// A restored step meets every row to this, km (at most the feasibility tolerance). Not less:
/// the rows' noise is ~1e-6 km-equivalent (mass rows: the integrator's ~1e-10 kg times
/// [`MASS_ROW_KM_PER_KG`]; velocity rows ~1e-11 km/s times 1e5 s), and a tolerance of 1e-8
/// failed about a third of the restorations near the optimum, their dampings all refused
/// (629 iterations for the small problem of the tests, 349 with 1e-6, the same optimum).
pub const RESTORE_TOL_KM: f64 = 1e-6;
/// An arc whose throttle is within this of 1 keeps its control in a restoration.
const SATURATED: f64 = 1e-6;
/// Iterations of the restoration of a step from a nearly feasible point.
const RESTORE_ITERATIONS: usize = 20;
/// Above this many free unknowns the curvature enters the convex step only once the rows are
/// within [`RESTORE_FROM_KM`]; far from feasibility the step is then linear. Measured: over
/// Horyu-VI's 528 unknowns (44 segments) the dense curvature made each convex program ~7x
/// slower and its steps shorter (from one point, rows from 4,880 km to 2,150 km in 400
/// iterations with it, to 114 km in 2,500 iterations and 285 s without); over the 36 of the
/// tests' small capture it is what makes the solve converge (343 iterations; without it the
/// rows were still at 1,400 km after 600).
const CURVATURE_FAR_MAX: usize = 200;
/// Proximal weight on the scaled step (a unique step where the model is flat).
const PROXIMAL: f64 = 1e-9;
/// Central-difference steps of the end conditions: position (km), velocity (km/s), epoch (s).
const END_STEP_KM: f64 = 1e-3;
const END_STEP_KMS: f64 = 1e-8;
const END_STEP_S: f64 = 1.0;
/// Unknowns per node (r, v, m) and per segment (u, sigma, T).
const NODE: usize = STATE_LEN;
const CONTROL: usize = 5;

/// Whether a segment thrusts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// A thrust arc: its control is an unknown.
    Arc,
    /// A coast: the engine off, `u = 0` fixed.
    Coast,
}

/// One segment of the transcription: its kind, the frame of its control, the first guess of
/// the control and of the duration, and the duration's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPlan {
    pub kind: SegmentKind,
    pub frame: ThrustFrame,
    /// First guess of `u` (in `frame`, `|u| <= 1`); ignored for a coast.
    pub u: Vec3,
    /// First guess of the duration, s (moved into the bounds).
    pub duration_s: f64,
    /// Shortest and longest duration, s.
    pub min_duration_s: f64,
    pub max_duration_s: f64,
}

impl SegmentPlan {
    /// A thrust arc in `frame` from the guess `u`, `duration_s`, within `[min_s, max_s]`.
    pub fn arc(frame: ThrustFrame, u: Vec3, duration_s: f64, min_s: f64, max_s: f64) -> Self {
        Self { kind: SegmentKind::Arc, frame, u, duration_s, min_duration_s: min_s, max_duration_s: max_s }
    }

    /// A coast of `duration_s` within `[min_s, max_s]`.
    pub fn coast(duration_s: f64, min_s: f64, max_s: f64) -> Self {
        Self { kind: SegmentKind::Coast, frame: ThrustFrame::Icrf, u: [0.0; 3], duration_s, min_duration_s: min_s, max_duration_s: max_s }
    }
}

/// The plans of a guess (an arc table's segments, an earlier design) cut into pieces of at
/// most `max_piece_s` each (equal pieces per segment), each piece's duration free within
/// `[lo, hi]` times its guess: multiple shooting's nodes every `max_piece_s` at most, so that
/// no segment's flight is too nonlinear for its linearisation (a flyby, an 80-day arc). A
/// segment at throttle 0 gives coasts (the engine stays off there), any other thrust arcs.
pub fn plans_of(segments: &[Segment], max_piece_s: f64, (lo, hi): (f64, f64)) -> Result<Vec<SegmentPlan>> {
    if !(max_piece_s.is_finite() && max_piece_s > 0.0) {
        return Err(invalid("max_piece_s", max_piece_s, "must be finite and > 0"));
    }
    if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= 1.0 && hi >= 1.0) {
        return Err(invalid("duration bounds", format!("({lo}, {hi})"), "must be finite with 0 <= lo <= 1 <= hi"));
    }
    let mut plans = Vec::new();
    for s in segments {
        s.validate()?;
        let pieces = (s.duration_s / max_piece_s).ceil().max(1.0);
        let d = s.duration_s / pieces;
        for _ in 0..pieces as usize {
            plans.push(if s.throttle() > 0.0 { SegmentPlan::arc(s.frame, s.u, d, lo * d, hi * d) } else { SegmentPlan::coast(d, lo * d, hi * d) });
        }
    }
    Ok(plans)
}

/// A loose lunar capture at the end (see the module's notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capture {
    /// Periapsis altitude above the Moon's mean radius, km.
    pub periapsis_alt_km: f64,
    /// Largest osculating eccentricity (below 1: a loose capture).
    pub max_eccentricity: f64,
    /// Inclination band to the lunar equator, deg (`(lo, hi)`), where asked.
    pub incl_band_deg: Option<(f64, f64)>,
}

/// The end condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A geocentric ICRF state (r km, v km/s) at the end, whatever its epoch; the mass free.
    State([f64; 6]),
    /// A periapsis about the Moon (see [`Capture`]).
    Capture(Capture),
}

/// What the solve minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// The propellant (its convex surrogate, see the module's notes).
    Propellant,
    /// The time of flight.
    TimeOfFlight,
}

/// A low-thrust problem: the spacecraft (starting at its wet mass), the release, the segments
/// and the end condition.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub spacecraft: Spacecraft,
    pub release: Release,
    pub segments: Vec<SegmentPlan>,
    pub target: Target,
    pub objective: Objective,
    /// The Sun moved along its apparent orbit by this much true anomaly, deg
    /// ([`crate::sun_moved`]: Horyu-VI's Sun-Earth-Moon configurations); 0 flies DE421 as it is.
    pub sun_shift_deg: f64,
    /// The nodes' first guess `x_1 .. x_N` (r km, v km/s, m kg; a warm start from an earlier
    /// solve's [`Solution::nodes`] less the release); `None` flies the segments' guesses from
    /// the release.
    pub nodes: Option<Vec<[f64; STATE_LEN]>>,
}

/// Options of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// How each segment is flown (tolerances, events).
    pub flight: thrust::Settings,
    /// Longest thrust arc, s (tightens every arc's upper bound).
    pub max_arc_s: Option<f64>,
    /// Shortest coast, s (tightens every coast's lower bound).
    pub min_coast_s: Option<f64>,
    /// Converged when every row is within this, km (velocity rows: km/s times 1e5 s; mass
    /// rows: kg times [`MASS_ROW_KM_PER_KG`]).
    pub feas_tol_km: f64,
    /// Converged when a convex step predicts a smaller decrease of the merit (kg, or days for
    /// the time of flight).
    pub opt_tol: f64,
    /// Weight of the l1 penalty on the defects, objective units per km.
    pub penalty_per_km: f64,
    /// Iterations (convex steps) at most.
    pub max_iterations: usize,
    /// Largest trust radius, in scales of the unknowns (1,000 km, 10 m/s, 0.1 kg, 6 h, the
    /// controls): a start far from its target (a capture re-targeted by 10^5 km) needs larger
    /// steps than the default's.
    pub max_trust: f64,
}

impl Default for Settings {
    /// The flight's default tolerances, no operational limits, rows within 1e-6 km, steps
    /// predicting below 1e-10, a penalty of 1e-3 per km (a kilometre of miss costs ~1e-5 kg
    /// of propellant to remove on these spacecraft: the penalty is exact with a margin of 100),
    /// 1,000 iterations, a trust radius of at most 4.
    fn default() -> Self {
        Self { flight: thrust::Settings::default(), max_arc_s: None, min_coast_s: None, feas_tol_km: 1e-6, opt_tol: 1e-10, penalty_per_km: 1e-3, max_iterations: 1000, max_trust: 4.0 }
    }
}

/// Each segment's duration bounds in a design cut from an arc table by [`plans_of`], times
/// its guess.
pub const DESIGN_DURATION_BOUNDS: (f64, f64) = (0.05, 2.0);

impl Settings {
    /// A design from a guess far from its target (an arc table re-targeted to a capture by
    /// 10^5 km): trust radii up to 16, rows within 1e-3 km, done when a step predicts less
    /// than 1e-7 of the objective.
    pub fn design() -> Self {
        Self { max_trust: 16.0, feas_tol_km: 1e-3, opt_tol: 1e-7, ..Self::default() }
    }

    /// LunaH-Map's operations: arcs of at most 5 d, coasts of at least 0.5 d.
    pub fn lunah_map() -> Self {
        Self { max_arc_s: Some(5.0 * SECONDS_PER_DAY), min_coast_s: Some(0.5 * SECONDS_PER_DAY), ..Self::default() }
    }

    /// Checks the settings: every number finite and > 0 (the shortest coast >= 0), at least
    /// one iteration.
    pub fn validate(&self) -> Result<()> {
        self.flight.validate()?;
        for (name, v) in [("feas_tol_km", self.feas_tol_km), ("opt_tol", self.opt_tol), ("penalty_per_km", self.penalty_per_km), ("max_trust", self.max_trust), ("max_arc_s", self.max_arc_s.unwrap_or(1.0))] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "must be finite and > 0"));
            }
        }
        if let Some(v) = self.min_coast_s
            && !(v.is_finite() && v >= 0.0)
        {
            return Err(invalid("min_coast_s", v, "must be finite and >= 0"));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", 0, "must be >= 1"));
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Every row within the tolerance, and no convex step lowers the merit any more.
    Converged,
    /// The iteration budget ran out (the point may or may not be feasible: `max_defect_km`).
    MaxIterations,
    /// No step lowers the merit and the rows are not met: no trajectory near this one.
    Infeasible,
    /// As [`Status::Infeasible`], with the end at the dry mass or controls that would burn more
    /// than the tank holds: the propellant does not suffice.
    PropellantExceeded,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::Infeasible => "infeasible",
            Status::PropellantExceeded => "propellant_exceeded",
        }
    }
}

/// One iteration of the solve, at its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iteration {
    /// The merit: objective plus the penalty on the rows.
    pub merit: f64,
    /// Largest row, km.
    pub max_defect_km: f64,
    /// Wet mass less the last node's, kg.
    pub propellant_kg: f64,
    /// Trust radius of this iteration's step, scaled units.
    pub trust_radius: f64,
    /// Whether the step was taken.
    pub accepted: bool,
    /// Where the largest row is: `7 k + i` for component `i` (r, v, m) of segment `k`'s
    /// defect, then the end condition's equalities and inequalities in [`Target`]'s order.
    pub worst_row: usize,
}

/// The selenocentric osculating elements at the end (DE421's Moon and its GM).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndElements {
    /// Distance from the Moon's centre less its mean radius, km.
    pub alt_km: f64,
    /// Radial velocity relative to the Moon, km/s (0 at a periapsis).
    pub radial_speed_kms: f64,
    /// The position along the velocity relative to the Moon, `(rho . w) / |w|`, km (0 at a
    /// periapsis).
    pub along_km: f64,
    pub eccentricity: f64,
    /// Inclination of the orbit to the lunar equator (IAU pole), deg.
    pub incl_lunar_equator_deg: f64,
}

/// A solved (or last) low-thrust trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub status: Status,
    /// Convex steps tried.
    pub iterations: usize,
    /// The segments: each control in its frame and duration.
    pub segments: Vec<Segment>,
    /// Each segment's throttle bound `sigma` (0 for a coast).
    pub sigma: Vec<f64>,
    /// The nodes: the release and the end of each segment (TDB s, r km, v km/s, m kg).
    pub nodes: Vec<(TdbSeconds, [f64; STATE_LEN])>,
    /// The mass at the end of the last segment flown from its node, kg.
    pub final_mass_kg: f64,
    /// The wet mass less `final_mass_kg`, kg.
    pub propellant_kg: f64,
    /// Time of flight, s.
    pub tof_s: f64,
    /// Largest row left, km (see [`Settings::feas_tol_km`]).
    pub max_defect_km: f64,
    /// The end's elements about the Moon.
    pub end: EndElements,
    /// Merit, largest row, propellant and trust radius of every iteration.
    pub history: Vec<Iteration>,
}

/// The transcription: where each unknown sits and how the rows are evaluated.
struct Transcription<'a> {
    bodies: SunMoved<'a>,
    sc: Spacecraft,
    y0: [f64; STATE_LEN],
    t0_tdb_s: TdbSeconds,
    /// The segments, their bounds tightened by the operations.
    plans: Vec<SegmentPlan>,
    target: Target,
    objective: Objective,
    flight: thrust::Settings,
    mu_moon: f64,
    nodes: Option<Vec<[f64; STATE_LEN]>>,
}

/// A point of the solve: the unknowns, their rows (with gradients), the inequalities' rows
/// (`c <= 0` wanted) and the merit.
#[derive(Clone)]
struct Point {
    z: Vec<f64>,
    lin: Lin,
    ineq: Vec<Row>,
    merit: f64,
}

/// A convex step: the change of the unknowns, the model's merit there, and the multipliers of
/// the rows (the equalities', then the inequalities').
struct Step {
    dz: Vec<f64>,
    model: f64,
    lambda: Vec<f64>,
}

/// The gradient of the Lagrangian `J + lambda . rows` at `p` in the scaled active unknowns.
fn lagrangian_gradient(tr: &Transcription, p: &Point, lambda: &[f64], active: &Active, scales: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; active.len()];
    let mut add = |i: usize, v: f64| {
        if active.col[i] != usize::MAX {
            g[active.col[i]] += v * scales[i];
        }
    };
    for (i, v) in tr.objective(&p.z).1 {
        add(i, v);
    }
    for (row, l) in p.lin.eq.iter().chain(&p.ineq).zip(lambda) {
        for &(i, v) in &row.g {
            add(i, l * v);
        }
    }
    g
}

/// Powell's damped BFGS update of `b` from the step `s` and the gradient change `y`; the
/// first pair sets `b` to `(y.y / s.y) I` first. A pair with `s.y <= 0` is skipped while `b`
/// is zero.
fn bfgs_update(b: &mut [Vec<f64>], s: &[f64], y: &[f64]) {
    let n = s.len();
    let sy: f64 = s.iter().zip(y).map(|(a, c)| a * c).sum();
    let zero = b.iter().all(|r| r.iter().all(|&v| v == 0.0));
    if zero {
        if sy <= 0.0 {
            return;
        }
        let g = y.iter().map(|v| v * v).sum::<f64>() / sy;
        for (i, r) in b.iter_mut().enumerate() {
            r[i] = g;
        }
    }
    let bs: Vec<f64> = (0..n).map(|i| (0..n).map(|j| b[i][j] * s[j]).sum()).collect();
    let sbs: f64 = s.iter().zip(&bs).map(|(a, c)| a * c).sum();
    if sbs <= 0.0 {
        return;
    }
    let theta = if sy >= 0.2 * sbs { 1.0 } else { 0.8 * sbs / (sbs - sy) };
    let r: Vec<f64> = (0..n).map(|i| theta * y[i] + (1.0 - theta) * bs[i]).collect();
    let sr: f64 = s.iter().zip(&r).map(|(a, c)| a * c).sum();
    for i in 0..n {
        for j in 0..n {
            b[i][j] += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
        }
    }
}

impl Transcription<'_> {
    fn n(&self) -> usize {
        self.plans.len()
    }
    /// Offset of node `k` (1..=N) in the unknowns.
    fn node(&self, k: usize) -> usize {
        NODE * (k - 1)
    }
    /// Offset of segment `k`'s control `(u, sigma, T)`.
    fn ctrl(&self, k: usize) -> usize {
        NODE * self.n() + CONTROL * k
    }
    fn len(&self) -> usize {
        (NODE + CONTROL) * self.n()
    }
    fn force(&self) -> Force<'_, SunMoved<'_>> {
        Force { bodies: &self.bodies, gm: Gm::DE421, moon_gravity: true }
    }
    fn state(&self, z: &[f64], k: usize) -> [f64; STATE_LEN] {
        if k == 0 {
            return self.y0;
        }
        let o = self.node(k);
        std::array::from_fn(|i| z[o + i])
    }
    fn segment(&self, z: &[f64], k: usize) -> Segment {
        let o = self.ctrl(k);
        let u = match self.plans[k].kind {
            SegmentKind::Arc => [z[o], z[o + 1], z[o + 2]],
            SegmentKind::Coast => [0.0; 3],
        };
        Segment { frame: self.plans[k].frame, u, duration_s: z[o + 4] }
    }
    /// Each segment's start on the bodies' clock (s from the release), and the end's.
    fn times(&self, z: &[f64]) -> Vec<f64> {
        let mut t = vec![0.0];
        for k in 0..self.n() {
            t.push(t[k] + z[self.ctrl(k) + 4]);
        }
        t
    }

    /// Scales of the unknowns; zero for the fixed ones (a coast's control, a duration whose
    /// bounds meet).
    fn scales(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.len()];
        for k in 1..=self.n() {
            let o = self.node(k);
            s[o..o + 3].fill(POS_SCALE_KM);
            s[o + 3..o + 6].fill(VEL_SCALE_KMS);
            s[o + 6] = MASS_SCALE_KG;
        }
        for (k, p) in self.plans.iter().enumerate() {
            let o = self.ctrl(k);
            if p.kind == SegmentKind::Arc {
                s[o..o + 4].fill(CONTROL_SCALE);
            }
            if p.max_duration_s > p.min_duration_s {
                s[o + 4] = DURATION_SCALE_S;
            }
        }
        s
    }

    /// The first guess: the plans' controls and durations, the nodes where the guess flies.
    fn first_guess(&self) -> Result<Vec<f64>> {
        let mut z = vec![0.0; self.len()];
        for (k, p) in self.plans.iter().enumerate() {
            let o = self.ctrl(k);
            if p.kind == SegmentKind::Arc {
                z[o..o + 3].copy_from_slice(&p.u);
                z[o + 3] = norm(p.u);
            }
            z[o + 4] = p.duration_s.clamp(p.min_duration_s, p.max_duration_s);
        }
        if let Some(nodes) = &self.nodes {
            for (k, x) in nodes.iter().enumerate() {
                let o = self.node(k + 1);
                z[o..o + NODE].copy_from_slice(x);
            }
            return Ok(z);
        }
        let t = self.times(&z);
        let mut y = self.y0;
        for k in 0..self.n() {
            y = fly_segment(&self.force(), &self.sc, t[k], y, &self.segment(&z, k), &self.flight)?.y;
            let o = self.node(k + 1);
            z[o..o + NODE].copy_from_slice(&y);
        }
        Ok(z)
    }

    /// `z` moved into the bounds that the flights need: `|u| = sigma <= 1`, the durations in
    /// theirs, the masses between the dry and the wet mass (a convex step meets them to
    /// Clarabel's accuracy only).
    fn project(&self, z: &mut [f64]) {
        for (k, p) in self.plans.iter().enumerate() {
            let o = self.ctrl(k);
            if p.kind == SegmentKind::Arc {
                let a = norm([z[o], z[o + 1], z[o + 2]]);
                if a > 1.0 {
                    for x in &mut z[o..o + 3] {
                        *x /= a;
                    }
                }
                // The bound tight on the throttle: the surrogate is then the propellant (a
                // restoration that moves u moves it too, both ways).
                z[o + 3] = a.min(1.0);
            }
            z[o + 4] = z[o + 4].clamp(p.min_duration_s, p.max_duration_s);
        }
        for k in 1..=self.n() {
            let o = self.node(k) + 6;
            z[o] = z[o].clamp(self.sc.dry_mass_kg(), self.sc.wet_mass_kg);
        }
    }

    /// The segments flown from their nodes (the same flights as the rows').
    fn flights(&self, z: &[f64]) -> Result<Vec<Flight>> {
        let t = self.times(z);
        (0..self.n()).into_par_iter().map(|k| fly_segment(&self.force(), &self.sc, t[k], self.state(z, k), &self.segment(z, k), &self.flight)).collect()
    }

    /// The end's position and velocity relative to the Moon at `t_s` (the bodies' clock).
    fn relative(&self, y: &[f64], t_s: f64) -> (Vec3, Vec3) {
        let m = self.bodies.geometry(t_s).moon;
        (sub([y[0], y[1], y[2]], m.r_km), sub([y[3], y[4], y[5]], m.v_kms))
    }

    /// The elements at the end state `y` at `t_s`.
    fn elements(&self, y: &[f64], t_s: f64) -> EndElements {
        let (rho, w) = self.relative(y, t_s);
        let r = norm(rho);
        let mu = self.mu_moon;
        let e = sub(cross(w, cross(rho, w)), [mu * rho[0] / r, mu * rho[1] / r, mu * rho[2] / r]);
        EndElements {
            alt_km: r - R_MOON,
            radial_speed_kms: dot(rho, w) / r,
            along_km: dot(rho, w) / norm(w),
            eccentricity: norm(e) / mu,
            incl_lunar_equator_deg: angle_deg(cross(rho, w), moon_pole(self.t0_tdb_s + t_s)),
        }
    }

    /// The end condition's equalities and inequalities (`<= 0` wanted) at the end state `y`
    /// at `t_s`, scaled to km.
    fn end_values(&self, y: &[f64], t_s: f64) -> (Vec<f64>, Vec<f64>) {
        match self.target {
            Target::State(s) => ((0..6).map(|i| if i < 3 { y[i] - s[i] } else { VEL_ROW_S * (y[i] - s[i]) }).collect(), Vec::new()),
            Target::Capture(c) => {
                let el = self.elements(y, t_s);
                let eq = vec![el.alt_km - c.periapsis_alt_km, el.along_km];
                let mut ineq = vec![ECC_ROW_KM * (el.eccentricity - c.max_eccentricity)];
                if let Some((lo, hi)) = c.incl_band_deg {
                    ineq.push(INCL_ROW_KM_PER_DEG * (lo - el.incl_lunar_equator_deg));
                    ineq.push(INCL_ROW_KM_PER_DEG * (el.incl_lunar_equator_deg - hi));
                }
                (eq, ineq)
            }
        }
    }

    /// The end condition's rows with their gradients: central differences of
    /// [`Self::end_values`] in the end state's `(r, v)` and in the end epoch (every duration).
    fn end_rows(&self, z: &[f64], t_end: f64, grads: bool) -> (Vec<Row>, Vec<Row>) {
        let y = self.state(z, self.n());
        let (eq, ineq) = self.end_values(&y, t_end);
        let mut rows: Vec<Row> = eq.iter().chain(&ineq).map(|&c| Row { c, g: Vec::new() }).collect();
        if grads {
            let o = self.node(self.n());
            let mut diff = |col: Vec<usize>, f: &dyn Fn(f64) -> (Vec<f64>, Vec<f64>), h: f64| {
                let ((ep, ip), (em, im)) = (f(h), f(-h));
                let d: Vec<f64> = ep.iter().chain(&ip).zip(em.iter().chain(&im)).map(|(a, b)| (a - b) / (2.0 * h)).collect();
                for (row, dv) in rows.iter_mut().zip(d) {
                    row.g.extend(col.iter().map(|&c| (c, dv)));
                }
            };
            for i in 0..6 {
                let h = if i < 3 { END_STEP_KM } else { END_STEP_KMS };
                let shifted = |e: f64| {
                    let mut yy = y;
                    yy[i] += e;
                    self.end_values(&yy, t_end)
                };
                diff(vec![o + i], &shifted, h);
            }
            // The end epoch moves with every duration.
            let durations: Vec<usize> = (0..self.n()).map(|k| self.ctrl(k) + 4).collect();
            diff(durations, &|e: f64| self.end_values(&y, t_end + e), END_STEP_S);
        }
        let ineq_rows = rows.split_off(eq.len());
        (rows, ineq_rows)
    }

    /// The objective at `z` and its gradient (unknown, value).
    fn objective(&self, z: &[f64]) -> (f64, Vec<(usize, f64)>) {
        let mut j = 0.0;
        let mut g = Vec::new();
        let flow = self.sc.mass_flow_kg_s();
        for (k, p) in self.plans.iter().enumerate() {
            let o = self.ctrl(k);
            match self.objective {
                Objective::Propellant if p.kind == SegmentKind::Arc => {
                    j += flow * z[o + 3] * z[o + 4];
                    g.push((o + 3, flow * z[o + 4]));
                    g.push((o + 4, flow * z[o + 3]));
                }
                Objective::Propellant => {}
                Objective::TimeOfFlight => {
                    j += z[o + 4] / SECONDS_PER_DAY;
                    g.push((o + 4, 1.0 / SECONDS_PER_DAY));
                }
            }
        }
        (j, g)
    }

    /// The merit: the objective plus the l1 penalty on the rows and the violated inequalities.
    fn merit(&self, z: &[f64], lin: &Lin, ineq: &[Row], mu: f64) -> f64 {
        self.objective(z).0 + mu * (lin.l1() + ineq.iter().map(|r| r.c.max(0.0)).sum::<f64>())
    }

    /// Every row at `z`: the equalities (defects and the end's) and the inequalities.
    fn rows(&self, z: &[f64], grads: bool) -> Result<(Lin, Vec<Row>)> {
        let t = self.times(z);
        let n = self.n();
        let force = self.force();
        // Each segment flown on its own (one task per segment, collected in order).
        let flown: Vec<Result<(Flight, Option<crate::thrust_stm::SegmentSensitivities>)>> = (0..n)
            .into_par_iter()
            .map(|k| {
                let (y, seg) = (self.state(z, k), self.segment(z, k));
                if grads {
                    let s = fly_segment_sensitivities(&force, &self.sc, t[k], y, &seg, &self.flight)?;
                    Ok((s.flight.clone(), Some(s)))
                } else {
                    Ok((fly_segment(&force, &self.sc, t[k], y, &seg, &self.flight)?, None))
                }
            })
            .collect();
        let weight = |i: usize| match i {
            0..3 => 1.0,
            3..6 => VEL_ROW_S,
            _ => MASS_ROW_KM_PER_KG,
        };
        let mut eq = Vec::with_capacity(NODE * n + 6);
        let (mut max_pos, mut max_vel) = (0.0f64, 0.0f64);
        for (k, f) in flown.into_iter().enumerate() {
            let (flight, sens) = f?;
            let next = self.state(z, k + 1);
            for i in 0..NODE {
                let d = flight.y[i] - next[i];
                match i {
                    0..3 => max_pos = max_pos.max(d.abs()),
                    3..6 => max_vel = max_vel.max(d.abs()),
                    _ => {}
                }
                let w = weight(i);
                let mut g = Vec::new();
                if let Some(s) = &sens {
                    if k > 0 {
                        let o = self.node(k);
                        g.extend((0..NODE).map(|q| (o + q, w * s.stm[i][q])));
                    }
                    let o = self.ctrl(k);
                    if self.plans[k].kind == SegmentKind::Arc {
                        g.extend((0..3).map(|q| (o + q, w * s.du[i][q])));
                    }
                    g.push((o + 4, w * s.d_duration[i]));
                    g.extend((0..k).map(|j| (self.ctrl(j) + 4, w * s.d_start[i])));
                    g.push((self.node(k + 1) + i, -w));
                }
                eq.push(Row { c: w * d, g });
            }
        }
        let (end_eq, ineq) = self.end_rows(z, t[n], grads);
        eq.extend(end_eq);
        Ok((Lin { eq, max_pos, max_vel }, ineq))
    }

    fn point(&self, z: Vec<f64>, mu: f64) -> Result<Point> {
        let (lin, ineq) = self.rows(&z, true)?;
        let merit = self.merit(&z, &lin, &ineq, mu);
        Ok(Point { z, lin, ineq, merit })
    }

    /// The convex step at `p` within the radius `trust`, with the curvature `hess` (in the
    /// scaled step of the active unknowns), or `None` where Clarabel does not solve it.
    fn subproblem(&self, p: &Point, scales: &[f64], trust: f64, mu: f64, hess: &[Vec<f64>]) -> Option<Step> {
        let active = Active::from_scales(scales);
        let col = &active.col;
        let na = active.len();
        let (ne, ni) = (p.lin.eq.len(), p.ineq.len());
        // Unknowns: the scaled step w (na), the defects' bounds t (ne), the inequalities' s (ni).
        let nx = na + ne + ni;
        let z = &p.z;
        let scaled = |g: &[(usize, f64)], sign: f64| -> Vec<(usize, f64)> { g.iter().filter(|&&(i, _)| col[i] != usize::MAX).map(|&(i, v)| (col[i], sign * v * scales[i])).collect() };
        let mut prog = ConicProgram::default();
        // t_r >= +-(c_r + G_r w): b - A x = -c_r - G_r w + t_r >= 0 and c_r + G_r w + t_r >= 0.
        for (r, row) in p.lin.eq.iter().enumerate() {
            let mut a = scaled(&row.g, 1.0);
            a.push((na + r, -1.0));
            prog.row(a, -row.c);
            let mut a = scaled(&row.g, -1.0);
            a.push((na + r, -1.0));
            prog.row(a, row.c);
        }
        // s_i >= g_i + H_i w, s_i >= 0.
        for (i, row) in p.ineq.iter().enumerate() {
            let mut a = scaled(&row.g, 1.0);
            a.push((na + ne + i, -1.0));
            prog.row(a, -row.c);
            prog.row([(na + ne + i, -1.0)], 0.0);
        }
        // The trust box.
        for k in 0..na {
            prog.row([(k, 1.0)], trust);
            prog.row([(k, -1.0)], trust);
        }
        // sigma <= 1, the durations' bounds.
        for (k, pl) in self.plans.iter().enumerate() {
            let o = self.ctrl(k);
            if col[o + 3] != usize::MAX {
                prog.row([(col[o + 3], scales[o + 3])], 1.0 - z[o + 3]);
            }
            if col[o + 4] != usize::MAX {
                prog.row([(col[o + 4], scales[o + 4])], pl.max_duration_s - z[o + 4]);
                prog.row([(col[o + 4], -scales[o + 4])], z[o + 4] - pl.min_duration_s);
            }
        }
        // The masses between the dry and the wet mass.
        for k in 1..=self.n() {
            let o = self.node(k) + 6;
            prog.row([(col[o], -scales[o])], z[o] - self.sc.dry_mass_kg());
            prog.row([(col[o], scales[o])], self.sc.wet_mass_kg - z[o]);
        }
        prog.close(Cone::Nonnegative);
        // |u + s w_u| <= sigma + s w_sigma.
        for k in 0..self.n() {
            let o = self.ctrl(k);
            if col[o + 3] == usize::MAX {
                continue;
            }
            prog.row([(col[o + 3], -scales[o + 3])], z[o + 3]);
            for q in 0..3 {
                prog.row([(col[o + q], -scales[o + q])], z[o + q]);
            }
            prog.close(Cone::SecondOrder);
        }
        let (j0, dj) = self.objective(z);
        let mut q = vec![0.0; nx];
        for (i, v) in dj {
            if col[i] != usize::MAX {
                q[col[i]] += v * scales[i];
            }
        }
        q[na..].fill(mu);
        // The quasi-Newton curvature of the Lagrangian (upper triangle) and a proximal term.
        let mut p_upper: Vec<(usize, usize, f64)> = (0..na).map(|k| (k, k, PROXIMAL)).collect();
        for i in 0..na {
            for j in i..na {
                if hess[i][j] != 0.0 {
                    p_upper.push((i, j, hess[i][j]));
                }
            }
        }
        let (x, duals) = prog.solve(nx, &p_upper, &q)?;
        let w = &x[..na];
        let quad: f64 = 0.5 * (0..na).map(|i| w[i] * ((0..na).map(|j| hess[i][j] * w[j]).sum::<f64>() + PROXIMAL * w[i])).sum::<f64>();
        let model = j0 + q.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + quad;
        // The multipliers of the linearised rows: each defect's two rows (+ and -), then each
        // inequality's first row.
        let lambda: Vec<f64> = (0..ne).map(|r| duals[2 * r] - duals[2 * r + 1]).chain((0..ni).map(|i| duals[2 * ne + 2 * i])).collect();
        let mut dz = vec![0.0; z.len()];
        for (k, &i) in active.idx.iter().enumerate() {
            dz[i] = x[k] * scales[i];
        }
        Some(Step { dz, model, lambda })
    }

    fn describe(&self, status: Status, iterations: usize, p: &Point, history: Vec<Iteration>) -> Result<Solution> {
        let z = &p.z;
        let t = self.times(z);
        let flights = self.flights(z)?;
        let last = flights.last().expect("a segment").y;
        let nodes = (0..=self.n()).map(|k| (self.t0_tdb_s + t[k], self.state(z, k))).collect();
        let sigma = (0..self.n()).map(|k| if self.plans[k].kind == SegmentKind::Arc { z[self.ctrl(k) + 3] } else { 0.0 }).collect();
        Ok(Solution {
            status,
            iterations,
            segments: (0..self.n()).map(|k| self.segment(z, k)).collect(),
            sigma,
            nodes,
            final_mass_kg: last[6],
            propellant_kg: self.sc.wet_mass_kg - last[6],
            tof_s: t[self.n()],
            max_defect_km: p.lin.max_abs().max(p.ineq.iter().map(|r| r.c).fold(0.0, f64::max)),
            end: self.elements(&self.state(z, self.n()), t[self.n()]),
            history,
        })
    }
}

impl Defects for Transcription<'_> {
    fn linearise(&self, z: &[f64], grads: bool) -> Result<Lin> {
        Ok(self.rows(z, grads)?.0)
    }
}

/// Checks `problem` and `set` and builds the transcription (its bodies over the longest
/// durations).
fn transcription<'a>(eph: &'a Ephemeris, problem: &Problem, set: &Settings) -> Result<Transcription<'a>> {
    problem.spacecraft.validate()?;
    set.validate()?;
    if problem.segments.is_empty() {
        return Err(invalid("segments", 0, "must hold at least one segment"));
    }
    let mut plans = Vec::with_capacity(problem.segments.len());
    for p in &problem.segments {
        let (lo, hi) = (p.min_duration_s, p.max_duration_s);
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi >= lo && hi > 0.0) {
            return Err(invalid("segment duration bounds", format!("[{lo}, {hi}] s"), "must be finite, >= 0, the longest > 0 and >= the shortest"));
        }
        if !p.duration_s.is_finite() {
            return Err(invalid("duration_s", p.duration_s, "must be finite"));
        }
        if p.kind == SegmentKind::Arc {
            Segment { frame: p.frame, u: p.u, duration_s: 0.0 }.validate()?;
        }
        let mut q = *p;
        match (p.kind, set.max_arc_s, set.min_coast_s) {
            (SegmentKind::Arc, Some(m), _) => q.max_duration_s = q.max_duration_s.min(m),
            (SegmentKind::Coast, _, Some(m)) => q.min_duration_s = q.min_duration_s.max(m),
            _ => {}
        }
        if q.max_duration_s < q.min_duration_s {
            return Err(invalid("segment duration bounds", format!("[{}, {}] s", q.min_duration_s, q.max_duration_s), "leave no duration within the longest arc and the shortest coast"));
        }
        plans.push(q);
    }
    match problem.target {
        Target::State(s) => {
            if s.iter().any(|x| !x.is_finite()) {
                return Err(invalid("target state", format!("{s:?}"), "must be finite"));
            }
        }
        Target::Capture(c) => {
            let max_alt = moon_soi_km() - R_MOON;
            if !(c.periapsis_alt_km.is_finite() && (0.0..max_alt).contains(&c.periapsis_alt_km)) {
                return Err(invalid("periapsis_alt_km", c.periapsis_alt_km, "must be finite, >= 0 and below the Moon's sphere of influence (64,445 km up)"));
            }
            if !(c.max_eccentricity.is_finite() && (0.0..1.0).contains(&c.max_eccentricity)) {
                return Err(invalid("max_eccentricity", c.max_eccentricity, "must be finite, >= 0 and < 1 (a capture)"));
            }
            if let Some((lo, hi)) = c.incl_band_deg
                && !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 180.0)
            {
                return Err(invalid("incl_band_deg", format!("({lo}, {hi})"), "must be finite with 0 <= lo <= hi <= 180"));
            }
        }
    }
    let r = &problem.release;
    let y0 = [r.r_km[0], r.r_km[1], r.r_km[2], r.v_kms[0], r.v_kms[1], r.v_kms[2], problem.spacecraft.wet_mass_kg];
    if y0.iter().any(|x| !x.is_finite()) {
        return Err(invalid("release", format!("{y0:?}"), "must be finite"));
    }
    let span_days = plans.iter().map(|p| p.max_duration_s).sum::<f64>() / SECONDS_PER_DAY + 1.0;
    if let Some(nodes) = &problem.nodes {
        if nodes.len() != plans.len() {
            return Err(invalid("nodes", nodes.len(), "must hold one state per segment"));
        }
        if nodes.iter().flatten().any(|x| !x.is_finite()) {
            return Err(invalid("nodes", "a state", "must be finite"));
        }
    }
    let bodies = SunMoved::shifted(eph, r.tdb_s, span_days, problem.sun_shift_deg)?;
    let mu_moon = bodies.gm().moon;
    Ok(Transcription { bodies, sc: problem.spacecraft, y0, t0_tdb_s: r.tdb_s, plans, target: problem.target, objective: problem.objective, flight: set.flight, mu_moon, nodes: problem.nodes.clone() })
}

/// Solves `problem` by sequential convex programming from its segments' guesses (see the
/// module's notes). Bad input is an [`EphemError::InvalidInput`] naming the field; how the
/// solve ended is the solution's [`Status`].
pub fn solve(eph: &Ephemeris, problem: &Problem, set: &Settings) -> Result<Solution> {
    solve_with(eph, problem, set, |_| {})
}

/// [`solve`], calling `progress` with each iteration as it ends (a progress bar, a log).
pub fn solve_with(eph: &Ephemeris, problem: &Problem, set: &Settings, mut progress: impl FnMut(&Iteration)) -> Result<Solution> {
    let tr = transcription(eph, problem, set)?;
    let mu = set.penalty_per_km;
    let scales = tr.scales();
    let start = tr.point(tr.first_guess()?, mu)?;
    let mut history = Vec::new();
    let mut iterations = 0;
    // The restoration moves the nodes, the durations (held in their bounds) and the controls
    // of the arcs below full throttle (a step past |u| = 1 cannot be flown); the throttle
    // bounds stay. The nodes' masses are held between the dry and the wet mass.
    let restore_scales = |z: &[f64]| {
        let mut s = scales.clone();
        for k in 0..tr.n() {
            let o = tr.ctrl(k);
            s[o + 3] = 0.0;
            if norm([z[o], z[o + 1], z[o + 2]]) > 1.0 - SATURATED {
                s[o..o + 3].fill(0.0);
            }
        }
        s
    };
    let mut bounds: Vec<(usize, f64, f64)> = (1..=tr.n()).map(|k| (tr.node(k) + 6, tr.sc.dry_mass_kg(), tr.sc.wet_mass_kg)).collect();
    bounds.extend(tr.plans.iter().enumerate().map(|(k, p)| (tr.ctrl(k) + 4, p.min_duration_s, p.max_duration_s)));
    let mut restore_steps = 0;
    // A tenth of the feasibility tolerance, not below the rows' noise floor (a periapsis's
    // velocity rows are noisier than RESTORE_TOL_KM: restorations to it failed there).
    let restore_tol = (0.1 * set.feas_tol_km).max(RESTORE_TOL_KM).min(set.feas_tol_km);
    let active = Active::from_scales(&scales);
    let mut hess = vec![vec![0.0; active.len()]; active.len()];
    let flat = hess.clone();
    let radius = TrustRadius { start: FIRST_TRUST, min: MIN_TRUST, max: set.max_trust.max(FIRST_TRUST), shrink: 0.25 };
    let (end, p, _) = core::trust_region(
        start,
        radius,
        set.max_iterations,
        |_| false,
        |p: &Point, trust| {
            let feasible = p.lin.max_abs() <= set.feas_tol_km && p.ineq.iter().all(|r| r.c <= set.feas_tol_km);
            let worst_row = p.lin.eq.iter().map(|r| r.c.abs()).chain(p.ineq.iter().map(|r| r.c.max(0.0))).enumerate().fold((0, 0.0), |m, (i, c)| if c > m.1 { (i, c) } else { m }).0;
            let mut entry = Iteration { merit: p.merit, max_defect_km: p.lin.max_abs(), propellant_kg: tr.sc.wet_mass_kg - p.z[tr.node(tr.n()) + 6], trust_radius: trust, accepted: false, worst_row };
            // Over more than CURVATURE_FAR_MAX unknowns the curvature enters the convex step
            // only near feasibility (see the constant).
            let curvature = if active.len() <= CURVATURE_FAR_MAX || p.lin.max_abs() <= RESTORE_FROM_KM { &hess } else { &flat };
            let Some(Step { dz, model, lambda }) = tr.subproblem(p, &scales, trust, mu, curvature) else {
                progress(&entry);
                history.push(entry);
                return Ok(Trial::Reject);
            };
            let predicted = p.merit - model;
            if predicted <= set.opt_tol && feasible {
                progress(&entry);
                history.push(entry);
                return Ok(Trial::Converged);
            }
            let mut zt: Vec<f64> = p.z.iter().zip(&dz).map(|(a, d)| a + d).collect();
            tr.project(&mut zt);
            // From a nearly feasible point the step is restored to feasibility before it is
            // measured (the linear model's second-order defects would otherwise cost more merit
            // than the step gains, the more so the closer to the optimum: steps shrink to
            // nothing, the Maratos effect of exact penalties).
            let zt = if p.lin.max_abs() <= RESTORE_FROM_KM {
                match core::restore(&tr, zt.clone(), &restore_scales(&zt), &bounds, restore_tol, RESTORE_ITERATIONS, &mut restore_steps)? {
                    Some((mut zr, _)) => {
                        tr.project(&mut zr);
                        Some(zr)
                    }
                    // Not restored: the step is measured as it is.
                    None => Some(zt),
                }
            } else {
                Some(zt)
            };
            let trial = match zt.as_ref().map(|zt| tr.rows(zt, false)) {
                Some(Ok((lin, ineq))) => Some(tr.merit(zt.as_ref().expect("a trial"), &lin, &ineq, mu)),
                // A trial whose segments cannot be flown is a rejected step.
                Some(Err(EphemError::Integration { .. })) | None => None,
                Some(Err(e)) => return Err(e),
            };
            let zt = zt.unwrap_or_default();
            let outcome = match trial {
                Some(m) if predicted > 0.0 && (p.merit - m) >= ACCEPT_RATIO * predicted => {
                    let ratio = (p.merit - m) / predicted;
                    let factor = if ratio > 0.75 { 2.0 } else if ratio < 0.25 { 0.5 } else { 1.0 };
                    entry.accepted = true;
                    let next = tr.point(zt, mu)?;
                    // The curvature from the step taken and the Lagrangian's gradients at both
                    // ends, with the step's multipliers.
                    let step: Vec<f64> = active.idx.iter().map(|&i| (next.z[i] - p.z[i]) / scales[i]).collect();
                    let (g1, g0) = (lagrangian_gradient(&tr, &next, &lambda, &active, &scales), lagrangian_gradient(&tr, p, &lambda, &active, &scales));
                    let dg: Vec<f64> = g1.iter().zip(&g0).map(|(a, b)| a - b).collect();
                    bfgs_update(&mut hess, &step, &dg);
                    Trial::Accept { point: next, radius_factor: factor, done: false }
                }
                _ => Trial::Reject,
            };
            progress(&entry);
            history.push(entry);
            Ok(outcome)
        },
        &mut iterations,
    )?;
    let feasible = p.lin.max_abs() <= set.feas_tol_km && p.ineq.iter().all(|r| r.c <= set.feas_tol_km);
    // Out of propellant: the last node at the dry mass, or controls that burn more than the
    // tank holds (an infeasible point may keep its nodes' masses above what its flights leave).
    let demand_kg: f64 = (0..tr.n()).map(|k| tr.sc.mass_flow_kg_s() * tr.segment(&p.z, k).throttle() * p.z[tr.ctrl(k) + 4]).sum();
    let at_dry = p.z[tr.node(tr.n()) + 6] <= tr.sc.dry_mass_kg() + 1e-9 || demand_kg >= tr.sc.propellant_kg;
    let status = match (end, feasible) {
        (LoopEnd::MaxIterations, _) => Status::MaxIterations,
        (LoopEnd::Converged, true) => Status::Converged,
        (LoopEnd::Converged, false) if at_dry => Status::PropellantExceeded,
        (LoopEnd::Converged, false) => Status::Infeasible,
    };
    tr.describe(status, iterations, &p, history)
}


#[cfg(test)]
mod tests {
    use super::*;
    use crate::bodies::RealBodies;
    use crate::thrust::fly_segments;
    use crate::thrust::tests::reference_cases;

    const DAY: f64 = SECONDS_PER_DAY;

    /// The small problem: LunaH-Map (not solar-electric) from the start of the reference arc
    /// `icrf_moon_distance` (`data/reference/thrust/thrust_scipy.csv`, at the Moon's distance
    /// 60 deg ahead of it), arc - coast - arc in ICRF; the target is where a known control
    /// flies (arcs of 1.5 d at throttles 0.8 and 0.7, a coast of 1 d).
    fn small() -> (Ephemeris, Problem, Vec<Segment>) {
        let eph = crate::leg::tests_kernel();
        let case = reference_cases().into_iter().find(|c| c.name == "icrf_moon_distance").unwrap();
        let sc = Spacecraft { solar_electric: false, ..case.spacecraft };
        let unit = |a: Vec3| {
            let n = norm(a);
            [a[0] / n, a[1] / n, a[2] / n]
        };
        let scale = |k: f64, a: Vec3| [k * a[0], k * a[1], k * a[2]];
        let known = vec![
            Segment { frame: ThrustFrame::Icrf, u: scale(0.8, unit([0.3, -0.5, 0.8])), duration_s: 1.5 * DAY },
            Segment::coast(1.0 * DAY),
            Segment { frame: ThrustFrame::Icrf, u: scale(0.7, unit([-0.2, 0.9, 0.1])), duration_s: 1.5 * DAY },
        ];
        let bodies = RealBodies::new(&eph, case.t0_tdb_s, 5.0).unwrap();
        let force = Force { bodies: &bodies, gm: Gm::DE421, moon_gravity: true };
        let f = fly_segments(&force, &sc, 0.0, case.y0, &known, &thrust::Settings::default()).unwrap();
        let target = Target::State(std::array::from_fn(|i| f.y[i]));
        let release = Release::from_state(case.t0_tdb_s, [case.y0[0], case.y0[1], case.y0[2]], [case.y0[3], case.y0[4], case.y0[5]]).unwrap();
        // The guess: no thrust, the durations off the known ones.
        let segments = vec![
            SegmentPlan::arc(ThrustFrame::Icrf, [0.0; 3], 1.2 * DAY, 0.5 * DAY, 2.5 * DAY),
            SegmentPlan::coast(1.4 * DAY, 0.5 * DAY, 2.0 * DAY),
            SegmentPlan::arc(ThrustFrame::Icrf, [0.0; 3], 1.4 * DAY, 0.5 * DAY, 2.5 * DAY),
        ];
        (eph, Problem { spacecraft: sc, release, segments, target, objective: Objective::Propellant, sun_shift_deg: 0.0, nodes: None }, known)
    }

    /// Tolerated end miss of the solution re-flown from the release in one flight: km, km/s
    /// (the nodes' defects, each within 1e-6 km, add up along the flight).
    const REFLOWN_KM: f64 = 1e-5;
    const REFLOWN_KMS: f64 = 1e-10;

    /// The solution's segments flown from the release in one flight: its end state.
    fn reflown(eph: &Ephemeris, problem: &Problem, s: &Solution) -> [f64; STATE_LEN] {
        let r = &problem.release;
        let bodies = RealBodies::new(eph, r.tdb_s, s.tof_s / DAY + 1.0).unwrap();
        let force = Force { bodies: &bodies, gm: Gm::DE421, moon_gravity: true };
        let y0 = [r.r_km[0], r.r_km[1], r.r_km[2], r.v_kms[0], r.v_kms[1], r.v_kms[2], problem.spacecraft.wet_mass_kg];
        fly_segments(&force, &problem.spacecraft, 0.0, y0, &s.segments, &thrust::Settings::default()).unwrap().y
    }

    /// From no thrust at all (the guess misses the target by ~1,000 km), the solve reaches the
    /// target state: every row within 1e-6 km, the segments flown again in one flight from the
    /// release end there, the bounds hold, and the propellant is below the known control's
    /// (which reaches the same state).
    #[test]
    fn val_small_problem_converges_from_no_thrust() {
        let (eph, problem, known) = small();
        let set = Settings::default();
        let s = solve(&eph, &problem, &set).unwrap();
        assert_eq!(s.status, Status::Converged, "{:?}", s.history.last());
        assert!(s.max_defect_km < set.feas_tol_km, "{}", s.max_defect_km);
        assert!(s.history[0].max_defect_km > 500.0, "the guess must miss the target");
        let Target::State(target) = problem.target else { unreachable!() };
        let y = reflown(&eph, &problem, &s);
        let dr = norm(sub([y[0], y[1], y[2]], [target[0], target[1], target[2]]));
        let dv = norm(sub([y[3], y[4], y[5]], [target[3], target[4], target[5]]));
        assert!(dr < REFLOWN_KM && dv < REFLOWN_KMS, "{dr} km, {dv} km/s");
        assert!((y[6] - s.final_mass_kg).abs() < 1e-9);
        for ((seg, plan), sigma) in s.segments.iter().zip(&problem.segments).zip(&s.sigma) {
            assert!(seg.throttle() <= sigma + 1e-12 && *sigma <= 1.0);
            assert!(seg.duration_s >= plan.min_duration_s && seg.duration_s <= plan.max_duration_s);
            if plan.kind == SegmentKind::Coast {
                assert_eq!(seg.u, [0.0; 3]);
            }
        }
        // At the solution the surrogate is the propellant (no shadow: sigma = |u|).
        let surrogate: f64 = s.segments.iter().map(|g| problem.spacecraft.mass_flow_kg_s() * g.throttle() * g.duration_s).sum();
        assert!((surrogate - s.propellant_kg).abs() < 1e-6 * s.propellant_kg, "{surrogate} vs {}", s.propellant_kg);
        let bodies = RealBodies::new(&eph, problem.release.tdb_s, 5.0).unwrap();
        let force = Force { bodies: &bodies, gm: Gm::DE421, moon_gravity: true };
        let y0 = s.nodes[0].1;
        let known_kg = problem.spacecraft.wet_mass_kg - fly_segments(&force, &problem.spacecraft, 0.0, y0, &known, &thrust::Settings::default()).unwrap().y[6];
        eprintln!("{} iterations, propellant {:.9} kg (the known control: {known_kg:.9} kg), {:.6} d", s.iterations, s.propellant_kg, s.tof_s / DAY);
        assert!(s.propellant_kg < known_kg);
        assert!(s.history.iter().any(|h| !h.accepted) && s.history.iter().filter(|h| h.accepted).count() > 3);
    }

    /// Settings whose flights are 100 times tighter than the defaults (rtol 1e-14), so that the
    /// integrator's noise over a central difference stays below ~1e-8 of the partials.
    fn tight() -> Settings {
        let tol = moonhop_core::Tolerances { rtol: 1e-14, atol_km: 1e-8, atol_kms: 1e-14, ..Default::default() };
        Settings { flight: thrust::Settings { tol, event_tol_s: 1e-9, ..thrust::Settings::default() }, ..Settings::default() }
    }

    /// Central-difference steps of the unknowns: position 1 km, velocity 1e-5 km/s, mass
    /// 3e-3 kg (as the segment partials' test), the control and its bound 1e-3, a duration 1 s.
    fn step(i: usize, tr: &Transcription) -> f64 {
        if i < NODE * tr.n() {
            [1.0, 1.0, 1.0, 1e-5, 1e-5, 1e-5, 3e-3][i % NODE]
        } else if (i - NODE * tr.n()) % CONTROL == 4 {
            1.0
        } else {
            1e-3
        }
    }
    /// Tolerated difference between the rows' gradients and central differences of the rows,
    /// relative to the column's largest entry (the end condition's partials are themselves
    /// central differences, with steps a thousand times smaller).
    const JAC_REL: f64 = 1e-6;

    /// Every column of the rows' gradients (the defects, a capture's equalities and its
    /// eccentricity and inclination rows) against central differences of the rows, at a
    /// point off the solution with thrust in the Earth-velocity frame and in ICRF.
    #[test]
    fn val_jacobian_matches_central_differences() {
        let (eph, mut problem, _) = small();
        problem.segments[0] = SegmentPlan::arc(ThrustFrame::EarthVelocity, [0.5, -0.3, 0.4], 1.3 * DAY, 0.5 * DAY, 2.5 * DAY);
        problem.segments[2].u = [-0.2, 0.6, 0.3];
        problem.target = Target::Capture(Capture { periapsis_alt_km: 200.0, max_eccentricity: 0.9, incl_band_deg: Some((10.0, 30.0)) });
        let tr = transcription(&eph, &problem, &tight()).unwrap();
        let mut z = tr.first_guess().unwrap();
        // Off the flight: every node moved.
        for k in 1..=tr.n() {
            let o = tr.node(k);
            z[o] += 30.0 * k as f64;
            z[o + 4] -= 2e-4;
            z[o + 6] -= 1e-3;
        }
        let (lin, ineq) = tr.rows(&z, true).unwrap();
        let base: Vec<&Row> = lin.eq.iter().chain(&ineq).collect();
        assert_eq!(base.len(), NODE * tr.n() + 2 + 3);
        let scales = tr.scales();
        let (mut worst, mut checked) = (0.0f64, 0);
        for i in (0..z.len()).filter(|&i| scales[i] > 0.0) {
            let h = step(i, &tr);
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += h;
            zm[i] -= h;
            let ((lp, ip), (lm, im)) = (tr.rows(&zp, false).unwrap(), tr.rows(&zm, false).unwrap());
            let fd: Vec<f64> = lp.eq.iter().chain(&ip).zip(lm.eq.iter().chain(&im)).map(|(a, b)| (a.c - b.c) / (2.0 * h)).collect();
            let an: Vec<f64> = base.iter().map(|r| r.g.iter().filter(|(k, _)| *k == i).map(|(_, v)| v).sum()).collect();
            let big = an.iter().chain(&fd).map(|x| x.abs()).fold(0.0, f64::max);
            // A throttle bound moves no row (the flights see |u|); every other unknown does.
            if (i - NODE * tr.n().min(i / NODE)) % CONTROL == 3 && i >= NODE * tr.n() {
                assert_eq!(big, 0.0, "sigma {i}");
                continue;
            }
            assert!(big > 0.0, "unknown {i} moves no row");
            for (r, (a, f)) in an.iter().zip(&fd).enumerate() {
                let rel = (a - f).abs() / big;
                worst = worst.max(rel);
                assert!(rel <= JAC_REL, "unknown {i}, row {r}: {a} vs {f}");
            }
            checked += 1;
        }
        eprintln!("{checked} columns, worst relative difference {worst:.2e}");
        assert_eq!(checked, NODE * tr.n() + 2 * 4 + 1);
    }

    /// Bad input is a one-line `InvalidInput` naming the field.
    #[test]
    fn bad_input_names_the_field() {
        let (eph, problem, _) = small();
        let capture = |c: Capture| Problem { target: Target::Capture(c), ..problem.clone() };
        let ok = Capture { periapsis_alt_km: 200.0, max_eccentricity: 0.9, incl_band_deg: None };
        let plan = |f: &dyn Fn(&mut SegmentPlan)| {
            let mut p = problem.clone();
            f(&mut p.segments[0]);
            p
        };
        let set = Settings::default();
        let cases: Vec<(Problem, Settings, &str)> = vec![
            (Problem { segments: Vec::new(), ..problem.clone() }, set, "segments"),
            (plan(&|s| s.min_duration_s = -1.0), set, "segment duration bounds"),
            (plan(&|s| s.max_duration_s = 0.1 * DAY), set, "segment duration bounds"),
            (plan(&|s| s.max_duration_s = f64::NAN), set, "segment duration bounds"),
            (plan(&|s| s.duration_s = f64::INFINITY), set, "duration_s"),
            (plan(&|s| s.u = [0.9, 0.9, 0.0]), set, "u"),
            (capture(Capture { periapsis_alt_km: -10.0, ..ok }), set, "periapsis_alt_km"),
            (capture(Capture { periapsis_alt_km: 1e6, ..ok }), set, "periapsis_alt_km"),
            (capture(Capture { max_eccentricity: 1.0, ..ok }), set, "max_eccentricity"),
            (capture(Capture { incl_band_deg: Some((40.0, 30.0)), ..ok }), set, "incl_band_deg"),
            (Problem { target: Target::State([f64::NAN; 6]), ..problem.clone() }, set, "target state"),
            (problem.clone(), Settings { max_arc_s: Some(0.2 * DAY), ..set }, "segment duration bounds"),
            (problem.clone(), Settings { min_coast_s: Some(-1.0), ..set }, "min_coast_s"),
            (problem.clone(), Settings { penalty_per_km: 0.0, ..set }, "penalty_per_km"),
            (problem.clone(), Settings { max_iterations: 0, ..set }, "max_iterations"),
            (Problem { spacecraft: Spacecraft { thrust_n: -1.0, ..problem.spacecraft }, ..problem.clone() }, set, "thrust_n"),
        ];
        for (p, s, name) in cases {
            match solve(&eph, &p, &s) {
                Err(e @ EphemError::InvalidInput { name: n, .. }) => {
                    assert_eq!(n, name, "{e}");
                    assert!(!e.to_string().contains('\n'), "{e}");
                }
                other => panic!("{name}: {other:?}"),
            }
        }
        // A shortest coast longer than a coast may last, and a release outside the kernel.
        let p = Problem { release: Release { tdb_s: 4e9, ..problem.release }, ..problem.clone() };
        assert!(matches!(solve(&eph, &p, &set), Err(EphemError::OutOfRange { .. })));
    }

    /// `plans_of` cuts each segment into equal pieces of at most the length asked, with the
    /// bounds asked, and keeps the coasts coasts.
    #[test]
    fn plans_of_cuts_the_segments() {
        let u = [0.0, 0.6, 0.0];
        let segs = [Segment { frame: ThrustFrame::Icrf, u, duration_s: 5.0 * DAY }, Segment::coast(DAY)];
        let p = plans_of(&segs, 2.0 * DAY, (0.5, 2.0)).unwrap();
        assert_eq!(p.len(), 4);
        let d = 5.0 * DAY / 3.0;
        assert!(p[..3].iter().all(|q| *q == SegmentPlan::arc(ThrustFrame::Icrf, u, d, 0.5 * d, 2.0 * d)), "{p:?}");
        assert_eq!(p[3], SegmentPlan::coast(DAY, 0.5 * DAY, 2.0 * DAY));
        assert!(plans_of(&segs, 0.0, (0.5, 2.0)).unwrap_err().to_string().contains("max_piece_s"));
        assert!(plans_of(&segs, DAY, (1.5, 2.0)).unwrap_err().to_string().contains("duration bounds"));
    }

    /// Every status is reached: the iteration budget, a tank too small for the target (the
    /// optimum needs 9.5 g), and a target no thrust reaches in the fixed time.
    #[test]
    fn statuses_are_reached() {
        let (eph, problem, _) = small();
        let s = solve(&eph, &problem, &Settings { max_iterations: 3, ..Settings::default() }).unwrap();
        assert_eq!((s.status, s.iterations, s.history.len()), (Status::MaxIterations, 3, 3));
        let small_tank = Problem { spacecraft: Spacecraft { propellant_kg: 0.005, ..problem.spacecraft }, ..problem.clone() };
        let s = solve(&eph, &small_tank, &Settings::default()).unwrap();
        assert_eq!(s.status, Status::PropellantExceeded, "{:?}", s.history.last());
        assert!(s.max_defect_km > 1.0);
        let Target::State(mut far) = problem.target else { unreachable!() };
        far[0] += 5e4;
        let mut fixed = Problem { target: Target::State(far), ..problem.clone() };
        for p in &mut fixed.segments {
            p.min_duration_s = p.duration_s;
            p.max_duration_s = p.duration_s;
        }
        let s = solve(&eph, &fixed, &Settings::default()).unwrap();
        assert_eq!(s.status, Status::Infeasible, "{:?}", s.history.last());
        assert!(s.max_defect_km > 1e4);
    }

    /// Tolerated relative difference between moonhop's optimal propellant and scipy SLSQP's.
    const SLSQP_PROPELLANT_REL: f64 = 0.01;
    /// The target as scipy flies the known control and as moonhop does, km: the same problem.
    const SLSQP_TARGET_KM: f64 = 1e-2;

    /// A number at the top level of the reference's JSON (indented by 2: `"key": value`).
    fn json_number(text: &str, key: &str) -> f64 {
        let pat = format!("\n  \"{key}\": ");
        let at = text.find(&pat).unwrap_or_else(|| panic!("{key}")) + pat.len();
        text[at..].split([',', '\n', '}']).next().unwrap().trim().parse().unwrap_or_else(|e| panic!("{key}: {e}"))
    }

    /// A list of numbers at the top level of the reference's JSON (`"key": [a, b, ...]`).
    fn json_numbers(text: &str, key: &str) -> Vec<f64> {
        let pat = format!("\n  \"{key}\": [");
        let at = text.find(&pat).unwrap_or_else(|| panic!("{key}")) + pat.len();
        text[at..text[at..].find(']').unwrap() + at].split(',').map(|x| x.trim().parse().unwrap()).collect()
    }

    /// The small problem solved by scipy SLSQP over the same problem with its own flights
    /// (`scripts/reference/lowthrust_slsqp.py`, `data/reference/lowthrust/small_slsqp.json`):
    /// the same start and target, and moonhop's optimal propellant within 1 % of SLSQP's.
    #[test]
    fn val_scipy_slsqp_small_problem() {
        let text = include_str!("../../../../data/reference/lowthrust/small_slsqp.json");
        assert!(text.contains("\"success\": true"), "the reference did not converge");
        let (eph, problem, _) = small();
        let Target::State(target) = problem.target else { unreachable!() };
        let theirs = json_numbers(text, "target");
        let start = json_numbers(text, "start");
        assert_eq!(json_number(text, "t0_tdb_s"), problem.release.tdb_s);
        assert_eq!(start[..3], problem.release.r_km[..]);
        assert!(norm(sub([theirs[0], theirs[1], theirs[2]], [target[0], target[1], target[2]])) < SLSQP_TARGET_KM);
        let s = solve(&eph, &problem, &Settings::default()).unwrap();
        assert_eq!(s.status, Status::Converged);
        let slsqp_kg = json_number(text, "propellant_kg");
        let rel = (s.propellant_kg - slsqp_kg).abs() / slsqp_kg;
        eprintln!("propellant: moonhop {:.9} kg, SLSQP {slsqp_kg:.9} kg, relative difference {rel:.2e}", s.propellant_kg);
        assert!(rel < SLSQP_PROPELLANT_REL);
    }
}
