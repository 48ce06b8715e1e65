//! A table leg re-converged in the real ephemeris (SPEC §8, massless Moon).
//!
//! The leg departs from the Moon's centre at the date,
//! `v0 = vM + vinf [cos(beta) (cos(lat) sin(lon) Rhat + sin(lat) Vhat) + sin(beta) Hhat]`, and must
//! end at the Moon: the residual is the miss vector `r(TOF) - rM(TOF)` (3), the unknowns
//! `(lat0, beta, TOF)` (3); the Jacobian comes from the velocity sensitivities
//! ([`crate::propagate::fly`]) and `d miss / d TOF = v(TOF) - vM(TOF)`.
//!
//! The corrector is a Newton iteration inside a trust region (steps capped in degrees and days,
//! the region grown on success and cut on any step that does not reduce the miss), because the
//! table leg flown unchanged misses the real Moon by 10^4–10^6 km and a plain Newton step from
//! there can land on another family. By default the leg is first continued from the model to
//! DE421 in the homotopy parameter `s` ([`crate::bodies::Blend`]): at `s = 0` the table leg is
//! a solution of the model laid at the date ([`crate::bodies::ModelBodies::at`]); `s` grows
//! from [`Settings::first_ds`] with step control, each step predicted by a secant and corrected
//! to [`Settings::stone_miss_km`] (to the full tolerance at `s = 1`). Where the homotopy fails
//! or ends in another family, the direct correction in DE421 from the table values is tried,
//! and the solution of the table's family is kept. Measured on 80 random legs (benches/
//! ephemeris_leg.py): homotopy first needs a median 10 iterations, direct first 17, for the
//! same outcomes; larger first steps (0.5, 1) change family twice as often.
//! Far from the Moon (miss above [`SWITCH_KM`]) the propagations run at [`COARSE_RTOL`].
//!
//! The flight is named as the tables name their legs (SPEC §3), with the Moon's instantaneous
//! distance in place of `aM`: revolution breaks at the crossings of `|r| = |rM(t)|` in the
//! arrival's direction and at the apsides on the wrong side of it ([`EphemerisLeg::flown_name`]).
//!
//! Whether the leg is still the table's family (SPEC §8) is decided by identity by continuation,
//! judged with a hysteresis band on the Moon's distance, because the real Moon's distance swings
//! by about ±[`MOON_DISTANCE_BAND`] about `aM` and a loop that hovers near it crosses `|rM(t)|` where
//! the model's circle is crossed once or not at all, which adds or moves breaks. The leg keeps
//! the table's family when its flown name is the table's, or else when all of these hold:
//! - it arrives with the table's subscript (another arrival subscript is always a change);
//! - the table leg flown in the model laid at the date (circle `aM`) has the table's name;
//! - the banded breaks ([`banded_breaks`]) of the two flights pair up one to one, and every
//!   revolution boundary (each break, and the arrival) moved by at most [`KEEP_FAMILY_DAYS`]:
//!   the re-convergence continued the table leg without a jump.
//!
//! Banded breaks: the side of the Moon's distance the leg is on changes only at an apsis beyond
//! the band (`| |r| / |rM| - 1 | > MOON_DISTANCE_BAND`), so the crossings of the Moon's swing
//! (two or four where the circle is crossed once, or none where an apsis grazes it) do not
//! count; then the breaks of SPEC §3 on that side (a change in the arrival's direction, a
//! perigee outside, an apogee inside). A loop whose apsis stays within the band is counted at
//! its apsis, in both flights alike.

use crate::bodies::{Bodies, Blend, ModelBodies, RealBodies};
use crate::ephemeris::{Ephemeris, Geometry, MoonFrame, Vec3, dot, norm};
use crate::error::{EphemError, Result};
use crate::propagate::{Event, Flown, Force, fly};
use crate::time::TdbSeconds;
use moonhop_core::constants::{A_MOON, R_EARTH, SECONDS_PER_DAY};
use moonhop_core::propagate::{Apsis, Crossing};
use moonhop_core::{Subscript, Tolerances};
use moonhop_families::naming;

/// Largest difference between the date's solar phase and the table leg's theta0, deg: beyond
/// it the leg is not a guess at that date (look the family up at the date's phase instead).
pub const MAX_PHASE_MISMATCH_DEG: f64 = 2.0;
/// Longest leg, days (the tables stop at 180 d; room for the TOF to grow).
pub const MAX_TOF_DAYS: f64 = 240.0;

/// Relative tolerance of the propagations while the miss is above [`SWITCH_KM`].
pub const COARSE_RTOL: f64 = 1e-10;
/// Miss below which the corrector flies at the settings' tolerance, km.
pub const SWITCH_KM: f64 = 1.0;
/// A miss tolerance this loose (km) is judged on the coarse propagations.
pub const COARSE_ENOUGH_KM: f64 = 0.1;

/// Half-width of the hysteresis band about the Moon's distance, as a fraction of `|rM(t)|`:
/// the leg changes side of the Moon's distance only at an apsis beyond it ([`banded_breaks`]).
/// The real Moon's mean orbital eccentricity, 0.055: the swing of its distance about `aM`
/// (DE421, 2025-2035: 356,446 to 406,691 km, `aM` - 7.3 % to + 5.8 %).
pub const MOON_DISTANCE_BAND: f64 = 0.055;
/// Largest move of a revolution boundary (a break or the arrival), days, of a leg that keeps
/// the table's family when its flown name differs: a sixth of a revolution letter's month
/// (`naming::MONTH_DAYS / 6` = 5 d); the same branch's next solution meets the Moon a lunar
/// month (~27 d) earlier or later. In docs/ephemeris-legs.md's sample the legs kept this way
/// moved their arrival by at most 3.5 d, and the legs with the table's arrival subscript and
/// as many letters that are not kept moved by 6.8 d or more.
pub const KEEP_FAMILY_DAYS: f64 = naming::MONTH_DAYS / 6.0;

/// A leg of the tables, the start of a re-convergence.
#[derive(Debug, Clone, PartialEq)]
pub struct TableLeg {
    pub name: String,
    pub vinf_kms: f64,
    pub departure: Subscript,
    pub theta0_deg: f64,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
}

impl From<&moonhop_families::Transfer> for TableLeg {
    /// A transfer of the tables (or an exact one at any phase) as the start of a re-convergence.
    fn from(t: &moonhop_families::Transfer) -> Self {
        TableLeg {
            name: t.name.clone(),
            vinf_kms: t.vinf_kms,
            departure: t.departure,
            theta0_deg: t.theta0_deg,
            lat0_deg: t.lat0_deg,
            tof_days: t.tof_days,
            vinf_f_kms: t.vinf_f_kms,
        }
    }
}

