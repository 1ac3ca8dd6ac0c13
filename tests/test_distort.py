"""Controlled distortions, and how each metric responds as their severity grows.

A metric that measures damage must be perfect on the ideal itself and never improve as a
distortion grows. The distortions nest (a higher severity applies the changes of a lower one and
more), so for the map score, which adds a non-negative term per changed cell, monotonicity is
exact, and for path analysis it follows from the traversable space only shrinking (blocking) or
only growing (gaps).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from conftest import real_map_yamls
from mapbench import InvalidInputError, read_map, worlds
from mapbench.distort import KINDS, distort
from mapbench.metrics import (
    cross_correlation,
    map_score,
    path_analysis,
    reachable_space,
    worst_map,
)

SEVERITIES = (0.0, 0.25, 0.5, 1.0)
#: The metric each distortion must hurt, besides the map score.
PATH_EFFECT = {"blocked_door": "fn", "broken_loop": "fn", "missing_wall": "fp"}


def _curve(ideal, kind: str, severities=SEVERITIES, seed: int = 3) -> list[dict[str, float]]:  # type: ignore[no-untyped-def]
    reach = reachable_space(ideal)
    w = worst_map(ideal, reachable=reach)
    out = []
    for s in severities:
        g = distort(ideal, kind, s, seed=seed)
        row = {"nms": map_score(ideal, g, reachable=reach, worst=w).normalised}
        if kind in PATH_EFFECT:
            pa = path_analysis(ideal, g, reachable=reach)
            row["fn"], row["fp"] = pa.false_negative_rate, pa.false_positive_rate
        out.append(row)
    return out


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_severity_zero_is_the_ideal(kind: str) -> None:
    ideal = worlds.ideal_map("office", resolution_m=0.1)
    assert distort(ideal, kind, 0.0, seed=5).same_cells(ideal)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_distortions_are_seeded_and_leave_the_input_alone(kind: str) -> None:
    ideal = worlds.ideal_map("cluttered", resolution_m=0.1)
    before = ideal.data.copy()
    a, b = distort(ideal, kind, 0.6, seed=11), distort(ideal, kind, 0.6, seed=11)
    assert a.same_cells(b)
    assert not a.same_cells(ideal)
    np.testing.assert_array_equal(ideal.data, before)


@pytest.mark.parametrize("world", ["office", "loop"])
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_metrics_worsen_monotonically(world: str, kind: str) -> None:
    ideal = worlds.ideal_map(world, resolution_m=0.1)
    curve = _curve(ideal, kind)
    nms = [row["nms"] for row in curve]
    assert nms[0] == 1.0
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(nms)), nms
    assert nms[-1] < 1.0
    effect = PATH_EFFECT.get(kind)
    if effect:
        values = [row[effect] for row in curve]
        assert values[0] == 0.0
        assert all(b >= a for a, b in itertools.pairwise(values)), values
        assert values[-1] > 0.0


def test_cross_correlation_falls_with_noise() -> None:
    ideal = worlds.ideal_map("star", resolution_m=0.1)
    cs = [cross_correlation(ideal, distort(ideal, "salt_and_pepper", s)) for s in SEVERITIES]
    assert cs[0] == pytest.approx(1.0)
    assert all(b < a for a, b in itertools.pairwise(cs)), cs


def test_bad_distortions_are_refused() -> None:
    ideal = worlds.ideal_map("star", resolution_m=0.2)
    with pytest.raises(InvalidInputError, match="unknown distortion 'smudge'"):
        distort(ideal, "smudge", 0.5)
    with pytest.raises(InvalidInputError, match="severity must lie in"):
        distort(ideal, "blur", 1.5)


@pytest.mark.shared_data
@pytest.mark.parametrize("path", real_map_yamls(), ids=lambda p: p.stem)
@pytest.mark.parametrize("kind", ["salt_and_pepper", "ghost_wall", "blocked_door", "missing_wall"])
def test_real_maps_worsen_monotonically(path, kind: str) -> None:  # type: ignore[no-untyped-def]
    ideal = read_map(path).trinary()
    curve = _curve(ideal, kind, severities=(0.0, 0.3, 1.0))
    nms = [row["nms"] for row in curve]
    assert nms[0] == 1.0 and nms[1] <= 1.0 and nms[2] <= nms[1] + 1e-12, nms
    effect = PATH_EFFECT.get(kind)
    if effect:
        values = [row[effect] for row in curve]
        assert values[0] == 0.0 and values[2] >= values[1] >= 0.0, values


def test_metric_response_figure(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from mapbench.report.figures import metric_response_figure
    from mapbench.report.validation import METRICS, metric_response

    ideal = worlds.ideal_map("loop", resolution_m=0.2)
    curves = metric_response(ideal, kinds=("blocked_door", "blur"), severities=(0.0, 1.0))
    assert set(curves) == {"blocked_door", "blur"}
    for rows in curves.values():
        assert [r["severity"] for r in rows] == [0.0, 1.0]
        assert rows[0]["map_score_normalised"] == 1.0 and rows[0]["false_negative_rate"] == 0.0
        assert set(rows[0]) == {"severity", *METRICS}
    out = tmp_path / "response.png"
    metric_response_figure(curves).savefig(out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
