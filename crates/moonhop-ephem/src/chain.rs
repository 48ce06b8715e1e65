//! Chains in the real ephemeris (SPEC §8, patched conics).
//!
//! [`patched`]: the legs of a model chain re-converged one after the other in DE421 (massless
//! Moon, [`crate::leg::reconverge_with`]), each departing when the previous one really
//! arrives; the flybys between them are patched conics (`moonhop_chains::flyby`, in the plane
//! of the real incoming and outgoing v-infinity vectors, their 3-D angle the bend). A flyby's
//! impulse is what the real ephemeris asks on top of the ballistic legs; the hyperbola's plane
//! (normal `vin x vout`) gives its inclination to the lunar equator and the ecliptic.
//! Not here yet: the same chain with the Moon's gravity (multiple shooting between lunar
//! periapses).

use crate::ephemeris::{Ephemeris, Vec3, cross, dot};
use crate::error::{EphemError, Result};
use crate::leg::{EphemerisLeg, Settings as LegSettings, Status as LegStatus, TableLeg, reconverge_with};
use crate::orientation::{angle_deg, ecliptic_pole, moon_pole};
use crate::time::TdbSeconds;
use moonhop_chains::exact::{Request, Settings as ExactSettings};
use moonhop_chains::segments::BranchIndex;
use moonhop_core::constants::SECONDS_PER_DAY;
use moonhop_families::pattern::FamilyPattern;

/// Largest phase difference accepted between a leg's table theta0 and the real phase when the
/// previous leg arrives, deg (the homotopy's model start absorbs it).
pub const CHAIN_PHASE_MISMATCH_DEG: f64 = 8.0;

// ---------------------------------------------------------------------------------------
// 1. The patched chain.

/// A flyby between two massless legs, patched conic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchedFlyby {
    /// Epoch (TDB s past J2000).
    pub tdb_s: TdbSeconds,
    /// Incoming and outgoing v-infinity (ICRF, km/s).
    pub vin: Vec3,
    pub vout: Vec3,
    pub bend_deg: f64,
    /// Periapsis altitude the bend needs, km, and the impulse there (at the lowest allowed
    /// altitude when it needs less), km/s.
    pub alt_km: f64,
    pub dv_kms: f64,
    pub feasible: bool,
    /// Inclination of the hyperbola's plane to the lunar equator and to the ecliptic, deg.
    pub incl_lunar_equator_deg: f64,
    pub incl_ecliptic_deg: f64,
}

/// The model chain's legs re-converged in DE421 one after the other.
#[derive(Debug, Clone, PartialEq)]
pub struct Patched {
    pub legs: Vec<EphemerisLeg>,
    /// The table leg each one started from.
    pub table_legs: Vec<TableLeg>,
    pub flybys: Vec<PatchedFlyby>,
    /// Index of the first leg that did not re-converge (the chain stops there), and why.
    pub lost_leg: Option<usize>,
    pub lost_reason: Option<String>,
}

impl Patched {
    /// Sum of the flyby impulses, km/s.
    pub fn flyby_dv_kms(&self) -> f64 {
        self.flybys.iter().map(|f| f.dv_kms).sum()
    }
}

/// The flyby between two v-infinity vectors (3-D), by the planar patched conic of
/// `moonhop_chains::flyby` in the plane of the two vectors.
pub fn patched_flyby(tdb_s: TdbSeconds, vin: Vec3, vout: Vec3, min_alt_km: f64) -> Result<PatchedFlyby> {
    let (a, b) = (dot(vin, vin).sqrt(), dot(vout, vout).sqrt());
    let bend = angle_deg(vin, vout).to_radians();
    let f = moonhop_chains::flyby::flyby([a, 0.0], [b * bend.cos(), b * bend.sin()], min_alt_km)
        .map_err(|e| EphemError::InvalidInput { name: "flyby", value: e.to_string(), reason: "not a flyby" })?;
    let h = cross(vin, vout);
    let (incl_eq, incl_ecl) = if dot(h, h) > 0.0 { (angle_deg(h, moon_pole(tdb_s)), angle_deg(h, ecliptic_pole())) } else { (f64::NAN, f64::NAN) };
    Ok(PatchedFlyby {
        tdb_s,
        vin,
        vout,
        bend_deg: bend.to_degrees(),
        alt_km: f.alt_km(),
        dv_kms: f.dv_kms,
        feasible: f.feasible,
        incl_lunar_equator_deg: incl_eq,
        incl_ecliptic_deg: incl_ecl,
    })
}

