//! The Python binding: thin wrappers, error mapping, GIL release.
//!
//! The only module that imports pyo3 / numpy. Inputs arrive already
//! normalised by `nimscore.echo` (contiguous, right dtype); every kernel runs
//! on borrowed slices and its result moves into NumPy without a copy.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

mod grid;

use crate::echo::{cluster, peaks, processor, robust, seed, spectrum, spline};
use crate::error::CoreError;

/// Maps a core error to `nimscore.errors.InputError(argument, message)`.
pub(crate) fn to_py(py: Python<'_>, err: CoreError) -> PyErr {
    let (arg, message) = match &err {
        CoreError::TooShort { arg, min, got } => {
            (*arg, format!("needs at least {min} value(s), got {got}"))
        }
        CoreError::NonFinite { arg, index } => {
            (*arg, format!("value at index {index} is NaN or infinite"))
        }
        CoreError::OutOfRange { arg, message } => (*arg, message.clone()),
        CoreError::Length { arg, expected, got } => {
            (*arg, format!("expected length {expected}, got {got}"))
        }
        CoreError::Solver { message } => {
            return match py
                .import("nimscore.errors")
                .and_then(|m| m.getattr("NimscoreError"))
            {
                Ok(cls) => PyErr::from_value(
                    cls.call1((format!("solver failed: {message}"),))
                        .unwrap_or_else(|e| e.into_value(py).into_bound(py).into_any()),
                ),
                Err(e) => e,
            };
        }
    };
    match py
        .import("nimscore.errors")
        .and_then(|m| m.getattr("InputError"))
    {
        Ok(cls) => match cls.call1((arg, message)) {
            Ok(v) => PyErr::from_value(v),
            Err(e) => e,
        },
        Err(_) => PyValueError::new_err(err.to_string()),
    }
}

type ArrayPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|e| PyValueError::new_err(format!("array is not contiguous: {e}")))
}

fn usizes(v: Vec<usize>) -> Vec<i64> {
    v.into_iter().map(|m| m as i64).collect()
}

#[pyfunction]
fn spline_coefficients<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = slice(&x)?;
    let out = py
        .detach(|| spline::spline_coefficients(x, lam))
        .map_err(|e| to_py(py, e))?;
    Ok(out.into_pyarray(py))
}

#[pyfunction]
fn smooth<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = slice(&x)?;
    let out = py
        .detach(|| spline::smooth(x, lam))
        .map_err(|e| to_py(py, e))?;
    Ok(out.into_pyarray(py))
}

#[pyfunction]
#[pyo3(signature = (x, lam, weights=None))]
fn smoothing_spline<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    lam: f64,
    weights: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = slice(&x)?;
    let w = match &weights {
        Some(w) => Some(slice(w)?),
        None => None,
    };
    let out = py
        .detach(|| spline::smoothing_spline(x, lam, w))
        .map_err(|e| to_py(py, e))?;
    Ok(out.into_pyarray(py))
}

#[pyfunction]
fn local_maxima<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let x = slice(&x)?;
    crate::error::check_finite("x", x).map_err(|e| to_py(py, e))?;
    let mut out = Vec::new();
    peaks::local_maxima_into(x, &mut out);
    Ok(usizes(out).into_pyarray(py))
}

#[pyfunction]
fn periodogram<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<ArrayPair<'py>> {
    let x = slice(&x)?;
    let (f, p) = py
        .detach(|| spectrum::periodogram(x))
        .map_err(|e| to_py(py, e))?;
    Ok((f.into_pyarray(py), p.into_pyarray(py)))
}

#[pyfunction]
fn dominant_periods<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    k: usize,
    rel: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = slice(&x)?;
    let out = spectrum::dominant_periods(x, k, rel).map_err(|e| to_py(py, e))?;
    Ok(out.into_pyarray(py))
}

#[pyfunction]
fn nn_filter<'py>(
    py: Python<'py>,
    signal: PyReadonlyArray1<'py, f64>,
    maxima: PyReadonlyArray1<'py, i64>,
    window: f64,
    min_index: i64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let s = slice(&signal)?;
    let m = maxima
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let run = || -> crate::error::Result<Vec<usize>> {
        crate::error::check_finite("signal", s)?;
        crate::error::check_non_negative("window", window)?;
        let m = peaks::check_maxima("maxima", m, Some(s.len()))?;
        let (mut removed, mut out) = (Vec::new(), Vec::new());
        peaks::nn_filter_into(s, &m, window, min_index, &mut removed, &mut out);
        Ok(out)
    };
    Ok(usizes(run().map_err(|e| to_py(py, e))?).into_pyarray(py))
}

#[pyfunction]
fn mr_filter<'py>(
    py: Python<'py>,
    maxima: PyReadonlyArray1<'py, i64>,
    periods: PyReadonlyArray1<'py, f64>,
    window: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let m = maxima
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let t = slice(&periods)?;
    let run = || -> crate::error::Result<Vec<usize>> {
        crate::error::check_finite("periods", t)?;
        crate::error::check_non_negative("window", window)?;
        let m = peaks::check_maxima("maxima", m, None)?;
        let (mut removed, mut out) = (Vec::new(), Vec::new());
        peaks::mr_filter_into(&m, t, window, &mut removed, &mut out);
        Ok(out)
    };
    Ok(usizes(run().map_err(|e| to_py(py, e))?).into_pyarray(py))
}

