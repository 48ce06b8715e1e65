//! Batched propagations: many through one lane-parallel (SIMD) DOP853 loop — final states,
//! with the STM or two tangents ([`final_states_stm`], [`final_states_tangents`]), and with
//! events ([`propagate_events_many`]).
//!
//! [`final_states`] is the batched counterpart of [`crate::propagate::final_state`]: the same
//! model, the same method and tolerances, one result per entry, with each entry's errors
//! (non-finite input, step budget, step-size underflow) reported in its own slot. It runs
//! [`moonhop_ode::batch`] with [`SunEarthLanes`], the right-hand side of
//! [`crate::dynamics::SunEarth`] written lane by lane.
//!
//! Results agree with the scalar path to integration accuracy, not bit for bit (fused
//! multiply-adds, `err^(1/8)` by square roots, one division in the right-hand side instead of
//! three); use the scalar path where bit-for-bit reproducibility across machines matters
//! (a database build with `integrator = "scalar"`). On one machine they are reproducible, and
//! an entry's result does not depend on the other entries of its call.

use crate::constants::{A_SUN, MU_EARTH, MU_SUN, w_sun};
use crate::error::{CoreError, Result};
use crate::globe::Departure;
use crate::dynamics::{STM_LEN, split_stm, with_identity_stm};
use crate::propagate::Tolerances;
use moonhop_ode::Stats;
use crate::dynamics::SunEarth;
use crate::propagate::{EventConfig, EventLog, Tracker};
use moonhop_ode::batch::{Arith, BatchJob, BatchSystem, Isa, StepObserver, integrate_batch_observed, integrate_batch_with};
use moonhop_ode::{Dop853, OdeError};

/// The model of [`crate::dynamics::SunEarth`] (rotating frame, state `[x, y, vx, vy]`, km, km/s,
/// s) for lanes of states.
///
/// The same equations, with Battin's `f(q)` for the solar term:
///
/// ```text
/// q = (|rho|^2 + 2 aS x)/aS^2,  p = (1+q)^(3/2),  f = -q (3 + 3q + q^2)/(1 + p),
/// a = rho (muE/aS^3 - muE/|rho|^3) - (muS f/(aS^3 p)) (rho - rhoS) + Coriolis.
/// ```
///
/// NOTE: `muE/|rho|^3` and `muS f/(aS^3 p)` share one division (`1/(r^3 aS^3 p (1+p))`):
/// division and square root are the slowest vector instructions, and this keeps two square
/// roots and one division per evaluation. The products stay far from overflow (`r^3 aS^3 p^2
/// ~ 1e45` at 4 million km).
#[derive(Debug, Clone, Copy)]
pub struct SunEarthLanes {
    two_w: f64,
    mu_e_over_as3: f64,
    mu_s: f64,
}

impl Default for SunEarthLanes {
    fn default() -> Self {
        Self::new()
    }
}

impl SunEarthLanes {
    /// Creates the system with the constants of [`crate::constants`].
    pub fn new() -> Self {
        Self { two_w: 2.0 * w_sun(), mu_e_over_as3: MU_EARTH / (A_SUN * A_SUN * A_SUN), mu_s: MU_SUN }
    }
}

