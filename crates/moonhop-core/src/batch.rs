//! Batched final states: many propagations through one lane-parallel (SIMD) DOP853 loop.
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
//! (database builds).

use crate::constants::{A_SUN, MU_EARTH, MU_SUN, w_sun};
use crate::error::{CoreError, Result};
use crate::globe::Departure;
use crate::propagate::Tolerances;
use moonhop_ode::Stats;
use moonhop_ode::batch::{Arith, BatchJob, BatchSystem, Isa, integrate_batch_with};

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
    tol.validate()?;
    if y0s.len() != tofs_s.len() {
        return Err(CoreError::InvalidInput {
            name: "tofs_s.len",
            value: tofs_s.len() as f64,
            reason: "must equal the number of initial states",
        });
    }
    // Entries with a non-finite TOF are answered here, as `final_state` does; the rest run.
    let mut jobs = Vec::with_capacity(y0s.len());
    let mut slot = Vec::with_capacity(y0s.len());
    for (y0, &tof) in y0s.iter().zip(tofs_s) {
        if tof.is_finite() {
            slot.push(Some(jobs.len()));
            jobs.push(BatchJob { t0: 0.0, y0: *y0, t_end: tof });
        } else {
            slot.push(None);
        }
    }
    let mut done = integrate_batch_with(isa, &SunEarthLanes::new(), &jobs, &tol.options())?.into_iter();
    let out = slot
        .iter()
        .zip(tofs_s)
        .map(|(s, &tof)| match s {
            Some(_) => {
                done.next().map_or(Err(CoreError::InvalidInput { name: "job", value: tof, reason: "lost" }), |r| {
                    r.map_err(CoreError::from)
                })
            }
            None => Err(CoreError::InvalidInput { name: "tof", value: tof, reason: "must be finite" }),
        })
        .collect();
    Ok(out)
}
