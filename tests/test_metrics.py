"""Metrics on hand-drawn grids whose answers are worked out in the comments, invariants, and
cross-checks against numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import real_map_yamls
from drawing import cells, grid
from mapbench import GridSpec, InvalidInputError, MapbenchError, OccupancyGrid, read_map, worlds
from mapbench.metrics import (
    MetricWarning,
    cross_correlation,
    map_score,
    occupied_map_score,
    path_analysis,
    reachable_space,
    score,
    worst_map,
)

# A T of corridors three cells wide. Its Voronoi graph (robot radius 0, spurs under 3 cells
# pruned) is one junction where the stem meets the bar and three dead ends: the two ends of the
# bar and the foot of the stem. 4 endpoints give 6 pairs.
T_WORLD = """
#######################
#.....................#
#.....................#
#.....................#
#########...###########
#########...###########
#########...###########
#########...###########
#########...###########
#########...###########
#########...###########
#######################
"""
# The same with the stem blocked halfway down: the foot is cut off from the other three
# endpoints, so 3 of the 6 pairs fail (foot-junction, foot-left end, foot-right end).
T_BLOCKED = """
#######################
#.....................#
#.....................#
#.....................#
#########...###########
#########...###########
#########...###########
#########XXX###########
#########...###########
#########...###########
#########...###########
#######################
"""
T_SETTINGS = {"robot_radius_m": 0.0, "min_branch_m": 3.0}


def test_blocked_corridor_fails_exactly_three_pairs() -> None:
    ideal, blocked = grid(T_WORLD), grid(T_BLOCKED, X="#")
    pa = path_analysis(ideal, ideal, **T_SETTINGS)
    kinds = sorted(pa.ideal_graph.node_kinds)
    assert kinds == ["dead_end", "dead_end", "dead_end", "junction"]
    assert (pa.pairs, len(pa.failed_pairs), pa.false_negative_rate) == (6, 0, 0.0)
    pa = path_analysis(ideal, blocked, **T_SETTINGS)
    assert (len(pa.endpoints), pa.pairs, len(pa.failed_pairs)) == (4, 6, 3)
    assert pa.failed_pair_count == 3
    assert pa.false_negative_rate == 0.5
    # Every failed pair involves the foot of the stem, the endpoint with the lowest row.
    foot = int(np.argmin(pa.endpoints[:, 0]))
    assert all(foot in pair for pair in pa.failed_pairs.tolist())
    # Nothing was invented: the blocked map's graph stays inside the ideal free space.
    assert pa.colliding_edges == []


# Two parallel corridors, three cells wide, separated by a wall one cell thick.
TWO_CORRIDORS = """
###################
#.................#
#.................#
#.................#
###################
#.................#
#.................#
#.................#
###################
"""
# The generated map is missing three cells of the separating wall. Its graph joins the two
# corridors through the gap: the two centre lines (each split at a junction by the gap) and one
# bridge edge between the junctions. Only the bridge crosses an ideal occupied cell: exactly
# one colliding edge.
MISSING_WALL = """
###################
#.................#
#.................#
#.................#
#######...#########
#.................#
#.................#
#.................#
###################
"""


def test_missing_wall_gives_exactly_one_colliding_edge() -> None:
    ideal, gen = grid(TWO_CORRIDORS), grid(MISSING_WALL)
    pa = path_analysis(ideal, gen, robot_radius_m=0.0, min_branch_m=2.0)
    assert pa.edges >= 5
    assert len(pa.colliding_edges) == 1
    bridge = pa.generated_graph.edge_cells[pa.colliding_edges[0]]
    assert (bridge[:, 0] == 4).any()  # it passes through the row of the wall
    assert pa.false_positive_rate == pytest.approx(1 / pa.edges)
    # The two corridors are separate in the ideal: no pair of endpoints spans them, so the
    # missing wall adds no false negative.
    assert len(pa.failed_pairs) == 0


# A room with a wall three cells thick. R (robot radius 0) is the 3 x 5 interior. The worst
# map makes the interior occupied and the wall cells the robot can see free: the inner face
# of the wall, never the cells behind it.
THICK_ROOM = """
###########
###########
###########
###.....###
###.....###
###.....###
###########
###########
###########
"""


def test_worst_map_changes_only_the_inner_face_of_a_thick_wall() -> None:
    ideal = grid(THICK_ROOM)
    w = worst_map(ideal, robot_radius_m=0.0, detect_range_m=20.0)
    interior = cells(THICK_ROOM, ".")
    assert all(w.data[r, c] == 1.0 for r, c in interior)
    changed = {(int(r), int(c)) for r, c in np.argwhere(w.data == 0.0)}
    # Every wall cell edge-adjacent to the interior is seen; nothing deeper than the first
    # ring around the interior is.
    face = {(r + dr, c + dc) for r, c in interior for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))}
    face -= interior
    ring = {(r + dr, c + dc) for r, c in interior for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    ring -= interior
    assert face <= changed <= ring
    # S(I, W): 15 interior cells off by 1 and the seen face cells off by 1.
    ms = map_score(ideal, ideal, robot_radius_m=0.0, detect_range_m=20.0)
    assert ms.worst == 15 + len(changed)
    assert (ms.raw, ms.normalised) == (0.0, 1.0)


def test_worst_map_respects_the_detect_range() -> None:
    # A corridor 1 x 12 inside walls; the start at the left end with radius 0 and a range of
    # 3 cells: R is the whole corridor (it is connected), so every wall cell next to it is seen.
    # With the range limited the free cells still all turn to 1 (they are R itself).
    ideal = grid(
        """
        ##############
        #............#
        ##############
        """
    )
    w = worst_map(ideal, robot_radius_m=0.0, detect_range_m=3.0)
    assert (w.data[1, 1:13] == 1.0).all()
    # The end walls are 1 cell from the corridor's end cells: seen.
    assert w.data[1, 0] == 0.0 and w.data[1, 13] == 0.0


def test_cross_correlation_equals_numpy_corrcoef() -> None:
    rng = np.random.default_rng(7)
    spec = GridSpec(0.1, rows=30, cols=40)
    a = OccupancyGrid(rng.choice([0.0, 0.5, 1.0], size=spec.shape), spec)
    b = OccupancyGrid(rng.random(spec.shape), spec)
    want = np.corrcoef(a.data.ravel().astype(np.float64), b.data.ravel().astype(np.float64))[0, 1]
    assert cross_correlation(a, b) == pytest.approx(want, abs=1e-12)
    known = a.data != 0.5
    want_known = np.corrcoef(a.data[known].astype(np.float64), b.data[known].astype(np.float64))[
        0, 1
    ]
    assert cross_correlation(a, b, known_only=True) == pytest.approx(want_known, abs=1e-12)


def test_constant_map_gives_nan_with_a_warning() -> None:
    ideal = grid(THICK_ROOM)
    blank = OccupancyGrid.unknown(ideal.spec)
    with pytest.warns(MetricWarning, match="generated map is constant"):
        assert math.isnan(cross_correlation(ideal, blank))


def test_occupied_map_score_by_hand() -> None:
    # Ideal 1 x 4: [1, 0, 0, 1]; generated [1, 1, 0, 0.5]. Cells with m > 0.5 or n > 0.5:
    # 0 (1 vs 1: 0), 1 (0 vs 1: 1), 3 (1 vs 0.5: 0.25) -> S_occ = 1.25. Cell 2 is not counted.
    spec = GridSpec(1.0, rows=1, cols=4)
    ideal = OccupancyGrid([[1, 0, 0, 1]], spec)
    gen = OccupancyGrid([[1, 1, 0, 0.5]], spec)
    w = OccupancyGrid([[0, 1, 1, 0]], spec)  # a worst map given by hand: S_occ(I, W) = 4
    s = occupied_map_score(ideal, gen, worst=w, robot_radius_m=0.0)
    assert (s.raw, s.worst, s.normalised) == (1.25, 4.0, 1 - 1.25 / 4)
    full = map_score(ideal, gen, worst=w, robot_radius_m=0.0)
    assert full.raw == 1.25  # cell 2 agrees: the full score is the same here


@pytest.mark.parametrize("name", worlds.names())
def test_identical_maps_are_perfect(name: str) -> None:
    ideal = worlds.ideal_map(name, resolution_m=0.1)
    r = score(ideal, ideal)
    assert r.cross_correlation == pytest.approx(1.0)
    assert r.map_score.raw == 0.0 and r.map_score.normalised == 1.0
    assert r.occupied_map_score.normalised == 1.0
    pa = r.path_analysis
    assert pa.pairs > 0 and len(pa.failed_pairs) == 0 and pa.colliding_edges == []
    assert pa.false_negative_rate == 0.0 and pa.false_positive_rate == 0.0
    assert np.allclose(pa.path_length_ratios, 1.0)


def test_inputs_are_not_modified_and_layout_does_not_matter() -> None:
    ideal = worlds.ideal_map("office", resolution_m=0.1)
    rng = np.random.default_rng(1)
    noisy = np.clip(ideal.data + rng.normal(0, 0.2, ideal.shape), 0, 1).astype(np.float32)
    before = noisy.copy()
    gen = OccupancyGrid(noisy, ideal.spec)
    gen_f = OccupancyGrid(np.asfortranarray(noisy), ideal.spec)
    a, b = score(ideal, gen).to_dict(), score(ideal, gen_f).to_dict()
    assert a == b
    np.testing.assert_array_equal(noisy, before)
    np.testing.assert_array_equal(ideal.data, worlds.ideal_map("office", resolution_m=0.1).data)


def test_other_grid_is_resampled_by_nearest_cell() -> None:
    # The ideal at 0.1 m, the generated map the same world at 0.05 m: each 0.1 m cell centre
    # falls on a 0.05 m cell corner, i.e. in the cell above-right of it. Free space nests, so
    # the maps agree closely and no path fails.
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    fine = worlds.ideal_map("corridor", resolution_m=0.05)
    r = score(ideal, fine)
    assert r.cross_correlation > 0.9
    assert len(r.path_analysis.failed_pairs) == 0


def test_shifted_map_aligned_scores_as_the_original() -> None:
    # The generated map is the ideal expressed in a frame moved by whole cells: its origin is
    # 3 cells left and 2 cells down. Without alignment it is off; aligned it is perfect.
    ideal = worlds.ideal_map("star", resolution_m=0.1)
    s = ideal.spec
    moved = GridSpec(s.resolution_m, s.origin_x_m - 0.3, s.origin_y_m - 0.2, 0.0, s.rows, s.cols)
    gen = OccupancyGrid(ideal.data, moved)
    assert score(ideal, gen).map_score.normalised < 0.9
    r = score(ideal, gen, align=True)
    assert r.alignment is not None
    assert (r.alignment.x_m, r.alignment.y_m) == (
        pytest.approx(0.3, abs=0.05),
        pytest.approx(0.2, abs=0.05),
    )
    assert r.map_score.normalised == 1.0 and len(r.path_analysis.failed_pairs) == 0


def test_alignment_refuses_a_poor_match() -> None:
    ideal = worlds.ideal_map("star", resolution_m=0.1)
    other = worlds.ideal_map("maze", resolution_m=0.1)
    with pytest.raises(MapbenchError, match="alignment failed"):
        score(ideal, other, align=True)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (np.full((5, 5), 1.0), "no free cell"),
        (np.full((5, 5), 0.5), "no free cell"),
    ],
)
def test_maps_without_free_space_are_refused(data: np.ndarray, match: str) -> None:
    ideal = OccupancyGrid(data, GridSpec(0.1))
    with pytest.raises(MapbenchError, match=match):
        score(ideal, ideal)


def test_start_pose_errors() -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    with pytest.raises(MapbenchError, match="outside the ideal map"):
        reachable_space(ideal, start=(1e4, 0.0))
    wall = np.argwhere(ideal.occupied)[0]
    x, y = ideal.spec.cell_to_world(int(wall[0]), int(wall[1]))
    with pytest.raises(MapbenchError, match="non-free cell"):
        reachable_space(ideal, start=(x, y))
    with pytest.raises(InvalidInputError, match="robot_radius_m"):
        score(ideal, ideal, robot_radius_m=-1.0)


def test_no_overlap_is_refused() -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    far = OccupancyGrid(ideal.data, GridSpec(0.1, 1e4, 1e4, 0.0, *ideal.shape))
    with pytest.raises(MapbenchError, match="does not overlap"):
        score(ideal, far)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.3))
def test_noise_never_scores_above_perfect(seed: int, p: float) -> None:
    ideal = worlds.ideal_map("loop", resolution_m=0.2)
    rng = np.random.default_rng(seed)
    flip = rng.random(ideal.shape) < p
    data = np.where(flip, rng.random(ideal.shape), ideal.data).astype(np.float32)
    r = score(ideal, OccupancyGrid(data, ideal.spec))
    assert r.map_score.normalised <= 1.0 and r.occupied_map_score.normalised <= 1.0
    assert -1.0 <= r.cross_correlation <= 1.0
    assert 0.0 <= r.path_analysis.false_negative_rate <= 1.0


@pytest.mark.shared_data
@pytest.mark.parametrize("path", real_map_yamls(), ids=lambda p: p.stem)
def test_real_maps_score_perfectly_against_themselves(path) -> None:  # type: ignore[no-untyped-def]
    ideal = read_map(path)
    r = score(ideal, ideal)
    assert r.cross_correlation == pytest.approx(1.0)
    assert r.map_score.normalised == 1.0 and r.occupied_map_score.normalised == 1.0
    pa = r.path_analysis
    assert pa.pairs > 0 and len(pa.failed_pairs) == 0 and pa.colliding_edges == []


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 4)), max_size=40))
def test_pair_counting_equals_enumeration(ends: list[tuple[int, int]]) -> None:
    # Endpoints as (ideal component, generated label; 0 = not reached): a pair exists within a
    # component and is completed when both labels are equal and not 0.
    from mapbench.metrics.paths import _Groups

    comps = np.array([c for c, _ in ends], np.int64)
    labels = np.array([lab for _, lab in ends], np.int64)
    brute = [
        (a, b, labels[a] != 0 and labels[a] == labels[b])
        for a in range(len(ends))
        for b in range(a + 1, len(ends))
        if comps[a] == comps[b]
    ]
    groups = _Groups(comps, labels)
    assert groups.pair_counts() == (len(brute), sum(ok for *_, ok in brute))
    failed = [(a, b) for a, b, ok in brute if not ok]
    assert [tuple(p) for p in groups.failed_pairs(10_000).tolist()] == failed
    assert [tuple(p) for p in groups.failed_pairs(3).tolist()] == failed[:3]
    for a in range(len(ends)):
        want = sorted(
            {b for x, b, ok in brute if ok and x == a} | {x for x, b, ok in brute if ok and b == a}
        )
        assert groups.partners(a).tolist() == want