/// Settings of the re-convergence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Converged when the miss is below this, km.
    pub miss_tol_km: f64,
    /// Budget of Newton iterations of one correction (the model's, at the homotopy's start).
    pub max_iterations: usize,
    /// ... of the direct correction in DE421, from the table values.
    pub direct_iterations: usize,
    /// ... of each homotopy step.
    pub step_iterations: usize,
    /// Miss accepted at the homotopy's intermediate points (s < 1), km.
    pub stone_miss_km: f64,
    /// First homotopy step.
    pub first_ds: f64,
    /// Try the homotopy before the direct correction.
    pub homotopy_first: bool,
    /// Largest step at trust radius 1: lat0 and beta in deg, TOF in days.
    pub step_deg: f64,
    pub step_days: f64,
    /// Smallest homotopy step before giving up.
    pub min_ds: f64,
    /// Integration tolerances.
    pub tol: Tolerances,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            miss_tol_km: 1e-4,
            max_iterations: 40,
            direct_iterations: 12,
            step_iterations: 8,
            stone_miss_km: 1.0,
            first_ds: 0.25,
            homotopy_first: true,
            step_deg: 1.0,
            step_days: 1.0,
            min_ds: 1.0 / 64.0,
            tol: Tolerances::default(),
        }
    }
}

/// How a re-convergence ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Converged; same family as the table leg (its flown name is the table's, or it continued
    /// the table leg without a jump: see the module's notes); perigee above the Earth's surface.
    Converged,
    /// Converged, but another family: another arrival subscript, or revolution breaks, judged
    /// with the hysteresis band ([`banded_breaks`]), that do not pair up with the table leg's
    /// within [`KEEP_FAMILY_DAYS`].
    FamilyChanged,
    /// Converged, but its perigee is inside the Earth.
    Impact,
    /// No solution found (the best point is reported).
    Failed,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::FamilyChanged => "family_changed",
            Self::Impact => "impact",
            Self::Failed => "failed",
        }
    }
}

/// Which way the solution was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Newton in DE421 from the table values.
    Direct,
    /// Continuation from the model to DE421 in this many accepted steps.
    Homotopy { steps: usize },
}

/// A re-converged leg.
#[derive(Debug, Clone, PartialEq)]
pub struct EphemerisLeg {
    pub status: Status,
    pub method: Method,
    /// The family of the solution: the table leg's name when it keeps the table's family
    /// (status `Converged` or `Impact` with the same family, and when failed), else its
    /// [`flown_name`](Self::flown_name).
    pub name: String,
    /// The name the DE421 flight itself gives by the tables' rule (SPEC §3) with `|rM(t)|` in
    /// place of `aM`; the table's when failed. It differs from `name` when the leg kept the
    /// table's family although the Moon's swing added or moved a break.
    pub flown_name: String,
    pub departure_tdb_s: TdbSeconds,
    pub lat0_deg: f64,
    pub beta_deg: f64,
    pub tof_days: f64,
    /// Final distance to the Moon, km.
    pub miss_km: f64,
    /// Departure state, geocentric ICRF, km and km/s.
    pub r0_km: Vec3,
    pub v0_kms: Vec3,
    /// Arrival excess velocity, ICRF, km/s, its magnitude and its angles in the arrival's
    /// Moon frame (SPEC §8: `beta_f = asin(vinf_f . Hhat / |vinf_f|)`).
    pub vinf_f_icrf_kms: Vec3,
    pub vinf_f_kms: f64,
    pub lat_f_deg: f64,
    pub beta_f_deg: f64,
    pub arrival: Subscript,
    /// The real solar phase at the arrival, deg (NaN when failed): the theta0 of a next leg.
    pub theta_f_deg: f64,
    /// Lowest perigee along the leg, km (infinite when the leg has none).
    pub min_perigee_km: f64,
    /// Newton iterations spent in all.
    pub iterations: usize,
    /// Changes from the table: lat0 (deg), TOF (days), arrival v-infinity (km/s).
    pub d_lat0_deg: f64,
    pub d_tof_days: f64,
    pub d_vinf_f_kms: f64,
}

/// The unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
struct X {
    lat: f64,
    beta: f64,
    tof_s: f64,
}

impl X {
    fn axpy(self, k: f64, d: [f64; 3]) -> Self {
        Self { lat: self.lat + k * d[0], beta: self.beta + k * d[1], tof_s: self.tof_s + k * d[2] }
    }
    fn minus(self, o: Self) -> [f64; 3] {
        [self.lat - o.lat, self.beta - o.beta, self.tof_s - o.tof_s]
    }
}

/// One leg's residual and Jacobian.
struct Eval {
    miss: Vec3,
    jac: [[f64; 3]; 3],
    flown: Flown,
    moon_f: Geometry,
    /// Flown at the settings' tolerance with events (ready to be described).
    final_quality: bool,
}

/// The departure direction and its derivatives in lat and beta.
fn direction(f: &MoonFrame, sin_lon: f64, lat: f64, beta: f64) -> [Vec3; 3] {
    let (sl, cl) = lat.sin_cos();
    let (sb, cb) = beta.sin_cos();
    let comb = |r: f64, v: f64, h: f64| -> Vec3 {
        [r * f.r_hat[0] + v * f.v_hat[0] + h * f.h_hat[0], r * f.r_hat[1] + v * f.v_hat[1] + h * f.h_hat[1], r * f.r_hat[2] + v * f.v_hat[2] + h * f.h_hat[2]]
    };
    [
        comb(cb * cl * sin_lon, cb * sl, sb),
        comb(-cb * sl * sin_lon, cb * cl, 0.0),
        comb(-sb * cl * sin_lon, -sb * sl, cb),
    ]
}

/// The problem at one homotopy point.
struct Problem<'a, B: Bodies> {
    force: Force<'a, B>,
    vinf_kms: f64,
    sin_lon: f64,
    max_tof_s: f64,
    tol: Tolerances,
}

