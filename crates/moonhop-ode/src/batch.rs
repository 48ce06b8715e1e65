//! Batched DOP853: many independent integrations through one lane-parallel loop.
//!
//! [`integrate_batch`] runs a list of jobs (each its own `t0`, `y0`, `t_end`) through `L` lanes
//! held as structure-of-arrays (`y[i][l]` is component `i` of lane `l`). Every lane has its own
//! time, step size, error test and accept/reject decision, so lanes never wait for each other's
//! step size; a lane that finishes (or fails) is refilled with the next job at the start of the
//! following round. Everything per lane is elementwise, so the stages, the error norm and the
//! step-size controller are loops over lanes that the compiler turns into SIMD instructions.
//!
//! The method is the one of [`crate::Dop853`] (Hairer's 8(5,3) pair, his error estimator,
//! controller and starting-step heuristic), with two differences that change results at the
//! rounding level only: `err^(1/8)` is evaluated as three square roots instead of `powf`, and
//! fused multiply-adds are used where the CPU has them. The sequential [`crate::Dop853`] is not
//! touched by this module and stays bit-for-bit reproducible.
//!
//! NOTE: the instruction set is chosen at run time ([`Isa::detect`]): AVX-512, AVX2 + FMA, or a
//! portable build of the same loops. Results agree to rounding between instruction sets (the
//! FMA paths round differently from the portable one) and are deterministic on one machine; no
//! `-C target-cpu` flag is needed.

// Lane loops index several arrays by the lane number: clearer than zips of zips, and the shape
// the vectoriser handles best. `!(x > y)` is kept where NaN must take the `else` branch.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use crate::dop853::{Options, Stats};
use crate::dop853_tableau::{A, B, C, E3, E5, STAGES};
use crate::error::{OdeError, Result};

/// Multiply-add flavour used inside the lane loops: fused where the CPU has FMA, plain otherwise
/// (a software `mul_add` would be far slower than a multiply and an add).
pub trait Arith {
    /// Returns `a * b + c`.
    fn mul_add(a: f64, b: f64, c: f64) -> f64;
}

/// `a * b + c` with one rounding (hardware FMA).
#[derive(Debug, Clone, Copy)]
pub struct Fused;
/// `a * b + c` as a multiply and an add (two roundings).
#[derive(Debug, Clone, Copy)]
pub struct Unfused;

impl Arith for Fused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

impl Arith for Unfused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// A first-order system `y' = f(t, y)` of dimension `N`, evaluated for `L` lanes at once.
///
/// Implementations should be `#[inline(always)]` loops over lanes without branches, so that
/// they are compiled with the instruction set of the caller.
pub trait BatchSystem<const N: usize> {
    /// Writes `f(t[l], y[.][l])` into `dydt[.][l]` for every lane `l`.
    fn rhs_lanes<M: Arith, const L: usize>(&self, t: &[f64; L], y: &[[f64; L]; N], dydt: &mut [[f64; L]; N]);
}

/// Sees every accepted step of every job of a batch (for event detection on the steps of the
/// lane-parallel loop).
pub trait StepObserver<const N: usize> {
    /// Job `job` stepped from `(t0, y0)` to `(t1, y1)`; return `false` to stop it there (its
    /// result is then `y1`).
    fn step(&mut self, job: usize, t0: f64, y0: &[f64; N], t1: f64, y1: &[f64; N]) -> bool;
}

/// The observer that sees nothing (compiled away).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl<const N: usize> StepObserver<N> for NoObserver {
    #[inline(always)]
    fn step(&mut self, _job: usize, _t0: f64, _y0: &[f64; N], _t1: f64, _y1: &[f64; N]) -> bool {
        true
    }
}

/// One integration of a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchJob<const N: usize> {
    /// Start time.
    pub t0: f64,
    /// Initial state.
    pub y0: [f64; N],
    /// End time (before or after `t0`).
    pub t_end: f64,
}