#[pyfunction]
fn er_filter<'py>(
    py: Python<'py>,
    maxima: PyReadonlyArray1<'py, i64>,
    expected: f64,
    window: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let m = maxima
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let run = || -> crate::error::Result<Vec<usize>> {
        if !expected.is_finite() {
            return Err(CoreError::range(
                "expected",
                format!("must be finite, got {expected}"),
            ));
        }
        crate::error::check_non_negative("window", window)?;
        let m = peaks::check_maxima("maxima", m, None)?;
        let mut out = Vec::new();
        peaks::er_filter_into(&m, expected, window, &mut out);
        Ok(out)
    };
    Ok(usizes(run().map_err(|e| to_py(py, e))?).into_pyarray(py))
}

#[pyfunction]
fn cluster_1d<'py>(
    py: Python<'py>,
    values: PyReadonlyArray1<'py, f64>,
    level: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let v = slice(&values)?;
    let out = py
        .detach(|| cluster::cluster_1d(v, level))
        .map_err(|e| to_py(py, e))?;
    Ok(out.into_pyarray(py))
}

fn get<T: for<'a> FromPyObject<'a, 'a>>(d: &Bound<'_, PyDict>, key: &str, default: T) -> PyResult<T>
where
    for<'a> <T as FromPyObject<'a, 'a>>::Error: Into<PyErr>,
{
    match d.get_item(key)? {
        Some(v) => v.extract::<T>().map_err(Into::into),
        None => Ok(default),
    }
}

/// The pipeline, as the Python class `nimscore.EchoProcessor` holds it.
#[pyclass(name = "EchoProcessor", module = "nimscore._core")]
struct PyEchoProcessor {
    inner: processor::EchoProcessor,
    ws: crate::echo::workspace::Workspace,
}

type PingTuple<'py> = (i64, f64, Bound<'py, PyArray1<i64>>);

type BatchArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
);

fn batch_arrays(py: Python<'_>, b: processor::Batch) -> BatchArrays<'_> {
    (
        b.range_m.into_pyarray(py),
        b.index.into_pyarray(py),
        b.confidence.into_pyarray(py),
        b.maxima.into_pyarray(py),
        b.offsets.into_pyarray(py),
    )
}

impl PyEchoProcessor {
    fn ping_tuple<'py>(&self, py: Python<'py>, out: processor::PingOut) -> PingTuple<'py> {
        let maxima = PyArray1::from_iter(py, self.ws.keep.iter().map(|&m| m as i64));
        (out.index, out.confidence, maxima)
    }
}

#[pymethods]
impl PyEchoProcessor {
    /// `mode` is "seed" or "robust"; `params` holds the named constants.
    #[new]
    fn new(
        py: Python<'_>,
        mode: &str,
        range_m: f64,
        n_samples: usize,
        params: &Bound<'_, PyDict>,
    ) -> PyResult<Self> {
        let mode = match mode {
            "seed" => processor::Mode::Seed,
            "robust" => processor::Mode::Robust,
            other => {
                return Err(to_py(
                    py,
                    CoreError::range("mode", format!("must be 'seed' or 'robust', got {other:?}")),
                ))
            }
        };
        let s = seed::SeedParams::default();
        let r = robust::RobustParams::default();
        let lam_default = if mode == processor::Mode::Seed {
            s.lam
        } else {
            r.lam
        };
        let lam = get(params, "lam", lam_default)?;
        let nn_window = get(
            params,
            "nn_window",
            if mode == processor::Mode::Seed {
                s.nn_window
            } else {
                r.nn_window
            },
        )?;
        let mr_window = get(
            params,
            "mr_window",
            if mode == processor::Mode::Seed {
                s.mr_window
            } else {
                r.mr_window
            },
        )?;
        let cluster_level = get(params, "cluster_level", s.cluster_level)?;
        let seed = seed::SeedParams {
            lam,
            min_index: get(params, "min_index", s.min_index)?,
            nn_window,
            far_gap: get(params, "far_gap", s.far_gap)?,
            far_ratio: get(params, "far_ratio", s.far_ratio)?,
            mr_window,
            n_periods: get(params, "n_periods", s.n_periods)?,
            period_rel: get(params, "period_rel", s.period_rel)?,
            cluster_level,
            min_support: get(params, "min_support", s.min_support)?,
        };
        let robust = robust::RobustParams {
            lam,
            k_sigma: get(params, "k_sigma", r.k_sigma)?,
            min_sigma: get(params, "min_sigma", r.min_sigma)?,
            min_excess: get(params, "min_excess", r.min_excess)?,
            ring_k_sigma: get(params, "ring_k_sigma", r.ring_k_sigma)?,
            ring_min_excess: get(params, "ring_min_excess", r.ring_min_excess)?,
            gap: get(params, "gap", r.gap)?,
            max_blank: get(params, "max_blank", r.max_blank)?,
            nn_window,
            mr_window,
            mr_rel: get(params, "mr_rel", r.mr_rel)?,
            max_multiple: get(params, "max_multiple", r.max_multiple)?,
            first_rel: get(params, "first_rel", r.first_rel)?,
            edge_window: get(params, "edge_window", r.edge_window)?,
            edge_frac: get(params, "edge_frac", r.edge_frac)?,
            snr_full: get(params, "snr_full", r.snr_full)?,
            peak_rel: get(params, "peak_rel", r.peak_rel)?,
            expected: get(params, "expected", r.expected)?,
            er_window: get(params, "er_window", r.er_window)?,
            cluster_level,
        };
        let inner = processor::EchoProcessor::new(mode, range_m, n_samples, seed, robust)
            .map_err(|e| to_py(py, e))?;
        let ws = inner.workspace();
        Ok(Self { inner, ws })
    }

