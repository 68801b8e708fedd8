//! Binding of the occupancy grid (`nimscore._core.OccupancyGrid`) and of the
//! beam geometry (`nimscore._core.beam_points`).

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::grid::{beam, hit_list, hit_lists, io, Beams, GridParams, Mount, OccupancyGrid};

use super::errors::detach;
use super::{dispatch, slice, Echo, Echoes};

type F64s<'py> = PyReadonlyArray1<'py, f64>;

/// Cell keys (n x 3) and counts.
type Cells<'py> = (Bound<'py, PyArray2<i32>>, Bound<'py, PyArray1<u8>>);

/// Seed §6.1 on arrays (each of one value or of n): `(n, 3)` float64 rows
/// `(x, y, z)` of range `r` of a head at `train_deg` on a platform at
/// `(x_p, y_p, z_p)`.
#[pyfunction]
pub(super) fn beam_points<'py>(
    py: Python<'py>,
    x_p: F64s<'py>,
    y_p: F64s<'py>,
    z_p: F64s<'py>,
    train_deg: F64s<'py>,
    r: F64s<'py>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut out = Vec::new();
    beam::beam_points(
        [
            slice("x_p", x_p.as_slice())?,
            slice("y_p", y_p.as_slice())?,
            slice("z_p", z_p.as_slice())?,
        ],
        slice("train_deg", train_deg.as_slice())?,
        slice("r", r.as_slice())?,
        &mut out,
    )?;
    let n = out.len() / 3;
    out.into_pyarray(py).reshape([n, 3])
}

/// The sparse voxel occupancy grid.
#[pyclass(name = "OccupancyGrid", module = "nimscore._core")]
pub struct PyGrid {
    inner: OccupancyGrid,
}

#[pymethods]
impl PyGrid {
    #[new]
    #[pyo3(signature = (resolution, hit_threshold, miss_threshold, max_count, bounds=None, mount_offset=None, mount_rpy_deg=None))]
    fn new(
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
        Ok(Self {
            inner: OccupancyGrid::new(params, mount)?,
        })
    }

    /// One beam of uint8 or float64 echo samples; `hits`: the ascending
    /// sample indices that may count up.
    #[pyo3(signature = (position, angle_deg, echo, range_m, hits=None))]
    fn update_beam(
        &mut self,
        position: [f64; 3],
        angle_deg: f64,
        echo: Echo<'_>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<()> {
        let h = match &hits {
            Some(h) => Some(hit_list(slice("hits", h.as_slice())?)),
            None => None,
        };
        let grid = &mut self.inner;
        dispatch!(&echo, "echo", |e| grid.update_beam(
            position,
            angle_deg,
            e,
            range_m,
            h.as_deref()
        ))?;
        Ok(())
    }

    /// Many uint8 or float64 beams in order, GIL released, on up to
    /// `threads` threads; beam `r`'s hits are `hits[offsets[r]:offsets[r + 1]]`.
    #[pyo3(signature = (positions, angles, echoes, range_m, hits=None, offsets=None, threads=1))]
    #[allow(clippy::too_many_arguments)]
    fn update_beams(
        &mut self,
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f64>,
        angles: PyReadonlyArray1<'_, f64>,
        echoes: Echoes<'_>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
        offsets: Option<PyReadonlyArray1<'_, i64>>,
        threads: usize,
    ) -> PyResult<()> {
        let positions = slice("positions", positions.as_slice())?;
        let angles = slice("angles", angles.as_slice())?;
        let hits = match (&hits, &offsets) {
            (Some(h), Some(o)) => Some(hit_lists(
                slice("hits", h.as_slice())?,
                slice("hits", o.as_slice())?,
                angles.len(),
            )?),
            _ => None,
        };
        let grid = &mut self.inner;
        dispatch!(rows & echoes, "echoes", |data, n| {
            let beams = Beams {
                positions,
                angles,
                echoes: data,
                n_samples: n,
                range_m,
                hits: hits.as_deref(),
            };
            detach(py, || grid.update_beams_threads(&beams, threads))
        })
    }

    /// `(keys int32[N, 3], counts uint8[N])`, sorted by key.
    fn cells<'py>(&self, py: Python<'py>) -> PyResult<Cells<'py>> {
        let cells = self.inner.cells_sorted();
        let mut keys = Vec::with_capacity(cells.len() * 3);
        let mut counts = Vec::with_capacity(cells.len());
        for (k, c) in &cells {
            keys.extend_from_slice(k);
            counts.push(*c);
        }
        let keys = keys.into_pyarray(py).reshape([cells.len(), 3])?;
        Ok((keys, counts.into_pyarray(py)))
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
    fn merge(&mut self, other: PyRef<'_, PyGrid>) -> PyResult<()> {
        Ok(self.inner.merge(&other.inner)?)
    }

    /// Atomic save: `binary` (CRC-checked) or the seed's text lines.
    fn save(&self, py: Python<'_>, path: std::path::PathBuf, binary: bool) -> PyResult<()> {
        let bytes = if binary {
            io::to_binary(&self.inner)
        } else {
            io::to_text(&self.inner)
        };
        detach(py, || io::atomic_write(&path, &bytes))
    }

    /// A grid from a binary file.
    #[staticmethod]
    fn load_binary(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let inner = detach(py, || io::from_binary(&path, &std::fs::read(&path)?))?;
        Ok(Self { inner })
    }

    /// Replaces the cells with those of a text map file.
    fn load_text_cells(&mut self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        let cells = detach(py, || {
            io::cells_from_text(&path, std::fs::File::open(&path)?)
        })?;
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