impl<B: Bodies> Problem<'_, B> {
    fn departure(&self, x: X) -> ([f64; 6], [Vec3; 3]) {
        let g = self.force.bodies.geometry(0.0);
        let d = direction(&g.moon_frame(), self.sin_lon, x.lat, x.beta);
        let m = g.moon;
        let v = self.vinf_kms;
        (
            [m.r_km[0], m.r_km[1], m.r_km[2], m.v_kms[0] + v * d[0][0], m.v_kms[1] + v * d[0][1], m.v_kms[2] + v * d[0][2]],
            d,
        )
    }

    fn eval(&self, x: X, events: bool, fine: bool) -> Result<Eval> {
        if !(x.tof_s > 0.0 && x.tof_s <= self.max_tof_s && x.lat.abs() <= std::f64::consts::FRAC_PI_2 && x.beta.abs() <= std::f64::consts::FRAC_PI_2) {
            return Err(EphemError::InvalidInput { name: "leg", value: format!("{x:?}"), reason: "outside lat, beta in [-90, 90] deg, 0 < TOF <= the longest leg" });
        }
        let (y0, d) = self.departure(x);
        let tol = if fine { self.tol } else { Tolerances { rtol: COARSE_RTOL.max(self.tol.rtol), ..self.tol } };
        let flown = fly(&self.force, y0, x.tof_s, &tol, events)?;
        let y = &flown.y;
        let g = self.force.bodies.geometry(x.tof_s);
        let miss = [y[0] - g.moon.r_km[0], y[1] - g.moon.r_km[1], y[2] - g.moon.r_km[2]];
        let mut jac = [[0.0; 3]; 3];
        for i in 0..3 {
            // X = dr/dv0 (row i), times dv0/dlat and dv0/dbeta.
            let row = [y[6 + 3 * i], y[7 + 3 * i], y[8 + 3 * i]];
            jac[i][0] = self.vinf_kms * dot(row, d[1]);
            jac[i][1] = self.vinf_kms * dot(row, d[2]);
            jac[i][2] = y[3 + i] - g.moon.v_kms[i];
        }
        Ok(Eval { miss, jac, flown, moon_f: g, final_quality: fine && events })
    }

    /// Newton in a trust region from `x`; the last point evaluated, its evaluation, whether it
    /// converged, and the iterations spent.
    fn correct(&self, x: X, set: &Settings, miss_tol_km: f64, max_iterations: usize) -> (X, Option<Eval>, bool, usize) {
        // Far from the Moon the iterates only need the direction of the step: they are flown
        // at COARSE_RTOL, and at the settings' tolerance from SWITCH_KM on.
        let mut fine = false;
        let Ok(mut e) = self.eval(x, false, fine) else { return (x, None, false, 0) };
        let (mut x, mut radius, mut it) = (x, 1.0_f64, 0);
        let scale = [set.step_deg.to_radians(), set.step_deg.to_radians(), set.step_days * SECONDS_PER_DAY];
        let done = |e: &Eval, fine: bool| norm(e.miss) < miss_tol_km && (fine || miss_tol_km >= COARSE_ENOUGH_KM);
        loop {
            if !fine && norm(e.miss) < SWITCH_KM && miss_tol_km < COARSE_ENOUGH_KM {
                fine = true;
                match self.eval(x, true, true) {
                    Ok(ef) => e = ef,
                    Err(_) => return (x, None, false, it),
                }
            }
            if done(&e, fine) {
                return (x, Some(e), true, it);
            }
            if it >= max_iterations {
                break;
            }
            let f = norm(e.miss);
            it += 1;
            let Some(d) = solve3(e.jac, e.miss) else { break };
            let big = (0..3).map(|k| d[k].abs() / scale[k]).fold(0.0, f64::max);
            let k = if big > radius { radius / big } else { 1.0 };
            let xt = x.axpy(-k, d);
            match self.eval(xt, fine, fine) {
                Ok(et) if norm(et.miss) < f => {
                    (x, e) = (xt, et);
                    if k == 1.0 || big * k >= 0.99 * radius {
                        radius = (2.0 * radius).min(16.0);
                    }
                }
                _ => {
                    // A quarter of the step tried (in units of the step scale).
                    radius = 0.25 * big * k;
                    if radius < 1e-9 {
                        break;
                    }
                }
            }
        }
        let ok = done(&e, fine);
        (x, Some(e), ok, it)
    }
}

