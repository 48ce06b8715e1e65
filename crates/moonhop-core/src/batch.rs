//! Batched propagations: many through one lane-parallel (SIMD) DOP853 loop — final states,
//! with the STM or two tangents ([`final_states_stm`], [`final_states_tangents`]), and with
//! events ([`propagate_events_many`]).
//!
//! [`final_states_tangents`] and [`propagate_events_many`], the build's propagations, run in the
//! regularised time of [`crate::sundman`]; the others in physical time.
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
use crate::propagate::{Tolerances, check_tof_s};
use moonhop_ode::Stats;
use crate::propagate::{EventConfig, EventLog, Tracker};
use moonhop_ode::batch::{Arith, BatchJob, BatchSystem, Isa, StepObserver, integrate_batch_observed, integrate_batch_with};
use moonhop_ode::OdeError;
use crate::sundman::{self, REG_LEN, REG_TANGENTS_LEN, StopAt, SundmanLanes, SundmanTangentLanes};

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
        for l in 0..L {
            let (acc, _) = accel::<M>(self, s[0][l], s[1][l]);
            let ds = state_rate::<M>(self, acc, [s[2][l], s[3][l]]);
            for i in 0..4 {
                d[i][l] = ds[i];
            }
        }
    }
}

/// The terms of one lane's acceleration that its gradient reuses: `|rho|`, `sqrt(1 + q)`,
/// `p = (d/aS)^3`, `|rho|^3`, `aS^3 p (1 + p)`, the one division, `muE/|rho|^3`, `muS f / d^3`
/// and the acceleration itself (without the Coriolis terms).
struct Terms {
    r: f64,
    rsq: f64,
    p: f64,
    r3: f64,
    den_s: f64,
    inv: f64,
    mu_e_r3: f64,
    k_s: f64,
    acc: [f64; 2],
}

#[inline(always)]
fn terms<M: Arith>(sys: &SunEarthLanes, x: f64, y: f64) -> Terms {
    const INV_AS2: f64 = 1.0 / (A_SUN * A_SUN);
    const AS3: f64 = A_SUN * A_SUN * A_SUN;
    let r2 = M::mul_add(x, x, y * y);
    let r = r2.sqrt();
    let q = M::mul_add(2.0 * A_SUN, x, r2) * INV_AS2;
    let sq = 1.0 + q;
    let rsq = sq.sqrt();
    let p = sq * rsq; // (d/aS)^3
    let r3 = r2 * r;
    let den_s = AS3 * p * (1.0 + p); // aS^3 p (1 + p)
    let inv = 1.0 / (r3 * den_s);
    let mu_e_r3 = MU_EARTH * den_s * inv;
    // muS f / d^3 with f = -q (3 + q (3 + q)) / (1 + p).
    let k_s = -sys.mu_s * q * M::mul_add(q, 3.0 + q, 3.0) * r3 * inv;
    let base = sys.mu_e_over_as3 - mu_e_r3;
    let acc = [M::mul_add(x, base, -k_s * (x + A_SUN)), y * (base - k_s)];
    Terms { r, rsq, p, r3, den_s, inv, mu_e_r3, k_s, acc }
}

