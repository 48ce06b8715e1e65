//! Chains flown with the Moon's gravity (SPEC §8): multiple shooting between
//! lunar periapses.
//!
//! The unknowns are the chain's lunar periapses — the release (`Start`), every flyby and the
//! final encounter (`End`) — and free states along every leg. A periapsis is written as the
//! elements of its hyperbola about the Moon: the v-infinity vector `w` (outgoing at the
//! release, incoming elsewhere), the periapsis radius, the angle `psi` of the hyperbola's plane
//! about `w`, an impulse `ds` along the velocity at the periapsis (release and flybys) and the
//! epoch; so `rho . u = 0` and the energy hold by construction. The release is at the start's
//! epoch, at `start_alt_km`, on a hyperbola of the first leg's v-infinity (one equality row),
//! and its impulse is costed like the flybys'; a capture's last periapsis is at
//! `capture_alt_km`. Free states sit close to each periapsis (0.02 ... 1.5 d away, moving with
//! it) and at most [`Settings::segment_days`] apart between (at fixed fractions of the time
//! between, so that the nodes stay in time order). Each segment is
//! flown with its 6 x 6 transition matrix away from the Moon (forward from a periapsis or a
//! free state, backward from the periapsis that ends a leg) and must meet the next state: six
//! defects (velocity rows times 1e5 s, so that every row reads in km).
//!
//! 1. Restoration: Levenberg-Marquardt on the defects (Marquardt's scaling, the gain ratio, each
//!    step a sparse factorisation of the damped least-squares problem's augmented system,
//!    `lsq.rs`; every segment flown from the first step its first flight settled on),
//!    from the patched-conic chain
//!    ([`crate::chain::Patched`]: hyperbolas at the flybys, free states on its massless legs,
//!    re-flown with gravity next to the periapses) to a chain that flies whatever its
//!    impulses. A periapsis radius that a step would take below `R_moon + min_alt_km` is held
//!    there; a restoration that does not halve the defects in 40 iterations gives up. It is
//!    then tried again with the Moon's gravity turned on in steps ([`GRAVITY_RAMP`]: from the
//!    patched chain at 5 % of the Moon's GM, each step restored from the one before, the last at
//!    full gravity); where a step finds no flyable chain either, the chain is
//!    [`Status::Infeasible`]. The ramp is tried for slow arrivals only
//!    ([`RAMP_MAX_ARRIVAL_VINF_KMS`]). At the Artemis I release day, from 0.6 km/s, the ramp
//!    turns 5 of the 7 one-leg captures the full-gravity restoration could not fly into chains
//!    that fly (`Shot::gravity_ramp`), and the search for 5 captures from there finds 5 where
//!    it found 2.
//! 2. Sequential convex programming: the sum of the impulses `|ds|` (plus the speed at a
//!    capture's periapsis, the burn less a constant) minimised over the linearised constraints
//!    in a box trust region (every periapsis at or above `R_moon + min_alt_km`), a
//!    second-order cone program solved by Clarabel; each step is restored to feasibility and
//!    kept only if the true objective falls. Run twice from the restored chain, the box on the
//!    impulses as wide as on the other unknowns and `IMPULSE_TRUST` times wider; the lower
//!    impulses kept (the second is skipped when the first is ballistic).
//!
//! What it does not do: legs of the tables that pass the Moon mid-leg (inside its sphere of
//! influence) are real flybys once the Moon has mass, far from the massless guess; such chains
//! and chains whose patched flybys are far above the Moon (where a flyby is no hyperbola) in
//! general end [`Status::Infeasible`].

use crate::bodies::{Bodies, Gm, RealBodies};
use crate::chain::Patched;
use crate::ephemeris::{Ephemeris, Vec3, cross, dot, norm, sub, unit};
use crate::error::{EphemError, Result};
use crate::orientation::{angle_deg, b_plane_km, ecliptic_pole, moon_pole};
use crate::propagate::{Force, flow_hinted, rate, states_at, transition, transition_hinted};
use crate::release::{FirstFlyby, Release};
use crate::time::TdbSeconds;
use super::core::{self, Cone, ConicProgram, Defects, Lin, LoopEnd, Row, Trial, TrustRadius, VEL_ROW_S};
use moonhop_core::Tolerances;
use moonhop_core::constants::{R_MOON, SECONDS_PER_DAY, moon_soi_km};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

const MU: f64 = Gm::DE421.moon;
/// Unknown slots per node: a (3), b (3), c (3), t (1). Periapsis: rho, u_in, u_out, t (s from
/// the chain's start); free state: r, v, unused, unused.
const SLOT: usize = 10;
/// Scales of the unknowns (the minimum-norm metric and the trust region's box).
const FREE_POS_SCALE_KM: f64 = 1e3;
const FREE_VEL_SCALE_KMS: f64 = 1e-2;
const PERI_VINF_SCALE_KMS: f64 = 1e-3;
/// The impulses' scale: small, so that the restoration moves the trajectory rather than the
/// impulses (the convex programming moves them).
const IMPULSE_SCALE_KMS: f64 = 1e-5;
/// The second convex programming's trust box is this many times wider on the impulses than on
/// the other unknowns (each in its scale): the impulses' scale is small for the restoration's
/// sake, and a box as wide as the others' holds a capture's impulses to 20 m/s of change per
/// program (the Artemis I capture Doi > AAio > Boo: 104.3 m/s after 150 programs, 18.9 m/s in
/// 50 with a box 10 times wider; its escape AAAoo > Doi > ABio: 0.0 m/s with the narrow box,
/// 103.7 m/s with the wide one).
const IMPULSE_TRUST: f64 = 10.0;
/// Largest trust region of the convex programming, scaled units.
const MAX_TRUST: f64 = 2000.0;
/// Impulses below this sum are zero (the chain is ballistic), km/s.
const ZERO_DV_KMS: f64 = 1e-7;
const PERI_R_SCALE_KM: f64 = 10.0;
const PERI_PSI_SCALE_RAD: f64 = 1e-3;
const PERI_TIME_SCALE_S: f64 = 600.0;
/// Free states this many days from each periapsis, then at most `segment_days` apart.
const NEAR_PERIAPSIS_DAYS: [f64; 6] = [0.02, 0.05, 0.1, 0.25, 0.75, 1.5];
/// Shortest `segment_days`: shorter segments only add unknowns (1e-3 d would make 10^5 of
/// them on a 100-day leg).
const MIN_SEGMENT_DAYS: f64 = 0.5;
/// The fractions of the Moon's GM a restoration that failed at full gravity is retried along,
/// each step restored from the one before: the patched chain's legs are massless, and where
/// the Moon bends them much (slow encounters, long stays inside its sphere of influence) the
/// step to full gravity at once is too far for the restoration.
pub const GRAVITY_RAMP: [f64; 5] = [0.05, 0.2, 0.4, 0.7, 1.0];
/// The gravity ramp is tried only for chains whose patched arrival at the Moon is slower than
/// this (km/s): where the Moon bends the approach much. Measured on the searches from 0.6 and
/// 1.2 km/s, escapes and captures, `--top 5`, at 2022-11-16, 2025-02-03, 2026-03-07 and
/// 2028-09-11 (16 searches, every chain whose full-gravity restoration failed ramped: 194):
/// the ramp flew 7 of the 134 that arrive below 0.6 km/s (arrivals 0.17-0.49 km/s) and none
/// of the 60 that arrive faster (38 of them escapes, arriving at 0.94 km/s or more), which it
/// only made slower to give up on.
pub const RAMP_MAX_ARRIVAL_VINF_KMS: f64 = 0.6;
/// Restoration iterations after each convex program.
const SCP_RESTORE_ITERATIONS: usize = 20;
/// Step budget of one segment's flight (a segment takes tens of steps).
const SEGMENT_MAX_STEPS: usize = 5_000;

