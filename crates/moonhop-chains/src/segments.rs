//! Branch segments of a transfer table: linear interpolation along continuation branches.
//!
//! A branch is stored as rows with one `branch_id`, numbered by `branch_seq` along the
//! continuation curve (`crates/moonhop-db/SCHEMA.md`). Two consecutive members (seq k and
//! k + 1, both converged, same family name and arrival subscript, at most
//! [`MAX_SEGMENT_DEG`] and [`MAX_SEGMENT_TOF_DAYS`] apart) bound a *segment*. At a solar phase
//! `theta0` every segment whose theta0 interval contains it gives one solution, interpolated
//! linearly in the segment's parameter `u`; this follows a family through folds in theta0
//! (two segments of one branch then contain the same theta0) and across 360 deg.
//! Continuation steps are <= ~1 deg of theta0, so the interpolated latitude and TOF are good
//! guesses for the corrector, not solutions.
//!
//! Segments are sorted by their start angle: a lookup binary-searches the window of starts
//! within the widest segment of the angle, it does not scan every row.
//!
//! The table comes in as plain columns ([`BranchRows`]); [`BranchIndex`] holds the segments of
//! every (v-infinity level, departure) pair, built once.

pub use crate::arc::Arc;
use crate::error::{ChainError, Result};
use moonhop_core::Subscript;
use moonhop_families::Status;

/// Segments wider than this in theta0 (deg) are not interpolated (a branch that jumped).
pub const MAX_SEGMENT_DEG: f64 = 5.0;
/// ... nor those whose TOF jumps by more than this (days).
pub const MAX_SEGMENT_TOF_DAYS: f64 = 5.0;
/// Slack of the lookup window, deg (so that a start exactly `width` away is looked at).
const WINDOW_SLACK_DEG: f64 = 1e-9;
/// Gap below which [`Segments::coverage`] and [`BranchIndex::coverage`] join two intervals, deg.
// NOTE: a segment's interval ends at `start + dtheta`, which can differ from the next
// segment's start (the end row's angle) by rounding; without the slack, consecutive segments
// would be separate arcs (and a date window cut in two there).
pub const TOUCH_DEG: f64 = 1e-9;

pub use moonhop_core::frames::wrap180_deg;

/// A transfer table as columns (one entry per row, every column of equal length); the units
/// of the database columns (km/s, deg, days).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BranchRows {
    pub name: Vec<String>,
    pub branch_id: Vec<u64>,
    pub branch_seq: Vec<u32>,
    pub vinf_kms: Vec<f64>,
    pub theta0_deg: Vec<f64>,
    pub departure: Vec<Subscript>,
    pub lat0_deg: Vec<f64>,
    pub tof_days: Vec<f64>,
    pub vinf_f_kms: Vec<f64>,
    pub arrival: Vec<Subscript>,
    pub lat_f_deg: Vec<f64>,
    pub status: Vec<Status>,
}

impl BranchRows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.name.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.name.is_empty()
    }

    /// Checks that every column has as many entries as `name`.
    pub fn validate(&self) -> Result<()> {
        let n = self.name.len();
        let lens = [
            ("branch_id", self.branch_id.len()),
            ("branch_seq", self.branch_seq.len()),
            ("vinf_kms", self.vinf_kms.len()),
            ("theta0_deg", self.theta0_deg.len()),
            ("departure", self.departure.len()),
            ("lat0_deg", self.lat0_deg.len()),
            ("tof_days", self.tof_days.len()),
            ("vinf_f_kms", self.vinf_f_kms.len()),
            ("arrival", self.arrival.len()),
            ("lat_f_deg", self.lat_f_deg.len()),
            ("status", self.status.len()),
        ];
        for (column, len) in lens {
            if len != n {
                return Err(ChainError::ColumnLength { column, len, expected: n });
            }
        }
        Ok(())
    }
}

/// The segments of one set of rows (one v-infinity level and departure), sorted by start angle.
#[derive(Debug, Clone, Default)]
pub struct Segments {
    /// Table rows at the two ends of each segment.
    pub row_a: Vec<usize>,
    pub row_b: Vec<usize>,
    /// Start angle in [0, 360), deg, ascending.
    pub theta_a_deg: Vec<f64>,
    /// Signed theta0 extent (end minus start, wrapped), deg.
    pub dtheta_deg: Vec<f64>,
    /// The last segment of its run: an exact hit on its end node (u = 1) counts.
    pub last: Vec<bool>,
    /// Largest |dtheta|, deg.
    pub width_deg: f64,
}