/// The gravitational acceleration of one lane (without the Coriolis terms) and `|rho|`.
#[inline(always)]
pub(crate) fn accel<M: Arith>(sys: &SunEarthLanes, x: f64, y: f64) -> ([f64; 2], f64) {
    let t = terms::<M>(sys, x, y);
    (t.acc, t.r)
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
            let (acc, g, _) = accel_gradient::<M>(sys, s[0][l], s[1][l]);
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

/// The acceleration, the gravity gradient (`[gxx, gxy, gyy]`, with `wS^2 I`) and `|rho|` of one
/// lane: the equations of [`SunEarthLanes`] with the one division serving every inverse power.
#[inline(always)]
pub(crate) fn accel_gradient<M: Arith>(sys: &SunEarthLanes, x: f64, y: f64) -> ([f64; 2], [f64; 3], f64) {
    let Terms { r, rsq, p, r3, den_s, inv, mu_e_r3, k_s, acc } = terms::<M>(sys, x, y);
    let inv_d3 = (1.0 + p) * r3 * inv; // 1/(aS^3 p)
    let mu_s_d3 = sys.mu_s * inv_d3;
    let inv_r2 = r * den_s * inv;
    let inv_d2 = A_SUN * rsq * inv_d3;
    let dx = x + A_SUN;
    // Gravity gradient (with wS^2 I folded into `diag`), as `SunEarth::gradient_from`.
    let diag = sys.mu_e_over_as3 - k_s;
    let e3 = 3.0 * mu_e_r3 * inv_r2;
    let gs = 3.0 * mu_s_d3 * inv_d2;
    let gxx = M::mul_add(e3 * x, x, -mu_e_r3) + M::mul_add(gs * dx, dx, diag);
    let gxy = M::mul_add(e3 * x, y, gs * dx * y);
    let gyy = M::mul_add(e3 * y, y, -mu_e_r3) + M::mul_add(gs * y, y, diag);
    (acc, [gxx, gxy, gyy], r)
}

/// The state's derivative `(v, a + Coriolis)` from the acceleration of [`accel_gradient`].
#[inline(always)]
pub(crate) fn state_rate<M: Arith>(sys: &SunEarthLanes, acc: [f64; 2], v: [f64; 2]) -> [f64; 4] {
    [v[0], v[1], M::mul_add(sys.two_w, v[1], acc[0]), M::mul_add(-sys.two_w, v[0], acc[1])]
}

/// The derivative of one variational column `p = (dr, dv)`: `(dv, G dr + 2 wS K^T dv)`, with the
/// gradient `[gxx, gxy, gyy]` of [`accel_gradient`].
#[inline(always)]
pub(crate) fn column_rate<M: Arith>(sys: &SunEarthLanes, g: [f64; 3], p: [f64; 4]) -> [f64; 4] {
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
/// from 0 to `tofs_s[k]`, through the lane-parallel integrator in the regularised time of
/// [`crate::sundman`] ([`SundmanTangentLanes`]): `Phi(T) u` without the rest of the STM. Errors
/// per entry as in [`final_states`]; each entry's numbers depend on its own input only.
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
    // In the regularised time of `crate::sundman`: about half the steps of physical time.
    let (mut jobs, runs) = jobs_for(y0s, tofs_s, tol, |k| sundman::initial::<REG_TANGENTS_LEN>(&y0s[k], &dirs[k]))?;
    let ends = sundman::bound(&mut jobs);
    let opts = sundman::options::<REG_TANGENTS_LEN>(tol);
    let mut stop = StopAt::new(&ends);
    let done = integrate_batch_observed(isa, &SundmanTangentLanes::default(), &jobs, &opts, &mut stop)?;
    let done = sundman::finish(SundmanTangentLanes::default(), done, stop, &ends, &opts);
    Ok(answer(runs, tofs_s, done, |(y, st)| {
        let s = [y[0], y[1], y[2], y[3]];
        let u = [sundman::at_fixed_time(&s, &y[5..10]), sundman::at_fixed_time(&s, &y[10..15])];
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
/// Errors of one entry (the others are unaffected): a TOF that is not finite or longer than
/// [`crate::propagate::MAX_TOF_S`], a non-finite state, a step-size underflow, an exhausted
/// step budget (`tol.max_steps` per entry).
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

/// The jobs of a batch (entries with a TOF that [`check_tof_s`] refuses, non-finite or longer
/// than `MAX_TOF_S`, are answered without running) and, per entry, whether it runs.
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
        let run = check_tof_s(tof).is_ok();
        runs.push(run);
        if run {
            jobs.push(BatchJob { t0: 0.0, y0: initial(k), t_end: tof });
        }
    }
    Ok((jobs, runs))
}

/// One answer per entry from the results of the jobs that ran (an entry that did not run gets
/// the error of [`check_tof_s`], as `final_state` answers its TOF).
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
                // Refused by `check_tof_s` in `jobs_for`.
                Err(check_tof_s(tof).err().unwrap_or(CoreError::InvalidInput { name: "job", value: tof, reason: "lost" }))
            }
        })
        .collect()
}

