//! Thin PyO3 bindings of `mapbench-core`, importable as `mapbench._core`.
//!
//! The Python package validates every input (dtype, shape, C order, finite values) before it
//! calls these; here arrays are borrowed without copying, the GIL is released around every
//! kernel, and kernel errors become Python exceptions in one place, [`to_py_err`].

mod builders;
mod lfp;
mod pursuit;
mod raycaster;
use mapbench_core::{
    edt, label as cc, lines, localise, paths, raster, raycast, sonar, visibility, voronoi, Error,
    GridSpec,
};
use numpy::ndarray::Array2;
use numpy::{
    PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;

/// The one mapping of kernel errors to Python exceptions: `mapbench.errors.InvalidInputError`
/// (a `ValueError`) and `ResourceLimitError` (a `MemoryError`), both `MapbenchError`s the CLI
/// prints as one line; the plain built-ins should `mapbench.errors` be unimportable.
fn to_py_err(e: Error) -> PyErr {
    let (class, msg) = match e {
        Error::InvalidArgument(msg) => ("InvalidInputError", msg),
        Error::TooLarge(msg) => ("ResourceLimitError", msg),
    };
    Python::attach(|py| {
        let made = py
            .import("mapbench.errors")
            .and_then(|m| m.getattr(class))
            .and_then(|cls| cls.call1((msg.as_str(),)));
        match made {
            Ok(instance) => PyErr::from_value(instance),
            Err(_) if class == "ResourceLimitError" => PyMemoryError::new_err(msg),
            Err(_) => PyValueError::new_err(msg),
        }
    })
}

/// Refuses, before a kernel runs, a grid whose working memory (`per_cell` bytes for each of
/// `cells`) cannot be allocated: for a kernel whose own allocations still abort on failure
/// (the pursuit's entropy traces); the grid kernels' allocations are fallible themselves.
fn guard_cells(cells: usize, per_cell: usize, what: &str) -> PyResult<()> {
    let bytes = mapbench_core::alloc::bytes_for(cells, per_cell, what).map_err(to_py_err)?;
    mapbench_core::alloc::probe(bytes, what).map_err(to_py_err)
}

/// Refuses, from its shape alone, a grid whose first buffer (`per_cell` bytes for each of
/// `cells`) overflows the address space. The kernels' own allocations are fallible, so this
/// spends and probes no memory: it only orders the errors, so that a view too large is refused
/// by its size before it is refused by its memory order (which `slice` checks).
fn check_cells(cells: usize, per_cell: usize, what: &str) -> PyResult<()> {
    mapbench_core::alloc::bytes_for(cells, per_cell, what)
        .map(drop)
        .map_err(to_py_err)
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

/// Hands the pages of freed kernel scratch memory back to the OS. glibc keeps freed heap chunks
/// resident, and a later allocation larger than those holes (a distance map, say) cannot reuse
/// them, so without this a kernel's temporaries would add to the peak of everything after it.
/// Called before the big kernels too, for what was freed since. A no-op off glibc.
fn release_scratch() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> std::os::raw::c_int;
        }
        // SAFETY: malloc_trim only returns free memory to the system; it takes no pointer.
        unsafe {
            malloc_trim(0);
        }
    }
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

/// Applies a pointwise conversion to two coordinate arrays of the same length, without the GIL,
/// and returns the results as an (N, 2) array.
fn map_pairs<'py, A, B, F>(
    py: Python<'py>,
    a: &PyReadonlyArray1<'py, A>,
    b: &PyReadonlyArray1<'py, A>,
    names: (&str, &str),
    f: F,
) -> PyResult<Bound<'py, PyArray2<B>>>
where
    A: numpy::Element + Copy + Sync,
    B: numpy::Element + Send,
    F: Fn(A, A) -> (B, B) + Sync,
{
    let (xs, ys) = (slice(a, names.0)?, slice(b, names.1)?);
    if xs.len() != ys.len() {
        return Err(PyValueError::new_err(format!(
            "{} and {} must have the same length",
            names.0, names.1
        )));
    }
    let n = xs.len();
    let out = py
        .detach(|| {
            let mut out = Vec::new();
            mapbench_core::alloc::reserve(&mut out, 2 * n, "the converted points")?;
            for (&x, &y) in xs.iter().zip(ys) {
                let (p, q) = f(x, y);
                out.push(p);
                out.push(q);
            }
            Ok(out)
        })
        .map_err(to_py_err)?;
    Ok(to_2d(py, out, n, 2))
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
    map_pairs(py, &x_m, &y_m, ("x_m", "y_m"), |x, y| g.world_to_cell(x, y))
}

/// World points -> continuous grid-local coordinates (u along columns, v along rows) in cells,
/// as an (N, 2) array.
#[pyfunction]
fn world_to_local<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    x_m: PyReadonlyArray1<'py, f64>,
    y_m: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let g = spec_from(spec)?;
    map_pairs(py, &x_m, &y_m, ("x_m", "y_m"), |x, y| {
        g.world_to_local(x, y)
    })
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
    map_pairs(py, &rows, &cols, ("rows", "cols"), |r, c| {
        g.cell_to_world(r, c)
    })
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
    check_cells(rows * cols, 8, "the distance transform's squared distances")?;
    let m = slice(&features, "features")?;
    let e = py
        .detach(|| -> Result<edt::Edt, Error> {
            if !return_indices {
                // The square root is taken as each row of the second pass completes.
                let squared = edt::distance(m, rows, cols, resolution_m)?;
                return Ok(edt::Edt {
                    squared,
                    nearest: None,
                });
            }
            let mut e = edt::squared_edt(m, rows, cols, return_indices)?;
            for x in e.squared.iter_mut() {
                *x = x.sqrt() * resolution_m;
            }
            Ok(e)
        })
        .map_err(to_py_err)?;
    let idx = e.nearest.map(|v| to_2d(py, v, rows, cols));
    Ok((to_2d(py, e.squared, rows, cols), idx))
}

