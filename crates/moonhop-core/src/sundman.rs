//! The lane-parallel propagations of a database build in a regularised time (Sundman's
//! transformation): the corrector's state-and-tangents propagations and the propagations with
//! events (scans, descriptions) of [`crate::batch`].
//!
//! The transfers are eccentric Earth orbits (median eccentricity ~0.8 in the shipped database):
//! in physical time the step-size control spends most steps near perigee. Integrated in `s`
//! with
//!
//! ```text
//! dt/ds = g(rho) = |rho| / A_MOON,    dY/ds = g(rho) f(Y),
//! ```
//!
//! (`f` the rotating-frame equations of [`crate::dynamics`], the time `t` an extra state
//! component; `s` is a scaled eccentric anomaly and equals `t` on the lunar orbit) the same
//! tolerance takes about a third fewer steps, at the same accuracy. Measured
//! (`sundman_steps_and_accuracy` in the crate's tests, 26 transfers of 60–180 d against physical
//! time at rtol 1e-15): at rtol 1e-13, 1.55 times fewer steps than physical time and a smaller
//! median end error (2.5e-6 km against 5.8e-6 km). The exponents 1.25, 1.5 and 2 of `|rho|` take
//! fewer steps still but lose more accuracy than they save (1.5: 1.75 times fewer steps, 3.7
//! times the error; at equal error, 1.5 times fewer).
//!
//! A propagation to the physical time `T` runs in `s` until the step that passes `T`; that step
//! is re-taken by the scalar stepper ([`moonhop_ode::Dop853::replay_step`]), and the state at
//! `T` is read from its dense output at the `s` where `t(s) = T` (Brent). A tangent `δY` of the
//! regularised system (initial `δt = 0`) is a derivative at fixed `s`; at fixed `t = T` it is
//! `δy - f(y) δt`.
//!
//! NOTE: results agree with the physical-time integration of [`crate::propagate`] to
//! integration accuracy (they are other steps of the same equations), which is what
//! `moonhop validate` checks on every row.

use crate::lanes::{SunEarthLanes, accel, accel_gradient, column_rate, state_rate};
use crate::constants::A_MOON;
use crate::dynamics::SunEarth;
use crate::propagate::Tolerances;
use moonhop_ode::batch::{Arith, BatchJob, BatchSystem, JobResult, StepObserver, Unfused};
use moonhop_ode::roots::brent;
use moonhop_ode::{Dop853, OdeError, OdeSystem, Options};

/// `1 / A_MOON`, 1/km: `g = r INV_A_MOON`.
const INV_A_MOON: f64 = 1.0 / A_MOON;

/// Length of a regularised state `[x, y, vx, vy, t]`.
pub const REG_LEN: usize = 5;
/// Length of a regularised state with two tangents (`y[5 + 5 k .. 10 + 5 k]` is tangent `k`,
/// its last component the tangent of `t`).
pub const REG_TANGENTS_LEN: usize = 15;

/// Root tolerance on `s` when locating `t(s) = T`, s (`dt = g ds`, `g` about 1 or less where
/// the end times lie).
const END_S_TOL: f64 = 1e-8;

/// The time transformation `g = dt/ds` at distance `r` from the Earth, and `(dg/dr) / r`.
#[inline(always)]
fn time_rate(r: f64) -> (f64, f64) {
    let g = r * INV_A_MOON;
    (g, INV_A_MOON / r)
}

/// [`SunEarthLanes`] in the regularised time: state `[x, y, vx, vy, t]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SundmanLanes(pub SunEarthLanes);

impl BatchSystem<REG_LEN> for SundmanLanes {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _s: &[f64; L], y: &[[f64; L]; REG_LEN], d: &mut [[f64; L]; REG_LEN]) {
        for l in 0..L {
            let (acc, r) = accel::<M>(&self.0, y[0][l], y[1][l]);
            let f = state_rate::<M>(&self.0, acc, [y[2][l], y[3][l]]);
            let (g, _) = time_rate(r);
            for i in 0..4 {
                d[i][l] = g * f[i];
            }
            d[4][l] = g;
        }
    }
}