/// The batched counterpart of [`crate::propagate::propagate_events`]: every `se-rot` state
/// `y0s[k]` from 0 to `t_ends_s[k]` (> 0 and at most [`crate::propagate::MAX_TOF_S`], the Moon
/// placed by `theta0s_rad[k]`) through the lane-parallel integrator, its events found on each
/// accepted step by the same rules (`propagate::Tracker`), located on the dense output of that
/// step re-taken by the scalar stepper ([`moonhop_ode::Dop853::replay_step`]) when a sign
/// changes. Errors per entry.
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
    // In the regularised time of `crate::sundman`, each job stopped by its tracker at its end.
    // An end time that is not positive is answered like a non-finite one, without running.
    let given = t_ends_s;
    let t_ends_s: Vec<f64> = given.iter().map(|&t| if t > 0.0 { t } else { f64::NAN }).collect();
    let (mut jobs, runs) = jobs_for(y0s, &t_ends_s, tol, |k| sundman::initial::<REG_LEN>(&y0s[k], &[]))?;
    let ends = sundman::bound(&mut jobs);
    // The trackers of the jobs that run, in job order.
    let ran: Vec<usize> = (0..y0s.len()).filter(|&k| runs[k]).collect();
    let mut obs = Events {
        trackers: ran.iter().map(|&k| Tracker::new(&y0s[k], theta0s_rad[k], cfg)).collect(),
        failed: vec![None; ran.len()],
        ended: vec![false; ran.len()],
        t_ends_s: &ends,
        opts: sundman::options(tol),
    };
    let opts = obs.opts;
    let done = integrate_batch_observed(Isa::detect(), &SundmanLanes::default(), &jobs, &opts, &mut obs)?;
    let failed: Vec<Option<OdeError>> = obs.failed.into_iter().zip(&obs.ended).zip(&done).map(|((f, &ended), r)| {
        // A job the integrator finished without its tracker ending it never reached its end.
        f.or_else(|| match r {
            Ok((y, _)) if !ended => Some(OdeError::MaxStepsExceeded { t: y[4], max_steps: tol.max_steps }),
            _ => None,
        })
    }).collect();
    let mut logs = obs.trackers.into_iter().zip(failed).zip(done).map(|((mut tr, failed), r)| {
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
            } else if given[k] > 0.0 {
                Err(check_tof_s(given[k]).err().unwrap_or(CoreError::InvalidInput { name: "job", value: k as f64, reason: "lost" }))
            } else {
                Err(CoreError::InvalidInput { name: "t_end", value: given[k], reason: "must be finite and positive" })
            }
        })
        .collect())
}

/// The observer of [`propagate_events_many`]: one tracker per job, fed the physical time and
/// state of each regularised step, the last one cut at the job's end time.
struct Events<'a> {
    trackers: Vec<Tracker>,
    failed: Vec<Option<OdeError>>,
    ended: Vec<bool>,
    t_ends_s: &'a [f64],
    opts: moonhop_ode::Options<REG_LEN>,
}

impl StepObserver<REG_LEN> for Events<'_> {
    fn step(&mut self, job: usize, s0: f64, y0: &[f64; REG_LEN], s1: f64, y1: &[f64; REG_LEN]) -> bool {
        let state = |y: &[f64; REG_LEN]| [y[0], y[1], y[2], y[3]];
        let t_end = self.t_ends_s[job];
        let passed = y1[4] >= t_end;
        let crossing = (s0, *y0, s1, *y1);
        let opts = self.opts;
        let mut replay: Option<sundman::Replayed<SundmanLanes, REG_LEN>> = None;
        let mut outcome = || -> std::result::Result<bool, OdeError> {
            let first = (s0, y0[4], state(y0));
            // The step, cut at the end time when it passes it.
            let last = if passed {
                let r = replay.insert(sundman::Replayed::new(SundmanLanes::default(), &crossing, opts)?);
                let (s, y) = r.at_time(t_end)?;
                (s, t_end, state(&y))
            } else {
                (s1, y1[4], state(y1))
            };
            self.trackers[job].step((first.0, first.1, &first.2), (last.0, last.1, &last.2), |s| {
                if s == last.0 {
                    return Ok((last.1, last.2));
                }
                if s == first.0 {
                    return Ok((first.1, first.2));
                }
                if replay.is_none() {
                    replay = Some(sundman::Replayed::new(SundmanLanes::default(), &crossing, opts)?);
                }
                let y = replay.as_mut().map_or(Ok(*y1), |r| r.dense(s))?;
                Ok((y[4], state(&y)))
            })
        };
        let outcome = outcome();
        match outcome {
            Ok(impact) => {
                self.ended[job] = impact || passed;
                !self.ended[job]
            }
            Err(e) => {
                self.failed[job] = Some(e);
                false
            }
        }
    }
}
