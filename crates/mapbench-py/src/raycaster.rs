//! The prepared ray caster, `mapbench._core.RayCaster`: a mask copied and indexed once, cast on
//! many times (the per-call cost of a batch is then its rays only).

use crate::{slice, to_2d, to_py_err};
use mapbench_core::raycast;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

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
    /// threads (0: all cores): (distance [cells], hit cell (row, col) or (-1, -1) as (N, 2),
    /// face normal in the grid frame (N, 2)). The hits of `cast_rays` without a field.
    #[pyo3(signature = (poses, max_range, threads=0))]
    #[allow(clippy::type_complexity)]
    fn cast<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        max_range: f64,
        threads: usize,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<i64>>,
        Bound<'py, PyArray2<f64>>,
    )> {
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
        let cols = self.inner.shape().1;
        let (distance, cell, normal) = py.detach(|| {
            let origins: Vec<(f64, f64)> = p.chunks_exact(3).map(|q| (q[0], q[1])).collect();
            let angles: Vec<f64> = p.chunks_exact(3).map(|q| q[2]).collect();
            let hits = self.inner.cast_many(&origins, &angles, max_range, threads);
            let mut distance = Vec::with_capacity(hits.len());
            let mut cell = Vec::with_capacity(2 * hits.len());
            let mut normal = Vec::with_capacity(2 * hits.len());
            for h in &hits {
                distance.push(h.distance);
                match h.cell {
                    Some(c) => cell.extend([(c / cols) as i64, (c % cols) as i64]),
                    None => cell.extend([-1, -1]),
                }
                normal.extend([h.normal.0, h.normal.1]);
            }
            (distance, cell, normal)
        });
        let n = distance.len();
        Ok((
            PyArray1::from_vec(py, distance),
            to_2d(py, cell, n, 2),
            to_2d(py, normal, n, 2),
        ))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRayCaster>()
}
