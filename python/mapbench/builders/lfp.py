"""Linear feature prediction (LFP): a sonar reading filter that predicts each reading from the
walls seen so far and discards, clips or weakens the specular ones.

After O'Sullivan (2003): walls are fitted as line segments to the endpoints of reliable readings
in a sliding window; each new reading's beam axis is intersected with those segments, giving
the range the map predicts and the beam's angle of incidence on the wall. A reading that comes
back much longer than predicted, at an incidence beyond the critical angle, has been mirrored
away by the wall (a specular or multipath echo) and is not evidence of free space up to its
range.

What is implemented here (the thesis' exact procedure is not reproduced; this is a
reconstruction of DESIGN section 7.4, every threshold a parameter of :class:`LfpParams`):

1. *Reliable readings.* A reading is a candidate when it had an echo and is shorter than
   ``reliable_range_m``; a candidate becomes reliable when its endpoint (along the beam axis)
   lies within ``consistency_m`` of the endpoint of a candidate from another step of the last
   ``consistency_s`` seconds (nearby poses seeing the same surface). Reliable endpoints of the
   last ``window_s`` seconds form the window.
2. *Line features.* Every ``refit_every_s`` seconds, lines are extracted from the window by
   sequential RANSAC (``ransac_iterations`` random point pairs per line, from uniforms drawn
   from numpy's default generator, PCG64, seeded with ``seed``; the pair with most points
   within ``inlier_m`` wins; its inliers are refitted by total least squares and removed;
   repeated up to ``max_lines`` times while a line has at least ``min_inliers`` points; see
   ``fit_segments`` in ``crates/mapbench-core/src/lines.rs``). Each line is split
   into segments at gaps longer than ``max_gap_m`` along it; segments of fewer than
   ``min_inliers`` points are dropped.
3. *Prediction.* Each reading's beam axis (from its transducer's world pose) is intersected with
   every segment, extended by ``extent_margin_m`` at both ends; the nearest intersection gives
   the predicted range ``r_pred`` and the incidence ``phi`` (angle between the axis and the
   wall's normal). Readings that meet no segment (or no segment within the maximum range) get
   no prediction.
4. *Agreement, confidence and decision.* ``agreement = exp(-(r - r_pred)^2 / (2
   range_tolerance_m^2))`` (1 without a prediction). A reading is *specular* when ``phi >
   critical_angle_rad``, ``r > r_pred`` and ``agreement < min_confidence``; a no-echo reading
   counts as ``r = rig.max_range_m``, so it is specular when a wall it meets obliquely is
   predicted well within range. The reading's *confidence*, the probability that it is not
   specular, grows from both signs: ``confidence = 1 - (1 - agreement) s(phi)`` for readings
   longer than predicted, with ``s = smoothstep(critical_angle_rad - incidence_margin_rad,
   critical_angle_rad + incidence_margin_rad, phi)`` (how far the incidence is past the
   critical angle), and 1 for the others (shorter than predicted: something nearer, not a
   mirror; or no prediction). Specular readings are either discarded (``action="discard"``, as
   O'Sullivan does: the reading becomes NaN, which every builder skips, see
   :class:`~mapbench.builders.protocol.MapBuilder`) or clipped to the predicted wall
   (``action="clip"``: ``r <- r_pred``, so they confirm the wall instead of clearing space
   behind it); or every reading is kept and weakened by its confidence (``action="weaken"``,
   O'Sullivan's predictor weighting a reading rather than deciding on it: the builder gets the
   confidence as the reading's weight, see
   :meth:`~mapbench.builders.presets.RustBuilder.integrate_weighted`). Specular readings never
   enter the window.

Steps 1 to 4 run in the kernel ``mapbench_core::lfp`` (``crates/mapbench-core/src/lfp.rs``),
one call for a block of steps (:meth:`LfpFilter.filter_steps`); the confidences are then
worked out here. It gives the results of the numpy implementation it replaced to the bit
(tests/test_lfp_kernel.py holds it to that implementation, kept in tests/lfp_reference.py).

References
----------
.. [1] E. O'Sullivan, "Linear feature prediction for sonar map building", PhD thesis,
   University of Limerick, 2003.
.. [2] M. A. Fischler and R. C. Bolles, "Random sample consensus", Communications of the ACM
   24(6), 1981 (RANSAC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core
from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from mapbench.builders.protocol import MapBuilder
    from mapbench.logs.sensorlog import SensorRig

__all__ = ["Lfp", "LfpAssessment", "LfpFilter", "LfpParams"]


@dataclass(frozen=True)
class LfpParams:
    """Settings of :class:`LfpFilter`; every one is checked when the filter is made.

    Attributes
    ----------
    reliable_range_m : float
        Readings shorter than this [m] (and with an echo) are candidates for the window; > 0.
    consistency_m : float
        Two candidates' endpoints this close [m] confirm each other; > 0.
    consistency_s : float
        How far back [s] a candidate is compared with earlier steps; > 0.
    window_s : float
        How long [s] the window keeps reliable endpoints; > 0.
    refit_every_s : float
        Lines are refitted this often [s]; > 0.
    step_s : float
        The period of the steps [s], which turns the three durations above into counts of
        steps (each rounded, at least 1). :func:`~mapbench.builders.build_map` sets it to the
        log's median step period, so the filter looks as far back in time at any sensor rate.
    ransac_iterations : int
        Point pairs tried per line; >= 1.
    inlier_m : float
        Distance from a line [m] within which a point supports it; > 0.
    min_inliers : int
        Fewest points of a line and of each of its segments; >= 2.
    max_lines : int
        Most lines extracted per fit; >= 1.
    max_gap_m : float
        A line is split into segments at gaps longer than this [m]; > 0.
    extent_margin_m : float
        Segments are extended by this [m] at both ends when a beam is intersected; >= 0.
    critical_angle_rad : float
        Incidence beyond which a wall reflects the beam away [rad]; in (0, pi/2).
        Default 22.5 degrees, as in the simulator.
    range_tolerance_m : float
        Spread of the confidence's Gaussian in ``r - r_pred`` [m]; > 0.
    min_confidence : float
        Oblique readings longer than predicted with an agreement below this are specular;
        in (0, 1).
    incidence_margin_rad : float
        Half width [rad] of the ramp of the confidence's incidence factor about the critical
        angle; in (0, pi/4]. Default 5 degrees.
    action : {"discard", "clip", "weaken"}
        What becomes of a specular reading: NaN (no reading, skipped by the builder), or the
        predicted range; or, with ``"weaken"``, every reading goes to the builder weighted by
        its confidence (the builder must have ``integrate_weighted``).
    seed : int
        Seed of the RANSAC generator.
    """

    reliable_range_m: float = 2.0
    consistency_m: float = 0.1
    consistency_s: float = 1.0
    window_s: float = 10.0
    refit_every_s: float = 0.5
    step_s: float = 0.1
    ransac_iterations: int = 200
    inlier_m: float = 0.06
    min_inliers: int = 8
    max_lines: int = 8
    max_gap_m: float = 0.5
    extent_margin_m: float = 0.1
    critical_angle_rad: float = math.radians(22.5)
    range_tolerance_m: float = 0.15
    min_confidence: float = 0.5
    incidence_margin_rad: float = math.radians(5.0)
    action: str = "discard"
    seed: int = 0

    def __post_init__(self) -> None:
        positive = ("reliable_range_m", "consistency_m", "inlier_m", "max_gap_m")
        positive += ("consistency_s", "window_s", "refit_every_s", "step_s")
        for name in (*positive, "range_tolerance_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidInputError(f"lfp: {name} must be a number > 0, got {value!r}")
        if not (math.isfinite(self.extent_margin_m) and self.extent_margin_m >= 0):
            raise InvalidInputError(
                f"lfp: extent_margin_m must be >= 0, got {self.extent_margin_m!r}"
            )
        if not 0 < self.critical_angle_rad < math.pi / 2:
            raise InvalidInputError(
                f"lfp: critical_angle_rad must lie in (0, pi/2), got {self.critical_angle_rad!r}"
            )
        if not 0 < self.min_confidence < 1:
            raise InvalidInputError(
                f"lfp: min_confidence must lie in (0, 1), got {self.min_confidence!r}"
            )
        minimum = {"ransac_iterations": 1, "min_inliers": 2, "max_lines": 1}
        for name, low in minimum.items():
            value = getattr(self, name)
            if isinstance(value, float) and value.is_integer():
                value = int(value)
                object.__setattr__(self, name, value)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidInputError(f"lfp: {name} must be an integer >= {low}, got {value!r}")
        if not (
            isinstance(self.incidence_margin_rad, (int, float))
            and 0 < self.incidence_margin_rad <= math.pi / 4
        ):
            raise InvalidInputError(
                "lfp: incidence_margin_rad must lie in (0, pi/4], "
                f"got {self.incidence_margin_rad!r}"
            )
        if self.action not in ("discard", "clip", "weaken"):
            raise InvalidInputError(
                f"lfp: action must be 'discard', 'clip' or 'weaken', got {self.action!r}"
            )
        if isinstance(self.seed, float) and self.seed.is_integer():
            object.__setattr__(self, "seed", int(self.seed))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise InvalidInputError(f"lfp: seed must be an integer, got {self.seed!r}")

    def steps(self, seconds: float) -> int:
        """``seconds`` as a count of steps of ``step_s`` (rounded, at least 1)."""
        return max(1, round(seconds / self.step_s))

    @classmethod
    def names(cls) -> list[str]:
        """The settings' names, in declaration order."""
        return [f.name for f in fields(cls)]

    @classmethod
    def from_dict(cls, params: dict[str, Any]) -> LfpParams:
        """Settings from a dict, refusing unknown names."""
        unknown = sorted(set(params) - set(cls.names()))
        if unknown:
            raise InvalidInputError(
                f"lfp: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(cls.names())}"
            )
        return cls(**params)


