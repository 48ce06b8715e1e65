//! The DE421 Moon and Sun, the Moon's orbital frame and the solar phase (SPEC §8).
//!
//! The kernel is read with anise's SPK reader (DAF, Chebyshev type 2 segments). Geocentric
//! states are built from the four segments of a DE kernel:
//! Moon = (301 wrt 3) - (399 wrt 3), Sun = (10 wrt 0) - (3 wrt 0) - (399 wrt 3), axes ICRF (J2000).
//!
//! Solar phase at epoch t (SPEC §8): `Rhat = rM/|rM|`, `Hhat = rM x vM / |rM x vM|`; the anti-Sun
//! direction projected on the Moon's orbital plane, `a = -rS + (rS . Hhat) Hhat`; the phase is
//! the angle from `a` to `Rhat`, counter-clockwise about `Hhat`, in [0, 360) deg.

use crate::error::{EphemError, Result};
use crate::time::{self, TdbSeconds};
use anise::naif::daf::{NAIFSummaryRecord, datatypes::Type2ChebyshevSet};
use anise::naif::SPK;
use std::path::{Path, PathBuf};

/// NAIF ids of the bodies read.
const SSB: i32 = 0;
const SUN: i32 = 10;
const EMB: i32 = 3;
const MOON: i32 = 301;
const EARTH: i32 = 399;
/// Chebyshev type 2 (position only, velocity by differentiation): every DE segment.
const CHEBYSHEV_TYPE_2: i32 = 2;

/// A 3-vector, km or km/s.
pub type Vec3 = [f64; 3];

/// A geocentric state: position (km) and velocity (km/s), ICRF axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub r_km: Vec3,
    pub v_kms: Vec3,
}

/// The Moon's instantaneous orbital frame (SPEC §8): unit vectors, ICRF axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoonFrame {
    pub r_hat: Vec3,
    pub v_hat: Vec3,
    pub h_hat: Vec3,
}

/// The Moon and the Sun seen from the Earth at one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub moon: State,
    pub sun_r_km: Vec3,
}

pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(crate) fn unit(a: Vec3) -> Vec3 {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

impl MoonFrame {
    /// The frame of a geocentric Moon state.
    pub fn from_state(m: &State) -> Self {
        let r_hat = unit(m.r_km);
        let h_hat = unit(cross(m.r_km, m.v_kms));
        Self { r_hat, v_hat: cross(h_hat, r_hat), h_hat }
    }
}

impl Geometry {
    /// The Moon's orbital frame.
    pub fn moon_frame(&self) -> MoonFrame {
        MoonFrame::from_state(&self.moon)
    }

    /// The solar phase (rad, in [0, 2 pi)).
    pub fn phase_rad(&self) -> f64 {
        let f = self.moon_frame();
        let s = self.sun_r_km;
        let sh = dot(s, f.h_hat);
        // NOTE: the anti-Sun direction projected on the orbital plane, not normalised: atan2
        // needs only its direction.
        let a = [sh * f.h_hat[0] - s[0], sh * f.h_hat[1] - s[1], sh * f.h_hat[2] - s[2]];
        let b = cross(f.h_hat, a);
        dot(f.r_hat, b).atan2(dot(f.r_hat, a)).rem_euclid(std::f64::consts::TAU)
    }

    /// The solar phase (deg, in [0, 360)).
    pub fn phase_deg(&self) -> f64 {
        let d = self.phase_rad().to_degrees();
        // NOTE: an angle just below 2 pi can round to 360.0 in degrees.
        if d >= 360.0 { 0.0 } else { d }
    }
}

fn same_length(n_in: usize, n_out: usize) -> Result<()> {
    if n_in == n_out {
        Ok(())
    } else {
        Err(EphemError::InvalidInput { name: "out", value: n_out.to_string(), reason: "must have as many entries as the dates" })
    }
}

/// One Chebyshev (type 2) segment of the kernel, copied out of the file.
///
/// NOTE: anise reads and validates the file (DAF records, summaries, segment trailers); the
/// polynomials are evaluated here, in plain f64 TDB seconds, because `Type2ChebyshevSet::evaluate`
/// converts each epoch through hifitime's `Epoch` (an iterative ET solve) and costs ~8 us per
/// date for the four bodies, against the < 1 us a vectorised phase needs. The arithmetic is the
/// standard one (Clenshaw-free three-term recurrence for T_k and T_k', as NAIF's SPKE02 and
/// jplephem), tested against jplephem to 1e-6 deg of phase.
#[derive(Debug, Clone)]
struct Segment {
    body: i32,
    /// Start of the first record and record length, TDB s.
    init_s: f64,
    interval_s: f64,
    /// Doubles per record: midpoint, radius, then `n_coef` coefficients of x, y and z.
    rsize: usize,
    n_coef: usize,
    n_records: usize,
    data: Vec<f64>,
    start_s: f64,
    end_s: f64,
}

/// Most Chebyshev coefficients per component (DE kernels use at most 15).
const MAX_COEF: usize = 32;

impl Segment {
    /// Position (km) and, when `RATE`, velocity (km/s) at `t` (TDB s, inside the segment).
    #[inline]
    fn eval<const RATE: bool>(&self, t: f64) -> (Vec3, Vec3) {
        // Truncation is floor here (the epoch was checked to lie in the segment, at or after
        // its first record); `as` saturates a negative or NaN quotient to 0.
        let k = (((t - self.init_s) / self.interval_s) as usize).min(self.n_records - 1);
        let rec = &self.data[k * self.rsize..(k + 1) * self.rsize];
        let (mid, radius) = (rec[0], rec[1]);
        let x = (t - mid) / radius;
        let n = self.n_coef;
        let (cx, rest) = rec[2..].split_at(n);
        let (cy, cz) = rest.split_at(n);
        let (cx, cy, cz) = (&cx[..n], &cy[..n], &cz[..n]);
        // T_0 = 1, T_1 = x, T_k = 2x T_(k-1) - T_(k-2); T'_k = 2 T_(k-1) + 2x T'_(k-1) - T'_(k-2).
        let mut r = [cx[0] + cx[1] * x, cy[0] + cy[1] * x, cz[0] + cz[1] * x];
        let mut v = [cx[1], cy[1], cz[1]];
        let (mut t0, mut t1, mut d0, mut d1) = (1.0, x, 0.0, 1.0);
        let x2 = 2.0 * x;
        for i in 2..n {
            let t2 = x2 * t1 - t0;
            r[0] += cx[i] * t2;
            r[1] += cy[i] * t2;
            r[2] += cz[i] * t2;
            if RATE {
                let d2 = 2.0 * t1 + x2 * d1 - d0;
                v[0] += cx[i] * d2;
                v[1] += cy[i] * d2;
                v[2] += cz[i] * d2;
                (d0, d1) = (d1, d2);
            }
            (t0, t1) = (t1, t2);
        }
        (r, [v[0] / radius, v[1] / radius, v[2] / radius])
    }
}

/// An opened DE kernel: the four segments moonhop needs.
pub struct Ephemeris {
    path: PathBuf,
    moon: Segment,
    earth: Segment,
    emb: Segment,
    sun: Segment,
    start_tdb_s: TdbSeconds,
    end_tdb_s: TdbSeconds,
    /// The fast UTC -> TDB table over the kernel's days, built on first use by a large batch.
    utc_table: std::sync::OnceLock<time::UtcTable>,
}

/// Batches of at least this many dates convert through [`time::UtcTable`].
pub const TABLE_MIN_DATES: usize = 10_000;
/// Dates per parallel work item of [`Ephemeris::phase_deg_unix_ns`].
pub const PHASE_CHUNK: usize = 65_536;

impl std::fmt::Debug for Ephemeris {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ephemeris").field("path", &self.path).finish_non_exhaustive()
    }
}

