//! The bodies an ephemeris leg feels (SPEC §8): the Earth at the origin, the Moon and the Sun
//! as point masses, seen from the Earth `t` seconds after the leg's departure.
//!
//! Three sources, one interface ([`Bodies`]):
//! - [`RealBodies`]: DE421 at a departure date, with DE421's GM values.
//! - [`ModelBodies`]: the tables' model (SPEC §1: circular coplanar Moon and Sun, the model's
//!   constants) laid in 3-D at a date: its plane is the real Moon's orbital plane at departure,
//!   its x axis the anti-Sun direction projected on that plane, its Moon starts at the real
//!   Moon's direction (the date's solar phase). A table leg is an exact solution of it.
//! - [`Blend`]: `(1 - s) model + s real` for positions, velocities and GM values: the homotopy
//!   parameter of the re-convergence ([`crate::leg`]).

use crate::constants::{GM_EARTH_DE421_KM3_S2, GM_MOON_DE421_KM3_S2, GM_SUN_DE421_KM3_S2};
use crate::ephemeris::{Ephemeris, Geometry, State, Vec3, cross, dot, unit};
use crate::error::{EphemError, Result};
use crate::time::TdbSeconds;
use moonhop_core::constants::{A_MOON, A_SUN, MU_EARTH, MU_MOON, MU_SUN, w_moon, w_sun};

/// Gravitational parameters, km^3/s^2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gm {
    pub earth: f64,
    pub moon: f64,
    pub sun: f64,
}

impl Gm {
    /// DE421's values ([`crate::constants`]).
    pub const DE421: Gm = Gm { earth: GM_EARTH_DE421_KM3_S2, moon: GM_MOON_DE421_KM3_S2, sun: GM_SUN_DE421_KM3_S2 };
    /// The tables' model (SPEC §1, `moonhop_core::constants`).
    pub const MODEL: Gm = Gm { earth: MU_EARTH, moon: MU_MOON, sun: MU_SUN };
}

/// Where the Moon and the Sun are, `t_s` seconds after departure (geocentric, ICRF axes).
pub trait Bodies: Sync {
    /// The Moon's state and the Sun's position.
    fn geometry(&self, t_s: f64) -> Geometry;
    /// The Sun's position alone (what the massless-Moon force needs).
    fn sun_km(&self, t_s: f64) -> Vec3 {
        self.geometry(t_s).sun_r_km
    }
    /// The gravitational parameters.
    fn gm(&self) -> Gm;
}

/// DE421 from a departure epoch.
#[derive(Debug, Clone, Copy)]
pub struct RealBodies<'a> {
    eph: &'a Ephemeris,
    t0_tdb_s: TdbSeconds,
}

impl<'a> RealBodies<'a> {
    /// The kernel's bodies from `t0_tdb_s` on, for legs of up to `max_days`: both ends are
    /// checked against the kernel's range here, once, so that evaluation inside cannot fail.
    pub fn new(eph: &'a Ephemeris, t0_tdb_s: TdbSeconds, max_days: f64) -> Result<Self> {
        if !(max_days.is_finite() && max_days >= 0.0) {
            return Err(EphemError::InvalidInput { name: "max_days", value: max_days.to_string(), reason: "must be finite and >= 0" });
        }
        eph.check_epoch(t0_tdb_s)?;
        eph.check_epoch(t0_tdb_s + max_days * 86_400.0)?;
        Ok(Self { eph, t0_tdb_s })
    }

    /// The departure epoch, TDB seconds past J2000.
    pub fn t0_tdb_s(&self) -> TdbSeconds {
        self.t0_tdb_s
    }
}

impl Bodies for RealBodies<'_> {
    fn geometry(&self, t_s: f64) -> Geometry {
        self.eph.geometry_unchecked(self.t0_tdb_s + t_s)
    }
    fn sun_km(&self, t_s: f64) -> Vec3 {
        self.eph.sun_unchecked(self.t0_tdb_s + t_s)
    }
    fn gm(&self) -> Gm {
        Gm::DE421
    }
}

/// The tables' model in 3-D: plane normal `h`, anti-Sun axis `a` at departure, `b = h x a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelBodies {
    pub a: Vec3,
    pub b: Vec3,
    pub h: Vec3,
    /// The Moon's solar phase at departure, rad.
    pub theta0_rad: f64,
}

