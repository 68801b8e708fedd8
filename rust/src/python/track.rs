//! Binding of the bottom tracker (`nimscore._core.track`).

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::echo;
use crate::error::CoreError;

use super::errors::{bounded_int, detach, guard};
use super::{aligned, slice};

/// A contiguous vector's values, or an `InputError` naming `arg`.
fn values<'a, T: numpy::Element>(
    arg: &'static str,
    a: &'a PyReadonlyArray1<'_, T>,
) -> PyResult<&'a [T]> {
    aligned(arg, a)?;
    slice(arg, a.as_slice())
}

/// The tracked bottom of a batch (see `crate::echo::track`): one candidate
/// index per ping, -1 for no bottom; GIL released.
#[pyfunction]
#[pyo3(signature = (offsets, position_m, cost, no_bottom_cost, jump_db_per_m, switch_db, lag=None))]
#[allow(clippy::too_many_arguments)]
pub(super) fn track<'py>(
    py: Python<'py>,
    offsets: PyReadonlyArray1<'py, i64>,
    position_m: PyReadonlyArray1<'py, f64>,
    cost: PyReadonlyArray1<'py, f64>,
    no_bottom_cost: PyReadonlyArray1<'py, f64>,
    jump_db_per_m: f64,
    switch_db: f64,
    lag: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guard(|| {
        let lag = lag
            .map(|l| bounded_int("lag", l, 0, i64::MAX))
            .transpose()?
            .map(|l| usize::try_from(l).unwrap_or(usize::MAX));
        let offsets = values("offsets", &offsets)?;
        let (position_m, cost, no_bottom_cost) = (
            values("position_m", &position_m)?,
            values("cost", &cost)?,
            values("no_bottom_cost", &no_bottom_cost)?,
        );
        let out = detach(py, || {
            // The core's offsets are indices: a negative one is refused here,
            // where int64 becomes usize, and everything else there.
            let offsets = offsets
                .iter()
                .map(|&k| usize::try_from(k))
                .collect::<Result<Vec<usize>, _>>()
                .map_err(|_| CoreError::range("offsets", "must be >= 0"))?;
            let mut out = Vec::new();
            echo::track::track(
                &offsets,
                position_m,
                cost,
                no_bottom_cost,
                jump_db_per_m,
                switch_db,
                lag,
                &mut out,
            )?;
            Ok(out)
        })?;
        Ok(out.into_pyarray(py))
    })
}
