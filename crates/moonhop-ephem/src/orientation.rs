//! Reference directions for reporting inclinations (SPEC §8): the ecliptic pole and the Moon's
//! spin pole, in ICRF axes.

use crate::ephemeris::{Ephemeris, Vec3, cross, dot, unit};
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
    let x = unit([-rs[0], -rs[1], -rs[2]]);
    let z = unit(cross(rs, vs));
    Ok([x, cross(z, x), z])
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