impl Ephemeris {
    /// Opens the kernel at `path` and checks that it holds the Moon, Earth, Earth-Moon
    /// barycentre and Sun as Chebyshev segments.
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(EphemError::KernelMissing { path: path.to_path_buf() });
        }
        let foreign = |reason: String| EphemError::ForeignKernel { path: path.to_path_buf(), reason };
        let bytes = std::fs::read(path).map_err(|e| foreign(format!("cannot read it: {e}")))?;
        if !bytes.starts_with(b"DAF/SPK") {
            return Err(foreign("not an SPK file: it does not start with DAF/SPK".into()));
        }
        // NOTE: anise validates the records it reads, but a damaged file must never abort the
        // process: any panic in the reader is turned into this error.
        let opened = std::panic::catch_unwind(move || -> std::result::Result<[Segment; 4], String> {
            let spk = SPK::parse(bytes).map_err(|e| format!("unreadable SPK: {e}"))?;
            let find = |target: i32, center: i32| -> std::result::Result<Segment, String> {
                let (s, daf_idx, idx) = spk
                    .summary_from_id(target)
                    .map_err(|_| format!("no segment for body {target}"))?;
                if s.center_id != center || s.data_type_i != CHEBYSHEV_TYPE_2 {
                    return Err(format!(
                        "body {target}: center {} and type {} (expected {center} and {CHEBYSHEV_TYPE_2})",
                        s.center_id, s.data_type_i
                    ));
                }
                let set = spk
                    .nth_data::<Type2ChebyshevSet>(daf_idx, idx)
                    .map_err(|e| format!("body {target}: {e}"))?;
                let (rsize, n_records) = (set.rsize, set.num_records);
                let n_coef = rsize.saturating_sub(2) / 3;
                let ok = (2..=MAX_COEF).contains(&n_coef)
                    && rsize == 3 * n_coef + 2
                    && n_records >= 1
                    && set.record_data.len() >= rsize * n_records
                    && set.record_data.iter().all(|x| x.is_finite());
                if !ok {
                    return Err(format!("body {target}: malformed Chebyshev segment (record size {rsize}, {n_records} records)"));
                }
                Ok(Segment {
                    body: target,
                    init_s: set.init_epoch.to_et_seconds(),
                    interval_s: set.interval_length.to_seconds(),
                    rsize,
                    n_coef,
                    n_records,
                    data: set.record_data[..rsize * n_records].to_vec(),
                    start_s: s.start_epoch_et_s(),
                    end_s: s.end_epoch_et_s(),
                })
            };
            Ok([find(MOON, EMB)?, find(EARTH, EMB)?, find(EMB, SSB)?, find(SUN, SSB)?])
        });
        let segs = match opened {
            Ok(Ok(s)) => s,
            Ok(Err(reason)) => return Err(foreign(reason)),
            Err(_) => return Err(foreign("the SPK reader failed on it".into())),
        };
        let start = segs.iter().map(|s| s.start_s).fold(f64::NEG_INFINITY, f64::max);
        let end = segs.iter().map(|s| s.end_s).fold(f64::INFINITY, f64::min);
        if !(start.is_finite() && end.is_finite() && start < end) || segs.iter().any(|s| !(s.interval_s > 0.0)) {
            return Err(foreign(format!("empty time range {start} to {end}")));
        }
        let [moon, earth, emb, sun] = segs;
        Ok(Self {
            path: path.to_path_buf(),
            moon,
            earth,
            emb,
            sun,
            start_tdb_s: start,
            end_tdb_s: end,
            utc_table: std::sync::OnceLock::new(),
        })
    }

    /// Opens the kernel found by [`crate::kernel::find_kernel`].
    pub fn discover(explicit: Option<&Path>, search_dirs: &[PathBuf]) -> Result<Self> {
        Self::open(&crate::kernel::find_kernel(explicit, search_dirs)?)
    }

    /// The kernel's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The interval covered by every segment used, TDB seconds past J2000.
    pub fn range_tdb_s(&self) -> (TdbSeconds, TdbSeconds) {
        (self.start_tdb_s, self.end_tdb_s)
    }

    /// Checks that `tdb_s` is finite and inside the kernel's range.
    pub fn check_epoch(&self, tdb_s: TdbSeconds) -> Result<()> {
        if !tdb_s.is_finite() {
            return Err(EphemError::InvalidInput { name: "epoch", value: tdb_s.to_string(), reason: "must be finite" });
        }
        if tdb_s < self.start_tdb_s || tdb_s > self.end_tdb_s {
            let s = |t: f64| time::to_utc_string(time::from_tdb_seconds(t));
            return Err(EphemError::OutOfRange { date: s(tdb_s), start: s(self.start_tdb_s), end: s(self.end_tdb_s) });
        }
        Ok(())
    }

    /// The geocentric Moon state and Sun position at `tdb_s`.
    pub fn geometry(&self, tdb_s: TdbSeconds) -> Result<Geometry> {
        self.check_epoch(tdb_s)?;
        Ok(self.geometry_unchecked(tdb_s))
    }

    /// [`Self::geometry`] for an epoch the caller has checked (a propagation's right-hand side).
    pub(crate) fn geometry_unchecked(&self, tdb_s: TdbSeconds) -> Geometry {
        let (rm, vm) = self.moon.eval::<true>(tdb_s);
        let (re, ve) = self.earth.eval::<true>(tdb_s);
        let (rb, _) = self.emb.eval::<false>(tdb_s);
        let (rs, _) = self.sun.eval::<false>(tdb_s);
        let moon = State { r_km: sub(rm, re), v_kms: sub(vm, ve) };
        // Sun - Earth = (Sun - SSB) - (EMB - SSB) - (Earth - EMB).
        let sun_r_km = sub(sub(rs, rb), re);
        Geometry { moon, sun_r_km }
    }

    /// The geocentric Moon's position (km) at a checked epoch.
    pub(crate) fn moon_position_unchecked(&self, tdb_s: TdbSeconds) -> Vec3 {
        sub(self.moon.eval::<false>(tdb_s).0, self.earth.eval::<false>(tdb_s).0)
    }

    /// The geocentric Sun's position (km) and velocity (km/s) at a checked epoch.
    pub(crate) fn sun_state_unchecked(&self, tdb_s: TdbSeconds) -> (Vec3, Vec3) {
        self.sun_state_moved_unchecked(tdb_s, 0.0)
    }

    /// The geocentric Sun moved along its orbit by `tau_s` (km, km/s): the Sun relative to the
    /// Earth-Moon barycentre at `tdb_s + tau_s`, the Earth relative to the barycentre at
    /// `tdb_s` (the Earth's monthly offset follows the Moon, which stays), both epochs checked.
    /// `tau_s = 0` is [`Self::sun_state_unchecked`] bit for bit.
    pub(crate) fn sun_state_moved_unchecked(&self, tdb_s: TdbSeconds, tau_s: f64) -> (Vec3, Vec3) {
        let (re, ve) = self.earth.eval::<true>(tdb_s);
        let (rs, vs) = self.sun_wrt_emb_unchecked(tdb_s + tau_s);
        (sub(rs, re), sub(vs, ve))
    }

    /// The Sun relative to the Earth-Moon barycentre (km, km/s) at a checked epoch.
    pub(crate) fn sun_wrt_emb_unchecked(&self, tdb_s: TdbSeconds) -> (Vec3, Vec3) {
        let (rb, vb) = self.emb.eval::<true>(tdb_s);
        let (rs, vs) = self.sun.eval::<true>(tdb_s);
        (sub(rs, rb), sub(vs, vb))
    }


    /// The NAIF ids of the segments read (Moon, Earth, Earth-Moon barycentre, Sun).
    pub fn bodies(&self) -> [i32; 4] {
        [self.moon.body, self.earth.body, self.emb.body, self.sun.body]
    }

    /// The solar phase at `tdb_s`, deg in [0, 360).
    pub fn phase_deg(&self, tdb_s: TdbSeconds) -> Result<f64> {
        Ok(self.geometry(tdb_s)?.phase_deg())
    }

    /// The solar phase (deg, in [0, 360)) at every epoch of `tdb_s`, into `out` (same length);
    /// the first bad epoch stops it with its error.
    pub fn phase_deg_into(&self, tdb_s: &[TdbSeconds], out: &mut [f64]) -> Result<()> {
        same_length(tdb_s.len(), out.len())?;
        for (t, o) in tdb_s.iter().zip(out.iter_mut()) {
            *o = self.geometry(*t)?.phase_deg();
        }
        Ok(())
    }

    /// The fast UTC -> TDB table over the kernel's days (built once).
    fn utc_table(&self) -> &time::UtcTable {
        self.utc_table.get_or_init(|| {
            // TDB runs ahead of Unix time by < 2 min over DE421's range: a day of margin.
            let day = |tdb: f64| ((tdb + 946_728_000.0) / 86_400.0).floor() as i64;
            time::UtcTable::new(day(self.start_tdb_s) - 1, day(self.end_tdb_s) + 1)
        })
    }

    /// TDB seconds of Unix times in nanoseconds (UTC, as numpy's `datetime64[ns]`), into
    /// `out`: exact (hifitime) for small batches, through [`time::UtcTable`] (to 1e-6 s) for
    /// batches of [`TABLE_MIN_DATES`] or more.
    pub fn tdb_from_unix_ns_into(&self, ns: &[i64], out: &mut [TdbSeconds]) {
        if ns.len() >= TABLE_MIN_DATES {
            let table = self.utc_table();
            for (n, o) in ns.iter().zip(out.iter_mut()) {
                *o = table.tdb_from_unix_ns(*n).unwrap_or_else(|| time::tdb_from_unix_ns(*n));
            }
        } else {
            for (n, o) in ns.iter().zip(out.iter_mut()) {
                *o = time::tdb_from_unix_ns(*n);
            }
        }
    }

    /// The solar phase (deg) at Unix times in nanoseconds (UTC), in parallel chunks of
    /// [`PHASE_CHUNK`] dates (fixed, so the result does not depend on the thread count).
    pub fn phase_deg_unix_ns(&self, ns: &[i64]) -> Result<Vec<f64>> {
        use rayon::prelude::*;
        let mut out = vec![0.0; ns.len()];
        out.par_chunks_mut(PHASE_CHUNK)
            .zip(ns.par_chunks(PHASE_CHUNK))
            .try_for_each(|(o, n)| self.phase_deg_unix_ns_into(n, o))?;
        Ok(out)
    }

    /// The solar phase (deg) at Unix times in nanoseconds (UTC), into `out` (same length).
    pub fn phase_deg_unix_ns_into(&self, ns: &[i64], out: &mut [f64]) -> Result<()> {
        same_length(ns.len(), out.len())?;
        self.tdb_from_unix_ns_into(ns, out);
        for o in out.iter_mut() {
            *o = self.geometry(*o)?.phase_deg();
        }
        Ok(())
    }
}
