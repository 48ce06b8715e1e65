//! Canonical problems with closed-form solutions, shared by tests and benchmarks.

use crate::OdeSystem;

/// Harmonic oscillator `x'' = -w^2 x`, state `[x, v]`.
#[derive(Debug, Clone, Copy)]
pub struct Harmonic {
    /// Angular frequency (rad per time unit).
    pub omega: f64,
}

impl Harmonic {
    /// Exact solution from `[x0, v0]` at time 0.
    pub fn exact(&self, y0: [f64; 2], t: f64) -> [f64; 2] {
        let (s, c) = (self.omega * t).sin_cos();
        [y0[0] * c + y0[1] / self.omega * s, -y0[0] * self.omega * s + y0[1] * c]
    }
}

impl OdeSystem<2> for Harmonic {
    fn rhs(&self, _t: f64, y: &[f64; 2], dydt: &mut [f64; 2]) {
        dydt[0] = y[1];
        dydt[1] = -self.omega * self.omega * y[0];
    }
}

/// Planar Kepler problem `r'' = -mu r / |r|^3`, state `[x, y, vx, vy]`.
#[derive(Debug, Clone, Copy)]
pub struct Kepler {
    /// Gravitational parameter.
    pub mu: f64,
}

impl OdeSystem<4> for Kepler {
    fn rhs(&self, _t: f64, y: &[f64; 4], dydt: &mut [f64; 4]) {
        let r2 = y[0] * y[0] + y[1] * y[1];
        let k = -self.mu / (r2 * r2.sqrt());
        dydt[0] = y[2];
        dydt[1] = y[3];
        dydt[2] = k * y[0];
        dydt[3] = k * y[1];
    }
}

/// A right-hand side that blows up: `y' = y^2`, solution `1/(1/y0 - t)`, singular at `t = 1/y0`.
#[derive(Debug, Clone, Copy)]
pub struct Blowup;

impl OdeSystem<1> for Blowup {
    fn rhs(&self, _t: f64, y: &[f64; 1], dydt: &mut [f64; 1]) {
        dydt[0] = y[0] * y[0];
    }
}

/// A right-hand side that returns NaN once `t > 1`.
#[derive(Debug, Clone, Copy)]
pub struct NanAfterOne;

impl OdeSystem<1> for NanAfterOne {
    fn rhs(&self, t: f64, _y: &[f64; 1], dydt: &mut [f64; 1]) {
        dydt[0] = if t > 1.0 { f64::NAN } else { 1.0 };
    }
}

// Lane-parallel versions of the same problems, for the batched integrator.

use crate::batch::{Arith, BatchSystem};

impl BatchSystem<2> for Harmonic {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], y: &[[f64; L]; 2], dydt: &mut [[f64; L]; 2]) {
        let w2 = self.omega * self.omega;
        for l in 0..L {
            dydt[0][l] = y[1][l];
            dydt[1][l] = -w2 * y[0][l];
        }
    }
}

impl BatchSystem<4> for Kepler {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], y: &[[f64; L]; 4], dydt: &mut [[f64; L]; 4]) {
        for l in 0..L {
            let r2 = M::mul_add(y[0][l], y[0][l], y[1][l] * y[1][l]);
            let k = -self.mu / (r2 * r2.sqrt());
            dydt[0][l] = y[2][l];
            dydt[1][l] = y[3][l];
            dydt[2][l] = k * y[0][l];
            dydt[3][l] = k * y[1][l];
        }
    }
}

impl BatchSystem<1> for Blowup {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, _t: &[f64; L], y: &[[f64; L]; 1], dydt: &mut [[f64; L]; 1]) {
        for l in 0..L {
            dydt[0][l] = y[0][l] * y[0][l];
        }
    }
}

impl BatchSystem<1> for NanAfterOne {
    #[inline(always)]
    fn rhs_lanes<M: Arith, const L: usize>(&self, t: &[f64; L], _y: &[[f64; L]; 1], dydt: &mut [[f64; L]; 1]) {
        for l in 0..L {
            dydt[0][l] = if t[l] > 1.0 { f64::NAN } else { 1.0 };
        }
    }
}