impl BatchSystem<4> for SunEarthLanes {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], s: &[[f64; L]; 4], d: &mut [[f64; L]; 4]) {
        const INV_AS2: f64 = 1.0 / (A_SUN * A_SUN);
        const AS3: f64 = A_SUN * A_SUN * A_SUN;
        for l in 0..L {
            let (x, y, vx, vy) = (s[0][l], s[1][l], s[2][l], s[3][l]);
            let r2 = M::mul_add(x, x, y * y);
            let r = r2.sqrt();
            let q = M::mul_add(2.0 * A_SUN, x, r2) * INV_AS2;
            let sq = 1.0 + q;
            let p = sq * sq.sqrt(); // (d/aS)^3
            let r3 = r2 * r;
            let den_s = AS3 * p * (1.0 + p); // aS^3 p (1 + p)
            let inv = 1.0 / (r3 * den_s);
            let mu_e_r3 = MU_EARTH * den_s * inv;
            // muS f / d^3 with f = -q (3 + q (3 + q)) / (1 + p).
            let k_s = -self.mu_s * q * M::mul_add(q, 3.0 + q, 3.0) * r3 * inv;
            let base = self.mu_e_over_as3 - mu_e_r3;
            let ax = M::mul_add(x, base, -k_s * (x + A_SUN));
            let ay = y * (base - k_s);
            d[0][l] = vx;
            d[1][l] = vy;
            d[2][l] = M::mul_add(self.two_w, vy, ax);
            d[3][l] = M::mul_add(-self.two_w, vx, ay);
        }
    }
}

/// The state and its STM ([`crate::dynamics::SunEarthStm`]: `y[4 + 4 i + j]` holds
/// `dS_i(t)/dS_j(0)`) for lanes of states: the acceleration of [`SunEarthLanes`] and the
/// gravity gradient of [`crate::dynamics::SunEarth::gravity_gradient`], with the one division
/// of [`SunEarthLanes`] serving every inverse power (`1/r^2`, `1/d^3`, `1/d^2`).
#[derive(Debug, Clone, Copy)]
pub struct SunEarthStmLanes(pub SunEarthLanes);

impl Default for SunEarthStmLanes {
    fn default() -> Self {
        Self(SunEarthLanes::new())
    }
}

impl BatchSystem<STM_LEN> for SunEarthStmLanes {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], s: &[[f64; L]; STM_LEN], d: &mut [[f64; L]; STM_LEN]) {
        let sys = &self.0;
        for l in 0..L {
            let (acc, g) = accel_gradient::<M>(sys, s[0][l], s[1][l]);
            let ds = state_rate::<M>(sys, acc, [s[2][l], s[3][l]]);
            for i in 0..4 {
                d[i][l] = ds[i];
            }
            // Column j of the STM is y[4 + j], y[8 + j], y[12 + j], y[16 + j].
            for j in 0..4 {
                let dp = column_rate::<M>(sys, g, [s[4 + j][l], s[8 + j][l], s[12 + j][l], s[16 + j][l]]);
                for i in 0..4 {
                    d[4 + 4 * i + j][l] = dp[i];
                }
            }
        }
    }
}

/// Length of a state with two tangent vectors ([`SunEarthTangentLanes`]).
pub const TANGENTS_LEN: usize = 12;

/// The state and two tangent vectors `Phi(t) u_k` (`y[4 + 4 k + i]` is component `i` of
/// tangent `k`) for lanes of states: what a corrector needs of the STM when it varies two
/// directions of the initial state only, at a little over half the work of the full STM.
#[derive(Debug, Clone, Copy)]
pub struct SunEarthTangentLanes(pub SunEarthLanes);

impl Default for SunEarthTangentLanes {
    fn default() -> Self {
        Self(SunEarthLanes::new())
    }
}

