//! Row filters of `moonhop query` (and the status filter of `Database.query`).
//!
//! Family patterns are the language of [`moonhop_families::pattern`] (globs and `re:` regexes
//! on the whole name, lists); this module only reports their errors under the CLI's flag.
//! Statuses are those of the schema ([`schema::STATUSES`]); by default a query keeps the
//! converged rows ([`DEFAULT_STATUS`]), `all` ([`ALL_STATUSES`]) keeps every row.

use crate::config::MAX_VINF_KMS;
use crate::error::{DbError, Result};
use crate::schema;
use moonhop_core::Subscript;
use moonhop_families::{FamilyError, FamilyPattern, Status, Transfer};

/// `vinf_kms` matches a level within this, km/s.
pub const VINF_MATCH_KMS: f64 = 1e-9;

/// The status a query keeps unless told otherwise (`moonhop query`, `Database.query`): the
/// converged rows. A database also holds the members a continuation could not converge or
/// that hit the Earth (a failed member is a row with its status, never a silent drop); they
/// are outcomes, not transfers, so a plain query leaves them out.
pub const DEFAULT_STATUS: Status = Status::Converged;
/// [`DEFAULT_STATUS`] as stored in the `status` column and as `--status` takes it.
pub const DEFAULT_STATUS_NAME: &str = DEFAULT_STATUS.as_str();
/// The status filter that keeps rows of every status (`--status all`; in Python also
/// `status=None`).
pub const ALL_STATUSES: &str = "all";

/// Parses a status filter: a stored status name ([`schema::STATUSES`]), or [`ALL_STATUSES`]
/// for every row (`None`); errors name `flag` and list the valid values.
pub fn status_filter(flag: &'static str, s: &str) -> Result<Option<Status>> {
    if s == ALL_STATUSES {
        return Ok(None);
    }
    schema::parse_status(s).map(Some).ok_or_else(|| bad(flag, s, format!("expected one of {}", status_values())))
}

/// The values a status filter takes, comma-separated: the stored statuses in schema order,
/// then [`ALL_STATUSES`].
pub fn status_values() -> String {
    let mut names: Vec<&str> = schema::STATUSES.iter().map(|s| s.as_str()).collect();
    names.push(ALL_STATUSES);
    names.join(", ")
}

/// A conjunction of filters; `None` passes everything. [`Query::default`] is `moonhop query`
/// without flags: every converged row ([`DEFAULT_STATUS`]).
#[derive(Debug, Clone)]
pub struct Query {
    /// Family name pattern.
    pub family: Option<FamilyPattern>,
    /// Departure v-infinity level, km/s.
    pub vinf_kms: Option<f64>,
    /// theta0 range, deg; `lo > hi` wraps through 0 (e.g. 350:10).
    pub theta0_deg: Option<(f64, f64)>,
    /// TOF range, days.
    pub tof_days: Option<(f64, f64)>,
    /// Departure subscript.
    pub departure: Option<Subscript>,
    /// Arrival subscript.
    pub arrival: Option<Subscript>,
    /// Row status; `None` for every status.
    pub status: Option<Status>,
}

impl Default for Query {
    /// No filter but the status: [`DEFAULT_STATUS`].
    fn default() -> Self {
        Self {
            family: None,
            vinf_kms: None,
            theta0_deg: None,
            tof_days: None,
            departure: None,
            arrival: None,
            status: Some(DEFAULT_STATUS),
        }
    }
}

fn bad(name: &'static str, value: &str, reason: impl Into<String>) -> DbError {
    DbError::InvalidArgument { name, value: value.to_string(), reason: reason.into() }
}

/// Compiles a family pattern ([`moonhop_families::pattern`]); errors name `--family`.
pub fn family_pattern(pattern: &str) -> Result<FamilyPattern> {
    family_patterns("--family", &[pattern])
}

/// Compiles a list of family patterns (any of them matches); errors name `flag`.
pub fn family_patterns<S: AsRef<str>>(flag: &'static str, patterns: &[S]) -> Result<FamilyPattern> {
    FamilyPattern::any_of(patterns).map_err(|e| match e {
        FamilyError::InvalidPattern { pattern, reason } => DbError::InvalidArgument { name: flag, value: pattern, reason },
        other => other.into(),
    })
}

/// Parses `LO:HI`: finite numbers, either side empty for an open end (returned as -inf/inf).
pub fn parse_range(name: &'static str, s: &str) -> Result<(f64, f64)> {
    let (lo, hi) = s.split_once(':').ok_or_else(|| bad(name, s, "expected LO:HI, e.g. 0:90"))?;
    let num = |x: &str, dflt: f64| -> Result<f64> {
        let x = x.trim();
        if x.is_empty() {
            return Ok(dflt);
        }
        let v: f64 = x.parse().map_err(|_| bad(name, s, format!("'{x}' is not a number")))?;
        if !v.is_finite() {
            return Err(bad(name, s, format!("'{x}' is not a finite bound (leave a side empty for an open end)")));
        }
        Ok(v)
    };
    Ok((num(lo, f64::NEG_INFINITY)?, num(hi, f64::INFINITY)?))
}

