//! The Python binding: array conversion, GIL release, error mapping.
//!
//! The only module that imports pyo3 / numpy. Inputs arrive already
//! normalised by `nimscore.echo` and `nimscore.grid` (contiguous, right
//! dtype); what is wrong with their values is found by the core and mapped
//! in [`errors`]. Every kernel runs on borrowed slices and its result moves
//! into NumPy without a copy. An echo is uint8 (as the head sends it) or
//! float64: [`Echo`] and [`Echoes`] take either, and [`dispatch!`] runs the
//! one generic core call on the slice inside.

use numpy::{
    IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt};

mod errors;
mod grid;
mod track;

use crate::echo::params::Value;
use crate::echo::processor::{self, Mode, Params, RowInputs};
use crate::echo::robust::PingInputs;
use crate::echo::{cluster, peaks, robust, seed, spectrum, spline};
use crate::error::CoreError;
use errors::{bounded_int, detach, guard, InputError, InputTypeError};

/// One echo, uint8 or float64 (one dimension).
#[derive(FromPyObject)]
enum Echo<'py> {
    U8(Bound<'py, PyArray1<u8>>),
    F64(Bound<'py, PyArray1<f64>>),
}

/// Rows of echoes, uint8 or float64 (two dimensions).
#[derive(FromPyObject)]
enum Echoes<'py> {
    U8(PyReadonlyArray2<'py, u8>),
    F64(PyReadonlyArray2<'py, f64>),
}

/// Runs `$body` with `$s` bound to the samples of an [`Echo`] or
/// [`Echoes`] value, whichever their dtype (`$s` is a `&[u8]` or a `&[f64]`).
macro_rules! dispatch {
    ($echo:expr, $arg:literal, |$s:ident| $body:expr) => {
        match $echo {
            Echo::U8(a) => {
                let $s = $crate::python::unsafe_slice($arg, a)?;
                $body
            }
            Echo::F64(a) => {
                let $s = $crate::python::unsafe_slice($arg, a)?;
                $body
            }
        }
    };
    (rows $echoes:expr, $arg:literal, |$s:ident, $n:ident| $body:expr) => {
        match $echoes {
            Echoes::U8(a) => {
                let $n = a.shape()[1];
                $crate::python::aligned($arg, a)?;
                let $s = slice($arg, a.as_slice())?;
                $body
            }
            Echoes::F64(a) => {
                let $n = a.shape()[1];
                $crate::python::aligned($arg, a)?;
                let $s = slice($arg, a.as_slice())?;
                $body
            }
        }
    };
}
pub(crate) use dispatch;

/// The samples of a contiguous array, or an `InputError` naming `arg`.
pub(crate) fn slice<'a, T, E>(arg: &'static str, s: Result<&'a [T], E>) -> PyResult<&'a [T]> {
    s.map_err(|_| CoreError::range(arg, "must be a C-contiguous array").into())
}

/// Refuses an array whose data is not aligned for its element type (a
/// view into a byte buffer at an odd offset): a slice over it would be
/// undefined behaviour. The Python faces copy such views first.
pub(crate) fn aligned<T: numpy::Element, D: numpy::ndarray::Dimension>(
    arg: &'static str,
    a: &Bound<'_, numpy::PyArray<T, D>>,
) -> PyResult<()> {
    if (a.data() as usize) % std::mem::align_of::<T>() == 0 {
        Ok(())
    } else {
        Err(CoreError::range(arg, "must be an aligned array (copy the view first)").into())
    }
}

/// The samples of a contiguous array without rust-numpy's borrow registry,
/// which costs more than one ping's pipeline.
pub(crate) fn unsafe_slice<'a, T: numpy::Element>(
    arg: &'static str,
    a: &'a Bound<'_, PyArray1<T>>,
) -> PyResult<&'a [T]> {
    aligned(arg, a)?;
    // SAFETY: the GIL is held for the whole call and the slice does not
    // outlive it (no `detach`); nothing else can write the array meanwhile.
    slice(arg, unsafe { a.as_slice() })
}

/// A float64 vector's samples.
fn f64s<'a>(arg: &'static str, a: &'a PyReadonlyArray1<'_, f64>) -> PyResult<&'a [f64]> {
    aligned(arg, a)?;
    slice(arg, a.as_slice())
}

/// An int64 vector's samples.
fn i64s<'a>(arg: &'static str, a: &'a PyReadonlyArray1<'_, i64>) -> PyResult<&'a [i64]> {
    aligned(arg, a)?;
    slice(arg, a.as_slice())
}

