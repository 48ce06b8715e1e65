//! Physical constants of the model (SPEC §1). Units: km, s, rad.
//!
//! Every database records these values in its metadata ([`all`]).

/// Earth's gravitational parameter, km^3/s^2 (EGM96 / JGM-3 value, as in Vallado,
/// *Fundamentals of Astrodynamics and Applications*, 4th ed., table D-3).
pub const MU_EARTH: f64 = 398_600.4418;
/// Moon's gravitational parameter, km^3/s^2 (JPL DE421, Folkner et al. 2008, IPN PR 42-178).
pub const MU_MOON: f64 = 4_902.800066;
/// Sun's gravitational parameter, km^3/s^2 (IAU 2009 system of astronomical constants, TDB).
pub const MU_SUN: f64 = 1.327_124_400_18e11;
/// Sun–Earth distance: one astronomical unit, km (IAU 2012 Resolution B2).
pub const A_SUN: f64 = 149_597_870.7;
/// Radius of the Moon's circular orbit, km (mean Earth–Moon distance, rounded; SPEC §1).
pub const A_MOON: f64 = 384_400.0;
/// Mean radius of the Moon, km (IAU WGCCRE 2015 report, Archinal et al. 2018).
pub const R_MOON: f64 = 1_737.4;
/// Equatorial radius of the Earth, km (WGS-84).
pub const R_EARTH: f64 = 6_378.137;
/// Seconds per day (the unit `_days` at every user-facing edge).
pub const SECONDS_PER_DAY: f64 = 86_400.0;
/// Speed of light, km/s (SI definition of the metre): the bound of a departure's v-infinity,
/// where the Newtonian model has long stopped meaning anything (not a model constant, so not
/// recorded in databases).
pub const C_LIGHT_KMS: f64 = 299_792.458;

/// Angular rate of the Sun about the Earth, rad/s: `sqrt((muS + muE) / aS^3)`.
pub fn w_sun() -> f64 {
    ((MU_SUN + MU_EARTH) / (A_SUN * A_SUN * A_SUN)).sqrt()
}

/// Angular rate of the Moon about the Earth, rad/s: `sqrt((muE + muM) / aM^3)`.
pub fn w_moon() -> f64 {
    ((MU_EARTH + MU_MOON) / (A_MOON * A_MOON * A_MOON)).sqrt()
}

/// Synodic rate of the Moon (rate of its solar phase angle), rad/s: `wM - wS`.
pub fn w_synodic() -> f64 {
    w_moon() - w_sun()
}

/// Radius of the Moon's sphere of influence about the Earth, km (Laplace's
/// `aM (muM / muE)^(2/5)`, 66,183 km with these constants): a periapsis farther out is no
/// lunar periapsis.
pub fn moon_soi_km() -> f64 {
    A_MOON * (MU_MOON / MU_EARTH).powf(0.4)
}

/// Every constant by name, in the order they are recorded in a database.
pub fn all() -> Vec<(&'static str, f64)> {
    vec![
        ("mu_earth_km3_s2", MU_EARTH),
        ("mu_moon_km3_s2", MU_MOON),
        ("mu_sun_km3_s2", MU_SUN),
        ("a_sun_km", A_SUN),
        ("a_moon_km", A_MOON),
        ("r_moon_km", R_MOON),
        ("r_earth_km", R_EARTH),
        ("seconds_per_day", SECONDS_PER_DAY),
        ("w_sun_rad_s", w_sun()),
        ("w_moon_rad_s", w_moon()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_periods_match_spec() {
        // SPEC §1: sidereal 27.2846 d, synodic 29.4873 d, aM wM = 1.02455 km/s.
        let sidereal = 2.0 * std::f64::consts::PI / w_moon() / SECONDS_PER_DAY;
        let synodic = 2.0 * std::f64::consts::PI / w_synodic() / SECONDS_PER_DAY;
        assert!((sidereal - 27.2846).abs() < 5e-4, "{sidereal}");
        assert!((synodic - 29.4873).abs() < 5e-4, "{synodic}");
        assert!((A_MOON * w_moon() - 1.02455).abs() < 5e-6);
    }
}
