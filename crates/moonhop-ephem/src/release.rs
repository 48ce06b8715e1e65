//! A release ("bus stop") flown in DE421 to its first lunar flyby (SPEC §8, §10).
//!
//! A launch provider gives a deployment as a geocentric state at an epoch, or as Keplerian
//! elements about the Earth. [`first_periapsis`] flies it with the Earth, the Sun and the
//! Moon as point masses ([`Force`] with the Moon's gravity, DE421's GM values) until its first
//! periapsis about the Moon inside the Moon's sphere of influence
//! (`moonhop_core::constants::moon_soi_km`): the first sign change, from negative to positive,
//! of `(r - rM) . (v - vM)` while `|r - rM| < SOI`, located on the integrator's dense output by
//! Brent's method to [`Settings::event_tol_s`]. A chain, or a low-thrust design, then starts
//! from the flyby that really happens.
//!
//! Elements: `a` (km; negative for a hyperbola), `e`, `i`, RAAN, argument of perigee and true
//! anomaly (deg) in EME2000, taken as ICRF: the frame bias between the two (~0.02 arcsec) moves
//! a 400,000 km apogee by 0.04 km, below anything that matters here. With `p = a (1 - e^2)`:
//! `r = p / (1 + e cos nu)`, perifocal position `r (cos nu, sin nu, 0)` and velocity
//! `sqrt(mu / p) (-sin nu, e + cos nu, 0)`, rotated by `R3(-RAAN) R1(-i) R3(-argp)` (Vallado,
//! *Fundamentals of Astrodynamics and Applications*, 4th ed., algorithm 10, COE2RV), with the
//! `mu` the elements were written with (Horyu-VI's: 398,600.4418 km^3/s^2).
//!
//! The flyby is reported as shoot.rs reports its periapses: the osculating selenocentric
//! hyperbola (DE421's `muM`), its B-plane on the incoming asymptote
//! ([`crate::orientation::b_plane_km`]), its plane's inclinations to the lunar equator and the
//! ecliptic; and, for a chain search, the incoming v-infinity vector in the Moon's orbital
//! frame and in the tables' in-plane local form (`moonhop_chains::search::vinf_local` of the
//! speed, `lat_f = atan2(v . Vhat, |v . Rhat|)` and the arrival subscript from the sign of
//! `v . Rhat`, as [`crate::leg`] decomposes a real arrival; `beta_f = asin(v . Hhat / |v|)`).

use crate::bodies::{Bodies, Gm, RealBodies};
use crate::ephemeris::{Ephemeris, MoonFrame, Vec3, cross, dot, norm, sub};
use crate::error::{EphemError, Result};
use crate::orientation::{angle_deg, asymptote, b_plane_km, eccentricity_vector, ecliptic_pole, moon_pole};
use crate::propagate::{Force, Plain, ode, options};
use crate::time::{TdbSeconds, from_tdb_seconds, to_utc_string};
use moonhop_core::constants::{R_EARTH, R_MOON, SECONDS_PER_DAY, moon_soi_km};
use moonhop_core::{Subscript, Tolerances};
use moonhop_ode::roots::brent;
use moonhop_ode::{Dop853, StepOutcome};

/// GM of the Earth the Horyu-VI release (Eq. (1) of its trajectory paper) was written with,
/// km^3/s^2 (EGM96 / WGS 84).
pub const MU_EARTH_HORYU_KM3_S2: f64 = 398_600.441_8;

/// GM of the Moon of the flyby's osculating hyperbola (DE421), km^3/s^2.
const MU_MOON: f64 = Gm::DE421.moon;

/// Keplerian elements about the Earth (EME2000 = ICRF here, see the module's notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elements {
    /// Semi-major axis, km (negative for a hyperbola).
    pub a_km: f64,
    /// Eccentricity.
    pub e: f64,
    pub i_deg: f64,
    pub raan_deg: f64,
    /// Argument of perigee.
    pub argp_deg: f64,
    /// True anomaly.
    pub nu_deg: f64,
}

pub(crate) fn invalid(name: &'static str, value: impl std::fmt::Display, reason: &'static str) -> EphemError {
    EphemError::InvalidInput { name, value: value.to_string(), reason }
}

impl Elements {
    /// Checks the elements and `mu_km3_s2`: finite, `e >= 0`, an ellipse (`e < 1`) with
    /// `a > 0`, a hyperbola (`e > 1`) with `a < 0` and a true anomaly inside its asymptotes,
    /// no parabola (`e = 1` has no semi-major axis), `mu > 0`.
    pub fn validate(&self, mu_km3_s2: f64) -> Result<()> {
        for (name, v) in [
            ("a_km", self.a_km),
            ("e", self.e),
            ("i_deg", self.i_deg),
            ("raan_deg", self.raan_deg),
            ("argp_deg", self.argp_deg),
            ("nu_deg", self.nu_deg),
            ("mu_km3_s2", mu_km3_s2),
        ] {
            if !v.is_finite() {
                return Err(invalid(name, v, "must be finite"));
            }
        }
        if !(mu_km3_s2 > 0.0) {
            return Err(invalid("mu_km3_s2", mu_km3_s2, "must be > 0"));
        }
        let (a, e) = (self.a_km, self.e);
        if e < 0.0 {
            return Err(invalid("e", e, "must be >= 0"));
        }
        if e == 1.0 {
            return Err(invalid("e", e, "a parabola has no semi-major axis: give the state instead"));
        }
        if e < 1.0 && !(a > 0.0) {
            return Err(invalid("a_km", a, "must be > 0 for an ellipse (e < 1)"));
        }
        if e > 1.0 && !(a < 0.0) {
            return Err(invalid("a_km", a, "must be < 0 for a hyperbola (e > 1)"));
        }
        if 1.0 + e * self.nu_deg.to_radians().cos() <= 0.0 {
            return Err(invalid("nu_deg", self.nu_deg, "lies beyond the hyperbola's asymptotes (1 + e cos nu <= 0)"));
        }
        Ok(())
    }

