//! Conical shadows of the Earth and the Moon (SPEC §10): how much of the Sun a spacecraft sees.
//!
//! Seen from the spacecraft at `r`, the Sun (radius [`R_SUN_KM`]) and an occulting body
//! (radius `R_B`: `moonhop_core::constants::R_EARTH` for the Earth, `R_MOON` for the Moon)
//! are discs of apparent radii `a = asin(R_S / |rS - r|)` and `b = asin(R_B / |rB - r|)`,
//! their centres `c` apart (`c = atan2(|s x d|, s . d)` with `s = rS - r`, `d = rB - r`,
//! accurate at small angles where `acos` is not). Then (Montenbruck and Gill, *Satellite
//! Orbits*, 2000, §3.4.2):
//!
//! - `c >= a + b`: lit (the discs do not overlap), lit fraction 1;
//! - `c <= b - a`: umbra (the body covers the Sun), 0;
//! - `c <= a - b`: antumbra (an annular eclipse, the body inside the Sun's disc),
//!   `1 - b^2 / a^2`;
//! - otherwise penumbra, `1 - A / (pi a^2)` with `A` the area of the lens where the discs
//!   overlap: `x = (c^2 + a^2 - b^2) / (2c)`, `y = sqrt(a^2 - x^2)`,
//!   `A = a^2 acos(x/a) + b^2 acos((c - x)/b) - c y`.
//!
//! The discs are flat (the apparent radii are small) and the positions geometric (DE421
//! positions at the same epoch, no light time or aberration: the same convention as the force
//! model). These boundaries are the classical cones: the umbra and penumbra are the cones
//! tangent to both spheres, with half-angles `asin((R_S -/+ R_B) / |rS - rB|)`, which the
//! tests check independently.
//!
//! With both bodies in front of the Sun at once (a rare configuration), the lit fraction is
//! the smaller of the two, an upper bound of the true one; the illumination is the darker.
//!
//! [`sunlit_margin_rad`] is the event function of a solar-electric engine
//! ([`crate::thrust`]): `c - (a + b)`, positive exactly when the Sun's disc is entirely
//! clear of the body, continuous, and zero at the outer edge of the penumbra.

use crate::ephemeris::{Vec3, cross, dot, norm, sub};
use moonhop_core::constants::{R_EARTH, R_MOON};

/// The Sun's radius, km (IAU 2015 Resolution B3, the nominal solar radius).
pub const R_SUN_KM: f64 = 695_700.0;

/// How a point is lit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Illumination {
    /// The whole solar disc is visible.
    Lit,
    /// Part of the solar disc is hidden (penumbra, or an annular eclipse in the antumbra).
    Penumbra,
    /// The Sun is entirely hidden.
    Umbra,
}

/// A body that casts a shadow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Occulter {
    Earth,
    Moon,
}

impl Occulter {
    /// The body's mean radius, km.
    pub fn radius_km(self) -> f64 {
        match self {
            Self::Earth => R_EARTH,
            Self::Moon => R_MOON,
        }
    }
}

/// The apparent radii of the Sun and of the body and the angle between their centres, rad,
/// seen from `r_km` (all three positions in one frame, km).
fn discs(r_km: Vec3, sun_km: Vec3, body_km: Vec3, body_radius_km: f64) -> (f64, f64, f64) {
    let (s, d) = (sub(sun_km, r_km), sub(body_km, r_km));
    let a = (R_SUN_KM / norm(s)).asin();
    let b = (body_radius_km / norm(d)).min(1.0).asin();
    let c = norm(cross(s, d)).atan2(dot(s, d));
    (a, b, c)
}

/// The lit fraction of the Sun's disc seen from `r_km` past one body at `body_km` of radius
/// `body_radius_km` (see the module's notes), and the illumination it means.
pub fn occultation(r_km: Vec3, sun_km: Vec3, body_km: Vec3, body_radius_km: f64) -> (Illumination, f64) {
    let (a, b, c) = discs(r_km, sun_km, body_km, body_radius_km);
    if c >= a + b {
        (Illumination::Lit, 1.0)
    } else if c <= b - a {
        (Illumination::Umbra, 0.0)
    } else if c <= a - b {
        (Illumination::Penumbra, 1.0 - (b * b) / (a * a))
    } else {
        let x = (c * c + a * a - b * b) / (2.0 * c);
        let y = (a * a - x * x).max(0.0).sqrt();
        let area = a * a * (x / a).clamp(-1.0, 1.0).acos() + b * b * ((c - x) / b).clamp(-1.0, 1.0).acos() - c * y;
        (Illumination::Penumbra, (1.0 - area / (std::f64::consts::PI * a * a)).clamp(0.0, 1.0))
    }
}