/// The acceleration and the gravity gradient (`[gxx, gxy, gyy]`, with `wS^2 I`) of one lane:
/// the equations of [`SunEarthLanes`] with the one division serving every inverse power.
#[inline(always)]
fn accel_gradient<M: Arith>(sys: &SunEarthLanes, x: f64, y: f64) -> ([f64; 2], [f64; 3]) {
    const INV_AS2: f64 = 1.0 / (A_SUN * A_SUN);
    const AS3: f64 = A_SUN * A_SUN * A_SUN;
    let r2 = M::mul_add(x, x, y * y);
    let r = r2.sqrt();
    let q = M::mul_add(2.0 * A_SUN, x, r2) * INV_AS2;
    let sq = 1.0 + q;
    let rsq = sq.sqrt();
    let p = sq * rsq; // (d/aS)^3
    let r3 = r2 * r;
    let den_s = AS3 * p * (1.0 + p);
    let inv = 1.0 / (r3 * den_s);
    let mu_e_r3 = MU_EARTH * den_s * inv;
    let k_s = -sys.mu_s * q * M::mul_add(q, 3.0 + q, 3.0) * r3 * inv; // muS f / d^3
    let inv_d3 = (1.0 + p) * r3 * inv; // 1/(aS^3 p)
    let mu_s_d3 = sys.mu_s * inv_d3;
    let inv_r2 = r * den_s * inv;
    let inv_d2 = A_SUN * rsq * inv_d3;
    let base = sys.mu_e_over_as3 - mu_e_r3;
    let dx = x + A_SUN;
    let ax = M::mul_add(x, base, -k_s * dx);
    let ay = y * (base - k_s);
    // Gravity gradient (with wS^2 I folded into `diag`), as `SunEarth::gradient_from`.
    let diag = sys.mu_e_over_as3 - k_s;
    let e3 = 3.0 * mu_e_r3 * inv_r2;
    let gs = 3.0 * mu_s_d3 * inv_d2;
    let gxx = M::mul_add(e3 * x, x, -mu_e_r3) + M::mul_add(gs * dx, dx, diag);
    let gxy = M::mul_add(e3 * x, y, gs * dx * y);
    let gyy = M::mul_add(e3 * y, y, -mu_e_r3) + M::mul_add(gs * y, y, diag);
    ([ax, ay], [gxx, gxy, gyy])
}

impl BatchSystem<TANGENTS_LEN> for SunEarthTangentLanes {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], s: &[[f64; L]; TANGENTS_LEN], d: &mut [[f64; L]; TANGENTS_LEN]) {
        let sys = &self.0;
        for l in 0..L {
            let (acc, g) = accel_gradient::<M>(sys, s[0][l], s[1][l]);
            let ds = state_rate::<M>(sys, acc, [s[2][l], s[3][l]]);
            for i in 0..4 {
                d[i][l] = ds[i];
            }
            // Tangent k is y[4 + 4k .. 8 + 4k].
            for k in 0..2 {
                let o = 4 + 4 * k;
                let dp = column_rate::<M>(sys, g, [s[o][l], s[o + 1][l], s[o + 2][l], s[o + 3][l]]);
                for i in 0..4 {
                    d[o + i][l] = dp[i];
                }
            }
        }
    }
}

/// The state's derivative `(v, a + Coriolis)` from the acceleration of [`accel_gradient`].
#[inline(always)]
fn state_rate<M: Arith>(sys: &SunEarthLanes, acc: [f64; 2], v: [f64; 2]) -> [f64; 4] {
    [v[0], v[1], M::mul_add(sys.two_w, v[1], acc[0]), M::mul_add(-sys.two_w, v[0], acc[1])]
}

/// The derivative of one variational column `p = (dr, dv)`: `(dv, G dr + 2 wS K^T dv)`, with the
/// gradient `[gxx, gxy, gyy]` of [`accel_gradient`].
#[inline(always)]
fn column_rate<M: Arith>(sys: &SunEarthLanes, g: [f64; 3], p: [f64; 4]) -> [f64; 4] {
    [
        p[2],
        p[3],
        M::mul_add(g[0], p[0], M::mul_add(g[1], p[1], sys.two_w * p[3])),
        M::mul_add(g[1], p[0], M::mul_add(g[2], p[1], -sys.two_w * p[2])),
    ]
}

/// Final `se-rot` state, the two propagated tangents `Phi(T) u_k` and the work counters.
pub type FinalStateTangents = ([f64; 4], [[f64; 4]; 2], Stats);

