//! Horyu-VI's Sun–Earth–Moon configurations (SPEC §10): the Sun moved along its apparent
//! geocentric orbit by a step `dnu` of true anomaly from its DE421 position at an epoch, the
//! Moon, the Earth and the release kept; and the Sun–Earth–Moon angle `theta_sm0` that names a
//! configuration.
//!
//! **The move is a shift in time along the Sun's own orbit.** At the epoch `t0` the apparent
//! orbit is the osculating conic of the Sun relative to the Earth–Moon barycentre (DE421's
//! state there, `mu = GM_sun + GM_earth + GM_moon` of DE421): semi-major axis `a`, eccentricity
//! `e`, true anomaly `nu0`, mean motion `n = sqrt(mu / a^3)`. Kepler's equation gives the time
//! `tau` the Sun needs to move from `nu0` to `nu0 + dnu` on it:
//!
//! ```text
//! E(nu) = nu - 2 atan2(b sin nu, 1 + b cos nu),   b = e / (1 + sqrt(1 - e^2))
//! M(nu) = E(nu) - e sin E(nu),                     tau = (M(nu0 + dnu) - M(nu0)) / n
//! ```
//!
//! (`E(nu)` in the form of Broucke and Cefola, "A note on the relations between true and
//! eccentric anomalies in the two-body problem", Celest. Mech. 7, 388, 1973: continuous and
//! increasing in `nu`, so that any `dnu`, several turns too, has its `tau` without choosing a
//! branch.) The moved Sun at `t` (the clock of [`Bodies`], seconds after `t0`) is DE421's Sun
//! relative to the barycentre at `t0 + tau + t` plus the barycentre relative to the Earth at
//! `t0 + t`. `dnu = 0` gives `tau = 0` exactly and DE421's Sun bit for bit.
//!
//! Why a shift in time and not a rotation about the orbit's pole: the Sun keeps a real motion
//! over the whole flight, its distance and angular rate those of the moved anomaly (Kepler's
//! second law: 1.019 deg/day at perigee in January, 0.953 in July), where a rotation of the
//! unmoved Sun would keep the epoch's distance and rate at every step. For a Sun on a fixed
//! conic, as a four-body model like the paper's flies it, moving the starting true anomaly is
//! exactly this shift; here it is carried over to the ephemeris.
//!
//! Why the barycentre and not the geocentric Sun for the elements: the geocentric Sun's
//! osculating elements carry the Earth's monthly reflex about the barycentre (12.6 m/s): at
//! Horyu-VI's epoch they give `e = 0.01730` and `nu0 = -17.95 deg` against the barycentre's
//! `0.01668` and `-19.31 deg`, and a 180 deg step taken on them lands 0.24 deg and 224,000 km
//! from their conic's point; the barycentre's Sun lands within 0.005 deg and 4,300 km of its
//! conic's point for every 10 deg step of a turn (the planets' perturbations over half a year;
//! DE421, measured, bounded by `val_moved_sun_lies_on_the_conic`). The Earth's offset from the barycentre (up to
//! 4,700 km, 0.002 deg seen from 1 AU) is taken at `t0 + t`, not at `t0 + tau + t`: it is the
//! Moon's reflex, and the Moon stays.
//!
//! **theta_sm0** (the paper's Eq. (3)): `theta_sm = ± acos(Rm . Rs)`, the angle between the
//! geocentric directions of the Moon and the Sun, positive when `Rs` lies anticlockwise of `Rm`
//! about the Moon's orbital pole `Hhat` (SPEC §8), that is the Sun ahead of the Moon along its
//! motion (`(Rm x Rs) . Hhat > 0`), negative otherwise. The paper turns "anticlockwise" as seen
//! from the north of its Fig. 2 (the orbits drawn about the Earth); the Moon's pole is the
//! north of the Moon's orbit, 5.1 deg from the ecliptic's, and the two signs differ only for a
//! Sun within about 5 deg of the Moon's direction or its opposite, out of the plane. (At
//! Horyu-VI's epoch DE421 gives `theta_sm0 = +29.34 deg` unmoved and `-5.15 deg` with the Sun
//! moved by -30 deg, the paper's `-5.78 deg` case; the sign is the same about the Moon's pole,
//! the ecliptic's and the ICRF z axis.)

use crate::bodies::{Bodies, Gm, RealBodies, SunTable, check_flight_end};
use crate::ephemeris::{Ephemeris, Geometry, Vec3, cross, dot, norm, unit};
use crate::error::Result;
use crate::orientation::angle_deg;
use crate::release::invalid;
use crate::time::TdbSeconds;

