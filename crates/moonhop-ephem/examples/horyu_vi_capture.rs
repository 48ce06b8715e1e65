//! Horyu-VI's capture re-targeted from its Table 1 arcs: the paper's release (Eq. (1)), the
//! Sun moved by -30 deg of true anomaly (theta_sm0 = -5.78 deg in the paper), the arcs cut
//! into segments of at most `SEG_DAYS`, a free coast after them, and a loose capture at the
//! end (e < 0.95 at a periapsis 200 km up), the propellant minimised. Prints each iteration.
//!
//!     MOONHOP_EPHEMERIS=.../de421.bsp cargo run --release -p moonhop-ephem --example horyu_vi_capture [SEG_DAYS] [ITERATIONS]

use moonhop_ephem::arc_table;
use moonhop_ephem::release::{Elements, MU_EARTH_HORYU_KM3_S2, Release};
use moonhop_ephem::shoot::lowthrust::{Capture, Objective, Problem, SegmentPlan, Settings, Target, solve_with};
use moonhop_ephem::bodies::Bodies;
use moonhop_ephem::propagate::Force;
use moonhop_ephem::sun_moved::SunMoved;
use moonhop_ephem::thrust::{self, Spacecraft, fly_segment};
use moonhop_ephem::time::parse_tdb_seconds;
use moonhop_ephem::Ephemeris;

const DAY: f64 = 86_400.0;