/// Re-converges `legs` (a model chain: each leg's theta0 the previous arrival's phase) from
/// `start_tdb_s`, each departing at the previous one's real arrival, unchanged.
pub fn patched(eph: &Ephemeris, start_tdb_s: TdbSeconds, legs: &[TableLeg], min_alt_km: f64, set: &LegSettings) -> Result<Patched> {
    patched_by(eph, start_tdb_s, legs.len(), min_alt_km, set, |k, _| Ok(legs[k].clone()))
}

/// Re-converges the model chain `legs` from `start_tdb_s` with every later leg taken from the
/// table at the real arrival phase of the one before: the same family, departure and
/// v-infinity, the solution nearest the model's TOF (`BranchIndex::transfer`). A family
/// without a solution there loses the chain at that leg.
pub fn patched_on_table(
    eph: &Ephemeris,
    index: &BranchIndex,
    exact: &ExactSettings,
    start_tdb_s: TdbSeconds,
    legs: &[TableLeg],
    min_alt_km: f64,
    set: &LegSettings,
) -> Result<Patched> {
    patched_by(eph, start_tdb_s, legs.len(), min_alt_km, set, |k, prev| {
        let m = &legs[k];
        let Some(prev) = prev else { return Ok(m.clone()) };
        let pat = FamilyPattern::new(&m.name).map_err(|e| e.to_string())?;
        let req = Request { families: &pat, vinf_kms: m.vinf_kms, theta0_deg: prev.theta_f_deg, departure: Some(m.departure) };
        let t = index.transfer(&req, &m.name, Some(m.tof_days), exact).map_err(|e| format!("no {} leg at the real phase: {e}", m.name))?.transfer;
        Ok(TableLeg::from(&t))
    })
}

/// The chain of `n` legs from `start_tdb_s`, leg `k` given by `next(k, the previous re-converged
/// leg)`, or the reason the chain stops there.
fn patched_by<F>(eph: &Ephemeris, start_tdb_s: TdbSeconds, n: usize, min_alt_km: f64, set: &LegSettings, mut next: F) -> Result<Patched>
where
    F: FnMut(usize, Option<&EphemerisLeg>) -> std::result::Result<TableLeg, String>,
{
    if n == 0 {
        return Err(EphemError::InvalidInput { name: "legs", value: "0".into(), reason: "a chain needs at least one leg" });
    }
    if !(min_alt_km.is_finite() && min_alt_km >= 0.0) {
        return Err(EphemError::InvalidInput { name: "min_alt_km", value: min_alt_km.to_string(), reason: "must be finite and >= 0" });
    }
    let mut t = start_tdb_s;
    let mut out: Vec<EphemerisLeg> = Vec::new();
    let mut used = Vec::new();
    let mut flybys = Vec::new();
    let mut lost = None;
    let mut reason = None;
    for k in 0..n {
        let leg = match next(k, out.last()) {
            Ok(l) => l,
            Err(why) => {
                lost = Some(k);
                reason = Some(format!("leg {k}: {why}"));
                break;
            }
        };
        let r = match reconverge_with(eph, t, &leg, set, CHAIN_PHASE_MISMATCH_DEG) {
            Ok(r) => r,
            // A later leg whose real departure phase has drifted away from the model's: the
            // chain does not survive the real ephemeris there.
            Err(e @ EphemError::PhaseMismatch { .. }) if k > 0 => {
                lost = Some(k);
                reason = Some(format!("leg {k}: {e}"));
                break;
            }
            Err(e) => return Err(e),
        };
        if let Some(prev) = out.last() {
            let m = eph.geometry(t)?.moon;
            let vout = [r.v0_kms[0] - m.v_kms[0], r.v0_kms[1] - m.v_kms[1], r.v0_kms[2] - m.v_kms[2]];
            flybys.push(patched_flyby(t, prev.vinf_f_icrf_kms, vout, min_alt_km)?);
        }
        let ok = matches!(r.status, LegStatus::Converged | LegStatus::FamilyChanged);
        t += r.tof_days * SECONDS_PER_DAY;
        out.push(r);
        used.push(leg);
        if !ok {
            lost = Some(k);
            reason = Some(format!("leg {k}: {}", out[k].status.name()));
            break;
        }
    }
    Ok(Patched { legs: out, table_legs: used, flybys, lost_leg: lost, lost_reason: reason })
}