    /// One float64 echo -> (index, confidence, maxima).
    #[pyo3(signature = (echo, expected=None))]
    fn process_f64<'py>(
        &mut self,
        py: Python<'py>,
        echo: &Bound<'py, PyArray1<f64>>,
        expected: Option<f64>,
    ) -> PyResult<PingTuple<'py>> {
        // SAFETY: the GIL is held for the whole call and the slice does not
        // outlive it; nothing else can write the array meanwhile. This skips
        // rust-numpy's borrow registry, which costs more than the pipeline.
        let e = unsafe { echo.as_slice() }.map_err(|e| PyValueError::new_err(e.to_string()))?;
        let out = self
            .inner
            .process(e, &mut self.ws, expected)
            .map_err(|e| to_py(py, e))?;
        Ok(self.ping_tuple(py, out))
    }

    /// One uint8 echo -> (index, confidence, maxima).
    #[pyo3(signature = (echo, expected=None))]
    fn process_u8<'py>(
        &mut self,
        py: Python<'py>,
        echo: &Bound<'py, PyArray1<u8>>,
        expected: Option<f64>,
    ) -> PyResult<PingTuple<'py>> {
        // SAFETY: as in `process_f64`.
        let e = unsafe { echo.as_slice() }.map_err(|e| PyValueError::new_err(e.to_string()))?;
        let out = self
            .inner
            .process(e, &mut self.ws, expected)
            .map_err(|e| to_py(py, e))?;
        Ok(self.ping_tuple(py, out))
    }

    /// Rows of a C-contiguous uint8 array, GIL released, on `threads` threads;
    /// `expected`: one expected range per row, in samples (NaN: none).
    #[pyo3(signature = (echoes, threads, expected=None))]
    fn process_batch_u8<'py>(
        &self,
        py: Python<'py>,
        echoes: PyReadonlyArray2<'py, u8>,
        threads: usize,
        expected: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<BatchArrays<'py>> {
        let data = echoes
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let expected = expected.as_ref().map(slice).transpose()?;
        let b = py
            .detach(|| self.inner.process_batch_expected(data, expected, threads))
            .map_err(|e| to_py(py, e))?;
        Ok(batch_arrays(py, b))
    }

    /// Rows of a C-contiguous float64 array, GIL released, on `threads` threads;
    /// `expected` as for `process_batch_u8`.
    #[pyo3(signature = (echoes, threads, expected=None))]
    fn process_batch_f64<'py>(
        &self,
        py: Python<'py>,
        echoes: PyReadonlyArray2<'py, f64>,
        threads: usize,
        expected: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<BatchArrays<'py>> {
        let data = echoes
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let expected = expected.as_ref().map(slice).transpose()?;
        let b = py
            .detach(|| self.inner.process_batch_expected(data, expected, threads))
            .map_err(|e| to_py(py, e))?;
        Ok(batch_arrays(py, b))
    }

    /// (range_m, index, confidence, support) over the pings of a batch.
    fn estimate(
        &self,
        py: Python<'_>,
        index: PyReadonlyArray1<'_, i64>,
        confidence: PyReadonlyArray1<'_, f64>,
        maxima: PyReadonlyArray1<'_, i64>,
    ) -> PyResult<(f64, f64, f64, usize)> {
        let b = processor::Batch {
            range_m: Vec::new(),
            index: index
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .to_vec(),
            confidence: slice(&confidence)?.to_vec(),
            maxima: maxima
                .as_slice()
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .to_vec(),
            offsets: Vec::new(),
        };
        let e = py.detach(|| self.inner.estimate(&b));
        Ok((e.range_m, e.index, e.confidence, e.support))
    }

    /// Metres per sample.
    #[getter]
    fn resolution(&self) -> f64 {
        self.inner.resolution()
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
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
    m.add_class::<PyEchoProcessor>()?;
    m.add_class::<grid::PyGrid>()?;
    Ok(())
}
