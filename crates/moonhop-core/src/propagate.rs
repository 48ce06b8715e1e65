//! Propagation of the model: final states, STMs, sampled trajectories and events.
//!
//! Everything here works in `se-rot` states (km, km/s) and seconds from departure; convert at
//! the edges with [`crate::frames`].

use crate::constants::{A_MOON, R_EARTH};
use crate::dynamics::{STM_LEN, SunEarth, SunEarthStm, split_stm, with_identity_stm};
use crate::error::{CoreError, Result, finite, positive};
use crate::frames::se_rot_to_eci;
use crate::globe::{moon_eci, moon_se_rot};
use moonhop_ode::{Dop853, OdeError, OdeSystem, Options, StepOutcome, Stats, roots::brent};

/// Integration tolerances of the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance on positions, km.
    pub atol_km: f64,
    /// Absolute tolerance on velocities, km/s.
    pub atol_kms: f64,
    /// Budget of step attempts of one propagation.
    pub max_steps: usize,
}

impl Default for Tolerances {
    /// `rtol = 1e-12`, `atol = 1e-6 km, 1e-12 km/s`, 200,000 steps.
    fn default() -> Self {
        Self { rtol: 1e-12, atol_km: 1e-6, atol_kms: 1e-12, max_steps: 200_000 }
    }
}

/// Smallest relative tolerance accepted: below it the step control chases round-off and only
/// exhausts the step budget (seen at 1e-30) or fails on its first step (1e-300).
pub const MIN_RTOL: f64 = 1e-16;

/// Relative tolerances of a table's propagations (a build's `rtol` and `scan_rtol`, a latitude
/// scan's): from [`MIN_RTOL`] to 1e-6, the loosest at which a transfer is still told from its
/// neighbours.
pub const TABLE_RTOL: std::ops::RangeInclusive<f64> = MIN_RTOL..=1e-6;

impl Tolerances {
    /// Tolerances for a relative tolerance `rtol`, with the absolute ones scaled with it:
    /// `atol = rtol x 1e6 km` on positions and `rtol x 1 km/s` on velocities (the default is
    /// `with_rtol(1e-12)`).
    ///
    /// NOTE: positions are ~1e5-1e6 km and velocities ~1 km/s; a fixed position `atol` would
    /// dominate `rtol |r|` as soon as `rtol` is tightened below ~1e-12 and cap the accuracy.
    pub fn with_rtol(rtol: f64) -> Self {
        Self { rtol, atol_km: rtol * 1e6, atol_kms: rtol, ..Self::default() }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        positive("rtol", self.rtol)?;
        if self.rtol < MIN_RTOL {
            return Err(CoreError::InvalidInput {
                name: "rtol",
                value: self.rtol,
                reason: "must be at least 1e-16 (a double's round-off is 2.2e-16)",
            });
        }
        positive("atol_km", self.atol_km)?;
        positive("atol_kms", self.atol_kms)?;
        if self.max_steps == 0 {
            return Err(CoreError::InvalidInput { name: "max_steps", value: 0.0, reason: "must be at least 1" });
        }
        Ok(())
    }

    /// Options for the 4-dimensional state.
    pub fn options(&self) -> Options<4> {
        let mut o = Options::new(self.rtol, [self.atol_km, self.atol_km, self.atol_kms, self.atol_kms]);
        o.max_steps = self.max_steps;
        o
    }

    /// Options for the state with its STM: the error norm sees the state only, so the STM is
    /// integrated on the steps the state needs.
    pub fn options_stm(&self) -> Options<STM_LEN> {
        self.options_variational()
    }

    /// Options for the state followed by `N - 4` variational components that stay out of the
    /// error norm (so they follow the steps the state needs).
    pub fn options_variational<const N: usize>(&self) -> Options<N> {
        let mut atol = [1.0; N];
        atol[..4].copy_from_slice(&[self.atol_km, self.atol_km, self.atol_kms, self.atol_kms]);
        let mut o = Options::new(self.rtol, atol);
        o.max_steps = self.max_steps;
        o.n_err = 4;
        o
    }
}

