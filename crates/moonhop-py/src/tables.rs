//! Rules of the database tables that Python shares with `moonhop-db`: the column table, the
//! schema version, the largest v-infinity level, the statuses and the default status of a
//! query, the theta0 coverage of a family.

use pyo3::prelude::*;

/// Degrees of theta0 covered by the angles `theta0_deg` (deg, any order): neighbours at most
/// `max_gap_deg` apart cover the arc between them, the wrap through 360 deg included
/// (`moonhop_db::info::coverage_deg`, the `theta0_cov` of `moonhop info`).
#[pyfunction]
pub fn coverage_deg(theta0_deg: Vec<f64>, max_gap_deg: f64) -> f64 {
    moonhop_db::info::coverage_deg(&theta0_deg, max_gap_deg)
}

/// The database columns (`moonhop_db::schema::COLUMNS`), in file order: a list of dicts with
/// `name`, `type` (`str`, `u64`, `u32`, `f64`, `bool`, `list[f64]`), `unit`, `nullable` and
/// `description`.
#[pyfunction]
pub fn schema(py: Python<'_>) -> PyResult<Vec<Bound<'_, pyo3::types::PyDict>>> {
    moonhop_db::schema::COLUMNS
        .iter()
        .map(|c| {
            let d = pyo3::types::PyDict::new(py);
            d.set_item("name", c.name)?;
            d.set_item("type", c.ty.as_str())?;
            d.set_item("unit", c.unit)?;
            d.set_item("nullable", c.nullable)?;
            d.set_item("description", c.description)?;
            Ok(d)
        })
        .collect()
}

/// Adds the constants and functions of this module to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SCHEMA_VERSION", moonhop_db::SCHEMA_VERSION)?;
    m.add("MAX_VINF_KMS", moonhop_db::config::MAX_VINF_KMS)?;
    let statuses: Vec<&str> = moonhop_db::schema::STATUSES.iter().map(|s| s.as_str()).collect();
    m.add("STATUSES", pyo3::types::PyTuple::new(m.py(), statuses)?)?;
    m.add("QUERY_STATUS", moonhop_db::query::DEFAULT_STATUS_NAME)?;
    m.add("QUERY_ALL_STATUSES", moonhop_db::query::ALL_STATUSES)?;
    m.add_function(wrap_pyfunction!(coverage_deg, m)?)?;
    m.add_function(wrap_pyfunction!(schema, m)?)?;
    Ok(())
}
