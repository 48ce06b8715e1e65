//! Launch windows: the date intervals in which a family of the tables exists (SPEC §8).
//!
//! A family exists at a date when the date's solar phase lies in the family's theta0 coverage
//! at that v-infinity level: the union of its branch segments' theta0 intervals
//! ([`moonhop_chains::segments::Segments::coverage`], the same segments the chain search
//! interpolates). The real phase advances monotonically (11–15 deg/day), so the windows are the
//! preimages of the coverage arcs: the phase is sampled every [`SAMPLE_DAYS`], every arc end
//! crossed between two samples is bracketed there and bisected to [`DATE_TOL_S`]. A window's
//! reported ends are the inside ends of those brackets (their phase is in the coverage), or
//! the requested dates when a window is cut by them.
//!
//! Values at the ends (lat0, TOF, arrival v-infinity) are interpolated along the branch
//! segment that contains the end's phase nearest its own end (`u` nearest 0 or 1: the one
//! that ends there).

use crate::ephemeris::Ephemeris;
use crate::error::{EphemError, Result};
use crate::time::TdbSeconds;
use moonhop_chains::segments::{Arc, BranchIndex, Hit, wrap180_deg};
use moonhop_core::Subscript;

/// Sampling step of the phase, days (~3 deg of phase: far below the 180 deg an unwrap needs).
pub const SAMPLE_DAYS: f64 = 0.25;
/// Bisection tolerance of a window end, s.
pub const DATE_TOL_S: f64 = 1e-2;
/// Longest date range of one call, days (a DE421 lifetime is ~55,000 d).
pub const MAX_RANGE_DAYS: f64 = 60_000.0;
const DAY_S: f64 = 86_400.0;

/// The branch values at one end of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowEnd {
    /// The end's date, TDB seconds past J2000.
    pub tdb_s: TdbSeconds,
    /// The solar phase there, deg.
    pub theta0_deg: f64,
    /// True when the end is a boundary of the coverage (false: cut by the requested range).
    pub at_boundary: bool,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
    pub lat_f_deg: f64,
    /// The branch of the segment the values come from.
    pub branch_id: u64,
}

/// One window of one family.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub name: String,
    pub departure: Subscript,
    pub start: WindowEnd,
    pub end: WindowEnd,
}

/// The windows of every family in `names` at table level `level` (an index of
/// `index.levels_kms`), between `from_tdb_s` and `to_tdb_s`: by name, then by start date.
pub fn windows<S: AsRef<str>>(
    eph: &Ephemeris,
    index: &BranchIndex,
    level: usize,
    names: &[S],
    from_tdb_s: TdbSeconds,
    to_tdb_s: TdbSeconds,
) -> Result<Vec<Window>> {
    eph.check_epoch(from_tdb_s)?;
    eph.check_epoch(to_tdb_s)?;
    if level >= index.levels_kms.len() {
        return Err(EphemError::InvalidInput { name: "level", value: level.to_string(), reason: "not a level of the table" });
    }
    if !(to_tdb_s > from_tdb_s) {
        return Err(EphemError::InvalidInput {
            name: "date range",
            value: format!("{}..{} d", from_tdb_s / DAY_S, to_tdb_s / DAY_S),
            reason: "the end must come after the start",
        });
    }
    if to_tdb_s - from_tdb_s > MAX_RANGE_DAYS * DAY_S {
        return Err(EphemError::InvalidInput {
            name: "date range",
            value: format!("{} d", (to_tdb_s - from_tdb_s) / DAY_S),
            reason: "must be at most 60,000 days",
        });
    }
    let mut names: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
    names.sort_unstable();
    names.dedup();
    let samples = Samples::new(eph, from_tdb_s, to_tdb_s)?;
    let mut out = Vec::new();
    for name in names {
        let mask = index.name_mask(&[name]);
        for dep in Subscript::BOTH {
            let segs = index.segments(level, dep);
            let arcs = segs.coverage(Some(&mask));
            if arcs.is_empty() {
                continue;
            }
            for (a, b) in samples.intervals(eph, &arcs)? {
                let end = |t: TdbSeconds, at_boundary: bool| -> Result<WindowEnd> {
                    let theta = eph.phase_deg(t)?;
                    let hits = index.at(level, dep, theta, Some(&mask));
                    let best = hits
                        .iter()
                        .min_by(|x, y| x.u.min(1.0 - x.u).total_cmp(&y.u.min(1.0 - y.u)))
                        .copied()
                        .unwrap_or(Hit {
                            seg: 0,
                            row: 0,
                            u: f64::NAN,
                            lat0_deg: f64::NAN,
                            tof_days: f64::NAN,
                            vinf_f_kms: f64::NAN,
                            lat_f_deg: f64::NAN,
                        });
                    let branch_id = if best.u.is_nan() { u64::MAX } else { index.rows.branch_id[best.row] };
                    Ok(WindowEnd {
                        tdb_s: t,
                        theta0_deg: theta,
                        at_boundary,
                        lat0_deg: best.lat0_deg,
                        tof_days: best.tof_days,
                        vinf_f_kms: best.vinf_f_kms,
                        lat_f_deg: best.lat_f_deg,
                        branch_id,
                    })
                };
                out.push(Window {
                    name: name.to_string(),
                    departure: dep,
                    start: end(a.0, a.1)?,
                    end: end(b.0, b.1)?,
                });
            }
        }
    }
    out.sort_by(|x, y| x.name.cmp(&y.name).then(x.start.tdb_s.total_cmp(&y.start.tdb_s)));
    Ok(out)
}

