"""The built-in map-building paradigms (DESIGN section 7) as named presets.

Each preset is a :class:`RustBuilder` over one of the compiled kernels of
``mapbench._core.GridBuilder``, optionally wrapped in linear feature prediction
(:class:`~mapbench.builders.lfp.Lfp`). :func:`make` builds a preset, or a user class named
``"module:Class"``; :func:`paradigms` lists the presets with their sources and parameters.

Parameters reach the kernel as given, in cells and radians, under the kernel's own names
(``paradigms()`` lists them with their defaults). Two spellings are converted first: a name
ending in ``_m`` is a length in metres, divided by the grid's resolution and passed without the
suffix (``range_error_m=0.1`` on a 0.05 m grid is ``range_error=2.0``), a name ending in
``_deg`` is an angle in degrees, passed in radians without the suffix, and the choices of
:data:`CHOICES` are given by name (``hit_credit="cell"`` is the kernel's ``hit_credit=0``;
:func:`paradigms` lists them by name). The rig's beam width
and minimum and maximum range are passed as ``beam_width`` [rad], ``min_range`` and
``max_range`` [cells] when the kernel has parameters of those names and the caller did not
set them. The kernels' defaults are for 0.05 m cells; on another grid the defaults of the
lengths (``range_error``, ``sigma_range``, ``thickness``, ``delta0``, ``ray_width``) and of
the inverse lengths (``alpha1``, ``hazard``) not set by the caller are rescaled so that they
mean the same in metres. For the ``+lfp`` presets, the settings of
:class:`~mapbench.builders.lfp.LfpParams` go to the filter, the rest to the kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core
from mapbench.builders.lfp import Lfp, LfpParams
from mapbench.builders.preprocess import Preprocess, split_options
from mapbench.builders.protocol import MapBuilder, load_class
from mapbench.errors import InvalidInputError, MapbenchError

if TYPE_CHECKING:
    from mapbench.grid import GridSpec
    from mapbench.logs.sensorlog import SensorRig

__all__ = [
    "CHOICES",
    "PRESETS",
    "Preset",
    "RustBuilder",
    "kernel_defaults",
    "make",
    "names",
    "paradigms",
]

#: The cell size [m] the kernels' defaults assume.
_KERNEL_DEFAULT_CELL_M = 0.05
#: Kernel parameters that are lengths [cells], and inverse lengths [1 / cells].
_LENGTHS = ("range_error", "sigma_range", "thickness", "band_offset", "delta0", "ray_width")
_INVERSE_LENGTHS = ("alpha1", "hazard")
#: Kernel parameters that choose between named forms, and the kernel's number for each name:
#: Konolige's ``hit_credit``, the return's evidence shared over the arc with the current map
#: (``"arc"``, the default) or given in full to every cell of the arc (``"cell"``, for
#: ablation); see ``crates/mapbench-core/src/mapping.rs``.
CHOICES: dict[str, dict[str, float]] = {"hit_credit": {"cell": 0.0, "arc": 1.0}}


def _kernel_class() -> Any:
    cls = getattr(_core, "GridBuilder", None)
    if cls is None:
        raise MapbenchError(
            "this build of mapbench._core has no GridBuilder (the map-building kernels); "
            "rebuild with `pip install -e .`"
        )
    return cls


def kernel_defaults(kind: str) -> dict[str, float]:
    """The default parameters of the kernel ``kind`` (in cells and radians)."""
    return dict(_kernel_class()(kind, 1, 1, {}).params())


class RustBuilder:
    """A :class:`~mapbench.builders.protocol.MapBuilder` over a compiled kernel.

    Parameters
    ----------
    grid : GridSpec
        The map's geometry.
    rig : SensorRig
        The sensors.
    kind : str
        The kernel: ``"moravec-elfes"``, ``"matthies-elfes"``, ``"konolige"``,
        ``"log-odds-sonar"`` or ``"log-odds-laser"``.
    **params
        Kernel parameters (see the module docstring for units and the ``_m`` / ``_deg``
        spellings).

    Notes
    -----
    Each step's sensor poses are the robot pose composed with the rig's transducer poses
    (``world_from_sensor = world_from_robot * robot_from_sensor``), then expressed in
    grid-local cells: ``(u, v) = grid.world_to_local(x, y)``, heading ``theta -
    origin_yaw_rad``. Ranges are divided by the resolution; readings ``>= rig.max_range_m``
    are passed as no-echo.
    """

    def __init__(self, grid: GridSpec, rig: SensorRig, *, kind: str, **params: Any) -> None:
        cls = _kernel_class()
        self.grid = grid
        self.rig = rig
        self.kind = kind
        try:
            defaults = dict(cls(kind, 1, 1, {}).params())
        except ValueError as exc:  # an unknown kind
            raise InvalidInputError(str(exc)) from exc
        given = _to_kernel_units(params, grid.resolution_m)
        unknown = sorted(set(given) - set(defaults))
        if unknown:
            raise InvalidInputError(
                f"{kind}: unknown parameter(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(defaults)) or 'none'}"
            )
        # Filled from the rig when the kernel has them and the caller did not set them.
        from_rig = {
            "beam_width": rig.beam_width_rad,
            "min_range": rig.min_range_m / grid.resolution_m,
            "max_range": rig.max_range_m / grid.resolution_m,
        }
        scale = _KERNEL_DEFAULT_CELL_M / grid.resolution_m
        rescaled = {n: defaults.get(n, 0.0) * scale for n in _LENGTHS}
        rescaled |= {n: defaults.get(n, 0.0) / scale for n in _INVERSE_LENGTHS}
        for name, value in (from_rig | rescaled).items():
            if name in defaults and name not in given:
                given[name] = value
        try:
            self._kernel = cls(kind, grid.rows, grid.cols, given)
        except ValueError as exc:  # the kernel's check of a value, e.g. a width <= 0
            raise InvalidInputError(f"{kind}: {exc}") from exc
        self._mount = rig.poses()

    def params(self) -> dict[str, float]:
        """The kernel's parameters in use (cells and radians)."""
        return dict(self._kernel.params())

    def integrate(self, pose: tuple[float, float, float], ranges_m: np.ndarray) -> None:
        """Integrate one reading per transducer taken at robot pose ``(x_m, y_m, theta_rad)``;
        NaN readings (none taken, or discarded by a filter) are skipped."""
        self.integrate_weighted(pose, ranges_m, None)

    def integrate_weighted(
        self,
        pose: tuple[float, float, float],
        ranges_m: np.ndarray,
        weights: np.ndarray | None,
    ) -> None:
        """:meth:`integrate` with a confidence in ``[0, 1]`` per reading (``None``: all 1),
        which weakens the reading: Konolige's kernel counts it as specular with probability
        ``1 - weight`` (its mixture), the others scale its evidence by the weight."""
        r = np.asarray(ranges_m, np.float64).ravel()
        if r.shape != (self.rig.n,):
            raise InvalidInputError(
                f"{self.kind}: expected {self.rig.n} readings (one per transducer), "
                f"got {r.shape[0]}"
            )
        w = None if weights is None else np.asarray(weights, np.float64).reshape(1, -1)
        self.integrate_steps(np.array([pose], np.float64), r[None, :], w)

    def integrate_steps(
        self, poses: np.ndarray, ranges_m: np.ndarray, weights: np.ndarray | None = None
    ) -> None:
        """:meth:`integrate` for many steps at once, in order, with one call of the kernel:
        ``poses`` ``(T, 3)`` robot poses, ``ranges_m`` ``(T, n)`` readings, ``weights``
        optional ``(T, n)`` confidences (see :meth:`integrate_weighted`); NaN readings are
        skipped. :meth:`integrate` is this with one step, so the map is the same either way."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        r = np.asarray(ranges_m, np.float64)
        if r.shape != (len(poses), self.rig.n):
            raise InvalidInputError(
                f"{self.kind}: expected ({len(poses)}, {self.rig.n}) readings, got {r.shape}"
            )
        if weights is not None:
            weights = np.asarray(weights, np.float64)
            if weights.shape != r.shape:
                raise InvalidInputError(
                    f"{self.kind}: expected {r.shape} weights, got {weights.shape}"
                )
            if not ((weights >= 0) & (weights <= 1)).all():
                raise InvalidInputError(f"{self.kind}: weights must lie in [0, 1]")
        x, y, th = (poses[:, k : k + 1] for k in range(3))
        # math.cos / math.sin: numpy's may round differently in the last bit on some CPUs, and
        # the same pose must place a reading the same in every builder and every release.
        c = np.array([math.cos(t) for t in th.ravel().tolist()])[:, None]
        s = np.array([math.sin(t) for t in th.ravel().tolist()])[:, None]
        m = self._mount
        u, v = self.grid.world_to_local(
            (x + c * m[:, 0] - s * m[:, 1]).ravel(), (y + s * m[:, 0] + c * m[:, 1]).ravel()
        )
        heading = (th + m[:, 2] - self.grid.origin_yaw_rad).ravel()
        r = r.ravel()
        taken = ~np.isnan(r)
        sensors = np.ascontiguousarray(np.stack([u, v, heading], axis=1)[taken], np.float64)
        r = r[taken]
        no_echo = np.ascontiguousarray(r >= self.rig.max_range_m)
        w = None if weights is None else np.ascontiguousarray(weights.ravel()[taken])
        self._kernel.integrate(
            sensors, np.ascontiguousarray(r / self.grid.resolution_m), no_echo, w
        )

    def occupancy(self) -> np.ndarray:
        """The map so far, ``(rows, cols)`` float32."""
        return np.asarray(self._kernel.occupancy(), np.float32)


def _to_kernel_units(params: dict[str, Any], resolution_m: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in params.items():
        if name in CHOICES and isinstance(value, str):
            if value not in CHOICES[name]:
                raise InvalidInputError(
                    f"parameter {name} must be one of {', '.join(CHOICES[name])}, got {value!r}"
                )
            out[name] = CHOICES[name][value]
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidInputError(f"parameter {name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise InvalidInputError(f"parameter {name} must be finite, got {value!r}")
        if name.endswith("_m"):
            key, converted = name[:-2], float(value) / resolution_m
        elif name.endswith("_deg"):
            key, converted = name[:-4], math.radians(value)
        else:
            key, converted = name, float(value)
        if key in out:
            raise InvalidInputError(f"parameter {key} is given twice ({name} and another spelling)")
        out[key] = converted
    return out


@dataclass(frozen=True)
class Preset:
    """A named paradigm: a kernel (one per sensor kind), optionally with LFP."""

    name: str
    sonar_kernel: str | None
    laser_kernel: str | None
    lfp: bool
    description: str
    source: str

    def kernel_for(self, rig: SensorRig) -> str:
        """The kernel for ``rig``'s kind of sensor."""
        kernel = self.sonar_kernel if rig.kind == "sonar" else self.laser_kernel
        if kernel is None:
            raise InvalidInputError(f"paradigm {self.name!r} does not model {rig.kind} sensors")
        return kernel


