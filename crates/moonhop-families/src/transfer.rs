//! A converged Moon-to-Moon transfer with everything a database row holds.

use crate::report::{Report, Status};
use crate::residual::miss_vector;
use crate::threads::longest_first;
use crate::naming::{family_name, revolution_breaks, revolution_days};
use moonhop_core::constants::{A_MOON, SECONDS_PER_DAY};
use moonhop_core::frames::se_rot_to_eci;
use moonhop_core::globe::decompose_arrival;
use moonhop_core::jacobi::jacobi;
use moonhop_core::propagate::{EventConfig, EventLog, Stop, propagate_events};
use moonhop_core::{Departure, Subscript, Tolerances};

/// One solution: a transfer from the Moon to the Moon.
#[derive(Debug, Clone, PartialEq)]
pub struct Transfer {
    /// Family name (SPEC §3), e.g. `BDoo`.
    pub name: String,
    /// Id of the continuation branch that produced it (0 for a direct solve).
    pub branch_id: u64,
    /// Position along its branch, from the backward end (0 for a direct solve).
    pub branch_seq: u32,
    /// Revolutions: letters in the name minus one.
    pub revs: u32,
    /// Duration of each revolution, days.
    pub rev_days: Vec<f64>,
    /// Departure v-infinity, km/s.
    pub vinf_kms: f64,
    /// Solar phase angle at departure, deg in [0, 360).
    pub theta0_deg: f64,
    /// Departure subscript.
    pub departure: Subscript,
    /// Departure latitude, deg.
    pub lat0_deg: f64,
    /// Time of flight, days.
    pub tof_days: f64,
    /// Arrival v-infinity, km/s.
    pub vinf_f_kms: f64,
    /// Arrival subscript.
    pub arrival: Subscript,
    /// Arrival latitude, deg.
    pub lat_f_deg: f64,
    /// Solar phase angle at arrival, deg in [0, 360).
    pub theta_f_deg: f64,
    /// Miss distance at arrival, km: measured by the description's own propagation (for a row
    /// without a solution, the corrector's last iterate).
    pub miss_km: f64,
    /// Lowest perigee, km (the smaller of the perigees and the end points' radii).
    pub perigee_km: f64,
    /// Highest apogee, km.
    pub apogee_km: f64,
    /// Angle of the highest apogee in `se-rot`, from the Earth→Sun direction, counter-clockwise, deg.
    pub apogee_angle_deg: f64,
    /// Jacobi constant (SPEC §1), km^2/s^2.
    pub jacobi: f64,
    /// True when this row is a 180° image that was never re-corrected in the full model.
    pub mirrored: bool,
    /// Outcome of the correction.
    pub status: Status,
    /// Newton iterations used.
    pub iterations: u32,
}

impl Transfer {
    /// The row of a correction that did not give a transfer: the departure `dep` (its
    /// v-infinity, theta0 and subscript), the corrector's last iterate (`report`: latitude,
    /// TOF, miss, status, iterations), NaN in every column that needs a solution.
    pub fn unsolved(dep: &Departure, report: &Report) -> Self {
        Self {
            name: String::new(),
            branch_id: 0,
            branch_seq: 0,
            revs: 0,
            rev_days: Vec::new(),
            vinf_kms: dep.vinf_kms,
            theta0_deg: dep.theta0_rad.to_degrees().rem_euclid(360.0),
            departure: dep.subscript,
            lat0_deg: report.lat_rad.to_degrees(),
            tof_days: report.tof_s / SECONDS_PER_DAY,
            vinf_f_kms: f64::NAN,
            arrival: dep.subscript,
            lat_f_deg: f64::NAN,
            theta_f_deg: f64::NAN,
            miss_km: report.miss_km,
            perigee_km: f64::NAN,
            apogee_km: f64::NAN,
            apogee_angle_deg: f64::NAN,
            jacobi: f64::NAN,
            mirrored: false,
            status: report.status,
            iterations: report.iterations,
        }
    }
}

/// Builds the full description of a corrected transfer (one propagation with events).
/// A perigee below `impact_radius_km` turns the status into [`Status::EarthImpact`].
pub fn describe(dep: &Departure, report: &Report, tol: &Tolerances, impact_radius_km: f64) -> Option<Transfer> {
    let d = dep.with_lat(report.lat_rad);
    let log = propagate_events(&d.state_se_rot(), d.theta0_rad, report.tof_s, tol, &DESCRIBE_EVENTS).ok()?;
    from_log(dep, report, &log, impact_radius_km)
}

