//! Equations of motion and variational equations, integrated in the Sun–Earth rotating frame.
//!
//! SPEC §1 states the model in the Earth-centred inertial form
//!
//! ```text
//! r'' = -muE r/|r|^3 - muS ( (r - rS)/|r - rS|^3 + rS/|rS|^3 ),   rS(t) = -aS [cos wS t, sin wS t].
//! ```
//!
//! Written in the frame that rotates at `wS` about the Earth (the `se-rot` frame, Sun fixed at
//! `(-aS, 0)`), the same equations become autonomous:
//!
//! ```text
//! x'' =  2 wS y' + a_x(x, y),     y'' = -2 wS x' + a_y(x, y),
//! a   = wS^2 rho - muE rho/|rho|^3 - muS ( (rho - rhoS)/d^3 + rhoS/aS^3 ),  d = |rho - rhoS|.
//! ```
//!
//! so no trigonometric function is evaluated inside the right-hand side. The states agree with
//! the inertial form exactly through [`crate::frames`]; the Jacobi integral of SPEC §1 is the
//! rotating-frame energy of this system.
//!
//! NOTE: the solar term is the difference of two nearly equal accelerations. With
//! `q = (|rho|^2 - 2 rho.rhoS)/aS^2` (so `d^2 = aS^2 (1 + q)`) and Battin's
//! `f(q) = 1 - (1+q)^(3/2) = -q (3 + 3q + q^2) / (1 + (1+q)^(3/2))`
//! (Battin, *An Introduction to the Mathematics and Methods of Astrodynamics*, 1999, §8.4),
//! the centrifugal, direct and indirect terms combine without cancellation into
//!
//! ```text
//! a = rho (muE/aS^3 - muE/|rho|^3) - (muS f / d^3) (rho - rhoS).
//! ```

use crate::constants::{A_SUN, MU_EARTH, MU_SUN, w_sun};
use moonhop_ode::OdeSystem;

/// The planar Sun–Earth CR3BP in the rotating frame; state `[x, y, vx, vy]` in km and km/s,
/// time in seconds.
#[derive(Debug, Clone, Copy)]
pub struct SunEarth {
    w: f64,
    mu_e_over_as3: f64,
    mu_s: f64,
}

impl Default for SunEarth {
    fn default() -> Self {
        Self::new()
    }
}

/// Gravity (without Coriolis terms) and the scalars needed for its gradient.
struct Accel {
    ax: f64,
    ay: f64,
    // Gradient pieces: G = kE_grad * (3 rr^T/r^2 - I) + 3 kS_grad d d^T/d^2 + diag_term I
    inv_r2: f64,
    k_e: f64,
    k_s: f64,
    inv_d2: f64,
    diag: f64,
    dx: f64,
}

impl SunEarth {
    /// Creates the system with the constants of [`crate::constants`].
    pub fn new() -> Self {
        Self { w: w_sun(), mu_e_over_as3: MU_EARTH / (A_SUN * A_SUN * A_SUN), mu_s: MU_SUN }
    }

    /// The Earth alone (Sun switched off, frame not rotating): the Kepler problem, for tests.
    pub fn two_body() -> Self {
        Self { w: 0.0, mu_e_over_as3: 0.0, mu_s: 0.0 }
    }

    /// Angular rate of the frame (the Sun's), rad/s.
    pub fn w(&self) -> f64 {
        self.w
    }

    #[inline(always)]
    fn accel(&self, x: f64, y: f64) -> Accel {
        let r2 = x * x + y * y;
        let r = r2.sqrt();
        let mu_e_r3 = MU_EARTH / (r2 * r);
        let inv_as2 = 1.0 / (A_SUN * A_SUN);
        let q = (r2 + 2.0 * A_SUN * x) * inv_as2;
        let s = 1.0 + q;
        let p = s * s.sqrt(); // (d/aS)^3
        let f = -q * (3.0 + q * (3.0 + q)) / (1.0 + p);
        let d3 = A_SUN * A_SUN * A_SUN * p;
        let mu_s_d3 = self.mu_s / d3;
        let k_s = mu_s_d3 * f;
        let base = self.mu_e_over_as3 - mu_e_r3;
        let dx = x + A_SUN;
        Accel {
            ax: x * base - k_s * dx,
            ay: y * base - k_s * y,
            inv_r2: 1.0 / r2,
            k_e: mu_e_r3,
            k_s: mu_s_d3,
            inv_d2: 1.0 / (A_SUN * A_SUN * s),
            // wS^2 - muS/d^3 = muE/aS^3 - muS f/d^3, without cancellation.
            diag: self.mu_e_over_as3 - k_s,
            dx,
        }
    }

