//! A thrust flight followed from a release (SPEC §10): the segments of [`crate::thrust`] flown
//! in short pieces so that the trajectory is sampled, the engine's arcs between its shadow
//! switches are listed, and every close approach to the Moon is located.
//!
//! **Pieces.** The flight is [`fly_segments`] over pieces of the step of [`Sampling`] (a
//! fraction of the local time scale about the Earth and the Moon, at most an hour), each piece
//! flown from the previous piece's end; a piece's end is a sample. Restarting the integrator at
//! each piece changes the end state by far less than its tolerances (the re-flight of the same
//! segments in one go ends within metres after months, `val_pieces_fly_as_one_flight`).
//!
//! **Approaches.** A local minimum of the distance to the Moon is where the radial rate
//! `(r - rM) . (v - vM)` changes from negative to positive within a piece; it is located by
//! bisection on re-flights of the piece to [`APPROACH_TOL_S`]. Each is reported with its
//! osculating selenocentric eccentricity (the bodies' GM of the Moon) and v-infinity (NaN when
//! bound). The flight stops at the first sample inside the Moon or the Earth (an impact; the
//! Moon's is reported as an approach at that sample).
//!
//! **Arcs as flown.** A segment is split at every shadow switch of a solar-electric engine:
//! each [`FlownArc`] says whether the engine thrust over it, and in which direction (ICRF, at
//! the arc's start: a velocity frame's direction turns with the state).
//!
//! [`fly_release`] is the whole of it for a [`Release`] among DE421's bodies with the Sun moved
//! along its apparent orbit ([`SunMoved`]; a step of 0 is DE421's Sun), with the samples'
//! positions in the Sun–Earth rotating frame of that Sun, the Sun's gradient acceleration and
//! the thrust acceleration at each sample (Horyu-VI's trajectory paper, its Figs. 4 and 5).

use crate::bodies::Bodies;
use crate::ephemeris::{Ephemeris, State, Vec3, dot, norm, sub};
use crate::error::Result;
use crate::orientation::{eccentricity_vector, se_rot_axes_of};
use crate::propagate::Force;
use crate::release::{Release, invalid};
use crate::sampling::Sampling;
use crate::shadow::Occulter;
use crate::sun_moved::{SunMoved, theta_sm_deg};
use crate::thrust::{Flight, FlightStatus, STATE_LEN, Segment, Settings, ShadowCrossing, Spacecraft, ThrustFrame, check_flight, fly_segments};
use crate::time::TdbSeconds;
use moonhop_core::constants::{R_EARTH, R_MOON, SECONDS_PER_DAY, moon_soi_km};

/// Location tolerance of a close approach to the Moon, s.
pub const APPROACH_TOL_S: f64 = 1e-3;
/// Longest flight [`fly_release`] follows, days.
pub const MAX_DAYS: f64 = 1000.0;
/// Half-step of the central difference that gives the moved Sun's velocity for the rotating
/// frame, s.
const SUN_VELOCITY_STEP_S: f64 = 60.0;

/// A close approach to the Moon: a local minimum of the distance to it, or the first sample
/// inside it (an impact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Time, s on the clock of the bodies.
    pub t_s: f64,
    /// The geocentric state there: r (km), v (km/s), m (kg).
    pub y: [f64; STATE_LEN],
    /// Distance to the Moon's centre, km, and altitude above its mean radius `R_MOON`, km.
    pub distance_km: f64,
    pub alt_km: f64,
    /// Osculating selenocentric eccentricity.
    pub ecc: f64,
    /// Osculating v-infinity, km/s (NaN when bound to the Moon).
    pub vinf_kms: f64,
    /// Inside the Moon: the flight stopped here.
    pub impact: bool,
    /// Inside the Moon's sphere of influence (`moonhop_core::constants::moon_soi_km`).
    pub inside_soi: bool,
}

/// Which body a flight ended inside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Impact {
    Earth,
    Moon,
}

