//! Departures and arrivals on the v-infinity globe (SPEC §2) and the Moon's ephemeris.

use crate::constants::{A_MOON, w_moon, w_sun, w_synodic};
use crate::error::{CoreError, Result, finite, positive};
use crate::frames::eci_to_se_rot;

/// Direction of a lunar-orbit crossing at an encounter: `i` (inward, `lon = -90°`) or
/// `o` (outward, `lon = +90°`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Subscript {
    /// Inward: the v-infinity vector points toward the Earth (`lon = -90°`).
    Inward,
    /// Outward: the v-infinity vector points away from the Earth (`lon = +90°`).
    Outward,
}

impl Subscript {
    /// Parses `"i"` or `"o"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "i" => Ok(Self::Inward),
            "o" => Ok(Self::Outward),
            other => Err(CoreError::UnknownSubscript(other.to_string())),
        }
    }

    /// `'i'` or `'o'`.
    pub fn as_char(self) -> char {
        match self {
            Self::Inward => 'i',
            Self::Outward => 'o',
        }
    }

    /// `sin(lon)`: -1 inward, +1 outward.
    pub fn sin_lon(self) -> f64 {
        match self {
            Self::Inward => -1.0,
            Self::Outward => 1.0,
        }
    }

    /// Both subscripts, inward first.
    pub const BOTH: [Subscript; 2] = [Subscript::Inward, Subscript::Outward];
}

/// The Moon's `eci` state at `t_s` seconds after a departure at solar phase `theta0_rad`.
pub fn moon_eci(theta0_rad: f64, t_s: f64) -> [f64; 4] {
    let w = w_moon();
    let (s, c) = (theta0_rad + w * t_s).sin_cos();
    [A_MOON * c, A_MOON * s, -w * A_MOON * s, w * A_MOON * c]
}

/// The Moon's `se-rot` state: angle `theta0 + (wM - wS) t`, radius `aM`.
#[inline]
pub fn moon_se_rot(theta0_rad: f64, t_s: f64) -> [f64; 4] {
    let w = w_synodic();
    let (s, c) = (theta0_rad + w * t_s).sin_cos();
    [A_MOON * c, A_MOON * s, -w * A_MOON * s, w * A_MOON * c]
}

/// Distance to the Moon, km, of an `eci` state at `t_s` after a departure at `theta0_rad`.
pub fn miss_eci_km(theta0_rad: f64, t_s: f64, state_eci: &[f64; 4]) -> f64 {
    let m = moon_eci(theta0_rad, t_s);
    (state_eci[0] - m[0]).hypot(state_eci[1] - m[1])
}

/// Distance to the Moon, km, of a `se-rot` state at `t_s` after a departure at `theta0_rad`
/// (equal to [`miss_eci_km`] of the same state in `eci`, to rounding).
pub fn miss_se_rot_km(theta0_rad: f64, t_s: f64, state_se_rot: &[f64; 4]) -> f64 {
    let m = moon_se_rot(theta0_rad, t_s);
    (state_se_rot[0] - m[0]).hypot(state_se_rot[1] - m[1])
}

/// The Moon's solar phase angle at `t_s`, in [0, 2 pi).
pub fn solar_phase(theta0_rad: f64, t_s: f64) -> f64 {
    (theta0_rad + w_synodic() * t_s).rem_euclid(std::f64::consts::TAU)
}

/// A departure from the Moon's centre on the v-infinity globe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Departure {
    /// Hyperbolic excess speed, km/s.
    pub vinf_kms: f64,
    /// Solar phase angle of the Moon at departure, rad.
    pub theta0_rad: f64,
    /// `i` or `o`.
    pub subscript: Subscript,
    /// Latitude on the v-infinity globe, rad, in [-pi/2, pi/2].
    pub lat_rad: f64,
}

impl Departure {
    /// Validates and builds a departure.
    pub fn new(vinf_kms: f64, theta0_rad: f64, subscript: Subscript, lat_rad: f64) -> Result<Self> {
        positive("vinf_kms", vinf_kms)?;
        if vinf_kms >= crate::constants::C_LIGHT_KMS {
            return Err(CoreError::InvalidInput { name: "vinf_kms", value: vinf_kms, reason: "must be below the speed of light" });
        }
        finite("theta0", theta0_rad)?;
        finite("lat", lat_rad)?;
        if lat_rad.abs() > std::f64::consts::FRAC_PI_2 {
            return Err(CoreError::InvalidInput {
                name: "lat_deg",
                value: lat_rad.to_degrees(),
                reason: "must lie in [-90, 90]",
            });
        }
        Ok(Self { vinf_kms, theta0_rad, subscript, lat_rad })
    }