/// Options of [`shoot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Lowest periapsis altitude of every flyby and of the final encounter, km.
    pub min_alt_km: f64,
    /// Periapsis altitude of the release, km.
    pub start_alt_km: f64,
    /// Capture at the final encounter into an orbit of this periapsis altitude (km): the last
    /// periapsis is put there and its speed minimised with the impulses.
    pub capture_alt_km: Option<f64>,
    /// Longest segment between two nodes, days.
    pub segment_days: f64,
    /// Feasible when every defect is below this, km (velocity rows: km/s times 1e5 s).
    pub feas_tol_km: f64,
    /// Newton iterations of one restoration.
    pub restore_iterations: usize,
    /// Iterations of the convex programming.
    pub scp_iterations: usize,
    pub tol: Tolerances,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            min_alt_km: 100.0,
            start_alt_km: 100.0,
            capture_alt_km: None,
            segment_days: 12.0,
            feas_tol_km: 1e-3,
            restore_iterations: 150,
            scp_iterations: 150,
            tol: Tolerances::default(),
        }
    }
}

impl Settings {
    /// The settings' own checks (an `InvalidInput` naming the field).
    pub fn validate(&self) -> Result<()> {
        // Periapses inside the Moon's sphere of influence: beyond it a "hyperbola" about the
        // Moon means nothing.
        let max_alt = moon_soi_km() - R_MOON;
        for (name, v) in [("min_alt_km", Some(self.min_alt_km)), ("start_alt_km", Some(self.start_alt_km)), ("capture_alt_km", self.capture_alt_km)] {
            if let Some(v) = v
                && !(v.is_finite() && (0.0..max_alt).contains(&v))
            {
                return Err(EphemError::InvalidInput { name, value: v.to_string(), reason: "must be finite, >= 0 and below the Moon's sphere of influence (64,445 km up)" });
            }
        }
        if !(self.segment_days.is_finite() && self.segment_days >= MIN_SEGMENT_DAYS) {
            return Err(EphemError::InvalidInput { name: "segment_days", value: self.segment_days.to_string(), reason: "must be finite and >= 0.5" });
        }
        match self.capture_alt_km {
            Some(h) if !(h.is_finite() && h >= self.min_alt_km) => {
                Err(EphemError::InvalidInput { name: "capture_alt_km", value: h.to_string(), reason: "must be finite and >= min_alt_km" })
            }
            _ => Ok(()),
        }
    }
}

/// How the shooting ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Flyable, and no step of the convex programming lowers the impulses any more.
    Converged,
    /// Flyable, the convex programming stopped at its iteration budget.
    MaxIterations,
    /// The restoration found no flyable chain near the patched one.
    Infeasible,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::Infeasible => "infeasible",
        }
    }
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    Start,
    Flyby,
    End,
    /// A free state along a leg, at a fixed epoch (s from the start).
    Free,
    /// A release state from the launcher (a deployment, [`crate::release::Release`]): a fixed
    /// geocentric state at a fixed epoch, and a correction manoeuvre there (3-D, costed).
    Deploy,
}

impl NodeKind {
    pub fn name(self) -> &'static str {
        match self {
            NodeKind::Start => "release",
            NodeKind::Flyby => "flyby",
            NodeKind::End => "end",
            NodeKind::Free => "free",
            NodeKind::Deploy => "deployment",
        }
    }
}

/// A node of the solution: its epoch and geocentric ICRF state arriving and leaving (equal
/// except at a flyby's impulse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Node {
    pub kind: NodeKind,
    pub tdb_s: TdbSeconds,
    pub y_in: [f64; 6],
    pub y_out: [f64; 6],
}

/// A lunar periapsis of the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Periapsis {
    pub kind: NodeKind,
    pub tdb_s: TdbSeconds,
    pub alt_km: f64,
    /// Impulse at the periapsis, km/s (zero at the release and the final encounter).
    pub dv_kms: f64,
    /// Speed relative to the Moon before and after, km/s (NaN where the chain has no side).
    pub speed_in_kms: f64,
    pub speed_out_kms: f64,
    /// Osculating v-infinity before and after, km/s.
    pub vinf_in_kms: f64,
    pub vinf_out_kms: f64,
    /// Inclination of the hyperbola's plane to the lunar equator and to the ecliptic, deg.
    pub incl_lunar_equator_deg: f64,
    pub incl_ecliptic_deg: f64,
    /// B-plane parameters of the same hyperbola (km, [`crate::orientation::b_plane_km`]: `T`
    /// in the ICRF equator): on its outgoing asymptote at the release, on its incoming one at
    /// the flybys and the end.
    pub b_t_km: f64,
    pub b_r_km: f64,
}

/// A chain flown with the Moon's gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct Shot {
    pub status: Status,
    /// Restoration Newton steps and convex programs solved.
    pub newton_steps: usize,
    pub scp_steps: usize,
    pub periapses: Vec<Periapsis>,
    pub nodes: Vec<Node>,
    /// Sum of the impulses at the release and the flybys, km/s (without a capture burn); with
    /// a deployment, its correction manoeuvre included.
    pub total_dv_kms: f64,
    /// The correction manoeuvre at a deployment, km/s (0 when the chain starts at a lunar
    /// periapsis).
    pub deploy_dv_kms: f64,
    /// Same, at the restored patched chain (before the convex programming).
    pub restored_dv_kms: f64,
    /// Largest defect left: position (km) and velocity (km/s).
    pub max_pos_defect_km: f64,
    pub max_vel_defect_kms: f64,
    /// The restoration with the Moon's full gravity found no flyable chain and the one along
    /// [`GRAVITY_RAMP`] did (`false` also when neither did: `status` says so).
    pub gravity_ramp: bool,
}

impl Shot {
    /// The geocentric ICRF trajectory, `per_segment` samples per segment (and the last node),
    /// flown forward from each node: (TDB s, state).
    pub fn trajectory(&self, eph: &Ephemeris, per_segment: usize, tol: &Tolerances) -> Result<Vec<(TdbSeconds, [f64; 6])>> {
        let n = per_segment.max(1);
        let Some(first) = self.nodes.first() else { return Ok(Vec::new()) };
        let total = self.nodes[self.nodes.len() - 1].tdb_s - first.tdb_s;
        let bodies = RealBodies::new(eph, first.tdb_s, total / SECONDS_PER_DAY + 1.0)?;
        let mut out = Vec::new();
        for w in self.nodes.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let (t0, t1) = (a.tdb_s - first.tdb_s, b.tdb_s - first.tdb_s);
            let times: Vec<f64> = (0..n).map(|i| (t1 - t0) * i as f64 / n as f64).collect();
            let lb = Shifted { inner: &bodies, dt: t0 };
            let f = Force { bodies: &lb, gm: Gm::DE421, moon_gravity: true };
            for (t, y) in times.iter().zip(states_at(&f, a.y_out, &times, tol)?) {
                out.push((a.tdb_s + t, y));
            }
        }
        let last = self.nodes[self.nodes.len() - 1];
        out.push((last.tdb_s, last.y_in));
        Ok(out)
    }
}

/// Bodies read `dt` seconds later (a leg flown from a later node of one table of bodies).
pub(crate) struct Shifted<'a, B: Bodies> {
    pub(crate) inner: &'a B,
    pub(crate) dt: f64,
}

impl<B: Bodies> Bodies for Shifted<'_, B> {
    fn geometry(&self, t_s: f64) -> crate::ephemeris::Geometry {
        self.inner.geometry(t_s + self.dt)
    }
    fn sun_km(&self, t_s: f64) -> Vec3 {
        self.inner.sun_km(t_s + self.dt)
    }
    fn moon_km(&self, t_s: f64) -> Vec3 {
        self.inner.moon_km(t_s + self.dt)
    }
    fn gm(&self) -> Gm {
        self.inner.gm()
    }
}

fn scale(k: f64, a: Vec3) -> Vec3 {
    [k * a[0], k * a[1], k * a[2]]
}
/// Rodrigues' rotation of `a` about the unit axis `n` by `angle` (rad).
fn rotate(a: Vec3, n: Vec3, angle: f64) -> Vec3 {
    let (s, c) = angle.sin_cos();
    let k = dot(n, a) * (1.0 - c);
    let x = cross(n, a);
    [a[0] * c + x[0] * s + n[0] * k, a[1] * c + x[1] * s + n[1] * k, a[2] * c + x[2] * s + n[2] * k]
}
fn v3(z: &[f64], i: usize) -> Vec3 {
    [z[i], z[i + 1], z[i + 2]]
}