/// `distance_transform` without nearest features, into `out` (C-contiguous, the shape of
/// `features`; every value is overwritten). The caller allocates it with NumPy, which asks the
/// kernel for huge pages for large arrays: the page faults of a fresh 8-byte-a-cell map are
/// then a few hundred per GiB rather than a quarter of a million.
#[pyfunction]
fn distance_transform_into<'py>(
    py: Python<'py>,
    features: PyReadonlyArray2<'py, u8>,
    resolution_m: f64,
    mut out: PyReadwriteArray2<'py, f64>,
) -> PyResult<()> {
    let (rows, cols) = (features.shape()[0], features.shape()[1]);
    if out.shape() != features.shape() {
        return Err(PyValueError::new_err(format!(
            "out has shape {:?}, features {:?}",
            out.shape(),
            features.shape()
        )));
    }
    let m = slice(&features, "features")?;
    let o = out
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err("out must be C-contiguous"))?;
    py.detach(|| edt::distance_into(m, rows, cols, resolution_m, o))
        .map_err(to_py_err)
}

/// 1 where the distance [m] to the nearest zero cell of `free` (cells of `resolution_m`) is at
/// least `min_m`, 0 elsewhere: the same test as on `distance_transform(free == 0)`, without
/// its 8-byte-a-cell distance map.
#[pyfunction]
fn clear_of_nonfree<'py>(
    py: Python<'py>,
    free: PyReadonlyArray2<'py, u8>,
    resolution_m: f64,
    min_m: f64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (rows, cols) = (free.shape()[0], free.shape()[1]);
    check_cells(rows * cols, 4, "clear_of_nonfree's nearest rows")?;
    let m = slice(&free, "free")?;
    let out = py
        .detach(|| {
            release_scratch();
            let out = edt::clear_of_nonfree(m, rows, cols, resolution_m, min_m);
            release_scratch();
            out
        })
        .map_err(to_py_err)?;
    Ok(to_2d(py, out, rows, cols))
}

/// Connected components of the non-zero cells: (labels 1..=n in raster order of each
/// component's first cell, 0 for background; n).
#[pyfunction]
fn label<'py>(
    py: Python<'py>,
    mask: PyReadonlyArray2<'py, u8>,
    eight_connected: bool,
) -> PyResult<(Bound<'py, PyArray2<u32>>, u32)> {
    let (rows, cols) = (mask.shape()[0], mask.shape()[1]);
    // The labels first: a view too large for them is refused by its size, before its order.
    let mut labels = mapbench_core::alloc::zeroed(rows * cols, cc::LABELS).map_err(to_py_err)?;
    let m = slice(&mask, "mask")?;
    let n = py
        .detach(|| {
            release_scratch();
            let out = cc::label_into(m, rows, cols, eight_connected, &mut labels);
            release_scratch();
            out
        })
        .map_err(to_py_err)?;
    Ok((to_2d(py, labels, rows, cols), n))
}

/// Shortest 8-connected path lengths [m] from the source cells (flat indices) through the
/// traversable cells; infinity where unreachable.
#[pyfunction]
fn grid_distances<'py>(
    py: Python<'py>,
    traversable: PyReadonlyArray2<'py, u8>,
    sources: PyReadonlyArray1<'py, i64>,
    resolution_m: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (rows, cols) = (traversable.shape()[0], traversable.shape()[1]);
    check_cells(rows * cols, 8, "the path search's distances")?;
    let t = slice(&traversable, "traversable")?;
    let mut src = Vec::new();
    for &s in slice(&sources, "sources")? {
        src.push(
            usize::try_from(s)
                .map_err(|_| PyValueError::new_err(format!("negative source index {s}")))?,
        );
    }
    let d = py
        .detach(|| {
            release_scratch();
            let d = paths::grid_distances(t, rows, cols, &src, resolution_m);
            release_scratch();
            d
        })
        .map_err(to_py_err)?;
    Ok(to_2d(py, d, rows, cols))
}

/// `grid_distances` at the flat `targets` only, in their order; the search stops once every
/// target is settled (the same distances).
#[pyfunction]
fn grid_distances_to<'py>(
    py: Python<'py>,
    traversable: PyReadonlyArray2<'py, u8>,
    sources: PyReadonlyArray1<'py, i64>,
    targets: PyReadonlyArray1<'py, i64>,
    resolution_m: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (rows, cols) = (traversable.shape()[0], traversable.shape()[1]);
    check_cells(rows * cols, 8, "the path search's distances")?;
    let t = slice(&traversable, "traversable")?;
    let index = |s: i64, what: &str| {
        usize::try_from(s).map_err(|_| PyValueError::new_err(format!("negative {what} index {s}")))
    };
    let src = slice(&sources, "sources")?
        .iter()
        .map(|&s| index(s, "source"))
        .collect::<PyResult<Vec<usize>>>()?;
    let tgt = slice(&targets, "targets")?
        .iter()
        .map(|&s| index(s, "target"))
        .collect::<PyResult<Vec<usize>>>()?;
    let d = py
        .detach(|| {
            release_scratch();
            let d = paths::grid_distances_to(t, rows, cols, &src, &tgt, resolution_m);
            release_scratch();
            d
        })
        .map_err(to_py_err)?;
    Ok(PyArray1::from_vec(py, d))
}

