//! Sensitivities of one zero-order-hold thrust segment ([`crate::thrust`]): what the
//! low-thrust multiple shooting (issue 27) linearises its defects with.
//!
//! A segment flies the state `y = (r, v, m)` (km, km/s, kg) from `y0` at the start epoch `t0`
//! (s, the clock of the [`Bodies`]) for a duration `T` (s) with the control `u` (3 components
//! in the segment's [`ThrustFrame`]) to `y1 = y(t0 + T)`. [`fly_segment_sensitivities`]
//! returns `y1` and its partials:
//!
//! - `stm = d y1 / d y0` (7 x 7), the transition matrix, and `du = d y1 / d u` (7 x 3),
//!   integrated with the state on the same steps (DOP853, the step control and the events on
//!   the state alone, as [`crate::propagate::transition`] does):
//!
//!   ```text
//!   Phi' = A Phi,          Phi(t0) = I
//!   P'   = A P + B,        P(t0)   = 0
//!   A = df/dy = [[0,                     I,         0        ],
//!                [G + k Dr,              k Dv,      -k d / m ],
//!                [0,                     0,         0        ]]
//!   B = df/du = [[0], [k E], [-(F / c) u^T / |u|]]
//!   ```
//!
//!   with `k = 1e-3 F / m` (km/s^2 per unit of `d`), `G` the gravity gradient
//!   ([`Force::acceleration`] with `grad`), `d` the thrust direction in ICRF, `E` the frame's
//!   axes as columns (`d = E u`) and `Dr = dd/dr`, `Dv = dd/dv` the Jacobians of `d` through
//!   the axes: zero in ICRF; in a velocity frame (`rho`, `w` the position and velocity relative
//!   to the Earth or to the Moon, `h = rho x w`, `[a]x` the cross-product matrix)
//!   `dT/dw = (I - T T^T) / |w|`, `dN/drho = -(I - N N^T) [w]x / |h|`,
//!   `dN/dw = (I - N N^T) [rho]x / |h|`, `dB = [T]x dN - [N]x dT`, and
//!   `Dr = u2 dN/drho + u3 dB/drho`, `Dv = u1 dT/dw + u2 dN/dw + u3 dB/dw`. In the Moon's
//!   frame `rho = r - rM(t)`, so the Moon's motion is a time dependence of `f`, which the
//!   epoch partial below carries.
//! - `d_duration = d y1 / d T = f(t1, y1)`, the end state's rate (with the engine's state at
//!   the end).
//! - `d_start = d y1 / d t0` with `y0` and `T` held: the segment slid along the clock, which
//!   only the bodies' motion (the Sun, the Moon, the shadows) feels. The flow's invariance
//!   along a trajectory, `y1(t1; t0 + e, y(t0 + e)) = y1(t1; t0, y0)`, gives
//!   `d y1 / d t0 |t1 = -stm f(t0, y0)`, so `d_start = f(t1, y1) - stm f(t0, y0)`: exact with
//!   the transition matrix (its jumps included), and no time derivative of the ephemeris to
//!   integrate. A transcription with free segment durations `T_j` and nodes at
//!   `t_k = t_start + sum_{j<k} T_j` takes `d y1,k / d T_k = d_duration` and
//!   `d y1,k / d T_j = d_start` for `j < k` (and `d_start` again for a free start).
//!
//! **Engine off.** While the engine is in shadow, `A` is the gravity's and `B = 0`. A coast
//! (`u = 0`) in sunlight keeps the thrust rows of `B`, `k E`: a small `u` would thrust there.
//! The mass row of `B` is `-(F / c) u / |u|` (the flow is `F |u| / c`); `|u|` has no
//! derivative at `u = 0` and the row is zero there (the central difference of `|u|` at zero;
//! the transcription bounds `|u| <= sigma` and carries the throttle `sigma` itself).
//!
//! **Shadow switches.** A solar-electric engine switches where the margin
//! `g(t, r) = c - (a + b)` of the occulting body ([`sunlit_margin_rad`]) crosses zero
//! (located as events by [`crate::thrust`]); the right-hand side jumps there from `f-` to
//! `f+`, and the switch time moves with the parameters. The sensitivities jump by the
//! saltation matrix
//!
//! ```text
//! S = I + (f+ - f-) (dg/dy) / (dg/dt + (dg/dy) f-)
//! ```
//!
//! applied to `Phi` and `P` at the located switch (Hiskens and Pai, *Trajectory sensitivity
//! analysis of hybrid systems*, IEEE TCAS-I 47(2), 2000). `dg/dy = (dg/dr, 0, 0)`: the
//! shadow depends on the position only. The margin's gradient is computed here by central
//! differences of [`sunlit_margin_rad`] (no analytic gradient is written): in `r` with a step
//! of [`MARGIN_STEP_REL`] of the distance to the occulter, in `t` (the Sun and the Moon
//! moving, `r` held) with [`MARGIN_STEP_S`]; truncation and round-off are then ~1e-10 and
//! ~1e-12 of the gradient. A coast's switch changes no rate (`f+ = f-`): `S = I`, only `B`
//! switches. A grazing passage (`dg/dt + (dg/dy) f- -> 0`) makes `S` unbounded, as the
//! switch time's sensitivity truly is.
//!
//! **Propellant.** When the mass reaches the dry mass the flight stops there
//! ([`crate::thrust::FlightStatus::PropellantExhausted`]). The partials returned are then those of the
//! stopped state as the end of a segment cut at the stop: `stm`, `du` of `y(t_stop)` with
//! `t_stop` held, `d_duration` the rate just before the stop (engine on), `d_start` from the
//! same identity. They are not the derivatives of a flight whose stop moves with the
//! parameters; the transcription keeps `m >= m_dry` as a constraint on its nodes (so that a
//! feasible point never stops), and these partials linearise that constraint where a trial
//! point overshoots it.