/// Every `se-rot` state `y0s[k]` with the two tangents `dirs[k]` (initial-state directions),
/// from 0 to `tofs_s[k]`, through the lane-parallel integrator: `Phi(T) u` without the rest of
/// the STM. Errors per entry as in [`final_states`]; each entry's numbers depend on its own
/// input only.
pub fn final_states_tangents(
    y0s: &[[f64; 4]],
    dirs: &[[[f64; 4]; 2]],
    tofs_s: &[f64],
    tol: &Tolerances,
) -> Result<Vec<Result<FinalStateTangents>>> {
    final_states_tangents_with(Isa::detect(), y0s, dirs, tofs_s, tol)
}

/// As [`final_states_tangents`] with a chosen instruction set; for tests and benchmarks.
pub fn final_states_tangents_with(
    isa: Isa,
    y0s: &[[f64; 4]],
    dirs: &[[[f64; 4]; 2]],
    tofs_s: &[f64],
    tol: &Tolerances,
) -> Result<Vec<Result<FinalStateTangents>>> {
    if dirs.len() != y0s.len() {
        return Err(CoreError::InvalidInput { name: "dirs.len", value: dirs.len() as f64, reason: "must equal the number of initial states" });
    }
    let packed: Vec<[f64; TANGENTS_LEN]> = y0s
        .iter()
        .zip(dirs)
        .map(|(y, u)| {
            let mut p = [0.0; TANGENTS_LEN];
            p[..4].copy_from_slice(y);
            p[4..8].copy_from_slice(&u[0]);
            p[8..].copy_from_slice(&u[1]);
            p
        })
        .collect();
    let jobs = jobs_for(y0s, tofs_s, tol, |k| packed[k])?;
    let done = integrate_batch_with(isa, &SunEarthTangentLanes::default(), &jobs.0, &tol.options_variational())?;
    Ok(answer(jobs.1, tofs_s, done, |(y, st)| {
        let s = [y[0], y[1], y[2], y[3]];
        let u = [[y[4], y[5], y[6], y[7]], [y[8], y[9], y[10], y[11]]];
        (s, u, st)
    }))
}

/// Final `se-rot` state, its STM and the work counters of one propagation.
pub type FinalStateStm = ([f64; 4], [[f64; 4]; 4], Stats);

/// The batched counterpart of [`crate::propagate::final_state_stm`]: every `se-rot` state
/// `y0s[k]` and its STM from 0 to `tofs_s[k]`, the STM on the steps the state needs; errors per
/// entry as in [`final_states`]. Each entry's result depends on its own input only (lanes never
/// mix), so any grouping of entries into calls gives the same numbers on one machine.
pub fn final_states_stm(y0s: &[[f64; 4]], tofs_s: &[f64], tol: &Tolerances) -> Result<Vec<Result<FinalStateStm>>> {
    final_states_stm_with(Isa::detect(), y0s, tofs_s, tol)
}

/// As [`final_states_stm`] with a chosen instruction set; for tests and benchmarks.
pub fn final_states_stm_with(
    isa: Isa,
    y0s: &[[f64; 4]],
    tofs_s: &[f64],
    tol: &Tolerances,
) -> Result<Vec<Result<FinalStateStm>>> {
    let jobs = jobs_for(y0s, tofs_s, tol, |k| with_identity_stm(&y0s[k]))?;
    let done = integrate_batch_with(isa, &SunEarthStmLanes::default(), &jobs.0, &tol.options_stm())?;
    Ok(answer(jobs.1, tofs_s, done, |(y, st)| {
        let (s, m) = split_stm(&y);
        (s, m, st)
    }))
}

/// Final `se-rot` state and work counters of one propagation.
pub type FinalState = ([f64; 4], Stats);

/// Propagates every `se-rot` state `y0s[k]` from 0 to `tofs_s[k]` (either sign) with the
/// instruction set of this CPU; returns one result per entry, in order.
///
/// Errors of the whole call: invalid tolerances, or `y0s` and `tofs_s` of different lengths.
/// Errors of one entry (the others are unaffected): a non-finite TOF or state, a step-size
/// underflow, an exhausted step budget (`tol.max_steps` per entry).
pub fn final_states(y0s: &[[f64; 4]], tofs_s: &[f64], tol: &Tolerances) -> Result<Vec<Result<FinalState>>> {
    final_states_with(Isa::detect(), y0s, tofs_s, tol)
}