/// The cells of a shortest path (flat indices, source first) from `source` to `target` through
/// the traversable cells; empty when there is none.
#[pyfunction]
fn shortest_path<'py>(
    py: Python<'py>,
    traversable: PyReadonlyArray2<'py, u8>,
    source: usize,
    target: usize,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let (rows, cols) = (traversable.shape()[0], traversable.shape()[1]);
    check_cells(rows * cols, 8, "the path search's distances")?;
    let t = slice(&traversable, "traversable")?;
    let path = py
        .detach(|| {
            let d = paths::grid_distances(t, rows, cols, &[source], 1.0)?;
            paths::path_to(t, &d, rows, cols, target, 1.0)
        })
        .map_err(to_py_err)?;
    Ok(PyArray1::from_vec(
        py,
        path.into_iter().map(|i| i as i64).collect(),
    ))
}

/// Whether the segment between the centres of cells `a` and `b` crosses no occluder other than
/// `b` (flat indices).
#[pyfunction]
fn line_of_sight(occluders: PyReadonlyArray2<'_, u8>, a: usize, b: usize) -> PyResult<bool> {
    let (rows, cols) = (occluders.shape()[0], occluders.shape()[1]);
    if a >= rows * cols || b >= rows * cols {
        return Err(PyValueError::new_err(format!(
            "cells {a}, {b} are outside the grid"
        )));
    }
    let o = slice(&occluders, "occluders")?;
    Ok(visibility::line_of_sight(o, rows, cols, a, b))
}

/// Cells seen from any region cell within `range_cells` (first occluder on a line included).
#[pyfunction]
fn seen_from<'py>(
    py: Python<'py>,
    region: PyReadonlyArray2<'py, u8>,
    occluders: PyReadonlyArray2<'py, u8>,
    range_cells: f64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (rows, cols) = (region.shape()[0], region.shape()[1]);
    if occluders.shape() != region.shape() {
        return Err(PyValueError::new_err(
            "region and occluders differ in shape",
        ));
    }
    if !(range_cells.is_finite() && range_cells >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "range must be finite and >= 0, got {range_cells}"
        )));
    }
    let (r, o) = (slice(&region, "region")?, slice(&occluders, "occluders")?);
    let seen = py
        .detach(|| {
            let seen = visibility::seen_from(r, o, rows, cols, range_cells);
            release_scratch();
            seen
        })
        .map_err(to_py_err)?;
    Ok(to_2d(py, seen, rows, cols))
}

fn check_grid_args(
    occ: &PyReadonlyArray2<'_, u8>,
    dist: &Option<PyReadonlyArray2<'_, f64>>,
    poses: &PyReadonlyArray2<'_, f64>,
    max_range: f64,
) -> PyResult<()> {
    if let Some(d) = dist {
        if d.shape() != occ.shape() {
            return Err(PyValueError::new_err(
                "the distance field and the grid differ in shape",
            ));
        }
    }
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
    Ok(())
}

/// Casts one ray per pose row (u, v, angle; grid-local cells and radians) on the occupied
/// cells; returns (distance [cells], hit cell flat index or -1, face normal (N, 2)).
#[pyfunction]
#[pyo3(signature = (occ, dist, poses, max_range))]
#[allow(clippy::type_complexity)]
fn cast_rays<'py>(
    py: Python<'py>,
    occ: PyReadonlyArray2<'py, u8>,
    dist: Option<PyReadonlyArray2<'py, f64>>,
    poses: PyReadonlyArray2<'py, f64>,
    max_range: f64,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray2<f64>>,
)> {
    check_grid_args(&occ, &dist, &poses, max_range)?;
    let (rows, cols) = (occ.shape()[0], occ.shape()[1]);
    let o = slice(&occ, "occ")?;
    let d = match &dist {
        Some(d) => Some(slice(d, "dist")?),
        None => None,
    };
    let p = slice(&poses, "poses")?;
    let origins: Vec<(f64, f64)> = p.chunks_exact(3).map(|q| (q[0], q[1])).collect();
    let angles: Vec<f64> = p.chunks_exact(3).map(|q| q[2]).collect();
    if origins
        .iter()
        .any(|&(u, v)| !(u.is_finite() && v.is_finite()))
        || angles.iter().any(|a| !a.is_finite())
    {
        return Err(PyValueError::new_err("poses must be finite"));
    }
    let hits = py.detach(|| raycast::cast_many(o, d, rows, cols, &origins, &angles, max_range));
    let n = hits.len();
    let distance: Vec<f64> = hits.iter().map(|h| h.distance).collect();
    let cell: Vec<i64> = hits
        .iter()
        .map(|h| h.cell.map_or(-1, |c| c as i64))
        .collect();
    let normal: Vec<f64> = hits.iter().flat_map(|h| [h.normal.0, h.normal.1]).collect();
    Ok((
        PyArray1::from_vec(py, distance),
        PyArray1::from_vec(py, cell),
        to_2d(py, normal, n, 2),
    ))
}