/// The plane through `s` nearest the plane of normal `h`: its unit normal.
fn normal_through(s: Vec3, h: Vec3) -> Vec3 {
    let hs = sub(h, scale(dot(h, s), s));
    if norm(hs) > 1e-9 { unit(hs) } else { unit(cross(s, [0.0, 0.0, 1.0])) }
}

struct Shooter<'a> {
    real: RealBodies<'a>,
    t0_tdb_s: TdbSeconds,
    /// The deployment's state before its manoeuvre (node 0, [`NodeKind::Deploy`]).
    deploy: Option<[f64; 6]>,
    kinds: Vec<NodeKind>,
    /// Epochs of the free nodes (unused for periapses).
    epochs: Vec<Epoch>,
    vinf0_kms: f64,
    r_min_km: f64,
    r_capture_km: Option<f64>,
    set: Settings,
    /// Reference plane normals of the periapses' hyperbolas (`psi = 0`).
    h_ref: Vec<Vec3>,
    /// Per segment, the first trial step of its flights (f64 bits; 0 until its first flight).
    hints: Vec<AtomicU64>,
    /// The Moon's GM in the force and the periapses' hyperbolas, km^3/s^2: DE421's, or a
    /// fraction of it on the ramp of a restoration that failed at full gravity
    /// ([`GRAVITY_RAMP`]).
    mu: f64,
}

/// A free node's epoch, `wa t_a + wb t_b + c` (s from the start) for the periapses `a`, `b` that
/// begin and end its leg.
#[derive(Debug, Clone, Copy)]
struct Epoch {
    a: usize,
    b: usize,
    wa: f64,
    wb: f64,
    c: f64,
}

/// A node's state on one side, with how it depends on the unknowns.
struct Side {
    y: [f64; 6],
    t: f64,
    /// d y / d z of the node's unknowns: (slot, column).
    cols: Vec<(usize, [f64; 6])>,
    /// How the epoch depends on the unknowns: (slot, d t / d z, d y / d t of the node's state
    /// at fixed other unknowns: zero for a free state).
    tdep: Vec<(usize, f64, [f64; 6])>,
}