fn indices(py: Python<'_>, v: Vec<usize>) -> Bound<'_, PyArray1<i64>> {
    PyArray1::from_iter(py, v.into_iter().map(|m| m as i64))
}

type ArrayPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

#[pyfunction]
fn spline_coefficients<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(|| {
        let x = f64s("x", &x)?;
        Ok(detach(py, || spline::spline_coefficients(x, lam))?.into_pyarray(py))
    })
}

#[pyfunction]
fn smooth<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(|| {
        let x = f64s("x", &x)?;
        Ok(detach(py, || spline::smooth(x, lam))?.into_pyarray(py))
    })
}

#[pyfunction]
#[pyo3(signature = (x, lam, weights=None))]
fn smoothing_spline<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
    weights: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(|| {
        let x = f64s("x", &x)?;
        let w = weights.as_ref().map(|w| f64s("weights", w)).transpose()?;
        Ok(detach(py, || spline::smoothing_spline(x, lam, w))?.into_pyarray(py))
    })
}

#[pyfunction]
fn local_maxima<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let x = f64s("x", &x)?;
        Ok(indices(py, detach(py, || peaks::local_maxima(x))?))
    })
}

#[pyfunction]
fn periodogram<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<ArrayPair<'py>> {
    guard(|| {
        let x = f64s("x", &x)?;
        let (f, p) = detach(py, || spectrum::periodogram(x))?;
        Ok((f.into_pyarray(py), p.into_pyarray(py)))
    })
}

#[pyfunction]
fn dominant_periods<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    k: &Bound<'py, PyAny>,
    rel: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(|| {
        let k = bounded_int("k", k, 0, i64::MAX)? as usize;
        let x = f64s("x", &x)?;
        Ok(detach(py, || spectrum::dominant_periods(x, k, rel))?.into_pyarray(py))
    })
}

#[pyfunction]
fn nn_filter<'py>(
    py: Python<'py>,
    signal: PyReadonlyArray1<'py, f64>,
    maxima: PyReadonlyArray1<'py, i64>,
    window: f64,
    min_index: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let min_index = bounded_int("min_index", min_index, i64::MIN, i64::MAX)?;
        let s = f64s("signal", &signal)?;
        let m = i64s("maxima", &maxima)?;
        Ok(indices(
            py,
            detach(py, || peaks::nn_filter(s, m, window, min_index))?,
        ))
    })
}

#[pyfunction]
fn mr_filter<'py>(
    py: Python<'py>,
    maxima: PyReadonlyArray1<'py, i64>,
    periods: PyReadonlyArray1<'py, f64>,
    window: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let m = i64s("maxima", &maxima)?;
        let t = f64s("periods", &periods)?;
        Ok(indices(py, detach(py, || peaks::mr_filter(m, t, window))?))
    })
}

#[pyfunction]
fn er_filter<'py>(
    py: Python<'py>,
    maxima: PyReadonlyArray1<'py, i64>,
    expected: f64,
    window: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let m = i64s("maxima", &maxima)?;
        Ok(indices(
            py,
            detach(py, || peaks::er_filter(m, expected, window))?,
        ))
    })
}

#[pyfunction]
fn cluster_1d<'py>(
    py: Python<'py>,
    values: PyReadonlyArray1<'py, f64>,
    level: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let v = f64s("values", &values)?;
        Ok(detach(py, || cluster::cluster_1d(v, level))?.into_pyarray(py))
    })
}

/// Test-only: panics inside the guard, so the suite can check that a Rust
/// panic reaches Python as `nimscore.errors.InternalError`, also from a
/// call that released the GIL (`detached=True`).
#[pyfunction]
#[pyo3(signature = (detached=false))]
fn _panic_for_tests(py: Python<'_>, detached: bool) -> PyResult<()> {
    guard(|| {
        if detached {
            detach(py, || -> crate::error::Result<()> {
                panic!("deliberate panic for the tests (GIL released)")
            })
        } else {
            panic!("deliberate panic for the tests")
        }
    })
}

/// A parameter table's values as a dict (None for an unset option).
fn defaults_dict<'py>(
    py: Python<'py>,
    values: Vec<(&'static str, Value)>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, v) in values {
        match v {
            Value::Real(x) => d.set_item(name, x)?,
            Value::Int(i) => d.set_item(name, i)?,
            Value::Absent => d.set_item(name, py.None())?,
        }
    }
    Ok(d)
}

/// The seed mode's parameters and their defaults (lengths in samples).
#[pyfunction]
fn seed_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    defaults_dict(py, seed::SeedParams::default().values())
}

