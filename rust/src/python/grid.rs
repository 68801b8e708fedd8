//! Binding of the occupancy grid: `nimscore._core.OccupancyGrid`.

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::error::CoreError;
use crate::grid::io::{self, MapError};
use crate::grid::{Beams, GridParams, Mount, OccupancyGrid};

use super::to_py;

fn map_err(py: Python<'_>, e: MapError) -> PyErr {
    match e {
        MapError::Io(e) => e.into(),
        MapError::Format(m) => match py
            .import("nimscore.errors")
            .and_then(|m| m.getattr("MapFormatError"))
        {
            Ok(cls) => match cls.call1((m,)) {
                Ok(v) => PyErr::from_value(v),
                Err(e) => e,
            },
            Err(e) => e,
        },
    }
}

fn not_contiguous(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("array is not contiguous: {e}"))
}

/// `h` as sample indices when they ascend strictly inside an echo of `n`.
fn ascending(h: &[i64], n: usize) -> Option<Vec<usize>> {
    let mut out: Vec<usize> = Vec::with_capacity(h.len());
    for &v in h {
        if v < 0 || v as usize >= n || out.last().is_some_and(|&p| p >= v as usize) {
            return None;
        }
        out.push(v as usize);
    }
    Some(out)
}

fn hits_of(h: Option<&PyReadonlyArray1<'_, i64>>, n: usize) -> PyResult<Option<Vec<usize>>> {
    let Some(h) = h else { return Ok(None) };
    let h = h.as_slice().map_err(not_contiguous)?;
    ascending(h, n).map(Some).ok_or_else(|| {
        PyValueError::new_err("hits must be ascending sample indices inside the echo")
    })
}

/// A checked batch's positions, angles and per-beam hit lists.
struct BeamBatch<'a> {
    pos: &'a [f64],
    ang: &'a [f64],
    n: usize,
    hits: Option<Vec<Vec<usize>>>,
}

/// Why a batch was refused.
enum BatchError {
    Core(CoreError),
    Py(PyErr),
}

impl BatchError {
    fn into_py(self, py: Python<'_>) -> PyErr {
        match self {
            BatchError::Core(e) => to_py(py, e),
            BatchError::Py(e) => e,
        }
    }
}

impl<'a> BeamBatch<'a> {
    /// Checks shapes and the hit lists (flat indices and `rows + 1` offsets).
    fn new(
        positions: &'a PyReadonlyArray2<'_, f64>,
        angles: &'a PyReadonlyArray1<'_, f64>,
        n: usize,
        data_len: usize,
        hits: Option<&PyReadonlyArray1<'_, i64>>,
        offsets: Option<&PyReadonlyArray1<'_, i64>>,
    ) -> Result<Self, BatchError> {
        let pos = positions
            .as_slice()
            .map_err(|e| BatchError::Py(not_contiguous(e)))?;
        let ang = angles
            .as_slice()
            .map_err(|e| BatchError::Py(not_contiguous(e)))?;
        let rows = ang.len();
        if pos.len() != rows * 3 || (n > 0 && data_len != rows * n) {
            return Err(BatchError::Core(CoreError::Length {
                arg: "positions",
                expected: rows,
                got: pos.len() / 3,
            }));
        }
        let bad = |m: &str| BatchError::Py(PyValueError::new_err(m.to_string()));
        let hits = match (hits, offsets) {
            (Some(h), Some(o)) => {
                let h = h
                    .as_slice()
                    .map_err(|e| BatchError::Py(not_contiguous(e)))?;
                let o = o
                    .as_slice()
                    .map_err(|e| BatchError::Py(not_contiguous(e)))?;
                if o.len() != rows + 1
                    || o.windows(2).any(|w| w[0] > w[1])
                    || o[0] < 0
                    || o[rows] as usize > h.len()
                {
                    return Err(bad("offsets must be rows + 1 ascending bounds into hits"));
                }
                let per_beam = (0..rows)
                    .map(|r| ascending(&h[o[r] as usize..o[r + 1] as usize], n))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| bad("hits must be ascending sample indices inside each echo"))?;
                Some(per_beam)
            }
            (None, None) => None,
            _ => return Err(bad("hits and offsets go together")),
        };
        Ok(Self { pos, ang, n, hits })
    }

    fn beams<'b, T>(&'b self, echoes: &'b [T], range_m: f64) -> Beams<'b, T> {
        Beams {
            positions: self.pos,
            angles: self.ang,
            echoes,
            n_samples: self.n,
            range_m,
            hits: self.hits.as_deref(),
        }
    }
}

