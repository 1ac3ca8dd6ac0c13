"""Build a map from a sensor log with a named paradigm: the library side of ``mapbench build``
and ``mapbench paradigms``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mapbench.builders.lfp import Lfp, LfpFilter
from mapbench.builders.presets import PRESETS, make, paradigms
from mapbench.builders.protocol import check_occupancy
from mapbench.errors import InvalidInputError
from mapbench.grid import GridSpec, OccupancyGrid
from mapbench.logs.sensorlog import SensorLog
from mapbench.mapfiles import DEFAULT_MAX_CELLS

__all__ = ["build_map", "grid_for", "paradigm_table", "parse_params"]


def _poses(log: SensorLog, pose: str) -> np.ndarray:
    if pose == "true":
        if log.true_poses is None:
            raise InvalidInputError(
                "the log has no true poses; build with pose='odometry' (--pose odometry)"
            )
        return np.asarray(log.true_poses)
    if pose == "odometry":
        return np.asarray(log.odom_poses)
    raise InvalidInputError(f"pose must be 'true' or 'odometry', got {pose!r}")


def grid_for(log: SensorLog, poses: np.ndarray, resolution_m: float) -> GridSpec:
    """The grid (yaw 0, origin on a multiple of ``resolution_m``) covering every sensor
    position and every echo's endpoint of ``log`` at ``poses``, plus one cell; no-echo
    readings only clear space, so they do not widen it.

    Raises
    ------
    InvalidInputError
        When no pose is known, or the grid would exceed the map files' cell limit.
    """
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise InvalidInputError(f"resolution_m must be > 0, got {resolution_m!r}")
    ok = np.isfinite(poses).all(axis=1)
    if not ok.any():
        raise InvalidInputError("the log has no known pose to build a map from")
    p = poses[ok]
    m = log.rig.poses()
    c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
    sx = p[:, 0:1] + c * m[None, :, 0] - s * m[None, :, 1]
    sy = p[:, 1:2] + s * m[None, :, 0] + c * m[None, :, 1]
    heading = p[:, 2:3] + m[None, :, 2]
    r = np.asarray(log.ranges_m, np.float64)[ok]
    echo = ~np.asarray(log.no_echo)[ok]
    xs = np.concatenate([sx.ravel(), (sx + r * np.cos(heading))[echo]])
    ys = np.concatenate([sy.ravel(), (sy + r * np.sin(heading))[echo]])
    # In cells, as floats first: a tiny resolution or a far pose must not overflow floor().
    with np.errstate(over="ignore", invalid="ignore"):
        ends = np.array([xs.min(), ys.min(), xs.max(), ys.max()]) / resolution_m
        spans = ends[2:] - ends[:2] + 3
        cells = spans[0] * spans[1]
    if not (np.isfinite(ends).all() and cells <= DEFAULT_MAX_CELLS):
        raise InvalidInputError(
            f"the grid of the log at {resolution_m:g} m would exceed {DEFAULT_MAX_CELLS} cells; "
            "use a coarser resolution or give the grid"
        )
    x0 = math.floor(ends[0]) - 1
    y0 = math.floor(ends[1]) - 1
    cols = math.floor(ends[2]) + 2 - x0
    rows = math.floor(ends[3]) + 2 - y0
    return GridSpec(resolution_m, x0 * resolution_m, y0 * resolution_m, 0.0, rows=rows, cols=cols)


def build_map(
    log: SensorLog,
    paradigm: str,
    *,
    resolution_m: float = 0.05,
    pose: str = "true",
    spec: GridSpec | None = None,
    params: dict[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> OccupancyGrid:
    """Build the occupancy grid of ``log`` with a paradigm.

    Parameters
    ----------
    log : SensorLog
        The readings and poses.
    paradigm : str
        A preset of :func:`~mapbench.builders.presets.paradigms` or a user class
        ``"module:Class"``.
    resolution_m : float
        Cell size [m] of the grid made when ``spec`` is not given.
    pose : {"true", "odometry"}
        Which poses place the readings. Steps whose pose is unknown (NaN) are skipped.
    spec : GridSpec, optional
        The grid to build; by default :func:`grid_for` the log at ``resolution_m``.
    params : dict, optional
        The paradigm's parameters (see :mod:`mapbench.builders.presets`). For the ``+lfp``
        presets, ``step_s`` defaults to the log's median step period.
    progress : callable, optional
        Called as ``progress(done, total)`` as steps are integrated.

    Returns
    -------
    OccupancyGrid
        The builder's map, checked (shape, finite, in [0, 1]).

    Examples
    --------
    >>> from mapbench.sim import simulate
    >>> log = simulate("corridor", seed=0, duration_s=5.0)
    >>> grid = build_map(log, "konolige+lfp", resolution_m=0.1)
    >>> bool(grid.occupied.any() and grid.free.any()), grid.spec.origin_yaw_rad
    (True, 0.0)

    """
    poses = _poses(log, pose)
    grid = grid_for(log, poses, resolution_m) if spec is None else spec
    params = dict(params or {})
    preset = PRESETS.get(paradigm)
    if preset is not None and preset.lfp and "step_s" not in params:
        periods = np.diff(np.asarray(log.times_s, np.float64))
        periods = periods[periods > 0]
        if len(periods):
            params["step_s"] = float(np.median(periods))
    builder = make(paradigm, grid, log.rig, **params)
    total = log.steps
    ranges = np.asarray(log.ranges_m, np.float64)
    known = np.isfinite(poses).all(axis=1)
    every = max(1, total // 100)
    batch = getattr(builder, "integrate_steps", None)
    inner = getattr(builder.inner, "integrate_steps", None) if isinstance(builder, Lfp) else None
    block_of: Callable[[slice, np.ndarray], None] | None = None
    if inner is not None:
        # An +lfp preset: the filtered readings of every step (remembered for the other
        # paradigms' builds of the same readings), then the built-in kernel in blocks. The map
        # of Lfp.integrate_steps, which filters and integrates block by block.
        assert isinstance(builder, Lfp)
        filtered, keep, confidence = _lfp_filtered(builder.filter, poses[known], ranges[known])
        builder.discarded += int((~keep).sum())
        at = np.cumsum(known) - known  # each step's row among the known steps
        weaken = builder.filter.params.action == "weaken"

        def block_of(block: slice, take: np.ndarray) -> None:
            rows = at[block][take]
            weights = (confidence[rows],) if weaken else ()
            inner(poses[block][take], filtered[rows], *weights)

    elif batch is not None:

        def block_of(block: slice, take: np.ndarray) -> None:
            batch(poses[block][take], ranges[block][take])

    if block_of is not None:
        # The built-in kernels take a block of steps per call (the same map as step by step).
        for k in range(0, total, every):
            block = slice(k, min(k + every, total))
            block_of(block, known[block])
            if progress is not None:
                progress(block.stop, total)
    else:
        for k in range(total):
            if known[k]:
                x, y, th = poses[k]
                builder.integrate((float(x), float(y), float(th)), ranges[k])
            if progress is not None and ((k + 1) % every == 0 or k + 1 == total):
                progress(k + 1, total)
    return OccupancyGrid(check_occupancy(builder.occupancy(), grid, paradigm), grid)


#: Filtered readings kept for the next builds of the same readings in this process.
_KEEP_FILTERED = 16
_filtered: OrderedDict[tuple[str, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()


def _lfp_filtered(
    lfp: LfpFilter, poses: np.ndarray, ranges: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``LfpFilter(lfp.rig, **lfp.params).filter_steps(poses, ranges)``: the readings, keep mask
    and confidences of a filter run over these steps from its start (``lfp`` itself when it
    has seen no step). The filter does not read
    the map, so the ``+lfp`` presets of one log (a suite builds three from each) filter it
    alike: the result is kept, by the rig, the settings and the digest of the readings, for
    the next builds in this process (read-only arrays, shared by them)."""
    poses = np.ascontiguousarray(poses, np.float64)
    ranges = np.ascontiguousarray(ranges, np.float64)
    digest = hashlib.blake2b(digest_size=20)
    for a in (poses, ranges):
        digest.update(repr(a.shape).encode())
        digest.update(a.tobytes())
    key = (
        json.dumps(lfp.rig.to_dict(), sort_keys=True),
        repr(dataclasses.astuple(lfp.params)),
        digest.hexdigest(),
    )
    held = _filtered.get(key)
    if held is not None:
        _filtered.move_to_end(key)
        return held
    fresh = lfp if lfp.steps == 0 else LfpFilter(lfp.rig, **dataclasses.asdict(lfp.params))
    out = fresh.filter_steps(poses, ranges)
    for a in out:
        a.setflags(write=False)
    _filtered[key] = out
    while len(_filtered) > _KEEP_FILTERED:
        _filtered.popitem(last=False)
    return out


