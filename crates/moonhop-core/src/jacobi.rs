//! The Jacobi integral of the rotating-frame system (SPEC §1).
//!
//! `C = wS^2 (x^2+y^2) + 2 muE/r + 2 muS/|r - rS| + 2 muS x/aS^2 - (x'^2 + y'^2)`,
//! rotating-frame coordinates, Sun fixed at `(-aS, 0)`. It is twice the effective potential minus
//! the squared speed: the centrifugal term about the Earth, the Earth, the Sun and the indirect
//! (frame-acceleration) term `muS x / aS^2`.
//!
//! NOTE: `2 muS/|r - rS|` is ~1774 km^2/s^2 against a varying part of order 1; [`jacobi_reduced`]
//! drops the constant `2 muS/aS` and evaluates the rest without cancellation, which is what a
//! conservation test must look at.

use crate::constants::{A_SUN, MU_EARTH, MU_SUN, w_sun};

/// `C - 2 muS/aS` in km^2/s^2 from an `se-rot` state, without cancellation.
pub fn jacobi_reduced(s: &[f64; 4]) -> f64 {
    let (x, y) = (s[0], s[1]);
    let r2 = x * x + y * y;
    let r = r2.sqrt();
    // d = |rho - rhoS|, delta = d - aS = (r^2 + 2 aS x) / (d + aS).
    let d = ((x + A_SUN) * (x + A_SUN) + y * y).sqrt();
    let delta = (r2 + 2.0 * A_SUN * x) / (d + A_SUN);
    // 1/d - 1/aS + x/aS^2 = -r^2 / ((d + aS) d aS) + x delta (3 aS + delta) / (aS^2 d (d + aS)).
    let phi_s = -r2 / ((d + A_SUN) * d * A_SUN) + x * delta * (3.0 * A_SUN + delta) / (A_SUN * A_SUN * d * (d + A_SUN));
    let w = w_sun();
    w * w * r2 + 2.0 * MU_EARTH / r + 2.0 * MU_SUN * phi_s - (s[2] * s[2] + s[3] * s[3])
}

/// The Jacobi constant `C` of SPEC §1, km^2/s^2, from an `se-rot` state.
pub fn jacobi(s: &[f64; 4]) -> f64 {
    jacobi_reduced(s) + 2.0 * MU_SUN / A_SUN
}

/// The Tisserand-like invariant of SPEC §7 at a lunar encounter:
/// `K = c vinf sin(lat) + vinf^2 / 2`, `c = (wM - wS) aM`, km^2/s^2.
pub fn encounter_invariant(vinf_kms: f64, lat_rad: f64) -> f64 {
    let c = crate::constants::w_synodic() * crate::constants::A_MOON;
    c * vinf_kms * lat_rad.sin() + 0.5 * vinf_kms * vinf_kms
}