/// [`SundmanLanes`] with two tangents of the regularised system:
/// `δY' = g J δy + f (grad g . δr)`, `δt' = grad g . δr`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SundmanTangentLanes(pub SunEarthLanes);

impl BatchSystem<REG_TANGENTS_LEN> for SundmanTangentLanes {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(
        &self,
        _s: &[f64; L],
        y: &[[f64; L]; REG_TANGENTS_LEN],
        d: &mut [[f64; L]; REG_TANGENTS_LEN],
    ) {
        let sys = &self.0;
        for l in 0..L {
            let (px, py) = (y[0][l], y[1][l]);
            let (acc, grad, r) = accel_gradient::<M>(sys, px, py);
            let f = state_rate::<M>(sys, acc, [y[2][l], y[3][l]]);
            let (g, k) = time_rate(r);
            for i in 0..4 {
                d[i][l] = g * f[i];
            }
            d[4][l] = g;
            for t in 0..2 {
                let o = 5 + 5 * t;
                let p = [y[o][l], y[o + 1][l], y[o + 2][l], y[o + 3][l]];
                let dp = column_rate::<M>(sys, grad, p);
                let dg = k * M::mul_add(px, p[0], py * p[1]);
                for i in 0..4 {
                    d[o + i][l] = M::mul_add(g, dp[i], f[i] * dg);
                }
                d[o + 4][l] = dg;
            }
        }
    }
}

/// One lane of a lane system as a scalar system (the re-taken steps).
#[derive(Debug, Clone, Copy)]
pub(crate) struct OneLane<S>(pub S);

impl<S: BatchSystem<N>, const N: usize> OdeSystem<N> for OneLane<S> {
    #[inline(always)]
    fn rhs(&self, t: f64, y: &[f64; N], dydt: &mut [f64; N]) {
        let yl: [[f64; 1]; N] = std::array::from_fn(|i| [y[i]]);
        let mut dl = [[0.0; 1]; N];
        self.0.rhs_lanes::<Unfused, 1>(&[t], &yl, &mut dl);
        for i in 0..N {
            dydt[i] = dl[i][0];
        }
    }
}

/// Options of a regularised propagation: the state and `t` in the error norm (`t` with the
/// position tolerance, in seconds), the tangents after them left out.
pub(crate) fn options<const N: usize>(tol: &Tolerances) -> Options<N> {
    let mut atol = [1.0; N];
    atol[..REG_LEN].copy_from_slice(&[tol.atol_km, tol.atol_km, tol.atol_kms, tol.atol_kms, tol.atol_km]);
    let mut o = Options::new(tol.rtol, atol);
    o.max_steps = tol.max_steps;
    o.n_err = REG_LEN;
    o
}

/// The initial regularised state of a propagation from the state `y0` (`t = 0`) with the
/// initial tangents `dirs` (their `δt = 0`).
pub(crate) fn initial<const N: usize>(y0: &[f64; 4], dirs: &[[f64; 4]]) -> [f64; N] {
    debug_assert_eq!(N, REG_LEN * (1 + dirs.len()));
    let mut y = [0.0; N];
    y[..4].copy_from_slice(y0);
    for (k, u) in dirs.iter().enumerate() {
        y[REG_LEN * (k + 1)..REG_LEN * (k + 1) + 4].copy_from_slice(u);
    }
    y
}

/// Jobs whose `t_end` are physical end times, set to run in `s` towards a bound they never
/// reach (`s` grows at most `1/g` times faster than `t`, a few hundred times next to the Earth;
/// [`StopAt`] or the event tracker ends them); returns the physical end times.
pub(crate) fn bound<const N: usize>(jobs: &mut [BatchJob<N>]) -> Vec<f64> {
    jobs.iter_mut()
        .map(|j| {
            let t = j.t_end;
            j.t_end = 1e4 * t;
            t
        })
        .collect()
}

/// The step of a job that passed its end time: `(s0, Y0, s1, Y1)`.
pub(crate) type Crossing<const N: usize> = (f64, [f64; N], f64, [f64; N]);

/// Stops each job at the first step that reaches its physical end time and keeps that step.
pub(crate) struct StopAt<'a, const N: usize> {
    pub t_end_s: &'a [f64],
    pub last: Vec<Option<Crossing<N>>>,
}