    /// The geocentric position (km) and velocity (km/s) of the elements, for `mu_km3_s2`
    /// (see the module's notes), after [`Self::validate`].
    pub fn to_state(&self, mu_km3_s2: f64) -> Result<(Vec3, Vec3)> {
        self.validate(mu_km3_s2)?;
        let p = self.a_km * (1.0 - self.e * self.e);
        let (sn, cn) = self.nu_deg.to_radians().sin_cos();
        let r = p / (1.0 + self.e * cn);
        let k = (mu_km3_s2 / p).sqrt();
        let (rp, vp) = ([r * cn, r * sn, 0.0], [-k * sn, k * (self.e + cn), 0.0]);
        let (so, co) = self.raan_deg.to_radians().sin_cos();
        let (si, ci) = self.i_deg.to_radians().sin_cos();
        let (sw, cw) = self.argp_deg.to_radians().sin_cos();
        // Columns of R3(-RAAN) R1(-i) R3(-argp): the perifocal P and Q axes in ICRF.
        let pa = [co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si];
        let qa = [-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si];
        let rot = |x: Vec3| [0, 1, 2].map(|j| x[0] * pa[j] + x[1] * qa[j]);
        Ok((rot(rp), rot(vp)))
    }
}

/// A release: geocentric ICRF position (km) and velocity (km/s) at a TDB epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Release {
    pub tdb_s: TdbSeconds,
    pub r_km: Vec3,
    pub v_kms: Vec3,
}

impl Release {
    /// The release of a Cartesian state (finite numbers; the ephemeris checks are
    /// [`Self::check`]'s).
    pub fn from_state(tdb_s: TdbSeconds, r_km: Vec3, v_kms: Vec3) -> Result<Self> {
        if !tdb_s.is_finite() {
            return Err(invalid("epoch", tdb_s, "must be finite"));
        }
        if let Some(x) = r_km.iter().find(|x| !x.is_finite()) {
            return Err(invalid("release position", x, "must be finite"));
        }
        if let Some(x) = v_kms.iter().find(|x| !x.is_finite()) {
            return Err(invalid("release velocity", x, "must be finite"));
        }
        Ok(Self { tdb_s, r_km, v_kms })
    }

    /// The release of Keplerian elements written with `mu_km3_s2` ([`Elements::to_state`]).
    pub fn from_elements(tdb_s: TdbSeconds, elements: &Elements, mu_km3_s2: f64) -> Result<Self> {
        let (r, v) = elements.to_state(mu_km3_s2)?;
        Self::from_state(tdb_s, r, v)
    }

    /// The state as six numbers (r, v).
    pub fn state(&self) -> [f64; 6] {
        [self.r_km[0], self.r_km[1], self.r_km[2], self.v_kms[0], self.v_kms[1], self.v_kms[2]]
    }

    /// Checks the release against the kernel: its epoch inside the kernel's range, its position
    /// outside the Earth (`|r| > R_EARTH`) and outside the Moon at the epoch.
    pub fn check(&self, eph: &Ephemeris) -> Result<()> {
        eph.check_epoch(self.tdb_s)?;
        let r = norm(self.r_km);
        if !(r > R_EARTH) {
            return Err(invalid("release position", format!("{r:.3} km from the Earth's centre"), "lies inside the Earth (R_EARTH = 6378.137 km)"));
        }
        let m = eph.geometry(self.tdb_s)?.moon;
        let d = norm(sub(self.r_km, m.r_km));
        if !(d > R_MOON) {
            return Err(invalid("release position", format!("{d:.3} km from the Moon's centre"), "lies inside the Moon (R_MOON = 1737.4 km)"));
        }
        Ok(())
    }
}

/// Longest flight [`first_periapsis`] searches, days.
pub const MAX_DAYS: f64 = 400.0;

/// Settings of [`first_periapsis`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Longest flight searched, days (60).
    pub max_days: f64,
    /// Integrator tolerances (`Tolerances::default()`: rtol 1e-12).
    pub tol: Tolerances,
    /// Location tolerance of the periapsis (and of the perigees checked for an impact) on the
    /// dense output, s (1e-6).
    pub event_tol_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self { max_days: 60.0, tol: Tolerances::default(), event_tol_s: 1e-6 }
    }
}

