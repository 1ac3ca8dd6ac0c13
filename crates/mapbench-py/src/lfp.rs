//! The linear feature prediction filter of `mapbench_core::lfp` as the Python class
//! `_core.LfpState` (used by `mapbench.builders.lfp.LfpFilter`, which checks every input).

use std::collections::HashMap;

use mapbench_core::lfp::{self, Action, Assessed, LfpSettings, Pcg64};
use mapbench_core::lines::FitParams;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::{segment_rows, slice, to_2d};

/// The state of one LFP filter over a stream of steps.
///
/// `LfpState(mount, settings, action, rng)`: `mount` `(n, 3)` the transducers' `[x, y, yaw]`
/// on the robot [m, rad]; `settings` the numbers `max_range`, `reliable_range`,
/// `consistency2` (`consistency_m ** 2`), `consistency_steps`, `window_steps`,
/// `refit_steps`, `iterations`, `max_lines`, `inlier`, `min_inliers`, `max_gap`,
/// `extent_margin`, `critical_angle`, `range_tolerance`, `min_confidence` (every one needed;
/// an unknown or missing name is a ValueError); `action` "discard", "clip" or "weaken"; `rng`
/// the PCG64 state `(state, inc)` of numpy's generator, each as `(high, low)` 64-bit halves.
#[pyclass(name = "LfpState", module = "mapbench._core")]
pub struct PyLfpState {
    inner: lfp::LfpState,
    n: usize,
}

#[pymethods]
impl PyLfpState {
    #[new]
    fn new(
        mount: PyReadonlyArray2<'_, f64>,
        settings: HashMap<String, f64>,
        action: &str,
        rng: ((u64, u64), (u64, u64)),
    ) -> PyResult<Self> {
        if mount.shape()[1] != 3 {
            return Err(PyValueError::new_err("mount must have shape (n, 3)"));
        }
        let mount: Vec<(f64, f64, f64)> = slice(&mount, "mount")?
            .chunks_exact(3)
            .map(|c| (c[0], c[1], c[2]))
            .collect();
        let mut s = settings;
        let mut take = |name: &str| {
            s.remove(name)
                .ok_or_else(|| PyValueError::new_err(format!("lfp setting {name} missing")))
        };
        let count = |v: f64, name: &str| {
            if v.fract() == 0.0 && (1.0..=1e15).contains(&v) {
                Ok(v as i64)
            } else {
                Err(PyValueError::new_err(format!(
                    "lfp setting {name} must be a whole number >= 1, got {v}"
                )))
            }
        };
        let settings = LfpSettings {
            max_range: take("max_range")?,
            reliable_range: take("reliable_range")?,
            consistency2: take("consistency2")?,
            consistency_steps: count(take("consistency_steps")?, "consistency_steps")?,
            window_steps: count(take("window_steps")?, "window_steps")?,
            refit_steps: count(take("refit_steps")?, "refit_steps")?,
            iterations: count(take("iterations")?, "iterations")? as usize,
            max_lines: count(take("max_lines")?, "max_lines")? as usize,
            fit: FitParams {
                inlier: take("inlier")?,
                min_inliers: count(take("min_inliers")?, "min_inliers")? as usize,
                max_gap: take("max_gap")?,
            },
            extent_margin: take("extent_margin")?,
            critical_angle: take("critical_angle")?,
            range_tolerance: take("range_tolerance")?,
            min_confidence: take("min_confidence")?,
            action: match action {
                "discard" => Action::Discard,
                "clip" => Action::Clip,
                "weaken" => Action::Weaken,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "lfp action must be discard, clip or weaken, got {other:?}"
                    )))
                }
            },
            mount,
        };
        if let Some(name) = s.keys().next() {
            return Err(PyValueError::new_err(format!("unknown lfp setting {name}")));
        }
        let ((sh, sl), (ih, il)) = rng;
        let rng = Pcg64 {
            state: (u128::from(sh) << 64) | u128::from(sl),
            inc: (u128::from(ih) << 64) | u128::from(il),
        };
        let n = settings.mount.len();
        Ok(PyLfpState {
            inner: lfp::LfpState::new(settings, rng),
            n,
        })
    }

    /// Filters `T` steps in order: `poses` `(T, 3)` world robot poses `[x, y, theta]`,
    /// `ranges` `(T, n)` readings [m]. Returns `(ranges, specular, predicted, incidence)`,
    /// each `(T, n)`: the readings as the builder gets them, which were judged specular, and
    /// the predicted range and incidence (NaN without a prediction).
    fn steps<'py>(
        &mut self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        ranges: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let t = poses.shape()[0];
        if poses.shape()[1] != 3 || ranges.shape() != [t, self.n] {
            return Err(PyValueError::new_err(format!(
                "poses must have shape (T, 3) and ranges (T, {})",
                self.n
            )));
        }
        let (p, r) = (slice(&poses, "poses")?, slice(&ranges, "ranges")?);
        let blank = Assessed {
            range: 0.0,
            predicted: 0.0,
            incidence: 0.0,
            specular: false,
        };
        let mut out = vec![blank; t * self.n];
        // numpy's exp, for the agreements at the threshold (the reference's own exp).
        let np_exp = py.import("numpy")?.getattr("exp")?;
        let mut failed: Option<PyErr> = None;
        let mut tie = |q: f64| -> f64 {
            // On a one-element array, as the reference's masked arrays.
            let got = np_exp
                .call1((PyArray1::from_slice(py, &[q]),))
                .and_then(|v| v.call_method1("item", (0,)))
                .and_then(|v| v.extract::<f64>());
            got.unwrap_or_else(|e| {
                failed.get_or_insert(e);
                q.exp()
            })
        };
        for (k, chunk) in out.chunks_exact_mut(self.n).enumerate() {
            let pose = (p[3 * k], p[3 * k + 1], p[3 * k + 2]);
            let row = &r[k * self.n..(k + 1) * self.n];
            self.inner.step(pose, row, chunk, &mut tie);
        }
        if let Some(e) = failed {
            return Err(e);
        }
        let cols = |f: fn(&Assessed) -> f64| -> Bound<'py, PyArray2<f64>> {
            to_2d(py, out.iter().map(f).collect(), t, self.n)
        };
        let specular = to_2d(py, out.iter().map(|a| a.specular).collect(), t, self.n);
        PyTuple::new(
            py,
            [
                cols(|a| a.range).into_any(),
                specular.into_any(),
                cols(|a| a.predicted).into_any(),
                cols(|a| a.incidence).into_any(),
            ],
        )
    }

    /// The current line features, `(S, 8)` rows `[normal_x, normal_y, centre_x, centre_y,
    /// direction_x, direction_y, lo, hi]` (as `_core.fit_segments`).
    fn segments<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        segment_rows(py, self.inner.segments())
    }

    /// The number of steps filtered so far.
    #[getter]
    fn step_count(&self) -> i64 {
        self.inner.steps()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLfpState>()
}