/// One interpolated solution at a theta0: the segment, its parameter and the values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the segment in [`Segments`] order.
    pub seg: usize,
    /// The segment's start row in the table (name, branch id and arrival subscript come from it).
    pub row: usize,
    /// Interpolation parameter in [0, 1].
    pub u: f64,
    pub lat0_deg: f64,
    pub tof_days: f64,
    pub vinf_f_kms: f64,
    pub lat_f_deg: f64,
}

impl Segments {
    /// The segments of `rows` (table indices) of `table`: converged rows in (branch_id,
    /// branch_seq) order, consecutive pairs that pass the segment rules.
    pub fn new(table: &BranchRows, rows: &[usize]) -> Self {
        let mut r: Vec<usize> = rows.iter().copied().filter(|&i| table.status[i] == Status::Converged).collect();
        r.sort_by_key(|&i| (table.branch_id[i], table.branch_seq[i]));
        let n = r.len();
        let mut seg: Vec<(usize, usize, f64)> = Vec::new(); // (local a, local b, dtheta)
        for a in 0..n.saturating_sub(1) {
            let (ia, ib) = (r[a], r[a + 1]);
            let dth = wrap180_deg(table.theta0_deg[ib] - table.theta0_deg[ia]);
            let ok = table.branch_id[ia] == table.branch_id[ib]
                && table.branch_seq[ib] as u64 == table.branch_seq[ia] as u64 + 1
                && table.name[ia] == table.name[ib]
                && table.arrival[ia] == table.arrival[ib]
                && dth.abs() <= MAX_SEGMENT_DEG
                && (table.tof_days[ib] - table.tof_days[ia]).abs() <= MAX_SEGMENT_TOF_DAYS;
            if ok {
                seg.push((a, a + 1, dth));
            }
        }
        let mut starts = vec![false; n];
        for &(a, _, _) in &seg {
            starts[a] = true;
        }
        let mut order: Vec<usize> = (0..seg.len()).collect();
        let th_a: Vec<f64> = seg.iter().map(|&(a, _, _)| table.theta0_deg[r[a]].rem_euclid(360.0)).collect();
        order.sort_by(|&x, &y| th_a[x].total_cmp(&th_a[y]));
        let mut out = Segments::default();
        for &k in &order {
            let (a, b, dth) = seg[k];
            out.row_a.push(r[a]);
            out.row_b.push(r[b]);
            out.theta_a_deg.push(th_a[k]);
            out.dtheta_deg.push(dth);
            out.last.push(!starts[b]);
            out.width_deg = out.width_deg.max(dth.abs());
        }
        out
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.row_a.len()
    }

    /// True without segments.
    pub fn is_empty(&self) -> bool {
        self.row_a.is_empty()
    }

    /// Indices of the segments whose start lies within the widest segment of `theta_deg`
    /// (in [0, 360)), in ascending start order (wrapping through 360).
    fn window(&self, theta_deg: f64) -> impl Iterator<Item = usize> + '_ {
        let w = self.width_deg + WINDOW_SLACK_DEG;
        let (lo, hi) = ((theta_deg - w).rem_euclid(360.0), (theta_deg + w).rem_euclid(360.0));
        let th = &self.theta_a_deg;
        let i0 = th.partition_point(|&x| x < lo);
        let i1 = th.partition_point(|&x| x <= hi);
        let (first, second) = if lo <= hi { (i0..i1, 0..0) } else { (i0..th.len(), 0..i1) };
        first.chain(second)
    }

    /// Every segment containing `theta0_deg` (deg), interpolated there, pushed onto `out` in
    /// window order. `allowed`, when given, says per table row whether its family name is
    /// wanted; a segment is kept when its start row is.
    pub fn at(&self, table: &BranchRows, theta0_deg: f64, allowed: Option<&[bool]>, out: &mut Vec<Hit>) {
        for k in self.window(theta0_deg.rem_euclid(360.0)) {
            let (a, b) = (self.row_a[k], self.row_b[k]);
            if allowed.is_some_and(|m| !m[a]) {
                continue;
            }
            let rel = wrap180_deg(theta0_deg - self.theta_a_deg[k]);
            let d = self.dtheta_deg[k];
            let u = if d != 0.0 {
                rel / d
            } else if rel == 0.0 {
                0.0
            } else {
                f64::NAN
            };
            if !(u >= 0.0 && (u < 1.0 || (u <= 1.0 && self.last[k]))) {
                continue;
            }
            let lerp = |v: &[f64]| v[a] + u * (v[b] - v[a]);
            out.push(Hit {
                seg: k,
                row: a,
                u,
                lat0_deg: lerp(&table.lat0_deg),
                tof_days: lerp(&table.tof_days),
                vinf_f_kms: lerp(&table.vinf_f_kms),
                lat_f_deg: lerp(&table.lat_f_deg),
            });
        }
    }
}