/// The apparent orbit of the Sun at an epoch: the osculating conic of the Sun relative to the
/// Earth–Moon barycentre (see the module's notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApparentOrbit {
    /// Semi-major axis, km.
    pub a_km: f64,
    pub e: f64,
    /// True anomaly at the epoch, rad.
    pub nu0_rad: f64,
    /// Mean motion, rad/s.
    pub mean_motion_rad_s: f64,
    /// The orbit's pole (unit angular momentum), ICRF.
    pub pole: Vec3,
}

/// GM of the two-body problem of the Sun and the Earth–Moon barycentre (DE421), km^3/s^2.
pub const MU_SUN_EMB_KM3_S2: f64 = Gm::DE421.sun + Gm::DE421.earth + Gm::DE421.moon;

impl ApparentOrbit {
    /// The Sun's apparent orbit at `tdb_s` (checked against the kernel's range).
    pub fn at(eph: &Ephemeris, tdb_s: TdbSeconds) -> Result<Self> {
        eph.check_epoch(tdb_s)?;
        let (r, v) = eph.sun_wrt_emb_unchecked(tdb_s);
        let mu = MU_SUN_EMB_KM3_S2;
        let rn = norm(r);
        let a_km = 1.0 / (2.0 / rn - dot(v, v) / mu);
        let h = cross(r, v);
        let ev = crate::orientation::eccentricity_vector(r, v, mu);
        let e = norm(ev);
        let pole = unit(h);
        let (eh, rh) = (unit(ev), unit(r));
        let nu0_rad = dot(cross(eh, rh), pole).atan2(dot(eh, rh));
        if !(e < 1.0 && a_km > 0.0) {
            return Err(invalid("apparent orbit of the Sun", format!("a {a_km} km, e {e}"), "is not an ellipse"));
        }
        Ok(Self { a_km, e, nu0_rad, mean_motion_rad_s: (mu / a_km.powi(3)).sqrt(), pole })
    }

    /// The mean anomaly at true anomaly `nu_rad`, continuous and increasing in it (see the
    /// module's notes), rad.
    fn mean_anomaly_rad(&self, nu_rad: f64) -> f64 {
        let e = self.e;
        let b = e / (1.0 + (1.0 - e * e).sqrt());
        let (s, c) = nu_rad.sin_cos();
        let big_e = nu_rad - 2.0 * (b * s).atan2(1.0 + b * c);
        big_e - e * big_e.sin()
    }

    /// The time the Sun needs to move by `dnu_deg` of true anomaly from the epoch's, s
    /// (negative for a step back); 0 exactly for 0.
    pub fn time_to_move_s(&self, dnu_deg: f64) -> Result<f64> {
        if !dnu_deg.is_finite() {
            return Err(invalid("dnu_deg", dnu_deg, "must be finite"));
        }
        let nu1 = self.nu0_rad + dnu_deg.to_radians();
        let tau = (self.mean_anomaly_rad(nu1) - self.mean_anomaly_rad(self.nu0_rad)) / self.mean_motion_rad_s;
        if !tau.is_finite() {
            return Err(invalid("dnu_deg", format!("{dnu_deg:e}"), "is too large: the Sun's time shift along its orbit is not finite"));
        }
        Ok(tau)
    }
}

/// DE421 from a departure epoch with the Sun moved along its apparent orbit by `dnu_deg` of
/// true anomaly (see the module's notes); the Moon and the GM values are [`RealBodies`]'.
#[derive(Debug, Clone)]
pub struct SunMoved<'a> {
    real: RealBodies<'a>,
    dnu_deg: f64,
    tau_s: f64,
    sun: SunTable,
}

impl<'a> SunMoved<'a> {
    /// The bodies from `t0_tdb_s` on, for flights of up to `max_days`, the Sun moved by
    /// `dnu_deg`: the Moon's epochs and the moved Sun's (`t0 + tau` to `t0 + tau + max_days`)
    /// are checked against the kernel's range here, once.
    pub fn new(eph: &'a Ephemeris, t0_tdb_s: TdbSeconds, max_days: f64, dnu_deg: f64) -> Result<Self> {
        let real = RealBodies::new(eph, t0_tdb_s, max_days)?;
        let tau_s = ApparentOrbit::at(eph, t0_tdb_s)?.time_to_move_s(dnu_deg)?;
        let span_s = max_days * 86_400.0;
        for t in [t0_tdb_s + tau_s, t0_tdb_s + tau_s + span_s] {
            check_flight_end(eph, t0_tdb_s, max_days, t).map_err(|e| match e {
                crate::EphemError::OutOfRange { date, start, end } => {
                    crate::EphemError::OutOfRange { date: format!("{date}, where the Sun moved by {dnu_deg} deg of true anomaly is read"), start, end }
                }
                e => e,
            })?;
        }
        Ok(Self { sun: SunTable::moved(eph, t0_tdb_s, span_s, tau_s), real, dnu_deg, tau_s })
    }

