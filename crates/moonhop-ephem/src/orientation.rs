//! Reference directions for reporting inclinations (SPEC §8): the ecliptic pole and the Moon's
//! spin pole, in ICRF axes; the B-plane of a hyperbola about the Moon.

use crate::ephemeris::{Ephemeris, Vec3, cross, dot, norm, unit};
use crate::error::{EphemError, Result};
use crate::time::TdbSeconds;

/// Obliquity of the ecliptic at J2000, deg (IAU 2006: 84381.406 arcsec).
pub const OBLIQUITY_J2000_DEG: f64 = 84_381.406 / 3600.0;

/// The pole of the J2000 ecliptic in ICRF axes: `(0, -sin eps, cos eps)`.
pub fn ecliptic_pole() -> Vec3 {
    let e = OBLIQUITY_J2000_DEG.to_radians();
    [0.0, -e.sin(), e.cos()]
}

/// The Moon's north spin pole in ICRF axes at `tdb_s` (TDB seconds past J2000): right ascension
/// and declination of the IAU Working Group on Cartographic Coordinates and Rotational Elements
/// (Archinal et al., Celest. Mech. Dyn. Astr. 109, 2011, table 2), to ~0.01 deg.
pub fn moon_pole(tdb_s: TdbSeconds) -> Vec3 {
    let d = tdb_s / 86_400.0;
    let t = d / 36_525.0;
    let e = |a: f64, b: f64| (a + b * d).to_radians();
    let (e1, e2, e3, e4) = (e(125.045, -0.052_992_1), e(250.089, -0.105_984_2), e(260.008, 13.012_000_9), e(176.625, 13.340_715_4));
    let (e6, e7, e10, e13) = (e(311.589, 26.405_708_4), e(134.963, 13.064_993_0), e(15.134, -0.158_976_3), e(25.053, 12.959_008_8));
    let ra = 269.9949 + 0.0031 * t - 3.8787 * e1.sin() - 0.1204 * e2.sin() + 0.0700 * e3.sin() - 0.0172 * e4.sin() + 0.0072 * e6.sin()
        - 0.0052 * e10.sin()
        + 0.0043 * e13.sin();
    let dec = 66.5392 + 0.0130 * t + 1.5419 * e1.cos() + 0.0239 * e2.cos() - 0.0278 * e3.cos() + 0.0068 * e4.cos() - 0.0029 * e6.cos()
        + 0.0009 * e7.cos()
        + 0.0008 * e10.cos()
        - 0.0009 * e13.cos();
    let (ra, dec) = (ra.to_radians(), dec.to_radians());
    [dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin()]
}

/// The real counterpart of the tables' `se-rot` frame at `tdb_s` (Earth at the origin, the Sun
/// on -x): `x` the anti-Sun direction, `z` the normal of the Earth-Sun orbit (`rS x vS`, the
/// ecliptic to ~1e-3 deg), `y = z x x`; rows of the rotation from ICRF.
pub fn se_rot_axes(eph: &Ephemeris, tdb_s: TdbSeconds) -> Result<[Vec3; 3]> {
    eph.check_epoch(tdb_s)?;
    let (rs, vs) = eph.sun_state_unchecked(tdb_s);
    Ok(se_rot_axes_of(rs, vs))
}

/// The axes of [`se_rot_axes`] for a geocentric Sun at `sun_r_km` moving at `sun_v_kms` (any
/// Sun: DE421's, or one moved along its orbit, [`crate::sun_moved`]); rows, from ICRF.
pub fn se_rot_axes_of(sun_r_km: Vec3, sun_v_kms: Vec3) -> [Vec3; 3] {
    let x = unit([-sun_r_km[0], -sun_r_km[1], -sun_r_km[2]]);
    let z = unit(cross(sun_r_km, sun_v_kms));
    [x, cross(z, x), z]
}