/// How a point at geocentric `r_km` is lit by the Sun at `sun_km` past the Earth (at the
/// origin) and the Moon at `moon_km`: the darker illumination and the smaller lit fraction of
/// the two shadows, with the body that casts it (`None` when lit).
pub fn shadow(r_km: Vec3, sun_km: Vec3, moon_km: Vec3) -> (Illumination, f64, Option<Occulter>) {
    let (ie, fe) = occultation(r_km, sun_km, [0.0; 3], R_EARTH);
    let (im, fm) = occultation(r_km, sun_km, moon_km, R_MOON);
    match (fe.min(fm) < 1.0, fe <= fm) {
        (false, _) => (Illumination::Lit, 1.0, None),
        (true, true) => (ie, fe, Some(Occulter::Earth)),
        (true, false) => (im, fm, Some(Occulter::Moon)),
    }
}

/// The angle by which the Sun's disc clears the body's, `c - (a + b)`, rad (see the module's
/// notes): positive when lit, zero at the outer edge of the penumbra.
pub fn sunlit_margin_rad(r_km: Vec3, sun_km: Vec3, body_km: Vec3, body_radius_km: f64) -> f64 {
    let (a, b, c) = discs(r_km, sun_km, body_km, body_radius_km);
    c - (a + b)
}

