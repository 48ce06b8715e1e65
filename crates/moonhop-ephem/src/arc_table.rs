//! Thrust arcs typed as a table (issue 27's "arc table typed by the user"): a duration and two
//! inertial angles per arc, as Horyu-VI's trajectory paper prints its designs (its Tables
//! 1–3), turned into [`crate::thrust`] segments.
//!
//! **Angles.** The paper's Eq. (4) writes the thrust of arc `i` in its inertial geocentric frame
//! as `F (cos a cos b, sin a cos b, sin b)`: `alpha` an azimuth in the frame's x-y plane from
//! +x towards +y, `beta` an elevation above that plane towards +z. That frame is the one of its
//! Eq. (2) and of the release elements of its Eq. (1), whose inclination of 28.61 deg is the
//! launch site's latitude: the Earth's equator and equinox, EME2000, taken as ICRF here as the
//! elements are ([`crate::release`]). So an arc is a [`ThrustFrame::Icrf`] segment with
//! `u = throttle (cos a cos b, sin a cos b, sin b)`.
//!
//! **Table text.** One arc per line: `duration_days alpha_deg beta_deg [throttle]`, the fields
//! separated by white space or commas; the throttle (in [0, 1]) is 1 when left out, and 0 makes
//! the arc a coast (its angles are then ignored). Blank lines and everything after a `#` are
//! skipped, and so is a first line that does not start with a number (a header). The paper
//! flies no coasts ("No coasting arcs are considered"): its tables have three columns.

use crate::error::{EphemError, Result};
use crate::thrust::{Segment, ThrustFrame};

/// One arc of a table: a duration and a direction in ICRF by two angles (see the module's
/// notes), at a throttle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arc {
    pub duration_days: f64,
    /// Azimuth in the ICRF x-y plane from +x towards +y, deg.
    pub alpha_deg: f64,
    /// Elevation above the ICRF x-y plane, deg in [-90, 90].
    pub beta_deg: f64,
    /// In [0, 1]; 0 is a coast.
    pub throttle: f64,
}

impl Arc {
    /// An arc at full throttle.
    pub const fn full(duration_days: f64, alpha_deg: f64, beta_deg: f64) -> Self {
        Self { duration_days, alpha_deg, beta_deg, throttle: 1.0 }
    }

    /// The unit direction `(cos a cos b, sin a cos b, sin b)`, ICRF.
    pub fn direction(&self) -> [f64; 3] {
        let (sa, ca) = self.alpha_deg.to_radians().sin_cos();
        let (sb, cb) = self.beta_deg.to_radians().sin_cos();
        [ca * cb, sa * cb, sb]
    }

    /// Checks the arc: finite numbers, `duration_days >= 0`, `|beta_deg| <= 90`, the throttle
    /// in [0, 1].
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, v: f64, reason: &'static str| EphemError::InvalidInput { name, value: v.to_string(), reason };
        for (name, v) in [("duration_days", self.duration_days), ("alpha_deg", self.alpha_deg), ("beta_deg", self.beta_deg), ("throttle", self.throttle)] {
            if !v.is_finite() {
                return Err(bad(name, v, "must be finite"));
            }
        }
        if self.duration_days < 0.0 {
            return Err(bad("duration_days", self.duration_days, "must be >= 0"));
        }
        if self.beta_deg.abs() > 90.0 {
            return Err(bad("beta_deg", self.beta_deg, "must lie in [-90, 90]"));
        }
        if !(0.0..=1.0).contains(&self.throttle) {
            return Err(bad("throttle", self.throttle, "must lie in [0, 1]"));
        }
        Ok(())
    }

    /// The thrust segment of the arc (a coast at throttle 0), after [`Self::validate`].
    pub fn to_segment(&self) -> Result<Segment> {
        self.validate()?;
        let duration_s = self.duration_days * 86_400.0;
        if self.throttle == 0.0 {
            return Ok(Segment::coast(duration_s));
        }
        Ok(Segment { frame: ThrustFrame::Icrf, u: self.direction().map(|x| self.throttle * x), duration_s })
    }
}

impl Arc {
    /// The arc of an ICRF segment (the inverse of [`Arc::to_segment`]: the throttle `|u|`, the
    /// angles of `u`'s direction; a coast at throttle 0 with angles 0). An error for a segment
    /// in another frame (its direction is not fixed in ICRF).
    pub fn from_segment(segment: &Segment) -> Result<Self> {
        if segment.frame != ThrustFrame::Icrf && segment.throttle() > 0.0 {
            return Err(EphemError::InvalidInput { name: "segment frame", value: format!("{:?}", segment.frame), reason: "an arc table holds ICRF directions only" });
        }
        let duration_days = segment.duration_s / 86_400.0;
        let throttle = segment.throttle();
        if throttle == 0.0 {
            return Ok(Self { duration_days, alpha_deg: 0.0, beta_deg: 0.0, throttle: 0.0 });
        }
        let u = segment.u;
        let alpha = u[1].atan2(u[0]).to_degrees();
        Ok(Self { duration_days, alpha_deg: if alpha < 0.0 { alpha + 360.0 } else { alpha }, beta_deg: (u[2] / throttle).clamp(-1.0, 1.0).asin().to_degrees(), throttle: throttle.min(1.0) })
    }
}