/// A stretch of one segment with the engine in one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlownArc {
    /// Index of the segment.
    pub segment: usize,
    /// Start and end, s on the clock of the bodies.
    pub t0_s: f64,
    pub t1_s: f64,
    /// The engine thrust over it (a thrust segment in sunlight, or any thrust segment of an
    /// engine that is not solar-electric).
    pub thrusting: bool,
    /// The shadow that kept a thrust segment's engine off here, if any.
    pub shadow: Option<Occulter>,
    /// The segment's throttle `|u|` (0 for a coast).
    pub throttle: f64,
    /// The segment's thrust direction in ICRF at the arc's start, a unit vector (zero for a
    /// coast).
    pub direction_icrf: Vec3,
    pub frame: ThrustFrame,
}

/// A sample of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s on the clock of the bodies, and the state: r (km), v (km/s), m (kg).
    pub t_s: f64,
    pub y: [f64; STATE_LEN],
    /// Index of the segment flown (the next one at a boundary: the last for the end).
    pub segment: usize,
    /// The engine thrusts there.
    pub thrusting: bool,
}

/// A followed flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Samples from the start to the end, in time order.
    pub samples: Vec<Sample>,
    pub arcs: Vec<FlownArc>,
    pub approaches: Vec<Approach>,
    /// The whole flight: its end (the last segment's, the propellant's end or an impact), status,
    /// shadow crossings (with their segments) and burn time.
    pub flight: Flight,
    /// Set when the flight stopped inside a body.
    pub impact: Option<Impact>,
}

/// The selenocentric state of `y` at `t_s`, and the Moon's state.
fn relative<B: Bodies>(b: &B, t_s: f64, y: &[f64; STATE_LEN]) -> (Vec3, Vec3, State) {
    let m = b.geometry(t_s).moon;
    (sub([y[0], y[1], y[2]], m.r_km), sub([y[3], y[4], y[5]], m.v_kms), m)
}

fn approach<B: Bodies>(b: &B, t_s: f64, y: &[f64; STATE_LEN], impact: bool) -> Approach {
    let mu = b.gm().moon;
    let (rho, u, _) = relative(b, t_s, y);
    let d = norm(rho);
    let energy2 = dot(u, u) - 2.0 * mu / d;
    let ecc = norm(eccentricity_vector(rho, u, mu));
    let vinf_kms = if energy2 > 0.0 { energy2.sqrt() } else { f64::NAN };
    Approach { t_s, y: *y, distance_km: d, alt_km: d - R_MOON, ecc, vinf_kms, impact, inside_soi: d < moon_soi_km() }
}

/// The unit ICRF direction of `segment` at the state `y` at `t_s` (zero for a coast).
fn direction<B: Bodies>(b: &B, segment: &Segment, t_s: f64, y: &[f64; STATE_LEN]) -> Vec3 {
    let throttle = segment.throttle();
    if throttle == 0.0 {
        return [0.0; 3];
    }
    let moon = b.geometry(t_s).moon;
    let d = segment.frame.to_icrf(segment.u, [y[0], y[1], y[2]], [y[3], y[4], y[5]], &moon);
    let n = norm(d);
    d.map(|x| x / n)
}