impl Segments {
    /// The closed theta0 intervals `(from, to)` (deg, `from` in [0, 360), `to` > `from`, may
    /// pass 360) of the segments whose start row is `allowed` (every one without a mask);
    /// segments of zero width are single angles and are left out.
    fn intervals<'a>(&'a self, allowed: Option<&'a [bool]>) -> impl Iterator<Item = (f64, f64)> + 'a {
        (0..self.len()).filter(move |&k| allowed.is_none_or(|m| m[self.row_a[k]]) && self.dtheta_deg[k] != 0.0).map(|k| {
            let (a, d) = (self.theta_a_deg[k], self.dtheta_deg[k]);
            if d > 0.0 { (a, a + d) } else { ((a + d).rem_euclid(360.0), (a + d).rem_euclid(360.0) - d) }
        })
    }

    /// The theta0 coverage of the segments whose start row is `allowed` (every segment
    /// without a mask): the union of their closed theta0 intervals, as disjoint arcs sorted
    /// by start. Segments of zero width are single angles and cover nothing.
    pub fn coverage(&self, allowed: Option<&[bool]>) -> Vec<Arc> {
        union_of(self.intervals(allowed).collect(), TOUCH_DEG)
    }
}

/// The union of closed intervals `(from, to)` (deg, `from` in [0, 360)) as disjoint arcs
/// sorted by start; intervals at most `touch_deg` apart count as touching.
fn union_of(mut arcs: Vec<(f64, f64)>, touch_deg: f64) -> Vec<Arc> {
    arcs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut merged: Vec<(f64, f64)> = Vec::new();
    for (a, b) in arcs {
        match merged.last_mut() {
            Some(last) if a <= last.1 + touch_deg => last.1 = last.1.max(b),
            _ => merged.push((a, b)),
        }
    }
    // An arc running past 360 swallows the first ones it reaches again.
    while merged.len() > 1 {
        let (first, last) = (merged[0], merged[merged.len() - 1]);
        if first.0 + 360.0 > last.1 + touch_deg {
            break;
        }
        let n = merged.len();
        merged[n - 1].1 = last.1.max(first.1 + 360.0);
        merged.remove(0);
    }
    merged
        .into_iter()
        .map(|(a, b)| Arc { start_deg: a, len_deg: (b - a).min(360.0) })
        .collect()
}

/// The segments of every (v-infinity level, departure) of a table, built once.
#[derive(Debug, Clone)]
pub struct BranchIndex {
    /// The table.
    pub rows: BranchRows,
    /// Distinct `vinf_kms` values of the table (every row, whatever its status), ascending.
    pub levels_kms: Vec<f64>,
    /// `segments[2 * level + d]`, `d` = 0 inward, 1 outward.
    segments: Vec<Segments>,
    /// Distinct family names, sorted, and each row's index among them.
    pub names: Vec<String>,
    pub name_id: Vec<u32>,
}

fn dep_index(s: Subscript) -> usize {
    match s {
        Subscript::Inward => 0,
        Subscript::Outward => 1,
    }
}

impl BranchIndex {
    /// Builds the segments of every level and departure of `rows`.
    pub fn new(rows: BranchRows) -> Result<Self> {
        rows.validate()?;
        let mut levels: Vec<f64> = rows.vinf_kms.clone();
        levels.sort_by(f64::total_cmp);
        levels.dedup();
        let mut groups: Vec<Vec<usize>> = vec![Vec::new(); 2 * levels.len()];
        for i in 0..rows.len() {
            // Exact equality with a level (as the table stores it).
            let l = levels.partition_point(|&x| x.total_cmp(&rows.vinf_kms[i]).is_lt());
            groups[2 * l + dep_index(rows.departure[i])].push(i);
        }
        let segments = groups.iter().map(|g| Segments::new(&rows, g)).collect();
        let mut names: Vec<String> = rows.name.clone();
        names.sort();
        names.dedup();
        let name_id = rows.name.iter().map(|n| names.binary_search(n).map_or(0, |k| k as u32)).collect();
        Ok(Self { rows, levels_kms: levels, segments, names, name_id })
    }