/// The robust mode's parameters and their defaults (lengths in samples).
#[pyfunction]
fn robust_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    defaults_dict(py, robust::RobustParams::default().values())
}

/// A Python number (or None) as a parameter value.
fn value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    if v.is_none() {
        Ok(Value::Absent)
    } else if v.is_instance_of::<PyBool>() {
        Err(InputTypeError::new_err((
            key.to_string(),
            "must be a number, got bool",
        )))
    } else if v.is_instance_of::<PyInt>() {
        match v.extract::<i64>() {
            Ok(i) => Ok(Value::Int(i)),
            Err(_) => Err(InputError::new_err((
                key.to_string(),
                format!("must fit a signed 64-bit integer, got {v}"),
            ))),
        }
    } else if v.is_instance_of::<PyFloat>() {
        Ok(Value::Real(v.extract()?))
    } else {
        let t = v.get_type().name()?;
        Err(InputTypeError::new_err((
            key.to_string(),
            format!("must be a number, got {t}"),
        )))
    }
}

/// The pipeline, as the Python class `nimscore.EchoProcessor` holds it.
#[pyclass(name = "EchoProcessor", module = "nimscore._core")]
struct PyEchoProcessor {
    inner: processor::EchoProcessor,
    ws: crate::echo::workspace::Workspace,
}

type PingTuple<'py> = (i64, f64, Bound<'py, PyArray1<i64>>, i64, u8);

type BatchArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u8>>,
);

/// Echoes at least this long are processed with the GIL released (the
/// per-call cost of releasing it is nothing next to their pipeline); shorter
/// ones keep it, as the per-ping benchmark wants.
const DETACH_SAMPLES: usize = 4096;

#[pymethods]
impl PyEchoProcessor {
    /// `mode` is "seed" or "robust"; `params` holds the named constants
    /// (see `seed_defaults()` / `robust_defaults()`; absent: the default).
    #[new]
    fn new(
        mode: &str,
        range_m: f64,
        n_samples: &Bound<'_, PyAny>,
        params: &Bound<'_, PyDict>,
    ) -> PyResult<Self> {
        guard(|| {
            let n_samples =
                bounded_int("n_samples", n_samples, 1, processor::MAX_SAMPLES as i64)? as usize;
            let mode = match mode {
                "seed" => Mode::Seed,
                "robust" => Mode::Robust,
                other => {
                    return Err(CoreError::range(
                        "mode",
                        format!("must be 'seed' or 'robust', got {other:?}"),
                    )
                    .into())
                }
            };
            let mut p = Params::defaults(mode);
            for (k, v) in params.iter() {
                let key: String = k.extract().map_err(|_| {
                    InputTypeError::new_err(("params", "parameter names must be str"))
                })?;
                p.set(&key, value(&key, &v)?)?;
            }
            let inner = processor::EchoProcessor::new(p, range_m, n_samples)?;
            let ws = inner.workspace();
            Ok(Self { inner, ws })
        })
    }