/// Longest propagation of the model, s, in either direction: 2^30 s = 12,427.57 d (34.02
/// Julian years). Every propagation of this crate (final states, samples, events, batches)
/// refuses a longer one as bad input ([`check_tof_s`]).
///
/// NOTE: the bound is the time resolution of events. Times are `f64` seconds from departure,
/// and an event is located by Brent's method to within `4 eps |t| + EVENT_TIME_TOL_S` (its
/// final bracket, [`moonhop_ode::roots::brent`]): the crate's promise, events to better than
/// 1e-6 s ([`EVENT_TIME_TOL_S`]), holds up to `|t| = 2^30 s` (9.6e-7 s there) and not at
/// `2^31 s` (1.9e-6 s). A final state gets the same bound as the events of the same flight. No
/// sharper physical limit exists (without the Moon's gravity trajectories stay predictable:
/// rtol 1e-12 and 1e-14 agree to 0.3 km after 1553 d on the reference transfers), but the
/// bound lies far outside the model's domain, so it refuses only spans that cannot be meant:
/// the model is one Moon-to-Moon leg with a massless Moon and no planets, the tables stop at
/// 400 d (`moonhop_families::scan::MAX_TOF_DAYS`, the corrector 2 % beyond), the
/// real-ephemeris legs at 240 d; `--tof-days 1e300` used to run the step budget out (exit 1).
pub const MAX_TOF_S: f64 = 1_073_741_824.0;

/// [`MAX_TOF_S`] in days, for the edges (CLI flags, Python arguments).
pub const MAX_TOF_DAYS: f64 = MAX_TOF_S / crate::constants::SECONDS_PER_DAY;

/// The reason of the error of a time of flight beyond [`MAX_TOF_S`] (the bound written out:
/// a `&'static str`; a test checks it against the constant).
const TOO_LONG: &str = "must be at most 12427.57 days (2^30 s, moonhop_core::propagate::MAX_TOF_S: \
                        events are located to 1e-6 s up to there)";

/// Checks a span of propagation `tof_s`, s (either sign): finite, `|tof_s| <=` [`MAX_TOF_S`];
/// errors name `tof` and carry the seconds.
pub fn check_tof_s(tof_s: f64) -> Result<f64> {
    finite("tof", tof_s)?;
    if tof_s.abs() > MAX_TOF_S {
        return Err(CoreError::InvalidInput { name: "tof", value: tof_s, reason: TOO_LONG });
    }
    Ok(tof_s)
}

/// The seconds of a time of flight given in days at an edge (a CLI flag, a Python argument):
/// positive, finite and at most [`MAX_TOF_DAYS`]; errors name `tof_days` and carry the days.
pub fn tof_s_from_days(tof_days: f64) -> Result<f64> {
    positive("tof_days", tof_days)?;
    let tof_s = tof_days * crate::constants::SECONDS_PER_DAY;
    if !(tof_s <= MAX_TOF_S) {
        return Err(CoreError::InvalidInput { name: "tof_days", value: tof_days, reason: TOO_LONG });
    }
    Ok(tof_s)
}

fn check_span(tof_s: f64) -> Result<f64> {
    check_tof_s(tof_s)
}

/// Propagates an `se-rot` state from 0 to `tof_s` (which may be negative; `|tof_s| <=`
/// [`MAX_TOF_S`]).
pub fn final_state(y0: &[f64; 4], tof_s: f64, tol: &Tolerances) -> Result<([f64; 4], Stats)> {
    tol.validate()?;
    check_span(tof_s)?;
    Ok(moonhop_ode::integrate(SunEarth::new(), 0.0, *y0, tof_s, tol.options())?)
}

/// Propagates a state and its STM (`se-rot`) from 0 to `tof_s` (`|tof_s| <=` [`MAX_TOF_S`]).
pub fn final_state_stm(y0: &[f64; 4], tof_s: f64, tol: &Tolerances) -> Result<([f64; 4], [[f64; 4]; 4], Stats)> {
    tol.validate()?;
    check_span(tof_s)?;
    let (y, stats) =
        moonhop_ode::integrate(SunEarthStm(SunEarth::new()), 0.0, with_identity_stm(y0), tof_s, tol.options_stm())?;
    let (s, m) = split_stm(&y);
    Ok((s, m, stats))
}

