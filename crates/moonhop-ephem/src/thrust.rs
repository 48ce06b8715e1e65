//! Low thrust (SPEC §10): a spacecraft's electric engine added to the SPEC §8 force, and the
//! flight of thrust segments held constant (zero-order hold).
//!
//! The state is `y = (r, v, m)`: geocentric position (km) and velocity (km/s) in ICRF axes,
//! mass (kg), time in seconds on the clock of the [`Bodies`]. With thrust `F` (N), exhaust
//! speed `c = Isp g0` (m/s, `g0 = 9.80665 m/s^2`) and a control `u` of norm `|u| <= 1`
//! (throttle times direction):
//!
//! ```text
//! r' = v
//! v' = a_grav(t, r) + 1e-3 (F / m) d          km/s^2 (F / m in N/kg = m/s^2)
//! m' = -F |u| / c                             kg/s
//! ```
//!
//! `a_grav` is [`Force::acceleration`] (the Earth, the Sun and, with `moon_gravity`, the Moon
//! as point masses; low-thrust flight is meant with the Moon's gravity). `d` is `u` written in
//! ICRF from the segment's [`ThrustFrame`]:
//!
//! - [`ThrustFrame::Icrf`]: `d = u` (Horyu-VI's inertial arcs).
//! - [`ThrustFrame::EarthVelocity`], [`ThrustFrame::MoonVelocity`]: the local frame of the
//!   velocity relative to the Earth (`r`, `v`) or to the Moon (`r - rM`, `v - vM`, DE421's
//!   Moon). Its axes, in this order: along-track `T = v / |v|`, normal `N = r x v / |r x v|`
//!   (the orbit's angular momentum), co-normal `B = T x N` (right-handed, `T x N = B`; on a
//!   circular orbit `B = r / |r|`, outward). `d = u_1 T + u_2 N + u_3 B`: `u = (1, 0, 0)` is
//!   LunaH-Map's V+ burn, `(-1, 0, 0)` its anti-velocity burn. The frame turns with the
//!   state; `u` is constant in it. A radial state (`r x v = 0`) has no normal and fails as a
//!   non-finite integration.
//!
//! **Propellant.** The mass never goes below the dry mass `wet_mass_kg - propellant_kg`: when
//! it reaches it while the engine is on, the flight stops there with
//! [`FlightStatus::PropellantExhausted`] (the crossing of `m = m_dry` located on the dense
//! output) instead of going on.
//!
//! **Shadows.** A [`Spacecraft::solar_electric`] engine thrusts only while the whole solar
//! disc is visible: it is off in the umbra *and the penumbra* of the Earth and of the Moon
//! ([`crate::shadow`]). Rule chosen because electric propulsion units shut down when the
//! arrays' power falls below what they need, and the penumbra is where it falls; a
//! throttle following the lit fraction would assume the engine runs at any power, which
//! neither Horyu-VI's Hall thrusters nor LunaH-Map's ion engine do. It is conservative (a
//! design that flies with it flies with more thrust) and costs little: a crossing of the
//! Earth's penumbra at the Moon's distance is ~3,600 km wide, about an hour at 1 km/s. It also
//! makes the switch one event: the sign change of `min(c - (a + b))` over the Earth and the
//! Moon ([`crate::shadow::sunlit_margin_both_rad`]).
//!
//! **Switches as events.** The engine's state is part of the equations, not read from the
//! shadow inside the right-hand side: each integration runs with the engine on or off, and
//! the right-hand side is smooth. On every accepted step the margin is sampled on the dense
//! output at most [`Settings::shadow_scan_s`] apart, and no farther apart than the margin can
//! reach zero in (half its value over a bound of its rate, at least 1 s: `margin_rate`,
//! `scan_step`), so that
//! a passage inside one long step is not stepped over, a grazing one near the Moon included
//! (with samples only every 600 s, a 490 s graze of the Moon's penumbra 2,000 km up came and
//! went with a metre's change of the start, and its 0.3 m/s with it); at the first sample where it crosses the way that switches the
//! engine (lit to shadow while lit, shadow to lit while in shadow), Brent's method locates the
//! crossing to [`Settings::event_tol_s`], and the integration restarts there from the dense
//! state with the engine switched. Only crossings in that direction are looked for, so a
//! restart a few microseconds on either side of the root does not find it again; the margin
//! at the restart is taken on the engine's side of zero (a restart a hair on the lit side of
//! an entry whose exit came before the next sample never saw the exit: the engine stayed off
//! in sunlight, a 10-hour jump of the burn under a 1 m change of the start). The
//! shadow is followed through every segment, coasts too, so that the engine's state at a
//! segment's start is known from the flight so far (at the flight's start, from the margin
//! there: lit when positive); a passage shorter than a second can be missed.
//!
//! **Sensitivities.** [`crate::thrust_stm`] flies a segment with its transition matrix and its
//! partials in the control, the duration and the start epoch through the same driver
//! (`fly_with`, whose step control and events see the state alone), so that its flight is this
//! module's, step for step.

use crate::bodies::Bodies;
use crate::ephemeris::{State, Vec3, cross, norm, sub, unit};
use crate::error::Result;
use crate::propagate::{Force, ode, options};
use crate::release::{check_tolerances, invalid};
use crate::shadow::{Occulter, sunlit_margin_both_rad};
use moonhop_core::Tolerances;
use moonhop_ode::{Dop853, OdeSystem, Options, StepOutcome, roots::brent};

/// Standard gravity, m/s^2 (the exhaust speed `c = Isp g0`).
pub const G0_M_S2: f64 = 9.806_65;
/// Kilometres per metre: N to kN (so that kN/kg is km/s^2), m/s to km/s.
const KM_PER_M: f64 = 1e-3;
/// Length of the state: r (km), v (km/s), m (kg).
pub const STATE_LEN: usize = 7;
/// Absolute tolerance of the integrator on the mass, kg.
pub const MASS_ATOL_KG: f64 = 1e-9;
/// Slack on `|u| <= 1`, for unit vectors normalised in floating point.
pub const THROTTLE_SLACK: f64 = 1e-12;

/// A spacecraft with one engine (SPEC §10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spacecraft {
    /// Mass at release, with the propellant, kg.
    pub wet_mass_kg: f64,
    /// The engine's thrust at full throttle, N.
    pub thrust_n: f64,
    /// Specific impulse, s.
    pub isp_s: f64,
    /// Propellant that may be used, kg (the dry mass is `wet_mass_kg - propellant_kg`).
    pub propellant_kg: f64,
    /// A solar-electric engine: no thrust in the shadows (see the module's notes).
    pub solar_electric: bool,
}