/// `J d = r` by Gaussian elimination with partial pivoting; `None` when singular.
fn solve3(mut a: [[f64; 3]; 3], mut b: Vec3) -> Option<Vec3> {
    for c in 0..3 {
        let p = (c..3).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if !(a[p][c].abs() > 0.0) || !a[p][c].is_finite() {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..3 {
            let m = a[r][c] / a[c][c];
            for k in c..3 {
                a[r][k] -= m * a[c][k];
            }
            b[r] -= m * b[c];
        }
    }
    let mut x = [0.0; 3];
    for c in (0..3).rev() {
        let s: f64 = (c + 1..3).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The family name of a flown leg (see the module's notes).
fn name_of(flown: &Flown, departure: Subscript, arrival: Subscript, tof_s: f64) -> String {
    let crossings: Vec<Crossing> =
        flown.crossings.iter().map(|c| Crossing { t_s: c.t_s, outward: c.rising, moon_dist_km: f64::NAN, phase_err_rad: f64::NAN }).collect();
    // NOTE: the naming rule compares apsides with aM; scaling each apsis by aM / |rM(t)| makes
    // it compare with the Moon's distance at that time instead.
    let apsides: Vec<Apsis> =
        flown.apsides.iter().map(|a| Apsis { t_s: a.t_s, r_km: a.r_km * A_MOON / a.moon_r_km, perigee: a.rising, pos_km: [f64::NAN; 2] }).collect();
    let breaks = naming::revolution_breaks(&crossings, &apsides, arrival, tof_s);
    naming::family_name(&naming::revolution_days(&breaks, tof_s), departure, arrival)
}

/// The revolution breaks of a flown leg with a hysteresis band on the Moon's distance (see the
/// module's notes), s, in order. The side of `|rM(t)|` the leg is on starts as its departure's
/// (outside for `o`) and changes only at an apsis beyond `band` (`| |r| / |rM| - 1 | > band`)
/// on the other side; a change in the arrival's direction breaks at the last crossing of
/// `|rM(t)|` in that direction since the previous apsis (their mid-time if none was recorded).
/// Every perigee while outside and every apogee while inside breaks too (SPEC §3's loops that
/// stayed outside or inside), so an apsis within the band counts on the side the leg is on.
pub fn banded_breaks(crossings: &[Event], apsides: &[Event], departure: Subscript, arrival: Subscript, tof_s: f64, band: f64) -> Vec<f64> {
    let inside = |t: f64| t > naming::ARRIVAL_GUARD_S && t < tof_s - naming::ARRIVAL_GUARD_S;
    let arrival_out = arrival == Subscript::Outward;
    let mut outside = departure == Subscript::Outward;
    let (mut prev_s, mut b) = (0.0, Vec::new());
    for a in apsides.iter().filter(|a| inside(a.t_s)) {
        let f = a.r_km / a.moon_r_km - 1.0;
        if f.abs() > band && (f > 0.0) != outside {
            outside = f > 0.0;
            if outside == arrival_out {
                let c = crossings.iter().rev().find(|c| c.rising == outside && c.t_s > prev_s && c.t_s < a.t_s && inside(c.t_s)).map(|c| c.t_s);
                b.push(c.unwrap_or(0.5 * (prev_s + a.t_s)));
            }
        }
        if a.rising == outside {
            b.push(a.t_s);
        }
        prev_s = a.t_s;
    }
    b.sort_by(f64::total_cmp);
    b
}

/// What the family test compares of a flight: its name (SPEC §3 with `|rM(t)|`), arrival
/// subscript, banded breaks ([`banded_breaks`]) and TOF, s.
#[derive(Debug, Clone, PartialEq)]
pub struct Boundaries {
    pub name: String,
    pub arrival: Subscript,
    pub breaks_s: Vec<f64>,
    pub tof_s: f64,
}

impl Boundaries {
    fn of(flown: &Flown, departure: Subscript, arrival: Subscript, tof_s: f64) -> Self {
        Self { name: name_of(flown, departure, arrival, tof_s), arrival, breaks_s: banded_breaks(&flown.crossings, &flown.apsides, departure, arrival, tof_s, MOON_DISTANCE_BAND), tof_s }
    }

    /// The table leg flown unchanged in `model` (the model laid at the date, where it is a
    /// solution): what a DE421 flight is compared with. `None` if it cannot be flown.
    fn of_table<M: Bodies>(model: &M, leg: &TableLeg, set: &Settings) -> Option<Self> {
        let x = X { lat: leg.lat0_deg.to_radians(), beta: 0.0, tof_s: leg.tof_days * SECONDS_PER_DAY };
        let e = problem(model, leg, set).eval(x, true, true).ok()?;
        Some(Self::of(&e.flown, leg.departure, arrival_of(&e), x.tof_s))
    }
}

/// Whether a converged flight keeps the family `table_name` (see the module's notes): its own
/// name is the table's, or `table` (the table leg flown in the model, named `table_name`)
/// arrives as it does and every revolution boundary of the two (banded breaks paired in
/// order, then the arrival) is within [`KEEP_FAMILY_DAYS`].
pub fn same_family(table_name: &str, table: Option<&Boundaries>, flight: &Boundaries) -> bool {
    let tol_s = KEEP_FAMILY_DAYS * SECONDS_PER_DAY;
    flight.name == table_name
        || table.is_some_and(|t| {
            t.name == table_name
                && t.arrival == flight.arrival
                && t.breaks_s.len() == flight.breaks_s.len()
                && t.breaks_s.iter().chain([&t.tof_s]).zip(flight.breaks_s.iter().chain([&flight.tof_s])).all(|(a, b)| (a - b).abs() <= tol_s)
        })
}

/// The arrival subscript of an evaluated leg: outward when it meets the Moon moving away from
/// the Earth relative to it.
fn arrival_of(e: &Eval) -> Subscript {
    let (y, m) = (&e.flown.y, e.moon_f.moon);
    let vf = [y[3] - m.v_kms[0], y[4] - m.v_kms[1], y[5] - m.v_kms[2]];
    if dot(vf, e.moon_f.moon_frame().r_hat) > 0.0 { Subscript::Outward } else { Subscript::Inward }
}

fn check_table(leg: &TableLeg) -> Result<()> {
    let bad = |name: &'static str, v: f64, reason: &'static str| Err(EphemError::InvalidInput { name, value: v.to_string(), reason });
    if !(leg.vinf_kms.is_finite() && leg.vinf_kms > 0.0) {
        return bad("vinf_kms", leg.vinf_kms, "must be finite and > 0");
    }
    if !(leg.lat0_deg.is_finite() && leg.lat0_deg.abs() <= 90.0) {
        return bad("lat0_deg", leg.lat0_deg, "must be in [-90, 90]");
    }
    if !(leg.tof_days.is_finite() && leg.tof_days > 0.0 && leg.tof_days <= MAX_TOF_DAYS) {
        return bad("tof_days", leg.tof_days, "must be in (0, 240]");
    }
    if !leg.theta0_deg.is_finite() {
        return bad("theta0_deg", leg.theta0_deg, "must be finite");
    }
    if !leg.vinf_f_kms.is_finite() {
        return bad("vinf_f_kms", leg.vinf_f_kms, "must be finite");
    }
    Ok(())
}

/// Re-converges the table leg `leg` departing at `t0_tdb_s` in DE421 (massless Moon).
pub fn reconverge(eph: &Ephemeris, t0_tdb_s: TdbSeconds, leg: &TableLeg, set: &Settings) -> Result<EphemerisLeg> {
    reconverge_with(eph, t0_tdb_s, leg, set, MAX_PHASE_MISMATCH_DEG)
}

/// [`reconverge`] accepting a date whose phase is up to `max_mismatch_deg` from the leg's theta0.
pub fn reconverge_with(eph: &Ephemeris, t0_tdb_s: TdbSeconds, leg: &TableLeg, set: &Settings, max_mismatch_deg: f64) -> Result<EphemerisLeg> {
    check_table(leg)?;
    let real = RealBodies::new(eph, t0_tdb_s, MAX_TOF_DAYS)?;
    let g0 = real.geometry(0.0);
    let phase = g0.phase_deg();
    let off = (phase - leg.theta0_deg + 540.0).rem_euclid(360.0) - 180.0;
    if off.abs() > max_mismatch_deg {
        return Err(EphemError::PhaseMismatch { phase_deg: phase, theta0_deg: leg.theta0_deg, max_deg: max_mismatch_deg });
    }
    let model = ModelBodies::at(&g0);
    Ok(reconverge_between(&model, &real, t0_tdb_s, leg, set))
}

/// Re-converges many legs (each at its own departure epoch) in parallel; the first bad input,
/// in the order given, is the error.
pub fn reconverge_many(eph: &Ephemeris, legs: &[(TdbSeconds, TableLeg)], set: &Settings) -> Result<Vec<EphemerisLeg>> {
    use rayon::prelude::*;
    let out: Vec<Result<EphemerisLeg>> = legs.par_iter().map(|(t0, leg)| reconverge(eph, *t0, leg, set)).collect();
    out.into_iter().collect()
}

/// Re-converges `leg` in `real`, continuing from `model` where the direct correction fails
/// (the general form of [`reconverge`], for any pair of body sources).
pub fn reconverge_between<M: Bodies, R: Bodies>(model: &M, real: &R, t0_tdb_s: TdbSeconds, leg: &TableLeg, set: &Settings) -> EphemerisLeg {
    let x0 = X { lat: leg.lat0_deg.to_radians(), beta: 0.0, tof_s: leg.tof_days * SECONDS_PER_DAY };
    let table = Boundaries::of_table(model, leg, set);
    let table = table.as_ref();
    let at = |s: f64| Blend { model, real, s };
    let mut spent = 0;
    let b1 = at(1.0);
    let p1 = problem(&b1, leg, set);
    // Newton in DE421 from the table values.
    let direct = |spent: &mut usize| -> Option<EphemerisLeg> {
        let (xd, ed, ok, it) = p1.correct(x0, set, set.miss_tol_km, set.direct_iterations);
        *spent += it;
        ok.then(|| finish(&p1, xd, ed, leg, table, t0_tdb_s, Method::Direct, 0)).flatten()
    };
    // Continuation from the model (s = 0) to DE421 (s = 1).
    let homotopy = |spent: &mut usize| -> Option<EphemerisLeg> {
        let (mut s, mut ds, mut steps) = (0.0_f64, set.first_ds, 0);
        let b0 = at(0.0);
        let (mut x, _, ok0, it) = problem(&b0, leg, set).correct(x0, set, set.stone_miss_km, set.max_iterations);
        *spent += it;
        let mut prev: Option<(f64, X)> = None;
        let mut last: Option<Eval> = None;
        if !ok0 {
            return None;
        }
        while s < 1.0 {
            let st = (s + ds).min(1.0);
            let guess = match prev {
                Some((sp, xp)) => x.axpy((st - s) / (s - sp), x.minus(xp)),
                None => x,
            };
            let b = at(st);
            let tol = if st < 1.0 { set.stone_miss_km } else { set.miss_tol_km };
            let (xn, en, ok, it) = problem(&b, leg, set).correct(guess, set, tol, set.step_iterations);
            *spent += it;
            if ok {
                prev = Some((s, x));
                (s, x) = (st, xn);
                last = en;
                steps += 1;
                ds = (1.5 * ds).min(0.5);
            } else {
                ds *= 0.5;
                if ds < set.min_ds {
                    return None;
                }
            }
        }
        finish(&p1, x, last, leg, table, t0_tdb_s, Method::Homotopy { steps }, 0)
    };
    let same = |l: &Option<EphemerisLeg>| l.as_ref().is_some_and(|l| l.status == Status::Converged);
    // The homotopy follows the family from the table; the direct solution is the fallback.
    let (first, second) = if set.homotopy_first {
        let h = homotopy(&mut spent);
        if same(&h) { (h, None) } else { (h, direct(&mut spent)) }
    } else {
        let d = direct(&mut spent);
        if same(&d) { (d, None) } else { (homotopy(&mut spent), d) }
    };
    let best = if same(&second) && !same(&first) { second } else { first.or(second) };
    match best {
        Some(b) => EphemerisLeg { iterations: spent, ..b },
        None => failed(&p1, x0, leg, table, t0_tdb_s, spent),
    }
}

fn problem<'a, B: Bodies>(b: &'a B, leg: &TableLeg, set: &Settings) -> Problem<'a, B> {
    Problem {
        force: Force { bodies: b, gm: b.gm(), moon_gravity: false },
        vinf_kms: leg.vinf_kms,
        sin_lon: leg.departure.sin_lon(),
        max_tof_s: MAX_TOF_DAYS * SECONDS_PER_DAY,
        tol: set.tol,
    }
}

/// The description of a converged point (with events); `None` if it cannot be flown again.
/// `e`: the corrector's last evaluation at `x`, reused when it was flown at full quality.
#[allow(clippy::too_many_arguments)]
fn finish<B: Bodies>(p: &Problem<'_, B>, x: X, e: Option<Eval>, leg: &TableLeg, table: Option<&Boundaries>, t0: TdbSeconds, method: Method, iterations: usize) -> Option<EphemerisLeg> {
    let e = match e {
        Some(e) if e.final_quality => e,
        _ => p.eval(x, true, true).ok()?,
    };
    Some(describe(p, x, &e, leg, table, t0, method, iterations, true))
}

fn failed<B: Bodies>(p: &Problem<'_, B>, x: X, leg: &TableLeg, table: Option<&Boundaries>, t0: TdbSeconds, iterations: usize) -> EphemerisLeg {
    match p.eval(x, true, true) {
        Ok(e) => describe(p, x, &e, leg, table, t0, Method::Direct, iterations, false),
        Err(_) => {
            let (y0, _) = p.departure(x);
            EphemerisLeg {
                status: Status::Failed,
                method: Method::Direct,
                name: leg.name.clone(),
                flown_name: leg.name.clone(),
                departure_tdb_s: t0,
                lat0_deg: leg.lat0_deg,
                beta_deg: 0.0,
                tof_days: leg.tof_days,
                miss_km: f64::NAN,
                r0_km: [y0[0], y0[1], y0[2]],
                v0_kms: [y0[3], y0[4], y0[5]],
                vinf_f_icrf_kms: [f64::NAN; 3],
                vinf_f_kms: f64::NAN,
                lat_f_deg: f64::NAN,
                beta_f_deg: f64::NAN,
                arrival: leg.departure,
                theta_f_deg: f64::NAN,
                min_perigee_km: f64::NAN,
                iterations,
                d_lat0_deg: 0.0,
                d_tof_days: 0.0,
                d_vinf_f_kms: f64::NAN,
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn describe<B: Bodies>(p: &Problem<'_, B>, x: X, e: &Eval, leg: &TableLeg, table: Option<&Boundaries>, t0: TdbSeconds, method: Method, iterations: usize, converged: bool) -> EphemerisLeg {
    let y = &e.flown.y;
    let m = e.moon_f.moon;
    let vf = [y[3] - m.v_kms[0], y[4] - m.v_kms[1], y[5] - m.v_kms[2]];
    let f = e.moon_f.moon_frame();
    let (vr, vv, vh) = (dot(vf, f.r_hat), dot(vf, f.v_hat), dot(vf, f.h_hat));
    let speed = norm(vf);
    let arrival = arrival_of(e);
    let flight = Boundaries::of(&e.flown, leg.departure, arrival, x.tof_s);
    let perigee = e.flown.apsides.iter().filter(|a| a.rising).map(|a| a.r_km).fold(f64::INFINITY, f64::min);
    let same_family = same_family(&leg.name, table, &flight);
    let status = if !converged {
        Status::Failed
    } else if perigee < R_EARTH {
        Status::Impact
    } else if !same_family {
        Status::FamilyChanged
    } else {
        Status::Converged
    };
    let (y0, _) = p.departure(x);
    let lat0_deg = x.lat.to_degrees();
    let tof_days = x.tof_s / SECONDS_PER_DAY;
    EphemerisLeg {
        status,
        method,
        name: if !converged || same_family { leg.name.clone() } else { flight.name.clone() },
        flown_name: if converged { flight.name } else { leg.name.clone() },
        departure_tdb_s: t0,
        lat0_deg,
        beta_deg: x.beta.to_degrees(),
        tof_days,
        miss_km: norm(e.miss),
        r0_km: [y0[0], y0[1], y0[2]],
        v0_kms: [y0[3], y0[4], y0[5]],
        vinf_f_icrf_kms: vf,
        vinf_f_kms: speed,
        lat_f_deg: vv.atan2(vr.abs()).to_degrees(),
        beta_f_deg: (vh / speed).clamp(-1.0, 1.0).asin().to_degrees(),
        arrival,
        theta_f_deg: e.moon_f.phase_deg(),
        min_perigee_km: perigee,
        iterations,
        d_lat0_deg: lat0_deg - leg.lat0_deg,
        d_tof_days: tof_days - leg.tof_days,
        d_vinf_f_kms: speed - leg.vinf_f_kms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bodies::ModelBodies;
    use moonhop_core::Departure;
    use moonhop_families::corrector::{CorrectorConfig, correct};
    use moonhop_families::transfer::describe as describe_2d;

    /// A transfer of the planar model, corrected tightly by the tables' own corrector.
    fn table_leg(vinf: f64, theta0_deg: f64, dep: Subscript, lat0_deg: f64, tof_days: f64) -> TableLeg {
        let d = Departure::new(vinf, theta0_deg.to_radians(), dep, lat0_deg.to_radians()).unwrap();
        let cfg = CorrectorConfig { miss_tol_km: 1e-7, ..CorrectorConfig::default() };
        let rep = correct(&d, tof_days * SECONDS_PER_DAY, &cfg);
        let t = describe_2d(&d.with_lat(rep.lat_rad), &rep, &cfg.tol, R_EARTH).unwrap();
        assert!(t.miss_km < 1e-6, "{t:?}");
        TableLeg { name: t.name, vinf_kms: vinf, departure: dep, theta0_deg, lat0_deg: t.lat0_deg, tof_days: t.tof_days, vinf_f_kms: t.vinf_f_kms }
    }

    /// Built by construction: bodies that are exactly the model, laid in an arbitrary 3-D
    /// orientation. The planar table leg must come back unchanged (to 1e-6 deg and 1e-6 d),
    /// in the plane (beta = 0), with the same name and arrival speed.
    #[test]
    fn val_model_geometry_returns_the_table_leg() {
        for (vinf, th, dep, lat, tof) in [(0.6, 0.0, Subscript::Inward, 0.164479, 51.155786), (0.6, 21.724966, Subscript::Outward, 18.810071, 88.506803)] {
            let leg = table_leg(vinf, th, dep, lat, tof);
            let m = ModelBodies::new([0.4, -0.5, 0.77], [0.2, 0.9, -0.1], th.to_radians());
            let r = reconverge_between(&m, &m, 0.0, &leg, &Settings::default());
            assert_eq!(r.status, Status::Converged, "{r:?}");
            assert_eq!(r.name, leg.name);
            assert!(r.d_lat0_deg.abs() < 1e-6 && r.d_tof_days.abs() < 1e-6 && r.beta_deg.abs() < 1e-6, "{r:?}");
            assert!(r.d_vinf_f_kms.abs() < 1e-8 && r.beta_f_deg.abs() < 1e-6, "{r:?}");
        }
    }

    /// The homotopy's two ends: with a "real" source that differs from the model (the model's
    /// Moon on an orbit tilted by 3 deg), the leg is continued and still meets that Moon.
    #[test]
    fn val_homotopy_follows_a_tilted_moon() {
        let leg = table_leg(0.6, 0.0, Subscript::Inward, 0.164479, 51.155786);
        let m = ModelBodies::new([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.0);
        let t = 3.0_f64.to_radians();
        // Same phase and anti-Sun axis, plane tilted about it.
        let tilted = ModelBodies::new([0.0, -t.sin(), t.cos()], [1.0, 0.0, 0.0], 0.0);
        let r = reconverge_between(&m, &tilted, 0.0, &leg, &Settings::default());
        assert!(matches!(r.status, Status::Converged | Status::FamilyChanged), "{r:?}");
        assert!(r.miss_km < 1e-4);
        // Independent of the corrector's own bookkeeping: fly the result again, plainly.
        let f = Force { bodies: &tilted, gm: tilted.gm(), moon_gravity: false };
        let y0 = [r.r0_km[0], r.r0_km[1], r.r0_km[2], r.v0_kms[0], r.v0_kms[1], r.v0_kms[2]];
        let y = crate::propagate::states_at(&f, y0, &[r.tof_days * SECONDS_PER_DAY], &Settings::default().tol).unwrap()[0];
        let mr = tilted.geometry(r.tof_days * SECONDS_PER_DAY).moon.r_km;
        assert!(norm([y[0] - mr[0], y[1] - mr[1], y[2] - mr[2]]) < 1e-3);
    }

    const D: f64 = SECONDS_PER_DAY;

    fn cross(t_days: f64, r_km: f64, outward: bool) -> Event {
        Event { t_s: t_days * D, r_km, moon_r_km: r_km, rising: outward }
    }
    fn apsis(t_days: f64, r_km: f64, moon_r_km: f64, perigee: bool) -> Event {
        Event { t_s: t_days * D, r_km, moon_r_km, rising: perigee }
    }
    fn days(b: &[f64]) -> Vec<f64> {
        b.iter().map(|t| t / D).collect()
    }

    /// A 90-day `ii` leg that loops out (apogee 1.6 aM) and back in (perigee at 10,000 km),
    /// then hovers: its second apogee, 395,000 km, is 2.8 % beyond `aM`. Against the circle
    /// `aM` that apogee is outside, within the band, so the leg stays on its side (inside) and
    /// the apogee is the break (45 d), where SPEC §3 breaks at the inward crossing (53 d).
    /// Against the real Moon (rising to 404,000 km at 45 d, then falling) the same path
    /// crosses `|rM(t)|` four times in the hover: the side does not change, the same two
    /// breaks remain, where SPEC §3 counts four (27, 38, 45, 55 d: `AAAABii`).
    fn hovering_leg(real_moon: bool) -> (Vec<Event>, Vec<Event>) {
        let a = A_MOON;
        let mut c = vec![cross(5.0, a, true), cross(27.0, a, false), cross(33.0, a, true)];
        let mut ap = vec![apsis(2.0, 1e4, a, true), apsis(16.0, 1.6 * a, a, false), apsis(30.0, 1e4, a, true), apsis(58.0, 1e4, a, true), apsis(75.0, 1.5 * a, a, false)];
        if real_moon {
            // The Moon overtakes the leg outward at 38 d, the leg's apogee is below it, the
            // Moon falls back below the leg at 52 d, the leg then crosses in at 55 d.
            c.extend([cross(38.0, 3.9e5, false), cross(52.0, 3.93e5, true), cross(55.0, 3.8e5, false), cross(61.0, a, true)]);
            ap.push(apsis(45.0, 3.95e5, 4.04e5, false));
        } else {
            c.extend([cross(53.0, a, false), cross(61.0, a, true)]);
            ap.push(apsis(45.0, 3.95e5, a, false));
        }
        c.sort_by(|x, y| x.t_s.total_cmp(&y.t_s));
        ap.sort_by(|x, y| x.t_s.total_cmp(&y.t_s));
        (c, ap)
    }

    #[test]
    fn banded_breaks_set_the_moons_swing_aside() {
        let tof = 90.0 * D;
        let (c, ap) = hovering_leg(true);
        let b = banded_breaks(&c, &ap, Subscript::Inward, Subscript::Inward, tof, MOON_DISTANCE_BAND);
        assert_eq!(days(&b), vec![27.0, 45.0]);
        assert_eq!(naming::family_name(&naming::revolution_days(&b, tof), Subscript::Inward, Subscript::Inward), "AABii");
        // SPEC §3 as it stands, against |rM(t)|, counts every crossing of the hover.
        let fl = Flown { y: [0.0; crate::propagate::SENS_LEN], crossings: c, apsides: ap };
        assert_eq!(name_of(&fl, Subscript::Inward, Subscript::Inward, tof), "AAAABii");
        // The same path against the circle: the same banded breaks.
        let (c, ap) = hovering_leg(false);
        assert_eq!(days(&banded_breaks(&c, &ap, Subscript::Inward, Subscript::Inward, tof, MOON_DISTANCE_BAND)), vec![27.0, 45.0]);
    }

    #[test]
    fn banded_breaks_keep_a_loop_beyond_the_band() {
        // io leg: in, perigee, out (5 d); a loop dips inside the Moon's distance between 40 and
        // 50 d to a perigee at `depth` of |rM|; out again, apogee, in, perigee, out to the Moon
        // at 100 d. Arrival outward: outward crossings break.
        let a = A_MOON;
        let leg = |depth: f64| {
            let c = vec![cross(5.0, a, true), cross(40.0, a, false), cross(50.0, a, true), cross(90.0, a, false)];
            let ap = vec![apsis(2.0, 1e4, a, true), apsis(20.0, 1.8 * a, a, false), apsis(45.0, depth * a, a, true), apsis(70.0, 1.7 * a, a, false), apsis(95.0, 1e4, a, true)];
            (c, ap)
        };
        let tof = 100.0 * D;
        // A real loop (perigee at 0.8 aM): the §3 breaks, crossings out at 5 and 50 d.
        let (c, ap) = leg(0.8);
        assert_eq!(days(&banded_breaks(&c, &ap, Subscript::Inward, Subscript::Outward, tof, MOON_DISTANCE_BAND)), vec![5.0, 50.0]);
        // Cross-check with the tables' own rule (moonhop_families::naming).
        let cr: Vec<Crossing> = c.iter().map(|e| Crossing { t_s: e.t_s, outward: e.rising, moon_dist_km: 0.0, phase_err_rad: 0.0 }).collect();
        let aps: Vec<Apsis> = ap.iter().map(|e| Apsis { t_s: e.t_s, r_km: e.r_km, perigee: e.rising, pos_km: [0.0; 2] }).collect();
        assert_eq!(days(&naming::revolution_breaks(&cr, &aps, Subscript::Outward, tof)), vec![5.0, 50.0]);
        // A dip of 2 %: the loop stayed outside, its perigee (45 d) is the break.
        let (c, ap) = leg(0.98);
        assert_eq!(days(&banded_breaks(&c, &ap, Subscript::Inward, Subscript::Outward, tof, MOON_DISTANCE_BAND)), vec![5.0, 45.0]);
        // Just beyond the band it is a loop again.
        let (c, ap) = leg(1.0 - MOON_DISTANCE_BAND - 1e-3);
        assert_eq!(days(&banded_breaks(&c, &ap, Subscript::Inward, Subscript::Outward, tof, MOON_DISTANCE_BAND)), vec![5.0, 50.0]);
    }

    #[test]
    fn banded_breaks_ignore_a_grazing_apogee_and_a_swing_at_departure() {
        // A 40-day oo leg: out (apogee 0.3 beyond), in (perigee at 0.1 |rM|), up to an apogee
        // that grazes the Moon's distance at 12 d, down, up through it (22 d) to an apogee 0.3
        // beyond, in, and out to the Moon. SPEC §3 against the circle, with the grazing
        // apogee's two crossings 0.2 d apart recorded: breaks at the outward crossings 11.9 and
        // 22 d. With the band, the grazing apogee is the break (the leg stayed inside).
        let a = A_MOON;
        let base_c = [cross(5.0, a, false), cross(22.0, a, true), cross(28.0, a, false)];
        let ap = vec![apsis(3.0, 1.3 * a, a, false), apsis(8.0, 0.1 * a, a, true), apsis(12.0, 1.002 * a, a, false), apsis(17.0, 0.1 * a, a, true), apsis(25.0, 1.3 * a, a, false), apsis(31.0, 0.1 * a, a, true)];
        let tof = 40.0 * D;
        let oo = |c: &[Event], ap: &[Event]| days(&banded_breaks(c, ap, Subscript::Outward, Subscript::Outward, tof, MOON_DISTANCE_BAND));
        let mut c = base_c.to_vec();
        c.extend([cross(11.9, a, true), cross(12.1, a, false)]);
        c.sort_by(|x, y| x.t_s.total_cmp(&y.t_s));
        let cr: Vec<Crossing> = c.iter().map(|e| Crossing { t_s: e.t_s, outward: e.rising, moon_dist_km: 0.0, phase_err_rad: 0.0 }).collect();
        let aps: Vec<Apsis> = ap.iter().map(|e| Apsis { t_s: e.t_s, r_km: e.r_km, perigee: e.rising, pos_km: [0.0; 2] }).collect();
        assert_eq!(days(&naming::revolution_breaks(&cr, &aps, Subscript::Outward, tof)), vec![11.9, 22.0]);
        assert_eq!(oo(&c, &ap), vec![12.0, 22.0]);
        // The grazing pair not recorded (an apsis within ~100 km of the distance, SPEC §7):
        // SPEC §3 loses a revolution, the banded breaks do not change.
        let cr_missed: Vec<Crossing> = cr.iter().filter(|x| (x.t_s / D - 12.0).abs() > 0.5).cloned().collect();
        assert_eq!(days(&naming::revolution_breaks(&cr_missed, &aps, Subscript::Outward, tof)), vec![22.0]);
        assert_eq!(oo(&base_c, &ap), vec![12.0, 22.0]);
        // The real Moon rising faster than the leg just after departure: the leg falls
        // inside |rM(t)| at 0.2 d, its first apogee is 0.1 % inside it, and it stays inside.
        // SPEC §3 breaks at that apogee (a loop that stayed inside) and, the grazing pair not
        // recorded, not at 12 d; the band keeps the departure's side, outside, until the perigee.
        let mut c2 = base_c.to_vec();
        c2.insert(0, cross(0.2, a, false));
        c2.retain(|x| x.t_s != 5.0 * D);
        let mut ap2 = ap.clone();
        ap2[0] = apsis(0.3, 0.999 * a, a, false);
        let cr2: Vec<Crossing> = c2.iter().map(|e| Crossing { t_s: e.t_s, outward: e.rising, moon_dist_km: 0.0, phase_err_rad: 0.0 }).collect();
        let aps2: Vec<Apsis> = ap2.iter().map(|e| Apsis { t_s: e.t_s, r_km: e.r_km, perigee: e.rising, pos_km: [0.0; 2] }).collect();
        assert_eq!(days(&naming::revolution_breaks(&cr2, &aps2, Subscript::Outward, tof)), vec![0.3, 22.0]);
        assert_eq!(oo(&c2, &ap2), vec![12.0, 22.0]);
    }

    #[test]
    fn family_kept_by_a_shift_changed_by_another_arrival_or_revolution() {
        let b = |name: &str, arrival, breaks: &[f64], tof: f64| Boundaries { name: name.into(), arrival, breaks_s: breaks.iter().map(|t| t * D).collect(), tof_s: tof * D };
        let table = b("AABii", Subscript::Inward, &[27.0, 45.0], 90.0);
        // The hovering leg above, moved by 2-4 d: its own name has five letters, the family is kept.
        let moved = b("AAAABii", Subscript::Inward, &[29.0, 48.0], 93.0);
        assert!(same_family("AABii", Some(&table), &moved));
        // Another arrival subscript.
        assert!(!same_family("AABii", Some(&table), &b("AABio", Subscript::Outward, &[29.0, 48.0], 93.0)));
        // Another revolution.
        assert!(!same_family("AABii", Some(&table), &b("AAAABii", Subscript::Inward, &[27.0, 45.0, 70.0], 90.0)));
        // A boundary moved by more than KEEP_FAMILY_DAYS (here the arrival).
        let far = 90.0 + KEEP_FAMILY_DAYS + 0.1;
        assert!(!same_family("AABii", Some(&table), &b("AAAABii", Subscript::Inward, &[27.0, 45.0], far)));
        assert!(same_family("AABii", Some(&table), &b("AAAABii", Subscript::Inward, &[27.0, 45.0], far - 0.2)));
        // Without a model flight of the table's name only the name decides.
        assert!(!same_family("AABii", None, &moved));
        assert!(!same_family("AABii", Some(&b("AAAABii", Subscript::Inward, &[27.0, 45.0], 90.0)), &moved));
        assert!(same_family("AAAABii", None, &moved));
    }

    #[test]
    fn solve3_solves() {
        let a = [[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]];
        let x = solve3(a, [1.0, 2.0, 3.0]).unwrap();
        for i in 0..3 {
            assert!(((0..3).map(|j| a[i][j] * x[j]).sum::<f64>() - [1.0, 2.0, 3.0][i]).abs() < 1e-14);
        }
        assert!(solve3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]], [1.0, 1.0, 1.0]).is_none());
    }
}

/// The kernel the test command exports, for the crate's tests.
#[cfg(test)]
pub(crate) fn tests_kernel() -> Ephemeris {
    de421::kernel()
}

#[cfg(test)]
mod de421 {
    use super::*;
    use crate::time::parse_tdb_seconds;

    /// The kernel the test command exports (scripts/test.sh); its absence is a failure.
    pub(crate) fn kernel() -> Ephemeris {
        let p = std::env::var_os("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS must name de421.bsp (scripts/test.sh sets it)");
        Ephemeris::open(std::path::Path::new(&p)).unwrap()
    }

    /// The next date of a phase: its phase is the one asked for, and a minute earlier the
    /// phase had not reached it; it comes within a synodic month.
    #[test]
    fn val_next_date_with_phase() {
        let eph = kernel();
        let from = parse_tdb_seconds("2031-07-02T00:00:00Z").unwrap();
        for th in [0.0, 90.0, 181.5, 359.9] {
            let t = crate::windows::next_date_with_phase(&eph, from, th).unwrap();
            let rel = |t: f64| moonhop_chains::segments::wrap180_deg(eph.phase_deg(t).unwrap() - th);
            assert!(rel(t).abs() < 1e-5 && rel(t - 60.0) < 0.0, "{th}: {} {}", rel(t), rel(t - 60.0));
            assert!(t >= from && t - from < 30.5 * 86_400.0);
        }
    }

    #[test]
    fn val_table_leg_meets_the_real_moon() {
        let eph = kernel();
        let t0 = parse_tdb_seconds("2025-03-14T06:59:00Z").unwrap();
        let th = eph.phase_deg(t0).unwrap();
        let leg = TableLeg { name: "Bii".into(), vinf_kms: 0.6, departure: Subscript::Inward, theta0_deg: th, lat0_deg: 0.164479, tof_days: 51.155786, vinf_f_kms: 1.002871 };
        let r = reconverge(&eph, t0, &leg, &Settings::default()).unwrap();
        assert_eq!((r.status, r.name.as_str()), (Status::Converged, "Bii"), "{r:?}");
        // Flown again without sensitivities: it meets the DE421 Moon.
        let real = RealBodies::new(&eph, t0, MAX_TOF_DAYS).unwrap();
        let f = Force { bodies: &real, gm: real.gm(), moon_gravity: false };
        let t = r.tof_days * SECONDS_PER_DAY;
        let y = crate::propagate::states_at(&f, [r.r0_km[0], r.r0_km[1], r.r0_km[2], r.v0_kms[0], r.v0_kms[1], r.v0_kms[2]], &[t], &Settings::default().tol).unwrap()[0];
        let m = eph.geometry(t0 + t).unwrap().moon;
        assert!(norm([y[0] - m.r_km[0], y[1] - m.r_km[1], y[2] - m.r_km[2]]) < 1e-3);
        let vf = [y[3] - m.v_kms[0], y[4] - m.v_kms[1], y[5] - m.v_kms[2]];
        assert!((norm(vf) - r.vinf_f_kms).abs() < 1e-9);
        // A date far from the leg's phase is refused.
        let far = TableLeg { theta0_deg: th + 10.0, ..leg };
        assert!(matches!(reconverge(&eph, t0, &far, &Settings::default()), Err(EphemError::PhaseMismatch { .. })));
    }
}
