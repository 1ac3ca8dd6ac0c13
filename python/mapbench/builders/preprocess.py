"""Moravec and Elfes's preprocessing of sonar readings, as options of any builder.

H. P. Moravec and A. Elfes, "High Resolution Maps from Wide Angle Sonar", ICRA 1985, prepare
the readings before they enter the map: readings beyond a maximum and below a minimum range are
discarded, and the several readings taken at one position are averaged. Both are options here
(off by default: they change the maps of every paradigm), given to
:func:`~mapbench.builders.make` with the paradigm's parameters:

- ``reject_limits=True``: a reading below the rig's ``min_range_m`` or at or beyond its
  ``max_range_m`` (so every no-echo reading) is discarded (NaN, which every builder skips)
  rather than clipped or read as "nothing within range";
- ``average_pose=True``: the readings of consecutive steps taken at exactly the same robot pose
  are averaged per transducer (readings discarded before, NaN, left out; a transducer with none
  stays NaN) and integrated once, as one step, when the pose changes or the map is asked for.

The paper's clustering of readings is not reproduced.

References
----------
.. [1] H. P. Moravec and A. Elfes, "High resolution maps from wide angle sonar", IEEE ICRA
   1985, pp. 116-121.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from mapbench.builders.protocol import MapBuilder
    from mapbench.logs.sensorlog import SensorRig

__all__ = ["PREPROCESS_OPTIONS", "Preprocess", "split_options"]

#: The options' names.
PREPROCESS_OPTIONS = ("reject_limits", "average_pose")


def split_options(params: dict[str, Any]) -> tuple[dict[str, bool], dict[str, Any]]:
    """``(options, rest)``: the preprocessing options of ``params`` (checked: True/False or
    1/0) and the other parameters."""
    options: dict[str, bool] = {}
    rest = {}
    for name, value in params.items():
        if name not in PREPROCESS_OPTIONS:
            rest[name] = value
            continue
        if not (isinstance(value, (bool, int, float)) and value in (0, 1)):
            raise InvalidInputError(f"parameter {name} must be true or false, got {value!r}")
        options[name] = bool(value)
    return options, rest


class Preprocess:
    """A builder that preprocesses the readings (see the module docstring) before the wrapped
    builder integrates them.

    Parameters
    ----------
    inner : MapBuilder
        The builder that makes the map.
    rig : SensorRig
        The rig of the readings (its range limits).
    reject_limits, average_pose : bool
        The options.

    Examples
    --------
    >>> from mapbench.builders import make
    >>> from mapbench.grid import GridSpec
    >>> from mapbench.logs import PIONEER_3DX
    >>> spec = GridSpec(0.05, -3.0, -3.0, rows=120, cols=120)
    >>> b = make("moravec-elfes", spec, PIONEER_3DX, average_pose=True)
    >>> for r in (1.0, 1.2):  # two rings at one pose, held to be averaged
    ...     b.integrate((0.0, 0.0, 0.0), np.full(16, r))
    >>> b.pending
    2
    >>> bool((b.occupancy() != 0.5).any()), b.pending
    (True, 0)
    """

    def __init__(
        self,
        inner: MapBuilder,
        rig: SensorRig,
        *,
        reject_limits: bool = False,
        average_pose: bool = False,
    ) -> None:
        self.inner = inner
        self.rig = rig
        self.reject_limits = reject_limits
        self.average_pose = average_pose
        self._pose: tuple[float, float, float] | None = None
        self._sum = np.zeros(rig.n)
        self._count = np.zeros(rig.n, np.int64)
        self._steps = 0

    @property
    def pending(self) -> int:
        """Steps held for averaging, not yet integrated."""
        return self._steps

    def integrate(self, pose: tuple[float, float, float], ranges_m: np.ndarray) -> None:
        """Preprocess one step, then integrate it (or hold it to average with the next)."""
        r = np.array(ranges_m, np.float64).ravel()
        if r.shape != (self.rig.n,):
            raise InvalidInputError(
                f"expected {self.rig.n} readings (one per transducer), got {r.shape[0]}"
            )
        if self.reject_limits:
            r[(r < self.rig.min_range_m) | (r >= self.rig.max_range_m)] = np.nan
        if not self.average_pose:
            self.inner.integrate(pose, r)
            return
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        if self._pose is not None and pose != self._pose:
            self._flush()
        self._pose = pose
        taken = ~np.isnan(r)
        self._sum[taken] += r[taken]
        self._count += taken
        self._steps += 1

    def _flush(self) -> None:
        if self._steps == 0 or self._pose is None:
            return
        mean = np.full(self.rig.n, np.nan)
        seen = self._count > 0
        mean[seen] = self._sum[seen] / self._count[seen]
        self.inner.integrate(self._pose, mean)
        self._sum[:] = 0.0
        self._count[:] = 0
        self._steps = 0

    def occupancy(self) -> np.ndarray:
        """The wrapped builder's map, after integrating any held step."""
        self._flush()
        return self.inner.occupancy()