/// The segments of a list of arcs, in order.
pub fn to_segments(arcs: &[Arc]) -> Result<Vec<Segment>> {
    arcs.iter().map(Arc::to_segment).collect()
}

/// Reads an arc table (see the module's notes); an error names the line.
pub fn parse(text: &str) -> Result<Vec<Arc>> {
    let mut arcs = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(|c: char| c == ',' || c.is_whitespace()).filter(|f| !f.is_empty()).collect();
        let numbers: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        if arcs.is_empty() && numbers[0].is_none() && k == first_content_line(text) {
            continue;
        }
        let at = |reason: &'static str| EphemError::InvalidInput { name: "arc table", value: format!("line {}: {:?}", k + 1, raw.trim()), reason };
        if !(3..=4).contains(&fields.len()) {
            return Err(at("an arc is `duration_days alpha_deg beta_deg [throttle]`"));
        }
        let Some(n) = numbers.iter().copied().collect::<Option<Vec<f64>>>() else {
            return Err(at("a field is not a number"));
        };
        let arc = Arc { duration_days: n[0], alpha_deg: n[1], beta_deg: n[2], throttle: n.get(3).copied().unwrap_or(1.0) };
        arc.validate().map_err(|e| match e {
            EphemError::InvalidInput { name, value, reason } => {
                EphemError::InvalidInput { name: "arc table", value: format!("line {}: {name} = {value}", k + 1), reason }
            }
            e => e,
        })?;
        arcs.push(arc);
    }
    Ok(arcs)
}

/// Index of the first line with content (not blank, not only a comment).
fn first_content_line(text: &str) -> usize {
    text.lines().position(|l| !l.split('#').next().unwrap_or("").trim().is_empty()).unwrap_or(0)
}

/// Horyu-VI's Table 1, "Design variable values for the trajectory with theta_sm0 = -5.78 deg"
/// (the Sun moved by -30 deg, [`crate::sun_moved`]), as the paper prints it: `Δt (day)`,
/// `α (deg)`, `β (deg)`; 81.539 d in all.
pub const HORYU_VI_TABLE_1: &str = "\
# Horyu-VI trajectory paper, Table 1 (theta_sm0 = -5.78 deg)
duration_days alpha_deg beta_deg
2.849  112.106 11.059
18.899 129.573  0.563
19.989 124.637  0.009
22.069 131.268 48.833
10.607 172.478 69.616
7.126  159.338  0.099
";

/// Horyu-VI's Table 2 (theta_sm0 = 27.5 deg, the paper's Fig. 6: 165.9 d), as printed.
pub const HORYU_VI_TABLE_2: &str = "\
# Horyu-VI trajectory paper, Table 2 (theta_sm0 = 27.5 deg)
duration_days alpha_deg beta_deg
16.886  129.248 21.155
11.009  113.292 27.056
21.104 -104.280 18.406
42.540   51.244 48.687
49.601   73.611  0.435
6.459   -53.544  7.504
10.650  -77.522 -4.959
7.699  -176.076  5.307
";

/// Horyu-VI's Table 3 (theta_sm0 = -63 deg, the paper's Fig. 7: 468.1 d), as printed.
pub const HORYU_VI_TABLE_3: &str = "\
# Horyu-VI trajectory paper, Table 3 (theta_sm0 = -63 deg)
duration_days alpha_deg beta_deg
4.112  -169.676  57.919
14.176  -71.686 -22.700
27.985  -69.839 -27.865
7.112   -48.758  -8.150
9.365   -43.015 -24.340
23.736  -14.619 -10.417
23.755    7.479  -5.122
64.520  -11.906 -54.167
65.219  170.868  30.101
14.117  137.646  16.012
54.853 -163.998 -35.248
47.469 -160.880 -17.451
42.336 -103.778  -7.758
38.809  -55.258 -12.083
25.368  -54.266 -21.555
5.182    43.908  14.801
";

#[cfg(test)]
mod tests {
    use super::*;