impl Spacecraft {
    /// LunaH-Map: 14 kg wet with 1.5 kg of propellant, an ion engine of 0.65 mN at 1,200 s,
    /// solar-electric.
    pub const LUNAH_MAP: Spacecraft = Spacecraft { wet_mass_kg: 14.0, thrust_n: 0.65e-3, isp_s: 1200.0, propellant_kg: 1.5, solar_electric: true };
    /// Horyu-VI: 20 kg, four Hall thrusters of 600 uN in all at 1,000 s, the 3 kg tank,
    /// solar-electric.
    pub const HORYU_VI: Spacecraft = Spacecraft { wet_mass_kg: 20.0, thrust_n: 600e-6, isp_s: 1000.0, propellant_kg: 3.0, solar_electric: true };

    /// Checks the spacecraft: every number finite, the wet mass, thrust and Isp > 0, the
    /// propellant >= 0 and below the wet mass (a positive dry mass).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("wet_mass_kg", self.wet_mass_kg), ("thrust_n", self.thrust_n), ("isp_s", self.isp_s), ("propellant_kg", self.propellant_kg)] {
            if !v.is_finite() {
                return Err(invalid(name, v, "must be finite"));
            }
        }
        for (name, v) in [("wet_mass_kg", self.wet_mass_kg), ("thrust_n", self.thrust_n), ("isp_s", self.isp_s)] {
            if v <= 0.0 {
                return Err(invalid(name, v, "must be > 0"));
            }
        }
        if self.propellant_kg < 0.0 {
            return Err(invalid("propellant_kg", self.propellant_kg, "must be >= 0"));
        }
        if self.propellant_kg >= self.wet_mass_kg {
            return Err(invalid("propellant_kg", self.propellant_kg, "must be below wet_mass_kg (the dry mass must stay > 0)"));
        }
        Ok(())
    }

    /// The mass without propellant, kg.
    pub fn dry_mass_kg(&self) -> f64 {
        self.wet_mass_kg - self.propellant_kg
    }

    /// The exhaust speed `Isp g0`, km/s.
    pub fn exhaust_speed_kms(&self) -> f64 {
        self.isp_s * G0_M_S2 * KM_PER_M
    }

    /// The mass flow at full throttle, `F / (Isp g0)`, kg/s.
    pub fn mass_flow_kg_s(&self) -> f64 {
        self.thrust_n / (self.isp_s * G0_M_S2)
    }

    /// The thrust acceleration `1e-3 F throttle / m` at mass `m_kg` and `throttle` (`|u|`),
    /// km/s^2.
    pub fn thrust_acceleration_kms2(&self, throttle: f64, m_kg: f64) -> f64 {
        self.thrust_n * KM_PER_M * throttle / m_kg
    }

    /// The velocity change of thrusting from the wet mass down to `m_kg`, `c ln(m0 / m)`, km/s.
    pub fn delta_v_kms(&self, m_kg: f64) -> f64 {
        self.exhaust_speed_kms() * (self.wet_mass_kg / m_kg).ln()
    }
}

/// The frame in which a segment's thrust direction is held (see the module's notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThrustFrame {
    /// Inertial: ICRF axes.
    Icrf,
    /// Along-track, normal, co-normal of the velocity relative to the Earth.
    EarthVelocity,
    /// Along-track, normal, co-normal of the velocity relative to the Moon.
    MoonVelocity,
}

impl ThrustFrame {
    /// The frame's axes in ICRF, rows (along-track, normal, co-normal) for the velocity
    /// frames, the identity for ICRF, at geocentric `r_km`, `v_kms` with the Moon at `moon`.
    pub fn axes(self, r_km: Vec3, v_kms: Vec3, moon: &State) -> [Vec3; 3] {
        let (r, v) = match self {
            Self::Icrf => return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Self::EarthVelocity => (r_km, v_kms),
            Self::MoonVelocity => (sub(r_km, moon.r_km), sub(v_kms, moon.v_kms)),
        };
        let t = unit(v);
        let n = unit(cross(r, v));
        [t, n, cross(t, n)]
    }

    /// `u` (components in this frame) written in ICRF.
    pub fn to_icrf(self, u: Vec3, r_km: Vec3, v_kms: Vec3, moon: &State) -> Vec3 {
        if self == Self::Icrf {
            return u;
        }
        let [t, n, b] = self.axes(r_km, v_kms, moon);
        [0, 1, 2].map(|i| u[0] * t[i] + u[1] * n[i] + u[2] * b[i])
    }
}

/// A thrust segment: `u` constant in `frame` for `duration_s`; `u = 0` is a coast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub frame: ThrustFrame,
    /// Throttle times direction, in `frame`'s components; `|u| <= 1`.
    pub u: Vec3,
    /// Length, s.
    pub duration_s: f64,
}

impl Segment {
    /// A coast of `duration_s`.
    pub fn coast(duration_s: f64) -> Self {
        Self { frame: ThrustFrame::Icrf, u: [0.0; 3], duration_s }
    }

    /// The throttle `|u|`.
    pub fn throttle(&self) -> f64 {
        norm(self.u)
    }

    /// Checks the segment: finite, `|u| <= 1` (to [`THROTTLE_SLACK`]), `duration_s >= 0`.
    pub fn validate(&self) -> Result<()> {
        if self.u.iter().any(|x| !x.is_finite()) {
            return Err(invalid("u", format!("{:?}", self.u), "must be finite"));
        }
        if self.throttle() > 1.0 + THROTTLE_SLACK {
            return Err(invalid("u", format!("{:?}", self.u), "must have a norm (the throttle) <= 1"));
        }
        if !(self.duration_s.is_finite() && self.duration_s >= 0.0) {
            return Err(invalid("duration_s", self.duration_s, "must be finite and >= 0"));
        }
        Ok(())
    }
}

/// How a flight of segments is integrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The integrator's tolerances on r and v (the mass's is [`MASS_ATOL_KG`]).
    pub tol: Tolerances,
    /// Location tolerance of a shadow switch or of the propellant's end, s.
    pub event_tol_s: f64,
    /// Largest interval between two samples of the shadow margin within a step, s.
    pub shadow_scan_s: f64,
}

impl Default for Settings {
    /// The default tolerances, events to 1 us, the shadow sampled at least every 10 minutes.
    fn default() -> Self {
        Self { tol: Tolerances::default(), event_tol_s: 1e-6, shadow_scan_s: 600.0 }
    }
}

impl Settings {
    /// Checks the settings: every number finite and > 0 (the tolerances as a release's).
    pub fn validate(&self) -> Result<()> {
        check_tolerances(&self.tol)?;
        for (name, v) in [("event_tol_s", self.event_tol_s), ("shadow_scan_s", self.shadow_scan_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "must be finite and > 0"));
            }
        }
        Ok(())
    }
}

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightStatus {
    /// Every segment was flown.
    Completed,
    /// The mass reached the dry mass during `segment` (its index); the flight stops there.
    PropellantExhausted { segment: usize },
}