impl Shooter<'_> {
    fn n(&self) -> usize {
        self.kinds.len()
    }

    fn force(&self) -> Force<'_, RealBodies<'_>> {
        Force { bodies: &self.real, gm: Gm { moon: self.mu, ..Gm::DE421 }, moon_gravity: true }
    }

    /// The Moon's state and acceleration at `t` (s from start); the acceleration by central
    /// differences of the kernel's velocity over +-60 s.
    fn moon(&self, t: f64) -> ([f64; 6], Vec3) {
        let g = self.real.geometry(t);
        let (p, m) = (self.real.geometry(t + 60.0).moon.v_kms, self.real.geometry(t - 60.0).moon.v_kms);
        let a = scale(1.0 / 120.0, sub(p, m));
        let (r, v) = (g.moon.r_km, g.moon.v_kms);
        ([r[0], r[1], r[2], v[0], v[1], v[2]], a)
    }

    /// A periapsis from its elements: the v-infinity vector `w` of its hyperbola (outgoing at
    /// the release, incoming elsewhere), the periapsis radius, the angle `psi` of the
    /// hyperbola's plane about `w` (from the node's reference plane) and the impulse `ds` at the
    /// periapsis (tangential, flybys only): `(rho, u_in, u_out)` relative to the Moon.
    fn hyperbola(&self, e: &[f64], j: usize) -> (Vec3, Vec3, Vec3) {
        let w = [e[0], e[1], e[2]];
        let (rp, psi, ds) = (e[3], e[4], e[5]);
        let v = norm(w);
        let sh = scale(1.0 / v, w);
        let n = rotate(normal_through(sh, self.h_ref[j]), sh, psi);
        let half = (1.0 / (1.0 + rp * v * v / self.mu)).asin();
        let speed = (v * v + 2.0 * self.mu / rp).sqrt();
        if self.kinds[j] == NodeKind::Start {
            // The release's hyperbola (v-infinity `w`), then the impulse `ds` along it.
            let uh = rotate(sh, n, -half);
            (scale(rp, cross(uh, n)), scale(speed, uh), scale(speed + ds, uh))
        } else {
            let uh = rotate(sh, n, half);
            (scale(rp, cross(uh, n)), scale(speed, uh), scale(speed + ds, uh))
        }
    }

    fn side(&self, z: &[f64], j: usize, out: bool) -> Side {
        let o = j * SLOT;
        if self.kinds[j] == NodeKind::Free {
            let y = [z[o], z[o + 1], z[o + 2], z[o + 3], z[o + 4], z[o + 5]];
            let cols = (0..6).map(|q| (o + q, std::array::from_fn(|k| if k == q { 1.0 } else { 0.0 }))).collect();
            let e = self.epochs[j];
            let t = e.wa * z[e.a * SLOT + 9] + e.wb * z[e.b * SLOT + 9] + e.c;
            let tdep = [(e.a, e.wa), (e.b, e.wb)]
                .into_iter()
                .filter(|&(p, w)| w != 0.0 && !matches!(self.kinds[p], NodeKind::Start | NodeKind::Deploy))
                .map(|(p, w)| (p * SLOT + 9, w, [0.0; 6]))
                .collect();
            return Side { y, t, cols, tdep };
        }
        if self.kinds[j] == NodeKind::Deploy {
            // The fixed state, its manoeuvre (slots 0-2) added on the way out.
            let mut y = self.deploy.expect("a deployment state");
            let mut cols = Vec::new();
            if out {
                for q in 0..3 {
                    y[3 + q] += z[o + q];
                    cols.push((o + q, std::array::from_fn(|k| if k == 3 + q { 1.0 } else { 0.0 })));
                }
            }
            return Side { y, t: z[o + 9], cols, tdep: Vec::new() };
        }
        let t = z[o + 9];
        let (m, am) = self.moon(t);
        let rel = |e: &[f64]| -> [f64; 6] {
            let (rho, ui, uo) = self.hyperbola(e, j);
            let u = if out { uo } else { ui };
            [rho[0], rho[1], rho[2], u[0], u[1], u[2]]
        };
        let e0 = &z[o..o + 6];
        let r0 = rel(e0);
        let y = std::array::from_fn(|k| m[k] + r0[k]);
        // The elements' partials by central differences of the closed-form hyperbola.
        let steps = [1e-7, 1e-7, 1e-7, 1e-4, 1e-8, 1e-8];
        let mut cols = Vec::new();
        for q in 0..6 {
            let (mut a, mut b) = (e0.to_vec(), e0.to_vec());
            a[q] += steps[q];
            b[q] -= steps[q];
            let (ya, yb) = (rel(&a), rel(&b));
            cols.push((o + q, std::array::from_fn(|k| (ya[k] - yb[k]) / (2.0 * steps[q]))));
        }
        let tdep = if self.kinds[j] == NodeKind::Start { Vec::new() } else { vec![(o + 9, 1.0, [m[3], m[4], m[5], am[0], am[1], am[2]])] };
        Side { y, t, cols, tdep }
    }

    /// The segments: (source node, source side out?, target node, target side out?).
    fn segments(&self) -> Vec<(usize, bool, usize, bool)> {
        let mut s = Vec::new();
        for j in 0..self.n() - 1 {
            if self.kinds[j + 1] == NodeKind::Free {
                s.push((j, true, j + 1, false));
            } else {
                // Backward from the periapsis that ends the leg.
                s.push((j + 1, false, j, true));
            }
        }
        s
    }

    /// Every equality row at `z` (with gradients when asked).
    fn rows(&self, z: &[f64], grads: bool) -> Result<Lin> {
        let segs = self.segments();
        // A trial whose segment falls into the Moon (an impulse that stops the craft at a
        // periapsis) fails on its step budget instead of grinding to the default one.
        let tol = Tolerances { max_steps: self.set.tol.max_steps.min(SEGMENT_MAX_STEPS), ..self.set.tol };
        let force = self.force();
        let flown: Vec<Result<([f64; 6], [[f64; 6]; 6], Side, Side)>> = segs
            .par_iter()
            .zip(&self.hints)
            .map(|(&(a, a_out, b, b_out), hint)| {
                let sa = self.side(z, a, a_out);
                let sb = self.side(z, b, b_out);
                // Each segment's flights start from the step its first flight settled on: the
                // defects a function of z alone once every segment has flown (one task per
                // segment: the same steps whatever the number of threads).
                let h0 = f64::from_bits(hint.load(Ordering::Relaxed));
                let mut h = h0;
                let (y, phi) = match grads {
                    true => transition_hinted(&force, sa.y, sa.t, sb.t, &tol, &mut h)?,
                    false => (flow_hinted(&force, sa.y, sa.t, sb.t, &tol, &mut h)?, [[0.0; 6]; 6]),
                };
                if h0 == 0.0 {
                    hint.store(h.to_bits(), Ordering::Relaxed);
                }
                Ok((y, phi, sa, sb))
            })
            .collect();
        let mut eq = Vec::new();
        let (mut max_pos, mut max_vel) = (0.0f64, 0.0f64);
        for f in flown {
            let (y, phi, sa, sb) = f?;
            // d y / d t of the source's epoch: Phi (dy0/dt - f(t0, y0)); of the target's:
            // f(t1, y) - dy1/dt.
            let (f0, f1) = (rate(&force, sa.t, &sa.y), rate(&force, sb.t, &y));
            let ft: Vec<(usize, [f64; 6])> = sa.tdep.iter().map(|&(slot, wt, d)| (slot, std::array::from_fn(|k| wt * (d[k] - f0[k])))).collect();
            let fb: Vec<(usize, [f64; 6])> = sb.tdep.iter().map(|&(slot, wt, d)| (slot, std::array::from_fn(|k| wt * (f1[k] - d[k])))).collect();
            for i in 0..6 {
                let vel = i >= 3;
                let k = if vel { VEL_ROW_S } else { 1.0 };
                let c = k * (y[i] - sb.y[i]);
                if vel {
                    max_vel = max_vel.max((y[i] - sb.y[i]).abs());
                } else {
                    max_pos = max_pos.max(c.abs());
                }
                let mut g = Vec::new();
                if grads {
                    for (slot, col) in &sa.cols {
                        g.push((*slot, k * (0..6).map(|q| phi[i][q] * col[q]).sum::<f64>()));
                    }
                    for (ts, w) in &ft {
                        g.push((*ts, k * (0..6).map(|q| phi[i][q] * w[q]).sum::<f64>()));
                    }
                    // The target's state: -1 on its own component; its epoch moves the
                    // target's state where it is a periapsis.
                    for (slot, col) in &sb.cols {
                        if col[i] != 0.0 {
                            g.push((*slot, -k * col[i]));
                        }
                    }
                    for (slot, w) in &fb {
                        g.push((*slot, k * w[i]));
                    }
                }
                eq.push(Row { c, g });
            }
        }
        // The release's v-infinity: |w| = vinf (km/s, times VEL_ROW_S). Every other condition
        // of a periapsis holds by construction of its elements.
        if let Some(j) = self.kinds.iter().position(|k| *k == NodeKind::Start) {
            let o = j * SLOT;
            let w = v3(z, o);
            let v = norm(w);
            let g = if grads { (0..3).map(|q| (o + q, VEL_ROW_S * w[q] / v)).collect() } else { Vec::new() };
            eq.push(Row { c: VEL_ROW_S * (v - self.vinf0_kms), g });
        }
        Ok(Lin { eq, max_pos, max_vel })
    }

    /// Scales of the unknowns; zero for the fixed ones (the release's epoch and the unused
    /// slots).
    fn scales(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.n() * SLOT];
        for (j, kind) in self.kinds.iter().enumerate() {
            let o = j * SLOT;
            match kind {
                NodeKind::Free => {
                    s[o..o + 3].fill(FREE_POS_SCALE_KM);
                    s[o + 3..o + 6].fill(FREE_VEL_SCALE_KMS);
                }
                NodeKind::Deploy => s[o..o + 3].fill(IMPULSE_SCALE_KMS),
                _ => {
                    s[o..o + 3].fill(PERI_VINF_SCALE_KMS);
                    s[o + 4] = PERI_PSI_SCALE_RAD;
                    let free_r = *kind == NodeKind::Flyby || (*kind == NodeKind::End && self.r_capture_km.is_none());
                    if free_r {
                        s[o + 3] = PERI_R_SCALE_KM;
                    }
                    if matches!(kind, NodeKind::Flyby | NodeKind::Start) {
                        s[o + 5] = IMPULSE_SCALE_KMS;
                    }
                    if *kind != NodeKind::Start {
                        s[o + 9] = PERI_TIME_SCALE_S;
                    }
                }
            }
        }
        s
    }

    /// The objective: flyby impulses, plus the arrival speed at a capture.
    fn objective(&self, z: &[f64]) -> (f64, f64) {
        let mut dv = 0.0;
        for (j, kind) in self.kinds.iter().enumerate() {
            if matches!(kind, NodeKind::Flyby | NodeKind::Start) {
                dv += z[j * SLOT + 5].abs();
            }
            if *kind == NodeKind::Deploy {
                dv += norm(v3(z, j * SLOT));
            }
        }
        let cap = match self.r_capture_km {
            Some(_) => {
                let o = (self.n() - 1) * SLOT;
                norm(self.hyperbola(&z[o..o + 6], self.n() - 1).1)
            }
            None => 0.0,
        };
        (dv + cap, dv)
    }

    /// Newton on the equalities from `z` to a flyable chain; `None` where there is none near
    /// (a restoration that stalls, or a point whose trajectory cannot be flown). A periapsis
    /// radius that a step would take below `r_min_km` is held there for the rest of the
    /// restoration (removed from the unknowns).
    fn restore(&self, z: Vec<f64>, scales: &[f64], iterations: usize, steps: &mut usize) -> Result<Option<(Vec<f64>, Lin)>> {
        let floors: Vec<(usize, f64, f64)> =
            (0..self.n()).filter(|&j| self.kinds[j] != NodeKind::Free).map(|j| j * SLOT + 3).filter(|&i| scales[i] > 0.0).map(|i| (i, self.r_min_km, f64::INFINITY)).collect();
        core::restore(self, z, scales, &floors, self.set.feas_tol_km, iterations, steps)
    }

    /// The convex subproblem at a flyable `z`: the step that minimises the linearised
    /// impulses within the trust region `trust` (scaled units).
    fn subproblem(&self, z: &[f64], lin: &Lin, scales: &[f64], trust: f64, widen: f64) -> Option<Vec<f64>> {
        let active = core::Active::from_scales(scales);
        let col = &active.col;
        let flybys: Vec<usize> = (0..self.n()).filter(|&j| matches!(self.kinds[j], NodeKind::Flyby | NodeKind::Start)).collect();
        let capture = self.r_capture_km.is_some();
        let deploy = (self.kinds.first() == Some(&NodeKind::Deploy)).then_some(0usize);
        let na = active.len();
        let ns = flybys.len() + usize::from(capture) + usize::from(deploy.is_some());
        let nx = na + ns;
        // Rows of A and b, cone by cone: zero, nonnegative, second-order.
        let mut prog = ConicProgram::default();
        // Linearised equalities, in the scaled step w = dz / s: J S w = -c.
        for r in &lin.eq {
            prog.row(r.g.iter().filter(|&&(i, _)| col[i] != usize::MAX).map(|&(i, v)| (col[i], v * scales[i])), -r.c);
        }
        prog.close(Cone::Zero);
        // Trust box |w| <= trust (`widen` times wider on the impulses).
        for (k, &i) in active.idx.iter().enumerate() {
            let impulse = match self.kinds[i / SLOT] {
                NodeKind::Free => false,
                NodeKind::Deploy => i % SLOT < 3,
                _ => i % SLOT == 5,
            };
            let t = if impulse { trust * widen } else { trust };
            prog.row([(k, 1.0)], t);
            prog.row([(k, -1.0)], t);
        }
        // Altitudes: rp + s w >= r_min.
        for j in 0..self.n() {
            let o = j * SLOT;
            if matches!(self.kinds[j], NodeKind::Free | NodeKind::Deploy) || col[o + 3] == usize::MAX {
                continue;
            }
            prog.row([(col[o + 3], -scales[o + 3])], z[o + 3] - self.r_min_km);
        }
        prog.close(Cone::Nonnegative);
        // Impulse cones: (s_k, ds + s w) in SOC(2); the capture's (s, w + s dw, sqrt(2 mu/rp))
        // in SOC(5), the speed at the capture periapsis.
        for (k, &j) in flybys.iter().enumerate() {
            let o = j * SLOT;
            prog.row([(na + k, -1.0)], 0.0);
            prog.row([(col[o + 5], -scales[o + 5])], z[o + 5]);
            prog.close(Cone::SecondOrder);
        }
        if capture {
            let o = (self.n() - 1) * SLOT;
            prog.row([(na + flybys.len(), -1.0)], 0.0);
            for q in 0..3 {
                prog.row((col[o + q] != usize::MAX).then(|| (col[o + q], -scales[o + q])), z[o + q]);
            }
            prog.row([], (2.0 * self.mu / z[o + 3]).sqrt());
            prog.close(Cone::SecondOrder);
        }
        // The deployment's manoeuvre: (s, dv + s w) in SOC(4).
        if let Some(j) = deploy {
            let o = j * SLOT;
            prog.row([(na + flybys.len() + usize::from(capture), -1.0)], 0.0);
            for q in 0..3 {
                prog.row((col[o + q] != usize::MAX).then(|| (col[o + q], -scales[o + q])), z[o + q]);
            }
            prog.close(Cone::SecondOrder);
        }
        // Objective: sum s_k plus a small proximal term on w (a unique step where flat).
        let p_diag: Vec<(usize, usize, f64)> = (0..na).map(|k| (k, k, 1e-9)).collect();
        let mut q = vec![0.0; nx];
        q[na..].fill(1.0);
        let (x, _) = prog.solve(nx, &p_diag, &q)?;
        let mut dz = vec![0.0; scales.len()];
        for (k, &i) in active.idx.iter().enumerate() {
            dz[i] = x[k] * scales[i];
        }
        Some(dz)
    }

    fn run(&self, z: Vec<f64>) -> Result<(Status, usize, usize, f64, Vec<f64>, Lin)> {
        let mut newton = 0;
        let first = {
            let sc = self.scales();
            self.restore(z.clone(), &sc, self.set.restore_iterations, &mut newton)?
        };
        let Some((z, lin)) = first else {
            let lin = self.linearise(&z, false).unwrap_or(Lin { eq: Vec::new(), max_pos: f64::NAN, max_vel: f64::NAN });
            return Ok((Status::Infeasible, newton, 0, f64::NAN, z, lin));
        };
        let restored_dv = self.objective(&z).1;
        // The convex programming twice from the restored chain, the impulses' trust box as wide
        // as the other unknowns' and IMPULSE_TRUST times wider; the lower impulses kept. The
        // problem is not convex: the narrow box finds escapes' ballistic chains that the wide
        // one misses, the wide one trades captures' impulses for a slower arrival over hundreds
        // of m/s where the narrow one crawls.
        let mut scp = 0;
        let mut best: Option<(Status, Vec<f64>, Lin)> = None;
        for widen in [1.0, IMPULSE_TRUST] {
            let (status, zn, ln) = self.programs(z.clone(), lin.clone(), widen, &mut newton, &mut scp)?;
            let better = best.as_ref().is_none_or(|(_, zb, _)| self.objective(&zn).0 < self.objective(zb).0);
            if better {
                best = Some((status, zn, ln));
            }
            if self.objective(&best.as_ref().expect("a result").1).0 < ZERO_DV_KMS {
                break;
            }
        }
        let (status, z, lin) = best.expect("a result");
        Ok((status, newton, scp, restored_dv, z, lin))
    }

    /// Sequential convex programming from the flyable `z`, the impulses' trust box `widen`
    /// times the others'.
    fn programs(&self, z: Vec<f64>, lin: Lin, widen: f64, newton: &mut usize, scp: &mut usize) -> Result<(Status, Vec<f64>, Lin)> {
        let scales = self.scales();
        let radius = TrustRadius { start: 10.0, min: 1e-3, max: MAX_TRUST, shrink: 0.25 };
        let (end, (z, lin), _) = core::trust_region(
            (z, lin),
            radius,
            self.set.scp_iterations,
            |(z, _)| self.objective(z).0 < ZERO_DV_KMS,
            |(z, lin), trust| {
                let f = self.objective(z).0;
                let Some(dz) = self.subproblem(z, lin, &scales, trust, widen) else { return Ok(Trial::Reject) };
                let zt: Vec<f64> = z.iter().zip(&dz).map(|(a, d)| a + d).collect();
                Ok(match self.restore(zt, &scales, SCP_RESTORE_ITERATIONS, newton)? {
                    Some((zn, ln)) if self.objective(&zn).0 < f - 1e-7 => {
                        let gain = f - self.objective(&zn).0;
                        Trial::Accept { point: (zn, ln), radius_factor: 2.0, done: gain < 1e-6 }
                    }
                    _ => Trial::Reject,
                })
            },
            scp,
        )?;
        let status = match end {
            LoopEnd::Converged => Status::Converged,
            LoopEnd::MaxIterations => Status::MaxIterations,
        };
        Ok((status, z, lin))
    }

    #[allow(clippy::too_many_arguments)]
    fn describe(&self, status: Status, newton: usize, scp: usize, restored_dv: f64, z: &[f64], lin: &Lin, gravity_ramp: bool) -> Shot {
        let mut nodes = Vec::new();
        let mut periapses = Vec::new();
        for j in 0..self.n() {
            let si = self.side(z, j, false);
            let so = self.side(z, j, true);
            let kind = self.kinds[j];
            let tdb = self.t0_tdb_s + si.t;
            nodes.push(Node { kind, tdb_s: tdb, y_in: si.y, y_out: so.y });
            if matches!(kind, NodeKind::Free | NodeKind::Deploy) {
                continue;
            }
            let o = j * SLOT;
            let (rho, ui, uo) = self.hyperbola(&z[o..o + 6], j);
            let r = norm(rho);
            let vinf = |u: Vec3| (dot(u, u) - 2.0 * self.mu / r).max(0.0).sqrt();
            let dv = if kind == NodeKind::End { 0.0 } else { norm(sub(uo, ui)) };
            let u = if kind == NodeKind::Start { uo } else { ui };
            let h = cross(rho, u);
            let b = b_plane_km(rho, u, self.mu, kind != NodeKind::Start);
            // At the release, "in" is the nominal release before its impulse.
            let (has_in, has_out) = (true, kind != NodeKind::End);
            periapses.push(Periapsis {
                kind,
                tdb_s: tdb,
                alt_km: r - R_MOON,
                dv_kms: dv,
                speed_in_kms: if has_in { norm(ui) } else { f64::NAN },
                speed_out_kms: if has_out { norm(uo) } else { f64::NAN },
                vinf_in_kms: if has_in { vinf(ui) } else { f64::NAN },
                vinf_out_kms: if has_out { vinf(uo) } else { f64::NAN },
                incl_lunar_equator_deg: angle_deg(h, moon_pole(tdb)),
                incl_ecliptic_deg: angle_deg(h, ecliptic_pole()),
                b_t_km: b.0,
                b_r_km: b.1,
            });
        }
        let flyby_dv = self.objective(z).1;
        let deploy_dv_kms = match self.kinds.first() {
            Some(NodeKind::Deploy) => norm(v3(z, 0)),
            _ => 0.0,
        };
        Shot {
            status,
            newton_steps: newton,
            scp_steps: scp,
            periapses,
            nodes,
            total_dv_kms: flyby_dv,
            deploy_dv_kms,
            restored_dv_kms: restored_dv,
            max_pos_defect_km: lin.max_pos,
            max_vel_defect_kms: lin.max_vel,
            gravity_ramp,
        }
    }
}