/// Noiseless sonar readings, one per pose row (u, v, heading; grid-local cells and radians):
/// (range [cells], kind code 1 direct / 2 multipath / 4 none, true axis range [cells]);
/// `diffuse` the surfaces' probability of a diffuse echo at normal incidence, `salts` one
/// draw seed per pose (None: 0 for all); `materials` (one index per cell of `occ`) and
/// `material_diffuse` (the probability of indices 1, 2, ...) give cells their own (0: `diffuse`).
#[pyfunction]
#[pyo3(signature = (occ, dist, poses, beam_width, ray_step, critical_angle, max_bounces, min_range, max_range, normal_radius, diffuse, salts, materials=None, material_diffuse=None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn sonar_scan<'py>(
    py: Python<'py>,
    occ: PyReadonlyArray2<'py, u8>,
    dist: Option<PyReadonlyArray2<'py, f64>>,
    poses: PyReadonlyArray2<'py, f64>,
    beam_width: f64,
    ray_step: f64,
    critical_angle: f64,
    max_bounces: u32,
    min_range: f64,
    max_range: f64,
    normal_radius: i64,
    diffuse: f64,
    salts: Option<PyReadonlyArray1<'py, u64>>,
    materials: Option<PyReadonlyArray2<'py, u8>>,
    material_diffuse: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<f64>>,
)> {
    check_grid_args(&occ, &dist, &poses, max_range)?;
    let params = sonar::SonarParams {
        beam_width,
        ray_step,
        critical_angle,
        max_bounces,
        min_range,
        max_range,
        normal_radius,
        diffuse,
    };
    params.check().map_err(to_py_err)?;
    let (rows, cols) = (occ.shape()[0], occ.shape()[1]);
    let o = slice(&occ, "occ")?;
    let d = match &dist {
        Some(d) => Some(slice(d, "dist")?),
        None => None,
    };
    let p = slice(&poses, "poses")?;
    let pts: Vec<(f64, f64, f64)> = p.chunks_exact(3).map(|q| (q[0], q[1], q[2])).collect();
    if pts
        .iter()
        .any(|&(u, v, a)| !(u.is_finite() && v.is_finite() && a.is_finite()))
    {
        return Err(PyValueError::new_err("poses must be finite"));
    }
    let salts = match &salts {
        Some(s) => {
            let s = s
                .as_slice()
                .map_err(|_| PyValueError::new_err("salts must be contiguous"))?;
            if s.len() != pts.len() {
                return Err(PyValueError::new_err("salts must have one value per pose"));
            }
            Some(s)
        }
        None => None,
    };
    let table = match &material_diffuse {
        Some(t) => Some(
            t.as_slice()
                .map_err(|_| PyValueError::new_err("material_diffuse must be contiguous"))?,
        ),
        None => None,
    };
    let mats = match (&materials, table) {
        (Some(m), Some(diffuse)) => {
            if m.shape() != occ.shape() {
                return Err(PyValueError::new_err(
                    "materials must have the shape of occ",
                ));
            }
            let index = slice(m, "materials")?;
            let mats = sonar::Materials { index, diffuse };
            mats.check(rows * cols).map_err(to_py_err)?;
            Some(mats)
        }
        (None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "materials and material_diffuse go together",
            ))
        }
    };
    let echoes =
        py.detach(|| sonar::sonar_scan(o, d, rows, cols, &pts, &params, mats.as_ref(), salts));
    Ok((
        PyArray1::from_vec(py, echoes.iter().map(|e| e.range).collect()),
        PyArray1::from_vec(py, echoes.iter().map(|e| e.kind).collect()),
        PyArray1::from_vec(py, echoes.iter().map(|e| e.axis_range).collect()),
    ))
}

/// The arrays of a Voronoi graph, see `voronoi_graph`.
type GraphArrays<'py> = (
    Bound<'py, PyArray2<u8>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
);

/// The Voronoi skeleton and graph of the free cells whose clearance is at least
/// `min_clearance_cells`. Returns (skeleton mask, node cells, node kinds,
/// edge node pairs (E, 2), edge lengths [cells], edge minimum clearances [cells], edge cells
/// concatenated, offsets (E + 1) into them).
#[pyfunction]
fn voronoi_graph<'py>(
    py: Python<'py>,
    free: PyReadonlyArray2<'py, u8>,
    min_clearance_cells: f64,
    min_branch_cells: f64,
) -> PyResult<GraphArrays<'py>> {
    let (rows, cols) = (free.shape()[0], free.shape()[1]);
    check_cells(rows * cols, 4, "the Voronoi skeleton's clearance")?;
    let m = slice(&free, "free")?;
    // The clearance is not returned (callers recompute it when they need it): dropping it here
    // keeps 8 bytes a cell out of the peak of every caller that does not.
    let (skeleton, g) = py
        .detach(|| -> Result<_, Error> {
            release_scratch();
            let built = voronoi::skeleton(m, rows, cols, min_clearance_cells).and_then(|skel| {
                let g = voronoi::graph(&skel, rows, cols, min_branch_cells)?;
                Ok((skel.mask, g))
            });
            release_scratch();
            built
        })
        .map_err(to_py_err)?;
    let node_cells: Vec<i64> = g.nodes.iter().map(|n| n.cell as i64).collect();
    let kinds: Vec<u8> = g.nodes.iter().map(|n| n.kind as u8).collect();
    let mut pairs = Vec::with_capacity(2 * g.edges.len());
    let mut cells = Vec::new();
    let mut offsets = vec![0i64];
    for e in &g.edges {
        pairs.push(e.a as i64);
        pairs.push(e.b as i64);
        cells.extend(e.cells.iter().map(|&c| c as i64));
        offsets.push(cells.len() as i64);
    }
    let lengths: Vec<f64> = g.edges.iter().map(|e| e.length_cells).collect();
    let clear: Vec<f64> = g.edges.iter().map(|e| e.min_clearance_cells).collect();
    let n_edges = g.edges.len();
    Ok((
        to_2d(py, skeleton, rows, cols),
        PyArray1::from_vec(py, node_cells),
        PyArray1::from_vec(py, kinds),
        to_2d(py, pairs, n_edges, 2),
        PyArray1::from_vec(py, lengths),
        PyArray1::from_vec(py, clear),
        PyArray1::from_vec(py, cells),
        PyArray1::from_vec(py, offsets),
    ))
}

