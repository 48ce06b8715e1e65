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

use moonhop_ephem::bodies::{Bodies, RealBodies};
use moonhop_ephem::ephemeris::Vec3;
use moonhop_ephem::orientation::eccentricity_vector;
use moonhop_ephem::propagate::Force;
use moonhop_ephem::release::{self, Elements, MU_EARTH_HORYU_KM3_S2, Release, first_periapsis, first_periapsis_with};
use moonhop_ephem::sun_moved::{SunMoved, theta_sm0_deg};
use moonhop_ephem::sampling::Sampling;
use moonhop_ephem::thrust::{FlightStatus, Segment, Settings, Spacecraft};
use moonhop_ephem::thrust_track::track;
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

fn print_flight<B: Bodies>(label: &str, force: &Force<'_, B>, t0: f64, sc: &Spacecraft, y0: [f64; 7], segments: &[Segment], set: &Settings) {
    // The arcs, then a coast, followed by thrust_track::track (the close approaches located there).
    let mut all: Vec<Segment> = segments.to_vec();
    all.push(Segment::coast(COAST_AFTER_DAYS * DAY_S));
    let tr = track(force, sc, y0, &all, set, &Sampling::default()).unwrap();
    println!("\n{label}");
    println!("  {:<3} {:<24} {:>8} {:>12} {:>11} {:>9} {:>9}", "#", "closest to the Moon (UTC)", "day", "distance km", "altitude km", "e", "vinf km/s");
    for (i, a) in tr.approaches.iter().enumerate() {
        let what = if a.impact {
            " (inside the Moon: impact)"
        } else if !a.inside_soi {
            " (outside the sphere of influence)"
        } else {
            ""
        };
        println!("  {:<3} {:<24} {:>8.3} {:>12.1} {:>11.1} {:>9.4} {:>9.4}{what}", i + 1, utc(t0 + a.t_s), a.t_s / DAY_S, a.distance_km, a.alt_km, a.ecc, a.vinf_kms);
    }
    let arcs_s: f64 = segments.iter().map(|s| s.duration_s).sum();
    if arcs_s == 0.0 {
        return;
    }
    // The end of the arcs: the last sample of the last arc (the propellant's end or an impact
    // before it, if any).
    let end = tr.samples.iter().rev().find(|p| p.t_s <= arcs_s).unwrap();
    let moon = force.bodies.geometry(end.t_s).moon;
    let (rho, u) = (sub([end.y[0], end.y[1], end.y[2]], moon.r_km), sub([end.y[3], end.y[4], end.y[5]], moon.v_kms));
    let e = eccentricity_vector(rho, u, force.gm.moon);
    let burn: f64 = tr.arcs.iter().filter(|a| a.thrusting).map(|a| a.t1_s - a.t0_s).sum();
    let exhausted = matches!(tr.flight.status, FlightStatus::PropellantExhausted { .. });
    println!(
        "  end of the arcs: {} (day {:.3}{}), {:.1} km from the Moon's centre, {:.4} km/s relative, e {:.4}; propellant {:.4} kg, engine on {:.3} d of {:.3} d, {} shadow switches",
        utc(t0 + end.t_s),
        end.t_s / DAY_S,
        if exhausted { ", propellant exhausted" } else { "" },
        dot(rho, rho).sqrt(),
        dot(u, u).sqrt(),
        dot(e, e).sqrt(),
        sc.wet_mass_kg - end.y[6],
        burn / DAY_S,
        end.t_s / DAY_S,
        tr.flight.shadows.len()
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