/// As [`final_states`] from departures on the v-infinity globe.
pub fn final_states_from(deps: &[Departure], tofs_s: &[f64], tol: &Tolerances) -> Result<Vec<Result<FinalState>>> {
    let y0s: Vec<[f64; 4]> = deps.iter().map(Departure::state_se_rot).collect();
    final_states(&y0s, tofs_s, tol)
}

/// Entries per call of the batched integrator when work is split between threads: the chunks,
/// not the threads, decide which entries share lanes, so that results do not depend on the
/// number of threads (lanes differ from the scalar path at rounding level).
pub const CHUNK: usize = 256;

/// The index ranges of `n` entries in chunks of [`CHUNK`], in order.
pub fn chunks(n: usize) -> Vec<std::ops::Range<usize>> {
    (0..n).step_by(CHUNK).map(|a| a..(a + CHUNK).min(n)).collect()
}

/// As [`final_states_from`], each end in `eci` with its distance to the Moon (no STM).
pub fn final_eci_from(
    deps: &[Departure],
    tofs_s: &[f64],
    tol: &Tolerances,
) -> Result<Vec<Result<crate::propagate::FinalEci>>> {
    let out = final_states_from(deps, tofs_s, tol)?;
    Ok(out
        .into_iter()
        .zip(deps.iter().zip(tofs_s))
        .map(|(r, (dep, &tof_s))| r.map(|(y, stats)| crate::propagate::FinalEci::from_se_rot(dep, tof_s, &y, stats.accepted)))
        .collect())
}

/// As [`final_states`] with a chosen instruction set (one this CPU lacks falls back to
/// [`Isa::Portable`]); for tests and benchmarks.
pub fn final_states_with(
    isa: Isa,
    y0s: &[[f64; 4]],
    tofs_s: &[f64],
    tol: &Tolerances,
) -> Result<Vec<Result<FinalState>>> {
    let jobs = jobs_for(y0s, tofs_s, tol, |k| y0s[k])?;
    let done = integrate_batch_with(isa, &SunEarthLanes::new(), &jobs.0, &tol.options())?;
    Ok(answer(jobs.1, tofs_s, done, |r| r))
}

/// The jobs of a batch (entries with a non-finite TOF are answered without running) and, per
/// entry, whether it runs.
fn jobs_for<const N: usize>(
    y0s: &[[f64; 4]],
    tofs_s: &[f64],
    tol: &Tolerances,
    initial: impl Fn(usize) -> [f64; N],
) -> Result<(Vec<BatchJob<N>>, Vec<bool>)> {
    tol.validate()?;
    if y0s.len() != tofs_s.len() {
        return Err(CoreError::InvalidInput {
            name: "tofs_s.len",
            value: tofs_s.len() as f64,
            reason: "must equal the number of initial states",
        });
    }
    let mut jobs = Vec::with_capacity(y0s.len());
    let mut runs = Vec::with_capacity(y0s.len());
    for (k, &tof) in tofs_s.iter().enumerate() {
        runs.push(tof.is_finite());
        if tof.is_finite() {
            jobs.push(BatchJob { t0: 0.0, y0: initial(k), t_end: tof });
        }
    }
    Ok((jobs, runs))
}

/// One answer per entry from the results of the jobs that ran (as `final_state` answers a
/// non-finite TOF).
fn answer<const N: usize, T>(
    runs: Vec<bool>,
    tofs_s: &[f64],
    done: Vec<moonhop_ode::batch::JobResult<N>>,
    map: impl Fn(([f64; N], Stats)) -> T,
) -> Vec<Result<T>> {
    let mut done = done.into_iter();
    runs.iter()
        .zip(tofs_s)
        .map(|(&run, &tof)| {
            if run {
                done.next()
                    .map_or(Err(CoreError::InvalidInput { name: "job", value: tof, reason: "lost" }), |r| {
                        r.map(&map).map_err(CoreError::from)
                    })
            } else {
                Err(CoreError::InvalidInput { name: "tof", value: tof, reason: "must be finite" })
            }
        })
        .collect()
}

