//! Dates: ISO 8601 UTC strings and Unix times to TDB seconds past J2000, and back.
//!
//! Conversions are hifitime's: UTC to TAI with the IERS leap seconds, TT = TAI + 32.184 s, and
//! TDB as hifitime's `ET` (the SPICE ephemeris time that the DE kernels are indexed by; it
//! differs from the IAU TDB series by microseconds). Before 1972 there were no leap seconds;
//! hifitime then takes TAI - UTC = 0 (the real offset grew from 0 in 1958 to 9.9 s in 1971:
//! at most 1.4e-3 deg of solar phase). Dates carry nanoseconds.

use crate::error::{EphemError, Result};
use hifitime::{Epoch, TimeScale, Unit};

/// An epoch as TDB (ET) seconds past J2000.
pub type TdbSeconds = f64;

/// Parses an ISO 8601 date, UTC unless it names another zone or offset: `2022-11-08T10:59:00Z`,
/// `2022-11-08T10:59:00.5`, `2022-11-08 10:59:00 UTC`, `2022-11-08` (midnight) or
/// `2022-11-08T11:59:00+01:00`.
pub fn parse_date(input: &str) -> Result<Epoch> {
    let s = input.trim();
    let bad = |reason: String| EphemError::UnparsableDate { input: input.to_string(), reason };
    if s.is_empty() {
        return Err(bad("empty".into()));
    }
    if !s.is_ascii() {
        return Err(bad("not ASCII".into()));
    }
    // hifitime's parser rejects a lone date; read it as midnight.
    let owned;
    let s = if s.len() == 10 && s.as_bytes()[4] == b'-' && s.as_bytes()[7] == b'-' {
        owned = format!("{s}T00:00:00");
        owned.as_str()
    } else {
        s
    };
    check_fields(input, s)?;
    // A leap second, 23:59:60: hifitime reads it as 23:59:59; read 23:59:59 and add the second
    // (in UTC only, at the end of a day that has one).
    let b = s.as_bytes();
    if b.len() >= 19 && &s[16..19] == ":60" {
        let utc = s[19..].trim_start_matches(|c: char| c == '.' || c.is_ascii_digit());
        if !matches!(utc.trim(), "" | "Z" | "UTC") {
            return Err(bad("a leap second (second 60) must be given in UTC".into()));
        }
        let day: Option<(i32, u8, u8)> = (|| Some((s.get(0..4)?.parse().ok()?, s.get(5..7)?.parse().ok()?, s.get(8..10)?.parse().ok()?)))();
        if &s[11..16] != "23:59" || !day.is_some_and(|(y, m, d)| ends_with_leap_second(y, m, d)) {
            return Err(bad("second 60 only names the leap second at the end of a day that has one".into()));
        }
        let before = format!("{}:59{}", &s[..16], &s[19..]);
        // One SI second on (in TAI: a UTC epoch plus one second would skip the leap second).
        return Ok(Epoch::from_gregorian_str(&before).map_err(|e| bad(e.to_string()))?.to_time_scale(TimeScale::TAI) + Unit::Second * 1);
    }
    Epoch::from_gregorian_str(s).map_err(|e| bad(e.to_string()))
}

