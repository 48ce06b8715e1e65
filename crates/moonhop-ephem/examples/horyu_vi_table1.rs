//! Horyu-VI's printed design flown as printed: the release of the paper's Eq. (1) at
//! 2017-12-15 14:56:42.2 TDB, the Table 1 arcs (theta_sm0 = -5.78 deg: the Sun moved by -30 deg
//! of true anomaly) in DE421 with the Moon's gravity, the Horyu-VI spacecraft with its engine
//! off in shadow. Prints theta_sm0 in DE421 beside the paper's (and for the 36 configurations
//! of a turn), the release's ballistic first lunar periapsis with the Sun moved and unmoved,
//! and every local minimum of the distance to the Moon of the Table 1 flight (and of 10 days of
//! coast after it) with the end state, beside the paper's 81.5 d, 0.43 kg, e = 0.93,
//! h_p = 200 km. The arcs are a guess to re-target, not an answer: DE421 is
//! not the paper's ephemeris and the table is rounded.
//!
//!     MOONHOP_EPHEMERIS=.../de421.bsp cargo run --release -p moonhop-ephem --example horyu_vi_table1

use moonhop_core::constants::{R_MOON, moon_soi_km};
use moonhop_ephem::bodies::{Bodies, RealBodies};
use moonhop_ephem::ephemeris::Vec3;
use moonhop_ephem::orientation::eccentricity_vector;
use moonhop_ephem::propagate::Force;
use moonhop_ephem::release::{self, Elements, MU_EARTH_HORYU_KM3_S2, Release, first_periapsis, first_periapsis_with};
use moonhop_ephem::sun_moved::{SunMoved, theta_sm0_deg};
use moonhop_ephem::thrust::{FlightStatus, Segment, Settings, Spacecraft, fly_segments};
use moonhop_ephem::time::{from_tdb_seconds, parse_tdb_seconds, to_utc_string};
use moonhop_ephem::{Ephemeris, arc_table};

const DAY_S: f64 = 86_400.0;
/// Days of coast flown after the last arc, to see the approach that follows it.
const COAST_AFTER_DAYS: f64 = 10.0;

