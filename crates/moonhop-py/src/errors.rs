//! The Python exception hierarchy and the mapping of every Rust error onto it.
//!
//! ```text
//! Exception
//! └── MoonhopError
//!     ├── InvalidInputError (also a ValueError)   bad arguments
//!     ├── NotFoundError (also a FileNotFoundError) a file or directory that does not exist
//!     └── IntegrationError                        the integrator gave up
//! ```
//!
//! Work that runs with the GIL released reports a [`Failure`], which holds no Python object;
//! it becomes a `PyErr` once the GIL is held again ([`Failure::into_pyerr`]).

use moonhop_core::{CoreError, ErrorKind};
use moonhop_db::DbError;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

pyo3::create_exception!(moonhop, MoonhopError, PyException, "Base class of every error raised by moonhop.");
pyo3::create_exception!(
    moonhop,
    IntegrationError,
    MoonhopError,
    "The integrator gave up: step-size underflow, exhausted step budget or a non-finite state."
);

/// A `moonhop` exception class with `MoonhopError` and a builtin `base` as bases, which
/// `create_exception!` cannot express: made once, in `cell`, by calling
/// `type(name, bases, namespace)`.
fn two_base_type<'py>(
    py: Python<'py>,
    cell: &'static PyOnceLock<Py<PyType>>,
    name: &str,
    base: Bound<'py, PyType>,
    doc: &str,
) -> PyResult<Bound<'py, PyType>> {
    let ty = cell.get_or_try_init(py, || -> PyResult<Py<PyType>> {
        let bases = PyTuple::new(py, [py.get_type::<MoonhopError>(), base])?;
        let namespace = PyDict::new(py);
        namespace.set_item("__module__", "moonhop")?;
        namespace.set_item("__doc__", doc)?;
        let cls = py.get_type::<PyType>().call1((name, bases, namespace))?;
        Ok(cls.cast_into::<PyType>()?.unbind())
    })?;
    Ok(ty.bind(py).clone())
}

static INVALID_INPUT: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Returns the `InvalidInputError(MoonhopError, ValueError)` class, creating it on first use.
pub fn invalid_input_type(py: Python<'_>) -> PyResult<Bound<'_, PyType>> {
    let doc = "An argument is not finite, out of range, of the wrong length or not a known name.";
    two_base_type(py, &INVALID_INPUT, "InvalidInputError", py.get_type::<PyValueError>(), doc)
}

static NOT_FOUND: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Returns the `NotFoundError(MoonhopError, FileNotFoundError)` class, creating it on first use.
pub fn not_found_type(py: Python<'_>) -> PyResult<Bound<'_, PyType>> {
    let doc = "A file or directory that moonhop was asked to read (or to write into) does not exist.";
    two_base_type(py, &NOT_FOUND, "NotFoundError", py.get_type::<PyFileNotFoundError>(), doc)
}

/// Builds a `NotFoundError` like `FileNotFoundError(ENOENT, strerror, path)`, so that `errno`
/// and `filename` are set.
pub fn not_found(py: Python<'_>, strerror: String, path: String) -> PyErr {
    const ENOENT: i32 = 2;
    match not_found_type(py) {
        Ok(ty) => PyErr::from_type(ty, (ENOENT, strerror, path)),
        Err(e) => e,
    }
}

/// Builds an `InvalidInputError` with `msg`.
pub fn invalid_input(py: Python<'_>, msg: String) -> PyErr {
    match invalid_input_type(py) {
        Ok(ty) => PyErr::from_type(ty, msg),
        Err(e) => e,
    }
}

/// What went wrong, without any Python object (safe to build with the GIL released).
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// A bad argument: `InvalidInputError`.
    Input(String),
    /// The integrator gave up: `IntegrationError`.
    Integration(String),
    /// A bug (an error that valid input cannot cause, or a caught panic): `MoonhopError`.
    Internal(String),
    /// A file or directory that does not exist: `NotFoundError` (`strerror`, path).
    NotFound(String, String),
    /// A failed read or write (permissions, full disk, a table that does not encode):
    /// `MoonhopError`.
    Io(String),
}

impl Failure {
    /// Classifies a model error, every variant explicitly.
    pub fn from_core(e: &CoreError) -> Self {
        let msg = e.to_string();
        match e.kind() {
            ErrorKind::Input => Self::Input(msg),
            ErrorKind::Integration => Self::Integration(msg),
            ErrorKind::Internal => Self::Internal(format!("internal error: {msg}")),
        }
    }

    /// The same failure with `prefix: ` in front of its message.
    pub fn context(self, prefix: &str) -> Self {
        match self {
            Self::Input(m) => Self::Input(format!("{prefix}: {m}")),
            Self::Integration(m) => Self::Integration(format!("{prefix}: {m}")),
            Self::Internal(m) => Self::Internal(format!("{prefix}: {m}")),
            Self::NotFound(m, path) => Self::NotFound(format!("{prefix}: {m}"), path),
            Self::Io(m) => Self::Io(format!("{prefix}: {m}")),
        }
    }

    /// Converts into the Python exception of its class.
    pub fn into_pyerr(self, py: Python<'_>) -> PyErr {
        match self {
            Self::Input(m) => invalid_input(py, m),
            Self::Integration(m) => IntegrationError::new_err(m),
            Self::Internal(m) => MoonhopError::new_err(m),
            Self::NotFound(m, path) => not_found(py, m, path),
            Self::Io(m) => MoonhopError::new_err(m),
        }
    }
}

impl Failure {
    /// Classifies a database error: a missing file is `NotFound`, input errors
    /// ([`DbError::is_input_error`]: config, arguments, files of another config, foreign or
    /// corrupt files) are `Input`, model errors as [`Failure::from_core`], the rest `Io`.
    pub fn from_db(e: &DbError) -> Self {
        use moonhop_families::FamilyError;
        match e {
            DbError::NotFound { path } => Self::NotFound("No such file or directory".into(), path.display().to_string()),
            DbError::Core(c) | DbError::Family(FamilyError::Core(c)) => Self::from_core(c),
            DbError::Io { .. } | DbError::Table(_) => Self::Io(e.to_string()),
            _ if e.is_input_error() => Self::Input(e.to_string()),
            _ => Self::Io(e.to_string()),
        }
    }
}

impl From<DbError> for Failure {
    fn from(e: DbError) -> Self {
        Self::from_db(&e)
    }
}

impl From<moonhop_families::FamilyError> for Failure {
    fn from(e: moonhop_families::FamilyError) -> Self {
        use moonhop_families::FamilyError;
        match e {
            FamilyError::InvalidInput { .. } | FamilyError::InvalidPattern { .. } => Self::Input(e.to_string()),
            FamilyError::Core(c) => Self::from_core(&c),
        }
    }
}

impl From<CoreError> for Failure {
    fn from(e: CoreError) -> Self {
        Self::from_core(&e)
    }
}

/// Runs `f`, turning a panic into [`Failure::Internal`] so that none reaches Python as a
/// `PanicException` (a `BaseException`).
pub fn guarded<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(Failure::Internal(format!("internal error (please report): {what}")))
        }
    }
}
