//! The database's rows as the chain search's table (`moonhop_chains::segments::BranchRows`),
//! shared by `moonhop chain` and the ephemeris commands.

use moonhop_chains::segments::BranchRows;

/// A start leg's speed must equal a table level within this, km/s.
pub(crate) const LEVEL_MATCH_KMS: f64 = 1e-9;

/// Every row of `db`, as the columns the chain search indexes.
pub(crate) fn rows_of(db: &moonhop_db::Database) -> BranchRows {
    let r = &db.rows;
    BranchRows {
        name: r.iter().map(|t| t.name.clone()).collect(),
        branch_id: r.iter().map(|t| t.branch_id).collect(),
        branch_seq: r.iter().map(|t| t.branch_seq).collect(),
        vinf_kms: r.iter().map(|t| t.vinf_kms).collect(),
        theta0_deg: r.iter().map(|t| t.theta0_deg).collect(),
        departure: r.iter().map(|t| t.departure).collect(),
        lat0_deg: r.iter().map(|t| t.lat0_deg).collect(),
        tof_days: r.iter().map(|t| t.tof_days).collect(),
        vinf_f_kms: r.iter().map(|t| t.vinf_f_kms).collect(),
        arrival: r.iter().map(|t| t.arrival).collect(),
        lat_f_deg: r.iter().map(|t| t.lat_f_deg).collect(),
        status: r.iter().map(|t| t.status).collect(),
    }
}
