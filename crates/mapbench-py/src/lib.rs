//! Thin PyO3 bindings of `mapbench-core`, importable as `mapbench._core`.
//!
//! The Python package validates every input (dtype, shape, C order, finite values) before it
//! calls these; here arrays are borrowed without copying, the GIL is released around every
//! kernel, and kernel errors become Python exceptions in one place, [`to_py_err`].

use mapbench_core::{edt, raster, Error, GridSpec};
use numpy::ndarray::Array2;
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;

/// The one mapping of kernel errors to Python exceptions.
fn to_py_err(e: Error) -> PyErr {
    match e {
        Error::InvalidArgument(msg) => PyValueError::new_err(msg),
        Error::TooLarge(msg) => PyMemoryError::new_err(msg),
    }
}

type SpecTuple = (f64, f64, f64, f64, usize, usize);

fn spec_from(t: SpecTuple) -> PyResult<GridSpec> {
    GridSpec::new(t.0, t.1, t.2, t.3, t.4, t.5).map_err(to_py_err)
}

fn slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    name: &str,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{name} must be C-contiguous")))
}

fn to_2d<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    rows: usize,
    cols: usize,
) -> Bound<'py, PyArray2<T>> {
    let a = Array2::from_shape_vec((rows, cols), v).expect("kernel returned rows x cols values");
    PyArray2::from_owned_array(py, a)
}

/// World points -> (row, col) of the cells holding them, as an (N, 2) array (may lie outside
/// the grid).
#[pyfunction]
fn world_to_cell<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    x_m: PyReadonlyArray1<'py, f64>,
    y_m: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let g = spec_from(spec)?;
    let (xs, ys) = (slice(&x_m, "x_m")?, slice(&y_m, "y_m")?);
    if xs.len() != ys.len() {
        return Err(PyValueError::new_err(
            "x_m and y_m must have the same length",
        ));
    }
    let n = xs.len();
    let out = py.detach(|| {
        let mut out = Vec::with_capacity(2 * n);
        for (&x, &y) in xs.iter().zip(ys) {
            let (r, c) = g.world_to_cell(x, y);
            out.push(r);
            out.push(c);
        }
        out
    });
    Ok(to_2d(py, out, n, 2))
}

/// (row, col) -> world points of the cell centres, as an (N, 2) array of (x_m, y_m).
#[pyfunction]
fn cell_to_world<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    rows: PyReadonlyArray1<'py, i64>,
    cols: PyReadonlyArray1<'py, i64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let g = spec_from(spec)?;
    let (rs, cs) = (slice(&rows, "rows")?, slice(&cols, "cols")?);
    if rs.len() != cs.len() {
        return Err(PyValueError::new_err(
            "rows and cols must have the same length",
        ));
    }
    let n = rs.len();
    let out = py.detach(|| {
        let mut out = Vec::with_capacity(2 * n);
        for (&r, &c) in rs.iter().zip(cs) {
            let (x, y) = g.cell_to_world(r, c);
            out.push(x);
            out.push(y);
        }
        out
    });
    Ok(to_2d(py, out, n, 2))
}

/// Cells whose centres lie inside the rings (even-odd rule), as a (rows, cols) uint8 mask.
#[pyfunction]
fn fill_even_odd<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    rings: Vec<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let g = spec_from(spec)?;
    let mut pts: Vec<Vec<(f64, f64)>> = Vec::with_capacity(rings.len());
    for ring in &rings {
        let a = ring.as_array();
        if a.ncols() != 2 {
            return Err(PyValueError::new_err(
                "each ring must be an (N, 2) array of (x_m, y_m)",
            ));
        }
        pts.push(a.rows().into_iter().map(|p| (p[0], p[1])).collect());
    }
    let mask = py
        .detach(|| raster::fill_even_odd(&g, &pts))
        .map_err(to_py_err)?;
    Ok(to_2d(py, mask, g.rows, g.cols))
}

/// Exact Euclidean distance [m] from every cell to the nearest non-zero cell of `features`, and,
/// when asked, the flat index of that nearest cell (-1 where there is none).
#[pyfunction]
#[pyo3(signature = (features, resolution_m, return_indices))]
#[allow(clippy::type_complexity)]
fn distance_transform<'py>(
    py: Python<'py>,
    features: PyReadonlyArray2<'py, u8>,
    resolution_m: f64,
    return_indices: bool,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Option<Bound<'py, PyArray2<i64>>>)> {
    let (rows, cols) = (features.shape()[0], features.shape()[1]);
    let m = slice(&features, "features")?;
    let e = py.detach(|| {
        let mut e = edt::squared_edt(m, rows, cols, return_indices);
        for x in e.squared.iter_mut() {
            *x = x.sqrt() * resolution_m;
        }
        e
    });
    let idx = e.nearest.map(|v| to_2d(py, v, rows, cols));
    Ok((to_2d(py, e.squared, rows, cols), idx))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(world_to_cell, m)?)?;
    m.add_function(wrap_pyfunction!(cell_to_world, m)?)?;
    m.add_function(wrap_pyfunction!(fill_even_odd, m)?)?;
    m.add_function(wrap_pyfunction!(distance_transform, m)?)?;
    Ok(())
}
