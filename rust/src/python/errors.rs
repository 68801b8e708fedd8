//! The one place where core errors become Python exceptions.
//!
//! The exception classes are `nimscore.errors`' own, imported once by
//! pyo3's `import_exception!`; [`From<CoreError> for PyErr`] maps each
//! variant, so a binding function returns `core::Result` values with `?`.
//! [`detach`] runs a core call with the GIL released and maps its error.

use pyo3::marker::Ungil;
use pyo3::prelude::*;

use crate::error::CoreError;

pyo3::import_exception!(nimscore.errors, NimscoreError);
pyo3::import_exception!(nimscore.errors, InputError);
pyo3::import_exception!(nimscore.errors, InputTypeError);
pyo3::import_exception!(nimscore.errors, MapFormatError);

impl From<CoreError> for PyErr {
    fn from(err: CoreError) -> PyErr {
        match err {
            CoreError::Solver { .. } => NimscoreError::new_err(err.to_string()),
            CoreError::MapFormat(message) => MapFormatError::new_err(message),
            CoreError::Io { kind, message } => std::io::Error::new(kind, message).into(),
            _ => {
                let arg = err.argument().unwrap_or("?");
                InputError::new_err((arg, err.message()))
            }
        }
    }
}

/// Runs `f` with the GIL released; its error becomes the Python exception.
pub(crate) fn detach<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: Ungil + FnOnce() -> crate::error::Result<T>,
    T: Ungil + Send,
{
    py.detach(f).map_err(PyErr::from)
}