_LFP_SOURCE = (
    "E. O'Sullivan, Linear feature prediction for sonar map building, PhD thesis, "
    "University of Limerick, 2003"
)
_BASE = [
    Preset(
        "moravec-elfes",
        "moravec-elfes",
        None,
        False,
        "Empty and occupied probability arrays with the quadratic sonar beam profiles",
        "H. Moravec and A. Elfes, High resolution maps from wide angle sonar, ICRA 1985",
    ),
    Preset(
        "matthies-elfes",
        "matthies-elfes",
        None,
        False,
        "Bayesian log-odds update with a Gaussian range and angle sonar model",
        "L. Matthies and A. Elfes, Integration of sonar and stereo range data using a "
        "grid-based representation, ICRA 1988",
    ),
    Preset(
        "konolige",
        "konolige",
        None,
        False,
        "MURIEL: Normal range model with the return's evidence shared over the arc, pose "
        "buckets by bearing and range band, and a dynamic specular mixture",
        "K. Konolige, Improved occupancy grids for map building, Autonomous Robots 4, 1997",
    ),
]
#: Every preset, by name (each base preset also ``+lfp``, and the ``log-odds`` baseline).
PRESETS: dict[str, Preset] = {p.name: p for p in _BASE}
for _p in _BASE:
    PRESETS[f"{_p.name}+lfp"] = Preset(
        f"{_p.name}+lfp",
        _p.sonar_kernel,
        _p.laser_kernel,
        True,
        f"{_p.name} on readings filtered by linear feature prediction",
        f"{_p.source}; {_LFP_SOURCE}",
    )