impl Query {
    /// Checks the filters: a TOF range with 0 <= LO <= HI, a v-infinity level in
    /// (0, [`MAX_VINF_KMS`]] (no database holds another), no NaN.
    pub fn validate(&self) -> Result<()> {
        if let Some((lo, hi)) = self.tof_days {
            let text = format!("{lo}:{hi}");
            if lo.is_nan() || hi.is_nan() {
                return Err(bad("--tof-days", &text, "NaN is not a bound"));
            }
            if lo > hi {
                return Err(bad("--tof-days", &text, "LO must not exceed HI"));
            }
            if hi < 0.0 || (lo.is_finite() && lo < 0.0) {
                return Err(bad("--tof-days", &text, "times of flight are positive: LO and HI must be >= 0"));
            }
        }
        if let Some((lo, hi)) = self.theta0_deg {
            if lo.is_nan() || hi.is_nan() {
                return Err(bad("--theta0-deg", &format!("{lo}:{hi}"), "NaN is not a bound"));
            }
        }
        if let Some(v) = self.vinf_kms {
            if !(v.is_finite() && v > 0.0 && v <= MAX_VINF_KMS) {
                return Err(bad("--vinf-kms", &v.to_string(), format!("must lie in (0, {MAX_VINF_KMS}] km/s")));
            }
        }
        Ok(())
    }

    /// Does row `t` pass every filter?
    pub fn matches(&self, t: &Transfer) -> bool {
        if let Some(re) = &self.family {
            if !re.is_match(&t.name) {
                return false;
            }
        }
        if let Some(v) = self.vinf_kms {
            if (t.vinf_kms - v).abs() > VINF_MATCH_KMS {
                return false;
            }
        }
        if let Some((lo, hi)) = self.theta0_deg {
            if !theta0_inside(t.theta0_deg, lo, hi) {
                return false;
            }
        }
        if let Some((lo, hi)) = self.tof_days {
            if !(t.tof_days >= lo && t.tof_days <= hi) {
                return false;
            }
        }
        if self.departure.is_some_and(|d| d != t.departure) || self.arrival.is_some_and(|a| a != t.arrival) {
            return false;
        }
        self.status.is_none_or(|s| s == t.status)
    }

    /// The rows of `rows` that pass, in order.
    pub fn apply<'a>(&self, rows: &'a [Transfer]) -> Vec<&'a Transfer> {
        rows.iter().filter(|t| self.matches(t)).collect()
    }
}

/// Is `theta_deg` (in [0, 360)) in the range `lo:hi`? Open ends (infinite) are 0 and 360; a
/// range of 360 deg or more holds every angle; otherwise both ends are taken mod 360 and
/// `lo > hi` wraps through 0 (`350:10`, also `-10:10`).
fn theta0_inside(theta_deg: f64, lo: f64, hi: f64) -> bool {
    let lo = if lo.is_finite() { lo } else { 0.0 };
    let hi = if hi.is_finite() { hi } else { 360.0 };
    if hi - lo >= 360.0 {
        return true;
    }
    let (lo, hi) = (lo.rem_euclid(360.0), hi.rem_euclid(360.0));
    if lo <= hi { theta_deg >= lo && theta_deg <= hi } else { theta_deg >= lo || theta_deg <= hi }
}

/// The human-readable table of rows (a header line even when empty).
pub fn to_table(rows: &[&Transfer]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<12} {:>10} {:>8} {:>3} {:>10} {:>12} {:>10} {:>10} {:>3} {:>10} {:>10} {:>12} {:>12} {:<16}",
        "name",
        "branch_id",
        "vinf_kms",
        "dep",
        "theta0_deg",
        "lat0_deg",
        "tof_days",
        "vinf_f_kms",
        "arr",
        "lat_f_deg",
        "miss_km",
        "perigee_km",
        "apogee_km",
        "status"
    );
    for t in rows {
        let _ = writeln!(
            s,
            "{:<12} {:>10} {:>8} {:>3} {:>10.4} {:>12.7} {:>10.4} {:>10.5} {:>3} {:>10.4} {:>10.2e} {:>12.1} {:>12.1} {:<16}",
            t.name,
            t.branch_id,
            t.vinf_kms,
            t.departure.as_char(),
            t.theta0_deg,
            t.lat0_deg,
            t.tof_days,
            t.vinf_f_kms,
            t.arrival.as_char(),
            t.lat_f_deg,
            t.miss_km,
            t.perigee_km,
            t.apogee_km,
            t.status.as_str()
        );
    }
    s
}
