//! The pursuit-evasion game of `mapbench_core::pursuit` as the Python class
//! `_core.PursuitGame`.

use std::collections::HashMap;

use mapbench_core::pursuit::{Evader, Game, Maps, Params, Pursuer, DIRECTIONS};
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{slice, to_2d, to_py_err};

/// A game on a pair of maps, played episode by episode.
///
/// `PursuitGame(ideal_clear, map_clear, ideal_occ, map_occ, k, settings, pursuer, evader)`:
/// four (rows, cols) uint8 masks (the configuration space and the occluders of the ideal and
/// of the pursuer's map), the coarse factor `k`, and `settings` by name in coarse cells per
/// step and fine cells: `steps`, `pursuer_rate`, `evader_rate`, `sensor_range` (fine cells),
/// `tag_distance` (fine cells), `min_separation` (fine cells). `pursuer` is "random",
/// "greedy" or "information"; `evader` "static", "random" or "flee". Cells are coarse
/// `(row, col)`; directions 0 stay, 1 row + 1, 2 row - 1, 3 col + 1, 4 col - 1.
#[pyclass(name = "PursuitGame", module = "mapbench._core")]
pub struct PyGame {
    inner: Game,
}

type Played<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray2<f32>>,
);

fn take(s: &mut HashMap<String, f64>, name: &str) -> PyResult<f64> {
    s.remove(name)
        .ok_or_else(|| PyValueError::new_err(format!("pursuit setting {name} missing")))
}

fn dir(d: Option<usize>, who: &str) -> PyResult<Option<usize>> {
    match d {
        Some(v) if v >= DIRECTIONS => Err(PyValueError::new_err(format!(
            "the {who}'s direction must be 0..4, got {v}"
        ))),
        other => Ok(other),
    }
}

impl PyGame {
    fn cell(&self, c: usize) -> (usize, usize) {
        (c / self.inner.maps.ccols, c % self.inner.maps.ccols)
    }

    fn flat(&self, rc: (usize, usize), what: &str) -> PyResult<usize> {
        let m = &self.inner.maps;
        if rc.0 >= m.crows || rc.1 >= m.ccols {
            return Err(PyValueError::new_err(format!(
                "{what} {rc:?} is outside the {} x {} game grid",
                m.crows, m.ccols
            )));
        }
        Ok(rc.0 * m.ccols + rc.1)
    }
}