@dataclass(frozen=True)
class LfpAssessment:
    """What :class:`LfpFilter` made of one step's readings (each array ``(n,)``).

    Attributes
    ----------
    predicted_m : array of float
        Range the line features predict [m], NaN without a prediction.
    incidence_rad : array of float
        Angle between the beam axis and the predicted wall's normal [rad], NaN without one.
    agreement : array of float
        Agreement of reading and prediction in [0, 1] (1 without a prediction).
    confidence : array of float
        Probability in [0, 1] that the reading is not specular, from the agreement and the
        incidence (1 without a prediction).
    specular : array of bool
        Readings judged specular.
    """

    predicted_m: np.ndarray
    incidence_rad: np.ndarray
    agreement: np.ndarray
    confidence: np.ndarray
    specular: np.ndarray


class LfpFilter:
    """Linear feature prediction over a stream of readings (see the module docstring).

    Parameters
    ----------
    rig : SensorRig
        The sensors the readings come from.
    **params
        Settings of :class:`LfpParams`.

    Examples
    --------
    A fan of five sonars facing a wall 1 m ahead, driven sideways: the wall becomes a line
    feature. Its readings agree with the prediction and are kept; a 3 m reading of the -20
    degree sonar (20 degrees of incidence) is specular once the critical angle is 0.3 rad.

    >>> from mapbench.logs import SensorRig, Transducer
    >>> rig = SensorRig("fan", "sonar", tuple(Transducer(0, 0, math.radians(a))
    ...                 for a in (-20, -10, 0, 10, 20)), math.radians(10), 0.1, 5.0)
    >>> f = LfpFilter(rig, min_inliers=4, refit_every_s=0.1)
    >>> for y in np.linspace(-0.3, 0.3, 6):
    ...     _ = f.filter((0.0, y, 0.0), 1.0 / np.cos(np.radians([-20, -10, 0, 10, 20])))
    >>> ranges, keep = f.filter((0.0, 0.0, 0.0), np.array([1.06, 1.02, 1.0, 1.02, 1.06]))
    >>> bool(keep.all())
    True
    >>> f2 = LfpFilter(rig, min_inliers=4, refit_every_s=0.1, critical_angle_rad=0.3)
    >>> for y in np.linspace(-0.3, 0.3, 6):
    ...     _ = f2.filter((0.0, y, 0.0), 1.0 / np.cos(np.radians([-20, -10, 0, 10, 20])))
    >>> ranges, keep = f2.filter((0.0, 0.0, 0.0), np.array([3.0, 1.02, 1.0, 1.02, 1.06]))
    >>> keep.tolist(), float(ranges[0])
    ([False, True, True, True, True], nan)
    """

    def __init__(self, rig: SensorRig, **params: Any) -> None:
        self.rig = rig
        self.params = LfpParams.from_dict(params)
        p = self.params
        # The RANSAC draws continue numpy's default generator for the seed (the kernel's
        # PCG64 is numpy's; see crates/mapbench-core/src/lfp.rs).
        state = np.random.default_rng(p.seed).bit_generator.state["state"]
        halves = tuple((v >> 64, v & (2**64 - 1)) for v in (state["state"], state["inc"]))
        settings = {
            "max_range": rig.max_range_m,
            "reliable_range": p.reliable_range_m,
            "consistency2": p.consistency_m**2,
            "consistency_steps": p.steps(p.consistency_s),
            "window_steps": p.steps(p.window_s),
            "refit_steps": p.steps(p.refit_every_s),
            "iterations": p.ransac_iterations,
            "max_lines": p.max_lines,
            "inlier": p.inlier_m,
            "min_inliers": p.min_inliers,
            "max_gap": p.max_gap_m,
            "extent_margin": p.extent_margin_m,
            "critical_angle": p.critical_angle_rad,
            "range_tolerance": p.range_tolerance_m,
            "min_confidence": p.min_confidence,
        }
        mount = np.ascontiguousarray(rig.poses(), np.float64)
        self._state = _core.LfpState(
            mount, {k: float(v) for k, v in settings.items()}, p.action, halves
        )
        self.last: LfpAssessment | None = None

    @property
    def steps(self) -> int:
        """The number of steps filtered so far."""
        return int(self._state.step_count)

    @property
    def segments(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """The current line features as world end points ``((x0, y0), (x1, y1))`` [m]."""
        out = []
        for _, _, px, py, dx, dy, lo, hi in self._state.segments().tolist():
            out.append(((px + lo * dx, py + lo * dy), (px + hi * dx, py + hi * dy)))
        return out

    def filter(
        self, pose: tuple[float, float, float], ranges_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Assess one step's readings and return ``(ranges_m, keep_mask)``: the readings with
        the specular ones discarded or clipped (a new array; the input is not modified), and
        False for the readings judged specular. ``self.last`` holds the step's
        :class:`LfpAssessment`."""
        r = np.asarray(ranges_m, np.float64).ravel()
        if r.shape != (self.rig.n,):
            raise InvalidInputError(
                f"lfp: expected {self.rig.n} readings (one per transducer), got {r.shape[0]}"
            )
        x, y, th = (float(v) for v in pose)
        out, keep, _ = self.filter_steps(np.array([[x, y, th]]), r[None, :])
        return out[0], keep[0]

    def filter_steps(
        self, poses: np.ndarray, ranges_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`filter` for ``T`` steps in order (``poses`` ``(T, 3)``, ``ranges_m`` ``(T,
        n)``), in one call of the kernel: ``(ranges_m, keep_mask, confidence)``, each ``(T,
        n)``; ``self.last`` holds the last step's :class:`LfpAssessment`."""
        poses = np.ascontiguousarray(poses, np.float64)
        r = np.ascontiguousarray(ranges_m, np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3 or r.shape != (len(poses), self.rig.n):
            raise InvalidInputError(
                f"lfp: expected (T, 3) poses and (T, {self.rig.n}) readings, got "
                f"{poses.shape} and {r.shape}"
            )
        out, specular, predicted, incidence = self._state.steps(poses, r)
        every = self._assessment(r, predicted, incidence, specular)
        if len(r):
            # (Elementwise, so the last row equals the step assessed alone.)
            self.last = LfpAssessment(*(getattr(every, f.name)[-1] for f in fields(every)))
        return out, ~specular, every.confidence

    def _assessment(
        self, r: np.ndarray, predicted: np.ndarray, incidence: np.ndarray, specular: np.ndarray
    ) -> LfpAssessment:
        """The agreement and confidence of readings ``r`` (any shape) given the kernel's
        predictions: step 4 of the module docstring, elementwise."""
        p = self.params
        known = np.isfinite(predicted)
        agreement = np.ones(r.shape)
        diff = r[known] - predicted[known]
        agreement[known] = np.exp(-0.5 * (diff / p.range_tolerance_m) ** 2)
        phi = incidence[known]
        lo = p.critical_angle_rad - p.incidence_margin_rad
        t = np.clip((phi - lo) / (2 * p.incidence_margin_rad), 0.0, 1.0)
        oblique = t * t * (3 - 2 * t)
        confidence = np.ones(r.shape)
        confidence[known] = np.where(diff > 0, 1 - (1 - agreement[known]) * oblique, 1.0)
        return LfpAssessment(predicted, incidence, agreement, confidence, specular)


class Lfp:
    """A map builder that passes each step's readings through an :class:`LfpFilter` before
    the wrapped builder integrates them.

    Parameters
    ----------
    inner : MapBuilder
        The builder that makes the map.
    rig : SensorRig
        The rig of the readings.
    **params
        Settings of :class:`LfpParams`.
    """

    def __init__(self, inner: MapBuilder, rig: SensorRig, **params: Any) -> None:
        self.inner = inner
        self.filter = LfpFilter(rig, **params)
        self.discarded = 0
        if self.filter.params.action == "weaken" and not hasattr(inner, "integrate_weighted"):
            raise InvalidInputError(
                "lfp: action='weaken' needs a builder with integrate_weighted (the built-in "
                f"kernels have it), got {type(inner).__name__}"
            )

    def integrate(self, pose: tuple[float, float, float], ranges_m: np.ndarray) -> None:
        """Filter, then integrate into the wrapped builder (weighted by the readings'
        confidences with ``action="weaken"``)."""
        ranges, weights = self._filtered(pose, ranges_m)
        if weights is None:
            self.inner.integrate(pose, ranges)
        else:
            self.inner.integrate_weighted(pose, ranges, weights)  # type: ignore[attr-defined]

    def _filtered(
        self, pose: tuple[float, float, float], ranges_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One step through the filter: its readings, and with ``action="weaken"`` their
        confidences (``None`` otherwise); counts the readings judged specular."""
        ranges, keep = self.filter.filter(pose, ranges_m)
        self.discarded += int((~keep).sum())
        if self.filter.params.action != "weaken":
            return ranges, None
        assert self.filter.last is not None
        return ranges, self.filter.last.confidence

    def integrate_steps(self, poses: np.ndarray, ranges_m: np.ndarray) -> None:
        """:meth:`integrate` for many steps in order: ``poses`` ``(T, 3)`` world robot poses,
        ``ranges_m`` ``(T, n)`` readings. The filter's kernel goes through the steps one by one
        in one call (:meth:`LfpFilter.filter_steps`), as it must (its line features follow the
        readings); a wrapped builder with ``integrate_steps`` (the built-in kernels) then takes
        the filtered block in one call, which gives the map of step-by-step integration (the
        kernels' batch contract) without a kernel call per step."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        r = np.asarray(ranges_m, np.float64)
        if r.shape != (len(poses), self.filter.rig.n):
            raise InvalidInputError(
                f"lfp: expected ({len(poses)}, {self.filter.rig.n}) readings, got {r.shape}"
            )
        batch = getattr(self.inner, "integrate_steps", None)
        if batch is None:
            for (x, y, th), step in zip(poses.tolist(), r, strict=True):
                self.integrate((x, y, th), step)
            return
        filtered, keep, confidence = self.filter.filter_steps(poses, r)
        self.discarded += int((~keep).sum())
        if self.filter.params.action == "weaken":
            batch(poses, filtered, confidence)
        else:
            batch(poses, filtered)

    def occupancy(self) -> np.ndarray:
        """The wrapped builder's map."""
        return self.inner.occupancy()
