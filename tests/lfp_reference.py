"""The linear feature prediction filter as it was written in numpy before the Rust kernel
(``mapbench_core::lfp``), kept verbatim as the reference the kernel is held to, to the bit
(tests/test_lfp_kernel.py). Not part of the package."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from mapbench import _core
from mapbench.builders.lfp import LfpAssessment, LfpParams
from mapbench.errors import InvalidInputError
from mapbench.logs.sensorlog import SensorRig


class ReferenceLfpFilter:
    """``mapbench.builders.lfp.LfpFilter`` before the kernel: the same interface and results."""

    def __init__(self, rig: SensorRig, **params: Any) -> None:
        self.rig = rig
        self.params = LfpParams.from_dict(params)
        p = self.params
        self._consistency_steps = p.steps(p.consistency_s)
        self._window_steps = p.steps(p.window_s)
        self._refit_steps = p.steps(p.refit_every_s)
        self._rng = np.random.default_rng(self.params.seed)
        self._mount = rig.poses()
        self._step = 0
        # Candidates of recent steps: (step, endpoints (k, 2), already-in-window flags (k,)).
        self._candidates: deque[tuple[int, np.ndarray, np.ndarray]] = deque()
        self._window: deque[tuple[int, np.ndarray]] = deque()
        self._geometry = np.empty((0, 8))
        self.last: LfpAssessment | None = None

    @property
    def segments(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """The current line features as world end points ``((x0, y0), (x1, y1))`` [m]."""
        out = []
        for _, _, px, py, dx, dy, lo, hi in self._geometry.tolist():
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
        c, s = math.cos(th), math.sin(th)
        m = self._mount
        sx = x + c * m[:, 0] - s * m[:, 1]
        sy = y + s * m[:, 0] + c * m[:, 1]
        dx, dy = np.cos(th + m[:, 2]), np.sin(th + m[:, 2])
        echo = r < self.rig.max_range_m
        assessment = self._assess(sx, sy, dx, dy, r)
        self.last = assessment
        out = r.copy()
        spec = assessment.specular
        if self.params.action == "weaken":
            pass  # the builder weighs every reading by its confidence
        elif self.params.action == "discard":
            # Not a no-echo reading: that would clear the whole cone, the very evidence of free
            # space the filter is there to withhold.
            out[spec] = np.nan
        else:
            out[spec] = assessment.predicted_m[spec]
        candidate = echo & ~spec & (r < self.params.reliable_range_m)
        ends = np.stack([sx + r * dx, sy + r * dy], axis=1)[candidate]
        self._add_candidates(ends)
        self._step += 1
        if self._step % self._refit_steps == 0:
            self._fit()
        return out, ~spec

    def _assess(
        self,
        sx: np.ndarray,
        sy: np.ndarray,
        dx: np.ndarray,
        dy: np.ndarray,
        r: np.ndarray,
    ) -> LfpAssessment:
        p = self.params
        n = len(r)
        rays = np.ascontiguousarray(np.stack([sx, sy, dx, dy], axis=1), np.float64)
        hits = _core.nearest_crossings(
            rays, self._geometry, self.rig.max_range_m, p.extent_margin_m
        )
        predicted, incidence = hits[:, 0], hits[:, 1]
        known = np.isfinite(predicted)
        agreement = np.ones(n)
        diff = r[known] - predicted[known]
        agreement[known] = np.exp(-0.5 * (diff / p.range_tolerance_m) ** 2)
        specular = np.zeros(n, bool)
        phi = incidence[known]
        specular[known] = (
            (phi > p.critical_angle_rad) & (diff > 0) & (agreement[known] < p.min_confidence)
        )
        lo = p.critical_angle_rad - p.incidence_margin_rad
        t = np.clip((phi - lo) / (2 * p.incidence_margin_rad), 0.0, 1.0)
        oblique = t * t * (3 - 2 * t)
        confidence = np.ones(n)
        confidence[known] = np.where(diff > 0, 1 - (1 - agreement[known]) * oblique, 1.0)
        return LfpAssessment(predicted, incidence, agreement, confidence, specular)

    def _add_candidates(self, ends: np.ndarray) -> None:
        p = self.params
        while self._candidates and self._candidates[0][0] < self._step - self._consistency_steps:
            self._candidates.popleft()
        new_flags = np.zeros(len(ends), bool)
        olds = [c for c in self._candidates if len(c[1])]
        if len(ends) and olds:
            # Every new endpoint against the candidates of every recent step at once.
            old_ends = np.concatenate([e for _, e, _ in olds])
            d2 = (ends[:, None, 0] - old_ends[None, :, 0]) ** 2
            d2 += (ends[:, None, 1] - old_ends[None, :, 1]) ** 2
            close = d2 <= p.consistency_m**2
            new_flags = close.any(axis=1)
            matched = close.any(axis=0)
            start = 0
            for _, old, old_flags in olds:
                confirmed = matched[start : start + len(old)] & ~old_flags
                start += len(old)
                if confirmed.any():
                    self._window.append((self._step, old[confirmed]))
                    old_flags |= confirmed
            if new_flags.any():
                self._window.append((self._step, ends[new_flags]))
        self._candidates.append((self._step, ends, new_flags))
        while self._window and self._window[0][0] <= self._step - self._window_steps:
            self._window.popleft()

    def _fit(self) -> None:
        p = self.params
        if not self._window:
            self._geometry = np.empty((0, 8))
            return
        pts = np.ascontiguousarray(np.concatenate([e for _, e in self._window]), np.float64)
        # The RANSAC draws: a pair of uniforms in [0, 1) per candidate, taken as indices into
        # the points left when the kernel comes to that line.
        uniforms = self._rng.random((p.max_lines, p.ransac_iterations, 2))
        # One row per segment: normal, point, direction, lo, hi (for :meth:`_assess`).
        self._geometry = _core.fit_segments(pts, uniforms, p.inlier_m, p.min_inliers, p.max_gap_m)