#[pymethods]
impl PyGame {
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        ideal_clear: PyReadonlyArray2<'_, u8>,
        map_clear: PyReadonlyArray2<'_, u8>,
        ideal_occ: PyReadonlyArray2<'_, u8>,
        map_occ: PyReadonlyArray2<'_, u8>,
        k: usize,
        settings: HashMap<String, f64>,
        pursuer: &str,
        evader: &str,
    ) -> PyResult<Self> {
        let shape = ideal_clear.shape().to_vec();
        for (a, name) in [
            (&map_clear, "map_clear"),
            (&ideal_occ, "ideal_occ"),
            (&map_occ, "map_occ"),
        ] {
            if a.shape() != shape.as_slice() {
                return Err(PyValueError::new_err(format!(
                    "{name} must have the shape of ideal_clear"
                )));
            }
        }
        let pursuer = match pursuer {
            "random" => Pursuer::Random,
            "greedy" => Pursuer::Greedy,
            "information" => Pursuer::Information,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown pursuer kernel {other:?}"
                )))
            }
        };
        let evader = match evader {
            "static" => Evader::Static,
            "random" => Evader::Random,
            "flee" => Evader::Flee,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown evader kernel {other:?}"
                )))
            }
        };
        let mut s = settings;
        let steps = take(&mut s, "steps")?;
        if !(steps.is_finite() && steps >= 0.0 && steps.fract() == 0.0) {
            return Err(PyValueError::new_err("steps must be a whole number >= 0"));
        }
        let range = take(&mut s, "sensor_range")?;
        let tag = take(&mut s, "tag_distance")?;
        let params = Params {
            steps: steps as usize,
            pursuer_rate: take(&mut s, "pursuer_rate")?,
            evader_rate: take(&mut s, "evader_rate")?,
            sensor_range2: range * range,
            tag_distance2: tag * tag,
            min_separation: take(&mut s, "min_separation")?,
            pursuer,
            evader,
        };
        if let Some(k) = s.keys().min() {
            return Err(PyValueError::new_err(format!(
                "unknown pursuit setting {k}"
            )));
        }
        let (rows, cols) = (shape[0], shape[1]);
        let (ic, mc) = (
            slice(&ideal_clear, "ideal_clear")?,
            slice(&map_clear, "map_clear")?,
        );
        let (io, mo) = (slice(&ideal_occ, "ideal_occ")?, slice(&map_occ, "map_occ")?);
        let inner = py
            .detach(|| {
                let maps = Maps::new(ic, mc, io, mo, rows, cols, k)?;
                Game::new(maps, params)
            })
            .map_err(to_py_err)?;
        Ok(PyGame { inner })
    }

    /// Starts episode `episode` of a run seeded `seed` (start cells drawn).
    fn reset(&mut self, seed: u64, episode: u64) -> PyResult<()> {
        self.inner.reset(seed, episode).map_err(to_py_err)
    }

    /// Starts an episode from the given coarse start cells.
    fn start_at(
        &mut self,
        pursuer: (usize, usize),
        evader: (usize, usize),
        seed: u64,
        episode: u64,
    ) -> PyResult<()> {
        let (p, e) = (self.flat(pursuer, "pursuer")?, self.flat(evader, "evader")?);
        let m = &self.inner.maps;
        if m.ideal_trav[p] == 0 || m.ideal_trav[e] == 0 {
            return Err(PyValueError::new_err(
                "start cells must be traversable game cells of the ideal map",
            ));
        }
        self.inner.start_at(p, e, seed, episode);
        Ok(())
    }

    /// Plays one time step; the directions, when given, replace the policies' choices (they
    /// are used only at the time steps where that agent completes a step). Returns `done`.
    #[pyo3(signature = (pursuer=None, evader=None))]
    fn step(&mut self, pursuer: Option<usize>, evader: Option<usize>) -> PyResult<bool> {
        let (p, e) = (dir(pursuer, "pursuer")?, dir(evader, "evader")?);
        Ok(self.inner.step(p, e))
    }

    /// Whether the agent completes a step at the current time step.
    fn moves_now(&self) -> (bool, bool) {
        let (t, p) = (self.inner.t, &self.inner.params);
        (
            mapbench_core::pursuit::moves_at(t, p.pursuer_rate),
            mapbench_core::pursuit::moves_at(t, p.evader_rate),
        )
    }

    /// Plays episodes `first..first + count` with the built-in policies, without the GIL:
    /// (tag step or -1 when censored, bumps, time steps in sight, starts (N, 4) as pursuer
    /// row, col, evader row, col, entropy (N, steps + 1) [bits] with 0 after a tag).
    fn play<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        first: u64,
        count: u64,
    ) -> PyResult<Played<'py>> {
        let steps = self.inner.params.steps + 1;
        crate::guard_cells(count as usize, steps * 4, "the entropy traces")?;
        let out = py
            .detach(|| self.inner.play(seed, first, count))
            .map_err(to_py_err)?;
        let mut ent = vec![0f32; out.len() * steps];
        let mut starts = Vec::with_capacity(out.len() * 4);
        for (i, o) in out.iter().enumerate() {
            ent[i * steps..i * steps + o.entropy.len()].copy_from_slice(&o.entropy);
            let (p, e) = (self.cell(o.start.0), self.cell(o.start.1));
            starts.extend([p.0 as i64, p.1 as i64, e.0 as i64, e.1 as i64]);
        }
        let tags = out
            .iter()
            .map(|o| o.tag_step.map_or(-1, |t| t as i64))
            .collect();
        let n = out.len();
        Ok((
            PyArray1::from_vec(py, tags),
            PyArray1::from_vec(py, out.iter().map(|o| o.bumps as i64).collect()),
            PyArray1::from_vec(py, out.iter().map(|o| o.seen_steps as i64).collect()),
            to_2d(py, starts, n, 4),
            to_2d(py, ent, n, steps),
        ))
    }

    /// The normalised belief, (coarse rows, coarse cols) float32.
    fn belief<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let m = &self.inner.maps;
        to_2d(py, self.inner.belief.probabilities(), m.crows, m.ccols)
    }

    /// The coarse traversable cells of the ideal (`ideal=True`) or of the pursuer's map.
    #[pyo3(signature = (ideal=false))]
    fn traversable<'py>(&self, py: Python<'py>, ideal: bool) -> Bound<'py, PyArray2<u8>> {
        let m = &self.inner.maps;
        let t = if ideal { &m.ideal_trav } else { &m.map_trav };
        to_2d(py, t.clone(), m.crows, m.ccols)
    }

    /// The cells of the ideal's largest component, (N, 2) coarse (row, col).
    fn reachable<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let m = &self.inner.maps;
        let v: Vec<i64> = m
            .reachable
            .iter()
            .flat_map(|&c| {
                let (r, k) = self.cell(c as usize);
                [r as i64, k as i64]
            })
            .collect();
        to_2d(py, v, m.reachable.len(), 2)
    }

    #[getter]
    fn pursuer(&self) -> (usize, usize) {
        self.cell(self.inner.pursuer)
    }
    #[getter]
    fn evader(&self) -> (usize, usize) {
        self.cell(self.inner.evader)
    }
    #[getter]
    fn t(&self) -> usize {
        self.inner.t
    }
    #[getter]
    fn tagged(&self) -> bool {
        self.inner.tagged
    }
    #[getter]
    fn seen(&self) -> bool {
        self.inner.seen
    }
    #[getter]
    fn bumps(&self) -> u32 {
        self.inner.bumps
    }
    #[getter]
    fn seen_steps(&self) -> usize {
        self.inner.seen_steps
    }
    #[getter]
    fn done(&self) -> bool {
        self.inner.done()
    }
    #[getter]
    fn entropy(&self) -> f64 {
        self.inner.belief.entropy()
    }
    #[getter]
    fn entropy_trace<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.inner.entropy.clone())
    }
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.inner.maps.crows, self.inner.maps.ccols)
    }
    #[getter]
    fn k(&self) -> usize {
        self.inner.maps.k
    }
}

/// Adds `PursuitGame` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGame>()
}
