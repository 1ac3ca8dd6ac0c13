//! The map builders of `mapbench_core::mapping` as the Python class `_core.GridBuilder`.

use std::collections::HashMap;

use mapbench_core::mapping::{self, Paradigm};
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{slice, to_2d, to_py_err};

/// The state of one occupancy map being built from range readings.
///
/// `GridBuilder(kind, rows, cols, params)`: `kind` is one of "moravec-elfes",
/// "matthies-elfes", "konolige", "log-odds-sonar", "log-odds-laser"; `params` overrides the
/// kind's defaults, in cells and radians (the caller converts metres with the resolution; the
/// defaults assume 0.05 m cells). Unknown kinds or parameter names, and values out of range,
/// raise ValueError naming them. Parameters, default and unit (see the Rust module
/// `mapbench_core::mapping` for the formulas):
///
/// - all sonar kinds: `beam_width` 0.5236 rad (30 deg), `min_range` 2.0 cells (0.1 m),
///   `max_range` 100.0 cells (5 m);
/// - "moravec-elfes": `range_error` 2.0 cells (eps);
/// - "matthies-elfes": `sigma_range` 1.0 cells, `sigma_angle` 0.1309 rad (7.5 deg),
///   `thickness` 2.0 cells, `band_offset` 0.0 cells, `p_min` 0.1, `p_max` 0.9, `blind_zone`
///   1 (0 = off), `l_max` 4.6 (log-odds clamp);
/// - "konolige": `delta0` 0.2 cells (0.01 m), `delta1` 0.015, `alpha0` 0.6, `alpha1` 0.0125
///   per cell (0.25 / m), `alpha_min` 0.05, `hazard` 0.01 per cell, `hit_credit` 1 (0 =
///   cell, 1 = arc), `angle_falloff` 1, `pose_buckets` 8 (0 = off), `range_bands` 2,
///   `mixture` 1 (0 = off), `incidence_lo` 0.2618 rad (15 deg), `incidence_hi` 0.5236 rad
///   (30 deg), `mixture_occupied` 0.7, `l_max` 4.6;
/// - "log-odds-sonar": `thickness` 2.0 cells, `l_occ` 0.85, `l_free` -0.4, `l_max` 4.6;
/// - "log-odds-laser": `ray_width` 1.0 cells, `min_range` 0.0 cells, `max_range` 100.0 cells,
///   `thickness` 1.0 cells, `l_occ` 0.85, `l_free` -0.4, `l_max` 4.6.
#[pyclass(name = "GridBuilder", module = "mapbench._core")]
pub struct PyGridBuilder {
    inner: mapping::GridBuilder,
    rows: usize,
    cols: usize,
}

#[pymethods]
impl PyGridBuilder {
    /// `reference=True` runs the reference kernel (the closed-form models and libm's `atan2`
    /// for every cell, as before the fast kernels of issue 13): slower, for the tests that
    /// hold the fast kernel to it.
    #[new]
    #[pyo3(signature = (kind, rows, cols, params, reference=false))]
    fn new(
        kind: &str,
        rows: usize,
        cols: usize,
        params: HashMap<String, f64>,
        reference: bool,
    ) -> PyResult<Self> {
        let kind: Paradigm = kind.parse().map_err(to_py_err)?;
        let given: Vec<(&str, f64)> = params.iter().map(|(k, &v)| (k.as_str(), v)).collect();
        let mut inner = mapping::GridBuilder::new(kind, rows, cols, &given).map_err(to_py_err)?;
        if reference {
            inner = inner.reference();
        }
        Ok(PyGridBuilder { inner, rows, cols })
    }

    /// Integrates readings in order: `sensors` (N, 3) float64 of (u, v, heading) (grid-local
    /// cells, radians), `ranges` (N,) float64 [cells], `no_echo` (N,) bool; all C-contiguous
    /// and finite, ranges >= 0. `weights`, optional (N,) float64 in [0, 1]: each reading's
    /// confidence (see `GridBuilder::integrate_weighted` of the Rust crate); all 1 when None.
    #[pyo3(signature = (sensors, ranges, no_echo, weights=None))]
    fn integrate(
        &mut self,
        py: Python<'_>,
        sensors: PyReadonlyArray2<'_, f64>,
        ranges: PyReadonlyArray1<'_, f64>,
        no_echo: PyReadonlyArray1<'_, bool>,
        weights: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<()> {
        if sensors.shape()[1] != 3 {
            return Err(PyValueError::new_err(
                "sensors must be an (N, 3) array of (u, v, heading)",
            ));
        }
        // `slice` accepts Fortran order too, which would silently transpose the poses.
        if !sensors.is_c_contiguous() {
            return Err(PyValueError::new_err("sensors must be C-contiguous"));
        }
        let s = slice(&sensors, "sensors")?;
        let r = slice(&ranges, "ranges")?;
        let e = slice(&no_echo, "no_echo")?;
        let n = sensors.shape()[0];
        if r.len() != n || e.len() != n {
            return Err(PyValueError::new_err(format!(
                "sensors, ranges and no_echo differ in length: {n}, {}, {}",
                r.len(),
                e.len()
            )));
        }
        if s.iter().any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err("sensors must be finite"));
        }
        if r.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(PyValueError::new_err("ranges must be finite and >= 0"));
        }
        let w = match &weights {
            Some(w) => {
                let w = slice(w, "weights")?;
                if w.len() != n {
                    return Err(PyValueError::new_err(format!(
                        "weights has {} values for {n} readings",
                        w.len()
                    )));
                }
                if w.iter().any(|x| !(0.0..=1.0).contains(x)) {
                    return Err(PyValueError::new_err("weights must lie in [0, 1]"));
                }
                Some(w)
            }
            None => None,
        };
        let poses: Vec<(f64, f64, f64)> = s.chunks_exact(3).map(|q| (q[0], q[1], q[2])).collect();
        let inner = &mut self.inner;
        py.detach(|| inner.integrate_weighted(&poses, r, e, w));
        Ok(())
    }

    /// The map: (rows, cols) float32 probabilities of occupancy, 0.5 for unknown cells.
    fn occupancy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let inner = &self.inner;
        let m = py.detach(|| inner.occupancy()).map_err(to_py_err)?;
        Ok(to_2d(py, m, self.rows, self.cols))
    }

    /// The resolved parameters (defaults filled in), name -> value.
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, value) in self.inner.params().named(self.inner.kind()) {
            d.set_item(name, value)?;
        }
        Ok(d)
    }

    /// The kind's name.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind().name()
    }

    fn __repr__(&self) -> String {
        format!(
            "GridBuilder({:?}, {}, {})",
            self.inner.kind().name(),
            self.rows,
            self.cols
        )
    }
}

/// Adds `GridBuilder` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGridBuilder>()
}
