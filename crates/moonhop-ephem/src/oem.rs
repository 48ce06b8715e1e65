//! CCSDS Orbit Ephemeris Messages (OEM 2.0, KVN: CCSDS 502.0-B-2 / B-3, section 5), the
//! interchange form of a flown trajectory that GMAT and STK read.
//!
//! A message is a header (`CCSDS_OEM_VERS = 2.0`, comments, `CREATION_DATE`, `ORIGINATOR`)
//! and one or more segments, each a metadata block (`META_START` ... `META_STOP`: object,
//! centre, frame, `TIME_SYSTEM`, `START_TIME` / `STOP_TIME`, optional `USEABLE_*` times and
//! interpolation) and its data lines `epoch x y z vx vy vz` (km, km/s). Epochs are TDB
//! ([`TdbSeconds`], printed by [`crate::time::to_tdb_string`] to the microsecond), so
//! `TIME_SYSTEM` is always `TDB`; positions are printed to 1e-9 km and velocities to
//! 1e-12 km/s (fixed point). Segments are in time order and may touch (a segment may start
//! at the epoch where the previous one stops, e.g. at an impulse); epochs within a segment
//! strictly increase.
//!
//! [`write_oem`] takes any states; [`shot_segments`] turns a chain flown with the Moon's
//! gravity into one segment per leg ([`crate::sampling::sample_nodes`]).

use crate::ephemeris::Ephemeris;
use crate::error::{EphemError, Result};
use crate::sampling::{Sampling, sample_nodes};
use crate::shoot::{NodeKind, Shot};
use crate::time::{TdbSeconds, to_tdb_string, to_utc_string};
use moonhop_core::Tolerances;
use std::io::Write;
use std::path::Path;

/// How a reader should interpolate between the states of a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Lagrange polynomials of this degree over the positions and velocities.
    Lagrange(u32),
    /// Hermite polynomials of this degree (positions with their velocities).
    Hermite(u32),
}

impl Interpolation {
    fn keyword(self) -> (&'static str, u32) {
        match self {
            Interpolation::Lagrange(d) => ("LAGRANGE", d),
            Interpolation::Hermite(d) => ("HERMITE", d),
        }
    }

    /// The states a reader needs around an epoch: `degree + 1` (Lagrange) or
    /// `(degree + 1) / 2` (Hermite).
    pub fn points(self) -> usize {
        match self {
            Interpolation::Lagrange(d) => d as usize + 1,
            Interpolation::Hermite(d) => (d as usize).div_ceil(2),
        }
    }
}

/// What every segment of a message shares, and the message's header.
#[derive(Debug, Clone, PartialEq)]
pub struct OemHeader {
    pub originator: String,
    /// `CREATION_DATE`, UTC (ISO 8601).
    pub creation_date: String,
    pub object_name: String,
    pub object_id: String,
    /// `CENTER_NAME`, e.g. `EARTH`.
    pub center_name: String,
    /// `REF_FRAME`, e.g. `ICRF`.
    pub ref_frame: String,
    pub interpolation: Option<Interpolation>,
    /// `COMMENT` lines of the header.
    pub comments: Vec<String>,
}

impl OemHeader {
    /// A header for `object_name` / `object_id`: Earth-centred, ICRF, degree-7 Lagrange
    /// interpolation, originator `moonhop`, created now.
    pub fn new(object_name: &str, object_id: &str) -> Self {
        let now = hifitime::Epoch::now().map(to_utc_string).unwrap_or_else(|_| "1970-01-01T00:00:00.000Z".to_string());
        Self {
            originator: "moonhop".into(),
            creation_date: now,
            object_name: object_name.into(),
            object_id: object_id.into(),
            center_name: "EARTH".into(),
            ref_frame: "ICRF".into(),
            interpolation: Some(Interpolation::Lagrange(7)),
            comments: Vec::new(),
        }
    }
}

/// One segment: its states (TDB s, geocentric [x, y, z, vx, vy, vz] km, km/s in the header's
/// frame), its `COMMENT` lines and optionally its useable interval.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OemSegment {
    pub comments: Vec<String>,
    pub states: Vec<(TdbSeconds, [f64; 6])>,
    pub useable: Option<(TdbSeconds, TdbSeconds)>,
}

fn bad(name: &'static str, value: impl std::fmt::Display, reason: &'static str) -> EphemError {
    EphemError::InvalidInput { name, value: value.to_string(), reason }
}