/// The first date at or after `from_tdb_s` at which the solar phase is `theta0_deg`, to
/// [`DATE_TOL_S`] (the inside end of the bisection: its phase has just reached `theta0_deg`).
/// The phase comes round within a synodic month; a kernel that ends before it does is an
/// out-of-range error.
pub fn next_date_with_phase(eph: &Ephemeris, from_tdb_s: TdbSeconds, theta0_deg: f64) -> Result<TdbSeconds> {
    if !theta0_deg.is_finite() {
        return Err(EphemError::InvalidInput { name: "theta0_deg", value: theta0_deg.to_string(), reason: "must be finite" });
    }
    eph.check_epoch(from_tdb_s)?;
    // A synodic month is 29.5 d on average; the real one varies by less than a day.
    let to = from_tdb_s + 32.0 * DAY_S;
    eph.check_epoch(to)?;
    let s = Samples::new(eph, from_tdb_s, to)?;
    let p0 = s.phase[0];
    let mut level = theta0_deg + 360.0 * ((p0 - theta0_deg) / 360.0).floor();
    if level == p0 {
        return Ok(from_tdb_s);
    }
    while level < p0 {
        level += 360.0;
    }
    let k = s.phase.windows(2).position(|w| w[0] < level && level <= w[1]).ok_or_else(|| EphemError::ForeignKernel {
        path: eph.path().to_path_buf(),
        reason: format!("the solar phase does not reach {theta0_deg} deg within 32 days of TDB {from_tdb_s} s"),
    })?;
    bisect(eph, s.t[k], s.t[k + 1], level, s.phase[k], true)
}

/// The phase sampled over the range, unwrapped (continuous, increasing).
struct Samples {
    t: Vec<TdbSeconds>,
    phase: Vec<f64>,
}

impl Samples {
    fn new(eph: &Ephemeris, from: TdbSeconds, to: TdbSeconds) -> Result<Self> {
        let n = ((to - from) / (SAMPLE_DAYS * DAY_S)).ceil().max(1.0) as usize;
        let t: Vec<f64> = (0..=n).map(|k| if k == n { to } else { from + (k as f64) * SAMPLE_DAYS * DAY_S }).collect();
        let mut raw = vec![0.0; t.len()];
        eph.phase_deg_into(&t, &mut raw)?;
        let mut phase = Vec::with_capacity(raw.len());
        let mut acc = raw[0];
        phase.push(acc);
        for k in 1..raw.len() {
            let step = wrap180_deg(raw[k] - raw[k - 1]);
            if step < 0.0 {
                return Err(EphemError::ForeignKernel {
                    path: eph.path().to_path_buf(),
                    reason: format!("the solar phase decreases at TDB {} s", t[k]),
                });
            }
            acc += step;
            phase.push(acc);
        }
        Ok(Self { t, phase })
    }

    /// The date intervals whose phase lies on `arcs`: ((start, at_boundary), (end, at_boundary)).
    #[allow(clippy::type_complexity)]
    fn intervals(&self, eph: &Ephemeris, arcs: &[Arc]) -> Result<Vec<((TdbSeconds, bool), (TdbSeconds, bool))>> {
        if arcs.iter().any(|a| a.len_deg >= 360.0) {
            let (a, b) = (self.t[0], self.t[self.t.len() - 1]);
            return Ok(vec![((a, false), (b, false))]);
        }
        let inside = |theta: f64| arcs.iter().any(|a| a.contains(theta));
        // Crossings of every arc end, in date order: (date inside, date outside, entering).
        let mut events: Vec<(TdbSeconds, bool)> = Vec::new();
        for k in 0..self.t.len() - 1 {
            let (p0, p1) = (self.phase[k], self.phase[k + 1]);
            for arc in arcs {
                for (b, entering) in [(arc.start_deg, true), (arc.start_deg + arc.len_deg, false)] {
                    // Every b + 360 j in (p0, p1].
                    let mut level = b + 360.0 * ((p0 - b) / 360.0).floor();
                    while level <= p0 {
                        level += 360.0;
                    }
                    while level <= p1 {
                        events.push((bisect(eph, self.t[k], self.t[k + 1], level, p0, entering)?, entering));
                        level += 360.0;
                    }
                }
            }
        }
        events.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut out = Vec::new();
        let first = self.t[0];
        let mut open: Option<(TdbSeconds, bool)> = inside(self.phase[0].rem_euclid(360.0)).then_some((first, false));
        for (t, entering) in events {
            match (entering, open) {
                (true, None) => open = Some((t, true)),
                (false, Some(s)) => {
                    out.push((s, (t, true)));
                    open = None;
                }
                // Adjacent arcs touching exactly, or an end met twice: keep the current state.
                _ => {}
            }
        }
        if let Some(s) = open {
            out.push((s, (self.t[self.t.len() - 1], false)));
        }
        Ok(out)
    }
}

/// The date in [t0, t1] where the unwrapped phase (p0 at t0) crosses `level`, to
/// [`DATE_TOL_S`]: the end on the arc's side (after the crossing when `entering`).
fn bisect(eph: &Ephemeris, t0: TdbSeconds, t1: TdbSeconds, level: f64, p0: f64, entering: bool) -> Result<TdbSeconds> {
    // Phase relative to the level, continuous over the bracket (it moves < 180 deg there).
    let rel0 = p0 - level;
    let f = |t: f64| -> Result<f64> { Ok(rel0 + wrap180_deg(eph.phase_deg(t)? - p0.rem_euclid(360.0))) };
    let (mut lo, mut hi) = (t0, t1);
    while hi - lo > DATE_TOL_S {
        let mid = 0.5 * (lo + hi);
        if f(mid)? > 0.0 { hi = mid } else { lo = mid }
    }
    Ok(if entering { hi } else { lo })
}
