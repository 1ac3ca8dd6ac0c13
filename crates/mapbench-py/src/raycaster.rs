//! The prepared ray caster, `mapbench._core.RayCaster`: a mask copied and indexed once, cast on
//! many times (the per-call cost of a batch is then its rays only).

use crate::{slice, spec_from, to_py_err, SpecTuple};
use mapbench_core::raycast;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// What a cast returns: distance, hit cell (row, col) or (-1, -1) as (N, 2), normal (N, 2).
type Hits<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray2<f64>>,
);

#[pyclass(name = "RayCaster", module = "mapbench._core", frozen)]
pub struct PyRayCaster {
    inner: raycast::RayCaster,
}

#[pymethods]
impl PyRayCaster {
    /// Copies `occ` (non-zero: occupied) and builds its block map.
    #[new]
    fn new(py: Python<'_>, occ: PyReadonlyArray2<'_, u8>) -> PyResult<Self> {
        let (rows, cols) = (occ.shape()[0], occ.shape()[1]);
        let o = slice(&occ, "occ")?;
        let inner = py
            .detach(|| raycast::RayCaster::new(o, rows, cols))
            .map_err(to_py_err)?;
        Ok(PyRayCaster { inner })
    }

    /// `(rows, cols)` of the mask.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        self.inner.shape()
    }

    /// One ray per pose row (u, v, angle; grid-local cells and radians) on up to `threads`
    /// threads (0: all cores, or the cap of `set_default_threads`): (distance [cells], hit cell (row, col) or (-1, -1) as (N, 2),
    /// face normal in the grid frame (N, 2)). The hits of `cast_rays` without a field.
    #[pyo3(signature = (poses, max_range, threads=0))]
    fn cast<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        max_range: f64,
        threads: usize,
    ) -> PyResult<Hits<'py>> {
        if poses.shape()[1] != 3 {
            return Err(PyValueError::new_err(
                "poses must be an (N, 3) array of (u, v, angle)",
            ));
        }
        if !(max_range.is_finite() && max_range >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "max range must be finite and >= 0, got {max_range}"
            )));
        }
        let p = slice(&poses, "poses")?;
        if p.iter().any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err("poses must be finite"));
        }
        hits(py, p.len() / 3, |ds, cs, ns| {
            self.inner.cast_into(p, max_range, threads, ds, cs, ns);
            Ok(())
        })
    }

    /// One ray per world origin row (x_m, y_m) at each world heading [rad] on the grid of
    /// `spec` (this caster's), on up to `threads` threads (0: all cores, or the cap of `set_default_threads`): (range [m], at most
    /// `max_range_m`; hit cell (row, col) or (-1, -1) as (N, 2); face normal in the world frame
    /// (N, 2)). The hits of `cast` on the grid-local poses, converted as `mapbench.kernels`
    /// did in Python (bit for bit), in one pass without the poses array.
    #[pyo3(signature = (spec, origins, angles, max_range_m, threads=0))]
    fn cast_world<'py>(
        &self,
        py: Python<'py>,
        spec: SpecTuple,
        origins: PyReadonlyArray2<'py, f64>,
        angles: PyReadonlyArray1<'py, f64>,
        max_range_m: f64,
        threads: usize,
    ) -> PyResult<Hits<'py>> {
        let g = spec_from(spec)?;
        if origins.shape()[1] != 2 || origins.shape()[0] != angles.len() {
            return Err(PyValueError::new_err(
                "origins must be an (N, 2) array of (x_m, y_m) and angles an (N,) array",
            ));
        }
        if !(max_range_m.is_finite() && max_range_m >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "max range must be finite and >= 0, got {max_range_m}"
            )));
        }
        let (o, a) = (slice(&origins, "origins")?, slice(&angles, "angles")?);
        hits(py, a.len(), |ds, cs, ns| {
            self.inner
                .cast_world_into(&g, o, a, max_range_m, threads, ds, cs, ns)
                .map_err(to_py_err)
        })
    }
}

/// The three output arrays of `n` rays (distance, cell, normal), filled in place by `fill`
/// with the GIL released: no per-ray arrays besides the outputs.
fn hits<'py>(
    py: Python<'py>,
    n: usize,
    fill: impl FnOnce(&mut [f64], &mut [i64], &mut [f64]) -> PyResult<()> + Send,
) -> PyResult<Hits<'py>> {
    let distance = PyArray1::<f64>::zeros(py, n, false);
    let cell = PyArray2::<i64>::zeros(py, [n, 2], false);
    let normal = PyArray2::<f64>::zeros(py, [n, 2], false);
    {
        let (mut dw, mut cw, mut nw) = (distance.readwrite(), cell.readwrite(), normal.readwrite());
        let (ds, cs, ns) = (
            dw.as_slice_mut()
                .map_err(|_| PyValueError::new_err("distance buffer"))?,
            cw.as_slice_mut()
                .map_err(|_| PyValueError::new_err("cell buffer"))?,
            nw.as_slice_mut()
                .map_err(|_| PyValueError::new_err("normal buffer"))?,
        );
        py.detach(|| fill(ds, cs, ns))?;
    }
    Ok((distance, cell, normal))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRayCaster>()
}