    /// The segments of level `level` (index into [`Self::levels_kms`]) and departure `dep`.
    pub fn segments(&self, level: usize, dep: Subscript) -> &Segments {
        &self.segments[2 * level + dep_index(dep)]
    }

    /// Total number of segments.
    pub fn n_segments(&self) -> usize {
        self.segments.iter().map(Segments::len).sum()
    }

    /// Index of the level nearest `vinf_kms` (the lower of two equally near, the lowest for
    /// NaN); `None` for a table without rows.
    pub fn nearest_level(&self, vinf_kms: f64) -> Option<usize> {
        (0..self.levels_kms.len())
            .min_by(|&a, &b| (self.levels_kms[a] - vinf_kms).abs().total_cmp(&(self.levels_kms[b] - vinf_kms).abs()))
    }

    /// Index of the level equal to `vinf_kms` within `tol_kms`, if any (the nearest).
    pub fn level_index(&self, vinf_kms: f64, tol_kms: f64) -> Option<usize> {
        let k = self.nearest_level(vinf_kms)?;
        ((self.levels_kms[k] - vinf_kms).abs() <= tol_kms).then_some(k)
    }

    /// Per-row mask of the rows whose family name is in `allowed` (names absent from the
    /// table are ignored).
    pub fn name_mask<S: AsRef<str>>(&self, allowed: &[S]) -> Vec<bool> {
        let mut by_name = vec![false; self.names.len()];
        for a in allowed {
            if let Ok(k) = self.names.binary_search_by(|n| n.as_str().cmp(a.as_ref())) {
                by_name[k] = true;
            }
        }
        self.name_id.iter().map(|&k| by_name[k as usize]).collect()
    }

    /// The theta0 coverage of level `level` for the departure `dep` (both without one) and
    /// the rows `allowed`, for people to read: the union of the segments' intervals (as
    /// [`Segments::coverage`], intervals touching to within [`TOUCH_DEG`] one arc) over both
    /// departures.
    pub fn coverage(&self, level: usize, dep: Option<Subscript>, allowed: Option<&[bool]>) -> Vec<Arc> {
        let deps = match dep {
            Some(d) => vec![d],
            None => Subscript::BOTH.to_vec(),
        };
        union_of(deps.into_iter().flat_map(|d| self.segments(level, d).intervals(allowed)).collect(), TOUCH_DEG)
    }

    /// Every segment of level `level` and departure `dep` containing `theta0_deg`, interpolated.
    pub fn at(&self, level: usize, dep: Subscript, theta0_deg: f64, allowed: Option<&[bool]>) -> Vec<Hit> {
        let mut out = Vec::new();
        self.segments(level, dep).at(&self.rows, theta0_deg, allowed, &mut out);
        out
    }