/// Flies `segments` from `y0` at time 0 of `force.bodies` (which must cover the flight) in
/// pieces, sampling it, splitting its segments at the shadow switches and locating its close
/// approaches to the Moon (see the module's notes).
pub fn track<B: Bodies>(force: &Force<'_, B>, spacecraft: &Spacecraft, y0: [f64; STATE_LEN], segments: &[Segment], set: &Settings, sampling: &Sampling) -> Result<Track> {
    check_flight(spacecraft, 0.0, &y0, segments, set)?;
    sampling.validate()?;
    let b = force.bodies;
    let radial = |t: f64, y: &[f64; STATE_LEN]| {
        let (rho, u, _) = relative(b, t, y);
        dot(rho, u)
    };
    let lit_at = |t: f64, y: &[f64; STATE_LEN]| crate::thrust::lit_at(force, spacecraft, t, y);
    let mut flight = Flight { t_s: 0.0, y: y0, status: FlightStatus::Completed, shadows: Vec::new(), burn_s: 0.0 };
    let mut out = Track { samples: Vec::new(), arcs: Vec::new(), approaches: Vec::new(), flight: flight.clone(), impact: None };
    let (mut t, mut y) = (0.0, y0);
    let mut lit = lit_at(t, &y);
    let on = |seg: &Segment, lit: bool| seg.throttle() > 0.0 && lit;
    out.samples.push(Sample { t_s: t, y, segment: 0, thrusting: segments.first().is_some_and(|s| on(s, lit)) });
    'segments: for (k, seg) in segments.iter().enumerate() {
        let t_end = t + seg.duration_s;
        let open = |t: f64, y: &[f64; STATE_LEN], lit: bool, shadow: Option<Occulter>| FlownArc {
            segment: k,
            t0_s: t,
            t1_s: t,
            thrusting: on(seg, lit),
            shadow: if seg.throttle() > 0.0 && !lit { shadow } else { None },
            throttle: seg.throttle(),
            direction_icrf: direction(b, seg, t, y),
            frame: seg.frame,
        };
        let shadow_now = |t: f64, y: &[f64; STATE_LEN]| crate::shadow::sunlit_margin_both_rad([y[0], y[1], y[2]], b.sun_km(t), b.moon_km(t)).1;
        let mut arc = open(t, &y, lit, (!lit).then(|| shadow_now(t, &y)));
        while t < t_end {
            let h = sampling.step_s(force, t, &[y[0], y[1], y[2], y[3], y[4], y[5]]).min(t_end - t);
            let piece = |s: f64| fly_segments(force, spacecraft, t, y, &[Segment { duration_s: s, ..*seg }], set);
            let f = piece(h)?;
            flight.burn_s += f.burn_s;
            for c in &f.shadows {
                flight.shadows.push(ShadowCrossing { segment: k, ..*c });
                arc.t1_s = c.t_s;
                out.arcs.push(arc);
                lit = !c.entering;
                arc = open(c.t_s, &y, lit, Some(c.body));
                // NOTE: the direction at a switch inside a piece is taken at the piece's start
                // state; only a velocity frame's direction, which turns slowly, is affected.
            }
            let end = FlightStatus::PropellantExhausted { segment: k };
            if f.status != FlightStatus::Completed {
                (t, y) = (f.t_s, f.y);
                flight.status = end;
                arc.t1_s = t;
                out.arcs.push(arc);
                out.samples.push(Sample { t_s: t, y, segment: k, thrusting: false });
                break 'segments;
            }
            let (rho1, _, _) = relative(b, f.t_s, &f.y);
            let inside_moon = norm(rho1) < R_MOON;
            let inside_earth = norm([f.y[0], f.y[1], f.y[2]]) < R_EARTH;
            if !inside_moon && radial(t, &y) < 0.0 && radial(f.t_s, &f.y) >= 0.0 {
                let (mut lo, mut hi) = (0.0, h);
                while hi - lo > APPROACH_TOL_S {
                    let mid = 0.5 * (lo + hi);
                    let g = piece(mid)?;
                    if radial(g.t_s, &g.y) < 0.0 { lo = mid } else { hi = mid }
                }
                let g = piece(hi)?;
                out.approaches.push(approach(b, g.t_s, &g.y, false));
            }
            (t, y) = (f.t_s, f.y);
            if inside_moon || inside_earth {
                if inside_moon {
                    out.approaches.push(approach(b, t, &y, true));
                }
                out.impact = Some(if inside_moon { Impact::Moon } else { Impact::Earth });
                arc.t1_s = t;
                out.arcs.push(arc);
                out.samples.push(Sample { t_s: t, y, segment: k, thrusting: on(seg, lit) });
                break 'segments;
            }
            let next = if t >= t_end { segments.get(k + 1).map_or((k, seg), |s| (k + 1, s)) } else { (k, seg) };
            out.samples.push(Sample { t_s: t, y, segment: next.0, thrusting: on(next.1, lit) });
        }
        arc.t1_s = t;
        out.arcs.push(arc);
    }
    flight.t_s = t;
    flight.y = y;
    out.flight = flight;
    Ok(out)
}

