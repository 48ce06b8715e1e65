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
//! moving, `r` held) with [`MARGIN_STEP_S`]; truncation and round-off are then estimated at
//! ~1e-10 and ~1e-12 of the gradient (the margin varies on the scale of that distance). A
//! coast's switch changes no rate (`f+ = f-`): `S = I`, only `B` switches. A grazing passage
//! (`dg/dt + (dg/dy) f- -> 0`) makes `S` unbounded, as the switch time's sensitivity truly
//! is.
//!
//! **Propellant.** When the mass reaches the dry mass the flight stops there
//! ([`crate::thrust::FlightStatus::PropellantExhausted`]). The partials returned are then
//! those of the stopped state as the end of a segment cut at the stop: `stm`, `du` of
//! `y(t_stop)` with `t_stop` held, `d_duration` the rate just before the stop (engine on),
//! `d_start` from the same identity. They are not the derivatives of a flight whose stop moves with the
//! parameters; the transcription keeps `m >= m_dry` as a constraint on its nodes (so that a
//! feasible point never stops), and these partials linearise that constraint where a trial
//! point overshoots it.

use crate::bodies::Bodies;
use crate::ephemeris::{State, Vec3, cross, dot, norm, sub};
use crate::error::Result;
use crate::propagate::Force;
use crate::shadow::{Occulter, sunlit_margin_rad};
use crate::thrust::{Flight, Powered, STATE_LEN, Segment, Settings, Spacecraft, ThrustFrame, Riders, check_flight, fly_with, lit_at};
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
    let mut riders = Partials { jumps, lit_end: lit0 };
    let (flight, y1) = fly_with(force, spacecraft, t0_s, y, std::slice::from_ref(segment), set, &mut riders)?;
    let mut stm = [[0.0; STATE_LEN]; STATE_LEN];
    let mut du = [[0.0; CONTROL_LEN]; STATE_LEN];
    for i in 0..STATE_LEN {
        stm[i].copy_from_slice(&y1[PHI + STATE_LEN * i..PHI + STATE_LEN * (i + 1)]);
        du[i].copy_from_slice(&y1[PU + CONTROL_LEN * i..PU + CONTROL_LEN * (i + 1)]);
    }
    let f0 = Powered::new(force, spacecraft, segment, lit0).rate(t0_s, &y0);
    let d_duration = Powered::new(force, spacecraft, segment, riders.lit_end).rate(flight.t_s, &flight.y);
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
            for (b, uj) in bu[6].iter_mut().zip(p.u) {
                *b = -p.flow_kg_s * uj / (throttle * throttle);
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
        // A's rows: 0-2 are (0, I, 0), so those of Phi' and P' are rows 3-5 of Phi and P; row
        // 6 is zero (the mass flow is constant), so row 6 of Phi' is zero and of P' is B's.
        for (first, cols, b) in [(PHI, STATE_LEN, None), (PU, CONTROL_LEN, Some(&bu))] {
            for j in 0..cols {
                let col: [f64; STATE_LEN] = std::array::from_fn(|k| y[first + cols * k + j]);
                for i in 0..3 {
                    dydt[first + cols * i + j] = col[3 + i];
                    dydt[first + cols * (3 + i) + j] = (0..STATE_LEN).map(|k| jac[3 + i][k] * col[k]).sum::<f64>();
                }
                dydt[first + cols * 6 + j] = 0.0;
                if let Some(b) = b {
                    for i in 0..STATE_LEN {
                        dydt[first + cols * i + j] += b[i][j];
                    }
                }
            }
        }
    }
}

/// The partials riding along the state: the variational equations, and the jumps at the
/// shadow switches (when `jumps`), noting whether the engine is lit at the end.
struct Partials {
    jumps: bool,
    lit_end: bool,
}