fn pairs2(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<(f64, f64)>> {
    if a.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (n, 2)"
        )));
    }
    Ok(slice(a, name)?
        .chunks_exact(2)
        .map(|c| (c[0], c[1]))
        .collect())
}

/// RANSAC consensus counts: for each line through `origins[k]` with unit normal `normals[k]`,
/// the number of `points` within `tol` of it.
#[pyfunction]
fn line_support<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    origins: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    tol: f64,
) -> PyResult<Bound<'py, PyArray1<u32>>> {
    let (p, o, n) = (
        pairs2(&points, "points")?,
        pairs2(&origins, "origins")?,
        pairs2(&normals, "normals")?,
    );
    if o.len() != n.len() {
        return Err(PyValueError::new_err(
            "origins and normals differ in length",
        ));
    }
    let counts = py.detach(|| lines::line_support(&p, &o, &n, tol));
    Ok(PyArray1::from_vec(py, counts))
}

/// Sequential RANSAC line segments (see `mapbench_core::lines::fit_segments`): one row per
/// segment, `[normal_x, normal_y, centre_x, centre_y, direction_x, direction_y, lo, hi]`.
#[pyfunction]
fn fit_segments<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    uniforms: numpy::PyReadonlyArray3<'py, f64>,
    inlier: f64,
    min_inliers: usize,
    max_gap: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pts = pairs2(&points, "points")?;
    let shape = uniforms.shape().to_vec();
    if shape[2] != 2 {
        return Err(PyValueError::new_err(
            "uniforms must have shape (lines, draws, 2)",
        ));
    }
    let flat = slice(&uniforms, "uniforms")?;
    let draws: Vec<Vec<(f64, f64)>> = flat
        .chunks_exact(shape[1] * 2)
        .map(|line| line.chunks_exact(2).map(|c| (c[0], c[1])).collect())
        .collect();
    let params = lines::FitParams {
        inlier,
        min_inliers,
        max_gap,
    };
    let segs = py.detach(|| lines::fit_segments(&pts, &draws, &params));
    Ok(segment_rows(py, &segs))
}

/// Segments as an `(S, 8)` array, one row `[normal_x, normal_y, centre_x, centre_y,
/// direction_x, direction_y, lo, hi]` per segment.
fn segment_rows<'py>(py: Python<'py>, segs: &[lines::Segment]) -> Bound<'py, PyArray2<f64>> {
    let rows: Vec<f64> = segs
        .iter()
        .flat_map(|s| {
            [
                s.normal.0,
                s.normal.1,
                s.centre.0,
                s.centre.1,
                s.direction.0,
                s.direction.1,
                s.lo,
                s.hi,
            ]
        })
        .collect();
    to_2d(py, rows, segs.len(), 8)
}

/// Nearest crossings of rays `(n, 4)` `[sx, sy, dx, dy]` with segments `(S, 8)` in the layout
/// of [`fit_segments`]: `(n, 2)` `[t, incidence]`, NaN where a ray meets none.
#[pyfunction]
fn nearest_crossings<'py>(
    py: Python<'py>,
    rays: PyReadonlyArray2<'py, f64>,
    segments: PyReadonlyArray2<'py, f64>,
    max_range: f64,
    margin: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if rays.shape()[1] != 4 || segments.shape()[1] != 8 {
        return Err(PyValueError::new_err(
            "rays must have shape (n, 4) and segments (k, 8)",
        ));
    }
    let r: Vec<(f64, f64, f64, f64)> = slice(&rays, "rays")?
        .chunks_exact(4)
        .map(|c| (c[0], c[1], c[2], c[3]))
        .collect();
    let segs: Vec<lines::Segment> = slice(&segments, "segments")?
        .chunks_exact(8)
        .map(|c| lines::Segment {
            normal: (c[0], c[1]),
            centre: (c[2], c[3]),
            direction: (c[4], c[5]),
            lo: c[6],
            hi: c[7],
        })
        .collect();
    let out = py.detach(|| lines::nearest_crossings(&r, &segs, max_range, margin));
    let flat: Vec<f64> = out.iter().flat_map(|&(t, a)| [t, a]).collect();
    Ok(to_2d(py, flat, out.len(), 2))
}