impl Settings {
    /// Checks the settings: `max_days` finite and > 0, `event_tol_s` finite and > 0, the
    /// integrator's tolerances positive.
    pub fn validate(&self) -> Result<()> {
        if !(self.max_days.is_finite() && self.max_days > 0.0 && self.max_days <= MAX_DAYS) {
            return Err(invalid("max_days", self.max_days, "must be finite, > 0 and at most 400"));
        }
        if !(self.event_tol_s.is_finite() && self.event_tol_s > 0.0) {
            return Err(invalid("event_tol_s", self.event_tol_s, "must be finite and > 0"));
        }
        check_tolerances(&self.tol)
    }
}

/// Checks an integrator's tolerances: `rtol`, `atol_km` and `atol_kms` finite and > 0.
pub(crate) fn check_tolerances(t: &Tolerances) -> Result<()> {
    if !(t.rtol.is_finite() && t.rtol > 0.0 && t.atol_km.is_finite() && t.atol_km > 0.0 && t.atol_kms.is_finite() && t.atol_kms > 0.0) {
        return Err(invalid("tolerances", format!("rtol {} atol {} km {} km/s", t.rtol, t.atol_km, t.atol_kms), "must be finite and > 0"));
    }
    Ok(())
}

/// The first lunar periapsis of a release.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstFlyby {
    /// Epoch of the periapsis, TDB s past J2000, and time since the release, s.
    pub tdb_s: TdbSeconds,
    pub since_release_s: f64,
    /// Geocentric ICRF state there, km and km/s.
    pub r_km: Vec3,
    pub v_kms: Vec3,
    /// Selenocentric ICRF state there (relative to DE421's Moon), km and km/s.
    pub rho_km: Vec3,
    pub u_kms: Vec3,
    /// Periapsis altitude above the Moon's mean radius `R_MOON`, km.
    pub alt_km: f64,
    /// Speed relative to the Moon, km/s.
    pub speed_kms: f64,
    /// Eccentricity of the osculating selenocentric orbit (DE421's `muM`).
    pub ecc: f64,
    /// True when the osculating orbit is bound to the Moon (`ecc < 1`): the release is already
    /// captured, and the v-infinity fields below are NaN.
    pub captured: bool,
    /// Osculating v-infinity, km/s.
    pub vinf_kms: f64,
    /// The incoming v-infinity vector (the incoming asymptote's direction times `vinf_kms`),
    /// ICRF, km/s.
    pub vinf_in_icrf_kms: Vec3,
    /// The same in the Moon's orbital frame at the periapsis (`Rhat`, `Vhat`, `Hhat`, SPEC §8).
    pub vinf_in_moon_frame_kms: Vec3,
    /// Its in-plane form in the tables' local basis (`Rhat`, `Vhat`), of magnitude
    /// `vinf_kms`: an arrival as the chain search takes it.
    pub vinf_local_kms: [f64; 2],
    /// Latitude and subscript of that arrival on the v-infinity globe (SPEC §2).
    pub lat_f_deg: f64,
    pub arrival: Subscript,
    /// Out-of-plane angle `asin(v . Hhat / |v|)`, deg.
    pub beta_f_deg: f64,
    /// B-plane parameters of the incoming asymptote, km ([`b_plane_km`]).
    pub b_t_km: f64,
    pub b_r_km: f64,
    /// Inclination of the orbit's plane (`rho x u`) to the lunar equator and the ecliptic, deg.
    pub incl_lunar_equator_deg: f64,
    pub incl_ecliptic_deg: f64,
    /// The Moon's solar phase at the periapsis, deg in [0, 360).
    pub theta_deg: f64,
}

/// The osculating eccentricity of `rho`, `u` about `mu`.
fn eccentricity(rho: Vec3, u: Vec3, mu: f64) -> f64 {
    norm(eccentricity_vector(rho, u, mu))
}

/// What a step of the flight can meet.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    Perigee,
    Perilune,
    InsideEarth,
    InsideMoon,
}

fn utc(tdb_s: TdbSeconds) -> String {
    to_utc_string(from_tdb_seconds(tdb_s))
}

/// The release flown in DE421 with the Moon's gravity to its first periapsis about the Moon
/// inside the Moon's sphere of influence (see the module's notes).
///
/// Errors (one line each): a bad release or settings; the release impacts the Earth (a perigee
/// below `R_EARTH`) or the Moon (a lunar periapsis below `R_MOON`) first; no lunar periapsis
/// inside the sphere of influence within `max_days` (with the closest approach to the Moon and
/// its date).
pub fn first_periapsis(eph: &Ephemeris, release: &Release, set: &Settings) -> Result<FirstFlyby> {
    set.validate()?;
    let release = Release::from_state(release.tdb_s, release.r_km, release.v_kms)?;
    release.check(eph)?;
    let real = RealBodies::new(eph, release.tdb_s, set.max_days)?;
    first_periapsis_with(eph, &real, &release, set)
}