impl<'f, 'b: 'f, B: Bodies + 'b> Riders<'f, 'b, B, SENS_LEN> for Partials {
    type System = Variational<'f, 'b, B>;
    fn system(&self, engine: Powered<'f, 'b, B>) -> Self::System {
        Variational(engine)
    }
    fn switch(&mut self, before: &Powered<'f, 'b, B>, after: &Powered<'f, 'b, B>, t_s: f64, y: &mut [f64; SENS_LEN], body: Occulter) {
        self.lit_end = after.lit;
        if self.jumps {
            saltation(before, after, t_s, y, body);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bodies::RealBodies;
    use crate::ephemeris::unit;
    use crate::thrust::fly_segment;
    use crate::thrust::tests::{Case, Void, reference_cases};

    /// Central-difference steps of the 12 parameters: `r0` 1 km, `v0` 1e-5 km/s, `m0` 3e-3 kg,
    /// `u` 1e-3, the duration 1 s, the start epoch 10 s. Chosen by trying 0.3 to 10 times
    /// these: smaller, the integrator's noise over `2 h` grows as `1 / h` (in the mass and
    /// control columns first, whose partials move the end state least); larger, truncation
    /// grows as `h^2` (first in the mass row of the control, `|u|` being curved, ~5e-7 here,
    /// and in the start epoch near the Moon).
    const STEPS: [f64; 12] = [1.0, 1.0, 1.0, 1e-5, 1e-5, 1e-5, 3e-3, H_U, H_U, H_U, 1.0, 10.0];
    const H_U: f64 = 1e-3;
    /// The round-off of the end state's differences (km, km/s, kg): a block of partials whose
    /// change of the end state over the two steps is below `FLOOR / CD_REL` is compared with
    /// that change instead of its own.
    const FLOOR: [f64; 3] = [1e-9, 1e-12, 1e-13];
    /// Tolerated relative difference between the analytic partials and central differences.
    const CD_REL: f64 = 1e-6;
    /// The same near the Moon (the Moon-velocity arcs, one 20,000 km from it), where central
    /// differences meet a noise floor that no tolerance lowers (measured: in the mass and
    /// control columns they wander by 1e-5 between rtol 1e-12 and 1e-15 while the analytic
    /// partials stay within 1e-9 of each other, and the difference shrinks as `1 / h` when
    /// the steps grow). It is of the size that the epoch's rounding gives: ~7.2e8 s TDB is
    /// rounded to 1.2e-7 s in every evaluation of the Moon (1.2e-7 km at 1 km/s), ~1e-11
    /// km/s at the end.
    const CD_REL_NEAR_MOON: f64 = 5e-5;
    /// Tolerated relative difference across shadow switches.
    const CD_REL_SHADOW: f64 = 1e-6;
    /// Least relative difference the partials without the saltation must show.
    const NO_JUMP_REL: f64 = 1e-2;

    /// Settings with tolerances 100 times tighter than the defaults (rtol 1e-14) and the
    /// switches located to 1e-9 s, so that the integrator's noise over a central difference
    /// stays below ~1e-8 of the partials.
    fn tight() -> Settings {
        let tol = moonhop_core::Tolerances { rtol: 1e-14, atol_km: 1e-8, atol_kms: 1e-14, ..Default::default() };
        Settings { tol, event_tol_s: 1e-9, ..Settings::default() }
    }

    /// The end state of the segment with parameter `j` (0-6 `y0`, 7-9 `u`, 10 the duration,
    /// 11 the start epoch) moved by `h`, `(j, h) = shift`.
    fn end_state<B: Bodies>(force: &Force<'_, B>, sc: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], seg: &Segment, set: &Settings, shift: (usize, f64)) -> [f64; STATE_LEN] {
        let (j, h) = shift;
        let (mut t0, mut y, mut s) = (t0_s, y0, *seg);
        match j {
            0..7 => y[j] += h,
            7..10 => s.u[j - 7] += h,
            10 => s.duration_s += h,
            _ => t0 += h,
        }
        fly_segment(force, sc, t0, y, &s, set).unwrap().y
    }

    /// The analytic partials in parameter `j` (as [`end_state`]).
    fn column(s: &SegmentSensitivities, j: usize) -> [f64; STATE_LEN] {
        std::array::from_fn(|i| match j {
            0..7 => s.stm[i][j],
            7..10 => s.du[i][j - 7],
            10 => s.d_duration[i],
            _ => s.d_start[i],
        })
    }

    /// The largest relative difference between `sens` and central differences of the flight,
    /// over the blocks (r, v, m) of every parameter, and where it is.
    fn worst<B: Bodies>(force: &Force<'_, B>, sc: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], seg: &Segment, set: &Settings, sens: &SegmentSensitivities) -> (f64, String) {
        let names = ["x0", "y0", "z0", "vx0", "vy0", "vz0", "m0", "u1", "u2", "u3", "duration", "start"];
        let mut out = (0.0_f64, String::new());
        for (j, &h) in STEPS.iter().enumerate() {
            if out.0.is_nan() {
                break;
            }
            let (p, m) = (end_state(force, sc, t0_s, y0, seg, set, (j, h)), end_state(force, sc, t0_s, y0, seg, set, (j, -h)));
            let an = column(sens, j);
            for (b, rows) in [0..3, 3..6, 6..7].into_iter().enumerate() {
                let fd: Vec<f64> = rows.clone().map(|i| (p[i] - m[i]) / (2.0 * h)).collect();
                let diff = rows.clone().zip(&fd).map(|(i, f)| (f - an[i]).powi(2)).sum::<f64>().sqrt();
                let scale = rows.clone().map(|i| an[i] * an[i]).sum::<f64>().sqrt();
                let rel = diff / scale.max(FLOOR[b] / (2.0 * h * CD_REL));
                if rel >= out.0 || rel.is_nan() {
                    out = (rel, format!("d {} / d {}: {:?} vs {:?}", ["r", "v", "m"][b], names[j], &an[rows], fd));
                }
            }
        }
        out
    }

    /// A reference arc's start (its bodies an hour before, so that the start epoch can move)
    /// with the first segment's frame, `u` scaled by `throttle` and `duration_s`.
    fn arc<'e>(eph: &'e crate::ephemeris::Ephemeris, cases: &[Case], name: &str, throttle: f64, duration_s: f64) -> (RealBodies<'e>, Spacecraft, [f64; STATE_LEN], Segment) {
        let case = cases.iter().find(|c| c.name == name).unwrap();
        let bodies = RealBodies::new(eph, case.t0_tdb_s - 3600.0, duration_s / 86_400.0 + 1.0).unwrap();
        let mut y0 = case.y0;
        // Below the wet mass, so that the mass can move both ways.
        y0[6] -= 0.1;
        let seg = case.segments[0];
        (bodies, case.spacecraft, y0, Segment { u: seg.u.map(|x| throttle * x), duration_s, ..seg })
    }

    /// Every partial of a segment against central differences of the flight in DE421 with the
    /// Moon's gravity: thrust in ICRF, in the Earth-velocity and in the Moon-velocity frames
    /// (a direction with all three components, near the Moon), and a coast (whose control
    /// partials are those of a small thrust).
    #[test]
    fn val_partials_match_central_differences_in_de421() {
        let eph = crate::leg::tests_kernel();
        let cases = reference_cases();
        let set = tight();
        for (name, throttle, days, u, tol) in [
            ("icrf_moon_distance", 0.9, 3.0, None, CD_REL),
            ("earth_velocity", 0.9, 3.0, None, CD_REL),
            ("moon_velocity", 0.9, 1.0, Some(unit([-1.0, 0.4, -0.3])), CD_REL_NEAR_MOON),
            ("coast_between_arcs", 0.0, 2.0, None, CD_REL),
        ] {
            let (bodies, sc, y0, mut seg) = arc(&eph, &cases, name, throttle, days * 86_400.0);
            if let Some(u) = u {
                seg.u = u.map(|x| throttle * x);
            }
            let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
            let s = fly_segment_sensitivities(&force, &sc, 3600.0, y0, &seg, &set).unwrap();
            assert_eq!(s.flight, fly_segment(&force, &sc, 3600.0, y0, &seg, &set).unwrap(), "{name}: the same flight");
            let (rel, at) = worst(&force, &sc, 3600.0, y0, &seg, &set, &s);
            eprintln!("{name} ({:?}, {} shadow crossings): largest relative difference {rel:.2e} at {at}", seg.frame, s.flight.shadows.len());
            assert!(rel < tol, "{name}: {rel:.3e} at {at}");
        }
    }

    /// The Jacobians of the thrust direction in the velocity frames against central
    /// differences of [`ThrustFrame::to_icrf`] (steps 1e-3 km, 1e-9 km/s).
    #[test]
    fn val_direction_jacobian_matches_central_differences() {
        let moon = State { r_km: [3.8e5, 1.0e4, 2.0e3], v_kms: [-0.03, 1.0, 0.05] };
        let (r, v) = ([3.7e5, 3.0e4, 1.0e4], [0.2, 0.7, -0.4]);
        let u = [-0.5, 0.3, 0.6];
        let mut worst = 0.0_f64;
        for frame in [ThrustFrame::EarthVelocity, ThrustFrame::MoonVelocity] {
            let (d, _, dd_dr, dd_dv) = direction_jacobian(frame, u, r, v, &moon);
            assert_eq!(d, frame.to_icrf(u, r, v, &moon));
            for j in 0..6 {
                let h = if j < 3 { 1e-3 } else { 1e-9 };
                let at = |s: f64| {
                    let (mut r, mut v) = (r, v);
                    if j < 3 { r[j] += s } else { v[j - 3] += s }
                    frame.to_icrf(u, r, v, &moon)
                };
                let (p, m) = (at(h), at(-h));
                let an: Vec3 = std::array::from_fn(|i| if j < 3 { dd_dr[i][j] } else { dd_dv[i][j - 3] });
                let fd: Vec3 = std::array::from_fn(|i| (p[i] - m[i]) / (2.0 * h));
                let rel = norm(sub(an, fd)) / norm(an);
                worst = worst.max(rel);
                assert!(rel < 1e-6, "{frame:?} column {j}: {an:?} vs {fd:?}");
            }
        }
        eprintln!("direction Jacobians: largest relative difference {worst:.2e}");
    }

    /// Across the shadows: a solar-electric segment whose engine turns off in the Earth's
    /// shadow (ending inside it, or crossing it) in ICRF and in the Earth-velocity frame, and
    /// one through the Moon's shadow in the Moon-velocity frame. The partials with the
    /// saltation agree with central differences of the flight (whose switches move); without
    /// it they must not (the jump is what makes them right).
    #[test]
    fn val_saltation_at_shadow_switches_matches_central_differences() {
        let eph = crate::leg::tests_kernel();
        let cases = reference_cases();
        let set = tight();
        for (name, frame, u, duration_s, n_switches, tol) in [
            ("earth_shadow", ThrustFrame::Icrf, [0.0, 0.54, 0.72], 78_000.0, 1, CD_REL_SHADOW),
            ("earth_shadow", ThrustFrame::Icrf, [0.0, 0.54, 0.72], 100_000.0, 2, CD_REL_SHADOW),
            ("earth_shadow", ThrustFrame::EarthVelocity, [0.9, 0.1, -0.2], 100_000.0, 2, CD_REL_SHADOW),
            ("moon_shadow", ThrustFrame::MoonVelocity, [0.9, 0.0, 0.1], 30_000.0, 2, CD_REL_NEAR_MOON),
        ] {
            let (bodies, sc, y0, seg) = arc(&eph, &cases, name, 1.0, duration_s);
            let seg = Segment { frame, u, ..seg };
            assert!(sc.solar_electric);
            let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
            let with = fly_segment_sensitivities(&force, &sc, 3600.0, y0, &seg, &set).unwrap();
            assert_eq!(with.flight.shadows.len(), n_switches, "{name}: {:?}", with.flight.shadows);
            let (rel, at) = worst(&force, &sc, 3600.0, y0, &seg, &set, &with);
            let without = sensitivities(&force, &sc, 3600.0, y0, &seg, &set, false).unwrap();
            let (rel_without, at_without) = worst(&force, &sc, 3600.0, y0, &seg, &set, &without);
            eprintln!("{name} {frame:?} {duration_s} s, {n_switches} switches: with the jumps {rel:.2e} at {at}; without {rel_without:.2e} at {at_without}");
            assert!(rel < tol, "{name} {frame:?}: {rel:.3e} at {at}");
            assert!(rel_without > NO_JUMP_REL, "{name} {frame:?}: without the jumps only {rel_without:.3e} at {at_without}");
        }
    }

    /// Tolerated relative difference from the closed forms of free space.
    const FREE_REL: f64 = 1e-9;
    /// Tolerated magnitude where a closed form is zero: km, km/s, kg per unit of the
    /// parameter.
    const FREE_ZERO: [f64; 3] = [1e-9, 1e-12, 1e-12];

    /// In free space with thrust along a fixed ICRF direction `e` at throttle `s` for `T`,
    /// the partials are the rocket equation's: with `x = F s T / (c m0)` the propellant
    /// fraction, `dv = -c ln(1 - x)` and the distance `D = (c T / x) ((1 - x) ln(1 - x) + x)`
    /// along `e`, `d m1/d T = -F s / c`, `d m1/d m0 = 1`, `d v1/d m0 = -c x / ((1 - x) m0) e`,
    /// `d r1/d m0 = -(x / m0) D'(x) e` with `D'(x) = c T (-ln(1 - x) - x) / x^2`,
    /// `d v1/d u = phi I + s phi' e e^T` with `phi = dv / s` (and likewise `r1` with `D / s`),
    /// `d m1/d u = -(F / c) T e`; `r1 = r0 + v0 T + D e` with `d r1/d v0 = T I`; and the start
    /// epoch moves nothing. In the Earth-velocity frame along-track from a velocity along the
    /// thrust, the path is the same straight line and the mass and along-track partials are
    /// the same.
    #[test]
    fn val_free_space_partials_are_the_rocket_equation() {
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let sc = Spacecraft { solar_electric: false, ..Spacecraft::LUNAH_MAP };
        let (c, flow) = (sc.exhaust_speed_kms(), sc.mass_flow_kg_s());
        let (t, s, m0) = (20.0 * 86_400.0, 0.8, sc.wet_mass_kg - 0.5);
        let (q, x) = (flow * t / m0, flow * t * s / m0);
        let (dv, d) = (-c * (1.0 - x).ln(), c * t / x * ((1.0 - x) * (1.0 - x).ln() + x));
        let d_prime = c * t * (-(1.0 - x).ln() - x) / (x * x);
        let (phi, phi_prime) = (dv / s, c * q / ((1.0 - x) * s) + c * (1.0 - x).ln() / (s * s));
        let (psi, psi_prime) = (d / s, d_prime * q / s - d / (s * s));
        let m1 = m0 * (1.0 - x);
        let mut worst = 0.0_f64;
        for frame in [ThrustFrame::Icrf, ThrustFrame::EarthVelocity] {
            let (e, v0) = match frame {
                ThrustFrame::Icrf => (unit([0.2, -0.4, 0.9]), [0.1, -0.2, 0.3]),
                _ => ([0.0, 1.0, 0.0], [0.0, 1.5, 0.0]),
            };
            let u = if frame == ThrustFrame::Icrf { e.map(|x| s * x) } else { [s, 0.0, 0.0] };
            let y0 = [1e5, 0.0, 0.0, v0[0], v0[1], v0[2], m0];
            let got = fly_segment_sensitivities(&force, &sc, 0.0, y0, &Segment { frame, u, duration_s: t }, &Settings::default()).unwrap();
            assert_eq!(got.flight.status, crate::thrust::FlightStatus::Completed);
            let v1: Vec3 = std::array::from_fn(|i| v0[i] + dv * e[i]);
            let eye = |i: usize, j: usize| f64::from(u8::from(i == j));
            // The columns in closed form, with the parameter's index in `column` (in the
            // Earth-velocity frame: the mass, the duration, the start and the along-track
            // control only).
            let mut want: Vec<(usize, [f64; STATE_LEN])> = vec![
                (6, std::array::from_fn(|i| match i {
                    0..3 => -(x / m0) * d_prime * e[i],
                    3..6 => -c * x / ((1.0 - x) * m0) * e[i - 3],
                    _ => 1.0,
                })),
                (10, std::array::from_fn(|i| match i {
                    0..3 => v1[i],
                    3..6 => sc.thrust_n * 1e-3 * s / m1 * e[i - 3],
                    _ => -flow * s,
                })),
                (11, [0.0; STATE_LEN]),
            ];
            let control = |j: usize, ej: f64| -> [f64; STATE_LEN] {
                std::array::from_fn(|i| match i {
                    0..3 => psi * eye(i, j) + s * psi_prime * e[i] * ej,
                    3..6 => phi * eye(i - 3, j) + s * phi_prime * e[i - 3] * ej,
                    _ => -flow * t * ej,
                })
            };
            if frame == ThrustFrame::Icrf {
                for j in 0..6 {
                    want.push((j, std::array::from_fn(|i| eye(i, j) + if j >= 3 && i < 3 { t * eye(i, j - 3) } else { 0.0 })));
                }
                want.extend((0..3).map(|j| (7 + j, control(j, e[j]))));
            } else {
                // Along-track: d = u1 T with T = e, so d (v1, r1) / d u1 = (phi + s phi') e.
                want.push((7, std::array::from_fn(|i| match i {
                    0..3 => (psi + s * psi_prime) * e[i],
                    3..6 => (phi + s * phi_prime) * e[i - 3],
                    _ => -flow * t,
                })));
            }
            for (j, w) in want {
                let g = column(&got, j);
                for (b, rows) in [0..3, 3..6, 6..7].into_iter().enumerate() {
                    let diff = rows.clone().map(|i| (g[i] - w[i]).powi(2)).sum::<f64>().sqrt();
                    let scale = rows.clone().map(|i| w[i] * w[i]).sum::<f64>().sqrt();
                    if scale == 0.0 {
                        assert!(diff < FREE_ZERO[b], "{frame:?} column {j} block {b}: {:?} vs 0", &g[rows]);
                    } else {
                        worst = worst.max(diff / scale);
                        assert!(diff < FREE_REL * scale, "{frame:?} column {j} block {b}: {:?} vs {:?}", &g[rows.clone()], &w[rows]);
                    }
                }
            }
        }
        eprintln!("free space: largest relative difference from the closed forms {worst:.2e}");
    }

    /// A segment that runs out of propellant returns the partials of the state where it
    /// stopped as the end of a segment cut there: the same (to 1e-6) as those of a segment
    /// whose duration ends a microsecond before the stop (or within 1e-12 where they are
    /// round-off: the start epoch moves nothing in free space), with the engine's rate there.
    #[test]
    fn val_exhausted_segment_partials_are_the_stopped_states() {
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let sc = Spacecraft { solar_electric: false, ..Spacecraft::LUNAH_MAP };
        let set = Settings::default();
        let y0 = [1e5, 0.0, 0.0, 0.1, 0.2, 0.0, sc.wet_mass_kg];
        let t_empty = sc.propellant_kg / sc.mass_flow_kg_s();
        let seg = Segment { frame: ThrustFrame::Icrf, u: [0.0, 0.6, 0.8], duration_s: 2.0 * t_empty };
        let stopped = fly_segment_sensitivities(&force, &sc, 0.0, y0, &seg, &set).unwrap();
        assert_eq!(stopped.flight.status, crate::thrust::FlightStatus::PropellantExhausted { segment: 0 });
        let cut = Segment { duration_s: stopped.flight.t_s - 1e-6, ..seg };
        let before = fly_segment_sensitivities(&force, &sc, 0.0, y0, &cut, &set).unwrap();
        assert_eq!(before.flight.status, crate::thrust::FlightStatus::Completed);
        for j in 0..12 {
            let (a, b) = (column(&stopped, j), column(&before, j));
            for i in 0..STATE_LEN {
                assert!((a[i] - b[i]).abs() <= 1e-6 * b[i].abs() + 1e-12, "column {j} row {i}: {} vs {}", a[i], b[i]);
            }
        }
        assert!((stopped.d_duration[6] + sc.mass_flow_kg_s()).abs() < 1e-18);
    }
}