/// The batched counterpart of [`crate::propagate::propagate_events`]: every `se-rot` state
/// `y0s[k]` from 0 to `t_ends_s[k]` (> 0, the Moon placed by `theta0s_rad[k]`) through the
/// lane-parallel integrator, its events found on each accepted step by the same rules
/// (`propagate::Tracker`), located on the dense output of that step re-taken by the scalar
/// stepper ([`moonhop_ode::Dop853::replay_step`]) when a sign changes. Errors per entry.
pub fn propagate_events_many(
    y0s: &[[f64; 4]],
    theta0s_rad: &[f64],
    t_ends_s: &[f64],
    tol: &Tolerances,
    cfg: &EventConfig,
) -> Result<Vec<Result<EventLog>>> {
    if theta0s_rad.len() != y0s.len() {
        return Err(CoreError::InvalidInput { name: "theta0s.len", value: theta0s_rad.len() as f64, reason: "must equal the number of initial states" });
    }
    let (jobs, runs) = jobs_for(y0s, t_ends_s, tol, |k| y0s[k])?;
    // The trackers of the jobs that run, in job order.
    let ran: Vec<usize> = (0..y0s.len()).filter(|&k| runs[k]).collect();
    let mut obs = Events {
        trackers: ran.iter().map(|&k| Tracker::new(&y0s[k], theta0s_rad[k], cfg)).collect(),
        failed: vec![None; ran.len()],
        opts: tol.options(),
    };
    let done = integrate_batch_observed(Isa::detect(), &SunEarthLanes::new(), &jobs, &tol.options(), &mut obs)?;
    let mut logs = obs.trackers.into_iter().zip(obs.failed).zip(done).map(|((mut tr, failed), r)| {
        if let Some(e) = failed {
            return Err(CoreError::from(e));
        }
        match r {
            Ok((_, stats)) => {
                tr.log.stats = stats;
                Ok(tr.log)
            }
            Err(e @ (OdeError::StepSizeTooSmall { .. } | OdeError::NonFiniteState { .. })) => {
                if tr.broke_down() { Ok(tr.log) } else { Err(e.into()) }
            }
            Err(e) => Err(e.into()),
        }
    });
    Ok((0..y0s.len())
        .map(|k| {
            if runs[k] {
                logs.next().unwrap_or(Err(CoreError::InvalidInput { name: "job", value: k as f64, reason: "lost" }))
            } else {
                Err(CoreError::InvalidInput { name: "t_end", value: t_ends_s[k], reason: "must be finite" })
            }
        })
        .collect())
}

/// The observer of [`propagate_events_many`]: one tracker per job.
struct Events {
    trackers: Vec<Tracker>,
    failed: Vec<Option<OdeError>>,
    opts: moonhop_ode::Options<4>,
}

impl StepObserver<4> for Events {
    fn step(&mut self, job: usize, t0: f64, y0: &[f64; 4], t1: f64, y1: &[f64; 4]) -> bool {
        let mut replay: Option<Dop853<SunEarth, 4>> = None;
        let opts = self.opts;
        let dense = |t: f64| -> std::result::Result<[f64; 4], OdeError> {
            if t == t1 {
                return Ok(*y1);
            }
            if t == t0 {
                return Ok(*y0);
            }
            if replay.is_none() {
                replay = Some(Dop853::replay_step(SunEarth::new(), t0, *y0, t1, opts)?);
            }
            replay.as_mut().map_or(Ok(*y1), |r| r.dense(t))
        };
        match self.trackers[job].step(t0, y0, t1, y1, dense) {
            Ok(impact) => !impact,
            Err(e) => {
                self.failed[job] = Some(e);
                false
            }
        }
    }
}