PRESETS["log-odds"] = Preset(
    "log-odds",
    "log-odds-sonar",
    "log-odds-laser",
    False,
    "Inverse-sensor-model log-odds baseline: a sonar cone for sonar rigs, a ray for lasers",
    "S. Thrun, W. Burgard and D. Fox, Probabilistic Robotics, MIT Press 2005, chapter 9",
)


def names() -> list[str]:
    """The presets' names, sorted."""
    return sorted(PRESETS)


def make(name: str, grid: GridSpec, rig: SensorRig, **params: Any) -> MapBuilder:
    """A fresh map builder: a preset by name, or a user class ``"module:Class"`` (made as
    ``Class(grid, rig, **params)``). A preset also takes Moravec and Elfes's preprocessing
    options ``reject_limits`` and ``average_pose`` (:mod:`mapbench.builders.preprocess`; off
    by default), which wrap it in :class:`~mapbench.builders.preprocess.Preprocess`.

    Raises
    ------
    InvalidInputError
        For an unknown name (the message lists the presets) or bad parameters.
    MapbenchError
        When a user class cannot be loaded or does not follow the protocol.

    Examples
    --------
    >>> from mapbench.grid import GridSpec
    >>> from mapbench.logs import PIONEER_3DX
    >>> make("elfes", GridSpec(0.1, rows=2, cols=2), PIONEER_3DX)
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: unknown paradigm 'elfes'; known: konolige, ...
    """
    if ":" in name:
        cls = load_class(name)
        try:
            builder = cls(grid, rig, **params)
        except TypeError as exc:
            raise InvalidInputError(
                f"cannot make {name!r} with parameters {params}: {exc}"
            ) from exc
        if not isinstance(builder, MapBuilder):
            raise MapbenchError(f"{name!r} does not follow the MapBuilder protocol")
        return builder
    preset = PRESETS.get(name)
    if preset is None:
        raise InvalidInputError(
            f"unknown paradigm {name!r}; known: {', '.join(names())} (or 'module:Class')"
        )
    kernel = preset.kernel_for(rig)
    options, params = split_options(params)
    builder: MapBuilder
    if not preset.lfp:
        builder = RustBuilder(grid, rig, kind=kernel, **params)
    else:
        lfp_names = set(LfpParams.names())
        lfp_params = {k: v for k, v in params.items() if k in lfp_names}
        rest = {k: v for k, v in params.items() if k not in lfp_names}
        builder = Lfp(RustBuilder(grid, rig, kind=kernel, **rest), rig, **lfp_params)
    if any(options.values()):
        builder = Preprocess(builder, rig, **options)
    return builder


def paradigms() -> list[dict[str, Any]]:
    """Every preset, sorted by name: ``name``, ``description``, ``source``, ``kernels``
    (per sensor kind) and ``parameters``, a dict of name to default (the kernel's, in cells
    and radians, as given for sonar rigs; then, for ``+lfp`` presets, the filter's, in the
    units of their names). Kernel parameters are left out when the kernels are not built."""
    have_kernels = getattr(_core, "GridBuilder", None) is not None
    lfp_defaults = {f.name: f.default for f in fields(LfpParams)}
    out = []
    for name in names():
        p = PRESETS[name]
        kernel = p.sonar_kernel or p.laser_kernel
        params: dict[str, Any] = (
            dict(sorted(kernel_defaults(kernel).items())) if have_kernels and kernel else {}
        )
        for choice, named in CHOICES.items():
            if choice in params:
                params[choice] = next(k for k, v in named.items() if v == params[choice])
        if p.lfp:
            params |= lfp_defaults
        out.append(
            {
                "name": p.name,
                "description": p.description,
                "source": p.source,
                "kernels": {"sonar": p.sonar_kernel, "laser": p.laser_kernel},
                "parameters": params,
            }
        )
    return out