impl<'a, const N: usize> StopAt<'a, N> {
    pub(crate) fn new(t_end_s: &'a [f64]) -> Self {
        Self { t_end_s, last: vec![None; t_end_s.len()] }
    }
}

impl<const N: usize> StepObserver<N> for StopAt<'_, N> {
    #[inline]
    fn step(&mut self, job: usize, s0: f64, y0: &[f64; N], s1: f64, y1: &[f64; N]) -> bool {
        let t = self.t_end_s[job];
        if (y1[4] - t) * t.signum() >= 0.0 {
            self.last[job] = Some((s0, *y0, s1, *y1));
            return false;
        }
        true
    }
}

/// The step `(s0, Y0) -> (s1, Y1)` re-taken by the scalar stepper, for its dense output.
pub(crate) struct Replayed<S: BatchSystem<N>, const N: usize> {
    st: Dop853<OneLane<S>, N>,
    s: [f64; 2],
    t: [f64; 2],
}

impl<S: BatchSystem<N>, const N: usize> Replayed<S, N> {
    pub(crate) fn new(sys: S, c: &Crossing<N>, opts: Options<N>) -> Result<Self, OdeError> {
        let (s0, y0, s1, y1) = c;
        Ok(Self { st: Dop853::replay_step(OneLane(sys), *s0, *y0, *s1, opts)?, s: [*s0, *s1], t: [y0[4], y1[4]] })
    }

    /// The regularised state at `s` inside the step (dense output).
    pub(crate) fn dense(&mut self, s: f64) -> Result<[f64; N], OdeError> {
        self.st.dense(s)
    }

    /// The `s` of the physical time `t` inside the step, and the regularised state there.
    pub(crate) fn at_time(&mut self, t: f64) -> Result<(f64, [f64; N]), OdeError> {
        let (fa, fb) = (self.t[0] - t, self.t[1] - t);
        let s = if fa == 0.0 {
            self.s[0]
        } else if fb == 0.0 || fa.signum() == fb.signum() {
            // At the step's end (or past it by rounding): the nearer end.
            if fb.abs() < fa.abs() { self.s[1] } else { self.s[0] }
        } else {
            let st = &mut self.st;
            brent(|s| st.dense(s).map(|y| y[4] - t), self.s[0], self.s[1], fa, fb, END_S_TOL)?
        };
        Ok((s, self.st.dense(s)?))
    }
}

/// The regularised state at each job's end time, from the integrator's results and the steps
/// [`StopAt`] kept (a job that ends at `t = 0` is its initial state).
pub(crate) fn finish<S: BatchSystem<N> + Copy, const N: usize>(
    sys: S,
    done: Vec<JobResult<N>>,
    stop: StopAt<'_, N>,
    t_ends_s: &[f64],
    opts: &Options<N>,
) -> Vec<JobResult<N>> {
    done.into_iter()
        .zip(stop.last)
        .zip(t_ends_s)
        .map(|((r, last), &t_end)| {
            let (y, stats) = r?;
            if t_end == 0.0 {
                return Ok((y, stats));
            }
            match last {
                Some(c) => Ok((Replayed::new(sys, &c, *opts)?.at_time(t_end)?.1, stats)),
                None => Err(OdeError::MaxStepsExceeded { t: y[4], max_steps: opts.max_steps }),
            }
        })
        .collect()
}

/// A tangent of the regularised system (5 components) as the derivative of the state at fixed
/// physical time, at the state `y`.
pub(crate) fn at_fixed_time(y: &[f64; 4], tangent: &[f64]) -> [f64; 4] {
    let mut f = [0.0; 4];
    SunEarth::new().rhs(0.0, y, &mut f);
    std::array::from_fn(|i| tangent[i] - f[i] * tangent[4])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_scale_is_the_lunar_orbit() {
        assert!((time_rate(A_MOON).0 - 1.0).abs() < 1e-15);
        // (dg/dr)/r by central differences.
        let (r, h) = (1.0e5, 1.0);
        let fd = (time_rate(r + h).0 - time_rate(r - h).0) / (2.0 * h) / r;
        assert!((fd - time_rate(r).1).abs() < 1e-9 * time_rate(r).1);
    }
}