use crate::bodies::Bodies;
use crate::ephemeris::{State, Vec3, cross, dot, norm, sub};
use crate::error::Result;
use crate::propagate::Force;
use crate::shadow::{Occulter, sunlit_margin_rad};
use crate::thrust::{Flight, Powered, STATE_LEN, Segment, Settings, Spacecraft, ThrustFrame, check_flight, fly_with, lit_at};
use moonhop_ode::OdeSystem;

/// Components of a segment's control `u`.
pub const CONTROL_LEN: usize = 3;
/// Offset of the transition matrix (row-major) in the extended state.
const PHI: usize = STATE_LEN;
/// Offset of the control partials (row-major, 7 x 3) in the extended state.
const PU: usize = PHI + STATE_LEN * STATE_LEN;
/// Length of the extended state: the state, the transition matrix, the control partials.
pub const SENS_LEN: usize = PU + STATE_LEN * CONTROL_LEN;
/// Step of the margin's central differences in position, relative to the distance from the
/// occulting body.
pub const MARGIN_STEP_REL: f64 = 1e-5;
/// Step of the margin's central differences in time, s.
pub const MARGIN_STEP_S: f64 = 1.0;

type Mat3 = [[f64; 3]; 3];
type Mat7 = [[f64; STATE_LEN]; STATE_LEN];

/// The flight of a segment with the partials of its end state (see the module's notes).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSensitivities {
    /// The flight itself, as [`crate::thrust::fly_segment`] flies it (the same steps).
    pub flight: Flight,
    /// `d y1 / d y0`: rows and columns `(r, v, m)`.
    pub stm: Mat7,
    /// `d y1 / d u`, `u` in the segment's frame: 7 rows, 3 columns.
    pub du: [[f64; CONTROL_LEN]; STATE_LEN],
    /// `d y1 / d T`, per second of the segment's duration.
    pub d_duration: [f64; STATE_LEN],
    /// `d y1 / d t0` with `y0` and the duration held, per second of the start epoch.
    pub d_start: [f64; STATE_LEN],
}

/// Flies `segment` from `y0` (r km, v km/s, m kg) at `t0_s` as [`crate::thrust::fly_segment`]
/// does, with the partials of the end state in `y0`, the control, the duration and the start
/// epoch (see the module's notes).
pub fn fly_segment_sensitivities<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], segment: &Segment, set: &Settings) -> Result<SegmentSensitivities> {
    sensitivities(force, spacecraft, t0_s, y0, segment, set, true)
}