/// [`first_periapsis`] among other bodies than DE421's own (e.g. the Sun moved,
/// [`crate::sun_moved::SunMoved`]): `bodies`' clock starts at the release's epoch and covers
/// `set.max_days` (the bodies check it when they are built), and the reported solar phase is
/// theirs.
pub fn first_periapsis_with<B: Bodies>(eph: &Ephemeris, bodies: &B, release: &Release, set: &Settings) -> Result<FirstFlyby> {
    set.validate()?;
    let release = Release::from_state(release.tdb_s, release.r_km, release.v_kms)?;
    release.check(eph)?;
    let t0 = release.tdb_s;
    let t_end = set.max_days * SECONDS_PER_DAY;
    let force = Force { bodies, gm: bodies.gm(), moon_gravity: true };
    let soi = moon_soi_km();
    let sys = Plain(&force);
    let mut st = Dop853::new(&sys, 0.0, release.state(), t_end, options(&set.tol)).map_err(ode)?;
    // The relative state to the kernel's Moon, its radial rate (g_moon) and the geocentric one.
    let rel = |t: f64, y: &[f64; 6]| {
        let m = bodies.geometry(t).moon;
        (sub([y[0], y[1], y[2]], m.r_km), sub([y[3], y[4], y[5]], m.v_kms))
    };
    let g_moon = |t: f64, y: &[f64; 6]| {
        let (rho, u) = rel(t, y);
        dot(rho, u)
    };
    let g_earth = |y: &[f64; 6]| y[0] * y[3] + y[1] * y[4] + y[2] * y[5];
    let y0 = release.state();
    let (mut gm0, mut ge0) = (g_moon(0.0, &y0), g_earth(&y0));
    // Closest approach to the Moon seen so far (at step ends and lunar periapses): km, s.
    let mut closest = (norm(rel(0.0, &y0).0), 0.0);
    let since = |t: f64| format!("{} ({:.3} d after release)", utc(t0 + t), t / SECONDS_PER_DAY);
    loop {
        let done = st.step().map_err(ode)? == StepOutcome::ReachedEnd;
        let (ta, tb) = (st.t_prev(), st.t());
        let yb = *st.y();
        let (gm1, ge1) = (g_moon(tb, &yb), g_earth(&yb));
        // The events of this step in time order: a perigee (r . v from - to +), a lunar
        // periapsis (from - to +), and a step that ends inside the Earth or the Moon.
        let mut events: Vec<(f64, Event)> = Vec::new();
        if ge0 < 0.0 && ge1 >= 0.0 {
            let t = brent(|s| st.dense(s).map(|y| g_earth(&y)), ta, tb, ge0, ge1, set.event_tol_s).map_err(ode)?;
            events.push((t, Event::Perigee));
        }
        if gm0 < 0.0 && gm1 >= 0.0 {
            let t = brent(|s| st.dense(s).map(|y| g_moon(s, &y)), ta, tb, gm0, gm1, set.event_tol_s).map_err(ode)?;
            events.push((t, Event::Perilune));
        }
        let (rho_b, _) = rel(tb, &yb);
        let (rb, db) = (norm([yb[0], yb[1], yb[2]]), norm(rho_b));
        if rb < R_EARTH {
            events.push((tb, Event::InsideEarth));
        }
        if db < R_MOON {
            events.push((tb, Event::InsideMoon));
        }
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        // An impact: the first surface crossing in [ta, t] (outside at ta, inside at t),
        // reported with the osculating periapsis about the body there.
        let impact = |st: &mut Dop853<&Plain<'_, '_, B>, 6>, moon: bool, t: f64| -> EphemError {
            let above = |s: f64, y: &[f64; 6]| if moon { norm(rel(s, y).0) - R_MOON } else { norm([y[0], y[1], y[2]]) - R_EARTH };
            let crossing = (|| {
                let (ya, yt) = (st.dense(ta)?, st.dense(t)?);
                brent(|s| st.dense(s).map(|y| above(s, &y)), ta, t, above(ta, &ya), above(t, &yt), set.event_tol_s)
            })();
            let tc = crossing.unwrap_or(t);
            let y = st.dense(tc).unwrap_or(yb);
            let (p, w, mu, body, radius) = if moon {
                let (rho, u) = rel(tc, &y);
                (rho, u, MU_MOON, "Moon", R_MOON)
            } else {
                ([y[0], y[1], y[2]], [y[3], y[4], y[5]], Gm::DE421.earth, "Earth", R_EARTH)
            };
            let h = norm(cross(p, w));
            let rp = h * h / (mu * (1.0 + eccentricity(p, w, mu)));
            EphemError::InvalidInput {
                name: "release",
                value: format!(
                    "it reaches the {body}'s surface on {}, its osculating periapsis {rp:.1} km from the {body}'s centre ({:.1} km below its radius {radius} km)",
                    since(tc),
                    radius - rp
                ),
                reason: if moon { "impacts the Moon before any lunar flyby" } else { "impacts the Earth before any lunar flyby" },
            }
        };
        for (t, ev) in events {
            match ev {
                Event::InsideEarth => return Err(impact(&mut st, false, t)),
                Event::InsideMoon => return Err(impact(&mut st, true, t)),
                Event::Perigee => {
                    let y = st.dense(t).map_err(ode)?;
                    if norm([y[0], y[1], y[2]]) < R_EARTH {
                        return Err(impact(&mut st, false, t));
                    }
                }
                Event::Perilune => {
                    let y = st.dense(t).map_err(ode)?;
                    let (rho, u) = rel(t, &y);
                    let d = norm(rho);
                    if d < closest.0 {
                        closest = (d, t);
                    }
                    if d >= soi {
                        continue;
                    }
                    if d < R_MOON {
                        return Err(impact(&mut st, true, t));
                    }
                    return Ok(describe(bodies, t0, t, y, rho, u));
                }
            }
        }
        if db < closest.0 {
            closest = (db, tb);
        }
        if done {
            return Err(invalid(
                "release",
                format!(
                    "closest approach to the Moon {:.1} km on {}, within max_days = {}",
                    closest.0,
                    since(closest.1),
                    set.max_days
                ),
                "no lunar periapsis inside the Moon's sphere of influence (moon_soi_km)",
            ));
        }
        (gm0, ge0) = (gm1, ge1);
    }
}