/// A crossing of a shadow's outer edge (the penumbra's) while the shadows are followed (a
/// solar-electric spacecraft).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowCrossing {
    /// Time, s (the clock of the bodies).
    pub t_s: f64,
    /// Index of the segment it happened in.
    pub segment: usize,
    /// Into the shadow (a thrusting engine turns off), or out of it.
    pub entering: bool,
    /// The body whose shadow it is.
    pub body: Occulter,
}

/// A flight of segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// Time at the end (the last segment's, or where the propellant ran out), s.
    pub t_s: f64,
    /// The state there: r (km), v (km/s), m (kg).
    pub y: [f64; STATE_LEN],
    pub status: FlightStatus,
    /// Shadow crossings, in time order.
    pub shadows: Vec<ShadowCrossing>,
    /// Time the engine was on, s.
    pub burn_s: f64,
}

/// The equations of motion of a segment with the engine on (`flow_kg_s = F |u| / c`) or off.
pub(crate) struct Powered<'f, 'b, B: Bodies> {
    pub(crate) force: &'f Force<'b, B>,
    pub(crate) frame: ThrustFrame,
    pub(crate) u: Vec3,
    /// The thrust at full throttle in kN: divided by the mass in kg, km/s^2.
    pub(crate) thrust_kn: f64,
    pub(crate) flow_kg_s: f64,
    /// The engine may thrust here (it is not solar-electric, or it is in sunlight).
    pub(crate) lit: bool,
    /// It thrusts: `lit` and a throttle above zero.
    pub(crate) on: bool,
}

impl<'f, 'b, B: Bodies> Powered<'f, 'b, B> {
    /// The equations of `segment` flown by `spacecraft`, `lit` or not.
    pub(crate) fn new(force: &'f Force<'b, B>, spacecraft: &Spacecraft, segment: &Segment, lit: bool) -> Self {
        let throttle = segment.throttle();
        let flow_kg_s = spacecraft.thrust_n * throttle / (spacecraft.isp_s * G0_M_S2);
        Self { force, frame: segment.frame, u: segment.u, thrust_kn: spacecraft.thrust_n * KM_PER_M, flow_kg_s, lit, on: throttle > 0.0 && lit }
    }

    /// The Moon's state at `t_s` when the frame needs it (lit, in the Moon-velocity frame),
    /// else zero.
    pub(crate) fn moon(&self, t_s: f64) -> State {
        if self.lit && self.frame == ThrustFrame::MoonVelocity { self.force.bodies.geometry(t_s).moon } else { State { r_km: [0.0; 3], v_kms: [0.0; 3] } }
    }

    /// The right-hand side at `t_s` of the state `y` (its first [`STATE_LEN`] components).
    pub(crate) fn rate(&self, t_s: f64, y: &[f64]) -> [f64; STATE_LEN] {
        let (r, v) = ([y[0], y[1], y[2]], [y[3], y[4], y[5]]);
        let mut a = self.force.acceleration(t_s, r, None);
        let mut mdot = 0.0;
        if self.on {
            let d = self.frame.to_icrf(self.u, r, v, &self.moon(t_s));
            let k = self.thrust_kn / y[6];
            for i in 0..3 {
                a[i] += k * d[i];
            }
            mdot = -self.flow_kg_s;
        }
        [v[0], v[1], v[2], a[0], a[1], a[2], mdot]
    }
}

impl<B: Bodies> OdeSystem<STATE_LEN> for Powered<'_, '_, B> {
    fn rhs(&self, t: f64, y: &[f64; STATE_LEN], dydt: &mut [f64; STATE_LEN]) {
        *dydt = self.rate(t, y);
    }
}

/// The integrator's options: the tolerances on r and v, [`MASS_ATOL_KG`] on the mass, the
/// error measured on the state alone (sensitivities after it leave the steps to it).
pub(crate) fn mass_options<const N: usize>(tol: &Tolerances) -> Options<N> {
    let mut o = options::<N>(tol);
    o.atol[6] = MASS_ATOL_KG;
    o.n_err = STATE_LEN;
    o
}

/// The shadow margin of the state `y` (its position, `y[..3]`) at `t_s`
/// ([`sunlit_margin_both_rad`]).
fn margin<B: Bodies>(force: &Force<'_, B>, t_s: f64, y: &[f64]) -> (f64, Occulter) {
    sunlit_margin_both_rad([y[0], y[1], y[2]], force.bodies.sun_km(t_s), force.bodies.moon_km(t_s))
}

/// Whether `spacecraft`'s engine may thrust at `t_s` in the state `y` (its position): always
/// when it is not solar-electric, else when the shadow margin is positive.
pub(crate) fn lit_at<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, t_s: f64, y: &[f64]) -> bool {
    !spacecraft.solar_electric || margin(force, t_s, y).0 > 0.0
}

/// Shortest interval between two samples of the shadow margin, s.
const MIN_SCAN_S: f64 = 1.0;

/// The shadow margin of the state `y` at `t_s` ([`margin`]) and a bound of its rate, rad/s:
/// `2 (|v| + 1.1 km/s) / d_moon + 2 |v| / |r| + 1e-6` (each occulter's direction and apparent
/// radius turn at most at the spacecraft's speed relative to it over its distance; the Moon
/// moves at 1.02-1.08 km/s about the Earth; the Sun's direction turns ~1e-7 rad/s, counted in
/// the 1e-6), from one reading of the bodies.
fn margin_rate<B: Bodies>(force: &Force<'_, B>, t_s: f64, y: &[f64]) -> (f64, f64) {
    let r = [y[0], y[1], y[2]];
    let moon = force.bodies.moon_km(t_s);
    let (g, _) = sunlit_margin_both_rad(r, force.bodies.sun_km(t_s), moon);
    let v = norm([y[3], y[4], y[5]]);
    (g, 2.0 * (v + 1.1) / norm(sub(r, moon)) + 2.0 * v / norm(r) + 1e-6)
}

/// How long a margin `g` (rad) falling at most at `rate` cannot change sign for: half of
/// `|g| / rate`, within [`MIN_SCAN_S`] and `max_s`.
fn scan_step(g: f64, rate: f64, max_s: f64) -> f64 {
    (0.5 * g.abs() / rate).clamp(MIN_SCAN_S, max_s)
}

/// What ends an integration early.
enum Stop {
    Shadow(Occulter),
    Propellant,
}

/// Flies `segments` one after the other from the state `y0` (r km, v km/s, m kg) at `t0_s`
/// (the clock of `force.bodies`, which must cover the whole flight: [`crate::bodies::RealBodies`]
/// checks its span when it is built), with `spacecraft`'s engine (see the module's notes).
/// The mass must lie between the dry and the wet mass.
pub fn fly_segments<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], segments: &[Segment], set: &Settings) -> Result<Flight> {
    check_flight(spacecraft, t0_s, &y0, segments, set)?;
    Ok(fly_with(force, spacecraft, t0_s, y0, segments, set, &mut StateOnly)?.0)
}