/// Instruction set of the lane loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Baseline instructions of the build target, no FMA.
    Portable,
    /// AVX2 with FMA (x86-64).
    Avx2Fma,
    /// AVX-512F/DQ/VL with FMA (x86-64).
    Avx512,
}

impl Isa {
    /// The best instruction set of this CPU.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Self::Avx2Fma;
            }
        }
        Self::Portable
    }

    /// True when this CPU can run the instruction set.
    pub fn is_available(self) -> bool {
        match self {
            Self::Portable => true,
            Self::Avx2Fma => matches!(Self::detect(), Self::Avx2Fma | Self::Avx512),
            Self::Avx512 => Self::detect() == Self::Avx512,
        }
    }

    /// Number of lanes the loops of this instruction set run on large batches (batches with
    /// fewer jobs run narrower loops).
    pub fn lanes(self) -> usize {
        match self {
            Self::Avx512 => LANES_AVX512,
            _ => LANES,
        }
    }

    /// Short lower-case name (`portable`, `avx2`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Portable => "portable",
            Self::Avx2Fma => "avx2",
            Self::Avx512 => "avx512",
        }
    }
}

/// Lanes of the AVX-512 loops (sixteen `f64`: two registers; measured faster than one on
/// transfers (a) and (b) of the benchmarks, the independent lanes hide the latency of square
/// roots and divisions).
pub const LANES_AVX512: usize = 16;
/// Lanes of the AVX2 and portable loops (eight `f64`: two AVX2 registers; four lanes were ~1.6x
/// slower, sixteen no faster).
pub const LANES: usize = 8;

/// Outcome of one job: the final state and the work counters, or the error that stopped it.
pub type JobResult<const N: usize> = Result<([f64; N], Stats)>;

/// Integrates every job with the instruction set of this CPU; returns one result per job, in
/// order. The options are shared by all jobs and checked once (`Err` for invalid options).
///
/// Each job's result is what [`crate::integrate`] would return for it, to within the
/// integration tolerance: the same errors (non-finite state or time span, step-size underflow,
/// step budget) are reported per job and do not affect the other jobs.
pub fn integrate_batch<S: BatchSystem<N>, const N: usize>(
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
) -> Result<Vec<JobResult<N>>> {
    integrate_batch_with(Isa::detect(), sys, jobs, opts)
}

/// As [`integrate_batch`] with a chosen instruction set; one this CPU lacks falls back to
/// [`Isa::Portable`].
pub fn integrate_batch_with<S: BatchSystem<N>, const N: usize>(
    isa: Isa,
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
) -> Result<Vec<JobResult<N>>> {
    integrate_batch_observed(isa, sys, jobs, opts, &mut NoObserver)
}

/// As [`integrate_batch_with`], showing every accepted step to `obs` (which may stop a job).
pub fn integrate_batch_observed<S: BatchSystem<N>, O: StepObserver<N>, const N: usize>(
    isa: Isa,
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
    obs: &mut O,
) -> Result<Vec<JobResult<N>>> {
    opts.validate()?;
    let isa = if isa.is_available() { isa } else { Isa::Portable };
    // Fewer jobs than lanes would leave most lanes idle: narrower loops for small batches.
    // Per-lane arithmetic is elementwise, so the lane count does not change any result.
    let n = jobs.len();
    let out = match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `is_available` checked that the CPU has these features.
        Isa::Avx512 => unsafe {
            if n >= LANES_AVX512 {
                run_avx512::<S, O, N, LANES_AVX512>(sys, jobs, opts, obs)
            } else if n >= LANES {
                run_avx512::<S, O, N, LANES>(sys, jobs, opts, obs)
            } else {
                run_avx512::<S, O, N, NARROW_LANES>(sys, jobs, opts, obs)
            }
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2Fma => unsafe {
            if n >= LANES {
                run_avx2::<S, O, N, LANES>(sys, jobs, opts, obs)
            } else {
                run_avx2::<S, O, N, NARROW_LANES>(sys, jobs, opts, obs)
            }
        },
        _ => {
            if n >= LANES {
                run::<S, O, N, LANES, Unfused>(sys, jobs, opts, obs)
            } else {
                run::<S, O, N, NARROW_LANES, Unfused>(sys, jobs, opts, obs)
            }
        }
    };
    Ok(out)
}

