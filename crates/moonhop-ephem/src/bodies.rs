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
    /// The Moon's position alone (what the force with the Moon's gravity needs besides the
    /// Sun's).
    fn moon_km(&self, t_s: f64) -> Vec3 {
        self.geometry(t_s).moon.r_km
    }
    /// The gravitational parameters.
    fn gm(&self) -> Gm;
}

/// Node spacing of the Sun's table, s.
pub const SUN_TABLE_STEP_S: f64 = 6.0 * 3600.0;

/// The geocentric Sun tabulated at [`SUN_TABLE_STEP_S`] (positions and velocities from the
/// kernel) and read by cubic Hermite interpolation: ~10x cheaper than the three Chebyshev series
/// it replaces in every right-hand side. Its error is dominated by the Earth's monthly motion
/// about the barycentre (4,700 km at 2 pi / 27.3 d): `(w h)^4 / 384 x 4,700 km ~ 1e-4 km`, far
/// below what moves a trajectory (the Sun's tidal acceleration changes by ~4e-17 km/s^2 per
/// metre); `val_sun_table_matches_the_kernel` bounds it at 1e-3 km.
#[derive(Debug, Clone)]
pub(crate) struct SunTable {
    r: Vec<Vec3>,
    v: Vec<Vec3>,
}

impl SunTable {
    /// The Sun of the kernel from `t0` over `span_s` (both ends checked by the caller).
    fn new(eph: &Ephemeris, t0: TdbSeconds, span_s: f64) -> Self {
        Self::moved(eph, t0, span_s, 0.0)
    }

    /// The Sun moved along its orbit by `tau_s` ([`Ephemeris::sun_state_moved_unchecked`]) from
    /// `t0` over `span_s`; `t0 + tau_s` and `t0 + tau_s + span_s` checked by the caller.
    pub(crate) fn moved(eph: &Ephemeris, t0: TdbSeconds, span_s: f64, tau_s: f64) -> Self {
        let n = (span_s / SUN_TABLE_STEP_S).ceil() as usize + 2;
        // NOTE: the node past the span is clamped so that both of its epochs stay in the kernel.
        let last = eph.range_tdb_s().1 - tau_s.max(0.0);
        let (r, v) = (0..n).map(|k| eph.sun_state_moved_unchecked((t0 + k as f64 * SUN_TABLE_STEP_S).min(last), tau_s)).unzip();
        Self { r, v }
    }

    #[inline]
    pub(crate) fn at(&self, t_s: f64) -> Vec3 {
        let h = SUN_TABLE_STEP_S;
        let k = ((t_s / h).max(0.0) as usize).min(self.r.len() - 2);
        let u = t_s / h - k as f64;
        let (u2, u3) = (u * u, u * u * u);
        let (h00, h10, h01, h11) = (2.0 * u3 - 3.0 * u2 + 1.0, (u3 - 2.0 * u2 + u) * h, 3.0 * u2 - 2.0 * u3, (u3 - u2) * h);
        let (p0, m0, p1, m1) = (self.r[k], self.v[k], self.r[k + 1], self.v[k + 1]);
        [0, 1, 2].map(|i| h00 * p0[i] + h10 * m0[i] + h01 * p1[i] + h11 * m1[i])
    }
}

/// DE421 from a departure epoch.
#[derive(Debug, Clone)]
pub struct RealBodies<'a> {
    eph: &'a Ephemeris,
    t0_tdb_s: TdbSeconds,
    sun: SunTable,
}

impl<'a> RealBodies<'a> {
    /// The kernel's bodies from `t0_tdb_s` on, for legs of up to `max_days`: both ends are
    /// checked against the kernel's range here, once, so that evaluation inside cannot fail.
    pub fn new(eph: &'a Ephemeris, t0_tdb_s: TdbSeconds, max_days: f64) -> Result<Self> {
        if !(max_days.is_finite() && max_days >= 0.0) {
            return Err(EphemError::InvalidInput { name: "max_days", value: max_days.to_string(), reason: "must be finite and >= 0" });
        }
        eph.check_epoch(t0_tdb_s)?;
        check_flight_end(eph, t0_tdb_s, max_days, t0_tdb_s + max_days * 86_400.0)?;
        Ok(Self { eph, t0_tdb_s, sun: SunTable::new(eph, t0_tdb_s, max_days * 86_400.0) })
    }

    /// The kernel.
    pub fn ephemeris(&self) -> &'a Ephemeris {
        self.eph
    }

    /// The departure epoch, TDB s past J2000.
    pub fn t0_tdb_s(&self) -> TdbSeconds {
        self.t0_tdb_s
    }
}

/// Checks `tdb_s`, an epoch a flight of `max_days` from `t0_tdb_s` needs, against the kernel's
/// range; outside it, the error names the flight (its start and length) besides the date.
pub(crate) fn check_flight_end(eph: &Ephemeris, t0_tdb_s: TdbSeconds, max_days: f64, tdb_s: TdbSeconds) -> Result<()> {
    eph.check_epoch(tdb_s).map_err(|e| match e {
        EphemError::OutOfRange { date, start, end } => {
            let from = crate::time::to_utc_string(crate::time::from_tdb_seconds(t0_tdb_s));
            EphemError::OutOfRange { date: format!("{date} (needed by a flight of {max_days} d from {from})"), start, end }
        }
        e => e,
    })
}

impl Bodies for RealBodies<'_> {
    fn geometry(&self, t_s: f64) -> Geometry {
        self.eph.geometry_unchecked(self.t0_tdb_s + t_s)
    }
    fn sun_km(&self, t_s: f64) -> Vec3 {
        self.sun.at(t_s)
    }
    fn moon_km(&self, t_s: f64) -> Vec3 {
        self.eph.moon_position_unchecked(self.t0_tdb_s + t_s)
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
    fn sun_km(&self, t_s: f64) -> Vec3 {
        let (ss, cs) = (w_sun() * t_s).sin_cos();
        self.in_plane(-A_SUN * cs, -A_SUN * ss)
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

    /// The Sun's table against the kernel's Chebyshev series, at off-node times over 240 d.
    #[test]
    fn val_sun_table_matches_the_kernel() {
        let eph = crate::leg::tests_kernel();
        let t0 = 7.0e8;
        let b = RealBodies::new(&eph, t0, 240.0).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..5000 {
            let t = k as f64 * 240.0 * 86_400.0 / 5000.0 + 1234.5;
            let (a, e) = (b.sun_km(t), eph.geometry(t0 + t).unwrap().sun_r_km);
            worst = worst.max(dot([a[0] - e[0], a[1] - e[1], a[2] - e[2]], [a[0] - e[0], a[1] - e[1], a[2] - e[2]]).sqrt());
        }
        assert!(worst < 1e-3, "{worst} km");
        assert!(worst > 0.0);
    }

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