impl ModelBodies {
    /// The model with plane normal `h` (any non-zero vector), anti-Sun axis along the part of
    /// `a` orthogonal to `h`, and solar phase `theta0_rad`.
    pub fn new(h: Vec3, a: Vec3, theta0_rad: f64) -> Self {
        let h = unit(h);
        let ah = dot(a, h);
        let a = unit([a[0] - ah * h[0], a[1] - ah * h[1], a[2] - ah * h[2]]);
        Self { a, b: cross(h, a), h, theta0_rad }
    }

    /// The model laid on the real geometry at a departure (see the module's notes): same orbital
    /// plane, same anti-Sun axis, same solar phase.
    pub fn at(real: &Geometry) -> Self {
        let f = real.moon_frame();
        let s = real.sun_r_km;
        Self::new(f.h_hat, [-s[0], -s[1], -s[2]], real.phase_rad())
    }

    fn in_plane(&self, x: f64, y: f64) -> Vec3 {
        [x * self.a[0] + y * self.b[0], x * self.a[1] + y * self.b[1], x * self.a[2] + y * self.b[2]]
    }
}

impl Bodies for ModelBodies {
    fn geometry(&self, t_s: f64) -> Geometry {
        let (wm, ws) = (w_moon(), w_sun());
        let (sm, cm) = (self.theta0_rad + wm * t_s).sin_cos();
        let (ss, cs) = (ws * t_s).sin_cos();
        let moon = State { r_km: self.in_plane(A_MOON * cm, A_MOON * sm), v_kms: self.in_plane(-wm * A_MOON * sm, wm * A_MOON * cm) };
        Geometry { moon, sun_r_km: self.in_plane(-A_SUN * cs, -A_SUN * ss) }
    }
    fn gm(&self) -> Gm {
        Gm::MODEL
    }
}

/// `(1 - s) model + s real`.
#[derive(Debug, Clone, Copy)]
pub struct Blend<'a, M: Bodies, R: Bodies> {
    pub model: &'a M,
    pub real: &'a R,
    pub s: f64,
}

fn lerp3(a: Vec3, b: Vec3, s: f64) -> Vec3 {
    [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])]
}

impl<M: Bodies, R: Bodies> Bodies for Blend<'_, M, R> {
    fn geometry(&self, t_s: f64) -> Geometry {
        let (m, r) = (self.model.geometry(t_s), self.real.geometry(t_s));
        Geometry {
            moon: State { r_km: lerp3(m.moon.r_km, r.moon.r_km, self.s), v_kms: lerp3(m.moon.v_kms, r.moon.v_kms, self.s) },
            sun_r_km: lerp3(m.sun_r_km, r.sun_r_km, self.s),
        }
    }
    fn sun_km(&self, t_s: f64) -> Vec3 {
        lerp3(self.model.sun_km(t_s), self.real.sun_km(t_s), self.s)
    }
    fn gm(&self) -> Gm {
        let (m, r, s) = (self.model.gm(), self.real.gm(), self.s);
        Gm { earth: m.earth + s * (r.earth - m.earth), moon: m.moon + s * (r.moon - m.moon), sun: m.sun + s * (r.sun - m.sun) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The model laid in 3-D is SPEC §1's model: the Moon's phase advances at wM - wS, its
    /// distance is aM, and it starts at the given phase from the anti-Sun axis.
    #[test]
    fn val_model_in_3d_keeps_the_planar_model() {
        let m = ModelBodies::new([0.3, -0.2, 0.9], [1.0, 2.0, 0.5], 1.1);
        for t in [0.0, 3.0e5, 2.0e6] {
            let g = m.geometry(t);
            let want = (1.1 + (w_moon() - w_sun()) * t).rem_euclid(std::f64::consts::TAU);
            assert!((g.phase_rad() - want).abs() < 1e-12, "t {t}: {} vs {want}", g.phase_rad());
            assert!((dot(g.moon.r_km, g.moon.r_km).sqrt() - A_MOON).abs() < 1e-8);
            assert!(dot(g.moon.r_km, m.h).abs() < 1e-8 && dot(g.sun_r_km, m.h).abs() < 1e-3);
        }
    }
}
