//! Dormand–Prince 8(5,3) with step-size control and 7th-order dense output.
//!
//! The method, its error estimator (the 5th- and 3rd-order estimates combined as in Hairer's
//! `dop853.f`) and the initial-step heuristic follow Hairer, Nørsett & Wanner, *Solving Ordinary
//! Differential Equations I* (2nd ed., 1993), §II.4 and §II.10.

use crate::dop853_tableau::{A, B, C, D, E3, E5, STAGES, STAGES_EXTENDED};
use crate::error::{OdeError, Result};

/// A first-order system `y' = f(t, y)` of fixed dimension `N`.
pub trait OdeSystem<const N: usize> {
    /// Writes `f(t, y)` into `dydt`.
    fn rhs(&self, t: f64, y: &[f64; N], dydt: &mut [f64; N]);
}

impl<const N: usize, T: OdeSystem<N> + ?Sized> OdeSystem<N> for &T {
    #[inline(always)]
    fn rhs(&self, t: f64, y: &[f64; N], dydt: &mut [f64; N]) {
        (**self).rhs(t, y, dydt)
    }
}

/// Integration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options<const N: usize> {
    /// Relative tolerance, applied to every component.
    pub rtol: f64,
    /// Absolute tolerance per component, in the component's own unit.
    pub atol: [f64; N],
    /// First trial step (signed or not; its sign is taken from the direction of integration).
    /// `None` chooses it automatically.
    pub h_init: Option<f64>,
    /// Largest step magnitude allowed.
    pub h_max: f64,
    /// Budget of step attempts (accepted and rejected) before giving up.
    pub max_steps: usize,
    /// Number of leading components that enter the error norm (`N` by default). Variational
    /// equations appended after a state can be left out, so that they follow the steps the
    /// state needs.
    pub n_err: usize,
}

impl<const N: usize> Options<N> {
    /// Creates options with the given tolerances, automatic first step, no step limit and a
    /// budget of 100,000 steps.
    pub fn new(rtol: f64, atol: [f64; N]) -> Self {
        Self { rtol, atol, h_init: None, h_max: f64::INFINITY, max_steps: 100_000, n_err: N }
    }

    /// Checks every option; returns the first problem found.
    pub fn validate(&self) -> Result<()> {
        if !(self.rtol.is_finite() && self.rtol > 0.0) {
            return Err(OdeError::InvalidTolerance { name: "rtol", value: self.rtol });
        }
        if let Some(&a) = self.atol.iter().find(|a| !(a.is_finite() && **a > 0.0)) {
            return Err(OdeError::InvalidTolerance { name: "atol", value: a });
        }
        if let Some(h) = self.h_init {
            if !(h.is_finite() && h != 0.0) {
                return Err(OdeError::InvalidOption { name: "h_init", value: h });
            }
        }
        if self.h_max.is_nan() || self.h_max <= 0.0 {
            return Err(OdeError::InvalidOption { name: "h_max", value: self.h_max });
        }
        if self.n_err == 0 || self.n_err > N {
            return Err(OdeError::InvalidOption { name: "n_err", value: self.n_err as f64 });
        }
        if self.max_steps == 0 {
            return Err(OdeError::InvalidOption { name: "max_steps", value: 0.0 });
        }
        Ok(())
    }
}

/// Counters of the work done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Steps accepted.
    pub accepted: usize,
    /// Steps rejected by the error test (or because the state became non-finite).
    pub rejected: usize,
    /// Evaluations of the right-hand side, dense output included.
    pub rhs_evals: usize,
}

/// Why [`Dop853::step`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// One step was accepted; the end time is still ahead.
    Stepped,
    /// The step just accepted reached the end time exactly.
    ReachedEnd,
}

// Step-size controller constants of dop853.f.
const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.333; // smallest ratio h_new / h
const FAC_MAX: f64 = 6.0; // largest ratio h_new / h
const ORDER_EXPONENT: f64 = 1.0 / 8.0;

/// An explicit stepper: call [`step`](Self::step) until it reports
/// [`StepOutcome::ReachedEnd`]; in between, [`dense`](Self::dense) interpolates inside the last step.
#[derive(Clone)]
pub struct Dop853<S, const N: usize> {
    sys: S,
    opts: Options<N>,
    t: f64,
    y: [f64; N],
    f: [f64; N],
    t_old: f64,
    y_old: [f64; N],
    f_old: [f64; N],
    t_end: f64,
    dir: f64,
    h: f64,
    k: [[f64; N]; STAGES_EXTENDED],
    dense_coef: [[f64; N]; 7],
    dense_ready: bool,
    last_rejected: bool,
    finished: bool,
    stats: Stats,
}

