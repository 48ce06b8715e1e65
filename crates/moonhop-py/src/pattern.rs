//! The family-pattern language of `moonhop_families::pattern`, for `Database.query(name=...)`,
//! `Database.family_names` and the chain search's `families`.

use crate::errors::Failure;
use moonhop_families::FamilyPattern as Pattern;
use pyo3::prelude::*;

/// A compiled family pattern (a glob or `re:` regex, or a list of them, on the whole name).
#[pyclass(name = "FamilyPattern", module = "moonhop._moonhop", frozen)]
pub struct FamilyPattern {
    pub(crate) pattern: Pattern,
}

#[pymethods]
impl FamilyPattern {
    /// Compiles `patterns` (one or more, any of which may match); raises `InvalidInputError`
    /// for a pattern that does not compile or an empty list.
    #[new]
    fn new(py: Python<'_>, patterns: Vec<String>) -> PyResult<Self> {
        Pattern::any_of(&patterns).map(|pattern| Self { pattern }).map_err(|e| Failure::from(e).into_pyerr(py))
    }

    /// `name` if the pattern matches the whole of it, else None (as `re.Pattern.fullmatch`).
    fn fullmatch(&self, name: &str) -> Option<String> {
        self.pattern.is_match(name).then(|| name.to_string())
    }

    /// The names of `names` that the pattern matches, sorted, each once.
    fn select(&self, names: Vec<String>) -> Vec<String> {
        self.pattern.select(names.iter().map(String::as_str))
    }
}
