"""Trajectory metrics of a localisation run against the true poses, and the localisation gap.

Written here rather than taken from ``evo`` (M. Grupp, https://github.com/MichaelGrupp/evo):
evo 1.38 works on SE(3) trajectories and installs, beside what mapbench already has, scipy,
pandas, seaborn, numexpr, natsort, argcomplete, colorama, Pygments, ruamel.yaml and apsw
(``pip install --dry-run evo``), for what is, in SE(2) with both trajectories in one frame and
on one clock, a few lines of numpy, checked against hand-worked trajectories in the tests.
:func:`mapbench.localise.write_tum` exports trajectories for evo's own tools (``evo_ape tum
truth.txt estimate.txt``), whose APE translation RMSE without alignment is
:attr:`TrajectoryErrors.ate_position_m`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mapbench.errors import InvalidInputError

__all__ = ["TrajectoryErrors", "localisation_gap", "summarise", "trajectory_errors"]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class TrajectoryErrors:
    """How well an estimated trajectory follows the true one.

    Attributes
    ----------
    ate_position_m, ate_heading_rad : float
        Absolute trajectory error: RMSE over all steps of the position error and of the
        heading error (the trajectories share a frame: no alignment).
    rpe_position_m, rpe_heading_rad : float
        Relative pose error over ``rpe_delta_m`` of travel: RMSE of the translation and of
        the rotation of ``(Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``, for every step ``i`` with ``j`` the
        first later step at least ``rpe_delta_m`` further along the true path (NaN when the
        path is shorter).
    rpe_pairs : int
    within_share : float
        Share of steps with position error <= ``tolerance_m`` and heading error <=
        ``tolerance_rad``.
    converge_time_s : float or None
        Time from the first step to the first step from which the estimate stays within the
        tolerance for ``hold_s``; None when it never does.
    converged : bool
    duration_s : float
    """

    ate_position_m: float
    ate_heading_rad: float
    rpe_position_m: float
    rpe_heading_rad: float
    rpe_pairs: int
    within_share: float
    converge_time_s: float | None
    converged: bool
    duration_s: float

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        return asdict(self)


def _se2_inverse_times(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` for arrays of SE(2) poses ``(N, 3)``."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(b[:, 2] - a[:, 2])], axis=1)


def trajectory_errors(
    times_s: np.ndarray,
    estimates: np.ndarray,
    truth: np.ndarray,
    *,
    rpe_delta_m: float = 1.0,
    tolerance_m: float = 0.3,
    tolerance_rad: float = math.radians(10.0),
    hold_s: float = 10.0,
) -> TrajectoryErrors:
    """Absolute and relative trajectory errors, time within tolerance and convergence.

    Parameters
    ----------
    times_s : (T,) array_like
    estimates, truth : (T, 3) array_like
        ``(x_m, y_m, theta_rad)`` at the same steps, in the same frame; rows of ``truth`` with
        NaN are left out.
    rpe_delta_m, tolerance_m, tolerance_rad, hold_s : float
        Defaults 1 m, 0.3 m, 10 degrees and 10 s.

    Returns
    -------
    TrajectoryErrors

    References
    ----------
    .. [1] J. Sturm, N. Engelhard, F. Endres, W. Burgard and D. Cremers, "A Benchmark for the
       Evaluation of RGB-D SLAM Systems", IROS 2012 (ATE and RPE).
    .. [2] R. Kümmerle et al., "On measuring the accuracy of SLAM algorithms", Autonomous
       Robots 27 (2009) 387-407 (relative errors over a distance travelled).

    Examples
    --------
    A constant offset of 0.2 m in x and 0.1 rad in heading:

    >>> t = np.arange(5.0)
    >>> truth = np.stack([t, np.zeros(5), np.zeros(5)], axis=1)
    >>> e = trajectory_errors(t, truth + [0.2, 0.0, 0.1], truth, hold_s=1.0)
    >>> round(e.ate_position_m, 6), round(e.ate_heading_rad, 6), e.within_share
    (0.2, 0.1, 1.0)
    """
    t = np.asarray(times_s, np.float64).ravel()
    est = np.asarray(estimates, np.float64)
    tru = np.asarray(truth, np.float64)
    if est.shape != tru.shape or est.ndim != 2 or est.shape[1] != 3 or len(t) != len(est):
        raise InvalidInputError(
            f"times {t.shape}, estimates {est.shape} and truth {tru.shape} must be (T,), (T, 3)"
        )
    for name, v in (("rpe_delta_m", rpe_delta_m), ("tolerance_m", tolerance_m),
                    ("tolerance_rad", tolerance_rad)):  # fmt: skip
        if not (math.isfinite(v) and v > 0):
            raise InvalidInputError(f"{name} must be finite and > 0, got {v}")
    if not (math.isfinite(hold_s) and hold_s >= 0):
        raise InvalidInputError(f"hold_s must be finite and >= 0, got {hold_s}")
    keep = ~np.isnan(tru).any(axis=1)
    t, est, tru = t[keep], est[keep], tru[keep]
    if not len(t):
        raise InvalidInputError("no step has a true pose")
    pos = np.hypot(est[:, 0] - tru[:, 0], est[:, 1] - tru[:, 1])
    head = np.abs(_wrap(est[:, 2] - tru[:, 2]))
    ok = (pos <= tolerance_m) & (head <= tolerance_rad)
    # RPE: for each i, the first j with at least delta metres of true path since i.
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(tru[:, :2], axis=0).T))])
    j = np.searchsorted(travelled, travelled + rpe_delta_m - 1e-12, side="left")
    i = np.nonzero(j < len(tru))[0]
    j = j[i]
    if len(i):
        rel_true = _se2_inverse_times(tru[i], tru[j])
        rel_est = _se2_inverse_times(est[i], est[j])
        err = _se2_inverse_times(rel_true, rel_est)
        rpe_pos = float(np.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2)))
        rpe_head = float(np.sqrt(np.mean(err[:, 2] ** 2)))
    else:
        rpe_pos = rpe_head = math.nan
    # Convergence: the first step from which every step within hold_s is within tolerance
    # (and the log lasts that long).
    converge = None
    bad = np.nonzero(~ok)[0]
    for k in np.nonzero(ok)[0]:
        end = t[k] + hold_s
        if end > t[-1] + 1e-9:
            break
        nxt = bad[np.searchsorted(bad, k) :]
        if not len(nxt) or t[nxt[0]] > end + 1e-9:
            converge = float(t[k] - t[0])
            break
    return TrajectoryErrors(
        ate_position_m=float(np.sqrt(np.mean(pos**2))),
        ate_heading_rad=float(np.sqrt(np.mean(head**2))),
        rpe_position_m=rpe_pos,
        rpe_heading_rad=rpe_head,
        rpe_pairs=len(i),
        within_share=float(ok.mean()),
        converge_time_s=converge,
        converged=converge is not None,
        duration_s=float(t[-1] - t[0]),
    )


#: The figures of :class:`TrajectoryErrors` that a gap is taken of.
GAP_FIELDS = (
    "ate_position_m",
    "ate_heading_rad",
    "rpe_position_m",
    "rpe_heading_rad",
    "within_share",
    "converge_time_s",
)


def summarise(runs: list[TrajectoryErrors]) -> dict[str, float]:
    """Means over runs (seeds) of each figure, the convergence time over the runs that
    converged, and the share of runs that never converged."""
    if not runs:
        raise InvalidInputError("summarise needs at least one run")
    out: dict[str, float] = {}
    for name in GAP_FIELDS:
        vals = [getattr(r, name) for r in runs]
        vals = [v for v in vals if v is not None and not math.isnan(v)]
        out[name] = float(np.mean(vals)) if vals else math.nan
    out["never_converged_share"] = float(np.mean([not r.converged for r in runs]))
    out["runs"] = float(len(runs))
    return out


def localisation_gap(
    built: dict[str, float] | TrajectoryErrors, ideal: dict[str, float] | TrajectoryErrors
) -> dict[str, float]:
    """The localisation gap: each figure on the built map minus the same on the ideal map (a
    positive error gap, or a negative ``within_share`` gap, means the built map localises
    worse). Takes two :class:`TrajectoryErrors` or two :func:`summarise` results."""
    b = built.to_dict() if isinstance(built, TrajectoryErrors) else built
    i = ideal.to_dict() if isinstance(ideal, TrajectoryErrors) else ideal
    keys = [*GAP_FIELDS, "never_converged_share"]
    out = {}
    for k in keys:
        if k not in b or k not in i:
            continue
        bv, iv = b[k], i[k]
        if isinstance(bv, bool) or isinstance(iv, bool):
            continue
        out[k] = math.nan if bv is None or iv is None else float(bv) - float(iv)
    return out
