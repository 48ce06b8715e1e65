//! The Sun–Earth model of [`crate::dynamics::SunEarth`] written lane by lane for the batched
//! integrator ([`moonhop_ode::batch`]): the right-hand side with and without the STM
//! ([`SunEarthLanes`], [`SunEarthStmLanes`]), and the acceleration, gravity gradient and rates
//! that the physical-time propagations of [`crate::batch`] and the regularised ones of
//! [`crate::sundman`] both build on.

use crate::constants::{A_SUN, MU_EARTH, MU_SUN, w_sun};
use crate::dynamics::STM_LEN;
use moonhop_ode::batch::{Arith, BatchSystem};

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