/// The end of a propagation from a departure, in `eci`: state, distance to the Moon, accepted
/// steps and (when asked for) the `eci` STM `d final_i / d initial_j`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinalEci {
    /// `(x, y, vx, vy)`, km and km/s.
    pub state: [f64; 4],
    /// Distance to the Moon at the end, km.
    pub miss_km: f64,
    /// Accepted steps.
    pub steps: usize,
    /// The `eci` STM, when asked for.
    pub stm: Option<[[f64; 4]; 4]>,
}

impl FinalEci {
    /// The `eci` form of a `se-rot` final state `y` reached at `tof_s` from `dep`.
    pub fn from_se_rot(dep: &crate::Departure, tof_s: f64, y: &[f64; 4], steps: usize) -> Self {
        let state = se_rot_to_eci(tof_s, y);
        Self { state, miss_km: crate::globe::miss_eci_km(dep.theta0_rad, tof_s, &state), steps, stm: None }
    }
}

/// Propagates `dep` for `tof_s` (with the STM when `stm`) and returns the end in `eci`.
pub fn final_eci(dep: &crate::Departure, tof_s: f64, stm: bool, tol: &Tolerances) -> Result<FinalEci> {
    let y0 = dep.state_se_rot();
    if stm {
        let (y, phi, stats) = final_state_stm(&y0, tof_s, tol)?;
        let stm = Some(crate::frames::stm_se_rot_to_eci(tof_s, &phi));
        Ok(FinalEci { stm, ..FinalEci::from_se_rot(dep, tof_s, &y, stats.accepted) })
    } else {
        let (y, stats) = final_state(&y0, tof_s, tol)?;
        Ok(FinalEci::from_se_rot(dep, tof_s, &y, stats.accepted))
    }
}

fn sample_generic<S: OdeSystem<N>, const N: usize>(
    sys: S,
    y0: [f64; N],
    times_s: &[f64],
    opts: Options<N>,
) -> Result<(Vec<[f64; N]>, Stats)> {
    let Some(&t_end) = times_s.last() else {
        return Ok((Vec::new(), Stats::default()));
    };
    for w in times_s.windows(2) {
        if !(w[1] >= w[0]) {
            return Err(CoreError::InvalidInput { name: "times", value: w[1], reason: "must be sorted ascending" });
        }
    }
    for &t in times_s {
        finite("time", t)?;
        if t < 0.0 {
            return Err(CoreError::InvalidInput { name: "time", value: t, reason: "must be >= 0" });
        }
    }
    check_tof_s(t_end)?;
    let mut st = Dop853::new(sys, 0.0, y0, t_end, opts)?;
    let mut out = Vec::with_capacity(times_s.len());
    let mut k = 0;
    while k < times_s.len() && times_s[k] <= 0.0 {
        out.push(y0);
        k += 1;
    }
    while k < times_s.len() {
        let outcome = st.step()?;
        while k < times_s.len() && (times_s[k] <= st.t() || outcome == StepOutcome::ReachedEnd) {
            out.push(st.dense(times_s[k].min(st.t()))?);
            k += 1;
        }
    }
    Ok((out, st.stats()))
}

/// States at the given times (seconds, ascending, from 0 to [`MAX_TOF_S`]) from dense output.
pub fn sample(y0: &[f64; 4], times_s: &[f64], tol: &Tolerances) -> Result<(Vec<[f64; 4]>, Stats)> {
    tol.validate()?;
    sample_generic(SunEarth::new(), *y0, times_s, tol.options())
}

/// States and STMs at the given times (seconds, ascending, from 0 to [`MAX_TOF_S`]).
pub fn sample_stm(y0: &[f64; 4], times_s: &[f64], tol: &Tolerances) -> Result<(Vec<([f64; 4], [[f64; 4]; 4])>, Stats)> {
    tol.validate()?;
    let (v, stats) = sample_generic(SunEarthStm(SunEarth::new()), with_identity_stm(y0), times_s, tol.options_stm())?;
    Ok((v.iter().map(split_stm).collect(), stats))
}