/// The git revision the extension was built from (`""` when unknown; `-dirty` when tracked
/// files differed from it), recorded by `build.rs`.
#[pyfunction]
fn build_git_rev() -> &'static str {
    env!("MAPBENCH_GIT_REV")
}

/// Caps the threads of the kernels that spread a batch over all cores (`threads=0`, and those
/// without the argument: `cast_rays`, `sonar_scan`) at `n` in this process; 0 restores all
/// cores. The results do not depend on it. Returns the cap that was set before.
#[pyfunction]
fn set_default_threads(n: usize) -> usize {
    let before = mapbench_core::raycast::default_threads_setting();
    mapbench_core::raycast::set_default_threads(n);
    before
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(build_git_rev, m)?)?;
    m.add_function(wrap_pyfunction!(set_default_threads, m)?)?;
    m.add_function(wrap_pyfunction!(world_to_cell, m)?)?;
    m.add_function(wrap_pyfunction!(cell_to_world, m)?)?;
    m.add_function(wrap_pyfunction!(world_to_local, m)?)?;
    m.add_function(wrap_pyfunction!(fill_even_odd, m)?)?;
    m.add_function(wrap_pyfunction!(distance_transform, m)?)?;
    m.add_function(wrap_pyfunction!(distance_transform_into, m)?)?;
    m.add_function(wrap_pyfunction!(voronoi_graph, m)?)?;
    m.add_function(wrap_pyfunction!(clear_of_nonfree, m)?)?;
    m.add_function(wrap_pyfunction!(label, m)?)?;
    m.add_function(wrap_pyfunction!(line_support, m)?)?;
    m.add_function(wrap_pyfunction!(fit_segments, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_crossings, m)?)?;
    m.add_function(wrap_pyfunction!(grid_distances, m)?)?;
    m.add_function(wrap_pyfunction!(grid_distances_to, m)?)?;
    m.add_function(wrap_pyfunction!(seen_from, m)?)?;
    m.add_function(wrap_pyfunction!(shortest_path, m)?)?;
    m.add_function(wrap_pyfunction!(line_of_sight, m)?)?;
    m.add_function(wrap_pyfunction!(cast_rays, m)?)?;
    m.add_function(wrap_pyfunction!(sonar_scan, m)?)?;
    builders::register(m)?;
    lfp::register(m)?;
    pursuit::register(m)?;
    raycaster::register(m)?;
    register_localise(m)?;
    Ok(())
}

/// Named settings of the localisation kernels, taken one by one; a missing or unknown name
/// is a ValueError naming it.
struct Settings(std::collections::HashMap<String, f64>);

impl Settings {
    fn take(&mut self, name: &str) -> PyResult<f64> {
        self.0
            .remove(name)
            .ok_or_else(|| PyValueError::new_err(format!("localisation setting {name} missing")))
    }

    fn count(&mut self, name: &str) -> PyResult<usize> {
        let v = self.take(name)?;
        if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0) {
            return Err(PyValueError::new_err(format!(
                "localisation setting {name} must be a whole number >= 0, got {v}"
            )));
        }
        Ok(v as usize)
    }

    fn done(self) -> PyResult<()> {
        let mut left: Vec<&String> = self.0.keys().collect();
        left.sort();
        match left.first() {
            None => Ok(()),
            Some(k) => Err(PyValueError::new_err(format!(
                "unknown localisation setting {k}"
            ))),
        }
    }
}

fn poses3(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<localise::Pose>> {
    if a.shape()[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must be an (N, 3) array of (x_m, y_m, theta_rad)"
        )));
    }
    let v: Vec<localise::Pose> = slice(a, name)?
        .chunks_exact(3)
        .map(|c| (c[0], c[1], c[2]))
        .collect();
    if v.iter()
        .any(|p| !(p.0.is_finite() && p.1.is_finite() && p.2.is_finite()))
    {
        return Err(PyValueError::new_err(format!("{name} must be finite")));
    }
    Ok(v)
}

fn poses_out<'py>(py: Python<'py>, v: &[localise::Pose]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|p| [p.0, p.1, p.2]).collect();
    to_2d(py, flat, v.len(), 3)
}

/// The map, measurement model and sensors of a localisation run; takes the model's and the
/// sensors' settings from `s`.
fn map_model(
    spec: SpecTuple,
    occ: &PyReadonlyArray2<'_, u8>,
    dist: &PyReadonlyArray2<'_, f64>,
    model: &str,
    s: &mut Settings,
    transducers: &PyReadonlyArray2<'_, f64>,
) -> PyResult<localise::MapModel> {
    let g = spec_from(spec)?;
    if occ.shape() != [g.rows, g.cols] || dist.shape() != [g.rows, g.cols] {
        return Err(PyValueError::new_err(
            "the mask and the distance field must have the grid's shape",
        ));
    }
    let model = match model {
        "likelihood_field" => localise::Model::LikelihoodField(localise::FieldParams {
            z_hit: s.take("z_hit")?,
            z_rand: s.take("z_rand")?,
            sigma_hit_m: s.take("sigma_hit_m")?,
        }),
        "beam" => localise::Model::Beam(localise::BeamParams {
            z_hit: s.take("z_hit")?,
            z_short: s.take("z_short")?,
            z_max: s.take("z_max")?,
            z_rand: s.take("z_rand")?,
            sigma_hit_m: s.take("sigma_hit_m")?,
            lambda_short_per_m: s.take("lambda_short_per_m")?,
        }),
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown measurement model {other:?}; known: likelihood_field, beam"
            )))
        }
    };
    let sensors = localise::Sensors {
        transducers: poses3(transducers, "transducers")?,
        beam_width_rad: s.take("beam_width_rad")?,
        rays_per_beam: s.count("rays_per_beam")?,
        max_range_m: s.take("max_range_m")?,
    };
    localise::MapModel::new(g, slice(occ, "occ")?, slice(dist, "dist")?, model, sensors)
        .map_err(to_py_err)
}