    /// Acceleration in the rotating frame (gravity, centrifugal and Coriolis), km/s^2.
    #[inline(always)]
    pub fn acceleration(&self, s: &[f64; 4]) -> [f64; 2] {
        let a = self.accel(s[0], s[1]);
        [a.ax + 2.0 * self.w * s[3], a.ay - 2.0 * self.w * s[2]]
    }

    /// Gradient of the position-dependent acceleration (gravity gradient plus `wS^2 I`), 1/s^2.
    pub fn gravity_gradient(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let a = self.accel(x, y);
        Self::gradient_from(&a, x, y)
    }

    #[inline(always)]
    fn gradient_from(a: &Accel, x: f64, y: f64) -> [[f64; 2]; 2] {
        let ge = a.k_e; // muE/r^3
        let e_xx = ge * (3.0 * x * x * a.inv_r2 - 1.0);
        let e_xy = ge * 3.0 * x * y * a.inv_r2;
        let e_yy = ge * (3.0 * y * y * a.inv_r2 - 1.0);
        let gs = 3.0 * a.k_s * a.inv_d2; // 3 muS/d^5
        let s_xx = gs * a.dx * a.dx;
        let s_xy = gs * a.dx * y;
        let s_yy = gs * y * y;
        // The -muS/d^3 I part of the Sun's gradient and +wS^2 I are folded into `diag`;
        // the Earth's -muE/r^3 I is inside e_xx, e_yy.
        [[e_xx + s_xx + a.diag, e_xy + s_xy], [e_xy + s_xy, e_yy + s_yy + a.diag]]
    }
}

impl OdeSystem<4> for SunEarth {
    #[inline(always)]
    fn rhs(&self, _t: f64, s: &[f64; 4], d: &mut [f64; 4]) {
        let a = self.accel(s[0], s[1]);
        d[0] = s[2];
        d[1] = s[3];
        d[2] = a.ax + 2.0 * self.w * s[3];
        d[3] = a.ay - 2.0 * self.w * s[2];
    }
}

/// The state and its 4×4 state transition matrix (row-major after the state: `y[4 + 4 i + j]`
/// holds `dS_i(t)/dS_j(0)`), in the rotating frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct SunEarthStm(pub SunEarth);

/// Length of the state-plus-STM vector.
pub const STM_LEN: usize = 20;

impl OdeSystem<STM_LEN> for SunEarthStm {
    #[inline(always)]
    fn rhs(&self, _t: f64, s: &[f64; STM_LEN], d: &mut [f64; STM_LEN]) {
        let sys = &self.0;
        let a = sys.accel(s[0], s[1]);
        let w2 = 2.0 * sys.w;
        d[0] = s[2];
        d[1] = s[3];
        d[2] = a.ax + w2 * s[3];
        d[3] = a.ay - w2 * s[2];
        let g = SunEarth::gradient_from(&a, s[0], s[1]);
        for j in 0..4 {
            let p0 = s[4 + j];
            let p1 = s[8 + j];
            let p2 = s[12 + j];
            let p3 = s[16 + j];
            d[4 + j] = p2;
            d[8 + j] = p3;
            d[12 + j] = g[0][0] * p0 + g[0][1] * p1 + w2 * p3;
            d[16 + j] = g[1][0] * p0 + g[1][1] * p1 - w2 * p2;
        }
    }
}

/// Packs a state and the identity STM into the variational state vector.
pub fn with_identity_stm(s: &[f64; 4]) -> [f64; STM_LEN] {
    let mut y = [0.0; STM_LEN];
    y[..4].copy_from_slice(s);
    for i in 0..4 {
        y[4 + 5 * i] = 1.0;
    }
    y
}

/// Splits a variational state vector into the state and the STM.
pub fn split_stm(y: &[f64; STM_LEN]) -> ([f64; 4], [[f64; 4]; 4]) {
    let s = [y[0], y[1], y[2], y[3]];
    let m = std::array::from_fn(|i| std::array::from_fn(|j| y[4 + 4 * i + j]));
    (s, m)
}