/// Checks the inputs of [`fly_segments`] (`y0`: the state, r km, v km/s, m kg).
pub(crate) fn check_flight(spacecraft: &Spacecraft, t0_s: f64, y0: &[f64; STATE_LEN], segments: &[Segment], set: &Settings) -> Result<()> {
    spacecraft.validate()?;
    set.validate()?;
    if !t0_s.is_finite() {
        return Err(invalid("t0_s", t0_s, "must be finite"));
    }
    if y0.iter().any(|x| !x.is_finite()) {
        return Err(invalid("state", format!("{y0:?}"), "must be finite"));
    }
    if !(y0[6] >= spacecraft.dry_mass_kg() && y0[6] <= spacecraft.wet_mass_kg) {
        return Err(invalid("mass_kg", y0[6], "must lie between the dry and the wet mass"));
    }
    segments.iter().try_for_each(Segment::validate)
}

/// What rides along the state in [`fly_with`]: the equations that extend the engine's, and
/// what a shadow switch does to the extra components.
pub(crate) trait Riders<'f, 'b, B: Bodies, const N: usize> {
    /// The equations of one integration.
    type System: OdeSystem<N>;
    /// The equations that extend `engine`'s.
    fn system(&self, engine: Powered<'f, 'b, B>) -> Self::System;
    /// Changes the extra components of the state `y` at a switch at `t_s` into or out of
    /// `body`'s shadow, from `before`'s equations to `after`'s.
    fn switch(&mut self, before: &Powered<'f, 'b, B>, after: &Powered<'f, 'b, B>, t_s: f64, y: &mut [f64; N], body: Occulter);
}

/// Nothing rides along: the state alone.
struct StateOnly;

impl<'f, 'b: 'f, B: Bodies + 'b> Riders<'f, 'b, B, STATE_LEN> for StateOnly {
    type System = Powered<'f, 'b, B>;
    fn system(&self, engine: Powered<'f, 'b, B>) -> Self::System {
        engine
    }
    fn switch(&mut self, _: &Powered<'f, 'b, B>, _: &Powered<'f, 'b, B>, _: f64, _: &mut [f64; STATE_LEN], _: Occulter) {}
}

/// The flight of [`fly_segments`] (inputs checked) with a state of `N >= STATE_LEN`
/// components: the first [`STATE_LEN`] are `(r, v, m)`, the others are `riders` (the
/// sensitivities of [`crate::thrust_stm`]). The step control, the events and the switches are
/// those of the state alone. Returns the flight and the whole state at its end.
pub(crate) fn fly_with<'f, 'b, B: Bodies, const N: usize>(
    force: &'f Force<'b, B>,
    spacecraft: &Spacecraft,
    t0_s: f64,
    y0: [f64; N],
    segments: &[Segment],
    set: &Settings,
    riders: &mut impl Riders<'f, 'b, B, N>,
) -> Result<(Flight, [f64; N])> {
    let dry = spacecraft.dry_mass_kg();
    let follow = spacecraft.solar_electric;
    let mut lit = lit_at(force, spacecraft, t0_s, &y0);
    let (mut t, mut y) = (t0_s, y0);
    let mut flight = Flight { t_s: t, y: [0.0; STATE_LEN], status: FlightStatus::Completed, shadows: Vec::new(), burn_s: 0.0 };
    let mut hint: Option<f64> = None;
    for (k, seg) in segments.iter().enumerate() {
        let t_end = t + seg.duration_s;
        let throttle = seg.throttle();
        while t < t_end {
            let on = throttle > 0.0 && lit;
            if on && y[6] <= dry {
                flight.status = FlightStatus::PropellantExhausted { segment: k };
                break;
            }
            let engine = |lit| Powered::new(force, spacecraft, seg, lit);
            let mut opts = mass_options(&set.tol);
            opts.h_init = hint;
            let mut st = Dop853::new(riders.system(engine(lit)), t, y, t_end, opts).map_err(ode)?;
            // The margin at the restart, on the engine's side: a restart at a switch's root may
            // read it a hair on the other side, and a passage that ended before the first
            // sample would then be missed the wrong way (an exit never seen: the engine off in
            // sunlight for the rest of the segment).
            let (g0, mut rate_prev) = if follow { margin_rate(force, t, &y) } else { (0.0, 0.0) };
            let mut g_prev = if lit { g0.max(f64::MIN_POSITIVE) } else { g0.min(0.0) };
            let stop = loop {
                let done = st.step().map_err(ode)? == StepOutcome::ReachedEnd;
                hint = Some(st.next_step_size().abs()).filter(|h| h.is_finite() && *h > 0.0);
                let (ta, tb) = (st.t_prev(), st.t());
                // The first crossing in this step: shadow (sampled) or the propellant's end.
                let mut found: Option<(f64, Stop)> = None;
                if follow {
                    // Samples no farther apart than the margin can fall to zero in (its value
                    // over a bound of its rate), nor than the scan interval.
                    let mut s0 = ta;
                    while s0 < tb {
                        let s1 = (s0 + scan_step(g_prev, rate_prev, set.shadow_scan_s)).min(tb);
                        let (g1, rate1) = margin_rate(force, s1, &st.dense(s1).map_err(ode)?);
                        let switches = if lit { g_prev > 0.0 && g1 <= 0.0 } else { g_prev <= 0.0 && g1 > 0.0 };
                        if switches {
                            let ts = brent(|s| st.dense(s).map(|y| margin(force, s, &y).0), s0, s1, g_prev, g1, set.event_tol_s).map_err(ode)?;
                            let body = margin(force, ts, &st.dense(ts).map_err(ode)?).1;
                            found = Some((ts, Stop::Shadow(body)));
                            break;
                        }
                        (s0, g_prev, rate_prev) = (s1, g1, rate1);
                    }
                }
                if on && st.y()[6] <= dry {
                    let (ma, mb) = (st.y_prev()[6] - dry, st.y()[6] - dry);
                    let tm = brent(|s| st.dense(s).map(|y| y[6] - dry), ta, tb, ma, mb, set.event_tol_s).map_err(ode)?;
                    if found.as_ref().is_none_or(|(ts, _)| tm < *ts) {
                        found = Some((tm, Stop::Propellant));
                    }
                }
                if let Some((te, why)) = found {
                    let mut ye = st.dense(te).map_err(ode)?;
                    if matches!(why, Stop::Propellant) {
                        // NOTE: the located root is within event_tol_s of m = m_dry; the mass
                        // is set to it exactly so that it is never reported below.
                        ye[6] = dry;
                    }
                    if on {
                        flight.burn_s += te - t;
                    }
                    (t, y) = (te, ye);
                    break Some(why);
                }
                if done {
                    if on {
                        flight.burn_s += t_end - t;
                    }
                    (t, y) = (t_end, *st.y());
                    break None;
                }
            };
            match stop {
                Some(Stop::Shadow(body)) => {
                    flight.shadows.push(ShadowCrossing { t_s: t, segment: k, entering: lit, body });
                    lit = !lit;
                    riders.switch(&engine(!lit), &engine(lit), t, &mut y, body);
                }
                Some(Stop::Propellant) => {
                    flight.status = FlightStatus::PropellantExhausted { segment: k };
                    break;
                }
                None => {}
            }
        }
        if flight.status != FlightStatus::Completed {
            break;
        }
    }
    flight.t_s = t;
    flight.y.copy_from_slice(&y[..STATE_LEN]);
    Ok((flight, y))
}

