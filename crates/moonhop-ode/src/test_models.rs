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
