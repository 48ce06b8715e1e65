//! Family names (SPEC §3): one letter per revolution, then the departure and arrival subscripts.

use moonhop_core::Subscript;
use moonhop_core::constants::{A_MOON, SECONDS_PER_DAY};
use moonhop_core::propagate::{Apsis, Crossing};

/// Length of the "month" that sets a revolution's letter, days: `letter = ceil(days / MONTH_DAYS)`.
pub const MONTH_DAYS: f64 = 30.0;

/// Crossings closer than this to the arrival are the arrival itself, s.
pub const ARRIVAL_GUARD_S: f64 = 1.0;

/// The letter of a revolution lasting `days`: A for (0, 30], B for (30, 60], …; Z beyond 25 months.
pub fn letter(days: f64) -> char {
    let n = (days / MONTH_DAYS).ceil().clamp(1.0, 26.0) as u8;
    (b'A' + n - 1) as char
}

/// Times of the revolution breaks between departure (t = 0) and arrival (`tof_s`), in order:
/// every crossing of `|r| = aM` in the arrival's direction, every perigee above `aM` (a loop that
/// stayed outside) and every apogee below `aM` (a loop that stayed inside).
pub fn revolution_breaks(crossings: &[Crossing], apsides: &[Apsis], arrival: Subscript, tof_s: f64) -> Vec<f64> {
    let outward = arrival == Subscript::Outward;
    let inside = |t: f64| t > ARRIVAL_GUARD_S && t < tof_s - ARRIVAL_GUARD_S;
    let mut b: Vec<f64> = crossings.iter().filter(|c| c.outward == outward && inside(c.t_s)).map(|c| c.t_s).collect();
    b.extend(
        apsides
            .iter()
            .filter(|a| inside(a.t_s) && ((a.perigee && a.r_km > A_MOON) || (!a.perigee && a.r_km < A_MOON)))
            .map(|a| a.t_s),
    );
    b.sort_by(f64::total_cmp);
    b
}

/// Durations of the revolutions, days, from the breaks.
pub fn revolution_days(breaks: &[f64], tof_s: f64) -> Vec<f64> {
    let mut edges = Vec::with_capacity(breaks.len() + 2);
    edges.push(0.0);
    edges.extend_from_slice(breaks);
    edges.push(tof_s);
    edges.windows(2).map(|w| (w[1] - w[0]) / SECONDS_PER_DAY).collect()
}

/// A name such as `Bii`, `Dio`, `BDoo`.
pub fn family_name(rev_days: &[f64], departure: Subscript, arrival: Subscript) -> String {
    let mut s: String = rev_days.iter().map(|&d| letter(d)).collect();
    s.push(departure.as_char());
    s.push(arrival.as_char());
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    const D: f64 = SECONDS_PER_DAY;

    fn cross(t_days: f64, outward: bool) -> Crossing {
        Crossing { t_s: t_days * D, outward, moon_dist_km: 1e5, phase_err_rad: 0.0 }
    }
    fn apsis(t_days: f64, r_km: f64, perigee: bool) -> Apsis {
        Apsis { t_s: t_days * D, r_km, perigee, pos_km: [r_km, 0.0] }
    }

    #[test]
    fn letters_follow_ceil_of_months() {
        assert_eq!(letter(30.0), 'A');
        assert_eq!(letter(31.0), 'B');
        assert_eq!(letter(112.0), 'D');
        assert_eq!(letter(0.5), 'A');
        assert_eq!(letter(60.0), 'B');
        assert_eq!(letter(60.0001), 'C');
    }

    #[test]
    fn zero_revolution_oo_has_one_letter() {
        // Out, apogee outside, in through aM, perigee inside, out to the Moon.
        let c = [cross(20.0, false), cross(40.0, true)];
        let a = [apsis(10.0, 1.2e6, false), apsis(25.0, 2e4, true)];
        let b = revolution_breaks(&c, &a, Subscript::Outward, 40.0 * D);
        assert!(b.is_empty());
        let name = family_name(&revolution_days(&b, 40.0 * D), Subscript::Outward, Subscript::Outward);
        assert_eq!(name, "Boo");
    }

    #[test]
    fn zero_revolution_oi_io_ii() {
        // oi: out, apogee, in to the Moon.
        let b = revolution_breaks(&[cross(25.0, false)], &[apsis(12.0, 9e5, false)], Subscript::Inward, 25.0 * D);
        assert_eq!(family_name(&revolution_days(&b, 25.0 * D), Subscript::Outward, Subscript::Inward), "Aoi");
        // io: in, perigee, out to the Moon.
        let b = revolution_breaks(&[cross(8.0, true)], &[apsis(4.0, 3e4, true)], Subscript::Outward, 8.0 * D);
        assert_eq!(family_name(&revolution_days(&b, 8.0 * D), Subscript::Inward, Subscript::Outward), "Aio");
        // ii: in, perigee, out through aM, apogee, back in to the Moon.
        let c = [cross(5.0, true), cross(70.0, false)];
        let a = [apsis(2.5, 2e4, true), apsis(40.0, 1.5e6, false)];
        let b = revolution_breaks(&c, &a, Subscript::Inward, 70.0 * D);
        assert_eq!(family_name(&revolution_days(&b, 70.0 * D), Subscript::Inward, Subscript::Inward), "Cii");
    }

    #[test]
    fn multi_revolution_breaks_at_crossings() {
        // oo with two crossing loops: the middle outward crossing is the break.
        let c = [cross(30.0, false), cross(35.0, true), cross(100.0, false), cross(105.0, true)];
        let a = [apsis(15.0, 1e6, false), apsis(32.0, 1e4, true), apsis(70.0, 1.4e6, false), apsis(102.0, 1e4, true)];
        let b = revolution_breaks(&c, &a, Subscript::Outward, 105.0 * D);
        assert_eq!(b, vec![35.0 * D]);
        let days = revolution_days(&b, 105.0 * D);
        assert_eq!(family_name(&days, Subscript::Outward, Subscript::Outward), "BCoo");
    }

    #[test]
    fn loop_outside_breaks_at_its_perigee() {
        // Out, apogee, perigee still outside aM (break), apogee, in, perigee, out to the Moon.
        let c = [cross(95.0, false), cross(100.0, true)];
        let a = [apsis(20.0, 1e6, false), apsis(45.0, 5e5, true), apsis(70.0, 1.2e6, false), apsis(97.0, 1e4, true)];
        let b = revolution_breaks(&c, &a, Subscript::Outward, 100.0 * D);
        assert_eq!(b, vec![45.0 * D]);
        assert_eq!(family_name(&revolution_days(&b, 100.0 * D), Subscript::Outward, Subscript::Outward), "BBoo");
    }

    #[test]
    fn loop_inside_breaks_at_its_apogee() {
        // In, perigee, apogee still inside aM (break), perigee, out to the Moon.
        let c = [cross(20.0, true)];
        let a = [apsis(3.0, 1e4, true), apsis(8.0, 3e5, false), apsis(14.0, 1e4, true)];
        let b = revolution_breaks(&c, &a, Subscript::Outward, 20.0 * D);
        assert_eq!(b, vec![8.0 * D]);
        assert_eq!(family_name(&revolution_days(&b, 20.0 * D), Subscript::Inward, Subscript::Outward), "AAio");
    }

    #[test]
    fn arrival_crossing_is_not_a_break() {
        let c = [cross(40.0 - 0.1 / D, true)];
        let b = revolution_breaks(&c, &[], Subscript::Outward, 40.0 * D);
        assert!(b.is_empty());
    }
}