/// The events a description needs: crossings and apsides, no impact stop.
const DESCRIBE_EVENTS: EventConfig = EventConfig { impact_radius_km: 0.0, approaches: false, starts_at_moon: true };

/// [`describe`] of many corrected transfers (departure, report, impact radius) at once: the
/// propagations with events through the lane-parallel integrator
/// (`moonhop_core::batch::propagate_events_many`), longest first in chunks in parallel
/// ([`crate::threads::longest_first`]), results in order.
pub fn describe_many(reqs: &[(Departure, Report, f64)], tol: &Tolerances) -> Vec<Option<Transfer>> {
    longest_first(reqs, |(_, r, _)| r.tof_s, |chunk| {
        let deps: Vec<Departure> = chunk.iter().map(|(d, r, _)| d.with_lat(r.lat_rad)).collect();
        let y0s: Vec<[f64; 4]> = deps.iter().map(Departure::state_se_rot).collect();
        let th: Vec<f64> = deps.iter().map(|d| d.theta0_rad).collect();
        let tofs: Vec<f64> = chunk.iter().map(|(_, r, _)| r.tof_s).collect();
        match moonhop_core::batch::propagate_events_many(&y0s, &th, &tofs, tol, &DESCRIBE_EVENTS) {
            Ok(logs) => chunk.iter().zip(logs).map(|((d, r, imp), log)| log.ok().and_then(|log| from_log(d, r, &log, *imp))).collect(),
            Err(_) => (0..chunk.len()).map(|_| None).collect(),
        }
    })
}

/// The description from the propagation's events (`None` unless it reached the TOF).
fn from_log(dep: &Departure, report: &Report, log: &EventLog, impact_radius_km: f64) -> Option<Transfer> {
    let d = dep.with_lat(report.lat_rad);
    if log.stop != Stop::End {
        return None;
    }
    let eci = se_rot_to_eci(report.tof_s, &log.state);
    let miss = miss_vector(d.theta0_rad, report.tof_s, &log.state);
    let arr = decompose_arrival(d.theta0_rad, report.tof_s, &eci);
    let breaks = revolution_breaks(&log.crossings, &log.apsides, arr.subscript, report.tof_s);
    let rev_days = revolution_days(&breaks, report.tof_s);
    let perigee = log.apsides.iter().filter(|a| a.perigee).map(|a| a.r_km).fold(A_MOON, f64::min);
    let (apogee, angle) = log
        .apsides
        .iter()
        .filter(|a| !a.perigee)
        .map(|a| (a.r_km, a.pos_km))
        .fold((A_MOON, None), |acc, (r, p)| if r > acc.0 { (r, Some(p)) } else { acc });
    // The Earth→Sun direction is -x in se-rot.
    let apogee_angle_deg = angle
        .map(|p: [f64; 2]| (p[1].atan2(p[0]) - std::f64::consts::PI).to_degrees().rem_euclid(360.0))
        .unwrap_or(f64::NAN);
    let mut status = report.status;
    if status == Status::Converged && perigee < impact_radius_km {
        status = Status::EarthImpact;
    }
    Some(Transfer {
        name: family_name(&rev_days, d.subscript, arr.subscript),
        branch_id: 0,
        branch_seq: 0,
        revs: (rev_days.len() - 1) as u32,
        rev_days,
        vinf_kms: d.vinf_kms,
        theta0_deg: d.theta0_rad.to_degrees().rem_euclid(360.0),
        departure: d.subscript,
        lat0_deg: d.lat_rad.to_degrees(),
        tof_days: report.tof_s / SECONDS_PER_DAY,
        vinf_f_kms: arr.vinf_kms,
        arrival: arr.subscript,
        lat_f_deg: arr.lat_rad.to_degrees(),
        theta_f_deg: arr.theta_rad.to_degrees(),
        miss_km: miss[0].hypot(miss[1]),
        perigee_km: perigee,
        apogee_km: apogee,
        apogee_angle_deg,
        jacobi: jacobi(&d.state_se_rot()),
        mirrored: false,
        status,
        iterations: report.iterations,
    })
}