fn utc(tdb_s: f64) -> String {
    to_utc_string(from_tdb_seconds(tdb_s))
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A lunar periapsis (or the surface crossing of an impact) of a flight.
struct Approach {
    t_s: f64,
    d_km: f64,
    ecc: f64,
    vinf_kms: f64,
    impact: bool,
}

/// The flight's end and what it met.
struct Tracked {
    approaches: Vec<Approach>,
    /// Time, state at the end of the last arc (before the coast after it).
    t_f_s: f64,
    y_f: [f64; 7],
    burn_s: f64,
    switches: usize,
    exhausted: bool,
}

/// The selenocentric state of `y` at `t_s`.
fn rel<B: Bodies>(b: &B, t_s: f64, y: &[f64; 7]) -> (Vec3, Vec3) {
    let m = b.geometry(t_s).moon;
    (sub([y[0], y[1], y[2]], m.r_km), sub([y[3], y[4], y[5]], m.v_kms))
}

fn approach<B: Bodies>(b: &B, t_s: f64, y: &[f64; 7], impact: bool) -> Approach {
    let mu = b.gm().moon;
    let (rho, u) = rel(b, t_s, y);
    let d = dot(rho, rho).sqrt();
    let e = eccentricity_vector(rho, u, mu);
    let energy2 = dot(u, u) - 2.0 * mu / d;
    Approach { t_s, d_km: d, ecc: dot(e, e).sqrt(), vinf_kms: if energy2 > 0.0 { energy2.sqrt() } else { f64::NAN }, impact }
}

/// Flies `segments` then a coast, in pieces short near the Moon (2 % of the distance at the
/// relative speed, 30 s to 1 h), and locates every local minimum of the distance to the Moon
/// (the radial rate from - to +, bisected on re-flights of the piece to 1 ms); stops at the
/// first sample inside the Moon.
fn track<B: Bodies>(force: &Force<'_, B>, sc: &Spacecraft, y0: [f64; 7], segments: &[Segment], set: &Settings) -> Tracked {
    let b = force.bodies;
    let radial = |t: f64, y: &[f64; 7]| {
        let (rho, u) = rel(b, t, y);
        dot(rho, u)
    };
    let mut all: Vec<Segment> = segments.to_vec();
    all.push(Segment::coast(COAST_AFTER_DAYS * DAY_S));
    let n_arcs = segments.len();
    let mut out = Tracked { approaches: Vec::new(), t_f_s: 0.0, y_f: y0, burn_s: 0.0, switches: 0, exhausted: false };
    let (mut t, mut y) = (0.0, y0);
    for (k, seg) in all.iter().enumerate() {
        if k == n_arcs {
            (out.t_f_s, out.y_f) = (t, y);
        }
        let t_end = t + seg.duration_s;
        while t < t_end {
            let (rho, u) = rel(b, t, &y);
            let h = (0.02 * dot(rho, rho).sqrt() / dot(u, u).sqrt()).clamp(30.0, 3600.0).min(t_end - t);
            let piece = |s: f64| fly_segments(force, sc, t, y, &[Segment { duration_s: s, ..*seg }], set).unwrap();
            let f = piece(h);
            out.burn_s += f.burn_s;
            out.switches += f.shadows.len();
            if f.status != FlightStatus::Completed {
                out.exhausted = true;
                (out.t_f_s, out.y_f) = (f.t_s, f.y);
                return out;
            }
            let (rho1, _) = rel(b, f.t_s, &f.y);
            if dot(rho1, rho1).sqrt() < R_MOON {
                out.approaches.push(approach(b, f.t_s, &f.y, true));
                if k < n_arcs {
                    (out.t_f_s, out.y_f) = (f.t_s, f.y);
                }
                return out;
            }
            if radial(t, &y) < 0.0 && radial(f.t_s, &f.y) >= 0.0 {
                let (mut lo, mut hi) = (0.0, h);
                while hi - lo > 1e-3 {
                    let mid = 0.5 * (lo + hi);
                    let g = piece(mid);
                    if radial(g.t_s, &g.y) < 0.0 { lo = mid } else { hi = mid }
                }
                let g = piece(hi);
                out.approaches.push(approach(b, g.t_s, &g.y, false));
            }
            (t, y) = (f.t_s, f.y);
        }
    }
    out
}

fn print_flight<B: Bodies>(label: &str, force: &Force<'_, B>, t0: f64, sc: &Spacecraft, y0: [f64; 7], segments: &[Segment], set: &Settings) {
    let tr = track(force, sc, y0, segments, set);
    println!("\n{label}");
    println!("  {:<3} {:<24} {:>8} {:>12} {:>11} {:>9} {:>9}", "#", "closest to the Moon (UTC)", "day", "distance km", "altitude km", "e", "vinf km/s");
    for (i, a) in tr.approaches.iter().enumerate() {
        let what = if a.impact {
            " (inside the Moon: impact)"
        } else if a.d_km > moon_soi_km() {
            " (outside the sphere of influence)"
        } else {
            ""
        };
        println!(
            "  {:<3} {:<24} {:>8.3} {:>12.1} {:>11.1} {:>9.4} {:>9.4}{what}",
            i + 1,
            utc(t0 + a.t_s),
            a.t_s / DAY_S,
            a.d_km,
            a.d_km - R_MOON,
            a.ecc,
            a.vinf_kms
        );
    }
    if segments.iter().all(|s| s.duration_s == 0.0) {
        return;
    }
    let end = approach(force.bodies, tr.t_f_s, &tr.y_f, false);
    let (_, u) = rel(force.bodies, tr.t_f_s, &tr.y_f);
    println!(
        "  end of the arcs: {} (day {:.3}{}), {:.1} km from the Moon's centre, {:.4} km/s relative, e {:.4}; propellant {:.4} kg, engine on {:.3} d of {:.3} d, {} shadow switches",
        utc(t0 + tr.t_f_s),
        tr.t_f_s / DAY_S,
        if tr.exhausted { ", propellant exhausted" } else { "" },
        end.d_km,
        dot(u, u).sqrt(),
        end.ecc,
        sc.wet_mass_kg - tr.y_f[6],
        tr.burn_s / DAY_S,
        tr.t_f_s / DAY_S,
        tr.switches
    );
}

fn main() {
    let path = std::env::var("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS: the path of de421.bsp");
    let eph = Ephemeris::open(std::path::Path::new(&path)).unwrap();
    let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
    let elements = Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 };
    let rel0 = Release::from_elements(t0, &elements, MU_EARTH_HORYU_KM3_S2).unwrap();
    let dnu = -30.0;

    println!("Horyu-VI, released {} (2017-12-15 14:56:42.2 TDB), Eq. (1) elements with muE = {MU_EARTH_HORYU_KM3_S2}", utc(t0));
    println!("theta_sm0 (DE421): unmoved {:+.3} deg; Sun moved by {dnu} deg of true anomaly {:+.3} deg; paper -5.78 deg", theta_sm0_deg(&eph, t0, 0.0).unwrap(), theta_sm0_deg(&eph, t0, dnu).unwrap());

    let steps: Vec<String> = (-18..18).map(|k| format!("{:+}: {:+.2}", 10 * k, theta_sm0_deg(&eph, t0, 10.0 * k as f64).unwrap())).collect();
    println!("theta_sm0 (DE421) of the 36 configurations, dnu deg: theta_sm0 deg");
    for row in steps.chunks(9) {
        println!("  {}", row.join(", "));
    }

    println!("\nBallistic first lunar periapsis (release::first_periapsis, 60 d)");
    let set = release::Settings::default();
    let moved60 = SunMoved::new(&eph, t0, set.max_days, dnu).unwrap();
    for (label, fl) in [("Sun unmoved", first_periapsis(&eph, &rel0, &set)), ("Sun moved -30 deg", first_periapsis_with(&eph, &moved60, &rel0, &set))] {
        match fl {
            Ok(f) => println!("  {label}: {} ({:.3} d), altitude {:.1} km, vinf {:.4} km/s, e {:.4}", utc(f.tdb_s), f.since_release_s / DAY_S, f.alt_km, f.vinf_kms, f.ecc),
            Err(e) => println!("  {label}: {e}"),
        }
    }

    let arcs = arc_table::parse(arc_table::HORYU_VI_TABLE_1).unwrap();
    let segments = arc_table::to_segments(&arcs).unwrap();
    let total_days: f64 = arcs.iter().map(|a| a.duration_days).sum();
    let sc = Spacecraft::HORYU_VI;
    let tset = Settings::default();
    let y0 = [rel0.r_km[0], rel0.r_km[1], rel0.r_km[2], rel0.v_kms[0], rel0.v_kms[1], rel0.v_kms[2], sc.wet_mass_kg];
    let span = total_days + COAST_AFTER_DAYS + 1.0;
    let none = Segment::coast(0.0);
    let ballistic = [none];
    let moved = SunMoved::new(&eph, t0, span, dnu).unwrap();
    let real = RealBodies::new(&eph, t0, span).unwrap();
    let fm = Force { bodies: &moved, gm: moved.gm(), moon_gravity: true };
    let fr = Force { bodies: &real, gm: real.gm(), moon_gravity: true };
    print_flight("Ballistic (no arcs), Sun moved -30 deg, tracked for 10 d", &fm, t0, &sc, y0, &ballistic, &tset);
    print_flight("Ballistic (no arcs), Sun unmoved, tracked for 10 d", &fr, t0, &sc, y0, &ballistic, &tset);
    println!("\nTable 1 ({} arcs, {total_days:.3} d, full throttle, ICRF; Horyu-VI {} uN, Isp {} s, {} kg, engine off in shadow)", arcs.len(), sc.thrust_n * 1e6, sc.isp_s, sc.wet_mass_kg);
    print_flight("Table 1 as printed, Sun moved -30 deg (the paper's configuration), then 10 d of coast", &fm, t0, &sc, y0, &segments, &tset);
    print_flight("Table 1 as printed, Sun unmoved, then 10 d of coast", &fr, t0, &sc, y0, &segments, &tset);
    println!("\nPaper (theta_sm0 = -5.78 deg): t_f 81.5 d, propellant 0.43 kg, lunar orbit e = 0.93, h_p = 200 km");
}