/// Geocentric ICRF positions (km) at TDB epochs in the real `se-rot` frame ([`se_rot_axes`]).
pub fn to_se_rot(eph: &Ephemeris, tdb_s: &[TdbSeconds], r_km: &[Vec3]) -> Result<Vec<Vec3>> {
    if tdb_s.len() != r_km.len() {
        return Err(EphemError::InvalidInput { name: "positions", value: r_km.len().to_string(), reason: "must have as many entries as the epochs" });
    }
    tdb_s
        .iter()
        .zip(r_km)
        .map(|(t, r)| {
            let a = se_rot_axes(eph, *t)?;
            Ok([dot(a[0], *r), dot(a[1], *r), dot(a[2], *r)])
        })
        .collect()
}

/// The reference pole of the B-plane's `T` axis: the ICRF pole (the J2000 mean equator's, as a
/// GMAT `BPlane` in a Moon-centred `MJ2000Eq` system).
pub const B_PLANE_POLE: Vec3 = [0.0, 0.0, 1.0];

/// The eccentricity vector of the osculating two-body orbit of state `rho`, `u` (km, km/s,
/// relative to the attracting body of `mu` km^3/s^2): `((v^2 - mu/r) rho - (rho . u) u) / mu`.
pub fn eccentricity_vector(rho: Vec3, u: Vec3, mu: f64) -> Vec3 {
    let r = norm(rho);
    let v2 = dot(u, u);
    let ru = dot(rho, u);
    [0, 1, 2].map(|i| ((v2 - mu / r) * rho[i] - ru * u[i]) / mu)
}

/// The unit direction `S` of the motion along the incoming (`incoming`) or outgoing asymptote
/// of the osculating hyperbola of `rho`, `u` about `mu`: with `h = rho x u`, the eccentricity
/// vector `e` and `p = h x e / |h x e|`, `S = ±e/|e|^2 + sqrt(|e|^2 - 1)/|e| p` (+ incoming,
/// - outgoing); NaN when the orbit is no hyperbola.
pub fn asymptote(rho: Vec3, u: Vec3, mu: f64, incoming: bool) -> Vec3 {
    let vinf2 = dot(u, u) - 2.0 * mu / norm(rho);
    let h = cross(rho, u);
    let hn = norm(h);
    let ev = eccentricity_vector(rho, u, mu);
    let e = norm(ev);
    if !(vinf2 > 0.0 && hn > 0.0 && e > 1.0) {
        return [f64::NAN; 3];
    }
    let (eh, hh) = (unit(ev), [h[0] / hn, h[1] / hn, h[2] / hn]);
    let p = cross(hh, eh);
    let sgn = if incoming { 1.0 } else { -1.0 };
    let (ce, cp) = (sgn / e, (e * e - 1.0).sqrt() / e);
    [0, 1, 2].map(|i| ce * eh[i] + cp * p[i])
}

/// The B-plane parameters `(B . T, B . R)` (km) of the osculating two-body orbit of state
/// `rho`, `u` (km, km/s, relative to the attracting body of `mu` km^3/s^2), on its incoming
/// asymptote (`incoming`) or its outgoing one; NaN when the orbit is not a hyperbola.
///
/// With `S` the asymptote's unit direction ([`asymptote`]) and `h = rho x u`:
/// `B = (|h| / v_inf) S x h/|h|` (from the body to the asymptote's closest point),
/// `T = S x k / |S x k|` with `k` [`B_PLANE_POLE`], `R = S x T` (Vallado, *Fundamentals of
/// Astrodynamics and Applications*, 4th ed., sec. 12.4).
pub fn b_plane_km(rho: Vec3, u: Vec3, mu: f64, incoming: bool) -> (f64, f64) {
    let vinf2 = dot(u, u) - 2.0 * mu / norm(rho);
    let h = cross(rho, u);
    let hn = norm(h);
    let s = asymptote(rho, u, mu, incoming);
    if !(vinf2 > 0.0 && hn > 0.0) || s.iter().any(|x| x.is_nan()) {
        return (f64::NAN, f64::NAN);
    }
    let hh = [h[0] / hn, h[1] / hn, h[2] / hn];
    let b = hn / vinf2.sqrt();
    let bv = cross(s, hh).map(|x| b * x);
    let t = unit(cross(s, B_PLANE_POLE));
    let rr = cross(s, t);
    (dot(bv, t), dot(bv, rr))
}

