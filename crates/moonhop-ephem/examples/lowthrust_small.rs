//! What the small low-thrust solve costs: LunaH-Map (its engine not switched by the shadows)
//! from the start of the reference arc `icrf_moon_distance`
//! (`data/reference/thrust/thrust_scipy.csv`), ICRF arc - coast - arc to the state where a known
//! control flies, solved from no thrust at all; the median wall time of a few solves, the
//! status, the iterations and the propellant. The same problem as
//! `shoot::lowthrust`'s tests and `scripts/reference/lowthrust_slsqp.py`.
//!
//!     MOONHOP_EPHEMERIS=.../de421.bsp cargo run --release -p moonhop-ephem --example lowthrust_small

use moonhop_ephem::Ephemeris;
use moonhop_ephem::bodies::{Bodies, RealBodies};
use moonhop_ephem::propagate::Force;
use moonhop_ephem::release::Release;
use moonhop_ephem::shoot::lowthrust::{Objective, Problem, SegmentPlan, Settings, Target, solve};
use moonhop_ephem::thrust::{self, Segment, Spacecraft, ThrustFrame, fly_segments};
use std::time::Instant;

const DAY: f64 = 86_400.0;
const RUNS: usize = 5;

fn main() {
    let path = std::env::var("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS: the path of de421.bsp");
    let eph = Ephemeris::open(std::path::Path::new(&path)).unwrap();
    let csv = include_str!("../../../data/reference/thrust/thrust_scipy.csv");
    let row: Vec<f64> = csv.lines().find(|l| l.starts_with("icrf_moon_distance,")).unwrap().split(',').skip(7).take(8).map(|x| x.parse().unwrap()).collect();
    let (t0, y0) = (row[0], [row[1], row[2], row[3], row[4], row[5], row[6], row[7]]);
    let sc = Spacecraft { solar_electric: false, ..Spacecraft::LUNAH_MAP };
    let dir = |k: f64, a: [f64; 3]| {
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        a.map(|x| k * x / n)
    };
    let known = [
        Segment { frame: ThrustFrame::Icrf, u: dir(0.8, [0.3, -0.5, 0.8]), duration_s: 1.5 * DAY },
        Segment::coast(DAY),
        Segment { frame: ThrustFrame::Icrf, u: dir(0.7, [-0.2, 0.9, 0.1]), duration_s: 1.5 * DAY },
    ];
    let bodies = RealBodies::new(&eph, t0, 5.0).unwrap();
    let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
    let end = fly_segments(&force, &sc, 0.0, y0, &known, &thrust::Settings::default()).unwrap().y;
    let problem = Problem {
        spacecraft: sc,
        release: Release::from_state(t0, [y0[0], y0[1], y0[2]], [y0[3], y0[4], y0[5]]).unwrap(),
        segments: vec![
            SegmentPlan::arc(ThrustFrame::Icrf, [0.0; 3], 1.2 * DAY, 0.5 * DAY, 2.5 * DAY),
            SegmentPlan::coast(1.4 * DAY, 0.5 * DAY, 2.0 * DAY),
            SegmentPlan::arc(ThrustFrame::Icrf, [0.0; 3], 1.4 * DAY, 0.5 * DAY, 2.5 * DAY),
        ],
        target: Target::State([end[0], end[1], end[2], end[3], end[4], end[5]]),
        objective: Objective::Propellant,
        sun_shift_deg: 0.0,
        nodes: None,
    };
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..RUNS {
        let start = Instant::now();
        last = Some(solve(&eph, &problem, &Settings::default()).unwrap());
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let s = last.unwrap();
    println!(
        "small solve, median of {RUNS}: {:.3} s; status {}, {} iterations, propellant {:.9} kg, time of flight {:.6} d, largest row {:.2e} km",
        times[RUNS / 2],
        s.status.name(),
        s.iterations,
        s.propellant_kg,
        s.tof_s / DAY,
        s.max_defect_km
    );
}