#[inline(always)]
fn combine<const N: usize>(
    y: &[f64; N],
    h: f64,
    k: &[[f64; N]; STAGES_EXTENDED],
    row: &[f64; STAGES_EXTENDED],
    upto: usize,
) -> [f64; N] {
    let mut acc = [0.0; N];
    for j in 0..upto {
        let a = row[j];
        // NOTE: the tableau is sparse; skipping exact zeros folds away at compile time once
        // the loop is unrolled, and keeps `0 * inf` out of the sums.
        if a != 0.0 {
            for i in 0..N {
                acc[i] += a * k[j][i];
            }
        }
    }
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = y[i] + h * acc[i];
    }
    out
}

impl<S: OdeSystem<N>, const N: usize> Dop853<S, N> {
    /// Prepares an integration of `sys` from `(t0, y0)` towards `t_end` (forwards or backwards).
    pub fn new(sys: S, t0: f64, y0: [f64; N], t_end: f64, opts: Options<N>) -> Result<Self> {
        opts.validate()?;
        if !(t0.is_finite() && t_end.is_finite()) {
            return Err(OdeError::InvalidTimeSpan { t0, t_end });
        }
        if let Some((index, &value)) = y0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(OdeError::NonFiniteInitialState { index, value });
        }
        let dir = if t_end >= t0 { 1.0 } else { -1.0 };
        let mut f = [0.0; N];
        sys.rhs(t0, &y0, &mut f);
        let mut s = Self {
            sys,
            opts,
            t: t0,
            y: y0,
            f,
            t_old: t0,
            y_old: y0,
            f_old: f,
            t_end,
            dir,
            h: 0.0,
            k: [[0.0; N]; STAGES_EXTENDED],
            dense_coef: [[0.0; N]; 7],
            dense_ready: false,
            last_rejected: false,
            finished: t_end == t0,
            stats: Stats { rhs_evals: 1, ..Stats::default() },
        };
        if f.iter().any(|v| !v.is_finite()) {
            return Err(OdeError::NonFiniteState { t: t0 });
        }
        s.h = match opts.h_init {
            Some(h) => dir * h.abs().min(opts.h_max),
            None => s.initial_step(),
        };
        Ok(s)
    }

    /// One step from `(t0, y0)` to `t1` taken whatever its error estimate (the step another
    /// integrator accepted), so that [`dense`](Self::dense) interpolates inside it: what lets
    /// a caller of the batched integrator locate events on one lane's step.
    pub fn replay_step(sys: S, t0: f64, y0: [f64; N], t1: f64, opts: Options<N>) -> Result<Self> {
        let mut s = Self::new(sys, t0, y0, t1, Options { h_init: Some((t1 - t0).abs().max(f64::MIN_POSITIVE)), ..opts })?;
        if s.finished {
            return Ok(s);
        }
        let (y_new, _) = s.attempt(t1 - t0);
        s.t_old = t0;
        s.y_old = y0;
        s.f_old = s.f;
        s.t = t1;
        s.y = y_new;
        s.f = s.k[STAGES];
        s.dense_ready = false;
        s.stats.accepted += 1;
        s.finished = true;
        Ok(s)
    }

    /// Hairer's starting-step heuristic (Solving ODEs I, §II.4, "Starting step size").
    fn initial_step(&mut self) -> f64 {
        let sk: [f64; N] = std::array::from_fn(|i| self.opts.atol[i] + self.opts.rtol * self.y[i].abs());
        let m = self.opts.n_err;
        let rms = |v: &dyn Fn(usize) -> f64| -> f64 {
            ((0..m).map(|i| (v(i) / sk[i]).powi(2)).sum::<f64>() / m as f64).sqrt()
        };
        let d0 = rms(&|i| self.y[i]);
        let d1 = rms(&|i| self.f[i]);
        let mut h0 = if d0 < 1e-10 || d1 < 1e-10 { 1e-6 } else { 0.01 * d0 / d1 };
        h0 = h0.min(self.opts.h_max).min((self.t_end - self.t).abs());
        let y1: [f64; N] = std::array::from_fn(|i| self.y[i] + self.dir * h0 * self.f[i]);
        let mut f1 = [0.0; N];
        self.sys.rhs(self.t + self.dir * h0, &y1, &mut f1);
        self.stats.rhs_evals += 1;
        let d2 = rms(&|i| f1[i] - self.f[i]) / h0;
        let dm = d1.max(d2);
        let h1 = if !(dm > 1e-15) { (h0 * 1e-3).max(1e-6) } else { (0.01 / dm).powf(1.0 / 9.0) };
        let h = (100.0 * h0).min(h1).min(self.opts.h_max);
        self.dir * if h.is_finite() && h > 0.0 { h } else { 1e-6 }
    }

    /// Current time.
    pub fn t(&self) -> f64 {
        self.t
    }
    /// Current state.
    pub fn y(&self) -> &[f64; N] {
        &self.y
    }
    /// Derivative at the current state.
    pub fn dydt(&self) -> &[f64; N] {
        &self.f
    }
    /// Time at the start of the last accepted step.
    pub fn t_prev(&self) -> f64 {
        self.t_old
    }
    /// State at the start of the last accepted step.
    pub fn y_prev(&self) -> &[f64; N] {
        &self.y_old
    }
    /// Derivative at the start of the last accepted step.
    pub fn dydt_prev(&self) -> &[f64; N] {
        &self.f_old
    }
    /// End time of the integration.
    pub fn t_end(&self) -> f64 {
        self.t_end
    }
    /// Next trial step (signed).
    pub fn next_step_size(&self) -> f64 {
        self.h
    }
    /// Work counters so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }
    /// The system being integrated.
    pub fn system(&self) -> &S {
        &self.sys
    }
    /// True once the end time has been reached.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Evaluates the right-hand side of the system (counted in the statistics).
    pub fn eval_rhs(&mut self, t: f64, y: &[f64; N]) -> [f64; N] {
        let mut f = [0.0; N];
        self.sys.rhs(t, y, &mut f);
        self.stats.rhs_evals += 1;
        f
    }

    /// Advances by one accepted step (rejected attempts are retried inside).
    pub fn step(&mut self) -> Result<StepOutcome> {
        if self.finished {
            return Ok(StepOutcome::ReachedEnd);
        }
        loop {
            if self.stats.accepted + self.stats.rejected >= self.opts.max_steps {
                return Err(OdeError::MaxStepsExceeded { t: self.t, max_steps: self.opts.max_steps });
            }
            let mut h = self.h;
            let h_min = 16.0 * f64::EPSILON * self.t.abs().max(f64::MIN_POSITIVE.sqrt());
            let remaining = self.t_end - self.t;
            let mut last = false;
            if (h - remaining) * self.dir >= 0.0 || (remaining - h).abs() <= h_min {
                h = remaining;
                last = true;
            }
            if h.abs() < h_min && !last {
                return Err(OdeError::StepSizeTooSmall { t: self.t, h });
            }
            let (y_new, err) = self.attempt(h);
            let finite = err.is_finite() && y_new.iter().all(|v| v.is_finite());
            if finite && err <= 1.0 {
                let fac11 = err.powf(ORDER_EXPONENT);
                let fac = (fac11 / SAFETY).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
                let mut h_new = h / fac;
                if self.last_rejected {
                    h_new = self.dir * h_new.abs().min(h.abs());
                }
                h_new = self.dir * h_new.abs().min(self.opts.h_max);
                self.t_old = self.t;
                self.y_old = self.y;
                self.f_old = self.f;
                self.t = if last { self.t_end } else { self.t + h };
                self.y = y_new;
                self.f = self.k[STAGES];
                self.dense_ready = false;
                self.last_rejected = false;
                self.stats.accepted += 1;
                // Keep the trial step from the controller; a final clipped step must not shrink it.
                if !last || h_new.abs() > self.h.abs() {
                    self.h = h_new;
                }
                if last {
                    self.finished = true;
                    return Ok(StepOutcome::ReachedEnd);
                }
                return Ok(StepOutcome::Stepped);
            }
            self.stats.rejected += 1;
            self.last_rejected = true;
            if !finite {
                if h.abs() * 0.25 < h_min {
                    return Err(OdeError::NonFiniteState { t: self.t });
                }
                self.h = 0.25 * h;
            } else {
                let fac11 = err.powf(ORDER_EXPONENT);
                self.h = h / (fac11 / SAFETY).min(1.0 / FAC_MIN);
                if self.h.abs() < h_min {
                    return Err(OdeError::StepSizeTooSmall { t: self.t, h: self.h });
                }
            }
        }
    }

    /// One trial step of size `h`: the new state and the scaled error norm (≤ 1 accepts).
    #[inline]
    fn attempt(&mut self, h: f64) -> ([f64; N], f64) {
        self.k[0] = self.f;
        for s in 1..STAGES {
            let ys = combine(&self.y, h, &self.k, &A[s], s);
            let mut ks = [0.0; N];
            self.sys.rhs(self.t + C[s] * h, &ys, &mut ks);
            self.k[s] = ks;
        }
        let mut bk = [0.0; STAGES_EXTENDED];
        bk[..STAGES].copy_from_slice(&B);
        let y_new = combine(&self.y, h, &self.k, &bk, STAGES);
        let mut f_new = [0.0; N];
        self.sys.rhs(self.t + h, &y_new, &mut f_new);
        self.k[STAGES] = f_new;
        self.stats.rhs_evals += STAGES;

        let mut err5 = 0.0;
        let mut err3 = 0.0;
        for i in 0..self.opts.n_err {
            let sk = self.opts.atol[i] + self.opts.rtol * self.y[i].abs().max(y_new[i].abs());
            let mut e5 = 0.0;
            let mut e3 = 0.0;
            for j in 0..=STAGES {
                if E5[j] != 0.0 {
                    e5 += E5[j] * self.k[j][i];
                }
                if E3[j] != 0.0 {
                    e3 += E3[j] * self.k[j][i];
                }
            }
            err5 += (e5 / sk).powi(2);
            err3 += (e3 / sk).powi(2);
        }
        let mut deno = err5 + 0.01 * err3;
        if deno <= 0.0 {
            deno = 1.0;
        }
        let err = h.abs() * err5 * (1.0 / (self.opts.n_err as f64 * deno)).sqrt();
        (y_new, err)
    }

    fn prepare_dense(&mut self) {
        if self.dense_ready {
            return;
        }
        let h = self.t - self.t_old;
        for s in STAGES + 1..STAGES_EXTENDED {
            let ys = combine(&self.y_old, h, &self.k, &A[s], s);
            let mut ks = [0.0; N];
            self.sys.rhs(self.t_old + C[s] * h, &ys, &mut ks);
            self.k[s] = ks;
        }
        self.stats.rhs_evals += STAGES_EXTENDED - STAGES - 1;
        for i in 0..N {
            let dy = self.y[i] - self.y_old[i];
            self.dense_coef[0][i] = dy;
            self.dense_coef[1][i] = h * self.f_old[i] - dy;
            self.dense_coef[2][i] = 2.0 * dy - h * (self.f[i] + self.f_old[i]);
        }
        for (p, d) in D.iter().enumerate() {
            for i in 0..N {
                let mut acc = 0.0;
                for j in 0..STAGES_EXTENDED {
                    if d[j] != 0.0 {
                        acc += d[j] * self.k[j][i];
                    }
                }
                self.dense_coef[3 + p][i] = h * acc;
            }
        }
        self.dense_ready = true;
    }

    /// Interpolates the state at `t` inside the last accepted step (7th-order dense output;
    /// the first call after a step costs three right-hand-side evaluations).
    pub fn dense(&mut self, t: f64) -> Result<[f64; N]> {
        let (lo, hi) = if self.t >= self.t_old { (self.t_old, self.t) } else { (self.t, self.t_old) };
        let slack = 4.0 * f64::EPSILON * lo.abs().max(hi.abs());
        if !(t >= lo - slack && t <= hi + slack) {
            return Err(OdeError::OutsideStep { t, t_lo: lo, t_hi: hi });
        }
        if t == self.t {
            return Ok(self.y);
        }
        if t == self.t_old {
            return Ok(self.y_old);
        }
        self.prepare_dense();
        let x = (t - self.t_old) / (self.t - self.t_old);
        let mut y = [0.0; N];
        for (n, coef) in self.dense_coef.iter().rev().enumerate() {
            for i in 0..N {
                y[i] += coef[i];
                y[i] *= if n % 2 == 0 { x } else { 1.0 - x };
            }
        }
        for i in 0..N {
            y[i] += self.y_old[i];
        }
        Ok(y)
    }

    /// Steps until the end time; returns the final state.
    pub fn run_to_end(&mut self) -> Result<[f64; N]> {
        while self.step()? == StepOutcome::Stepped {}
        Ok(self.y)
    }
}

/// Integrates `sys` from `(t0, y0)` to `t_end`; returns the final state and the work counters.
pub fn integrate<S: OdeSystem<N>, const N: usize>(
    sys: S,
    t0: f64,
    y0: [f64; N],
    t_end: f64,
    opts: Options<N>,
) -> Result<([f64; N], Stats)> {
    let mut st = Dop853::new(sys, t0, y0, t_end, opts)?;
    let y = st.run_to_end()?;
    Ok((y, st.stats()))
}
