"""Grid kernels shared by every stage: distance transform, polygon filling.

Each function checks and converts its input here, then calls one strictly typed kernel in
``mapbench._core`` that releases the GIL. Inputs are never modified.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core
from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from mapbench.grid import GridSpec

__all__ = ["distance_transform", "fill_polygons"]


def _as_mask(mask: ArrayLike, name: str) -> NDArray[np.uint8]:
    arr = np.asarray(mask)
    if arr.ndim != 2:
        raise InvalidInputError(f"{name} must be a 2-D array, got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.number):
            raise InvalidInputError(f"{name} must be boolean, got dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            raise InvalidInputError(f"{name} holds non-finite values")
        arr = arr != 0
    return np.ascontiguousarray(arr, dtype=np.uint8)


def distance_transform(
    obstacles: ArrayLike, *, resolution_m: float = 1.0, return_indices: bool = False
) -> Any:
    """Exact Euclidean distance from every cell to the nearest obstacle cell.

    Parameters
    ----------
    obstacles : (M, N) array_like of bool
        True (non-zero) at obstacle cells.
    resolution_m : float, optional
        Cell edge [m]; distances are in cells times this.
    return_indices : bool, optional
        Also return the ``(row, col)`` of a nearest obstacle of each cell, as a ``(2, M, N)``
        int64 array (like ``scipy.ndimage.distance_transform_edt``; -1 where there is none).

    Returns
    -------
    distance : (M, N) ndarray of float64
        0 on obstacles; ``inf`` everywhere when there is no obstacle at all.
    indices : (2, M, N) ndarray of int64
        Only with ``return_indices``.

    Notes
    -----
    Equals ``scipy.ndimage.distance_transform_edt(~obstacles) * resolution_m`` (bit for bit at
    ``resolution_m=1``), computed in linear time by the separable algorithm of Felzenszwalb and
    Huttenlocher.

    References
    ----------
    .. [1] P. F. Felzenszwalb and D. P. Huttenlocher, "Distance Transforms of Sampled
       Functions", Theory of Computing 8 (2012) 415-428.

    Examples
    --------
    >>> d = distance_transform([[1, 0, 0], [0, 0, 0]], resolution_m=0.5)
    >>> d.round(3).tolist()
    [[0.0, 0.5, 1.0], [0.5, 0.707, 1.118]]
    """
    if not (isinstance(resolution_m, (int, float)) and math.isfinite(resolution_m)) or (
        resolution_m <= 0
    ):
        raise InvalidInputError(f"resolution_m must be finite and > 0, got {resolution_m!r}")
    m = _as_mask(obstacles, "obstacles")
    dist, flat = _core.distance_transform(m, float(resolution_m), bool(return_indices))
    if not return_indices:
        return dist
    assert flat is not None
    cols = m.shape[1]
    idx = np.where(flat >= 0, np.stack([flat // max(cols, 1), flat % max(cols, 1)]), -1)
    return dist, idx


def fill_polygons(spec: GridSpec, rings: Sequence[ArrayLike]) -> NDArray[np.bool_]:
    """Cells of ``spec`` whose centres lie inside the region the rings bound (even-odd rule).

    Parameters
    ----------
    spec : GridSpec
        The grid.
    rings : sequence of (K, 2) array_like of float
        Closed rings of world points ``(x_m, y_m)`` (the closing edge is implied). Holes are
        rings inside rings.

    Returns
    -------
    (rows, cols) ndarray of bool

    Notes
    -----
    A cell is inside when its centre is (scanline filling with half-open edges), so the result
    is exact at any resolution and two polygons that share an edge never share a cell.

    Examples
    --------
    >>> from mapbench.grid import GridSpec
    >>> fill_polygons(GridSpec(1.0, rows=3, cols=3), [[(0, 0), (2, 0), (2, 2), (0, 2)]]).sum()
    np.int64(4)
    """
    arrays = []
    for i, ring in enumerate(rings):
        a = np.ascontiguousarray(ring, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 2:
            raise InvalidInputError(f"ring {i} must be a (K, 2) array of (x_m, y_m), got {a.shape}")
        if not np.isfinite(a).all():
            raise InvalidInputError(f"ring {i} holds non-finite coordinates")
        arrays.append(a)
    return _core.fill_even_odd(spec._tuple(), arrays).astype(bool)