/// The log likelihood of one scan (`ranges` (n,) [m], `no_echo` (n,)) at each particle pose
/// `(N, 3)`, under `model` ("likelihood_field" or "beam") with `settings` (the model's and the
/// sensors' parameters by name, see `mapbench.localise`).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn mcl_log_likelihood<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    occ: PyReadonlyArray2<'py, u8>,
    dist: PyReadonlyArray2<'py, f64>,
    model: &str,
    settings: std::collections::HashMap<String, f64>,
    transducers: PyReadonlyArray2<'py, f64>,
    particles: PyReadonlyArray2<'py, f64>,
    ranges: PyReadonlyArray1<'py, f64>,
    no_echo: PyReadonlyArray1<'py, bool>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mut s = Settings(settings);
    let map = map_model(spec, &occ, &dist, model, &mut s, &transducers)?;
    s.done()?;
    let p = poses3(&particles, "particles")?;
    let (r, f) = (slice(&ranges, "ranges")?, slice(&no_echo, "no_echo")?);
    if r.len() != map.n_sensors() || f.len() != map.n_sensors() {
        return Err(PyValueError::new_err(
            "one range and one flag per transducer",
        ));
    }
    let out: Vec<f64> = py.detach(|| p.iter().map(|&q| map.log_likelihood(q, r, f)).collect());
    Ok(PyArray1::from_vec(py, out))
}

/// Particles `(N, 3)` moved by the odometry motion model from odometry pose `prev` to `cur`
/// with `noise` (a1, a2, a3, a4): with the given standard normal draws `normals` (N, 3), or
/// drawn from the streams of `(seed, step, particle index)` when it is None.
#[pyfunction]
#[pyo3(signature = (particles, prev, cur, noise, min_translation_m, normals, seed, step))]
#[allow(clippy::too_many_arguments)]
fn mcl_motion<'py>(
    py: Python<'py>,
    particles: PyReadonlyArray2<'py, f64>,
    prev: (f64, f64, f64),
    cur: (f64, f64, f64),
    noise: (f64, f64, f64, f64),
    min_translation_m: f64,
    normals: Option<PyReadonlyArray2<'py, f64>>,
    seed: u64,
    step: u64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let p = poses3(&particles, "particles")?;
    let z = match &normals {
        Some(z) => {
            let z = poses3(z, "normals")?;
            if z.len() != p.len() {
                return Err(PyValueError::new_err("one row of normals per particle"));
            }
            Some(z)
        }
        None => None,
    };
    let n = localise::OdometryNoise {
        a1: noise.0,
        a2: noise.1,
        a3: noise.2,
        a4: noise.3,
    };
    let m = localise::odometry_motion(prev, cur, min_translation_m);
    let sd = localise::motion_std(&m, &n);
    let out: Vec<localise::Pose> = py.detach(|| {
        p.iter()
            .enumerate()
            .map(|(i, &q)| match &z {
                Some(z) => localise::apply_motion(q, &m, sd, z[i]),
                None => {
                    let mut rng = localise::Stream::new(seed, step, i as u64);
                    localise::sample_motion(q, &m, sd, &mut rng)
                }
            })
            .collect()
    });
    Ok(poses_out(py, &out))
}

/// The beam model's density (echo) or mass (no echo) of readings `z` (M,) given expected ranges
/// `z_star` (M,), with `settings` z_hit, z_short, z_max, z_rand, sigma_hit_m,
/// lambda_short_per_m, max_range_m.
#[pyfunction]
fn mcl_beam_probability<'py>(
    py: Python<'py>,
    z: PyReadonlyArray1<'py, f64>,
    no_echo: PyReadonlyArray1<'py, bool>,
    z_star: PyReadonlyArray1<'py, f64>,
    settings: std::collections::HashMap<String, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mut s = Settings(settings);
    let p = localise::BeamParams {
        z_hit: s.take("z_hit")?,
        z_short: s.take("z_short")?,
        z_max: s.take("z_max")?,
        z_rand: s.take("z_rand")?,
        sigma_hit_m: s.take("sigma_hit_m")?,
        lambda_short_per_m: s.take("lambda_short_per_m")?,
    };
    let max = s.take("max_range_m")?;
    s.done()?;
    let (z, f, zs) = (
        slice(&z, "z")?,
        slice(&no_echo, "no_echo")?,
        slice(&z_star, "z_star")?,
    );
    if z.len() != f.len() || z.len() != zs.len() {
        return Err(PyValueError::new_err(
            "z, no_echo and z_star must have the same length",
        ));
    }
    let out = (0..z.len())
        .map(|i| localise::beam_probability(z[i], f[i], zs[i], &p, max))
        .collect();
    Ok(PyArray1::from_vec(py, out))
}