    /// The same departure at another latitude (not validated).
    pub fn with_lat(self, lat_rad: f64) -> Self {
        Self { lat_rad, ..self }
    }

    /// The v-infinity vector in the Moon's local (Rhat, Vhat) basis, km/s.
    pub fn vinf_local(&self) -> [f64; 2] {
        let (sl, cl) = self.lat_rad.sin_cos();
        [self.vinf_kms * cl * self.subscript.sin_lon(), self.vinf_kms * sl]
    }

    /// Initial `eci` state `[x, y, vx, vy]` (km, km/s): `r0 = rM(0)`,
    /// `v0 = vM(0) + vinf [cos(lat) sin(lon) Rhat + sin(lat) Vhat]`.
    pub fn state_eci(&self) -> [f64; 4] {
        let m = moon_eci(self.theta0_rad, 0.0);
        let (s, c) = self.theta0_rad.sin_cos();
        let [vr, vt] = self.vinf_local();
        [m[0], m[1], m[2] + vr * c - vt * s, m[3] + vr * s + vt * c]
    }

    /// Initial `se-rot` state (equal to `eci` in position at t = 0).
    pub fn state_se_rot(&self) -> [f64; 4] {
        eci_to_se_rot(0.0, &self.state_eci())
    }

    /// Derivative of the initial `se-rot` state with respect to the v-infinity magnitude
    /// (per km/s): the unit departure direction in the velocity components.
    pub fn dstate_dvinf(&self) -> [f64; 4] {
        let (s, c) = self.theta0_rad.sin_cos();
        let (sl, cl) = self.lat_rad.sin_cos();
        let (ur, ut) = (cl * self.subscript.sin_lon(), sl);
        [0.0, 0.0, ur * c - ut * s, ur * s + ut * c]
    }

    /// Derivative of the initial `se-rot` state with respect to the latitude (per rad).
    pub fn dstate_dlat(&self) -> [f64; 4] {
        let (s, c) = self.theta0_rad.sin_cos();
        let (sl, cl) = self.lat_rad.sin_cos();
        let dvr = -self.vinf_kms * sl * self.subscript.sin_lon();
        let dvt = self.vinf_kms * cl;
        // The frame change at t = 0 adds -w K r0, independent of the latitude.
        [0.0, 0.0, dvr * c - dvt * s, dvr * s + dvt * c]
    }
}

/// An arrival at the Moon decomposed on the v-infinity globe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    /// |v - vM| at arrival, km/s.
    pub vinf_kms: f64,
    /// `o` if the radial component of v-infinity is positive, else `i`.
    pub subscript: Subscript,
    /// `atan2(vinf . Vhat, |vinf . Rhat|)`, rad.
    pub lat_rad: f64,
    /// The v-infinity vector in the Moon's local (Rhat, Vhat) basis, km/s.
    pub vinf_local: [f64; 2],
    /// Solar phase angle of the Moon at arrival, rad, in [0, 2 pi).
    pub theta_rad: f64,
}

/// Decomposes the `eci` state `s` at `t_s` after a departure at `theta0_rad` (SPEC §2).
pub fn decompose_arrival(theta0_rad: f64, t_s: f64, s: &[f64; 4]) -> Arrival {
    let m = moon_eci(theta0_rad, t_s);
    let ang = theta0_rad + w_moon() * t_s;
    let (sn, c) = ang.sin_cos();
    let (dvx, dvy) = (s[2] - m[2], s[3] - m[3]);
    let vr = dvx * c + dvy * sn;
    let vt = -dvx * sn + dvy * c;
    Arrival {
        vinf_kms: vr.hypot(vt),
        subscript: if vr > 0.0 { Subscript::Outward } else { Subscript::Inward },
        lat_rad: vt.atan2(vr.abs()),
        vinf_local: [vr, vt],
        theta_rad: solar_phase(theta0_rad, t_s),
    }
}

/// The Sun's `eci` position at `t_s`: `-aS [cos wS t, sin wS t]`.
pub fn sun_eci(t_s: f64) -> [f64; 2] {
    let (s, c) = (w_sun() * t_s).sin_cos();
    [-crate::constants::A_SUN * c, -crate::constants::A_SUN * s]
}