/// A crossing of the lunar orbit radius `|r| = aM`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Time from departure, s.
    pub t_s: f64,
    /// True when crossing outward (`|r|` increasing).
    pub outward: bool,
    /// Distance to the Moon at the crossing, km.
    pub moon_dist_km: f64,
    /// Angle of the spacecraft minus the Moon's angle, wrapped to (-pi, pi], rad.
    pub phase_err_rad: f64,
}

/// A turning point of `|r|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Apsis {
    /// Time from departure, s.
    pub t_s: f64,
    /// `|r|`, km.
    pub r_km: f64,
    /// True for a perigee, false for an apogee.
    pub perigee: bool,
    /// `se-rot` position, km.
    pub pos_km: [f64; 2],
}

/// A local minimum of the distance to the Moon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Time from departure, s.
    pub t_s: f64,
    /// Distance to the Moon, km.
    pub dist_km: f64,
    /// Signed impact parameter `[(r - rM) x (v - vM)]_z / |v - vM|` (inertial velocities), km.
    pub b_km: f64,
}

/// Why an event propagation stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// The end time was reached.
    End,
    /// A perigee fell below the impact radius (or the integration broke down next to the Earth).
    EarthImpact {
        /// Time of the perigee, s.
        t_s: f64,
        /// Perigee radius, km.
        r_km: f64,
    },
}

/// What to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventConfig {
    /// A perigee below this radius is an Earth impact and ends the propagation, km.
    pub impact_radius_km: f64,
    /// Record local minima of the distance to the Moon.
    pub approaches: bool,
    /// True when the initial state is a departure from the Moon's centre: the departure itself
    /// is neither a crossing nor a closest approach.
    pub starts_at_moon: bool,
}

impl EventConfig {
    /// A departure from the Moon with impacts below 100 km altitude.
    pub fn departure() -> Self {
        Self { impact_radius_km: R_EARTH + 100.0, approaches: true, starts_at_moon: true }
    }
}

/// Everything seen along one propagation.
#[derive(Debug, Clone, PartialEq)]
pub struct EventLog {
    /// Lunar-orbit crossings, in time order.
    pub crossings: Vec<Crossing>,
    /// Perigees and apogees, in time order.
    pub apsides: Vec<Apsis>,
    /// Local minima of the distance to the Moon, in time order.
    pub approaches: Vec<Approach>,
    /// Why the propagation stopped.
    pub stop: Stop,
    /// Time at which it stopped, s.
    pub t_s: f64,
    /// Last `se-rot` state.
    pub state: [f64; 4],
    /// Work counters.
    pub stats: Stats,
}

/// Event root tolerance on time, s (the events are located to better than 1e-6 s).
pub const EVENT_TIME_TOL_S: f64 = 1e-8;

#[inline]
fn rdot(s: &[f64; 4]) -> f64 {
    s[0] * s[2] + s[1] * s[3]
}

#[inline]
fn g_orbit(s: &[f64; 4]) -> f64 {
    (s[0] * s[0] + s[1] * s[1]) - A_MOON * A_MOON
}

#[inline]
fn moon_rate(theta0: f64, t: f64, s: &[f64; 4]) -> f64 {
    let m = moon_se_rot(theta0, t);
    (s[0] - m[0]) * (s[2] - m[2]) + (s[1] - m[1]) * (s[3] - m[3])
}

fn sgn(v: f64, prev: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        prev
    }
}

fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if r == -std::f64::consts::PI { std::f64::consts::PI } else { r }
}

/// The signed impact parameter and distance of an `se-rot` state relative to the Moon.
pub fn impact_parameter(theta0: f64, t_s: f64, s: &[f64; 4]) -> (f64, f64) {
    let e = se_rot_to_eci(t_s, s);
    let m = moon_eci(theta0, t_s);
    let (dx, dy, dvx, dvy) = (e[0] - m[0], e[1] - m[1], e[2] - m[2], e[3] - m[3]);
    let v = dvx.hypot(dvy);
    ((dx * dvy - dy * dvx) / v, dx.hypot(dy))
}