    /// Table 1 reads as the paper prints it: 6 arcs, 81.539 d, full throttle, no coasts; the
    /// first arc's direction written out from Eq. (4).
    #[test]
    fn val_table_1_as_printed() {
        let arcs = parse(HORYU_VI_TABLE_1).unwrap();
        assert_eq!(arcs.len(), 6);
        let total: f64 = arcs.iter().map(|a| a.duration_days).sum();
        assert!((total - 81.539).abs() < 1e-9, "{total}");
        assert_eq!(arcs[3], Arc::full(22.069, 131.268, 48.833));
        let segs = to_segments(&arcs).unwrap();
        let (a, b) = (112.106_f64.to_radians(), 11.059_f64.to_radians());
        let want = [a.cos() * b.cos(), a.sin() * b.cos(), b.sin()];
        assert!(segs[0].u.iter().zip(want).all(|(x, y)| (x - y).abs() < 1e-15), "{:?}", segs[0].u);
        assert!(segs.iter().all(|s| s.frame == ThrustFrame::Icrf && (s.throttle() - 1.0).abs() < 1e-15));
        assert_eq!(segs[5].duration_s, 7.126 * 86_400.0);
    }

    /// The three tables add up to the times of flight the paper prints with its figures
    /// (81.5, 165.9 and 468.1 d, to its 0.1 d) and have its numbers of arcs.
    #[test]
    fn val_tables_add_up_to_the_papers_times_of_flight() {
        for (text, n, tf_days) in [(HORYU_VI_TABLE_1, 6, 81.5), (HORYU_VI_TABLE_2, 8, 165.9), (HORYU_VI_TABLE_3, 16, 468.1)] {
            let arcs = parse(text).unwrap();
            let total: f64 = arcs.iter().map(|a| a.duration_days).sum();
            assert!(arcs.len() == n && (total - tf_days).abs() < 0.05, "{n} arcs, {total} d");
        }
    }

    /// Commas, comments, a throttle column and a coast.
    #[test]
    fn val_user_table_with_a_coast() {
        let arcs = parse("# mine\n\n1.5, 0, 90, 0.5\n2 10 -20 0 # coast\n").unwrap();
        assert_eq!(arcs, vec![Arc { duration_days: 1.5, alpha_deg: 0.0, beta_deg: 90.0, throttle: 0.5 }, Arc { duration_days: 2.0, alpha_deg: 10.0, beta_deg: -20.0, throttle: 0.0 }]);
        let segs = to_segments(&arcs).unwrap();
        assert!((segs[0].u[2] - 0.5).abs() < 1e-15 && segs[0].u[0].abs() < 1e-16);
        assert_eq!(segs[1], Segment::coast(2.0 * 86_400.0));
    }

    /// `from_segment` inverts `to_segment`: the Table 3 arcs (every quadrant of alpha, both
    /// signs of beta) at throttles below 1, and a coast; a velocity-frame arc is refused.
    #[test]
    fn val_from_segment_inverts_to_segment() {
        for (k, a) in parse(HORYU_VI_TABLE_3).unwrap().iter().enumerate() {
            let a = Arc { throttle: 1.0 - 0.05 * k as f64, alpha_deg: a.alpha_deg.rem_euclid(360.0), ..*a };
            let b = Arc::from_segment(&a.to_segment().unwrap()).unwrap();
            let close = |x: f64, y: f64| (x - y).abs() < 1e-11;
            assert!(close(a.duration_days, b.duration_days) && close(a.alpha_deg, b.alpha_deg) && close(a.beta_deg, b.beta_deg) && close(a.throttle, b.throttle), "{a:?} {b:?}");
        }
        assert_eq!(Arc::from_segment(&Segment::coast(86_400.0)).unwrap(), Arc { duration_days: 1.0, alpha_deg: 0.0, beta_deg: 0.0, throttle: 0.0 });
        let v = Segment { frame: ThrustFrame::EarthVelocity, u: [1.0, 0.0, 0.0], duration_s: 1.0 };
        assert!(Arc::from_segment(&v).unwrap_err().to_string().contains("ICRF directions only"));
    }

    /// Every malformed line is a one-line error naming the line.
    #[test]
    fn bad_tables_are_refused() {
        for (text, needle) in [
            ("1 2\n", "line 1: \"1 2\": an arc is"),
            ("1 2 3 4 5\n", "an arc is"),
            ("1 2 3\n1 x 3\n", "line 2: \"1 x 3\": a field is not a number"),
            ("-1 2 3\n", "line 1: duration_days = -1: must be >= 0"),
            ("1 2 91\n", "line 1: beta_deg = 91: must lie in [-90, 90]"),
            ("1 2 3 1.5\n", "throttle = 1.5: must lie in [0, 1]"),
            ("1 NaN 3\n", "alpha_deg = NaN: must be finite"),
        ] {
            let e = parse(text).unwrap_err();
            let m = e.to_string();
            assert!(matches!(e, EphemError::InvalidInput { name: "arc table", .. }) && m.contains(needle) && !m.contains('\n'), "{text:?}: {m}");
        }
        let m = Arc::full(f64::INFINITY, 0.0, 0.0).to_segment().unwrap_err().to_string();
        assert!(m.contains("invalid duration_days = inf") && !m.contains('\n'), "{m}");
    }
}
