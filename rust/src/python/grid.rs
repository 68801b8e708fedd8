//! Binding of the occupancy grid (`nimscore._core.OccupancyGrid`) and of the
//! beam geometry (`nimscore._core.beam_points`).

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::grid::{beam, hit_list, hit_lists, io, Beams, GridParams, Mount, OccupancyGrid};

use super::errors::{bounded_int, detach, guard, InputTypeError};
use super::{aligned, dispatch, slice, Echo, Echoes, MAX_THREADS};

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
    guard(|| {
        let mut out = Vec::new();
        let xs = [f64s("x_p", &x_p)?, f64s("y_p", &y_p)?, f64s("z_p", &z_p)?];
        let (t, r) = (f64s("train_deg", &train_deg)?, f64s("r", &r)?);
        detach(py, || beam::beam_points(xs, t, r, &mut out))?;
        let n = out.len() / 3;
        out.into_pyarray(py).reshape([n, 3])
    })
}

fn f64s<'a>(arg: &'static str, a: &'a F64s<'_>) -> PyResult<&'a [f64]> {
    aligned(arg, a)?;
    slice(arg, a.as_slice())
}

fn i64s<'a>(arg: &'static str, a: &'a PyReadonlyArray1<'_, i64>) -> PyResult<&'a [i64]> {
    aligned(arg, a)?;
    slice(arg, a.as_slice())
}

/// Three Python integers as a cell key, each within i32, or an
/// `InputTypeError` / `InputError` naming `arg`.
fn key3(arg: &'static str, v: &Bound<'_, PyAny>) -> PyResult<[i32; 3]> {
    let items: Vec<Bound<'_, PyAny>> = v
        .try_iter()
        .and_then(|it| it.collect::<PyResult<Vec<_>>>())
        .map_err(|_| InputTypeError::new_err((arg, "must be three integers")))?;
    if items.len() != 3 {
        return Err(InputTypeError::new_err((
            arg,
            format!("must be three integers, got {}", items.len()),
        )));
    }
    let mut k = [0i32; 3];
    for (d, item) in k.iter_mut().zip(&items) {
        *d = bounded_int(arg, item, i32::MIN as i64, i32::MAX as i64)? as i32;
    }
    Ok(k)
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
        max_count: &Bound<'_, PyAny>,
        bounds: Option<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
        mount_offset: Option<[f64; 3]>,
        mount_rpy_deg: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        guard(|| {
            let max_count = bounded_int("max_count", max_count, 1, 255)? as u8;
            let bounds = match bounds {
                Some((lo, hi)) => Some((key3("bounds", &lo)?, key3("bounds", &hi)?)),
                None => None,
            };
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
        })
    }

    /// One beam of uint8 or float64 echo samples; `hits`: the ascending
    /// sample indices that may count up.
    #[pyo3(signature = (position, angle_deg, echo, range_m, hits=None))]
    fn update_beam(
        &mut self,
        py: Python<'_>,
        position: [f64; 3],
        angle_deg: f64,
        echo: Echo<'_>,
        range_m: f64,
        hits: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<()> {
        guard(|| {
            let h = match &hits {
                Some(h) => Some(hit_list(i64s("hits", h)?)),
                None => None,
            };
            let grid = &mut self.inner;
            dispatch!(&echo, "echo", |e| if e.len() >= 4096 {
                detach(py, || {
                    grid.update_beam(position, angle_deg, e, range_m, h.as_deref())
                })
            } else {
                Ok(grid.update_beam(position, angle_deg, e, range_m, h.as_deref())?)
            })
        })
    }
    /// Many uint8 or float64 beams in order, GIL released, on up to
    /// `threads` threads; beam `r`'s hits are `hits[offsets[r]:offsets[r + 1]]`.
    #[pyo3(signature = (positions, angles, echoes, range_m, hits=None, offsets=None, threads=None))]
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
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        guard(|| {
            let threads = match threads {
                Some(t) => bounded_int("threads", t, 1, MAX_THREADS)? as usize,
                None => 1,
            };
            aligned("positions", &positions)?;
            let positions = slice("positions", positions.as_slice())?;
            let angles = f64s("angles", &angles)?;
            let hits = match (&hits, &offsets) {
                (Some(h), Some(o)) => {
                    Some(hit_lists(i64s("hits", h)?, i64s("hits", o)?, angles.len())?)
                }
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
        })
    }

    /// `(keys int32[N, 3], counts uint8[N])`, sorted by key.
    fn cells<'py>(&self, py: Python<'py>) -> PyResult<Cells<'py>> {
        guard(|| {
            let grid = &self.inner;
            let (keys, counts) = py.detach(|| {
                let cells = grid.cells_sorted();
                let mut keys = Vec::with_capacity(cells.len() * 3);
                let mut counts = Vec::with_capacity(cells.len());
                for (k, c) in &cells {
                    keys.extend_from_slice(k);
                    counts.push(*c);
                }
                (keys, counts)
            });
            let n = counts.len();
            let keys = keys.into_pyarray(py).reshape([n, 3])?;
            Ok((keys, counts.into_pyarray(py)))
        })
    }

    /// Count of the cell holding key `(xi, yi, zi)` (each within i32).
    fn get(&self, key: &Bound<'_, PyAny>) -> PyResult<u8> {
        guard(|| Ok(self.inner.get(key3("key", key)?)))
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

    /// Adds another grid's counts (saturating). A grid merged with itself
    /// adds a copy of its own counts (each doubles, up to `max_count`)
    /// instead of failing on the double borrow.
    fn merge(slf: &Bound<'_, Self>, other: &Bound<'_, PyGrid>) -> PyResult<()> {
        guard(|| {
            let py = slf.py();
            if slf.is(other) {
                let copy = slf.borrow().inner.clone();
                let mut me = slf.borrow_mut();
                let inner = &mut me.inner;
                detach(py, || inner.merge(&copy))
            } else {
                let theirs = other.borrow();
                let mut me = slf.borrow_mut();
                let inner = &mut me.inner;
                let o = &theirs.inner;
                detach(py, || inner.merge(o))
            }
        })
    }

    /// Atomic save: `binary` (CRC-checked) or the seed's text lines.
    fn save(&self, py: Python<'_>, path: std::path::PathBuf, binary: bool) -> PyResult<()> {
        guard(|| {
            let grid = &self.inner;
            detach(py, || {
                let bytes = if binary {
                    io::to_binary(grid)
                } else {
                    io::to_text(grid)
                };
                io::atomic_write(&path, &bytes)
            })
        })
    }

    /// A grid from a binary file.
    #[staticmethod]
    fn load_binary(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        guard(|| {
            let inner = detach(py, || io::load_binary(&path))?;
            Ok(Self { inner })
        })
    }

    /// Replaces the cells with those of a text map file (each inside the
    /// grid's bounds, if it has any).
    fn load_text_cells(&mut self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        guard(|| {
            let bounds = self.inner.params().bounds;
            let cells = detach(py, || io::load_text_cells(&path, bounds))?;
            self.inner.set_cells(cells);
            Ok(())
        })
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