    /// One echo (uint8 or float64) -> (index, confidence, maxima, rejected
    /// leading edge or -1, no-bottom reason code);
    /// `expected`: expected range in samples; `gain_db`: the ping's start
    /// gain. Long echoes run with the GIL released (the echo is copied into
    /// the workspace first).
    #[pyo3(signature = (echo, expected=None, gain_db=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        echo: Echo<'py>,
        expected: Option<f64>,
        gain_db: Option<f64>,
    ) -> PyResult<PingTuple<'py>> {
        guard(|| {
            let Self { inner, ws } = self;
            let inputs = PingInputs { expected, gain_db };
            dispatch!(&echo, "echo", |e| inner.load(e, ws))?;
            let out = if inner.n_samples() >= DETACH_SAMPLES {
                detach(py, || inner.run_checked(ws, inputs))?
            } else {
                inner.run_checked(ws, inputs)?
            };
            let maxima = PyArray1::from_iter(py, ws.keep.iter().map(|&m| m as i64));
            Ok((
                out.index,
                out.confidence,
                maxima,
                out.rejected,
                out.reason as u8,
            ))
        })
    }

    /// Rows of a C-contiguous uint8 or float64 array, GIL released, on
    /// `threads` threads; `expected`: one expected range per row, in
    /// samples (NaN: none); `gain_db`: one start gain per row; `lag`: the
    /// tracking's lag in rows (None: the whole batch).
    #[pyo3(signature = (echoes, threads, expected=None, gain_db=None, lag=None))]
    #[allow(clippy::too_many_arguments)]
    fn process_batch<'py>(
        &self,
        py: Python<'py>,
        echoes: Echoes<'py>,
        threads: &Bound<'py, PyAny>,
        expected: Option<PyReadonlyArray1<'py, f64>>,
        gain_db: Option<PyReadonlyArray1<'py, f64>>,
        lag: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<BatchArrays<'py>> {
        guard(|| {
            let threads = bounded_int("threads", threads, 1, MAX_THREADS)? as usize;
            let lag = lag
                .map(|l| bounded_int("lag", l, 0, i64::MAX).map(|v| v as usize))
                .transpose()?;
            let rows = RowInputs {
                expected: expected.as_ref().map(|e| f64s("expected", e)).transpose()?,
                gain_db: gain_db.as_ref().map(|g| f64s("gain_db", g)).transpose()?,
                lag,
            };
            let inner = &self.inner;
            let b = dispatch!(rows & echoes, "echoes", |data, _n| detach(py, || inner
                .process_batch_with(data, rows, threads)))?;
            Ok((
                b.range_m.into_pyarray(py),
                b.index.into_pyarray(py),
                b.confidence.into_pyarray(py),
                b.maxima.into_pyarray(py),
                b.offsets.into_pyarray(py),
                b.rejected_m.into_pyarray(py),
                b.reason.into_pyarray(py),
            ))
        })
    }

    /// (range_m, index, confidence, support) over the pings of a batch.
    fn estimate(
        &self,
        py: Python<'_>,
        index: PyReadonlyArray1<'_, i64>,
        confidence: PyReadonlyArray1<'_, f64>,
        maxima: PyReadonlyArray1<'_, i64>,
    ) -> PyResult<(f64, f64, f64, usize)> {
        guard(|| {
            let (index, confidence, maxima) = (
                i64s("index", &index)?,
                f64s("confidence", &confidence)?,
                i64s("maxima", &maxima)?,
            );
            let e = py.detach(|| {
                let b = processor::Batch {
                    range_m: Vec::new(),
                    index: index.to_vec(),
                    confidence: confidence.to_vec(),
                    maxima: maxima.to_vec(),
                    offsets: Vec::new(),
                    rejected_m: Vec::new(),
                    reason: Vec::new(),
                };
                self.inner.estimate(&b)
            });
            Ok((e.range_m, e.index, e.confidence, e.support))
        })
    }

    /// Metres per sample.
    #[getter]
    fn resolution(&self) -> f64 {
        self.inner.resolution()
    }
}

/// Most worker threads a batch call starts (more is refused, not clamped,
/// so a typo does not pass silently).
pub(crate) const MAX_THREADS: i64 = 1024;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Load NumPy's C API now, at import: loaded lazily, the first call with an array
    // runs Python code (NumPy's version check), and a stop signal raised there made
    // rust-numpy panic ("Failed to access NumPy array API capsule") in the middle of a
    // survey. NumPy itself is imported first, fallibly: a signal during that import is
    // an ordinary failed import (KeyboardInterrupt), not a panic in rust-numpy's
    // capsule lookup, which then finds the module already loaded.
    m.py().import("numpy")?;
    let _ = numpy::PyArray1::<f64>::zeros(m.py(), 0, false);
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_SAMPLES", processor::MAX_SAMPLES)?;
    m.add("MAX_THREADS", MAX_THREADS)?;
    m.add(
        "NO_BOTTOM_REASONS",
        crate::echo::robust::NO_BOTTOM_REASONS.to_vec(),
    )?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(spline_coefficients, m)?)?;
    m.add_function(wrap_pyfunction!(smooth, m)?)?;
    m.add_function(wrap_pyfunction!(smoothing_spline, m)?)?;
    m.add_function(wrap_pyfunction!(local_maxima, m)?)?;
    m.add_function(wrap_pyfunction!(periodogram, m)?)?;
    m.add_function(wrap_pyfunction!(dominant_periods, m)?)?;
    m.add_function(wrap_pyfunction!(nn_filter, m)?)?;
    m.add_function(wrap_pyfunction!(mr_filter, m)?)?;
    m.add_function(wrap_pyfunction!(er_filter, m)?)?;
    m.add_function(wrap_pyfunction!(cluster_1d, m)?)?;
    m.add_function(wrap_pyfunction!(seed_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(robust_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(grid::beam_points, m)?)?;
    m.add_function(wrap_pyfunction!(track::track, m)?)?;
    m.add_class::<PyEchoProcessor>()?;
    m.add_class::<grid::PyGrid>()?;
    Ok(())
}