    /// [`SunMoved::new`] for a flight asked with `sun_shift_deg` (the name the thrust flights,
    /// the low-thrust designs, Python and the CLI give the step): a step that is not finite,
    /// or too large for a finite time shift, is an `InvalidInput` naming `sun_shift_deg`.
    pub fn shifted(eph: &'a Ephemeris, t0_tdb_s: TdbSeconds, max_days: f64, sun_shift_deg: f64) -> Result<Self> {
        if !sun_shift_deg.is_finite() {
            return Err(invalid("sun_shift_deg", sun_shift_deg, "must be finite"));
        }
        Self::new(eph, t0_tdb_s, max_days, sun_shift_deg).map_err(|e| match e {
            crate::EphemError::InvalidInput { name: "dnu_deg", value, reason } => crate::EphemError::InvalidInput { name: "sun_shift_deg", value, reason },
            e => e,
        })
    }

    /// The step of true anomaly, deg.
    pub fn dnu_deg(&self) -> f64 {
        self.dnu_deg
    }

    /// The time shift of the Sun along its orbit, s.
    pub fn tau_s(&self) -> f64 {
        self.tau_s
    }

    /// The unmoved bodies.
    pub fn real(&self) -> &RealBodies<'a> {
        &self.real
    }
}

impl Bodies for SunMoved<'_> {
    fn geometry(&self, t_s: f64) -> Geometry {
        let t = self.real.t0_tdb_s() + t_s;
        let eph = self.real.ephemeris();
        Geometry { moon: eph.geometry_unchecked(t).moon, sun_r_km: eph.sun_state_moved_unchecked(t, self.tau_s).0 }
    }
    fn sun_km(&self, t_s: f64) -> Vec3 {
        self.sun.at(t_s)
    }
    fn moon_km(&self, t_s: f64) -> Vec3 {
        self.real.moon_km(t_s)
    }
    fn gm(&self) -> Gm {
        self.real.gm()
    }
}

/// The Sun–Earth–Moon angle of a geometry, deg in (-180, 180] (the paper's Eq. (3), the sign
/// about the Moon's orbital pole: see the module's notes).
pub fn theta_sm_deg(g: &Geometry) -> f64 {
    let (rm, rs) = (g.moon.r_km, g.sun_r_km);
    let angle = angle_deg(rm, rs);
    if dot(cross(rm, rs), g.moon_frame().h_hat) < 0.0 { -angle } else { angle }
}