    /// A known leg's branch re-interpolated at another phase: on the level nearest
    /// `vinf_kms` (the lower one of two equally near), the points of branch `branch_id`
    /// (departure `dep`) at `theta0_deg`, and of those (a fold gives several) the nearest to
    /// the leg's `(lat0_deg, tof_days)` by `|dTOF| days + 0.1 |dlat| deg`. Returns the level
    /// (km/s) and the hit; `None` when the branch does not reach `theta0_deg` there. This is
    /// the guess from which a chain's leg is re-solved at its exact incoming phase.
    pub fn on_branch(
        &self,
        vinf_kms: f64,
        dep: Subscript,
        theta0_deg: f64,
        branch_id: u64,
        lat0_deg: f64,
        tof_days: f64,
    ) -> Option<(f64, Hit)> {
        let level = self.level_index(vinf_kms, f64::INFINITY)?;
        let score = |h: &Hit| (h.tof_days - tof_days).abs() + 0.1 * (h.lat0_deg - lat0_deg).abs();
        self.at(level, dep, theta0_deg, None)
            .into_iter()
            .filter(|h| self.rows.branch_id[h.row] == branch_id)
            .fold(None, |best: Option<Hit>, h| match best {
                Some(b) if score(&b) <= score(&h) => Some(b),
                _ => Some(h),
            })
            .map(|h| (self.levels_kms[level], h))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Coverage: two overlapping segments and a disjoint one merge into two arcs; an arc
    /// through 360 deg wraps; the mask removes segments.
    #[test]
    fn coverage_merges_and_wraps() {
        let t = table(350.0, 4.0, 4); // members at 350, 354, 358, 362 (= 2) deg
        let all = Segments::new(&t, &(0..t.len()).collect::<Vec<_>>());
        let c = all.coverage(None);
        assert_eq!(c.len(), 1, "{c:?}");
        assert!((c[0].start_deg - 350.0).abs() < 1e-12 && (c[0].len_deg - 12.0).abs() < 1e-12, "{c:?}");
        assert!(c[0].contains(1.0) && c[0].contains(350.0) && !c[0].contains(3.0) && !c[0].contains(349.0));
        let none = vec![false; t.len()];
        assert!(all.coverage(Some(&none)).is_empty());
    }

    /// Consecutive segments touch: the coverage for people to read is one arc although
    /// `start + dtheta` misses the next start by rounding; both departures are joined.
    #[test]
    fn touching_segments_are_one_arc() {
        let mut t = table(10.1, 0.2, 40); // Bii at 10.1, 10.3, ..., 17.9 deg, inward
        let segs = Segments::new(&t, &(0..t.len()).collect::<Vec<_>>());
        let raw: Vec<(f64, f64)> = segs.intervals(None).collect();
        let mut ends: Vec<(f64, f64)> = raw.clone();
        ends.sort_by(|x, y| x.0.total_cmp(&y.0));
        assert!(ends.windows(2).any(|w| w[1].0 > w[0].1), "the table must exercise the rounding: {ends:?}");
        assert!(union_of(raw, 0.0).len() > 1, "exact touches only would split it");
        assert_eq!(segs.coverage(None).len(), 1, "the date windows' coverage is one arc too");
        let idx = BranchIndex::new(t.clone()).unwrap();
        let c = idx.coverage(0, None, None);
        assert_eq!(c.len(), 1, "{c:?}");
        assert!((c[0].start_deg - 10.1).abs() < 1e-12 && (c[0].len_deg - 7.8).abs() < 1e-9, "{c:?}");
        // An outward branch from 17.9 deg on continues the arc; alone it is its own.
        for k in 0..40 {
            push_member(&mut t, "Bii", 107, k, 0.9, 17.9 + 0.2 * k as f64, Subscript::Outward, 10.0 + k as f64);
        }
        let idx = BranchIndex::new(t).unwrap();
        let both = idx.coverage(0, None, None);
        assert_eq!(both.len(), 1, "{both:?}");
        assert!((both[0].len_deg - 15.6).abs() < 1e-9, "{both:?}");
        let out = idx.coverage(0, Some(Subscript::Outward), None);
        assert!(out.len() == 1 && (out[0].start_deg - 17.9).abs() < 1e-9, "{out:?}");
    }

    /// Appends a converged member of branch `bid` at `vinf_kms`: name `name`, arrival `i`,
    /// latitudes 0, arrival speed 0.8 km/s.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push_member(t: &mut BranchRows, name: &str, bid: u64, seq: u32, vinf_kms: f64, th: f64, dep: Subscript, tof: f64) {
        t.name.push(name.into());
        t.branch_id.push(bid);
        t.branch_seq.push(seq);
        t.vinf_kms.push(vinf_kms);
        t.theta0_deg.push(th);
        t.departure.push(dep);
        t.lat0_deg.push(0.0);
        t.tof_days.push(tof);
        t.vinf_f_kms.push(0.8);
        t.arrival.push(Subscript::Inward);
        t.lat_f_deg.push(0.0);
        t.status.push(Status::Converged);
    }

