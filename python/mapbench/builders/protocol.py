"""The map-builder plugin protocol (DESIGN section 7), shared by the built-in presets and user
classes, with the loader of user classes and the check applied to every builder's output."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from mapbench.checks import import_class
from mapbench.errors import InvalidInputError, MapbenchError

if TYPE_CHECKING:
    from mapbench.grid import GridSpec
    from mapbench.logs.sensorlog import SensorRig

__all__ = ["MapBuilder", "check_occupancy", "load_class"]


@runtime_checkable
class MapBuilder(Protocol):
    """What a map builder is: built from a grid and a rig, fed one step at a time.

    ``__init__(grid, rig, **params)`` makes an empty map of ``grid`` (every cell unknown);
    ``integrate(pose, ranges_m)`` adds one step: the robot's world pose ``(x_m, y_m,
    theta_rad)`` and one reading per transducer of ``rig`` [m] (readings ``>=
    rig.max_range_m`` had no echo; a NaN reading is no reading at all, e.g. one that
    :class:`~mapbench.builders.lfp.LfpFilter` discarded, and must be skipped);
    ``occupancy()`` returns the map so far as a ``(rows, cols)`` float32 array of p in
    [0, 1], 0.5 unknown, row 0 at the grid's origin.

    Examples
    --------
    >>> class Blank:
    ...     def __init__(self, grid, rig, **params):
    ...         self.shape = grid.shape
    ...     def integrate(self, pose, ranges_m):
    ...         pass
    ...     def occupancy(self):
    ...         return np.full(self.shape, 0.5, np.float32)
    >>> from mapbench.grid import GridSpec
    >>> from mapbench.logs import PIONEER_3DX
    >>> isinstance(Blank(GridSpec(0.1, rows=2, cols=3), PIONEER_3DX), MapBuilder)
    True
    """

    def __init__(self, grid: GridSpec, rig: SensorRig, **params: Any) -> None: ...

    def integrate(self, pose: tuple[float, float, float], ranges_m: np.ndarray) -> None: ...

    def occupancy(self) -> np.ndarray: ...


def load_class(spec: str) -> type:
    """The class named by ``"module:Class"`` (``module`` importable from ``sys.path``), checked
    to follow :class:`MapBuilder`.

    Raises
    ------
    MapbenchError
        When the text is not ``module:Class``, the module cannot be imported, it has no such
        attribute, or the attribute is not a class with ``integrate`` and ``occupancy``.

    Examples
    --------
    >>> load_class("mapbench.builders.presets:RustBuilder").__name__
    'RustBuilder'
    >>> load_class("mapbench.grid:GridSpec")
    Traceback (most recent call last):
    ...
    mapbench.errors.MapbenchError: 'mapbench.grid:GridSpec' does not follow the MapBuilder ...
    """
    obj = import_class(spec, "map builder")
    for method, signature in (
        ("integrate", "integrate(pose, ranges_m)"),
        ("occupancy", "occupancy()"),
    ):
        if not callable(getattr(obj, method, None)):
            raise MapbenchError(
                f"{spec!r} does not follow the MapBuilder protocol: it has no {signature} method"
            )
    return obj


def check_occupancy(array: Any, spec: GridSpec, name: str) -> np.ndarray:
    """``array`` as the C-ordered ``(rows, cols)`` float32 occupancy of ``spec``, or a clear
    error naming the builder ``name``: the shape must match, the values be finite numbers in
    [0, 1].

    Examples
    --------
    >>> from mapbench.grid import GridSpec
    >>> check_occupancy([[0, 1]], GridSpec(0.1, rows=1, cols=2), "mine").dtype
    dtype('float32')
    >>> check_occupancy([[0.5, 2.0]], GridSpec(0.1, rows=1, cols=2), "mine")
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: map builder 'mine': occupancy() holds 2 at [row, col] ...
    """
    what = f"map builder {name!r}: occupancy()"
    try:
        arr = np.asarray(array)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} is not an array: {exc}") from exc
    if arr.shape != spec.shape:
        raise InvalidInputError(f"{what} has shape {arr.shape}, the grid is {spec.shape}")
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise InvalidInputError(f"{what} must hold numbers, got dtype {arr.dtype}")
    wide = arr.astype(np.float64, copy=False)
    if not np.isfinite(wide).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(wide))[0])
        raise InvalidInputError(f"{what} holds a non-finite value at [row, col] {bad}")
    if wide.size and (wide.min() < 0.0 or wide.max() > 1.0):
        bad = tuple(int(i) for i in np.argwhere((wide < 0.0) | (wide > 1.0))[0])
        raise InvalidInputError(
            f"{what} holds {wide[bad]:g} at [row, col] {bad}; probabilities lie in [0, 1]"
        )
    return np.ascontiguousarray(arr, dtype=np.float32)
