//! What the sensitivities of a thrust segment cost: one segment flown in DE421 with the
//! Moon's gravity, with and without its partials (the same steps), the median time of each
//! and their ratio. Horyu-VI from the Earth-shadow reference arc's start
//! (`data/reference/thrust/thrust_scipy.csv`), three days through the Earth's shadow, in
//! ICRF and in the Earth-velocity frame.
//!
//!     MOONHOP_EPHEMERIS=.../de421.bsp cargo run --release -p moonhop-ephem --example thrust_sensitivities_cost

use moonhop_ephem::Ephemeris;
use moonhop_ephem::bodies::{Bodies, RealBodies};
use moonhop_ephem::propagate::Force;
use moonhop_ephem::thrust::{Segment, Settings, Spacecraft, ThrustFrame, fly_segment};
use moonhop_ephem::thrust_stm::fly_segment_sensitivities;
use std::time::Instant;

/// Median wall time of `runs` calls of `f`, s.
fn median_s(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[runs / 2]
}

fn main() {
    let path = std::env::var("MOONHOP_EPHEMERIS").expect("MOONHOP_EPHEMERIS: the path of de421.bsp");
    let eph = Ephemeris::open(std::path::Path::new(&path)).unwrap();
    let bodies = RealBodies::new(&eph, 722_000_000.0, 4.0).unwrap();
    let force = Force { bodies: &bodies, gm: bodies.gm(), moon_gravity: true };
    let y0 = [-79_800.114_476_532_53, 60_265.593_247_991_05, 0.0, 1.137_090_586_741_447_4, 1.505_667_730_155_130_7, 0.652_682_193_907_178_7, 20.0];
    let (sc, set) = (Spacecraft::HORYU_VI, Settings::default());
    for (frame, u) in [(ThrustFrame::Icrf, [0.0, 0.6, 0.8]), (ThrustFrame::EarthVelocity, [1.0, 0.0, 0.0])] {
        let seg = Segment { frame, u, duration_s: 3.0 * 86_400.0 };
        let plain = median_s(51, || {
            std::hint::black_box(fly_segment(&force, &sc, 0.0, y0, &seg, &set).unwrap());
        });
        let with = median_s(51, || {
            std::hint::black_box(fly_segment_sensitivities(&force, &sc, 0.0, y0, &seg, &set).unwrap());
        });
        let shadows = fly_segment(&force, &sc, 0.0, y0, &seg, &set).unwrap().shadows.len();
        println!("{frame:?}, 3 days, {shadows} shadow switches: flight {:.3} ms, with the partials {:.3} ms, ratio {:.2}", plain * 1e3, with * 1e3, with / plain);
    }
}