/// A KVN value: printable ASCII, one line, not empty.
fn check_value(name: &'static str, v: &str) -> Result<()> {
    if v.trim().is_empty() || !v.bytes().all(|b| (0x20..0x7f).contains(&b)) {
        return Err(bad(name, format!("{v:?}"), "must be non-empty printable ASCII on one line"));
    }
    Ok(())
}

fn check_comment(c: &str) -> Result<()> {
    if !c.bytes().all(|b| (0x20..0x7f).contains(&b)) {
        return Err(bad("comment", format!("{c:?}"), "must be printable ASCII on one line"));
    }
    Ok(())
}

/// Checks a message before it is written.
fn validate(header: &OemHeader, segments: &[OemSegment]) -> Result<()> {
    for (name, v) in [
        ("originator", &header.originator),
        ("creation_date", &header.creation_date),
        ("object_name", &header.object_name),
        ("object_id", &header.object_id),
        ("center_name", &header.center_name),
        ("ref_frame", &header.ref_frame),
    ] {
        check_value(name, v)?;
    }
    header.comments.iter().try_for_each(|c| check_comment(c))?;
    if let Some(i) = header.interpolation
        && !(1..=32).contains(&i.keyword().1)
    {
        return Err(bad("interpolation_degree", i.keyword().1, "must be in 1..=32"));
    }
    if segments.is_empty() {
        return Err(bad("segments", 0, "a message needs at least one segment"));
    }
    let mut last_stop = f64::NEG_INFINITY;
    for (k, s) in segments.iter().enumerate() {
        s.comments.iter().try_for_each(|c| check_comment(c))?;
        let need = header.interpolation.map_or(1, |i| i.points());
        if s.states.len() < need {
            return Err(bad("segment states", format!("segment {k}: {}", s.states.len()), "fewer than the interpolation needs"));
        }
        if s.states.iter().any(|(t, y)| !t.is_finite() || y.iter().any(|x| !x.is_finite())) {
            return Err(bad("segment states", format!("segment {k}"), "epochs and states must be finite"));
        }
        // Strictly increasing as printed (to the microsecond).
        let labels: Vec<String> = s.states.iter().map(|(t, _)| to_tdb_string(*t)).collect();
        if labels.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad("segment epochs", format!("segment {k}"), "must increase by at least a microsecond"));
        }
        let (start, stop) = (s.states[0].0, s.states[s.states.len() - 1].0);
        if let Some((a, b)) = s.useable
            && !(a >= start && b <= stop && a <= b)
        {
            return Err(bad("useable", format!("segment {k}: {a} .. {b}"), "must lie within the segment's epochs"));
        }
        let (ua, ub) = s.useable.unwrap_or((start, stop));
        if ua < last_stop {
            return Err(bad("segments", format!("segment {k}"), "must be in time order, not overlapping"));
        }
        last_stop = ub;
    }
    Ok(())
}

/// Writes the message of `header` and `segments` to `w` (KVN, OEM 2.0). The message is
/// checked first (values on one line, states finite, epochs increasing, segments in order and
/// long enough for the interpolation): an `InvalidInput` names what is wrong and nothing is
/// written.
/// A failed write is [`EphemError::Write`] (with an empty path: the writer's).
pub fn write_oem<W: Write>(w: &mut W, header: &OemHeader, segments: &[OemSegment]) -> Result<()> {
    validate(header, segments)?;
    write_checked(w, header, segments).map_err(|e| EphemError::Write { path: std::path::PathBuf::new(), reason: e.to_string() })
}