def parse_params(items: Sequence[str]) -> dict[str, Any]:
    """``["key=value", ...]`` as a dict: numbers (int when integral in form, else float),
    ``true``/``false`` as bools, anything else a string.

    Raises
    ------
    InvalidInputError
        Naming the item that is not ``key=value``, has an empty or non-identifier key, a
        non-finite number, or repeats a key.

    Examples
    --------
    >>> parse_params(["beam_width_deg=25", "range_error_m=0.05", "action=clip", "x=true"])
    {'beam_width_deg': 25, 'range_error_m': 0.05, 'action': 'clip', 'x': True}
    >>> parse_params(["sigma"])
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: parameter 'sigma' must be key=value
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep:
            raise InvalidInputError(f"parameter {item!r} must be key=value")
        if not key.isidentifier():
            raise InvalidInputError(f"parameter {item!r}: {key!r} is not a parameter name")
        if not text:
            raise InvalidInputError(f"parameter {item!r} has no value")
        if key in out:
            raise InvalidInputError(f"parameter {key!r} is given twice")
        out[key] = _value(item, text)
    return out


def _value(item: str, text: str) -> Any:
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return text
    if not math.isfinite(value):
        raise InvalidInputError(f"parameter {item!r}: the value must be finite")
    return value


def paradigm_table() -> str:
    """The presets as text for ``mapbench paradigms``: per preset its name, description,
    source and parameters with defaults."""
    lines = [
        "Kernel parameters are in cells (of 0.05 m, rescaled on other grids) and radians;",
        "give a length in metres with the suffix _m (range_error_m=0.1), an angle in degrees",
        "with _deg. beam_width, min_range and max_range come from the log's sensor rig;",
        "the filter's step_s (+lfp) from the log's median step period.",
        "",
    ]
    for p in paradigms():
        lines.append(p["name"])
        lines.append(f"    {p['description']}")
        lines.append(f"    source: {p['source']}")
        kernels = ", ".join(f"{k} {v}" for k, v in p["kernels"].items() if v)
        lines.append(f"    kernels: {kernels}")
        if p["parameters"]:
            params = ", ".join(f"{k}={_fmt(v)}" for k, v in p["parameters"].items())
            lines.append(f"    parameters: {params}")
        else:
            lines.append("    parameters: (the kernels are not built)")
    return "\n".join(lines)


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