/// Flies one segment: [`fly_segments`] of `[segment]`.
pub fn fly_segment<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, t0_s: f64, y0: [f64; STATE_LEN], segment: &Segment, set: &Settings) -> Result<Flight> {
    fly_segments(force, spacecraft, t0_s, y0, std::slice::from_ref(segment), set)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bodies::{Gm, RealBodies};
    use crate::ephemeris::{Geometry, dot};
    use crate::error::EphemError;

    /// No gravity at all: the Moon and the Sun far away and every GM zero.
    pub(crate) struct Void;
    impl Bodies for Void {
        fn geometry(&self, _t: f64) -> Geometry {
            Geometry { moon: State { r_km: [1e30, 0.0, 0.0], v_kms: [0.0; 3] }, sun_r_km: [-1e30, 0.0, 0.0] }
        }
        fn gm(&self) -> Gm {
            Gm { earth: 0.0, moon: 0.0, sun: 0.0 }
        }
    }

    /// A spacecraft that is not solar-electric (no shadow in the void test bodies anyway).
    const SC: Spacecraft = Spacecraft { solar_electric: false, ..Spacecraft::LUNAH_MAP };

    /// Tolerated difference from the closed forms of free space: km, km/s, kg.
    const FREE_POS_KM: f64 = 1e-6;
    const FREE_VEL_KMS: f64 = 1e-12;
    const FREE_MASS_KG: f64 = 1e-12;

    /// In free space with thrust along a fixed direction the rocket equation holds exactly:
    /// `m1 = m0 - F t / c`, `dv = c ln(m0 / m1)`, and the distance flown is
    /// `c/k ((1 - k t) ln(1 - k t) + k t)` with `k = F / (c m0)`; in ICRF and along-track in
    /// the Earth-velocity frame (which stays along the velocity).
    #[test]
    fn val_rocket_equation_in_free_space() {
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let set = Settings::default();
        let (c, t) = (SC.exhaust_speed_kms(), 20.0 * 86_400.0);
        let m1 = SC.wet_mass_kg - SC.mass_flow_kg_s() * t;
        let dv = c * (SC.wet_mass_kg / m1).ln();
        let k = SC.mass_flow_kg_s() / SC.wet_mass_kg;
        let dist = c / k * ((1.0 - k * t) * (1.0 - k * t).ln() + k * t);
        let dir = unit([0.2, -0.4, 0.9]);
        for (frame, u, along) in [(ThrustFrame::Icrf, dir, dir), (ThrustFrame::EarthVelocity, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])] {
            let v0 = if frame == ThrustFrame::Icrf { [0.0; 3] } else { [0.0, 1.0, 0.0] };
            let y0 = [1e5, 0.0, 0.0, v0[0], v0[1], v0[2], SC.wet_mass_kg];
            let f = fly_segment(&force, &SC, 0.0, y0, &Segment { frame, u, duration_s: t }, &set).unwrap();
            assert_eq!(f.status, FlightStatus::Completed);
            assert!((f.y[6] - m1).abs() < FREE_MASS_KG, "{frame:?} mass {} vs {m1}", f.y[6]);
            assert!((f.burn_s - t).abs() < 1e-9 && (SC.delta_v_kms(f.y[6]) - dv).abs() < FREE_VEL_KMS);
            for i in 0..3 {
                let (dv_i, dr_i) = (f.y[3 + i] - v0[i], f.y[i] - y0[i] - v0[i] * t);
                assert!((dv_i - dv * along[i]).abs() < FREE_VEL_KMS, "{frame:?} v{i}: {dv_i} vs {}", dv * along[i]);
                assert!((dr_i - dist * along[i]).abs() < FREE_POS_KM, "{frame:?} r{i}: {dr_i} vs {}", dist * along[i]);
            }
        }
    }

    /// The throttle scales the mass flow and the acceleration; a coast keeps the mass; a list
    /// of segments is flown one after the other (the same end as two separate flights).
    #[test]
    fn val_throttle_and_segments_in_free_space() {
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let set = Settings::default();
        let y0 = [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, SC.wet_mass_kg];
        let half = Segment { frame: ThrustFrame::Icrf, u: [0.0, 0.5, 0.0], duration_s: 1.0e6 };
        let segs = [half, Segment::coast(3.0e5), Segment { frame: ThrustFrame::Icrf, u: [0.0, 0.0, -1.0], duration_s: 2.0e5 }];
        let f = fly_segments(&force, &SC, 0.0, y0, &segs, &set).unwrap();
        let used = SC.mass_flow_kg_s() * (0.5 * 1.0e6 + 2.0e5);
        assert!((SC.wet_mass_kg - f.y[6] - used).abs() < FREE_MASS_KG, "{} vs {used}", SC.wet_mass_kg - f.y[6]);
        assert!((f.burn_s - 1.2e6).abs() < 1e-9 && f.t_s == 1.5e6);
        let a = fly_segment(&force, &SC, 0.0, y0, &half, &set).unwrap();
        let b = fly_segments(&force, &SC, a.t_s, a.y, &segs[1..], &set).unwrap();
        assert!(b.y.iter().zip(f.y).all(|(p, q)| (p - q).abs() <= 1e-9 * q.abs().max(1.0)), "{:?} vs {:?}", b.y, f.y);
        let dv_y = SC.exhaust_speed_kms() * (SC.wet_mass_kg / (SC.wet_mass_kg - 0.5 * SC.mass_flow_kg_s() * 1.0e6)).ln();
        assert!((f.y[4] - dv_y).abs() < FREE_VEL_KMS, "{} vs {dv_y}", f.y[4]);
    }

    /// The mass never goes below the dry mass: the flight stops where the propellant runs out,
    /// `propellant c / F` after the start, with the status saying so.
    #[test]
    fn val_propellant_limit_stops_the_flight() {
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let set = Settings::default();
        let y0 = [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, SC.wet_mass_kg];
        let t_empty = SC.propellant_kg / SC.mass_flow_kg_s();
        let segs = [Segment::coast(1.0e5), Segment { frame: ThrustFrame::Icrf, u: [1.0, 0.0, 0.0], duration_s: 2.0 * t_empty }, Segment::coast(1.0e5)];
        let f = fly_segments(&force, &SC, 0.0, y0, &segs, &set).unwrap();
        assert_eq!(f.status, FlightStatus::PropellantExhausted { segment: 1 });
        assert_eq!(f.y[6], SC.dry_mass_kg());
        assert!((f.t_s - (1.0e5 + t_empty)).abs() < 10.0 * set.event_tol_s, "{} vs {}", f.t_s, 1.0e5 + t_empty);
        assert!((f.burn_s - t_empty).abs() < 10.0 * set.event_tol_s);
        // From the dry mass, a thrust segment stops at once; a coast flies.
        let dry = [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, SC.dry_mass_kg()];
        let f = fly_segments(&force, &SC, 0.0, dry, &segs[1..], &set).unwrap();
        assert_eq!((f.status, f.t_s), (FlightStatus::PropellantExhausted { segment: 0 }, 0.0));
        let f = fly_segment(&force, &SC, 0.0, dry, &segs[0], &set).unwrap();
        assert_eq!((f.status, f.t_s, f.y[6]), (FlightStatus::Completed, 1.0e5, SC.dry_mass_kg()));
    }

    /// No gravity, the Sun on +x at 1 AU, the Earth's shadow along -x (the Moon far away on +y).
    struct SunOnX;
    impl Bodies for SunOnX {
        fn geometry(&self, _t: f64) -> Geometry {
            Geometry { moon: State { r_km: [0.0, 1e30, 0.0], v_kms: [0.0; 3] }, sun_r_km: [crate::constants::AU_DE421_KM, 0.0, 0.0] }
        }
        fn gm(&self) -> Gm {
            Gm { earth: 0.0, moon: 0.0, sun: 0.0 }
        }
    }

    /// A solar-electric spacecraft crossing the Earth's shadow on a straight line (a feeble
    /// thrust: the line moves by micrometres) is off exactly between the penumbra cone's
    /// edges, computed here from the cone (vertex `R_E AU / (R_S + R_E)` toward the Sun,
    /// half-angle `asin((R_S + R_E) / AU)`); a spacecraft that is not solar-electric thrusts
    /// throughout.
    #[test]
    fn val_engine_is_off_across_the_penumbra_cone() {
        use crate::constants::AU_DE421_KM;
        use crate::shadow::R_SUN_KM;
        use moonhop_core::constants::R_EARTH;
        let force = Force { bodies: &SunOnX, gm: SunOnX.gm(), moon_gravity: true };
        let (d, speed, y_start) = (2.0e5, 1.5, -2.0e4);
        let half_angle = ((R_SUN_KM + R_EARTH) / AU_DE421_KM).asin();
        let rho = (R_EARTH * AU_DE421_KM / (R_SUN_KM + R_EARTH) + d) * half_angle.tan();
        let (t_in, t_out) = ((-rho - y_start) / speed, (rho - y_start) / speed);
        let t_end = 2.0 * (t_out - y_start / speed);
        let y0 = [-d, y_start, 0.0, 0.0, speed, 0.0, SC.wet_mass_kg];
        let seg = Segment { frame: ThrustFrame::Icrf, u: [0.0, 0.0, 1e-6], duration_s: t_end };
        let set = Settings::default();
        let sep = Spacecraft { solar_electric: true, ..SC };
        let f = fly_segment(&force, &sep, 0.0, y0, &seg, &set).unwrap();
        assert_eq!(f.shadows.len(), 2, "{:?}", f.shadows);
        let (a, b) = (f.shadows[0], f.shadows[1]);
        assert!(a.entering && !b.entering && a.body == Occulter::Earth && b.body == Occulter::Earth);
        eprintln!("penumbra cone: in {:.3e} s, out {:.3e} s from the cone's; burn {:.3e} s", a.t_s - t_in, b.t_s - t_out, f.burn_s - (t_end - (t_out - t_in)));
        assert!((a.t_s - t_in).abs() < 1e-4 && (b.t_s - t_out).abs() < 1e-4, "{} vs {t_in}, {} vs {t_out}", a.t_s, b.t_s);
        assert!((f.burn_s - (t_end - (t_out - t_in))).abs() < 1e-4);
        let used = 1e-6 * SC.mass_flow_kg_s() * f.burn_s;
        assert!((SC.wet_mass_kg - f.y[6] - used).abs() < FREE_MASS_KG);
        let f = fly_segment(&force, &SC, 0.0, y0, &seg, &set).unwrap();
        assert!(f.shadows.is_empty() && f.burn_s == t_end);
    }

    /// A graze: the straight line of the test above moved out of the plane until its chord
    /// through the penumbra cone lasts 300 s (half the scan interval; the whole segment is a
    /// few integration steps). The engine is off exactly along the chord, computed from the
    /// cone, and the burn stays continuous as the line moves by metres (before the scan
    /// followed the margin's rate, this passage was stepped over or, with its exit missed,
    /// left the engine off to the end).
    #[test]
    fn val_grazing_passage_is_found() {
        use crate::constants::AU_DE421_KM;
        use crate::shadow::R_SUN_KM;
        use moonhop_core::constants::R_EARTH;
        let force = Force { bodies: &SunOnX, gm: SunOnX.gm(), moon_gravity: true };
        let (d, speed, y_start, chord_s) = (2.0e5, 1.5, -2.0e4, 300.0);
        let half_angle = ((R_SUN_KM + R_EARTH) / AU_DE421_KM).asin();
        let rho = (R_EARTH * AU_DE421_KM / (R_SUN_KM + R_EARTH) + d) * half_angle.tan();
        let half = 0.5 * chord_s * speed;
        let set = Settings::default();
        let sep = Spacecraft { solar_electric: true, ..SC };
        let mut burns = Vec::new();
        for dz in [0.0, 1e-3, 2e-3, 3e-3] {
            let z0 = (rho * rho - half * half).sqrt() + dz;
            let h = (rho * rho - z0 * z0).sqrt();
            let (t_in, t_out) = ((-h - y_start) / speed, (h - y_start) / speed);
            let t_end = 2.0 * (t_out - y_start / speed);
            let y0 = [-d, y_start, z0, 0.0, speed, 0.0, SC.wet_mass_kg];
            let seg = Segment { frame: ThrustFrame::Icrf, u: [0.0, 0.0, 1e-6], duration_s: t_end };
            let f = fly_segment(&force, &sep, 0.0, y0, &seg, &set).unwrap();
            assert_eq!(f.shadows.len(), 2, "dz {dz}: {:?}", f.shadows);
            let (a, b) = (f.shadows[0], f.shadows[1]);
            assert!((a.t_s - t_in).abs() < 1e-3 && (b.t_s - t_out).abs() < 1e-3, "{} vs {t_in}, {} vs {t_out}", a.t_s, b.t_s);
            burns.push(f.burn_s - (t_end - (t_out - t_in)));
        }
        assert!(burns.iter().all(|b| b.abs() < 1e-3), "{burns:?}");
    }

    /// The velocity frames: the triad is orthonormal and right-handed, along the velocity,
    /// normal to the orbit, co-normal outward on a circular orbit; the Moon's is relative to it.
    #[test]
    fn val_velocity_frames() {
        let moon = State { r_km: [3.8e5, 1.0e4, 0.0], v_kms: [-0.03, 1.0, 0.05] };
        let (r, v) = ([7.0e4, 0.0, 0.0], [0.0, 2.4, 0.0]);
        let [t, n, b] = ThrustFrame::EarthVelocity.axes(r, v, &moon);
        assert_eq!((t, n, b), ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]));
        let (r, v) = ([3.9e5, -2.0e4, 3.0e3], [0.2, 0.7, -0.4]);
        let [t, n, b] = ThrustFrame::MoonVelocity.axes(r, v, &moon);
        let (rel_r, rel_v) = (sub(r, moon.r_km), sub(v, moon.v_kms));
        let close = |a: Vec3, b: Vec3| norm(sub(a, b)) < 1e-15;
        assert!(close(t, unit(rel_v)) && close(n, unit(cross(rel_r, rel_v))) && close(cross(t, n), b) && close(cross(n, b), t));
        assert!(dot(t, n).abs() < 1e-15 && dot(n, b).abs() < 1e-15 && dot(b, t).abs() < 1e-15);
        let d = ThrustFrame::MoonVelocity.to_icrf([0.6, 0.0, 0.8], r, v, &moon);
        assert!(close(d, [0, 1, 2].map(|i| 0.6 * t[i] + 0.8 * b[i])));
        assert_eq!(ThrustFrame::Icrf.to_icrf([0.1, 0.2, 0.3], r, v, &moon), [0.1, 0.2, 0.3]);
    }

    /// Every invalid field is a one-line `InvalidInput` naming it.
    #[test]
    fn val_bad_input_names_the_field() {
        let good = Spacecraft::HORYU_VI;
        good.validate().unwrap();
        let nan = f64::NAN;
        let cases: [(Spacecraft, &str); 12] = [
            (Spacecraft { wet_mass_kg: nan, ..good }, "wet_mass_kg"),
            (Spacecraft { wet_mass_kg: 0.0, ..good }, "wet_mass_kg"),
            (Spacecraft { wet_mass_kg: -20.0, ..good }, "wet_mass_kg"),
            (Spacecraft { thrust_n: -600e-6, ..good }, "thrust_n"),
            (Spacecraft { thrust_n: 0.0, ..good }, "thrust_n"),
            (Spacecraft { thrust_n: f64::INFINITY, ..good }, "thrust_n"),
            (Spacecraft { isp_s: -1000.0, ..good }, "isp_s"),
            (Spacecraft { isp_s: 0.0, ..good }, "isp_s"),
            (Spacecraft { isp_s: nan, ..good }, "isp_s"),
            (Spacecraft { propellant_kg: -0.1, ..good }, "propellant_kg"),
            (Spacecraft { propellant_kg: 20.0, ..good }, "propellant_kg"),
            (Spacecraft { propellant_kg: 25.0, ..good }, "propellant_kg"),
        ];
        let one_line = |e: EphemError, field: &str| {
            let text = e.to_string();
            assert!(matches!(e, EphemError::InvalidInput { name, .. } if name == field), "{text}");
            assert!(text.contains(field) && !text.contains('\n'), "{text}");
        };
        for (sc, field) in cases {
            one_line(sc.validate().unwrap_err(), field);
        }
        let seg = Segment { frame: ThrustFrame::Icrf, u: [1.0, 0.0, 0.0], duration_s: 10.0 };
        for (s, field) in [
            (Segment { u: [0.8, 0.7, 0.0], ..seg }, "u"),
            (Segment { u: [nan, 0.0, 0.0], ..seg }, "u"),
            (Segment { duration_s: -1.0, ..seg }, "duration_s"),
            (Segment { duration_s: f64::INFINITY, ..seg }, "duration_s"),
        ] {
            one_line(s.validate().unwrap_err(), field);
        }
        Segment { u: unit([1.0, 1.0, 1.0]), ..seg }.validate().unwrap();
        let force = Force { bodies: &Void, gm: Void.gm(), moon_gravity: true };
        let y0 = [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, good.wet_mass_kg];
        let set = Settings::default();
        let fly = |sc: &Spacecraft, y: [f64; 7], segs: &[Segment], set: &Settings| fly_segments(&force, sc, 0.0, y, segs, set).unwrap_err();
        one_line(fly(&Spacecraft { isp_s: 0.0, ..good }, y0, &[seg], &set), "isp_s");
        one_line(fly(&good, [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, 16.0], &[seg], &set), "mass_kg");
        one_line(fly(&good, [1e5, 0.0, 0.0, 0.0, 0.0, 0.0, 21.0], &[seg], &set), "mass_kg");
        one_line(fly(&good, [nan, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0], &[seg], &set), "state");
        one_line(fly(&good, y0, &[seg, Segment { u: [0.0, 2.0, 0.0], ..seg }], &set), "u");
        one_line(fly(&good, y0, &[seg], &Settings { shadow_scan_s: 0.0, ..set }), "shadow_scan_s");
        one_line(fly(&good, y0, &[seg], &Settings { event_tol_s: nan, ..set }), "event_tol_s");
        let loose = Tolerances { rtol: 0.0, ..Tolerances::default() };
        one_line(fly(&good, y0, &[seg], &Settings { tol: loose, ..set }), "tolerances");
        one_line(fly(&good, y0, &[seg], &Settings { tol: Tolerances { atol_kms: -1.0, ..Tolerances::default() }, ..set }), "tolerances");
    }

    /// One row of `data/reference/thrust/thrust_scipy.csv` (see its README).
    pub(crate) struct Case {
        pub(crate) name: String,
        pub(crate) spacecraft: Spacecraft,
        pub(crate) t0_tdb_s: f64,
        pub(crate) y0: [f64; 7],
        pub(crate) segments: Vec<Segment>,
        pub(crate) yf: [f64; 7],
        pub(crate) burn_s: f64,
    }

    pub(crate) fn reference_cases() -> Vec<Case> {
        let text = include_str!("../../../data/reference/thrust/thrust_scipy.csv");
        let num = |s: &str| s.parse::<f64>().unwrap_or_else(|e| panic!("{s}: {e}"));
        text.lines()
            .skip(1)
            .map(|line| {
                let c: Vec<&str> = line.split(',').collect();
                assert_eq!(c.len(), 24, "{line}");
                let seg = |s: &str| {
                    let p: Vec<&str> = s.split(':').collect();
                    let frame = match p[0] {
                        "icrf" => ThrustFrame::Icrf,
                        "earth_velocity" => ThrustFrame::EarthVelocity,
                        "moon_velocity" => ThrustFrame::MoonVelocity,
                        f => panic!("frame {f}"),
                    };
                    Segment { frame, u: [num(p[1]), num(p[2]), num(p[3])], duration_s: num(p[4]) }
                };
                let state = |k: usize| std::array::from_fn(|i| num(c[k + i]));
                Case {
                    name: c[0].to_string(),
                    spacecraft: Spacecraft { thrust_n: num(c[2]), isp_s: num(c[3]), wet_mass_kg: num(c[4]), propellant_kg: num(c[5]), solar_electric: c[6] == "1" },
                    t0_tdb_s: num(c[7]),
                    y0: state(8),
                    segments: c[15].split(';').map(seg).collect(),
                    yf: state(16),
                    burn_s: num(c[23]),
                }
            })
            .collect()
    }

    /// Tolerated differences from the scipy reference: km, km/s, kg, s.
    const SCIPY_POS_KM: f64 = 1e-3;
    const SCIPY_VEL_KMS: f64 = 5e-8;
    const SCIPY_MASS_KG: f64 = 1e-12;
    const SCIPY_SHADOW_S: f64 = 1e-3;
    /// Half-width of the bracket around scipy's umbra crossing, s.
    const UMBRA_BRACKET_S: f64 = 1.0;

    /// Each reference arc flown by moonhop in DE421 with the Moon's gravity ends where scipy's
    /// DOP853 over jplephem ends it (`scripts/reference/thrust_scipy.py`: its own force,
    /// thrust, frames, mass flow and shadows), switches the engine at the shadows' outer edges
    /// when scipy's events do, and enters and leaves the umbrae when scipy's trajectory does.
    #[test]
    fn val_scipy_thrust_arcs_in_de421() {
        let eph = crate::leg::tests_kernel();
        let shadows = include_str!("../../../data/reference/thrust/thrust_scipy_shadows.csv");
        let set = Settings::default();
        let cases = reference_cases();
        assert_eq!(cases.len(), 6);
        let (mut n_shadows, mut n_umbra) = (0, 0);
        for case in &cases {
            let span_s: f64 = case.segments.iter().map(|s| s.duration_s).sum();
            let bodies = RealBodies::new(&eph, case.t0_tdb_s, span_s / 86_400.0 + 1.0).unwrap();
            let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
            let f = fly_segments(&force, &case.spacecraft, 0.0, case.y0, &case.segments, &set).unwrap();
            assert_eq!(f.status, FlightStatus::Completed, "{}", case.name);
            let dr = norm(sub([f.y[0], f.y[1], f.y[2]], [case.yf[0], case.yf[1], case.yf[2]]));
            let dv = norm(sub([f.y[3], f.y[4], f.y[5]], [case.yf[3], case.yf[4], case.yf[5]]));
            let dm = (f.y[6] - case.yf[6]).abs();
            let db = (f.burn_s - case.burn_s).abs();
            eprintln!("{}: |dr| {dr:.3e} km, |dv| {dv:.3e} km/s, |dm| {dm:.3e} kg, burn {db:.3e} s, {} crossings", case.name, f.shadows.len());
            assert!(dr < SCIPY_POS_KM && dv < SCIPY_VEL_KMS && dm < SCIPY_MASS_KG && db < SCIPY_SHADOW_S, "{}", case.name);
            let rows = |edge: &str| -> Vec<(usize, f64, bool, &str)> {
                shadows
                    .lines()
                    .skip(1)
                    .map(|l| l.split(',').collect::<Vec<_>>())
                    .filter(|c| c[0] == case.name && c[5] == edge)
                    .map(|c| (c[1].parse().unwrap(), c[2].parse().unwrap(), c[3] == "1", c[4]))
                    .collect()
            };
            let want = rows("penumbra");
            assert_eq!(f.shadows.len(), want.len(), "{}", case.name);
            for (got, (seg, t, entering, body)) in f.shadows.iter().zip(&want) {
                let name = match got.body {
                    Occulter::Earth => "earth",
                    Occulter::Moon => "moon",
                };
                eprintln!("  {} {} at {:.6} s: {:.3e} s from scipy's", if got.entering { "enters" } else { "leaves" }, name, got.t_s, got.t_s - t);
                assert!((got.t_s - t).abs() < SCIPY_SHADOW_S && got.segment == *seg && got.entering == *entering && name == *body, "{}: {got:?} vs {t}", case.name);
            }
            n_shadows += want.len();
            // The umbra's edge, which switches nothing, from the flown states: the time where
            // `shadow::occultation` turns to umbra, bisected to 1 us in the second around
            // scipy's.
            for (_, t, entering, body) in rows("umbra") {
                let in_umbra = |t_s: f64| {
                    let mut left = t_s;
                    let cut: Vec<Segment> = case
                        .segments
                        .iter()
                        .map_while(|s| {
                            let d = s.duration_s.min(left);
                            left -= d;
                            (d > 0.0).then_some(Segment { duration_s: d, ..*s })
                        })
                        .collect();
                    let y = fly_segments(&force, &case.spacecraft, 0.0, case.y0, &cut, &set).unwrap().y;
                    let g = bodies.geometry(t_s);
                    let (centre, radius) = if body == "earth" { ([0.0; 3], Occulter::Earth.radius_km()) } else { (g.moon.r_km, Occulter::Moon.radius_km()) };
                    crate::shadow::occultation([y[0], y[1], y[2]], g.sun_r_km, centre, radius).0 == crate::shadow::Illumination::Umbra
                };
                let (mut a, mut b) = (t - UMBRA_BRACKET_S, t + UMBRA_BRACKET_S);
                assert!(in_umbra(a) != entering && in_umbra(b) == entering, "{}: umbra {body} at {t}", case.name);
                while b - a > 1e-6 {
                    let m = 0.5 * (a + b);
                    if in_umbra(m) == entering { b = m } else { a = m }
                }
                eprintln!("  umbra of the {body} {} at {:.6} s: {:.3e} s from scipy's", if entering { "entered" } else { "left" }, a, a - t);
                assert!((a - t).abs() < SCIPY_SHADOW_S, "{}: umbra {body} at {a} vs {t}", case.name);
                n_umbra += 1;
            }
        }
        assert!(n_umbra >= 8, "the reference must cross umbrae");
        assert!(n_shadows >= 8, "the reference must cross shadows");
    }
}