impl Defects for Shooter<'_> {
    fn linearise(&self, z: &[f64], grads: bool) -> Result<Lin> {
        self.rows(z, grads)
    }
}

/// Epochs of the free states along a leg of `tof` seconds (from its departure): close to the
/// periapses at both ends ([`NEAR_PERIAPSIS_DAYS`], where the hyperbola bends the trajectory),
/// then at most `seg` apart.
fn node_times(tof: f64, seg: f64) -> Vec<f64> {
    let near: Vec<f64> = NEAR_PERIAPSIS_DAYS.iter().map(|d| d * SECONDS_PER_DAY).filter(|&t| 2.0 * t < tof).collect();
    let (lo, hi) = match near.last() {
        Some(&e) => (e, tof - e),
        None => (0.0, tof),
    };
    let mut t: Vec<f64> = near.clone();
    let m = (((hi - lo) / seg).ceil() as usize).max(1);
    t.extend((1..m).map(|i| lo + (hi - lo) * i as f64 / m as f64));
    if hi > lo {
        t.push(hi);
    }
    t.extend(near.iter().rev().skip(1).map(|&e| tof - e));
    if t.is_empty() {
        t.push(0.5 * tof);
    }
    t
}

/// The shooting problem of `chain` and its first guess; with `deploy`, the chain starts at that
/// release state instead of a lunar periapsis, its first periapsis a flyby of the release's
/// natural first flyby (whose date is `start_tdb_s`, where `chain` starts).
/// The shooter of `chain` and its first guess, with the Moon's GM `mu` (km^3/s^2).
fn setup<'a>(
    eph: &'a Ephemeris,
    start_tdb_s: TdbSeconds,
    chain: &Patched,
    set: &Settings,
    deploy: Option<(&Release, &FirstFlyby)>,
    mu: f64,
) -> Result<(Shooter<'a>, Vec<f64>)> {
    let legs = &chain.legs;
    if legs.is_empty() || chain.lost_leg.is_some() {
        return Err(EphemError::InvalidInput {
            name: "chain",
            value: format!("{} legs", legs.len()),
            reason: "every leg must have re-converged in DE421",
        });
    }
    set.validate()?;
    let r_min = R_MOON + set.min_alt_km;
    let r_capture = set.capture_alt_km.map(|h| R_MOON + h);
    let total_s: f64 = legs.iter().map(|l| l.tof_days * SECONDS_PER_DAY).sum();
    // Epochs are seconds from the deployment, or from the chain's start without one.
    let t_first = deploy.map_or(start_tdb_s, |(r, _)| r.tdb_s);
    let offset = start_tdb_s - t_first;
    if let Some((r, fb)) = deploy
        && !(offset > 0.0 && (fb.tdb_s - start_tdb_s).abs() < 1.0 && (legs[0].departure_tdb_s - start_tdb_s).abs() < 1.0)
    {
        return Err(EphemError::InvalidInput {
            name: "chain",
            value: format!("first leg at TDB {} s, flyby at {} s, release at {} s", legs[0].departure_tdb_s, fb.tdb_s, r.tdb_s),
            reason: "a chain from a release must start at the release's first flyby, after the release",
        });
    }
    let real = RealBodies::new(eph, t_first, (offset + total_s) / SECONDS_PER_DAY + 2.0)?;
    let moon = |t: f64| real.geometry(t).moon;
    // Initial guess, a point of the homotopy's start (no lunar gravity): the periapses where the
    // patched conics put them, the massless legs' v-infinity vectors there and free states on
    // the massless legs.
    let mut kinds = Vec::new();
    let mut epochs = Vec::new();
    let mut h_ref = Vec::new();
    let mut z: Vec<f64> = Vec::new();
    // A periapsis: its kind, elements (w, rp, psi = 0, ds), epoch and reference normal.
    let peri = |kind: NodeKind, w: Vec3, rp: f64, ds: f64, t: f64, h: Vec3, kinds: &mut Vec<NodeKind>, z: &mut Vec<f64>, h_ref: &mut Vec<Vec3>, epochs: &mut Vec<Epoch>| {
        kinds.push(kind);
        epochs.push(Epoch { a: 0, b: 0, wa: 0.0, wb: 0.0, c: 0.0 });
        h_ref.push(h);
        z.extend_from_slice(&[w[0], w[1], w[2], rp, 0.0, ds, 0.0, 0.0, 0.0, t]);
    };
    // Free states along an arc of `tof` s from node `dep` to node `arr`, at the arc's times
    // `times` (from its start), with their states `ys`.
    let near_s = NEAR_PERIAPSIS_DAYS[NEAR_PERIAPSIS_DAYS.len() - 1] * SECONDS_PER_DAY + 1.0;
    let free_states = |tof: f64, times: &[f64], ys: Vec<[f64; 6]>, kinds: &mut Vec<NodeKind>, z: &mut Vec<f64>, h_ref: &mut Vec<Vec3>, epochs: &mut Vec<Epoch>| {
        let (dep, arr) = (kinds.len() - 1, kinds.len() + times.len());
        for (&t, y) in times.iter().zip(ys) {
            kinds.push(NodeKind::Free);
            // Next to a periapsis: a fixed offset from it; between: the same fraction of the
            // time between the innermost ones (so that the nodes stay in time order).
            let e = near_s.min(0.5 * tof);
            epochs.push(if t <= near_s {
                Epoch { a: dep, b: arr, wa: 1.0, wb: 0.0, c: t }
            } else if t >= tof - near_s {
                Epoch { a: dep, b: arr, wa: 0.0, wb: 1.0, c: t - tof }
            } else {
                let f = (t - e) / (tof - 2.0 * e);
                Epoch { a: dep, b: arr, wa: 1.0 - f, wb: f, c: e * (1.0 - 2.0 * f) }
            });
            h_ref.push([0.0; 3]);
            z.extend_from_slice(&[y[0], y[1], y[2], y[3], y[4], y[5], 0.0, 0.0, 0.0, 0.0]);
        }
    };
    if let Some((r, _)) = deploy {
        // The deployment, then free states on its natural flight (with the Moon's gravity) to
        // its first periapsis.
        kinds.push(NodeKind::Deploy);
        epochs.push(Epoch { a: 0, b: 0, wa: 0.0, wb: 0.0, c: 0.0 });
        h_ref.push([0.0; 3]);
        z.extend_from_slice(&[0.0; SLOT]);
        let times = node_times(offset, set.segment_days * SECONDS_PER_DAY);
        let nf = Force { bodies: &real, gm: Gm { moon: mu, ..Gm::DE421 }, moon_gravity: true };
        let ys = states_at(&nf, r.state(), &times, &set.tol)?;
        free_states(offset, &times, ys, &mut kinds, &mut z, &mut h_ref, &mut epochs);
    }
    let mut leg_t0 = offset;
    for (k, leg) in legs.iter().enumerate() {
        let m0 = moon(leg_t0);
        let h_moon = cross(m0.r_km, m0.v_kms);
        let vout = sub(leg.v0_kms, m0.v_kms);
        // The v-infinity the periapsis that starts this leg is entered with, and the periapsis
        // radius the patched conics put there.
        let incoming = match (k, deploy) {
            (0, None) => None,
            (0, Some((_, fb))) => {
                let vin = fb.vinf_in_icrf_kms;
                Some((vin, (crate::chain::patched_flyby(start_tdb_s, vin, vout, set.min_alt_km)?.alt_km + R_MOON).max(r_min)))
            }
            _ => Some((legs[k - 1].vinf_f_icrf_kms, (chain.flybys[k - 1].alt_km + R_MOON).max(r_min))),
        };
        match incoming {
            None => peri(NodeKind::Start, vout, R_MOON + set.start_alt_km, 0.0, leg_t0, h_moon, &mut kinds, &mut z, &mut h_ref, &mut epochs),
            Some((vin, rp)) => {
                let bend = cross(vin, vout);
                let h = if norm(bend) > 1e-9 * norm(vin) * norm(vout) { bend } else { h_moon };
                let ds = (dot(vout, vout) + 2.0 * mu / rp).sqrt() - (dot(vin, vin) + 2.0 * mu / rp).sqrt();
                peri(NodeKind::Flyby, vin, rp, ds, leg_t0, h, &mut kinds, &mut z, &mut h_ref, &mut epochs);
            }
        }
        let tof = leg.tof_days * SECONDS_PER_DAY;
        let times = node_times(tof, set.segment_days * SECONDS_PER_DAY);
        let lb = RealBodies::new(eph, leg.departure_tdb_s, leg.tof_days + 1.0)?;
        let lf = Force { bodies: &lb, gm: Gm::DE421, moon_gravity: false };
        let y0 = [leg.r0_km[0], leg.r0_km[1], leg.r0_km[2], leg.v0_kms[0], leg.v0_kms[1], leg.v0_kms[2]];
        let ys = states_at(&lf, y0, &times, &set.tol)?;
        free_states(tof, &times, ys, &mut kinds, &mut z, &mut h_ref, &mut epochs);
        leg_t0 += tof;
    }
    // The final encounter.
    let last = &legs[legs.len() - 1];
    let mf = moon(leg_t0);
    let rp = r_capture.unwrap_or(r_min.max(R_MOON + 1000.0));
    peri(NodeKind::End, last.vinf_f_icrf_kms, rp, 0.0, leg_t0, cross(mf.r_km, mf.v_kms), &mut kinds, &mut z, &mut h_ref, &mut epochs);
    let vinf0_kms = norm(sub(legs[0].v0_kms, moon(offset).v_kms));
    let shooter = Shooter {
        real,
        t0_tdb_s: t_first,
        deploy: deploy.map(|(r, _)| r.state()),
        kinds,
        epochs,
        vinf0_kms,
        r_min_km: r_min,
        r_capture_km: r_capture,
        set: *set,
        h_ref,
        hints: Vec::new(),
        mu,
    };
    let shooter = Shooter {
        hints: shooter.segments().iter().map(|_| AtomicU64::new(0)).collect(),
        ..shooter
    };
    // Near each periapsis the massless legs pass through the Moon: the free states there start
    // on the hyperbola instead, flown with the Moon's gravity from the periapsis outward.
    for j in 0..shooter.n() {
        if matches!(shooter.kinds[j], NodeKind::Free | NodeKind::Deploy) {
            continue;
        }
        let t_p = z[j * SLOT + 9];
        for dir in [1isize, -1] {
            let mut k = j as isize + dir;
            let out = dir > 0;
            let mut from = shooter.side(&z, j, out);
            while k >= 0 && (k as usize) < shooter.n() && shooter.kinds[k as usize] == NodeKind::Free {
                let kk = k as usize;
                let te = shooter.side(&z, kk, false).t;
                if (te - t_p).abs() > near_s {
                    break;
                }
                let (y, _) = transition(&shooter.force(), from.y, from.t, te, &set.tol)?;
                z[kk * SLOT..kk * SLOT + 6].copy_from_slice(&y);
                from = shooter.side(&z, kk, true);
                k += dir;
            }
        }
    }
    Ok((shooter, z))
}