/// A sample of [`fly_release`]: the [`Sample`], its epoch, its position in the Sun–Earth
/// rotating frame of the flight's Sun, and the accelerations of Horyu-VI's Fig. 5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReleaseSample {
    pub sample: Sample,
    pub tdb_s: TdbSeconds,
    /// Position in the Sun–Earth rotating frame ([`se_rot_axes_of`] of the flight's Sun), km.
    pub r_se_rot_km: Vec3,
    /// Norm of the thrust acceleration there (0 when the engine is off), km/s^2.
    pub thrust_kms2: f64,
    /// Norm of the Sun's gradient acceleration there ([`Force::sun_gradient_kms2`]), km/s^2.
    pub sun_gradient_kms2: f64,
}

/// A release flown with thrust segments ([`fly_release`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ReleaseFlight {
    pub release: Release,
    /// The step of true anomaly the Sun was moved by, deg, and the Sun–Earth–Moon angle at the
    /// release with it ([`theta_sm_deg`]).
    pub sun_shift_deg: f64,
    pub theta_sm0_deg: f64,
    pub track: Track,
    pub samples: Vec<ReleaseSample>,
}

/// Flies `segments` from `release` with `spacecraft` (the mass at release its wet mass) in
/// DE421 with the Moon's gravity, the Sun moved by `sun_shift_deg` of true anomaly along its
/// apparent orbit (0: DE421's own), through [`track`]. Errors (one line): a bad spacecraft,
/// segment or setting; a release inside the Earth or the Moon or outside the kernel's dates
/// ([`Release::check`]); a flight longer than [`MAX_DAYS`] or past the kernel's last date.
pub fn fly_release(
    eph: &Ephemeris,
    spacecraft: &Spacecraft,
    release: &Release,
    segments: &[Segment],
    sun_shift_deg: f64,
    set: &Settings,
    sampling: &Sampling,
) -> Result<ReleaseFlight> {
    spacecraft.validate()?;
    let release = Release::from_state(release.tdb_s, release.r_km, release.v_kms)?;
    release.check(eph)?;
    segments.iter().try_for_each(Segment::validate)?;
    let days = segments.iter().map(|s| s.duration_s).sum::<f64>() / SECONDS_PER_DAY;
    if !(days <= MAX_DAYS) {
        return Err(invalid("segments", format!("{days} d in all"), "must last at most 1000 d"));
    }
    let bodies = SunMoved::shifted(eph, release.tdb_s, days + 1.0, sun_shift_deg)?;
    let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
    let s = release.state();
    let y0 = [s[0], s[1], s[2], s[3], s[4], s[5], spacecraft.wet_mass_kg];
    let track = track(&force, spacecraft, y0, segments, set, sampling)?;
    let samples = track
        .samples
        .iter()
        .map(|p| {
            let r = [p.y[0], p.y[1], p.y[2]];
            let (h, t) = (SUN_VELOCITY_STEP_S, p.t_s.max(SUN_VELOCITY_STEP_S));
            let vs = sub(bodies.sun_km(t + h), bodies.sun_km(t - h)).map(|x| x / (2.0 * h));
            let axes = se_rot_axes_of(bodies.sun_km(p.t_s), vs);
            let throttle = if p.thrusting { segments[p.segment].throttle() } else { 0.0 };
            ReleaseSample {
                sample: *p,
                tdb_s: release.tdb_s + p.t_s,
                r_se_rot_km: axes.map(|a| dot(a, r)),
                thrust_kms2: spacecraft.thrust_acceleration_kms2(throttle, p.y[6]),
                sun_gradient_kms2: norm(force.sun_gradient_kms2(p.t_s, r)),
            }
        })
        .collect();
    Ok(ReleaseFlight { release, sun_shift_deg, theta_sm0_deg: theta_sm_deg(&bodies.geometry(0.0)), track, samples })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arc_table::{HORYU_VI_TABLE_1, parse, to_segments};
        use crate::leg::tests_kernel as kernel;
    use crate::release::{Elements, MU_EARTH_HORYU_KM3_S2};
    use crate::time::parse_tdb_seconds;

    fn horyu_release() -> Release {
        let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
        let el = Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 };
        Release::from_elements(t0, &el, MU_EARTH_HORYU_KM3_S2).unwrap()
    }

    /// Tolerated difference between the pieces and one flight of the same segments, km and kg.
    const PIECES_POS_KM: f64 = 1e-2;
    const PIECES_MASS_KG: f64 = 1e-9;

    /// Horyu-VI's Table 1 with the Sun moved by -30 deg (a flyby, 81.5 d) and the reference
    /// arcs of the thrust tests (through the shadows) followed in pieces end where one flight
    /// of the same segments ends, with the same shadow crossings and burn time; the arcs as
    /// flown tile the flight, thrusting exactly outside the crossings.
    #[test]
    fn val_pieces_fly_as_one_flight() {
        let eph = kernel();
        let rel = horyu_release();
        let segs = to_segments(&parse(HORYU_VI_TABLE_1).unwrap()).unwrap();
        let bodies = SunMoved::new(&eph, rel.tdb_s, 90.0, -30.0).unwrap();
        let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
        let sc = Spacecraft::HORYU_VI;
        let s = rel.state();
        let y0 = [s[0], s[1], s[2], s[3], s[4], s[5], sc.wet_mass_kg];
        check_pieces(&force, &sc, y0, &segs);
        // The reference arcs of the thrust tests, through the Earth's and the Moon's shadows.
        let mut crossings = 0;
        for case in crate::thrust::tests::reference_cases() {
            let span_s: f64 = case.segments.iter().map(|s| s.duration_s).sum();
            let bodies = crate::bodies::RealBodies::new(&eph, case.t0_tdb_s, span_s / 86_400.0 + 1.0).unwrap();
            let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
            crossings += check_pieces(&force, &case.spacecraft, case.y0, &case.segments);
        }
        assert!(crossings >= 8, "{crossings}");
    }

    /// Checks the pieces against one flight; returns the number of shadow crossings.
    fn check_pieces<B: Bodies>(force: &Force<'_, B>, sc: &Spacecraft, y0: [f64; STATE_LEN], segs: &[Segment]) -> usize {
        let set = Settings::default();
        let tr = track(force, sc, y0, segs, &set, &Sampling::default()).unwrap();
        let one = fly_segments(force, sc, 0.0, y0, segs, &set).unwrap();
        let dr = norm(sub([tr.flight.y[0], tr.flight.y[1], tr.flight.y[2]], [one.y[0], one.y[1], one.y[2]]));
        let dm = (tr.flight.y[6] - one.y[6]).abs();
        eprintln!("pieces vs one flight: {dr:.3e} km, {dm:.3e} kg, {} samples, {} crossings", tr.samples.len(), one.shadows.len());
        assert!(dr < PIECES_POS_KM && dm < PIECES_MASS_KG, "{dr} km {dm} kg");
        assert_eq!(tr.flight.t_s, one.t_s);
        assert_eq!(tr.flight.shadows.len(), one.shadows.len());
        for (a, b) in tr.flight.shadows.iter().zip(&one.shadows) {
            assert!((a.t_s - b.t_s).abs() < 1e-3 && a.segment == b.segment && a.entering == b.entering && a.body == b.body, "{a:?} vs {b:?}");
        }
        assert!((tr.flight.burn_s - one.burn_s).abs() < 1e-3);
        assert_eq!(tr.arcs.first().unwrap().t0_s, 0.0);
        assert_eq!(tr.arcs.last().unwrap().t1_s, one.t_s);
        assert!(tr.arcs.windows(2).all(|w| w[0].t1_s == w[1].t0_s));
        let burn: f64 = tr.arcs.iter().filter(|a| a.thrusting).map(|a| a.t1_s - a.t0_s).sum();
        assert!((burn - one.burn_s).abs() < 1e-3, "{burn} vs {}", one.burn_s);
        assert_eq!(tr.arcs.len(), segs.len() + one.shadows.len());
        assert!(tr.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
        one.shadows.len()
    }

    /// The first close approach of Horyu-VI's coasting release with the Sun moved by -30 deg
    /// is the periapsis `release::first_periapsis_with` finds among the same bodies (its own
    /// event search: Brent on the dense output of one flight), and the distance a second
    /// before and after it is larger.
    #[test]
    fn val_first_approach_is_the_first_periapsis() {
        let eph = kernel();
        let rel = horyu_release();
        let bodies = SunMoved::new(&eph, rel.tdb_s, 60.0, -30.0).unwrap();
        let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
        let sc = Spacecraft::HORYU_VI;
        let s = rel.state();
        let y0 = [s[0], s[1], s[2], s[3], s[4], s[5], sc.wet_mass_kg];
        let set = Settings::default();
        let tr = track(&force, &sc, y0, &[Segment::coast(6.0 * 86_400.0)], &set, &Sampling::default()).unwrap();
        let want = crate::release::first_periapsis_with(&eph, &bodies, &rel, &crate::release::Settings::default()).unwrap();
        let a = tr.approaches[0];
        eprintln!("approach {:.6} s {:.6} km e {:.6}; first_periapsis {:.6} s {:.6} km e {:.6}", a.t_s, a.alt_km, a.ecc, want.since_release_s, want.alt_km, want.ecc);
        assert!(!a.impact && tr.impact.is_none());
        assert!((a.t_s - want.since_release_s).abs() < 2.0 * APPROACH_TOL_S, "{} vs {}", a.t_s, want.since_release_s);
        assert!((a.alt_km - want.alt_km).abs() < 1e-3 && (a.ecc - want.ecc).abs() < 1e-6 && (a.vinf_kms - want.vinf_kms).abs() < 1e-6);
        let dist = |t: f64| {
            let f = fly_segments(&force, &sc, 0.0, y0, &[Segment::coast(t)], &set).unwrap();
            norm(relative(&bodies, f.t_s, &f.y).0)
        };
        assert!(dist(a.t_s - 1.0) > a.distance_km && dist(a.t_s + 1.0) > a.distance_km);
    }

    /// Bad input is a one-line error naming it: the release inside the Earth, outside the
    /// kernel's dates, a spacecraft, a segment, a non-finite shift.
    #[test]
    fn bad_input_is_one_line() {
        let eph = kernel();
        let rel = horyu_release();
        let seg = [Segment::coast(86_400.0)];
        let (sc, set, smp) = (Spacecraft::HORYU_VI, Settings::default(), Sampling::default());
        let inside = Release { r_km: [6000.0, 0.0, 0.0], ..rel };
        let old = Release { tdb_s: -4.0e9, ..rel };
        for (r, s, sg, shift, needle) in [
            (inside, sc, &seg[..], 0.0, "inside the Earth"),
            (old, sc, &seg[..], 0.0, "outside the ephemeris kernel's range"),
            (rel, Spacecraft { thrust_n: -1.0, ..sc }, &seg[..], 0.0, "thrust_n"),
            (rel, Spacecraft { propellant_kg: 25.0, ..sc }, &seg[..], 0.0, "propellant_kg"),
            (rel, sc, &[Segment { duration_s: -1.0, ..seg[0] }][..], 0.0, "duration_s"),
            (rel, sc, &seg[..], f64::NAN, "sun_shift_deg"),
            (rel, sc, &seg[..], 1e308, "invalid sun_shift_deg = 1e308: is too large"),
        ] {
            let m = fly_release(&eph, &s, &r, sg, shift, &set, &smp).unwrap_err().to_string();
            assert!(m.contains(needle) && !m.contains('\n'), "{m}");
        }
    }
}