/// [`fly_segment_sensitivities`], with or without the jumps at the shadow switches (without:
/// only to show in the tests that they matter).
fn sensitivities<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], segment: &Segment, set: &Settings, jumps: bool) -> Result<SegmentSensitivities> {
    check_flight(spacecraft, t0_s, &y0, std::slice::from_ref(segment), set)?;
    let mut y = [0.0; SENS_LEN];
    y[..STATE_LEN].copy_from_slice(&y0);
    for i in 0..STATE_LEN {
        y[PHI + (STATE_LEN + 1) * i] = 1.0;
    }
    let lit0 = lit_at(force, spacecraft, t0_s, &y0);
    let mut lit1 = lit0;
    let (flight, y1) = fly_with(force, spacecraft, t0_s, y, std::slice::from_ref(segment), set, Variational, |before, after, t, y, body| {
        lit1 = after.lit;
        if jumps {
            saltation(before, after, t, y, body);
        }
    })?;
    let mut stm = [[0.0; STATE_LEN]; STATE_LEN];
    let mut du = [[0.0; CONTROL_LEN]; STATE_LEN];
    for i in 0..STATE_LEN {
        stm[i].copy_from_slice(&y1[PHI + STATE_LEN * i..PHI + STATE_LEN * (i + 1)]);
        du[i].copy_from_slice(&y1[PU + CONTROL_LEN * i..PU + CONTROL_LEN * (i + 1)]);
    }
    let f0 = Powered::new(force, spacecraft, segment, lit0).rate(t0_s, &y0);
    let d_duration = Powered::new(force, spacecraft, segment, lit1).rate(flight.t_s, &flight.y);
    let d_start = std::array::from_fn(|i| d_duration[i] - (0..STATE_LEN).map(|j| stm[i][j] * f0[j]).sum::<f64>());
    Ok(SegmentSensitivities { flight, stm, du, d_duration, d_start })
}

/// The cross-product matrix: `skew(a) b = a x b`.
fn skew(a: Vec3) -> Mat3 {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j]))
}

/// `(I - e e^T) / s`: the derivative of the unit vector `e = x / s` of `x` (`s = |x|`) in `x`.
fn unit_jacobian(e: Vec3, s: f64) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (f64::from(u8::from(i == j)) - e[i] * e[j]) / s))
}

/// The thrust direction `d = E u` in ICRF, the frame's axes `E` (rows T, N, B as
/// [`ThrustFrame::axes`]), and the Jacobians `dd/dr`, `dd/dv` (see the module's notes).
fn direction_jacobian(frame: ThrustFrame, u: Vec3, r: Vec3, v: Vec3, moon: &State) -> (Vec3, [Vec3; 3], Mat3, Mat3) {
    let axes = frame.axes(r, v, moon);
    let d = std::array::from_fn(|i| u[0] * axes[0][i] + u[1] * axes[1][i] + u[2] * axes[2][i]);
    let (rho, w) = match frame {
        ThrustFrame::Icrf => return (d, axes, [[0.0; 3]; 3], [[0.0; 3]; 3]),
        ThrustFrame::EarthVelocity => (r, v),
        ThrustFrame::MoonVelocity => (sub(r, moon.r_km), sub(v, moon.v_kms)),
    };
    let [t, n, _] = axes;
    let dt_dw = unit_jacobian(t, norm(w));
    let pn = unit_jacobian(n, norm(cross(rho, w)));
    let dn_dr = mul(&pn, &skew([-w[0], -w[1], -w[2]]));
    let dn_dw = mul(&pn, &skew(rho));
    let (tx, nx) = (skew(t), skew(n));
    let db_dr = mul(&tx, &dn_dr);
    let (a, b) = (mul(&tx, &dn_dw), mul(&nx, &dt_dw));
    let dd_dr = std::array::from_fn(|i| std::array::from_fn(|j| u[1] * dn_dr[i][j] + u[2] * db_dr[i][j]));
    let dd_dv = std::array::from_fn(|i| std::array::from_fn(|j| u[0] * dt_dw[i][j] + u[1] * dn_dw[i][j] + u[2] * (a[i][j] - b[i][j])));
    (d, axes, dd_dr, dd_dv)
}