fn main() {
    let path = std::env::var("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS: the path of de421.bsp");
    let eph = Ephemeris::open(std::path::Path::new(&path)).unwrap();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seg_days: f64 = args.first().map_or(2.0, |s| s.parse().unwrap());
    let iterations: usize = args.get(1).map_or(300, |s| s.parse().unwrap());
    let coast_days: f64 = args.get(2).map_or(10.0, |s| s.parse().unwrap());
    let max_trust: f64 = args.get(3).map_or(64.0, |s| s.parse().unwrap());
    let t0 = parse_tdb_seconds("2017-12-15T14:56:42.2 TDB").unwrap();
    let elements = Elements { a_km: 206_076.92, e: 0.9667, i_deg: 28.61, raan_deg: 65.96, argp_deg: 47.92, nu_deg: 148.41 };
    let release = Release::from_elements(t0, &elements, MU_EARTH_HORYU_KM3_S2).unwrap();
    let mut arcs = arc_table::to_segments(&arc_table::parse(arc_table::HORYU_VI_TABLE_1).unwrap()).unwrap();
    // More time than the paper's (HORYU_EXTRA_DAYS): the last arc continued.
    let extra: f64 = std::env::var("HORYU_EXTRA_DAYS").map_or(0.0, |x| x.parse().unwrap());
    if extra > 0.0 {
        let last = *arcs.last().unwrap();
        arcs.push(moonhop_ephem::thrust::Segment { duration_s: extra * DAY, ..last });
    }
    let fine_days: f64 = args.get(4).map_or(0.0, |s| s.parse().unwrap());
    let total_s: f64 = arcs.iter().map(|a| a.duration_s).sum();
    // Segments of at most `seg_days`, of at most a quarter of a day within `fine_days` of the
    // first flyby (day 4.2 of the printed arcs) and of the end.
    let near = |t: f64| fine_days > 0.0 && ((t - 4.2 * DAY).abs() < fine_days * DAY || total_s - t < fine_days * DAY);
    let mut segments = Vec::new();
    let mut t = 0.0;
    for a in &arcs {
        let end = t + a.duration_s;
        while end - t > 1.0 {
            // Up to the next fine region's start, then quarter days inside it.
            let fine_starts = [(4.2 - fine_days) * DAY, total_s - fine_days * DAY];
            let next_fine = fine_starts.iter().copied().filter(|&f| fine_days > 0.0 && f > t + 1.0).fold(f64::INFINITY, f64::min);
            let step = if near(t + 1.0) { 0.25 * DAY } else { (seg_days * DAY).min(next_fine - t) };
            let d = step.min(end - t);
            segments.push(SegmentPlan::arc(a.frame, a.u, d, 0.05 * d, 2.0 * d));
            t += d;
        }
    }
    if coast_days > 0.0 {
        let pieces = (coast_days / seg_days).ceil();
        for _ in 0..pieces as usize {
            segments.push(SegmentPlan::coast(coast_days * DAY / pieces, 0.0, 2.0 * seg_days * DAY));
        }
    }
    let save = args.get(5).cloned();
    let mut nodes = None;
    // A warm start: the segments (kind, duration, bounds, control) and nodes of a saved solve.
    if let Some(warm) = args.get(6) {
        let text = std::fs::read_to_string(warm).unwrap();
        segments.clear();
        let mut xs = Vec::new();
        for line in text.lines() {
            let v: Vec<f64> = line.split_whitespace().map(|w| w.parse().unwrap()).collect();
            let u = [v[4], v[5], v[6]];
            segments.push(if v[0] == 1.0 { SegmentPlan::arc(arcs[0].frame, u, v[1], v[2], v[3]) } else { SegmentPlan::coast(v[1], v[2], v[3]) });
            xs.push(std::array::from_fn(|i| v[7 + i]));
        }
        nodes = Some(xs);
    }
    // A continuation in the periapsis altitude (HORYU_ALTS="20000,5000,1000,200"): each stage
    // warm-started from the last one's controls, durations and nodes.
    let alts: Vec<f64> = std::env::var("HORYU_ALTS").unwrap_or("200".into()).split(',').map(|x| x.parse().unwrap()).collect();
    let mut problem = Problem {
        spacecraft: Spacecraft::HORYU_VI,
        release,
        segments,
        target: Target::Capture(Capture { periapsis_alt_km: alts[0], max_eccentricity: 0.95, incl_band_deg: None }),
        objective: Objective::Propellant,
        sun_moved_deg: -30.0,
        nodes,
    };
    let penalty: f64 = std::env::var("HORYU_PENALTY").map_or(1e-3, |x| x.parse().unwrap());
    let set = Settings { max_iterations: iterations, feas_tol_km: 1e-3, opt_tol: 1e-7, max_trust, penalty_per_km: penalty, ..Settings::default() };
    println!("{} segments of at most {seg_days} d ({coast_days} d of coast)", problem.segments.len());
    let mut i = 0;
    let started = std::time::Instant::now();
    let mut s = None;
    for (stage, &alt) in alts.iter().enumerate() {
        problem.target = Target::Capture(Capture { periapsis_alt_km: alt, max_eccentricity: 0.95, incl_band_deg: None });
        if let Some(prev) = &s {
            let prev: &moonhop_ephem::shoot::lowthrust::Solution = prev;
            for (p, seg) in problem.segments.iter_mut().zip(&prev.segments) {
                p.u = seg.u;
                p.duration_s = seg.duration_s;
            }
            problem.nodes = Some(prev.nodes[1..].iter().map(|n| n.1).collect());
        }
        println!("stage {stage}: periapsis {alt} km");
        let n = problem.segments.len();
        let sol = solve_with(&eph, &problem, &set, |it| {
            i += 1;
            let worst = if it.worst_row < 7 * n { format!("seg {} {}", it.worst_row / 7, ["x", "y", "z", "vx", "vy", "vz", "m"][it.worst_row % 7]) } else { format!("end {}", it.worst_row - 7 * n) };
            println!("{i:4} merit {:12.6} max row {:12.3} km  propellant {:8.5} kg  radius {:9.2e} {}  {:6.1} s  {worst}", it.merit, it.max_defect_km, it.propellant_kg, it.trust_radius, if it.accepted { "+" } else { " " }, started.elapsed().as_secs_f64());
        })
        .unwrap();
        println!("stage {stage} status {} propellant {:.4} TOF {:.3} d max row {:.3e} alt {:.1} e {:.4}", sol.status.name(), sol.propellant_kg, sol.tof_s / DAY, sol.max_defect_km, sol.end.alt_km, sol.end.eccentricity);
        s = Some(sol);
    }
    let s = s.unwrap();
    println!(
        "status {}; {} iterations; propellant {:.4} kg; TOF {:.3} d; max row {:.3e} km; end alt {:.1} km, e {:.4}, i {:.1} deg",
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
            let kind = if p.kind == moonhop_ephem::shoot::lowthrust::SegmentKind::Arc { 1 } else { 0 };
            let x = s.nodes[k + 1].1;
            out += &format!("{kind} {:e} {:e} {:e} {:e} {:e} {:e} {}\n", seg.duration_s, p.min_duration_s, p.max_duration_s, seg.u[0], seg.u[1], seg.u[2], x.map(|v| format!("{v:e}")).join(" "));
        }
        std::fs::write(path, out).unwrap();
    }
    // Each segment flown from its node against the next node.
    let bodies = SunMoved::new(&eph, t0, s.tof_s / DAY + 1.0, problem.sun_moved_deg).unwrap();
    let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
    for (k, seg) in s.segments.iter().enumerate() {
        let (ta, ya) = s.nodes[k];
        let (_, yb) = s.nodes[k + 1];
        let y = fly_segment(&force, &problem.spacecraft, ta - t0, ya, seg, &thrust::Settings::default()).unwrap().y;
        let dr = ((y[0] - yb[0]).powi(2) + (y[1] - yb[1]).powi(2) + (y[2] - yb[2]).powi(2)).sqrt();
        let dv = ((y[3] - yb[3]).powi(2) + (y[4] - yb[4]).powi(2) + (y[5] - yb[5]).powi(2)).sqrt();
        let moon = force.bodies.geometry(ta - t0).moon.r_km;
        let dm = ((ya[0] - moon[0]).powi(2) + (ya[1] - moon[1]).powi(2) + (ya[2] - moon[2]).powi(2)).sqrt();
        println!(
            "  {k:3} day {:7.3} {:7.3} d  u ({:+.3} {:+.3} {:+.3})  sigma {:.3}  moon {:9.0} km  defect {:10.3} km {:9.4} m/s {:.2e} kg",
            (ta - t0) / DAY,
            seg.duration_s / DAY,
            seg.u[0],
            seg.u[1],
            seg.u[2],
            s.sigma[k],
            dm,
            dr,
            dv * 1e3,
            (y[6] - yb[6]).abs()
        );
    }
}