/// Angle between two vectors, deg in [0, 180].
pub fn angle_deg(a: Vec3, b: Vec3) -> f64 {
    let c = cross(a, b);
    dot(c, c).sqrt().atan2(dot(a, b)).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The real se-rot axes: orthonormal, right-handed, the Sun on -x, and z within 0.01 deg of
    /// the J2000 ecliptic pole (the Earth-Moon barycentre's orbit, seen from the Earth, wobbles
    /// by the Moon's pull: a few arcseconds).
    #[test]
    fn val_se_rot_axes() {
        let eph = crate::leg::tests_kernel();
        for k in 0..50 {
            let t = (k as f64 - 25.0) * 37.3 * 86_400.0 * 10.0;
            let a = se_rot_axes(&eph, t).unwrap();
            for i in 0..3 {
                for j in 0..3 {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((dot(a[i], a[j]) - want).abs() < 1e-12);
                }
            }
            assert!((dot(cross(a[0], a[1]), a[2]) - 1.0).abs() < 1e-12);
            let s = eph.geometry(t).unwrap().sun_r_km;
            let p = to_se_rot(&eph, &[t], &[s]).unwrap()[0];
            assert!(p[0] < -1.4e8 && p[1].abs() < 1e-3 && p[2].abs() < 1e-3, "{p:?}");
            assert!(angle_deg(a[2], ecliptic_pole()) < 0.01, "{}", angle_deg(a[2], ecliptic_pole()));
        }
    }

    /// The B-plane of a hyperbola built from its elements: |B| is the impact parameter
    /// `rp sqrt(1 + 2 mu / (rp vinf^2))`, `B` is normal to the asymptote, the incoming and the
    /// outgoing asymptotes of one hyperbola are its mirror images, and an equatorial hyperbola
    /// (plane normal to the pole) has `B . R = 0`.
    #[test]
    fn val_b_plane_of_a_hyperbola_from_its_elements() {
        let mu: f64 = 4902.8;
        let (rp, vinf): (f64, f64) = (1837.4, 0.9);
        let vp = (vinf * vinf + 2.0 * mu / rp).sqrt();
        let want = rp * (1.0 + 2.0 * mu / (rp * vinf * vinf)).sqrt();
        // Equatorial, prograde: periapsis on +x, moving +y.
        let (bt, br) = b_plane_km([rp, 0.0, 0.0], [0.0, vp, 0.0], mu, true);
        assert!(br.abs() < 1e-9 && (bt.abs() - want).abs() < 1e-9, "{bt} {br} {want}");
        let (bt2, br2) = b_plane_km([rp, 0.0, 0.0], [0.0, vp, 0.0], mu, false);
        assert!(br2.abs() < 1e-9 && (bt2.abs() - want).abs() < 1e-9, "{bt2} {br2}");
        // A polar hyperbola: B along the pole, so B . T = 0.
        let (bt, br) = b_plane_km([0.0, 0.0, rp], [vp, 0.0, 0.0], mu, true);
        assert!(bt.abs() < 1e-9 && (br.abs() - want).abs() < 1e-9, "{bt} {br}");
        // An inclined one: |B| is the impact parameter, off the periapsis too.
        let (s, c) = 0.7_f64.sin_cos();
        let (bt, br) = b_plane_km([rp, 0.0, 0.0], [0.0, vp * c, vp * s], mu, true);
        assert!(((bt * bt + br * br).sqrt() - want).abs() < 1e-9);
        assert!(b_plane_km([rp, 0.0, 0.0], [0.0, 1.0, 0.0], mu, true).0.is_nan());
    }

    /// Cassini's laws: the lunar equator stays inclined by ~1.54 deg to the ecliptic (the
    /// nutation terms move the pole by < 0.1 deg).
    #[test]
    fn val_lunar_equator_is_1_5_deg_from_the_ecliptic() {
        for k in 0..200 {
            let t = (k as f64 - 100.0) * 30.0 * 86_400.0 * 3.0;
            let i = angle_deg(moon_pole(t), ecliptic_pole());
            assert!((i - 1.54).abs() < 0.1, "{t}: {i}");
        }
    }
}
