//! Frames of SPEC §6 and conversions between them.
//!
//! - `eci`: the model's Earth-centred inertial frame (Sun on -x at t = 0).
//! - `se-rot`: Earth-centred, rotating at `wS` with the Sun on -x; the frame the integrator uses.
//! - `moon-rot`: Earth-centred, rotating at `wM` with the Moon on +x.
//!
//! Rotating-frame velocities are velocities relative to the rotating axes:
//! `v_rot = R(-phi) (v - w z x r)`.

use crate::constants::{w_moon, w_sun};
use crate::error::{CoreError, Result};

/// An output frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// Earth-centred inertial.
    Eci,
    /// Earth-centred, Sun fixed on -x.
    SeRot,
    /// Earth-centred, Moon fixed on +x.
    MoonRot,
}

impl Frame {
    /// Parses `eci`, `se-rot` or `moon-rot`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "eci" => Ok(Self::Eci),
            "se-rot" => Ok(Self::SeRot),
            "moon-rot" => Ok(Self::MoonRot),
            other => Err(CoreError::UnknownFrame(other.to_string())),
        }
    }

    /// The frame's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Eci => "eci",
            Self::SeRot => "se-rot",
            Self::MoonRot => "moon-rot",
        }
    }
}

/// Rotates a state by `phi` about z into a frame rotating at `w` (position and relative velocity).
#[inline]
fn to_rotating(s: &[f64; 4], phi: f64, w: f64) -> [f64; 4] {
    let (sn, c) = phi.sin_cos();
    let (vx, vy) = (s[2] + w * s[1], s[3] - w * s[0]);
    [c * s[0] + sn * s[1], -sn * s[0] + c * s[1], c * vx + sn * vy, -sn * vx + c * vy]
}

#[inline]
fn from_rotating(s: &[f64; 4], phi: f64, w: f64) -> [f64; 4] {
    let (sn, c) = phi.sin_cos();
    let x = c * s[0] - sn * s[1];
    let y = sn * s[0] + c * s[1];
    let vx = c * s[2] - sn * s[3] - w * y;
    let vy = sn * s[2] + c * s[3] + w * x;
    [x, y, vx, vy]
}

/// Converts an `eci` state at time `t_s` to `se-rot`.
pub fn eci_to_se_rot(t_s: f64, s: &[f64; 4]) -> [f64; 4] {
    let w = w_sun();
    to_rotating(s, w * t_s, w)
}

/// Converts an `se-rot` state at time `t_s` to `eci`.
pub fn se_rot_to_eci(t_s: f64, s: &[f64; 4]) -> [f64; 4] {
    let w = w_sun();
    from_rotating(s, w * t_s, w)
}

/// Converts an `se-rot` state at time `t_s` to `frame` (`theta0_rad` places the Moon for `moon-rot`).
pub fn se_rot_to(frame: Frame, theta0_rad: f64, t_s: f64, s: &[f64; 4]) -> [f64; 4] {
    match frame {
        Frame::SeRot => *s,
        Frame::Eci => se_rot_to_eci(t_s, s),
        Frame::MoonRot => {
            let eci = se_rot_to_eci(t_s, s);
            let w = w_moon();
            to_rotating(&eci, theta0_rad + w * t_s, w)
        }
    }
}

/// The 4×4 matrix `T(t)` with `S_eci = T(t) S_se_rot` (linear in the state).
pub fn se_rot_to_eci_matrix(t_s: f64) -> [[f64; 4]; 4] {
    let w = w_sun();
    let (sn, c) = (w * t_s).sin_cos();
    // v = R v_rot + w K R rho, K = [[0,-1],[1,0]].
    [
        [c, -sn, 0.0, 0.0],
        [sn, c, 0.0, 0.0],
        [-w * sn, -w * c, c, -sn],
        [w * c, -w * sn, sn, c],
    ]
}

/// Multiplies two 4×4 matrices.
pub fn matmul4(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..4).map(|k| a[i][k] * b[k][j]).sum()))
}

/// Converts an STM between `se-rot` states (from 0 to `t_s`) into one between `eci` states.
pub fn stm_se_rot_to_eci(t_s: f64, phi_rot: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let w = w_sun();
    // T(0)^-1 = [[I, 0], [-w K, I]].
    let t0_inv = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, w, 1.0, 0.0],
        [-w, 0.0, 0.0, 1.0],
    ];
    matmul4(&matmul4(&se_rot_to_eci_matrix(t_s), phi_rot), &t0_inv)
}

/// An angle (deg) in [-180, 180).
pub fn wrap180_deg(x: f64) -> f64 {
    (x + 180.0).rem_euclid(360.0) - 180.0
}