fn describe<B: Bodies>(bodies: &B, t0: TdbSeconds, t: f64, y: [f64; 6], rho: Vec3, u: Vec3) -> FirstFlyby {
    let tdb = t0 + t;
    let g = bodies.geometry(t);
    let f = MoonFrame::from_state(&g.moon);
    let r = norm(rho);
    let ecc = eccentricity(rho, u, MU_MOON);
    let captured = !(ecc > 1.0);
    let energy2 = dot(u, u) - 2.0 * MU_MOON / r;
    let vinf = if !captured && energy2 > 0.0 { energy2.sqrt() } else { f64::NAN };
    let s = asymptote(rho, u, MU_MOON, true);
    let w = s.map(|x| vinf * x);
    let (vr, vv, vh) = (dot(w, f.r_hat), dot(w, f.v_hat), dot(w, f.h_hat));
    let arrival = if vr > 0.0 { Subscript::Outward } else { Subscript::Inward };
    let lat_f_deg = vv.atan2(vr.abs()).to_degrees();
    let local = if vinf.is_finite() { moonhop_chains::search::vinf_local(vinf, lat_f_deg, arrival) } else { [f64::NAN; 2] };
    let (b_t_km, b_r_km) = b_plane_km(rho, u, MU_MOON, true);
    let h = cross(rho, u);
    FirstFlyby {
        tdb_s: tdb,
        since_release_s: t,
        r_km: [y[0], y[1], y[2]],
        v_kms: [y[3], y[4], y[5]],
        rho_km: rho,
        u_kms: u,
        alt_km: r - R_MOON,
        speed_kms: norm(u),
        ecc,
        captured,
        vinf_kms: vinf,
        vinf_in_icrf_kms: w,
        vinf_in_moon_frame_kms: [vr, vv, vh],
        vinf_local_kms: local,
        lat_f_deg: if vinf.is_finite() { lat_f_deg } else { f64::NAN },
        arrival,
        beta_f_deg: (vh / vinf).clamp(-1.0, 1.0).asin().to_degrees(),
        b_t_km,
        b_r_km,
        incl_lunar_equator_deg: angle_deg(h, moon_pole(tdb)),
        incl_ecliptic_deg: angle_deg(h, ecliptic_pole()),
        theta_deg: g.phase_deg(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ephemeris::unit;
    use crate::leg::tests_kernel as kernel;
    use crate::time::parse_tdb_seconds;

    const MU: f64 = MU_EARTH_HORYU_KM3_S2;
    /// Agreement of two computations of one quantity in double precision, relative.
    const TIGHT_REL: f64 = 1e-12;

    fn horyu() -> Elements {
        Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 }
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
    }

    /// At perigee and apogee the radius is `a (1 -+ e)`, the speed vis-viva's
    /// `sqrt(mu (2/r - 1/a))` and normal to the radius; the angular momentum is
    /// `sqrt(mu a (1 - e^2))` along `(sin i sin RAAN, -sin i cos RAAN, cos i)`; the perigee lies
    /// `argp` from the ascending node `(cos RAAN, sin RAAN, 0)` in the plane.
    #[test]
    fn val_elements_to_state_at_the_apsides() {
        let el = horyu();
        let (a, e) = (el.a_km, el.e);
        let (i, o, w) = (el.i_deg.to_radians(), el.raan_deg.to_radians(), el.argp_deg.to_radians());
        let hdir = [i.sin() * o.sin(), -i.sin() * o.cos(), i.cos()];
        let node = [o.cos(), o.sin(), 0.0];
        for (nu, rw) in [(0.0, a * (1.0 - e)), (180.0, a * (1.0 + e))] {
            let (r, v) = Elements { nu_deg: nu, ..el }.to_state(MU).unwrap();
            assert!(close(norm(r), rw, TIGHT_REL), "{nu}: {} vs {rw}", norm(r));
            let vw = (MU * (2.0 / rw - 1.0 / a)).sqrt();
            assert!(close(norm(v), vw, TIGHT_REL), "{nu}: {} vs {vw}", norm(v));
            assert!(dot(r, v).abs() < 1e-9 * norm(r) * norm(v));
            let h = cross(r, v);
            assert!(close(norm(h), (MU * a * (1.0 - e * e)).sqrt(), TIGHT_REL));
            assert!(angle_deg(h, hdir) < 1e-10, "{}", angle_deg(h, hdir));
            // The perigee direction: argp from the node towards the motion (the apogee opposite).
            let m = cross(hdir, node);
            let sign = if nu == 0.0 { 1.0 } else { -1.0 };
            let want = [0, 1, 2].map(|k| sign * (w.cos() * node[k] + w.sin() * m[k]));
            assert!(angle_deg(r, want) < 1e-10, "{nu}: {}", angle_deg(r, want));
        }
        // Horyu-VI's release: r from the conic equation, 70,000 km up as the paper says.
        let (r, v) = el.to_state(MU).unwrap();
        let p = a * (1.0 - e * e);
        let rw = p / (1.0 + e * el.nu_deg.to_radians().cos());
        assert!(close(norm(r), rw, TIGHT_REL));
        assert!((norm(r) - R_EARTH - 70_000.0).abs() < 500.0, "{}", norm(r) - R_EARTH);
        assert!(close(norm(v), (MU * (2.0 / rw - 1.0 / a)).sqrt(), TIGHT_REL));
    }

    /// A hyperbola (a < 0, e > 1): perigee `a (1 - e)`, speed from vis-viva, energy positive.
    #[test]
    fn val_hyperbolic_elements() {
        let el = Elements { a_km: -50_000.0, e: 1.3, i_deg: 10.0, raan_deg: 20.0, argp_deg: 30.0, nu_deg: 0.0 };
        let (r, v) = el.to_state(MU).unwrap();
        assert!(close(norm(r), -50_000.0 * (1.0 - 1.3), TIGHT_REL));
        assert!(close(dot(v, v), MU * (2.0 / norm(r) + 1.0 / 50_000.0), TIGHT_REL));
        let (r, v) = Elements { nu_deg: 120.0, ..el }.to_state(MU).unwrap();
        assert!(close(dot(v, v) / 2.0 - MU / norm(r), MU / (2.0 * 50_000.0), 1e-11));
    }

    fn message(e: EphemError) -> String {
        let m = e.to_string();
        assert!(!m.contains('\n'), "{m}");
        m
    }

    /// Every bad element is refused with its name.
    #[test]
    fn bad_elements_are_refused() {
        let el = horyu();
        let bad = |el: Elements, mu: f64, needle: &str| {
            let m = message(el.to_state(mu).unwrap_err());
            assert!(m.contains(needle), "{m}");
            assert!(matches!(Release::from_elements(0.0, &el, mu), Err(EphemError::InvalidInput { .. })));
        };
        bad(Elements { a_km: f64::NAN, ..el }, MU, "invalid a_km = NaN: must be finite");
        bad(Elements { nu_deg: f64::INFINITY, ..el }, MU, "invalid nu_deg = inf");
        bad(el, f64::NAN, "invalid mu_km3_s2 = NaN");
        bad(el, 0.0, "invalid mu_km3_s2 = 0: must be > 0");
        bad(el, -1.0, "invalid mu_km3_s2 = -1");
        bad(Elements { e: -0.1, ..el }, MU, "invalid e = -0.1: must be >= 0");
        bad(Elements { e: 1.0, ..el }, MU, "invalid e = 1: a parabola");
        bad(Elements { e: 1.2, ..el }, MU, "invalid a_km = 206076.92: must be < 0 for a hyperbola");
        bad(Elements { a_km: -1.0e5, ..el }, MU, "invalid a_km = -100000: must be > 0 for an ellipse");
        bad(Elements { a_km: 0.0, ..el }, MU, "must be > 0 for an ellipse");
        bad(Elements { a_km: -5.0e4, e: 1.5, nu_deg: 150.0, ..el }, MU, "invalid nu_deg = 150: lies beyond the hyperbola's asymptotes");
    }

    /// Bad states, epochs and settings are refused with their names, before any flight.
    #[test]
    fn bad_releases_are_refused() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
        let set = Settings::default();
        let fails = |rel: std::result::Result<Release, EphemError>, set: &Settings, needle: &str| {
            let m = message(rel.and_then(|r| first_periapsis(&eph, &r, set)).unwrap_err());
            assert!(m.contains(needle), "{m}");
        };
        fails(Release::from_state(t0, [f64::NAN, 0.0, 0.0], [0.0; 3]), &set, "invalid release position = NaN: must be finite");
        fails(Release::from_state(t0, [7000.0, 0.0, 0.0], [0.0, f64::INFINITY, 0.0]), &set, "invalid release velocity = inf");
        fails(Release::from_state(f64::NAN, [7000.0, 0.0, 0.0], [0.0; 3]), &set, "invalid epoch = NaN");
        fails(Release::from_state(t0, [6000.0, 0.0, 0.0], [0.0, 8.0, 0.0]), &set, "lies inside the Earth");
        let m = eph.geometry(t0).unwrap().moon.r_km;
        fails(Release::from_state(t0, [m[0] + 1000.0, m[1], m[2]], [0.0; 3]), &set, "lies inside the Moon");
        let far = parse_tdb_seconds("2070-01-01").unwrap();
        fails(Release::from_state(far, [7000.0, 0.0, 0.0], [0.0, 8.0, 0.0]), &set, "outside the ephemeris kernel's range");
        // A release inside the range whose flight would leave it: the error names the flight.
        let late = eph.range_tdb_s().1 - 10.0 * SECONDS_PER_DAY;
        let e = Release::from_state(late, [7000.0, 0.0, 0.0], [0.0, 8.0, 0.0]).and_then(|r| first_periapsis(&eph, &r, &set)).unwrap_err();
        assert!(matches!(e, EphemError::OutOfRange { .. }), "{e}");
        let m = message(e);
        assert!(m.contains(&format!("(needed by a flight of 60 d from {})", utc(late))) && m.contains("outside the ephemeris kernel's range"), "{m}");
        let ok = Release::from_elements(t0, &horyu(), MU);
        for (s, needle) in [
            (Settings { max_days: 0.0, ..set }, "invalid max_days = 0"),
            (Settings { max_days: f64::NAN, ..set }, "invalid max_days = NaN"),
            (Settings { event_tol_s: -1.0, ..set }, "invalid event_tol_s = -1"),
        ] {
            fails(ok.clone(), &s, needle);
        }
    }

    /// A release that falls onto the Earth (apogee at 70,000 km up, perigee inside the Earth),
    /// one that reaches no lunar periapsis inside the sphere of influence (a low orbit), one
    /// that hits the Moon (at rest 5,000 km above it, it falls onto it) and one already
    /// captured (a circular orbit 500 km above the Moon: its first periapsis within a period,
    /// eccentricity below 1, NaN v-infinity).
    #[test]
    fn impacts_misses_and_captures_are_reported() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
        let set = Settings::default();
        let run = |r: Release| first_periapsis(&eph, &r, &set);
        let fall = Release::from_elements(t0, &Elements { a_km: 40_000.0, e: 0.9, nu_deg: 180.0, ..horyu() }, MU).unwrap();
        let m = message(run(fall).unwrap_err());
        assert!(m.contains("impacts the Earth") && m.contains("d after release"), "{m}");
        let leo = Release::from_elements(t0, &Elements { a_km: 7000.0, e: 0.001, nu_deg: 0.0, ..horyu() }, MU).unwrap();
        let m = message(first_periapsis(&eph, &leo, &Settings { max_days: 2.0, ..set }).unwrap_err());
        assert!(m.contains("no lunar periapsis inside the Moon's sphere of influence") && m.contains("closest approach to the Moon"), "{m}");
        let g = eph.geometry(t0).unwrap().moon;
        let up = unit(g.r_km).map(|x| x * (R_MOON + 5000.0));
        let onto = Release::from_state(t0, [g.r_km[0] + up[0], g.r_km[1] + up[1], g.r_km[2] + up[2]], g.v_kms).unwrap();
        let m = message(run(onto).unwrap_err());
        assert!(m.contains("impacts the Moon"), "{m}");
        // Circular 500 km above the Moon, in the plane of its orbital frame's R and H.
        let f = MoonFrame::from_state(&g);
        let rc = R_MOON + 500.0;
        let vc = (MU_MOON / rc).sqrt();
        let r = [0, 1, 2].map(|i| g.r_km[i] + rc * f.v_hat[i]);
        let v = [0, 1, 2].map(|i| g.v_kms[i] + vc * f.h_hat[i]);
        let fl = run(Release::from_state(t0, r, v).unwrap()).unwrap();
        assert!(fl.captured && fl.ecc < 1.0 && fl.vinf_kms.is_nan() && fl.b_t_km.is_nan(), "{fl:?}");
        let period = std::f64::consts::TAU * (rc.powi(3) / MU_MOON).sqrt();
        assert!(fl.since_release_s < period && (fl.alt_km - 500.0).abs() < 100.0, "{fl:?}");
    }

    /// Horyu-VI's release (Eq. (1) of its trajectory paper) meets the Moon 4.2 d later in DE421
    /// below its surface: the osculating periapsis at the surface crossing is the closest
    /// approach of the point-mass flight (sampled every 10 s around it).
    #[test]
    fn regress_horyu_release_impacts_the_moon() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
        let rel = Release::from_elements(t0, &horyu(), MU).unwrap();
        let m = message(first_periapsis(&eph, &rel, &Settings::default()).unwrap_err());
        assert!(m.contains("impacts the Moon before any lunar flyby") && m.contains("on 2017-12-19T19:4"), "{m}");
        let b = RealBodies::new(&eph, t0, 5.0).unwrap();
        let f = Force { bodies: &b, gm: Gm::DE421, moon_gravity: true };
        let times: Vec<f64> = (0..4000).map(|k| 4.1 * SECONDS_PER_DAY + k as f64 * 5.0).collect();
        let s = crate::propagate::states_at(&f, rel.state(), &times, &Tolerances::default()).unwrap();
        let closest = times.iter().zip(&s).map(|(t, y)| norm(sub([y[0], y[1], y[2]], b.geometry(*t).moon.r_km))).fold(f64::INFINITY, f64::min);
        let rp: f64 = m.split("periapsis ").nth(1).and_then(|x| x.split(" km").next()).and_then(|x| x.parse().ok()).unwrap();
        assert!(closest < R_MOON && (rp - closest).abs() < 1.0, "{closest}: {m}");
    }

    /// Horyu-VI's elements released 2 h later (the Moon ~1.1 deg further along its orbit, as
    /// the paper's sensitivity study moves it): the first lunar periapsis is one (rho . u = 0 to
    /// the location tolerance, at the reported altitude and inside the sphere of influence);
    /// the reported v-infinity vector is the osculating one (its speed from the energy, its
    /// B-plane `b_plane_km`'s, its local form of the same magnitude and the Moon frame's
    /// components a rotation of it); flying the release again to the reported epoch lands on
    /// the reported state.
    #[test]
    fn val_horyu_first_flyby_is_a_periapsis() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2017-12-15T16:56:42.2 TDB").unwrap();
        let rel = Release::from_elements(t0, &horyu(), MU).unwrap();
        let set = Settings::default();
        let fl = first_periapsis(&eph, &rel, &set).unwrap();
        let m = eph.geometry(fl.tdb_s).unwrap().moon;
        let rho = sub(fl.r_km, m.r_km);
        let u = sub(fl.v_kms, m.v_kms);
        assert!(norm(sub(rho, fl.rho_km)) < 1e-9 && norm(sub(u, fl.u_kms)) < 1e-12);
        // |d(rho . u)/dt| ~ |u|^2: a location to 1e-6 s leaves rho . u below ~1e-5.
        assert!(dot(rho, u).abs() < 1e-4, "{}", dot(rho, u));
        assert!((norm(rho) - R_MOON - fl.alt_km).abs() < 1e-9 && norm(rho) < moon_soi_km());
        assert!(!fl.captured && fl.ecc > 1.0);
        let vinf = (dot(u, u) - 2.0 * MU_MOON / norm(rho)).sqrt();
        assert!(close(fl.vinf_kms, vinf, TIGHT_REL));
        assert!(close(norm(fl.vinf_in_icrf_kms), vinf, 1e-12) && close(norm(fl.vinf_in_moon_frame_kms), vinf, 1e-12));
        assert!(close((fl.vinf_local_kms[0].powi(2) + fl.vinf_local_kms[1].powi(2)).sqrt(), vinf, 1e-12));
        // The incoming asymptote: the B vector from it reproduces b_plane_km's parameters.
        let s = unit(fl.vinf_in_icrf_kms);
        let hh = unit(cross(rho, u));
        let b = norm(cross(rho, u)) / vinf;
        let bv = cross(s, hh).map(|x| b * x);
        let t = unit(cross(s, crate::orientation::B_PLANE_POLE));
        assert!((dot(bv, t) - fl.b_t_km).abs() < 1e-9 && (dot(bv, cross(s, t)) - fl.b_r_km).abs() < 1e-9);
        // The incoming asymptote makes the angle acos(1/e) with the periapsis direction.
        let half = (1.0 / fl.ecc).acos().to_degrees();
        assert!((angle_deg(s, fl.rho_km) - half).abs() < 1e-6, "{} vs {half}", angle_deg(s, fl.rho_km));
        assert!((fl.beta_f_deg - (fl.vinf_in_moon_frame_kms[2] / vinf).asin().to_degrees()).abs() < 1e-12);
        assert!((fl.theta_deg - eph.phase_deg(fl.tdb_s).unwrap()).abs() < 1e-12);
        let f = crate::propagate::states_at(
            &Force { bodies: &RealBodies::new(&eph, t0, 60.0).unwrap(), gm: Gm::DE421, moon_gravity: true },
            rel.state(),
            &[fl.since_release_s],
            &set.tol,
        )
        .unwrap()[0];
        assert!(norm(sub([f[0], f[1], f[2]], fl.r_km)) < 1e-6);
        eprintln!(
            "Horyu-VI first flyby: {} ({:.4} d), alt {:.3} km, vinf {:.6} km/s, e {:.6}, B.T {:.3} km, B.R {:.3} km, local {:?}, beta {:.4} deg, theta {:.4} deg, incl eq {:.3} ecl {:.3}",
            utc(fl.tdb_s),
            fl.since_release_s / SECONDS_PER_DAY,
            fl.alt_km,
            fl.vinf_kms,
            fl.ecc,
            fl.b_t_km,
            fl.b_r_km,
            fl.vinf_local_kms,
            fl.beta_f_deg,
            fl.theta_deg,
            fl.incl_lunar_equator_deg,
            fl.incl_ecliptic_deg
        );
    }

    /// A TDB date string is read in TDB: 69.184 s (37 leap seconds + 32.184 s) and the
    /// periodic term apart from the same label in UTC in December 2017.
    #[test]
    fn regress_tdb_labels_are_read_in_tdb() {
        let tdb = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
        let utc = parse_tdb_seconds("2017-12-15T14:56:42.2Z").unwrap();
        assert!((utc - tdb - 69.184).abs() < 2e-3, "{}", utc - tdb);
        let days = 6558.0 + (2.0 * 3600.0 + 56.0 * 60.0 + 42.2) / 86_400.0;
        assert!((tdb - days * 86_400.0).abs() < 1e-3, "{tdb}");
    }
}