/// The patched chain `chain` (every leg re-converged, massless Moon) flown with the Moon's
/// gravity from `start_tdb_s` (see the module's notes).
pub fn shoot(eph: &Ephemeris, start_tdb_s: TdbSeconds, chain: &Patched, set: &Settings) -> Result<Shot> {
    fly_chain(eph, start_tdb_s, chain, set, None)
}

/// The patched chain `chain`, which starts at `flyby` (the release's natural first lunar
/// periapsis, [`crate::release::first_periapsis`]), flown with the Moon's gravity from the
/// release state itself: a deployment node (the fixed state, a correction manoeuvre there),
/// free states along the release's natural flight, then the chain with its first periapsis a
/// flyby entered on the natural incoming v-infinity. The manoeuvre retargets that flyby (its
/// B-plane and epoch) so that the first leg leaves it; it is costed with the flyby impulses
/// (`Shot::deploy_dv_kms`, in `total_dv_kms`).
pub fn shoot_from_release(eph: &Ephemeris, release: &Release, flyby: &FirstFlyby, chain: &Patched, set: &Settings) -> Result<Shot> {
    fly_chain(eph, flyby.tdb_s, chain, set, Some((release, flyby)))
}

/// [`shoot`] and [`shoot_from_release`]: the restoration from the patched chain with the
/// Moon's full gravity; where it finds no flyable chain, again along [`GRAVITY_RAMP`] (each
/// step restored from the one before), then the convex programming at full gravity.
fn fly_chain(eph: &Ephemeris, start_tdb_s: TdbSeconds, chain: &Patched, set: &Settings, deploy: Option<(&Release, &FirstFlyby)>) -> Result<Shot> {
    let (shooter, z) = setup(eph, start_tdb_s, chain, set, deploy, MU)?;
    let (mut status, newton, scp, restored, z, lin) = shooter.run(z)?;
    if status != Status::Infeasible {
        let shot = shooter.describe(status, newton, scp, restored, &z, &lin, false);
        if in_time_order(&shot) {
            return Ok(shot);
        }
        status = Status::Infeasible;
    }
    let arrival_kms = chain.legs.last().map_or(f64::INFINITY, |l| norm(l.vinf_f_icrf_kms));
    if arrival_kms >= RAMP_MAX_ARRIVAL_VINF_KMS {
        return Ok(shooter.describe(status, newton, scp, restored, &z, &lin, false));
    }
    let mut ramp_newton = newton;
    let (mut ramp, mut zr) = setup(eph, start_tdb_s, chain, set, deploy, GRAVITY_RAMP[0] * MU)?;
    let scales = ramp.scales();
    for &f in &GRAVITY_RAMP {
        ramp.mu = f * MU;
        match ramp.restore(zr, &scales, set.restore_iterations, &mut ramp_newton)? {
            Some((zn, _)) => zr = zn,
            None => return Ok(shooter.describe(status, newton, scp, restored, &z, &lin, false)),
        }
    }
    let (status_r, n2, scp_r, restored_r, zr, lin_r) = ramp.run(zr)?;
    let shot = ramp.describe(status_r, ramp_newton + n2, scp_r, restored_r, &zr, &lin_r, true);
    if in_time_order(&shot) {
        return Ok(shot);
    }
    Ok(shooter.describe(status, newton, scp, restored, &z, &lin, false))
}