/// Indices `(n,)` of the low-variance sampler on `weights` with offset `u0` in [0, 1).
#[pyfunction]
fn mcl_low_variance<'py>(
    py: Python<'py>,
    weights: PyReadonlyArray1<'py, f64>,
    n: usize,
    u0: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let w = slice(&weights, "weights")?;
    if w.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || w.iter().sum::<f64>() <= 0.0 {
        return Err(PyValueError::new_err(
            "weights must be finite, >= 0 and not all 0",
        ));
    }
    if !(0.0..1.0).contains(&u0) {
        return Err(PyValueError::new_err("u0 must lie in [0, 1)"));
    }
    let idx = localise::low_variance_indices(w, n, u0);
    Ok(PyArray1::from_vec(
        py,
        idx.into_iter().map(|i| i as i64).collect(),
    ))
}

/// KLD-sampling's particle count for `k` filled bins (Fox 2003, equation 12).
#[pyfunction]
fn mcl_kld_bound(k: usize, epsilon: f64, z_quantile: f64) -> f64 {
    localise::kld_bound(k, epsilon, z_quantile)
}

/// What `mcl_run` returns: estimates (T, 3), counts (T,), updated (T,), neff (T,), and the
/// snapshots as (step, particles (N, 3), weights (N,)).
type RunArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Vec<(usize, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>)>,
);

/// Monte Carlo localisation over a log: odometry poses `odom` (T, 3), readings `ranges`
/// (T, n) [m] and `no_echo` (T, n), initial particles (N, 3); `settings` holds the model's,
/// the sensors' and the filter's parameters by name (see `mapbench.localise`).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn mcl_run<'py>(
    py: Python<'py>,
    spec: SpecTuple,
    occ: PyReadonlyArray2<'py, u8>,
    dist: PyReadonlyArray2<'py, f64>,
    model: &str,
    settings: std::collections::HashMap<String, f64>,
    transducers: PyReadonlyArray2<'py, f64>,
    odom: PyReadonlyArray2<'py, f64>,
    ranges: PyReadonlyArray2<'py, f64>,
    no_echo: PyReadonlyArray2<'py, bool>,
    initial: PyReadonlyArray2<'py, f64>,
    snapshot_steps: Vec<usize>,
    seed: u64,
    threads: usize,
) -> PyResult<RunArrays<'py>> {
    let mut s = Settings(settings);
    let map = map_model(spec, &occ, &dist, model, &mut s, &transducers)?;
    let noise = localise::OdometryNoise {
        a1: s.take("a1")?,
        a2: s.take("a2")?,
        a3: s.take("a3")?,
        a4: s.take("a4")?,
    };
    let kld_on = s.take("kld")? != 0.0;
    let kld = localise::Kld {
        epsilon: s.take("kld_epsilon")?,
        z_quantile: s.take("kld_z_quantile")?,
        bin_xy_m: s.take("kld_bin_xy_m")?,
        bin_theta_rad: s.take("kld_bin_theta_rad")?,
        min_particles: s.count("min_particles")?,
        max_particles: s.count("max_particles")?,
    };
    let params = localise::FilterParams {
        noise,
        min_translation_m: s.take("min_translation_m")?,
        resample_threshold: s.take("resample_threshold")?,
        kld: kld_on.then_some(kld),
        update_min_m: s.take("update_min_m")?,
        update_min_rad: s.take("update_min_rad")?,
        cluster_xy_m: s.take("cluster_xy_m")?,
        cluster_theta_rad: s.take("cluster_theta_rad")?,
        seed,
        threads,
    };
    s.done()?;
    let odom = poses3(&odom, "odom")?;
    let init = poses3(&initial, "initial")?;
    if ranges.shape() != [odom.len(), map.n_sensors()] || no_echo.shape() != ranges.shape() {
        return Err(PyValueError::new_err(
            "ranges and no_echo must have one row per step and one column per transducer",
        ));
    }
    let (r, f) = (slice(&ranges, "ranges")?, slice(&no_echo, "no_echo")?);
    if r.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(PyValueError::new_err("ranges must be finite and >= 0"));
    }
    let out = py
        .detach(|| localise::run(&map, &params, &odom, r, f, init, &snapshot_steps))
        .map_err(to_py_err)?;
    let snaps = out
        .snapshots
        .iter()
        .map(|(t, p, w)| (*t, poses_out(py, p), PyArray1::from_vec(py, w.clone())))
        .collect();
    Ok((
        poses_out(py, &out.estimates),
        PyArray1::from_vec(py, out.counts.iter().map(|&c| c as i64).collect()),
        PyArray1::from_vec(py, out.updated),
        PyArray1::from_vec(py, out.neff),
        snaps,
    ))
}

/// Registers the localisation kernels.
fn register_localise(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(mcl_log_likelihood, m)?)?;
    m.add_function(wrap_pyfunction!(mcl_motion, m)?)?;
    m.add_function(wrap_pyfunction!(mcl_beam_probability, m)?)?;
    m.add_function(wrap_pyfunction!(mcl_low_variance, m)?)?;
    m.add_function(wrap_pyfunction!(mcl_kld_bound, m)?)?;
    m.add_function(wrap_pyfunction!(mcl_run, m)?)?;
    Ok(())
}