/// The right-hand side `f`, `A = df/dy` and `B = df/du` at `t_s`, `y` (its first
/// [`STATE_LEN`] components; see the module's notes).
fn linearised<B: Bodies>(p: &Powered<'_, '_, B>, t_s: f64, y: &[f64]) -> ([f64; STATE_LEN], Mat7, [[f64; CONTROL_LEN]; STATE_LEN]) {
    let (r, v, m) = ([y[0], y[1], y[2]], [y[3], y[4], y[5]], y[6]);
    let mut g = [[0.0; 3]; 3];
    let a = p.force.acceleration(t_s, r, Some(&mut g));
    let mut f = [v[0], v[1], v[2], a[0], a[1], a[2], 0.0];
    let mut jac = [[0.0; STATE_LEN]; STATE_LEN];
    let mut bu = [[0.0; CONTROL_LEN]; STATE_LEN];
    for i in 0..3 {
        jac[i][3 + i] = 1.0;
        jac[3 + i][..3].copy_from_slice(&g[i]);
    }
    if p.lit {
        let (d, axes, dd_dr, dd_dv) = direction_jacobian(p.frame, p.u, r, v, &p.moon(t_s));
        let k = p.thrust_kn / m;
        for i in 0..3 {
            f[3 + i] += k * d[i];
            for j in 0..3 {
                jac[3 + i][j] += k * dd_dr[i][j];
                jac[3 + i][3 + j] = k * dd_dv[i][j];
                bu[3 + i][j] = k * axes[j][i];
            }
            jac[3 + i][6] = -k * d[i] / m;
        }
        let throttle = norm(p.u);
        if throttle > 0.0 {
            f[6] = -p.flow_kg_s;
            for j in 0..CONTROL_LEN {
                bu[6][j] = -p.flow_kg_s * p.u[j] / (throttle * throttle);
            }
        }
    }
    (f, jac, bu)
}

/// The state with its transition matrix and control partials (see the module's notes).
struct Variational<'f, 'b, B: Bodies>(Powered<'f, 'b, B>);

impl<B: Bodies> OdeSystem<SENS_LEN> for Variational<'_, '_, B> {
    fn rhs(&self, t: f64, y: &[f64; SENS_LEN], dydt: &mut [f64; SENS_LEN]) {
        let (f, jac, bu) = linearised(&self.0, t, y);
        dydt[..STATE_LEN].copy_from_slice(&f);
        for i in 0..STATE_LEN {
            for j in 0..STATE_LEN {
                dydt[PHI + STATE_LEN * i + j] = (0..STATE_LEN).map(|k| jac[i][k] * y[PHI + STATE_LEN * k + j]).sum();
            }
            for j in 0..CONTROL_LEN {
                dydt[PU + CONTROL_LEN * i + j] = bu[i][j] + (0..STATE_LEN).map(|k| jac[i][k] * y[PU + CONTROL_LEN * k + j]).sum::<f64>();
            }
        }
    }
}

/// The gradient in `r` (rad/km) and the rate at fixed `r` (rad/s) of `body`'s sunlit margin
/// at `t_s`, by central differences (see the module's notes).
fn margin_gradient<B: Bodies>(force: &Force<'_, B>, t_s: f64, r: Vec3, body: Occulter) -> (Vec3, f64) {
    let centre = |t: f64| match body {
        Occulter::Earth => [0.0; 3],
        Occulter::Moon => force.bodies.moon_km(t),
    };
    let g = |t: f64, r: Vec3| sunlit_margin_rad(r, force.bodies.sun_km(t), centre(t), body.radius_km());
    let h = MARGIN_STEP_REL * norm(sub(r, centre(t_s)));
    let gy = std::array::from_fn(|i| {
        let (mut p, mut m) = (r, r);
        p[i] += h;
        m[i] -= h;
        (g(t_s, p) - g(t_s, m)) / (2.0 * h)
    });
    let gt = (g(t_s + MARGIN_STEP_S, r) - g(t_s - MARGIN_STEP_S, r)) / (2.0 * MARGIN_STEP_S);
    (gy, gt)
}

/// Applies the saltation matrix of a shadow switch at `t_s` from `before`'s equations to
/// `after`'s to the sensitivities in `y` (see the module's notes).
fn saltation<B: Bodies>(before: &Powered<'_, '_, B>, after: &Powered<'_, '_, B>, t_s: f64, y: &mut [f64; SENS_LEN], body: Occulter) {
    if before.on == after.on {
        return;
    }
    let (fm, fp) = (before.rate(t_s, y), after.rate(t_s, y));
    let (gy, gt) = margin_gradient(before.force, t_s, [y[0], y[1], y[2]], body);
    let g_dot = gt + dot(gy, [fm[0], fm[1], fm[2]]);
    let jump: [f64; STATE_LEN] = std::array::from_fn(|i| (fp[i] - fm[i]) / g_dot);
    // Every column of Phi (7) and of P (3): c += (f+ - f-) (dg/dr . c_r) / g_dot.
    let columns = (0..STATE_LEN).map(|j| (PHI + j, STATE_LEN)).chain((0..CONTROL_LEN).map(|j| (PU + j, CONTROL_LEN)));
    for (first, stride) in columns {
        let s = (0..3).map(|k| gy[k] * y[first + stride * k]).sum::<f64>();
        for i in 0..STATE_LEN {
            y[first + stride * i] += jump[i] * s;
        }
    }
}