/// A flown chain's nodes follow one another in time (a restoration may move a periapsis past
/// the next one: a leg of negative duration, no chain); the others are infeasible.
fn in_time_order(shot: &Shot) -> bool {
    shot.nodes.windows(2).all(|w| w[1].tdb_s > w[0].tdb_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chain::patched;
    use crate::leg::{Settings as LegSettings, TableLeg, tests_kernel as kernel};
    use crate::time::parse_tdb_seconds;
    use moonhop_core::Subscript;

    fn leg(name: &str, vinf: f64, dep: Subscript, theta0: f64, lat0: f64, tof: f64, vf: f64) -> TableLeg {
        TableLeg { name: name.into(), vinf_kms: vinf, departure: dep, theta0_deg: theta0, lat0_deg: lat0, tof_days: tof, vinf_f_kms: vf }
    }

    /// The Artemis I release day and the table's Coo leg from 1.2 km/s at that date's phase.
    fn coo() -> (Ephemeris, TdbSeconds, Patched) {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2022-11-16T06:47:44Z").unwrap();
        let legs = [leg("Coo", 1.2, Subscript::Outward, 86.955935, -20.49201, 77.001607, 0.778663)];
        let p = patched(&eph, t0, &legs, 100.0, &LegSettings::default()).unwrap();
        assert!(p.lost_leg.is_none(), "{:?}", p.lost_reason);
        (eph, t0, p)
    }

    /// A slow one-leg capture from the Artemis I release day (the table's BBBii leg from
    /// 0.6 km/s, arriving at 0.17 km/s after 143 d): the restoration at the Moon's full gravity
    /// stalls, the one along the ramp finds a chain that flies, its periapses real ones.
    #[test]
    fn val_a_slow_capture_flies_along_the_gravity_ramp() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2022-11-16T06:47:44Z").unwrap();
        let legs = [leg("BBBii", 0.6, Subscript::Inward, 86.95593544210803, -5.506326553697503, 143.42790233520975, 0.17182203471698645)];
        let p = patched(&eph, t0, &legs, 100.0, &LegSettings::default()).unwrap();
        assert!(p.lost_leg.is_none(), "{:?}", p.lost_reason);
        let set = Settings::default();
        // At full gravity at once: no flyable chain.
        let (sh, z) = setup(&eph, t0, &p, &set, None, MU).unwrap();
        assert_eq!(sh.run(z).unwrap().0, Status::Infeasible);
        let shot = shoot(&eph, t0, &p, &set).unwrap();
        assert_ne!(shot.status, Status::Infeasible);
        assert!(shot.gravity_ramp);
        assert!(shot.max_pos_defect_km <= set.feas_tol_km && shot.max_vel_defect_kms * VEL_ROW_S <= set.feas_tol_km);
        for (pa, node) in shot.periapses.iter().zip(shot.nodes.iter().filter(|n| n.kind != NodeKind::Free)) {
            let m = eph.geometry(node.tdb_s).unwrap().moon;
            let rho = sub([node.y_in[0], node.y_in[1], node.y_in[2]], m.r_km);
            let u = sub([node.y_in[3], node.y_in[4], node.y_in[5]], m.v_kms);
            assert!(dot(rho, u).abs() < 1e-6 * norm(rho) * norm(u));
            assert!((norm(rho) - R_MOON - pa.alt_km).abs() < 1e-6 && pa.alt_km >= 100.0 - 1e-6);
        }
        // The Moon's full gravity in the force: each segment flown again with DE421's GM meets
        // the next node.
        let real = RealBodies::new(&eph, t0, 150.0).unwrap();
        for w in shot.nodes.windows(2) {
            let lb = Shifted { inner: &real, dt: w[0].tdb_s - t0 };
            let f = Force { bodies: &lb, gm: Gm::DE421, moon_gravity: true };
            let y = states_at(&f, w[0].y_out, &[w[1].tdb_s - w[0].tdb_s], &set.tol).unwrap()[0];
            assert!(norm(sub([y[0], y[1], y[2]], [w[1].y_in[0], w[1].y_in[1], w[1].y_in[2]])) < 1e-2, "{:?}", w[0].kind);
        }
    }

    #[test]
    fn settings_refuse_segments_that_only_add_unknowns() {
        let ok = |d: f64| Settings { segment_days: d, ..Settings::default() }.validate().is_ok();
        assert!(ok(MIN_SEGMENT_DAYS) && ok(60.0) && ok(Settings::default().segment_days));
        assert!(!ok(0.49) && !ok(1e-300) && !ok(f64::NAN) && !ok(f64::INFINITY));
    }

    /// The Moon's sphere of influence is tabulated as about 66,100 km (e.g. the table of
    /// "Sphere of influence (astrodynamics)" on Wikipedia): periapses beyond it are refused.
    #[test]
    fn settings_refuse_periapses_outside_the_sphere_of_influence() {
        assert!((moon_soi_km() / 66_100.0 - 1.0).abs() < 3e-3, "{}", moon_soi_km());
        let cap = |h: f64| Settings { capture_alt_km: Some(h), ..Settings::default() }.validate().is_ok();
        let start = |h: f64| Settings { start_alt_km: h, ..Settings::default() }.validate().is_ok();
        assert!(cap(100.0) && cap(60_000.0) && start(0.0) && start(60_000.0));
        assert!(!cap(65_000.0) && !cap(1e6) && !cap(1e308) && !start(1e6) && !start(-1.0));
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let (eph, t0, p) = coo();
        let (sh, z) = setup(&eph, t0, &p, &Settings::default(), None, MU).unwrap();
        let base = sh.linearise(&z, true).unwrap();
        let sc = sh.scales();
        // The release, its first free state, the last free state and the final periapsis.
        let n = sh.n();
        let vars: Vec<usize> = [0, 1, n - 2, n - 1].iter().flat_map(|&j| j * SLOT..(j + 1) * SLOT).filter(|&i| sc[i] > 0.0).collect();
        assert!(vars.len() >= 20);
        for i in vars {
            let h = 1e-4 * sc[i].max(1e-3);
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[i] += h;
            zm[i] -= h;
            let (lp, lm) = (sh.linearise(&zp, false).unwrap(), sh.linearise(&zm, false).unwrap());
            let col: Vec<(f64, f64)> = base
                .eq
                .iter()
                .enumerate()
                .map(|(r, row)| (row.g.iter().filter(|(k, _)| *k == i).map(|(_, v)| v).sum::<f64>(), (lp.eq[r].c - lm.eq[r].c) / (2.0 * h)))
                .collect();
            let big = col.iter().map(|(a, f)| a.abs().max(f.abs())).fold(0.0, f64::max);
            assert!(big > 0.0, "unknown {i} moves no row");
            for (r, (an, fd)) in col.iter().enumerate() {
                // The release's partials come from central differences of the hyperbola
                // themselves (a few 1e-4 of the column); a wrong or missing term is O(1).
                assert!((an - fd).abs() <= 2e-3 * big + 1e-9, "unknown {i} (node {}, slot {}), row {r}: {an} vs {fd}", i / SLOT, i % SLOT);
            }
        }
    }

    #[test]
    fn val_one_leg_flies_with_gravity_from_a_100_km_release() {
        let (eph, t0, p) = coo();
        let set = Settings::default();
        let shot = shoot(&eph, t0, &p, &set).unwrap();
        assert_ne!(shot.status, Status::Infeasible);
        assert!(shot.max_pos_defect_km <= set.feas_tol_km && shot.max_vel_defect_kms * VEL_ROW_S <= set.feas_tol_km);
        let (first, last) = (&shot.periapses[0], &shot.periapses[shot.periapses.len() - 1]);
        assert_eq!((first.kind, last.kind), (NodeKind::Start, NodeKind::End));
        assert!((first.alt_km - 100.0).abs() < 1e-6 && (first.vinf_in_kms - 1.2).abs() < 1e-9);
        assert!(last.alt_km >= 100.0 - 1e-6);
        // The impulses never rise above the first flyable chain's.
        assert!(shot.total_dv_kms <= shot.restored_dv_kms + 1e-12);
        // Each periapsis is one: the velocity relative to the kernel's Moon is normal to the
        // position, at the reported altitude.
        for (pa, node) in shot.periapses.iter().zip(shot.nodes.iter().filter(|n| n.kind != NodeKind::Free)) {
            let m = eph.geometry(node.tdb_s).unwrap().moon;
            let rho = sub([node.y_in[0], node.y_in[1], node.y_in[2]], m.r_km);
            let u = sub([node.y_in[3], node.y_in[4], node.y_in[5]], m.v_kms);
            assert!(dot(rho, u).abs() < 1e-6 * norm(rho) * norm(u));
            assert!((norm(rho) - R_MOON - pa.alt_km).abs() < 1e-6);
        }
        // Nodes in time order, the trajectory starting at the release.
        assert!(shot.nodes.windows(2).all(|w| w[1].tdb_s > w[0].tdb_s));
        let tr = shot.trajectory(&eph, 4, &set.tol).unwrap();
        assert_eq!(tr[0].0, t0);
    }
}