/// Lanes of the loops for batches smaller than [`LANES`].
const NARROW_LANES: usize = 4;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn run_avx512<S: BatchSystem<N>, O: StepObserver<N>, const N: usize, const L: usize>(
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
    obs: &mut O,
) -> Vec<JobResult<N>> {
    run::<S, O, N, L, Fused>(sys, jobs, opts, obs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2<S: BatchSystem<N>, O: StepObserver<N>, const N: usize, const L: usize>(
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
    obs: &mut O,
) -> Vec<JobResult<N>> {
    run::<S, O, N, L, Fused>(sys, jobs, opts, obs)
}

// Step-size controller constants of dop853.f (as in `dop853.rs`).
const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.333;
const FAC_MAX: f64 = 6.0;

/// `x^(1/8)` for `x >= 0` as three square roots (vectorisable, unlike `powf`).
#[inline(always)]
fn root8(x: f64) -> f64 {
    x.sqrt().sqrt().sqrt()
}

/// The lanes and their bookkeeping.
struct Lanes<const N: usize, const L: usize> {
    t: [f64; L],
    t_end: [f64; L],
    dir: [f64; L],
    h: [f64; L],
    y: [[f64; L]; N],
    f: [[f64; L]; N],
    last_rejected: [bool; L],
    active: [bool; L],
    job: [usize; L],
    stats: [Stats; L],
}

#[inline(always)]
fn run<S: BatchSystem<N>, O: StepObserver<N>, const N: usize, const L: usize, M: Arith>(
    sys: &S,
    jobs: &[BatchJob<N>],
    opts: &Options<N>,
    obs: &mut O,
) -> Vec<JobResult<N>> {
    let mut results: Vec<Option<JobResult<N>>> = vec![None; jobs.len()];
    let mut next_job = 0usize;
    let mut ln = Lanes::<N, L> {
        t: [0.0; L],
        t_end: [0.0; L],
        dir: [1.0; L],
        h: [0.0; L],
        y: [[0.0; L]; N],
        f: [[0.0; L]; N],
        last_rejected: [false; L],
        active: [false; L],
        job: [usize::MAX; L],
        stats: [Stats::default(); L],
    };
    // Work arrays of one step.
    let mut k = [[[0.0; L]; N]; STAGES + 1];
    let mut ys = [[0.0; L]; N];
    let mut ts = [0.0; L];
    let mut hs = [0.0; L];
    let mut last = [false; L];
    let mut hmin = [0.0; L];
    let n_err = opts.n_err;
    let inv_n_err = 1.0 / n_err as f64;

    loop {
        // ---- refill idle lanes ----
        let mut fresh = [false; L];
        let mut any_fresh = false;
        for l in 0..L {
            if ln.active[l] {
                continue;
            }
            while next_job < jobs.len() {
                let j = next_job;
                next_job += 1;
                let job = &jobs[j];
                if !(job.t0.is_finite() && job.t_end.is_finite()) {
                    results[j] = Some(Err(OdeError::InvalidTimeSpan { t0: job.t0, t_end: job.t_end }));
                    continue;
                }
                if let Some((index, &value)) = job.y0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                    results[j] = Some(Err(OdeError::NonFiniteInitialState { index, value }));
                    continue;
                }
                ln.t[l] = job.t0;
                ln.t_end[l] = job.t_end;
                ln.dir[l] = if job.t_end >= job.t0 { 1.0 } else { -1.0 };
                for i in 0..N {
                    ln.y[i][l] = job.y0[i];
                }
                ln.last_rejected[l] = false;
                ln.active[l] = true;
                ln.job[l] = j;
                ln.stats[l] = Stats { rhs_evals: 1, ..Stats::default() };
                fresh[l] = true;
                any_fresh = true;
                break;
            }
        }
        if !ln.active.iter().any(|&a| a) {
            break;
        }
        // Idle lanes copy an active lane's state so that they compute harmless finite values.
        let src = ln.active.iter().position(|&a| a).unwrap_or(0);
        for l in 0..L {
            if !ln.active[l] {
                ln.t[l] = ln.t[src];
                ln.t_end[l] = ln.t[src];
                for i in 0..N {
                    ln.y[i][l] = ln.y[i][src];
                }
            }
        }
        if any_fresh {
            start_lanes::<S, N, L, M>(sys, opts, &mut ln, &fresh, &mut results);
            continue; // a fresh lane may have failed or finished at once: refill again
        }

        // ---- trial step per lane, budget and underflow checks ----
        let mut retired = false;
        for l in 0..L {
            let t = ln.t[l];
            hmin[l] = 16.0 * f64::EPSILON * t.abs().max(f64::MIN_POSITIVE.sqrt());
            let remaining = ln.t_end[l] - t;
            let mut h = ln.h[l];
            let is_last = (h - remaining) * ln.dir[l] >= 0.0 || (remaining - h).abs() <= hmin[l];
            if is_last {
                h = remaining;
            }
            last[l] = is_last;
            hs[l] = if ln.active[l] { h } else { 0.0 };
        }
        for l in 0..L {
            if !ln.active[l] {
                continue;
            }
            let st = ln.stats[l];
            let t = ln.t[l];
            if st.accepted + st.rejected >= opts.max_steps {
                retire(&mut ln, l, &mut results, Err(OdeError::MaxStepsExceeded { t, max_steps: opts.max_steps }));
                retired = true;
            } else if hs[l].abs() < hmin[l] && !last[l] {
                retire(&mut ln, l, &mut results, Err(OdeError::StepSizeTooSmall { t, h: hs[l] }));
                retired = true;
            }
        }
        if retired {
            continue;
        }

        // ---- one trial step on every lane ----
        k[0] = ln.f;
        for s in 1..STAGES {
            let row = &A[s];
            for i in 0..N {
                let mut acc = [0.0; L];
                for (j, &a) in row.iter().enumerate().take(s) {
                    if a != 0.0 {
                        for l in 0..L {
                            acc[l] = M::mul_add(a, k[j][i][l], acc[l]);
                        }
                    }
                }
                for l in 0..L {
                    ys[i][l] = M::mul_add(hs[l], acc[l], ln.y[i][l]);
                }
            }
            for l in 0..L {
                ts[l] = M::mul_add(C[s], hs[l], ln.t[l]);
            }
            let (_, rest) = k.split_at_mut(s);
            sys.rhs_lanes::<M, L>(&ts, &ys, &mut rest[0]);
        }
        let mut y_new = [[0.0; L]; N];
        for i in 0..N {
            let mut acc = [0.0; L];
            for (j, &b) in B.iter().enumerate() {
                if b != 0.0 {
                    for l in 0..L {
                        acc[l] = M::mul_add(b, k[j][i][l], acc[l]);
                    }
                }
            }
            for l in 0..L {
                y_new[i][l] = M::mul_add(hs[l], acc[l], ln.y[i][l]);
            }
        }
        for l in 0..L {
            ts[l] = ln.t[l] + hs[l];
        }
        let (_, rest) = k.split_at_mut(STAGES);
        sys.rhs_lanes::<M, L>(&ts, &y_new, &mut rest[0]);

        // ---- error norm (Hairer's combination of the 5th- and 3rd-order estimates) ----
        let mut err5 = [0.0; L];
        let mut err3 = [0.0; L];
        let mut finite = [true; L];
        for i in 0..n_err.min(N) {
            let mut e5 = [0.0; L];
            let mut e3 = [0.0; L];
            for j in 0..=STAGES {
                if E5[j] != 0.0 {
                    for l in 0..L {
                        e5[l] = M::mul_add(E5[j], k[j][i][l], e5[l]);
                    }
                }
                if E3[j] != 0.0 {
                    for l in 0..L {
                        e3[l] = M::mul_add(E3[j], k[j][i][l], e3[l]);
                    }
                }
            }
            for l in 0..L {
                let sk = M::mul_add(opts.rtol, ln.y[i][l].abs().max(y_new[i][l].abs()), opts.atol[i]);
                let inv = 1.0 / sk;
                let a5 = e5[l] * inv;
                let a3 = e3[l] * inv;
                err5[l] = M::mul_add(a5, a5, err5[l]);
                err3[l] = M::mul_add(a3, a3, err3[l]);
            }
        }
        for i in 0..N {
            for l in 0..L {
                finite[l] &= y_new[i][l].is_finite();
            }
        }
        let mut err = [0.0; L];
        for l in 0..L {
            let mut deno = M::mul_add(0.01, err3[l], err5[l]);
            if deno <= 0.0 {
                deno = 1.0;
            }
            err[l] = hs[l].abs() * err5[l] * (inv_n_err / deno).sqrt();
            finite[l] &= err[l].is_finite();
        }

        // ---- accept or reject, per lane ----
        let mut any_done = false;
        let mut done = [false; L];
        for l in 0..L {
            if !ln.active[l] {
                continue;
            }
            let h = hs[l];
            let dir = ln.dir[l];
            if finite[l] && err[l] <= 1.0 {
                let fac11 = root8(err[l]);
                let fac = (fac11 / SAFETY).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
                let mut h_new = h / fac;
                if ln.last_rejected[l] {
                    h_new = dir * h_new.abs().min(h.abs());
                }
                h_new = dir * h_new.abs().min(opts.h_max);
                let t_old = ln.t[l];
                let y_old: [f64; N] = std::array::from_fn(|i| ln.y[i][l]);
                ln.t[l] = if last[l] { ln.t_end[l] } else { ln.t[l] + h };
                for i in 0..N {
                    ln.y[i][l] = y_new[i][l];
                    ln.f[i][l] = k[STAGES][i][l];
                }
                let y1: [f64; N] = std::array::from_fn(|i| ln.y[i][l]);
                if !obs.step(ln.job[l], t_old, &y_old, ln.t[l], &y1) {
                    last[l] = true; // stopped by the observer: done with this state
                }
                ln.last_rejected[l] = false;
                ln.stats[l].accepted += 1;
                ln.stats[l].rhs_evals += STAGES;
                if !last[l] || h_new.abs() > ln.h[l].abs() {
                    ln.h[l] = h_new;
                }
                if last[l] {
                    done[l] = true;
                    any_done = true;
                }
            } else {
                ln.stats[l].rejected += 1;
                ln.stats[l].rhs_evals += STAGES;
                ln.last_rejected[l] = true;
                if !finite[l] {
                    if h.abs() * 0.25 < hmin[l] {
                        ln.h[l] = f64::NAN; // marks the failure below
                        done[l] = true;
                        any_done = true;
                    } else {
                        ln.h[l] = 0.25 * h;
                    }
                } else {
                    let fac11 = root8(err[l]);
                    ln.h[l] = h / (fac11 / SAFETY).min(1.0 / FAC_MIN);
                    if ln.h[l].abs() < hmin[l] {
                        done[l] = true;
                        any_done = true;
                    }
                }
            }
        }
        if any_done {
            for l in 0..L {
                if !done[l] {
                    continue;
                }
                let res = if ln.last_rejected[l] {
                    if ln.h[l].is_nan() {
                        Err(OdeError::NonFiniteState { t: ln.t[l] })
                    } else {
                        Err(OdeError::StepSizeTooSmall { t: ln.t[l], h: ln.h[l] })
                    }
                } else {
                    Ok((std::array::from_fn(|i| ln.y[i][l]), ln.stats[l]))
                };
                retire(&mut ln, l, &mut results, res);
            }
        }
    }
    results.into_iter().map(|r| r.unwrap_or(Err(OdeError::InvalidOption { name: "job", value: f64::NAN }))).collect()
}

#[inline(always)]
fn retire<const N: usize, const L: usize>(
    ln: &mut Lanes<N, L>,
    l: usize,
    results: &mut [Option<JobResult<N>>],
    res: JobResult<N>,
) {
    results[ln.job[l]] = Some(res);
    ln.active[l] = false;
}

/// Evaluates `f(t0, y0)` and the first trial step on the fresh lanes (Hairer's heuristic, as
/// in `Dop853::initial_step`), retiring lanes whose derivative is not finite or whose span is
/// empty.
#[inline(always)]
fn start_lanes<S: BatchSystem<N>, const N: usize, const L: usize, M: Arith>(
    sys: &S,
    opts: &Options<N>,
    ln: &mut Lanes<N, L>,
    fresh: &[bool; L],
    results: &mut [Option<JobResult<N>>],
) {
    let mut f0 = [[0.0; L]; N];
    sys.rhs_lanes::<M, L>(&ln.t, &ln.y, &mut f0);
    let m = opts.n_err.min(N);
    let mut d0 = [0.0; L];
    let mut d1 = [0.0; L];
    let mut sk = [[0.0; L]; N];
    for i in 0..m {
        for l in 0..L {
            sk[i][l] = opts.atol[i] + opts.rtol * ln.y[i][l].abs();
            d0[l] += (ln.y[i][l] / sk[i][l]).powi(2);
            d1[l] += (f0[i][l] / sk[i][l]).powi(2);
        }
    }
    let mut h0 = [0.0; L];
    let mut y1 = [[0.0; L]; N];
    let mut t1 = [0.0; L];
    for l in 0..L {
        let (a, b) = ((d0[l] / m as f64).sqrt(), (d1[l] / m as f64).sqrt());
        d0[l] = a;
        d1[l] = b;
        let mut h = if a < 1e-10 || b < 1e-10 { 1e-6 } else { 0.01 * a / b };
        h = h.min(opts.h_max).min((ln.t_end[l] - ln.t[l]).abs());
        h0[l] = h;
        t1[l] = ln.t[l] + ln.dir[l] * h;
    }
    for i in 0..N {
        for l in 0..L {
            y1[i][l] = ln.y[i][l] + ln.dir[l] * h0[l] * f0[i][l];
        }
    }
    let mut f1 = [[0.0; L]; N];
    sys.rhs_lanes::<M, L>(&t1, &y1, &mut f1);
    for l in 0..L {
        if !fresh[l] {
            continue;
        }
        for i in 0..N {
            ln.f[i][l] = f0[i][l];
        }
        if (0..N).any(|i| !f0[i][l].is_finite()) {
            retire(ln, l, results, Err(OdeError::NonFiniteState { t: ln.t[l] }));
            continue;
        }
        if ln.t_end[l] == ln.t[l] {
            let y = std::array::from_fn(|i| ln.y[i][l]);
            let st = ln.stats[l];
            retire(ln, l, results, Ok((y, st)));
            continue;
        }
        ln.h[l] = match opts.h_init {
            Some(h) => ln.dir[l] * h.abs().min(opts.h_max),
            None => {
                ln.stats[l].rhs_evals += 1;
                let d2 =
                    ((0..m).map(|i| ((f1[i][l] - f0[i][l]) / sk[i][l]).powi(2)).sum::<f64>() / m as f64).sqrt() / h0[l];
                let dm = d1[l].max(d2);
                let h1 = if !(dm > 1e-15) { (h0[l] * 1e-3).max(1e-6) } else { (0.01 / dm).powf(1.0 / 9.0) };
                let h = (100.0 * h0[l]).min(h1).min(opts.h_max);
                ln.dir[l] * if h.is_finite() && h > 0.0 { h } else { 1e-6 }
            }
        };
    }
}
