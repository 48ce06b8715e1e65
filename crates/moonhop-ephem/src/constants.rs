//! Constants of the DE421 force model (SPEC §8), each with its source.
//!
//! Source: W. M. Folkner, J. G. Williams, D. H. Boggs, "The Planetary and Lunar Ephemeris
//! DE 421", IPN Progress Report 42-178 (2009), and the constants record of `de421.bsp`'s
//! parent ephemeris: GM of the Earth and of the Moon as fitted by DE421; GM of the Sun from
//! the Gaussian constant k = 0.01720209895 and the DE421 astronomical unit
//! 149,597,870.699626 km (GM = k^2 AU^3 / day^2).

/// GM of the Earth in DE421, km^3/s^2.
pub const GM_EARTH_DE421_KM3_S2: f64 = 398_600.436_233;
/// GM of the Moon in DE421, km^3/s^2.
pub const GM_MOON_DE421_KM3_S2: f64 = 4_902.800_076;
/// GM of the Sun in DE421, km^3/s^2.
pub const GM_SUN_DE421_KM3_S2: f64 = 132_712_440_040.944;
/// The astronomical unit of DE421, km.
pub const AU_DE421_KM: f64 = 149_597_870.699_626;
/// The Gaussian gravitational constant, rad/day.
pub const GAUSS_K: f64 = 0.017_202_098_95;

#[cfg(test)]
mod tests {
    use super::*;

    /// GM of the Sun is k^2 AU^3 / day^2 (the definition the DE ephemerides use).
    #[test]
    fn val_sun_gm_from_gauss_constant() {
        let gm = GAUSS_K * GAUSS_K * AU_DE421_KM.powi(3) / 86_400.0_f64.powi(2);
        assert!((gm / GM_SUN_DE421_KM3_S2 - 1.0).abs() < 1e-12, "{gm}");
    }
}