/// `theta_sm0`: the Sun–Earth–Moon angle at `tdb_s` with the Sun moved by `dnu_deg` of true
/// anomaly (0: DE421's own), deg.
pub fn theta_sm0_deg(eph: &Ephemeris, tdb_s: TdbSeconds, dnu_deg: f64) -> Result<f64> {
    Ok(theta_sm_deg(&SunMoved::new(eph, tdb_s, 0.0, dnu_deg)?.geometry(0.0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ephemeris::sub;
    use crate::leg::tests_kernel as kernel;
    use crate::time::parse_tdb_seconds;

    fn horyu_epoch() -> TdbSeconds {
        parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap()
    }

    /// A step of 0 is DE421's Sun, bit for bit, in the table and in the geometry; the Moon
    /// is DE421's at every step.
    #[test]
    fn val_no_move_is_de421() {
        let eph = kernel();
        let t0 = horyu_epoch();
        let (real, moved) = (RealBodies::new(&eph, t0, 90.0).unwrap(), SunMoved::new(&eph, t0, 90.0, 0.0).unwrap());
        assert_eq!(moved.tau_s(), 0.0);
        let other = SunMoved::new(&eph, t0, 90.0, -30.0).unwrap();
        for k in 0..200 {
            let t = k as f64 * 90.0 * 86_400.0 / 200.0 + 17.3;
            assert_eq!(moved.sun_km(t), real.sun_km(t), "t {t}");
            assert_eq!(moved.geometry(t), real.geometry(t), "t {t}");
            assert_eq!((other.geometry(t).moon, other.moon_km(t)), (real.geometry(t).moon, real.moon_km(t)), "t {t}");
            assert!(norm(sub(other.sun_km(t), real.sun_km(t))) > 1e7);
        }
        assert_eq!(moved.gm(), real.gm());
    }

    /// Tolerances of the moved Sun against the epoch's conic (the barycentre's departure from
    /// its osculating conic over half a year, plus the Earth's offset from the barycentre):
    /// angle about the pole, deg, and distance, km.
    const CONIC_ANGLE_DEG: f64 = 0.01;
    const CONIC_DISTANCE_KM: f64 = 8_000.0;

    /// For every 10 deg step of a turn, the moved Sun (seen from the barycentre at the epoch)
    /// has turned by the step about the apparent orbit's pole and lies at the conic's distance
    /// `p / (1 + e cos(nu0 + dnu))`; its time shift is Kepler's second law integrated here by
    /// quadrature, `dt = r^2 / h dnu` (Simpson, 2,000 intervals), not by Kepler's equation.
    #[test]
    fn val_moved_sun_lies_on_the_conic() {
        let eph = kernel();
        let t0 = horyu_epoch();
        let orbit = ApparentOrbit::at(&eph, t0).unwrap();
        let (a, e) = (orbit.a_km, orbit.e);
        let p = a * (1.0 - e * e);
        let h = (MU_SUN_EMB_KM3_S2 * p).sqrt();
        let radius = |nu: f64| p / (1.0 + e * nu.cos());
        let (s0, _) = eph.sun_wrt_emb_unchecked(t0);
        let earth_off = sub(s0, eph.geometry(t0).unwrap().sun_r_km);
        let (mut worst_angle, mut worst_dist, mut worst_tau): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for step in -18..=18 {
            let dnu = 10.0 * step as f64;
            let moved = SunMoved::new(&eph, t0, 1.0, dnu).unwrap();
            // Simpson's rule on dt/dnu = r^2 / h from nu0 to nu0 + dnu.
            let (n, nu0, span) = (2000, orbit.nu0_rad, dnu.to_radians());
            let f = |k: usize| radius(nu0 + span * k as f64 / n as f64).powi(2) / h;
            let tau = span / n as f64 / 3.0 * (1..n).fold(f(0) + f(n), |acc, k| acc + if k % 2 == 1 { 4.0 } else { 2.0 } * f(k));
            worst_tau = worst_tau.max((moved.tau_s() - tau).abs());
            // The moved Sun from the barycentre: the geocentric one plus the Earth's offset.
            let s = moved.geometry(0.0).sun_r_km;
            let from_emb = [0, 1, 2].map(|i| s[i] + earth_off[i]);
            let turned = dot(cross(s0, from_emb), orbit.pole).atan2(dot(s0, from_emb)).to_degrees();
            let d_angle = (turned - dnu + 180.0).rem_euclid(360.0) - 180.0;
            worst_angle = worst_angle.max(d_angle.abs());
            worst_dist = worst_dist.max((norm(from_emb) - radius(nu0 + span)).abs());
        }
        eprintln!("moved Sun vs the conic: angle {worst_angle:.2e} deg, distance {worst_dist:.0} km, tau vs quadrature {worst_tau:.2e} s");
        assert!(worst_tau < 1e-3, "{worst_tau} s");
        assert!(worst_angle < CONIC_ANGLE_DEG && worst_dist < CONIC_DISTANCE_KM, "{worst_angle} deg, {worst_dist} km");
    }

    /// The sign of theta_sm: positive with the Sun ahead of the Moon along its motion, the
    /// magnitude the angle between the two directions.
    #[test]
    fn val_theta_sm_sign() {
        let moon = crate::State { r_km: [1.0, 0.0, 0.0], v_kms: [0.0, 1.0, 0.0] };
        let at = |deg: f64| {
            let (s, c) = deg.to_radians().sin_cos();
            theta_sm_deg(&Geometry { moon, sun_r_km: [c * 1.5e8, s * 1.5e8, 0.2e8] })
        };
        for deg in [-170.0_f64, -30.0, -5.0, 5.0, 60.0, 179.0] {
            let want = deg.signum() * angle_deg([1.0, 0.0, 0.0], [deg.to_radians().cos() * 1.5, deg.to_radians().sin() * 1.5, 0.2]);
            assert!((at(deg) - want).abs() < 1e-12, "{deg}: {} vs {want}", at(deg));
        }
    }

    /// Tolerated differences from jplephem's computation: s, km, deg.
    const JPL_TAU_S: f64 = 1e-3;
    const JPL_SUN_KM: f64 = 1e-3;
    const JPL_THETA_DEG: f64 = 1e-9;

    /// The 37 configurations of a turn (dnu = -180 to 180 deg by 10) against
    /// `data/reference/horyu/sun_moved.csv`, written by `scripts/reference/horyu_sun_moved.py`
    /// from jplephem with its own elements, Kepler's equation (half-angle form) and angle: the
    /// time shift, the moved geocentric Sun and theta_sm0, the unmoved one (dnu = 0) included.
    #[test]
    fn val_jplephem_configurations() {
        let eph = kernel();
        let text = include_str!("../../../data/reference/horyu/sun_moved.csv");
        let (mut worst_tau, mut worst_sun, mut worst_theta): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let mut rows = 0;
        for line in text.lines().skip(1) {
            let c: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            let (t0, dnu) = (c[0], c[1]);
            assert!((t0 - horyu_epoch()).abs() < 2e-3, "{t0}");
            let moved = SunMoved::new(&eph, t0, 0.0, dnu).unwrap();
            worst_tau = worst_tau.max((moved.tau_s() - c[2]).abs());
            worst_sun = worst_sun.max(norm(sub(moved.geometry(0.0).sun_r_km, [c[3], c[4], c[5]])));
            worst_theta = worst_theta.max((theta_sm0_deg(&eph, t0, dnu).unwrap() - c[6]).abs());
            rows += 1;
        }
        eprintln!("vs jplephem: tau {worst_tau:.2e} s, Sun {worst_sun:.2e} km, theta_sm0 {worst_theta:.2e} deg");
        assert_eq!(rows, 37);
        assert!(worst_tau < JPL_TAU_S && worst_sun < JPL_SUN_KM && worst_theta < JPL_THETA_DEG, "{worst_tau} s, {worst_sun} km, {worst_theta} deg");
    }

    /// The release flown among the moved bodies: with a step of 0 it is `first_periapsis`'s
    /// flight exactly; with the Sun moved by -30 deg Horyu-VI's release flies by instead of
    /// hitting the Moon, at a periapsis (`rho . u = 0`) whose solar phase is the moved Sun's.
    #[test]
    fn val_first_periapsis_among_moved_bodies() {
        use crate::release::{Elements, MU_EARTH_HORYU_KM3_S2, Release, Settings, first_periapsis, first_periapsis_with};
        let eph = kernel();
        let el = Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 };
        let set = Settings::default();
        for t0 in [horyu_epoch(), horyu_epoch() + 7200.0] {
            let rel = Release::from_elements(t0, &el, MU_EARTH_HORYU_KM3_S2).unwrap();
            let same = SunMoved::new(&eph, t0, set.max_days, 0.0).unwrap();
            assert_eq!(first_periapsis_with(&eph, &same, &rel, &set), first_periapsis(&eph, &rel, &set));
        }
        let rel = Release::from_elements(horyu_epoch(), &el, MU_EARTH_HORYU_KM3_S2).unwrap();
        assert!(first_periapsis(&eph, &rel, &set).unwrap_err().to_string().contains("impacts the Moon"));
        let moved = SunMoved::new(&eph, horyu_epoch(), set.max_days, -30.0).unwrap();
        let fl = first_periapsis_with(&eph, &moved, &rel, &set).unwrap();
        assert!(dot(fl.rho_km, fl.u_kms).abs() < 1e-4 && fl.alt_km > 0.0 && fl.ecc > 1.0, "{fl:?}");
        let phase = moved.geometry(fl.since_release_s).phase_deg();
        assert!((fl.theta_deg - phase).abs() < 1e-12 && (fl.theta_deg - eph.phase_deg(fl.tdb_s).unwrap()).abs() > 10.0, "{} vs {phase}", fl.theta_deg);
    }

    /// A step that is not finite, and a moved Sun read outside the kernel, are one-line errors.
    #[test]
    fn bad_moves_are_refused() {
        let eph = kernel();
        let t0 = horyu_epoch();
        let m = SunMoved::new(&eph, t0, 10.0, f64::NAN).unwrap_err().to_string();
        assert!(m.contains("invalid dnu_deg = NaN") && !m.contains('\n'), "{m}");
        let (start, _) = eph.range_tdb_s();
        let e = SunMoved::new(&eph, start + 10.0 * 86_400.0, 10.0, -60.0).unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, crate::EphemError::OutOfRange { .. }), "{m}");
        assert!(m.contains("where the Sun moved by -60 deg") && m.contains("outside the ephemeris kernel's range") && !m.contains('\n'), "{m}");
    }
}