fn write_checked<W: Write>(w: &mut W, header: &OemHeader, segments: &[OemSegment]) -> std::io::Result<()> {
    writeln!(w, "CCSDS_OEM_VERS = 2.0")?;
    for c in &header.comments {
        writeln!(w, "COMMENT {c}")?;
    }
    writeln!(w, "CREATION_DATE = {}", header.creation_date)?;
    writeln!(w, "ORIGINATOR = {}", header.originator)?;
    for s in segments {
        let (start, stop) = (s.states[0].0, s.states[s.states.len() - 1].0);
        writeln!(w)?;
        writeln!(w, "META_START")?;
        for c in &s.comments {
            writeln!(w, "COMMENT {c}")?;
        }
        writeln!(w, "OBJECT_NAME = {}", header.object_name)?;
        writeln!(w, "OBJECT_ID = {}", header.object_id)?;
        writeln!(w, "CENTER_NAME = {}", header.center_name)?;
        writeln!(w, "REF_FRAME = {}", header.ref_frame)?;
        writeln!(w, "TIME_SYSTEM = TDB")?;
        writeln!(w, "START_TIME = {}", to_tdb_string(start))?;
        if let Some((a, b)) = s.useable {
            writeln!(w, "USEABLE_START_TIME = {}", to_tdb_string(a))?;
            writeln!(w, "USEABLE_STOP_TIME = {}", to_tdb_string(b))?;
        }
        writeln!(w, "STOP_TIME = {}", to_tdb_string(stop))?;
        if let Some(i) = header.interpolation {
            let (m, d) = i.keyword();
            writeln!(w, "INTERPOLATION = {m}")?;
            writeln!(w, "INTERPOLATION_DEGREE = {d}")?;
        }
        writeln!(w, "META_STOP")?;
        writeln!(w)?;
        for (t, y) in &s.states {
            writeln!(
                w,
                "{} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12}",
                to_tdb_string(*t),
                y[0],
                y[1],
                y[2],
                y[3],
                y[4],
                y[5]
            )?;
        }
    }
    w.flush()
}

/// The message as text ([`write_oem`]).
pub fn to_oem_string(header: &OemHeader, segments: &[OemSegment]) -> Result<String> {
    let mut buf = Vec::new();
    write_oem(&mut buf, header, segments)?;
    Ok(String::from_utf8(buf).expect("the message is ASCII"))
}

/// Writes the message to the file `path` (replaced if it exists): the text goes to a
/// temporary file beside it, renamed into place once complete.
pub fn write_oem_file(path: &Path, header: &OemHeader, segments: &[OemSegment]) -> Result<()> {
    let text = to_oem_string(header, segments)?;
    let io = |e: std::io::Error| EphemError::Write { path: path.to_path_buf(), reason: e.to_string() };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".part");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// Segments from arcs of states (one segment each, its comment the arc's label).
pub fn segments_from_arcs(arcs: Vec<Vec<(TdbSeconds, [f64; 6])>>, labels: &[String]) -> Vec<OemSegment> {
    arcs.into_iter()
        .enumerate()
        .map(|(k, states)| OemSegment { comments: labels.get(k).cloned().into_iter().collect(), states, useable: None })
        .collect()
}

/// A thrust flight's samples as OEM segments, one per thrust segment (the thrust, so the
/// acceleration, jumps between them and an interpolator must not straddle the jump): samples
/// (TDB s, state, the index of the segment flown from there) in time order; each OEM segment
/// runs from its first sample to the next segment's first (the boundary is in both), its
/// comment `arc k of the arc table` (from 1). A segment with a single sample (the last one's
/// end, or a zero-length arc) is left out.
pub fn thrust_arc_segments(samples: &[(TdbSeconds, [f64; 6], usize)]) -> Vec<OemSegment> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < samples.len() {
        let k = samples[start].2;
        let end = samples[start..].iter().position(|s| s.2 != k).map_or(samples.len(), |p| start + p);
        let stop = (end + 1).min(samples.len());
        if stop - start >= 2 {
            let states = samples[start..stop].iter().map(|s| (s.0, s.1)).collect();
            out.push(OemSegment { comments: vec![format!("arc {} of the arc table", k + 1)], states, useable: None });
        }
        start = end;
    }
    out
}

/// A chain flown with the Moon's gravity as OEM segments: one per leg, from a periapsis to the
/// next ([`sample_nodes`], sampled by `sampling`), each with a comment naming its ends.
pub fn shot_segments(eph: &Ephemeris, shot: &Shot, sampling: &Sampling, tol: &Tolerances) -> Result<Vec<OemSegment>> {
    let arcs = sample_nodes(eph, &shot.nodes, sampling, tol)?;
    Ok(segments_from_arcs(arcs, &leg_labels(shot)))
}

