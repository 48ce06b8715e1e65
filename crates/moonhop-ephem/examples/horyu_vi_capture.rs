//! Horyu-VI's capture re-targeted from its Table 1 arcs, each iteration printed: the paper's
//! release (Eq. (1)), the Sun moved by -30 deg of true anomaly (theta_sm0 = -5.78 deg in the
//! paper), the arcs cut into segments of at most SEG_DAYS (`plans_of`, the problem of
//! `examples/horyu_vi.py`), a loose capture at the end (e <= 0.95 at a periapsis 200 km up),
//! the propellant minimised with `Settings::design()`. Prints every iteration (merit, largest
//! row and where it is, propellant, trust radius), then each segment flown from its node
//! against the next node. SAVE writes the solution (one line per segment: kind, duration,
//! bounds, control, end node); WARM starts from such a file.
//!
//!     MOONHOP_EPHEMERIS=.../de421.bsp cargo run --release -p moonhop-ephem --example horyu_vi_capture [SEG_DAYS] [ITERATIONS] [SAVE] [WARM]

use moonhop_ephem::Ephemeris;
use moonhop_ephem::arc_table;
use moonhop_ephem::bodies::Bodies;
use moonhop_ephem::propagate::Force;
use moonhop_ephem::release::{Elements, MU_EARTH_HORYU_KM3_S2, Release};
use moonhop_ephem::shoot::lowthrust::{Capture, DESIGN_DURATION_BOUNDS, Objective, Problem, SegmentKind, SegmentPlan, Settings, Target, plans_of, solve_with};
use moonhop_ephem::sun_moved::SunMoved;
use moonhop_ephem::thrust::{self, Spacecraft, ThrustFrame, fly_segment};
use moonhop_ephem::time::parse_tdb_seconds;

const DAY: f64 = 86_400.0;

fn main() {
    let path = std::env::var("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS: the path of de421.bsp");
    let eph = Ephemeris::open(std::path::Path::new(&path)).unwrap();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seg_days: f64 = args.first().map_or(2.0, |s| s.parse().unwrap());
    let iterations: usize = args.get(1).map_or(1000, |s| s.parse().unwrap());
    let save = args.get(2).cloned();
    let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
    let elements = Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 };
    let release = Release::from_elements(t0, &elements, MU_EARTH_HORYU_KM3_S2).unwrap();
    let arcs = arc_table::to_segments(&arc_table::parse(arc_table::HORYU_VI_TABLE_1).unwrap()).unwrap();
    let mut segments = plans_of(&arcs, seg_days * DAY, DESIGN_DURATION_BOUNDS).unwrap();
    let mut nodes = None;
    if let Some(warm) = args.get(3) {
        let text = std::fs::read_to_string(warm).unwrap();
        segments.clear();
        let mut xs = Vec::new();
        for line in text.lines() {
            let v: Vec<f64> = line.split_whitespace().map(|w| w.parse().unwrap()).collect();
            let u = [v[4], v[5], v[6]];
            segments.push(if v[0] == 1.0 { SegmentPlan::arc(ThrustFrame::Icrf, u, v[1], v[2], v[3]) } else { SegmentPlan::coast(v[1], v[2], v[3]) });
            xs.push(std::array::from_fn(|i| v[7 + i]));
        }
        nodes = Some(xs);
    }
    let problem = Problem {
        spacecraft: Spacecraft::HORYU_VI,
        release,
        segments,
        target: Target::Capture(Capture { periapsis_alt_km: 200.0, max_eccentricity: 0.95, incl_band_deg: None }),
        objective: Objective::Propellant,
        sun_shift_deg: -30.0,
        nodes,
    };
    let set = Settings { max_iterations: iterations, ..Settings::design() };
    let n = problem.segments.len();
    println!("{n} segments of at most {seg_days} d");
    let started = std::time::Instant::now();
    let mut i = 0;
    let s = solve_with(&eph, &problem, &set, |it| {
        i += 1;
        let worst = if it.worst_row < 7 * n { format!("seg {} {}", it.worst_row / 7, ["x", "y", "z", "vx", "vy", "vz", "m"][it.worst_row % 7]) } else { format!("end {}", it.worst_row - 7 * n) };
        println!(
            "{i:5} merit {:12.6} largest row {:12.3} km ({worst})  propellant {:8.5} kg  radius {:9.2e} {}  {:7.1} s",
            it.merit,
            it.max_defect_km,
            it.propellant_kg,
            it.trust_radius,
            if it.accepted { "+" } else { " " },
            started.elapsed().as_secs_f64()
        );
    })
    .unwrap();
    println!(
        "status {}; {} iterations; propellant {:.4} kg; TOF {:.3} d; largest row {:.3e} km; end alt {:.1} km, e {:.4}, i {:.1} deg",
        s.status.name(),
        s.iterations,
        s.propellant_kg,
        s.tof_s / DAY,
        s.max_defect_km,
        s.end.alt_km,
        s.end.eccentricity,
        s.end.incl_lunar_equator_deg
    );
    if let Some(path) = save {
        let mut out = String::new();
        for (k, seg) in s.segments.iter().enumerate() {
            let p = &problem.segments[k];
            let kind = if p.kind == SegmentKind::Arc { 1 } else { 0 };
            let x = s.nodes[k + 1].1;
            out += &format!("{kind} {:e} {:e} {:e} {:e} {:e} {:e} {}\n", seg.duration_s, p.min_duration_s, p.max_duration_s, seg.u[0], seg.u[1], seg.u[2], x.map(|v| format!("{v:e}")).join(" "));
        }
        std::fs::write(path, out).unwrap();
    }
    // Each segment flown from its node against the next node.
    let bodies = SunMoved::new(&eph, t0, s.tof_s / DAY + 1.0, problem.sun_shift_deg).unwrap();
    let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
    let norm = |a: &[f64]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
    for (k, seg) in s.segments.iter().enumerate() {
        let (ta, ya) = s.nodes[k];
        let (_, yb) = s.nodes[k + 1];
        let y = fly_segment(&force, &problem.spacecraft, ta - t0, ya, seg, &thrust::Settings::default()).unwrap().y;
        let moon = force.bodies.geometry(ta - t0).moon.r_km;
        let d = |i: std::ops::Range<usize>| norm(&i.map(|j| y[j] - yb[j]).collect::<Vec<_>>());
        println!(
            "  {k:3} day {:7.3} {:7.3} d  u ({:+.3} {:+.3} {:+.3})  sigma {:.3}  {:9.0} km from the Moon  defect {:10.3} km {:9.4} m/s {:.2e} kg",
            (ta - t0) / DAY,
            seg.duration_s / DAY,
            seg.u[0],
            seg.u[1],
            seg.u[2],
            s.sigma[k],
            norm(&[ya[0] - moon[0], ya[1] - moon[1], ya[2] - moon[2]]),
            d(0..3),
            d(3..6) * 1e3,
            (y[6] - yb[6]).abs()
        );
    }
}