fn days_in_month(y: i32, m: u8) -> u8 {
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    [31, if leap { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31][(m as usize).clamp(1, 12) - 1]
}

/// The civil day after `y-m-d`.
fn next_day(y: i32, m: u8, d: u8) -> (i32, u8, u8) {
    match (d < days_in_month(y, m), m < 12) {
        (true, _) => (y, m, d + 1),
        (false, true) => (y, m + 1, 1),
        (false, false) => (y + 1, 1, 1),
    }
}

/// Whether the UTC day `y-m-d` ends with a leap second: two SI seconds from its 23:59:59 to
/// the next day's 00:00:00 (hifitime's UTC -> TAI, which follows the IERS table).
fn ends_with_leap_second(y: i32, m: u8, d: u8) -> bool {
    let (ny, nm, nd) = next_day(y, m, d);
    let last = Epoch::from_gregorian_utc(y, m, d, 23, 59, 59, 0);
    let next = Epoch::from_gregorian_utc(ny, nm, nd, 0, 0, 0, 0);
    (next.to_time_scale(TimeScale::TAI) - last.to_time_scale(TimeScale::TAI)).to_seconds() > 1.5
}

/// Rejects calendar fields that hifitime normalises silently (month 13, day 32, hour 25).
fn check_fields(input: &str, s: &str) -> Result<()> {
    let b = s.as_bytes();
    let num = |r: std::ops::Range<usize>| -> Option<u32> { s.get(r)?.parse().ok() };
    let bad = |reason: &str| EphemError::UnparsableDate { input: input.to_string(), reason: reason.to_string() };
    if b.len() >= 10 && b[4] == b'-' && b[7] == b'-' {
        let (y, m, d) = (num(0..4), num(5..7), num(8..10));
        if let (Some(y), Some(m), Some(d)) = (y, m, d) {
            if !(1..=12).contains(&m) {
                return Err(bad("month out of range"));
            }
            if d == 0 || d > u32::from(days_in_month(y as i32, m as u8)) {
                return Err(bad("day out of range"));
            }
        }
    }
    if b.len() >= 16 && (b[10] == b'T' || b[10] == b' ') && b[13] == b':' {
        if num(11..13).is_some_and(|h| h > 23) || num(14..16).is_some_and(|m| m > 59) {
            return Err(bad("hour or minute out of range"));
        }
        if b.len() >= 19 && b[16] == b':' && num(17..19).is_some_and(|s| s > 60) {
            return Err(bad("second out of range"));
        }
    }
    Ok(())
}

/// The epoch `ns` nanoseconds after 1970-01-01T00:00:00 UTC in Unix counting (every day
/// 86,400 s, as numpy's `datetime64` and Python's `datetime`).
pub fn from_unix_ns(ns: i64) -> Epoch {
    Epoch::from_unix_duration(hifitime::Duration::from_total_nanoseconds(ns as i128))
}

/// Unix time of J2000 (2000-01-01T12:00:00, read as a UTC clock time), s.
const UNIX_J2000_S: i64 = 946_728_000;
const DAY_NS: i64 = 86_400_000_000_000;

/// TDB (ET) seconds past J2000 of a Unix time in nanoseconds (exact, through hifitime).
pub fn tdb_from_unix_ns(ns: i64) -> TdbSeconds {
    tdb_seconds(from_unix_ns(ns))
}

/// A table of `TDB - Unix time` over a range of UTC days, for converting many dates fast.
///
/// NOTE: hifitime's UTC -> TDB conversion iterates (ET is defined implicitly) and costs
/// ~1.6 us a date, more than the whole phase computation. Within one UTC day the offset is
/// the day's leap-second count plus 32.184 s plus the smooth periodic TDB - TT term (1.7 ms,
/// one-year period), so two exact hifitime values per day, interpolated linearly, reproduce it
/// to ~1e-7 s (the curvature of the periodic term over a day); leap seconds fall between days.
/// The last second of each day is converted exactly. Tested against the exact conversion.
#[derive(Debug, Clone)]
pub struct UtcTable {
    first_day: i64,
    /// Per day: offset at 00:00:00 and its rate over the day (s per s).
    offset_s: Vec<f64>,
    rate: Vec<f64>,
}

impl UtcTable {
    /// The table of the Unix days `first_day..=last_day` (days since 1970-01-01).
    pub fn new(first_day: i64, last_day: i64) -> Self {
        let offset = |ns: i64| -> f64 {
            let unix_rel_s = (ns.div_euclid(1_000_000_000) - UNIX_J2000_S) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9;
            tdb_from_unix_ns(ns) - unix_rel_s
        };
        let n = (last_day - first_day + 1).max(0) as usize;
        let (mut offset_s, mut rate) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for d in first_day..=last_day {
            let a = offset(d * DAY_NS);
            let b = offset(d * DAY_NS + DAY_NS - 1_000_000_000);
            offset_s.push(a);
            rate.push((b - a) / 86_399.0);
        }
        Self { first_day, offset_s, rate }
    }

    /// TDB (ET) seconds past J2000 of a Unix time (ns); `None` outside the table's days.
    #[inline]
    pub fn tdb_from_unix_ns(&self, ns: i64) -> Option<TdbSeconds> {
        let day = ns.div_euclid(DAY_NS);
        let k = usize::try_from(day - self.first_day).ok().filter(|&k| k < self.offset_s.len())?;
        let in_day_s = ns.rem_euclid(DAY_NS) as f64 * 1e-9;
        if in_day_s >= 86_399.0 {
            // The last second of a day is where a leap second is inserted (23:59:60, which
            // Unix time cannot name): hifitime's own reading there.
            return Some(tdb_from_unix_ns(ns));
        }
        let base = (day * 86_400 - UNIX_J2000_S) as f64;
        Some(base + in_day_s + self.offset_s[k] + self.rate[k] * in_day_s)
    }
}

/// TDB (ET) seconds past J2000 of `epoch`.
pub fn tdb_seconds(epoch: Epoch) -> TdbSeconds {
    epoch.to_et_seconds()
}

/// The epoch of `tdb_s` TDB (ET) seconds past J2000.
pub fn from_tdb_seconds(tdb_s: TdbSeconds) -> Epoch {
    Epoch::from_et_seconds(tdb_s)
}

/// Formats an epoch as ISO 8601 UTC, to the millisecond: `2022-11-08T10:59:00.000Z`, a leap
/// second as `23:59:60`.
///
/// NOTE: hifitime's TAI -> UTC calendar is one second early over the seconds before each leap
/// second (its leap-second table is indexed by UTC, looked up with TAI: hifitime issues 255 and
/// 417); its UTC -> TAI direction is right. The label is hifitime's, then checked by reading it
/// back and moved one second on where it is early.
pub fn to_utc_string(epoch: Epoch) -> String {
    let rounded = epoch.to_time_scale(TimeScale::UTC).round(Unit::Millisecond * 1);
    let (mut y, mut mo, mut d, mut h, mut mi, mut s, ns) = rounded.to_gregorian(TimeScale::UTC);
    let tai = |e: Epoch| e.to_time_scale(TimeScale::TAI);
    // Against the epoch itself: hifitime's own way back from the label is the right one, so it
    // lands one second early too.
    let early = (tai(epoch) - tai(Epoch::from_gregorian_utc(y, mo, d, h, mi, s, ns))).to_seconds();
    if early > 0.5 {
        if (h, mi, s) == (23, 59, 59) && ends_with_leap_second(y, mo, d) {
            s = 60;
        } else {
            s += 1;
            if s == 60 {
                (s, mi) = (0, mi + 1);
            }
            if mi == 60 {
                (mi, h) = (0, h + 1);
            }
            if h == 24 {
                h = 0;
                (y, mo, d) = next_day(y, mo, d);
            }
        }
    }
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{:03}Z", ns / 1_000_000)
}

/// Formats TDB (ET) seconds past J2000 as a TDB calendar date to the microsecond, without a
/// zone: `2000-01-01T12:00:00.000000` is `0.0` (hifitime's ET calendar; the CCSDS epoch form
/// `YYYY-MM-DDThh:mm:ss.ffffff` of a message whose `TIME_SYSTEM` is TDB).
pub fn to_tdb_string(tdb_s: TdbSeconds) -> String {
    let e = from_tdb_seconds(tdb_s).round(Unit::Microsecond * 1);
    let (y, mo, d, h, mi, s, ns) = e.to_gregorian(TimeScale::ET);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{:06}", ns / 1_000)
}

/// TDB (ET) seconds past J2000 of an ISO 8601 UTC date.
pub fn parse_tdb_seconds(input: &str) -> Result<TdbSeconds> {
    parse_date(input).map(tdb_seconds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regress_iso_forms_agree() {
        let a = parse_tdb_seconds("2022-11-08T10:59:00Z").unwrap();
        for s in ["2022-11-08T10:59:00", "2022-11-08 10:59:00 UTC", "2022-11-08T11:59:00+01:00", " 2022-11-08T10:59:00.000Z "] {
            assert_eq!(parse_tdb_seconds(s).unwrap(), a, "{s}");
        }
        assert_eq!(parse_tdb_seconds("2022-11-08").unwrap(), parse_tdb_seconds("2022-11-08T00:00:00Z").unwrap());
    }

    /// TDB - UTC at 2022 is 37 leap seconds + 32.184 s (IERS Bulletin C) plus the periodic
    /// TDB - TT term (< 2 ms): J2000 TDB is 2000-01-01T11:58:55.816 UTC.
    #[test]
    fn val_iers_leap_seconds() {
        let j2000_utc = parse_tdb_seconds("2000-01-01T11:58:55.816Z").unwrap();
        assert!(j2000_utc.abs() < 2e-3, "{j2000_utc}");
        // 2017-01-01 is the last leap second: 37 s, against 36 s just before.
        let before = parse_tdb_seconds("2016-12-31T23:59:59Z").unwrap();
        let after = parse_tdb_seconds("2017-01-01T00:00:00Z").unwrap();
        assert!((after - before - 2.0).abs() < 1e-6, "{}", after - before);
    }

    /// The leap second of 2016-12-31 (IERS Bulletin C 52): 23:59:59, 23:59:60, 00:00:00, one
    /// SI second apart; every label around it reads back to itself; second 60 elsewhere is bad.
    #[test]
    fn regress_leap_second_reads_and_prints() {
        let t = |s: &str| parse_tdb_seconds(s).unwrap();
        let s59 = t("2016-12-31T23:59:59Z");
        assert!((t("2016-12-31T23:59:60Z") - s59 - 1.0).abs() < 1e-9);
        assert!((t("2016-12-31T23:59:60.250Z") - s59 - 1.25).abs() < 1e-9);
        assert!((t("2017-01-01T00:00:00Z") - s59 - 2.0).abs() < 1e-9);
        for s in ["2016-12-31T23:58:59.999", "2016-12-31T23:59:00.000", "2016-12-31T23:59:30.000", "2016-12-31T23:59:58.000",
                  "2016-12-31T23:59:59.000", "2016-12-31T23:59:59.999", "2016-12-31T23:59:60.000", "2016-12-31T23:59:60.500",
                  "2017-01-01T00:00:00.000", "2015-06-30T23:59:60.000", "2017-06-30T23:59:59.000", "2022-11-16T06:47:44.000"] {
            assert_eq!(to_utc_string(from_tdb_seconds(t(&format!("{s}Z")))), format!("{s}Z"));
        }
        for s in ["2016-12-30T23:59:60Z", "2017-06-30T23:59:60Z", "2016-12-31T12:00:60Z", "2016-12-31T23:59:60+01:00"] {
            assert!(matches!(parse_date(s), Err(EphemError::UnparsableDate { .. })), "{s}");
        }
    }

    /// J2000 is 2000-01-01T12:00:00 TDB; a day and a microsecond on is the next day's noon and
    /// a microsecond; rounding goes to the nearest microsecond; dates before J2000 too.
    #[test]
    fn regress_tdb_strings() {
        assert_eq!(to_tdb_string(0.0), "2000-01-01T12:00:00.000000");
        assert_eq!(to_tdb_string(86_400.000_001), "2000-01-02T12:00:00.000001");
        assert_eq!(to_tdb_string(-0.000_000_4), "2000-01-01T12:00:00.000000");
        assert_eq!(to_tdb_string(-43_200.5), "1999-12-31T23:59:59.500000");
        // 2022-11-16T06:47:44Z is 69.184 s of TT - UTC and a ~1.6 ms periodic term later in TDB.
        let t = parse_tdb_seconds("2022-11-16T06:47:44Z").unwrap();
        assert!(to_tdb_string(t).starts_with("2022-11-16T06:48:53.18"), "{}", to_tdb_string(t));
        // 365 days of 86,400 s from 2000-01-01T12:00 (a leap year): 2000-12-31T12:00.
        assert_eq!(to_tdb_string(365.0 * 86_400.0), "2000-12-31T12:00:00.000000");
    }

    #[test]
    fn regress_unix_ns_matches_strings() {
        // 2017-01-01T00:00:00Z is Unix 1483228800 s.
        let e = from_unix_ns(1_483_228_800_000_000_000);
        assert_eq!(tdb_seconds(e), parse_tdb_seconds("2017-01-01T00:00:00Z").unwrap());
        assert_eq!(to_utc_string(e), "2017-01-01T00:00:00.000Z");
    }

    /// The fast table equals hifitime's exact conversion to 1e-6 s on dates spread over
    /// 1950-2049 (pseudo-random, and each side of leap seconds).
    #[test]
    fn regress_utc_table_matches_hifitime() {
        let (d0, d1) = (-7305, 29220); // 1950-01-01 .. 2050-01-01
        let table = UtcTable::new(d0, d1);
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut worst: f64 = 0.0;
        let mut dates: Vec<i64> = (0..20_000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                d0 * DAY_NS + (x % ((d1 - d0) as u64 * DAY_NS as u64)) as i64
            })
            .collect();
        // Around the leap seconds of 1972-07-01, 2016-12-31/2017-01-01.
        for day in [912_i64, 17_166, 17_167] {
            dates.extend([day * DAY_NS - 1, day * DAY_NS, day * DAY_NS + 1, day * DAY_NS + DAY_NS - 1]);
        }
        for ns in dates {
            let fast = table.tdb_from_unix_ns(ns).unwrap();
            let exact = tdb_from_unix_ns(ns);
            worst = worst.max((fast - exact).abs());
        }
        assert!(worst < 1e-6, "worst {worst} s");
        assert!(table.tdb_from_unix_ns((d1 + 1) * DAY_NS).is_none());
        assert!(table.tdb_from_unix_ns(d0 * DAY_NS - 1).is_none());
    }

    #[test]
    fn bad_dates_are_errors() {
        for s in ["", "yesterday", "2022-13-01T00:00:00Z", "2022-02-30", "2022-11-08T25:00:00Z", "2022-11-08Tab", "é2022"] {
            let e = parse_date(s).unwrap_err();
            assert!(matches!(e, EphemError::UnparsableDate { .. }), "{s}: {e}");
            assert!(e.to_string().contains("invalid date"), "{e}");
        }
    }
}