/// The shared body of `update_beams_u8` / `_f64`: checks, then the update
/// with the GIL released.
#[allow(clippy::too_many_arguments)]
fn update_batch<T: Copy + Into<f64> + Sync>(
    py: Python<'_>,
    grid: &mut OccupancyGrid,
    positions: &PyReadonlyArray2<'_, f64>,
    angles: &PyReadonlyArray1<'_, f64>,
    data: &[T],
    n: usize,
    range_m: f64,
    (hits, offsets): (
        Option<&PyReadonlyArray1<'_, i64>>,
        Option<&PyReadonlyArray1<'_, i64>>,
    ),
    threads: usize,
) -> PyResult<()> {
    let batch = BeamBatch::new(positions, angles, n, data.len(), hits, offsets)
        .map_err(|e| e.into_py(py))?;
    let beams = batch.beams(data, range_m);
    py.detach(|| grid.update_beams_threads(&beams, threads))
        .map_err(|e| to_py(py, e))
}

/// The sparse voxel occupancy grid.
#[pyclass(name = "OccupancyGrid", module = "nimscore._core")]
pub struct PyGrid {
    inner: OccupancyGrid,
}

#[pymethods]
impl PyGrid {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (resolution, hit_threshold, miss_threshold, max_count, bounds=None, mount_offset=None, mount_rpy_deg=None))]
    fn new(
        py: Python<'_>,
        resolution: f64,
        hit_threshold: f64,
        miss_threshold: f64,
        max_count: u8,
        bounds: Option<([i32; 3], [i32; 3])>,
        mount_offset: Option<[f64; 3]>,
        mount_rpy_deg: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        let params = GridParams {
            resolution,
            hit_threshold,
            miss_threshold,
            max_count,
            bounds,
        };
        let mount = Mount::new(
            mount_offset.unwrap_or([0.0; 3]),
            mount_rpy_deg.unwrap_or([0.0; 3]),
        );
        let inner = OccupancyGrid::new(params, mount).map_err(|e| to_py(py, e))?;
        Ok(Self { inner })
    }

    /// One beam of uint8 echo samples.
    #[pyo3(signature = (position, angle_deg, echo, range_m, hits=None))]
    fn update_beam_u8(
        &mut self,
        py: Python<'_>,
        position: [f64; 3],
        angle_deg: f64,
        echo: PyReadonlyArray1<'_, u8>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<()> {
        let e = echo.as_slice().map_err(not_contiguous)?;
        let h = hits_of(hits.as_ref(), e.len())?;
        self.inner
            .update_beam(position, angle_deg, e, range_m, h.as_deref())
            .map_err(|e| to_py(py, e))
    }

    /// One beam of float64 echo samples.
    #[pyo3(signature = (position, angle_deg, echo, range_m, hits=None))]
    fn update_beam_f64(
        &mut self,
        py: Python<'_>,
        position: [f64; 3],
        angle_deg: f64,
        echo: PyReadonlyArray1<'_, f64>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<()> {
        let e = echo.as_slice().map_err(not_contiguous)?;
        if e.iter().any(|v| !v.is_finite()) {
            return Err(to_py(py, CoreError::range("echo", "must be finite")));
        }
        let h = hits_of(hits.as_ref(), e.len())?;
        self.inner
            .update_beam(position, angle_deg, e, range_m, h.as_deref())
            .map_err(|e| to_py(py, e))
    }

    /// Many uint8 beams in order, GIL released, on up to `threads` threads.
    /// `hits` = (flat indices, offsets).
    #[pyo3(signature = (positions, angles, echoes, range_m, hits=None, offsets=None, threads=1))]
    #[allow(clippy::too_many_arguments)]
    fn update_beams_u8(
        &mut self,
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f64>,
        angles: PyReadonlyArray1<'_, f64>,
        echoes: PyReadonlyArray2<'_, u8>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
        offsets: Option<PyReadonlyArray1<'_, i64>>,
        threads: usize,
    ) -> PyResult<()> {
        let data = echoes.as_slice().map_err(not_contiguous)?;
        let n = echoes.shape()[1];
        update_batch(
            py,
            &mut self.inner,
            &positions,
            &angles,
            data,
            n,
            range_m,
            (hits.as_ref(), offsets.as_ref()),
            threads,
        )
    }

    /// [`update_beams_u8`] for float64 echoes (which must be finite).
    #[pyo3(signature = (positions, angles, echoes, range_m, hits=None, offsets=None, threads=1))]
    #[allow(clippy::too_many_arguments)]
    fn update_beams_f64(
        &mut self,
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f64>,
        angles: PyReadonlyArray1<'_, f64>,
        echoes: PyReadonlyArray2<'_, f64>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
        offsets: Option<PyReadonlyArray1<'_, i64>>,
        threads: usize,
    ) -> PyResult<()> {
        let data = echoes.as_slice().map_err(not_contiguous)?;
        let n = echoes.shape()[1];
        if data.iter().any(|v| !v.is_finite()) {
            return Err(to_py(py, CoreError::range("echoes", "must be finite")));
        }
        update_batch(
            py,
            &mut self.inner,
            &positions,
            &angles,
            data,
            n,
            range_m,
            (hits.as_ref(), offsets.as_ref()),
            threads,
        )
    }

    /// `(keys int32[N, 3], counts uint8[N])`, sorted by key.
    fn cells<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray2<i32>>, Bound<'py, PyArray1<u8>>) {
        let cells = self.inner.cells_sorted();
        let mut keys = Vec::with_capacity(cells.len() * 3);
        let mut counts = Vec::with_capacity(cells.len());
        for (k, c) in &cells {
            keys.extend_from_slice(k);
            counts.push(*c);
        }
        let keys = keys
            .into_pyarray(py)
            .reshape([cells.len(), 3])
            .expect("3 values per cell");
        (keys, counts.into_pyarray(py))
    }

    /// Count of the cell holding key `(xi, yi, zi)`.
    fn get(&self, key: [i32; 3]) -> u8 {
        self.inner.get(key)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Heap bytes held by the map.
    fn memory_bytes(&self) -> usize {
        self.inner.memory_bytes()
    }

    /// Samples that fell outside the bounds.
    #[getter]
    fn out_of_bounds(&self) -> u64 {
        self.inner.out_of_bounds()
    }

    /// Samples processed.
    #[getter]
    fn samples(&self) -> u64 {
        self.inner.samples()
    }

    /// Adds another grid's counts (saturating).
    fn merge(&mut self, py: Python<'_>, other: PyRef<'_, PyGrid>) -> PyResult<()> {
        self.inner.merge(&other.inner).map_err(|e| to_py(py, e))
    }

    /// Atomic save: `binary` (CRC-checked) or the seed's text lines.
    fn save(&self, py: Python<'_>, path: std::path::PathBuf, binary: bool) -> PyResult<()> {
        let bytes = if binary {
            io::to_binary(&self.inner)
        } else {
            io::to_text(&self.inner)
        };
        py.detach(|| io::atomic_write(&path, &bytes))
            .map_err(|e| map_err(py, e))
    }

    /// A grid from a binary file.
    #[staticmethod]
    fn load_binary(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let inner = py
            .detach(|| -> Result<OccupancyGrid, MapError> {
                let bytes = std::fs::read(&path)?;
                io::from_binary(&path, &bytes)
            })
            .map_err(|e| map_err(py, e))?;
        Ok(Self { inner })
    }

    /// Replaces the cells with those of a text map file.
    fn load_text_cells(&mut self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        let cells = py
            .detach(|| -> Result<_, MapError> {
                let f = std::fs::File::open(&path)?;
                io::cells_from_text(&path, f)
            })
            .map_err(|e| map_err(py, e))?;
        self.inner.set_cells(cells);
        Ok(())
    }

    /// Metres per cell.
    #[getter]
    fn resolution(&self) -> f64 {
        self.inner.params().resolution
    }

    /// `(hit, miss, max_count)`.
    #[getter]
    fn thresholds(&self) -> (f64, f64, u8) {
        let p = self.inner.params();
        (p.hit_threshold, p.miss_threshold, p.max_count)
    }

    /// Key bounds, if any.
    #[getter]
    fn bounds(&self) -> Option<([i32; 3], [i32; 3])> {
        self.inner.params().bounds
    }
}
