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

use crate::error::{CoreError, Result};
use crate::globe::Departure;
use crate::dynamics::{split_stm, with_identity_stm};
use crate::propagate::{Tolerances, check_tof_s};
use moonhop_ode::Stats;
use crate::propagate::{EventConfig, EventLog, Tracker};
use moonhop_ode::batch::{BatchJob, Isa, StepObserver, integrate_batch_observed, integrate_batch_with};
use moonhop_ode::OdeError;
pub use crate::lanes::{SunEarthLanes, SunEarthStmLanes};
use crate::sundman::{self, REG_LEN, REG_TANGENTS_LEN, StopAt, SundmanLanes, SundmanTangentLanes};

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
