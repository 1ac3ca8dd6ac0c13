"""The LFP filter's kernel (``mapbench_core::lfp``) against the numpy implementation it
replaced (``tests/lfp_reference.py``): every output of every step equal to the bit, on
simulated logs at the suite's rates, for every action and for random settings; and the
agreements at the decision threshold, which the kernel leaves to numpy's ``exp``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lfp_reference import ReferenceLfpFilter
from mapbench.builders import Lfp, LfpFilter, make
from mapbench.builders.build import build_map, grid_for
from mapbench.logs import SensorRig, Transducer
from mapbench.sim import simulate


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit, NaN where NaN."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _run_both(log, poses: np.ndarray, **params) -> tuple[int, int]:
    """Steps ``log`` through both filters, checking every step; returns the counts of steps
    with a prediction and of specular readings (so a caller can see the case is not empty)."""
    ours, ref = LfpFilter(log.rig, **params), ReferenceLfpFilter(log.rig, **params)
    predicted = specular = 0
    for k in range(log.steps):
        pose = tuple(float(v) for v in poses[k])
        out, keep = ours.filter(pose, log.ranges_m[k])
        want_out, want_keep = ref.filter(pose, log.ranges_m[k])
        assert _same(out, want_out), k
        assert _same(keep, want_keep), k
        for name in ("predicted_m", "incidence_rad", "agreement", "confidence", "specular"):
            assert _same(getattr(ours.last, name), getattr(ref.last, name)), (k, name)
        if k % 25 == 0:
            assert ours.segments == ref.segments, k
        predicted += int(np.isfinite(ref.last.predicted_m).any())
        specular += int((~want_keep).sum())
    assert ours.segments == ref.segments
    return predicted, specular


@pytest.mark.parametrize("rate_hz", [2.0, 10.0])
@pytest.mark.parametrize("action", ["discard", "clip", "weaken"])
def test_kernel_equals_the_numpy_filter_on_simulated_logs(rate_hz: float, action: str) -> None:
    log = simulate("star", seed=3, duration_s=60.0, rate_hz=rate_hz)
    for poses in (log.true_poses, log.odom_poses):
        predicted, specular = _run_both(log, np.asarray(poses), action=action, step_s=1.0 / rate_hz)
        # The case is not empty: walls are predicted and readings judged specular.
        assert predicted > log.steps // 2 and specular > 10


def test_filter_steps_equals_step_by_step() -> None:
    log = simulate("office", seed=1, duration_s=40.0, rate_hz=10.0)
    poses = np.asarray(log.true_poses)
    one = LfpFilter(log.rig, action="weaken")
    rows = []
    for p, r in zip(poses, log.ranges_m, strict=True):
        rows.append((*one.filter(tuple(p), r), one.last.confidence))
    block = LfpFilter(log.rig, action="weaken")
    # In two blocks, as build_map hands them over.
    half = log.steps // 2
    a = block.filter_steps(poses[:half], log.ranges_m[:half])
    b = block.filter_steps(poses[half:], log.ranges_m[half:])
    for j in range(3):
        assert _same(np.concatenate([a[j], b[j]]), np.stack([row[j] for row in rows]))
    assert block.segments == one.segments
    assert _same(block.last.confidence, one.last.confidence)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31),
    refit_every_s=st.sampled_from([0.1, 0.3, 1.0]),
    consistency_m=st.floats(0.03, 0.3),
    min_inliers=st.integers(3, 12),
    max_lines=st.integers(1, 6),
    ransac_iterations=st.integers(1, 60),
    critical_angle_rad=st.floats(0.1, 1.2),
    min_confidence=st.floats(0.05, 0.95),
    window_s=st.floats(0.5, 20.0),
    action=st.sampled_from(["discard", "clip", "weaken"]),
)
def test_kernel_equals_the_numpy_filter_for_random_settings(seed: int, **params) -> None:
    log = simulate("cluttered", seed=seed % 7, duration_s=15.0, rate_hz=10.0)
    _run_both(log, np.asarray(log.odom_poses), seed=seed, step_s=0.1, **params)


def _fan() -> SensorRig:
    return SensorRig(
        "fan",
        "sonar",
        tuple(Transducer(0, 0, math.radians(a)) for a in (-20, -10, 0, 10, 20)),
        math.radians(10),
        0.1,
        5.0,
    )


def _wall_stream(**params):
    """The doctest of LfpFilter: a fan of sonars driven along the wall x = 1, then a 3 m
    reading of the -20 degree sonar; both filters, after the stream, and the last outputs."""
    rig = _fan()
    wall = 1.0 / np.cos(np.radians([-20, -10, 0, 10, 20]))
    last = np.array([3.0, *wall[1:]])
    outs = []
    for cls in (LfpFilter, ReferenceLfpFilter):
        f = cls(rig, min_inliers=4, refit_every_s=0.1, critical_angle_rad=0.3, **params)
        for y in np.linspace(-0.3, 0.3, 6):
            f.filter((0.0, float(y), 0.0), wall)
        outs.append((f, *f.filter((0.0, 0.0, 0.0), last)))
    return outs


def test_an_agreement_at_the_threshold_is_decided_by_numpys_exp() -> None:
    # The 3 m reading is predicted at 1.064 m: its agreement exp(q), q = -0.5 ((3 - p) /
    # 0.15)^2, about 3e-37. With min_confidence set to exactly numpy's exp(q) the reading is
    # not specular (agreement < min_confidence fails); one unit in the last place above, it
    # is. The kernel computes exp with the C library, and within a relative 1e-12 of the
    # threshold asks numpy instead, so it decides as the numpy filter does either way.
    (f, _, keep), _ = _wall_stream()
    p = f.last.predicted_m[0]
    assert abs(p - 1.0 / math.cos(math.radians(20))) < 0.02 and not keep[0]
    q = -0.5 * ((3.0 - p) / 0.15) ** 2
    e = float(np.exp(np.array([q]))[0])
    for m, specular in ((e, False), (float(np.nextafter(e, 1.0)), True)):
        (ours, out, keep), (_, want, want_keep) = _wall_stream(min_confidence=m)
        assert ours.last.predicted_m[0] == p
        assert keep[0] == (not specular) and _same(keep, want_keep) and _same(out, want)


def test_a_suite_map_is_unchanged_by_the_kernel() -> None:
    # The map of an +lfp preset through the kernel equals the one through the numpy filter
    # (the built-in kernel given the reference's filtered readings step by step).
    log = simulate("loop", seed=2, duration_s=60.0, rate_hz=10.0)
    poses = np.asarray(log.true_poses)
    spec = grid_for(log, poses, 0.05)
    for action in ("discard", "weaken"):
        ours = make("konolige+lfp", spec, log.rig, step_s=0.1, action=action)
        ours.integrate_steps(poses, log.ranges_m)
        ref = ReferenceLfpFilter(log.rig, step_s=0.1, action=action)
        inner = make("konolige", spec, log.rig)
        for pose, r in zip(poses, log.ranges_m, strict=True):
            out, _ = ref.filter(tuple(pose), r)
            if action == "weaken":
                inner.integrate_weighted(tuple(pose), out, ref.last.confidence)
            else:
                inner.integrate(tuple(pose), out)
        assert isinstance(ours, Lfp)
        assert _same(ours.occupancy(), inner.occupancy()), action


def test_build_map_filters_a_log_once_for_every_lfp_preset() -> None:
    # build_map filters the readings of an +lfp preset in one call and keeps the result for
    # the other presets' builds of the same readings: the maps are those of the builders'
    # own block-by-block filtering (Lfp.integrate_steps), cache or no cache.
    from mapbench.builders import build as build_module

    log = simulate("corridor", seed=4, duration_s=60.0, rate_hz=10.0)
    build_module._filtered.clear()
    for action in ("discard", "weaken"):
        for paradigm in ("moravec-elfes+lfp", "konolige+lfp"):
            got = build_map(log, paradigm, resolution_m=0.05, params={"action": action})
            poses = np.asarray(log.true_poses)
            spec = grid_for(log, poses, 0.05)
            own = make(paradigm, spec, log.rig, step_s=0.1, action=action)
            for k in range(0, log.steps, 37):  # blocks other than build_map's
                own.integrate_steps(poses[k : k + 37], log.ranges_m[k : k + 37])
            assert _same(got.data, own.occupancy()), (action, paradigm)
    # One filtered log per action, shared by both presets.
    assert len(build_module._filtered) == 2
    held = next(iter(build_module._filtered.values()))
    assert not any(a.flags.writeable for a in held)