/// The events of one propagation, found step by step: the one home of the event rules, fed by
/// the scalar stepper ([`propagate_events`]) and by the batched one
/// ([`crate::batch::propagate_events_many`]).
pub(crate) struct Tracker {
    theta0_rad: f64,
    cfg: EventConfig,
    s_h: f64,
    s_g: f64,
    s_m: f64,
    pub(crate) log: EventLog,
}

impl Tracker {
    pub(crate) fn new(y0: &[f64; 4], theta0_rad: f64, cfg: &EventConfig) -> Self {
        let sys = SunEarth::new();
        let h0 = rdot(y0);
        let (s_h, s_g, s_m);
        if cfg.starts_at_moon {
            // |r| leaves aM in the direction of the radial velocity; if tangential, of r . a + v^2.
            let a = sys.acceleration(y0);
            let second = y0[0] * a[0] + y0[1] * a[1] + y0[2] * y0[2] + y0[3] * y0[3];
            s_h = sgn(h0, sgn(second, 1.0));
            s_g = s_h;
            s_m = 1.0;
        } else {
            s_h = sgn(h0, 1.0);
            s_g = sgn(g_orbit(y0), 1.0);
            s_m = sgn(moon_rate(theta0_rad, 0.0, y0), 1.0);
        }
        let log = EventLog {
            crossings: Vec::new(),
            apsides: Vec::new(),
            approaches: Vec::new(),
            stop: Stop::End,
            t_s: 0.0,
            state: *y0,
            stats: Stats::default(),
        };
        Self { theta0_rad, cfg: *cfg, s_h, s_g, s_m, log }
    }

    /// Records the events of the accepted step from `(t0, y0)` to `(t1, y1)` (physical times,
    /// `se-rot` states), taken in the independent variable `a` from `a0` to `a1` (the time
    /// itself, or a regularised time); `dense(a)` interpolates inside the step and returns the
    /// physical time and state there. Returns true when the step ends in an Earth impact (the
    /// log is then final).
    pub(crate) fn step<E>(
        &mut self,
        (a0, t0, y0): (f64, f64, &[f64; 4]),
        (a1, t1, y1): (f64, f64, &[f64; 4]),
        mut dense: impl FnMut(f64) -> std::result::Result<(f64, [f64; 4]), E>,
    ) -> std::result::Result<bool, E> {
        let xtol = EVENT_TIME_TOL_S;
        let theta0_rad = self.theta0_rad;
        let log = &mut self.log;
        let (s_h, s_g) = (self.s_h, self.s_g);
        // Apsides.
        let mut cuts: [(f64, f64); 3] = [(a0, s_g), (0.0, 0.0), (0.0, 0.0)];
        let mut ncut = 1;
        let h1 = rdot(y1);
        let s_h1 = sgn(h1, s_h);
        let mut impact: Option<(f64, f64, f64)> = None;
        if s_h1 != s_h {
            let h_a = rdot(y0);
            let aa = brent(|a| dense(a).map(|(_, s)| rdot(&s)), a0, a1, if h_a == 0.0 { s_h * 1e-300 } else { h_a }, h1, xtol)?;
            let (ta, sa) = dense(aa)?;
            let r = sa[0].hypot(sa[1]);
            let perigee = s_h < 0.0;
            log.apsides.push(Apsis { t_s: ta, r_km: r, perigee, pos_km: [sa[0], sa[1]] });
            cuts[ncut] = (aa, sgn(g_orbit(&sa), s_g));
            ncut += 1;
            if perigee && r < self.cfg.impact_radius_km {
                impact = Some((aa, ta, r));
            }
        }
        self.s_h = s_h1;
        let s_g1 = sgn(g_orbit(y1), cuts[ncut - 1].1);
        cuts[ncut] = (a1, s_g1);
        ncut += 1;

        // Crossings on each monotone piece.
        for w in 0..ncut - 1 {
            let (aa, sa) = cuts[w];
            let (ab, sb) = cuts[w + 1];
            if sa != sb {
                let ga = sa * 1e-300;
                let gb = if w + 1 == ncut - 1 { g_orbit(y1) } else { sb * 1e-300 };
                let gb = if gb == 0.0 { sb * 1e-300 } else { gb };
                let ac = brent(|a| dense(a).map(|(_, s)| g_orbit(&s)), aa, ab, ga, gb, xtol)?;
                let (tc, sc) = dense(ac)?;
                let m = moon_se_rot(theta0_rad, tc);
                let dist = (sc[0] - m[0]).hypot(sc[1] - m[1]);
                let phase = wrap_pi(sc[1].atan2(sc[0]) - m[1].atan2(m[0]));
                log.crossings.push(Crossing { t_s: tc, outward: sb > 0.0, moon_dist_km: dist, phase_err_rad: phase });
            }
        }
        self.s_g = s_g1;

        // Closest approaches to the Moon.
        if self.cfg.approaches {
            let m1 = moon_rate(theta0_rad, t1, y1);
            let s_m1 = sgn(m1, self.s_m);
            if self.s_m < 0.0 && s_m1 > 0.0 {
                let m0 = moon_rate(theta0_rad, t0, y0);
                let m0 = if m0 < 0.0 { m0 } else { -1e-300 };
                let am = brent(|a| dense(a).map(|(t, s)| moon_rate(theta0_rad, t, &s)), a0, a1, m0, m1, xtol)?;
                let (tm, sm) = dense(am)?;
                let (b, dist) = impact_parameter(theta0_rad, tm, &sm);
                log.approaches.push(Approach { t_s: tm, dist_km: dist, b_km: b });
            }
            self.s_m = s_m1;
        }

        if let Some((ai, ti, r)) = impact {
            log.crossings.retain(|c| c.t_s <= ti);
            log.approaches.retain(|c| c.t_s <= ti);
            log.stop = Stop::EarthImpact { t_s: ti, r_km: r };
            log.t_s = ti;
            log.state = dense(ai)?.1;
            return Ok(true);
        }
        log.t_s = t1;
        log.state = *y1;
        Ok(false)
    }