/// The smaller of the Earth's and the Moon's [`sunlit_margin_rad`] at geocentric `r_km`, and
/// the body it belongs to.
pub fn sunlit_margin_both_rad(r_km: Vec3, sun_km: Vec3, moon_km: Vec3) -> (f64, Occulter) {
    let ge = sunlit_margin_rad(r_km, sun_km, [0.0; 3], R_EARTH);
    let gm = sunlit_margin_rad(r_km, sun_km, moon_km, R_MOON);
    if ge <= gm { (ge, Occulter::Earth) } else { (gm, Occulter::Moon) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::AU_DE421_KM;

    /// The Sun on +x at 1 AU, the Earth at the origin.
    const SUN: Vec3 = [AU_DE421_KM, 0.0, 0.0];

    /// Radii of the umbra and penumbra cones at `d` km behind the Earth, measured from the
    /// axis, from the cones tangent to both spheres (not from apparent discs): the penumbra's
    /// vertex lies `x_p = R_E AU / (R_S + R_E)` toward the Sun, the umbra's
    /// `x_u = R_E AU / (R_S - R_E)` behind the Earth, half-angles `asin((R_S +/- R_E) / AU)`.
    fn cone_radii_km(d: f64) -> (f64, f64) {
        let (rs, re, au) = (R_SUN_KM, R_EARTH, AU_DE421_KM);
        let (ap, au_) = (((rs + re) / au).asin(), ((rs - re) / au).asin());
        let (xp, xu) = (re * au / (rs + re), re * au / (rs - re));
        // A cone's radius is its axial distance from the vertex times tan(half-angle).
        ((xu - d) * au_.tan(), (xp + d) * ap.tan())
    }

    /// A point on the anti-Sun axis behind the Earth is in umbra; just inside and outside the
    /// cones computed by hand it is umbra / penumbra / lit as the cones say.
    #[test]
    fn val_cones_bound_the_shadow() {
        for d in [1.0e4, 1.0e5, 3.844e5, 1.0e6] {
            assert_eq!(occultation([-d, 0.0, 0.0], SUN, [0.0; 3], R_EARTH), (Illumination::Umbra, 0.0), "axis at {d}");
            let (ru, rp) = cone_radii_km(d);
            let at = |rho: f64| occultation([-d, rho * 0.6, rho * 0.8], SUN, [0.0; 3], R_EARTH);
            assert_eq!(at(ru * (1.0 - 1e-7)).0, Illumination::Umbra, "inside umbra at {d}");
            assert_eq!(at(ru * (1.0 + 1e-7)).0, Illumination::Penumbra, "outside umbra at {d}");
            assert_eq!(at(rp * (1.0 - 1e-7)).0, Illumination::Penumbra, "inside penumbra at {d}");
            assert_eq!(at(rp * (1.0 + 1e-7)).0, Illumination::Lit, "outside penumbra at {d}");
            // The fraction runs from 0 to 1 across the penumbra, monotonically.
            let f: Vec<f64> = (0..=20).map(|k| at(ru + (rp - ru) * k as f64 / 20.0).1).collect();
            assert!(f[0] < 1e-6 && f[20] > 1.0 - 1e-6, "{d}: {f:?}");
            assert!(f.windows(2).all(|w| w[1] >= w[0]), "{d}: {f:?}");
            // Beside the Earth (perpendicular to the Sun line) and on the day side: lit.
            assert_eq!(occultation([0.0, d.max(2.0 * R_EARTH), 0.0], SUN, [0.0; 3], R_EARTH).0, Illumination::Lit);
            assert_eq!(occultation([d, 0.0, 0.0], SUN, [0.0; 3], R_EARTH).0, Illumination::Lit);
            // The margin changes sign at the penumbra cone.
            let m = |rho: f64| sunlit_margin_rad([-d, rho, 0.0], SUN, [0.0; 3], R_EARTH);
            assert!(m(rp * (1.0 - 1e-7)) < 0.0 && m(rp * (1.0 + 1e-7)) > 0.0, "margin at {d}");
        }
    }

    /// Half-way across the penumbra on the axis-symmetric geometry, the lit fraction is the
    /// lens area computed here by numerical quadrature of the two discs' overlap; beyond the
    /// umbra's vertex, the annular eclipse hides `(b / a)^2` of the disc.
    #[test]
    fn val_lit_fraction_is_the_uncovered_area() {
        let d = 2.0e5;
        let (ru, rp) = cone_radii_km(d);
        let r = [-d, 0.5 * (ru + rp), 0.0];
        let (a, b, c) = discs(r, SUN, [0.0; 3], R_EARTH);
        // Midpoint rule over the Sun's disc, in a frame with the body's centre at (c, 0).
        let n = 2000;
        let mut covered = 0usize;
        let mut total = 0usize;
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (a * (2.0 * (i as f64 + 0.5) / n as f64 - 1.0), a * (2.0 * (j as f64 + 0.5) / n as f64 - 1.0));
                if x * x + y * y <= a * a {
                    total += 1;
                    if (x - c) * (x - c) + y * y <= b * b {
                        covered += 1;
                    }
                }
            }
        }
        let want = 1.0 - covered as f64 / total as f64;
        let (ill, got) = occultation(r, SUN, [0.0; 3], R_EARTH);
        assert_eq!(ill, Illumination::Penumbra);
        assert!((got - want).abs() < 2e-3, "{got} vs {want}");
        // Antumbra: 2 x the umbra's length behind the Earth.
        let xu = R_EARTH * AU_DE421_KM / (R_SUN_KM - R_EARTH);
        let far = [-2.0 * xu, 0.0, 0.0];
        let (ill, got) = occultation(far, SUN, [0.0; 3], R_EARTH);
        let (a, b) = ((R_SUN_KM / (AU_DE421_KM + 2.0 * xu)).asin(), (R_EARTH / (2.0 * xu)).asin());
        assert_eq!(ill, Illumination::Penumbra);
        assert!((got - (1.0 - (b / a).powi(2))).abs() < 1e-12, "{got}");
    }

    /// Of two shadows the darker is reported: behind the Moon, the Moon's.
    #[test]
    fn val_shadow_names_the_body() {
        // The Moon 20,000 km off the Earth's shadow axis, outside its penumbra (~8,200 km).
        let moon = [-3.844e5, 2.0e4, 0.0];
        let behind_moon = [-3.894e5, 2.0e4, 0.0];
        assert_eq!(shadow(behind_moon, SUN, moon), (Illumination::Umbra, 0.0, Some(Occulter::Moon)));
        assert_eq!(shadow([-3.0e5, 0.0, 0.0], SUN, moon), (Illumination::Umbra, 0.0, Some(Occulter::Earth)));
        assert_eq!(shadow([0.0, 3.0e5, 0.0], SUN, moon), (Illumination::Lit, 1.0, None));
        let (g, body) = sunlit_margin_both_rad(behind_moon, SUN, moon);
        assert!(g < 0.0 && body == Occulter::Moon);
        let (g, body) = sunlit_margin_both_rad([-3.0e5, 0.0, 0.0], SUN, moon);
        assert!(g < 0.0 && body == Occulter::Earth);
    }
}