/// `leg k: release -> flyby` for each leg of a flown chain (the kinds of the nodes that end
/// its arcs); a chain from a release state first has `release arc: deployment -> flyby`.
pub fn leg_labels(shot: &Shot) -> Vec<String> {
    let ends: Vec<NodeKind> = shot.nodes.iter().map(|n| n.kind).filter(|k| *k != NodeKind::Free).collect();
    let deploy = usize::from(ends.first() == Some(&NodeKind::Deploy));
    ends.windows(2)
        .enumerate()
        .map(|(k, w)| match k < deploy {
            true => format!("release arc: {} -> {}", w[0].name(), w[1].name()),
            false => format!("leg {}: {} -> {}", k + 1 - deploy, w[0].name(), w[1].name()),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    /// The samples of three thrust segments give three OEM segments that share their
    /// boundary samples; a last sample alone (the end) makes none.
    #[test]
    fn thrust_arcs_share_their_boundaries() {
        let y = [1.0; 6];
        let s = [(0.0, y, 0), (1.0, y, 0), (2.0, y, 1), (3.0, y, 1), (4.0, y, 2), (5.0, y, 2)];
        let segs = super::thrust_arc_segments(&s);
        let times: Vec<Vec<f64>> = segs.iter().map(|g| g.states.iter().map(|x| x.0).collect()).collect();
        assert_eq!(times, vec![vec![0.0, 1.0, 2.0], vec![2.0, 3.0, 4.0], vec![4.0, 5.0]]);
        assert_eq!(segs[1].comments, vec!["arc 2 of the arc table".to_string()]);
        assert!(super::thrust_arc_segments(&[(0.0, y, 0), (1.0, y, 1)]).len() == 1);
    }

    use super::*;

    fn header() -> OemHeader {
        OemHeader { creation_date: "2026-01-01T00:00:00.000Z".into(), comments: vec!["a test".into()], ..OemHeader::new("MOONHOP TEST", "2026-000A") }
    }

    fn states(t0: f64, n: usize) -> Vec<(f64, [f64; 6])> {
        (0..n).map(|i| (t0 + 60.0 * i as f64, [7000.0 + i as f64, -1.5e-9, 1.0 / 3.0, 0.0, 7.5, -1e-13])).collect()
    }

    /// The layout of CCSDS 502.0-B-2 section 5: header keywords, one metadata block per
    /// segment, data lines of an epoch and six numbers.
    #[test]
    fn regress_kvn_layout() {
        let segs = vec![
            OemSegment { comments: vec!["leg 1".into()], states: states(0.0, 8), useable: None },
            OemSegment { comments: vec![], states: states(420.0, 8), useable: Some((480.0, 800.0)) },
        ];
        let text = to_oem_string(&header(), &segs).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(&lines[..4], ["CCSDS_OEM_VERS = 2.0", "COMMENT a test", "CREATION_DATE = 2026-01-01T00:00:00.000Z", "ORIGINATOR = moonhop"]);
        assert_eq!(lines.iter().filter(|l| **l == "META_START").count(), 2);
        assert!(text.contains(
            "META_START\nCOMMENT leg 1\nOBJECT_NAME = MOONHOP TEST\nOBJECT_ID = 2026-000A\nCENTER_NAME = EARTH\nREF_FRAME = ICRF\nTIME_SYSTEM = TDB\n\
             START_TIME = 2000-01-01T12:00:00.000000\nSTOP_TIME = 2000-01-01T12:07:00.000000\nINTERPOLATION = LAGRANGE\nINTERPOLATION_DEGREE = 7\nMETA_STOP\n"
        ));
        assert!(text.contains("USEABLE_START_TIME = 2000-01-01T12:08:00.000000\nUSEABLE_STOP_TIME = 2000-01-01T12:13:20.000000\nSTOP_TIME"));
        assert!(text.contains("\n2000-01-01T12:00:00.000000 7000.000000000 -0.000000001 0.333333333 0.000000000000 7.500000000000 -0.000000000000\n"));
        let data: Vec<&&str> = lines.iter().filter(|l| l.starts_with("2000-")).collect();
        assert_eq!(data.len(), 16);
        assert!(data.iter().all(|l| l.split(' ').count() == 7));
    }

    #[test]
    fn bad_messages_are_refused() {
        let ok = || OemSegment { comments: vec![], states: states(0.0, 8), useable: None };
        let cases: Vec<(OemHeader, Vec<OemSegment>)> = vec![
            (OemHeader { object_name: "two\nlines".into(), ..header() }, vec![ok()]),
            (OemHeader { center_name: " ".into(), ..header() }, vec![ok()]),
            (OemHeader { comments: vec!["é".into()], ..header() }, vec![ok()]),
            (OemHeader { interpolation: Some(Interpolation::Lagrange(0)), ..header() }, vec![ok()]),
            (header(), vec![]),
            (header(), vec![OemSegment { states: states(0.0, 7), ..ok() }]),
            (header(), vec![OemSegment { states: { let mut s = states(0.0, 8); s[3].1[4] = f64::NAN; s }, ..ok() }]),
            (header(), vec![OemSegment { states: { let mut s = states(0.0, 8); s[3].0 = s[2].0 + 1e-7; s }, ..ok() }]),
            (header(), vec![OemSegment { useable: Some((-1.0, 60.0)), ..ok() }]),
            (header(), vec![ok(), ok()]),
        ];
        for (h, s) in cases {
            let e = to_oem_string(&h, &s).unwrap_err();
            assert!(matches!(e, EphemError::InvalidInput { .. }), "{e}");
        }
        // Touching segments are fine; with no interpolation one state is enough.
        assert!(to_oem_string(&header(), &[ok(), OemSegment { states: states(420.0, 8), ..ok() }]).is_ok());
        assert!(to_oem_string(&OemHeader { interpolation: None, ..header() }, &[OemSegment { states: states(0.0, 1), ..ok() }]).is_ok());
        assert_eq!(Interpolation::Hermite(5).points(), 3);
    }

    /// The Coo leg from a 1.2 km/s release on the Artemis I date, flown with the Moon's
    /// gravity, as a message: one segment from the release to the final periapsis (their
    /// states), every node's epoch a sample with the node's state, and the B-plane of each
    /// periapsis of the size of its hyperbola's impact parameter.
    #[test]
    fn val_a_flown_leg_as_a_message() {
        use crate::chain::patched;
        use crate::leg::{Settings as LegSettings, TableLeg, tests_kernel};
        use crate::shoot::{NodeKind, Settings as ShootSettings, shoot};
        use moonhop_core::Subscript;
        let eph = tests_kernel();
        let t0 = crate::time::parse_tdb_seconds("2022-11-16T06:47:44Z").unwrap();
        let legs = [TableLeg {
            name: "Coo".into(),
            vinf_kms: 1.2,
            departure: Subscript::Outward,
            theta0_deg: 86.955935,
            lat0_deg: -20.49201,
            tof_days: 77.001607,
            vinf_f_kms: 0.778663,
        }];
        let p = patched(&eph, t0, &legs, 100.0, &LegSettings::default()).unwrap();
        let set = ShootSettings::default();
        let shot = shoot(&eph, t0, &p, &set).unwrap();
        let segs = shot_segments(&eph, &shot, &Sampling::default(), &set.tol).unwrap();
        assert_eq!(segs.len(), 1);
        assert_eq!(segs[0].comments, ["leg 1: release -> end"]);
        let (first, last) = (shot.nodes[0], shot.nodes[shot.nodes.len() - 1]);
        assert_eq!(segs[0].states[0], (first.tdb_s, first.y_out));
        assert_eq!(*segs[0].states.last().unwrap(), (last.tdb_s, last.y_in));
        for n in shot.nodes.iter().filter(|n| n.kind == NodeKind::Free) {
            assert!(segs[0].states.contains(&(n.tdb_s, n.y_out)));
        }
        let text = to_oem_string(&OemHeader::new("MOONHOP COO", "2022-999A"), &segs).unwrap();
        assert_eq!(text.matches("META_START").count(), 1);
        assert_eq!(text.lines().filter(|l| l.starts_with("202")).count(), segs[0].states.len());
        let mu = crate::bodies::Gm::DE421.moon;
        for pa in &shot.periapses {
            let rp = pa.alt_km + moonhop_core::constants::R_MOON;
            let vinf = if pa.kind == NodeKind::Start { pa.vinf_out_kms } else { pa.vinf_in_kms };
            let b = rp * (1.0 + 2.0 * mu / (rp * vinf * vinf)).sqrt();
            assert!((pa.b_t_km.hypot(pa.b_r_km) - b).abs() < 1e-6 * b, "{pa:?}");
        }
    }

    #[test]
    fn files_are_written_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("moonhop-oem-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.oem");
        let seg = OemSegment { comments: vec![], states: states(0.0, 8), useable: None };
        write_oem_file(&p, &header(), std::slice::from_ref(&seg)).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), to_oem_string(&header(), &[seg.clone()]).unwrap());
        let e = write_oem_file(&dir.join("no/such/dir.oem"), &header(), &[seg]).unwrap_err();
        assert!(matches!(e, EphemError::Write { .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