    /// One branch (id 7) of `n` members at `th0 + k * step` deg, TOF `10 + k` days, plus a
    /// lone member of another branch; every row at 0.9 km/s, inward, converged.
    pub(crate) fn table(th0: f64, step: f64, n: usize) -> BranchRows {
        let mut t = BranchRows::default();
        let mut push = |name: &str, bid: u64, seq: u32, th: f64, tof: f64, st: Status| {
            t.name.push(name.into());
            t.branch_id.push(bid);
            t.branch_seq.push(seq);
            t.vinf_kms.push(0.9);
            t.theta0_deg.push(th);
            t.departure.push(Subscript::Inward);
            t.lat0_deg.push(tof); // a linear function of the parameter, to check the lerp
            t.tof_days.push(tof);
            t.vinf_f_kms.push(0.8);
            t.arrival.push(Subscript::Inward);
            t.lat_f_deg.push(-tof);
            t.status.push(st);
        };
        for k in 0..n {
            push("Bii", 7, k as u32, (th0 + k as f64 * step).rem_euclid(360.0), 10.0 + k as f64, Status::Converged);
        }
        push("Cii", 9, 0, th0, 40.0, Status::Converged);
        t
    }

    #[test]
    fn a_lookup_interpolates_and_wraps_through_360() {
        // Members at 358, 359, 0, 1, 2 deg.
        let idx = BranchIndex::new(table(358.0, 1.0, 5)).unwrap();
        let s = idx.segments(0, Subscript::Inward);
        assert_eq!(s.len(), 4);
        let h = idx.at(0, Subscript::Inward, 359.5, None);
        assert_eq!(h.len(), 1);
        assert!((h[0].tof_days - 11.5).abs() < 1e-12 && (h[0].u - 0.5).abs() < 1e-12);
        let h = idx.at(0, Subscript::Inward, 0.25, None);
        assert_eq!(h.len(), 1);
        assert!((h[0].tof_days - 12.25).abs() < 1e-12);
        // -359.75 deg is the same angle.
        assert_eq!(idx.at(0, Subscript::Inward, -359.75, None)[0].tof_days, h[0].tof_days);
        // A node belongs to the segment it starts, the branch's last node to its last segment.
        let h = idx.at(0, Subscript::Inward, 0.0, None);
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].u, 0.0);
        let h = idx.at(0, Subscript::Inward, 2.0, None);
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].u, 1.0);
        // Outside the branch: nothing.
        assert!(idx.at(0, Subscript::Inward, 10.0, None).is_empty());
        assert!(idx.at(0, Subscript::Outward, 0.0, None).is_empty());
    }

    #[test]
    fn a_fold_gives_two_hits_and_masks_filter_by_name() {
        // Forward to 12 deg, then back (a fold in theta0).
        let mut t = table(10.0, 1.0, 3);
        for k in 0..2 {
            t.name.push("Bii".into());
            t.branch_id.push(7);
            t.branch_seq.push(3 + k);
            t.vinf_kms.push(0.9);
            t.theta0_deg.push(11.5 - k as f64);
            t.departure.push(Subscript::Inward);
            t.lat0_deg.push(0.0);
            t.tof_days.push(13.0 + k as f64);
            t.vinf_f_kms.push(0.8);
            t.arrival.push(Subscript::Inward);
            t.lat_f_deg.push(0.0);
            t.status.push(Status::Converged);
        }
        // Rows out of order in the table: the index sorts by (branch_id, branch_seq).
        let perm: Vec<usize> = (0..t.len()).rev().collect();
        let pick = |v: &Vec<f64>| perm.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let t2 = BranchRows {
            name: perm.iter().map(|&i| t.name[i].clone()).collect(),
            branch_id: perm.iter().map(|&i| t.branch_id[i]).collect(),
            branch_seq: perm.iter().map(|&i| t.branch_seq[i]).collect(),
            vinf_kms: pick(&t.vinf_kms),
            theta0_deg: pick(&t.theta0_deg),
            departure: perm.iter().map(|&i| t.departure[i]).collect(),
            lat0_deg: pick(&t.lat0_deg),
            tof_days: pick(&t.tof_days),
            vinf_f_kms: pick(&t.vinf_f_kms),
            arrival: perm.iter().map(|&i| t.arrival[i]).collect(),
            lat_f_deg: pick(&t.lat_f_deg),
            status: perm.iter().map(|&i| t.status[i]).collect(),
        };
        let idx = BranchIndex::new(t2).unwrap();
        let mut tofs: Vec<f64> = idx.at(0, Subscript::Inward, 11.0, None).iter().map(|h| h.tof_days).collect();
        tofs.sort_by(f64::total_cmp);
        // Forward: seq 1 exactly (u = 0 of segment 1-2); backward: between 11.5 and 10.5.
        assert_eq!(tofs.len(), 2, "{tofs:?}");
        assert!((tofs[0] - 11.0).abs() < 1e-12 && (tofs[1] - 13.5).abs() < 1e-12, "{tofs:?}");
        let none = idx.name_mask(&["Cii"]);
        assert!(idx.at(0, Subscript::Inward, 11.0, Some(&none)).is_empty());
        let bii = idx.name_mask(&["Bii", "Zoo"]);
        assert_eq!(idx.at(0, Subscript::Inward, 11.0, Some(&bii)).len(), 2);
    }

    #[test]
    fn jumps_and_failed_members_break_segments() {
        let mut t = table(0.0, 1.0, 4);
        t.status[1] = Status::MaxIterations; // rows 0-1 and 1-2 go
        t.tof_days[3] = 30.0; // 2-3 jumps by 18 days
        let idx = BranchIndex::new(t.clone()).unwrap();
        assert!(idx.segments(0, Subscript::Inward).is_empty());
        let mut t = table(0.0, 6.0, 3); // 6 deg apart: wider than MAX_SEGMENT_DEG
        assert!(BranchIndex::new(t.clone()).unwrap().segments(0, Subscript::Inward).is_empty());
        t.tof_days.pop();
        assert!(matches!(BranchIndex::new(t), Err(ChainError::ColumnLength { column: "tof_days", .. })));
    }

    /// A leg's branch followed to another phase: interpolated on the nearest level, the
    /// nearer of a fold's two points, nothing where the branch does not reach.
    #[test]
    fn a_branch_is_followed_to_another_phase() {
        let idx = BranchIndex::new(table(10.0, 1.0, 5)).unwrap();
        // Level 0.9 is the nearest to 0.95 (and the only one).
        let (level, h) = idx.on_branch(0.95, Subscript::Inward, 11.5, 7, 10.0, 10.0).unwrap();
        assert_eq!(level, 0.9);
        assert!((h.tof_days - 11.5).abs() < 1e-12 && (h.lat0_deg - 11.5).abs() < 1e-12);
        // Outside the branch's theta0 range, on another branch, or the other departure: none.
        assert!(idx.on_branch(0.9, Subscript::Inward, 20.0, 7, 10.0, 10.0).is_none());
        assert!(idx.on_branch(0.9, Subscript::Inward, 11.5, 9, 10.0, 10.0).is_none());
        assert!(idx.on_branch(0.9, Subscript::Outward, 11.5, 7, 10.0, 10.0).is_none());
        // A fold: the branch goes 10 -> 14 deg and back to 11 deg (TOF still rising); at
        // 12.5 deg it has two points, TOF 12.5 and 15.5 d: the nearer to the leg is taken.
        let mut t = table(10.0, 1.0, 5);
        t.name.truncate(5);
        for col in [&mut t.theta0_deg, &mut t.lat0_deg, &mut t.tof_days, &mut t.vinf_f_kms, &mut t.lat_f_deg] {
            col.truncate(5);
        }
        t.branch_id.truncate(5);
        t.branch_seq.truncate(5);
        t.vinf_kms.truncate(5);
        t.departure.truncate(5);
        t.arrival.truncate(5);
        t.status.truncate(5);
        for (k, th) in [(5u32, 13.0), (6, 12.0), (7, 11.0)] {
            t.name.push("Bii".into());
            t.branch_id.push(7);
            t.branch_seq.push(k);
            t.vinf_kms.push(0.9);
            t.theta0_deg.push(th);
            t.departure.push(Subscript::Inward);
            t.lat0_deg.push(10.0 + k as f64);
            t.tof_days.push(10.0 + k as f64);
            t.vinf_f_kms.push(0.8);
            t.arrival.push(Subscript::Inward);
            t.lat_f_deg.push(0.0);
            t.status.push(Status::Converged);
        }
        let idx = BranchIndex::new(t).unwrap();
        let (_, near) = idx.on_branch(0.9, Subscript::Inward, 12.5, 7, 12.0, 12.0).unwrap();
        assert!((near.tof_days - 12.5).abs() < 1e-12, "{near:?}");
        let (_, far) = idx.on_branch(0.9, Subscript::Inward, 12.5, 7, 16.0, 16.0).unwrap();
        assert!((far.tof_days - 15.5).abs() < 1e-12, "{far:?}");
    }
}
