//! The one place where core errors become Python exceptions.
//!
//! The exception classes are `nimscore.errors`' own, imported once by
//! pyo3's `import_exception!`; [`From<CoreError> for PyErr`] maps each
//! variant, so a binding function returns `core::Result` values with `?`.
//! [`detach`] runs a core call with the GIL released and maps its error;
//! [`guard`] wraps every binding body so that no Rust panic crosses into
//! Python as pyo3's `PanicException` (a `BaseException`): it becomes
//! `nimscore.errors.InternalError`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::marker::Ungil;
use pyo3::prelude::*;

use crate::error::CoreError;

pyo3::import_exception!(nimscore.errors, NimscoreError);
pyo3::import_exception!(nimscore.errors, InputError);
pyo3::import_exception!(nimscore.errors, InputTypeError);
pyo3::import_exception!(nimscore.errors, MapFormatError);
pyo3::import_exception!(nimscore.errors, InternalError);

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

/// Runs a binding body; a panic inside it (or inside a thread it joined)
/// becomes `nimscore.errors.InternalError` instead of unwinding into pyo3.
///
/// `AssertUnwindSafe` is sound here: on a panic the body's partial state is
/// dropped with it, and the only state that outlives the call (a pyclass's
/// fields) is reached through `&mut self`, which a panicking core call
/// leaves as valid Rust values (possibly half-updated counts, never UB).
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(InternalError::new_err(format!(
                "internal error in nimscore's Rust core (please report): {what}"
            )))
        }
    }
}

/// A Python integer as a count or index in `0..=max`, or an
/// `InputTypeError` / `InputError` naming `arg` (never pyo3's bare
/// `OverflowError` / `TypeError`).
pub(crate) fn bounded_int(
    arg: &'static str,
    v: &Bound<'_, PyAny>,
    lo: i64,
    hi: i64,
) -> PyResult<i64> {
    use pyo3::types::{PyBool, PyInt};
    if v.is_instance_of::<PyBool>() || !v.is_instance_of::<PyInt>() {
        let t = v.get_type().name()?;
        return Err(InputTypeError::new_err((
            arg,
            format!("expected int, got {t}"),
        )));
    }
    match v.extract::<i64>() {
        Ok(i) if (lo..=hi).contains(&i) => Ok(i),
        _ => Err(InputError::new_err((
            arg,
            format!("must be in [{lo}, {hi}], got {v}"),
        ))),
    }
}