    /// The integration broke down at the last accepted state (`log.state`): an Earth impact
    /// when that state is next to the Earth (returns true), else a failure.
    pub(crate) fn broke_down(&mut self) -> bool {
        let s = self.log.state;
        let r = s[0].hypot(s[1]);
        if r < 2.0 * self.cfg.impact_radius_km.max(R_EARTH) {
            self.log.stop = Stop::EarthImpact { t_s: self.log.t_s, r_km: r };
            return true;
        }
        false
    }
}

/// Propagates `y0` (`se-rot`) from 0 to `t_end_s` (> 0, at most [`MAX_TOF_S`]), recording
/// crossings of `|r| = aM`, apsides, closest approaches to the Moon (`theta0_rad` places it) and
/// Earth impacts.
///
/// Within each step the apsis function `r . v` is checked for a sign change first; the crossing
/// function `|r|^2 - aM^2` is then checked on each monotone piece between apsides, so that two
/// crossings ~0.25 d apart around an apsis near `aM` (SPEC §7) are both found.
pub fn propagate_events(
    y0: &[f64; 4],
    theta0_rad: f64,
    t_end_s: f64,
    tol: &Tolerances,
    cfg: &EventConfig,
) -> Result<EventLog> {
    tol.validate()?;
    positive("t_end", t_end_s)?;
    check_tof_s(t_end_s)?;
    let sys = SunEarth::new();
    let mut st = Dop853::new(sys, 0.0, *y0, t_end_s, tol.options())?;
    let mut tr = Tracker::new(y0, theta0_rad, cfg);
    loop {
        let outcome = match st.step() {
            Ok(o) => o,
            Err(e @ (OdeError::StepSizeTooSmall { .. } | OdeError::NonFiniteState { .. })) => {
                tr.log.t_s = st.t();
                tr.log.state = *st.y();
                if tr.broke_down() {
                    tr.log.stats = st.stats();
                    return Ok(tr.log);
                }
                return Err(e.into());
            }
            Err(e) => return Err(e.into()),
        };
        let (t0, t1) = (st.t_prev(), st.t());
        let (y0, y1) = (*st.y_prev(), *st.y());
        let impact = tr.step((t0, t0, &y0), (t1, t1, &y1), |t| st.dense(t).map(|y| (t, y)))?;
        if impact || outcome == StepOutcome::ReachedEnd {
            tr.log.stats = st.stats();
            return Ok(tr.log);
        }
    }
}
