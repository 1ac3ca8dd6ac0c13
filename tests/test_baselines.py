"""Metrics that a trivial map cannot game: the grid border as an obstacle, the breach and
wall-crossing rates, the map-score skill, the baselines, and undefined figures (NaN) said once
and counted apart."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from mapbench import GridSpec, OccupancyGrid, worlds
from mapbench.bench.cli_run import table
from mapbench.cli import main
from mapbench.kernels import voronoi_graph
from mapbench.metrics import (
    BASELINES,
    MetricWarning,
    baselines,
    map_score,
    path_analysis,
    score,
    trivial_maps,
)

WORLDS = ("cluttered", "corridor", "loop", "maze", "office", "star")
TRIVIAL = ("blank", "all_free", "all_occupied", "walls_only")


@pytest.fixture(scope="module", params=WORLDS)
def world_baselines(request: pytest.FixtureRequest) -> tuple[str, dict, dict]:
    ideal = worlds.ideal_map(request.param, resolution_m=0.05)
    return (
        request.param,
        score(ideal, ideal).to_dict(),
        {k: r.to_dict() for k, r in baselines(ideal).items()},
    )


def _pa(d: dict, key: str) -> float:
    v = d["path_analysis"][key] if key in d["path_analysis"] else d[key]
    return math.nan if v is None else v


def test_the_ideal_is_perfect_on_every_figure(world_baselines: tuple) -> None:
    _, ideal, _ = world_baselines
    assert ideal["cross_correlation"] == pytest.approx(1.0, abs=1e-12)
    assert ideal["map_score_normalised"] == 1.0 and ideal["map_score_skill"] == 1.0
    assert _pa(ideal, "false_negative_rate") == 0.0
    assert _pa(ideal, "false_positive_rate") == 0.0
    assert _pa(ideal, "breach_rate") == 0.0 and _pa(ideal, "wall_crossing_rate") == 0.0


def test_degenerate_maps_score_as_they_should(world_baselines: tuple) -> None:
    world, _, b = world_baselines
    free, blank, occ = b["all_free"], b["blank"], b["all_occupied"]
    # All free: the grid's border bounds it, so its Voronoi graph is the medial axis of the
    # rectangle, whose edges run through the ideal walls. Its breach rate is the share of the
    # grid that is wall, near a wall or outside the world: 0.23 on cluttered and 0.25 on the
    # office, whose rooms fill their rectangle, up to 0.88 on the corridor (measured).
    assert _pa(free, "false_positive_rate") > 0.5, world
    assert _pa(free, "breach_rate") > 0.2, world
    assert _pa(free, "wall_crossing_rate") > 0.4, world
    # Blank: skill exactly 0 (it is the reference), no traversable cell, so every pair fails.
    assert blank["map_score_skill"] == 0.0
    assert _pa(blank, "false_negative_rate") == 1.0
    assert math.isnan(_pa(blank, "breach_rate")) and math.isnan(_pa(blank, "false_positive_rate"))
    assert _pa(occ, "false_negative_rate") == 1.0
    assert blank["cross_correlation"] is None and free["cross_correlation"] is None


def _no_better(trivial: float, reference: float, higher_is_better: bool) -> bool:
    """Whether ``trivial`` is no better than ``reference`` (an undefined figure is the worst)."""
    if math.isnan(trivial):
        return True
    return trivial <= reference if higher_is_better else trivial >= reference


def test_every_trivial_map_ranks_below_the_ideal_dilated_by_one_cell(world_baselines: tuple):
    world, _, b = world_baselines
    ref = b["ideal_dilated"]
    # The dilated ideal lets the robot stand only where the ideal does: no breach, no failure.
    assert _pa(ref, "breach_rate") == 0.0 and _pa(ref, "false_negative_rate") == 0.0
    for name in TRIVIAL:
        d = b[name]
        assert d["map_score_skill"] < ref["map_score_skill"], (world, name)
        assert _no_better(_pa(d, "false_negative_rate"), 0.0, False), (world, name)
        assert _no_better(_pa(d, "breach_rate"), 0.0, False), (world, name)
        # ... and strictly worse on FN or breach: no trivial map ties the reference on paths.
        assert _pa(d, "false_negative_rate") > 0 or _pa(d, "breach_rate") > 0, (world, name)


def test_trivial_maps_are_what_their_names_say() -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    maps = trivial_maps(ideal)
    assert list(maps) == list(BASELINES)
    assert (maps["blank"].data == 0.5).all() and (maps["all_free"].data == 0).all()
    assert (maps["walls_only"].occupied == ideal.occupied).all()
    assert not maps["walls_only"].free.any()
    # Dilated: a superset of the walls, one cell thicker; eroded: a subset, thinner.
    assert (maps["ideal_dilated"].occupied >= ideal.occupied).all()
    assert (maps["ideal_eroded"].occupied <= ideal.occupied).all()
    assert maps["ideal_dilated"].occupied.sum() > ideal.occupied.sum()
    assert maps["ideal_eroded"].occupied.sum() < ideal.occupied.sum()
    before = ideal.data.copy()
    baselines(ideal, robot_radius_m=0.2)
    assert (ideal.data == before).all()  # the ideal is not modified


def test_breach_and_wall_crossing_by_hand() -> None:
    # Ideal, 3 x 5 cells of 1 m: two one-cell rooms split by a wall at column 2.
    #   1 1 1 1 1
    #   1 0 1 0 1
    #   1 1 1 1 1
    # The generated map has that wall cell free. With a robot radius of 0 every free cell is
    # traversable (clearance >= 0), so the generated map has 3 traversable cells, of which 1
    # is an ideal wall: breach rate 1/3; of the 13 wall cells 1 is crossed: 1/13.
    d = np.ones((3, 5), np.float32)
    d[1, 1] = d[1, 3] = 0.0
    ideal = OccupancyGrid(d, GridSpec(1.0))
    g = d.copy()
    g[1, 2] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)  # a 3-cell corridor has no graph edge
        pa = path_analysis(ideal, OccupancyGrid(g, GridSpec(1.0)), robot_radius_m=0.0)
    assert (pa.traversable_cells, pa.breaching_cells) == (3, 1)
    assert (pa.wall_cells, pa.crossed_wall_cells) == (13, 1)
    assert pa.breach_rate == pytest.approx(1 / 3)
    assert pa.wall_crossing_rate == pytest.approx(1 / 13)


def test_breach_counts_the_band_within_the_robot_radius() -> None:
    # Ideal, 5 x 7 cells of 1 m: walls on the outer ring, a 3 x 5 room inside. With a robot
    # radius of 1.5 m only the room's middle row, columns 2-4, has ideal clearance >= 1.5
    # (2 m from the ring); the rest of the room is within the radius of a wall.
    # Generated: all free. The grid's border is an obstacle, so its traversable cells are those
    # at least 1.5 m from the border: the 15 cells of rows 1-3, columns 1-5, i.e. the room.
    # Of those, 15 - 3 = 12 breach: rate 0.8; no wall cell is traversable (the ring is within
    # 1 m of the border): crossing 0 of 20.
    d = np.ones((5, 7), np.float32)
    d[1:4, 1:6] = 0.0
    ideal = OccupancyGrid(d, GridSpec(1.0))
    free = OccupancyGrid(np.zeros((5, 7), np.float32), GridSpec(1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        pa = path_analysis(ideal, free, robot_radius_m=1.5, min_branch_m=0.0)
    assert (pa.traversable_cells, pa.breaching_cells) == (15, 12)
    assert pa.breach_rate == pytest.approx(0.8)
    assert (pa.wall_cells, pa.crossed_wall_cells) == (20, 0)


def test_the_grid_border_bounds_an_all_free_map() -> None:
    # An all-free 21 x 41 grid of 1 m with a robot of radius 0 has the medial axis of its
    # rectangle: 4 diagonal branches to the corners joined by a horizontal ridge (2 junctions,
    # 4 dead ends, 5 edges), where a map without a border had no graph at all.
    g = voronoi_graph(np.ones((21, 41), bool), robot_radius_m=0.0, min_branch_m=0.0)
    assert sorted(g.node_kinds) == ["dead_end"] * 4 + ["junction"] * 2
    assert g.n_edges == 5
    ridge = g.node_cells[[k == "junction" for k in g.node_kinds]]
    assert (ridge[:, 0] == 10).all()  # on the middle row, 11 cells from either long side


def test_map_score_skill_by_hand() -> None:
    # Ideal [1, 0, 0.5, 1]; blank U = 0.5 everywhere: S(I, U) = 0.25 + 0.25 + 0 + 0.25 = 0.75.
    # Generated [1, 0.5, 0.5, 0]: S(I, G) = 0 + 0.25 + 0 + 1 = 1.25, skill 1 - 1.25/0.75 = -2/3.
    spec = GridSpec(1.0)
    ideal = OccupancyGrid([[1.0, 0.0, 0.5, 1.0]], spec)
    gen = OccupancyGrid([[1.0, 0.5, 0.5, 0.0]], spec)
    ms = map_score(ideal, gen, robot_radius_m=0.0)
    assert ms.blank == 0.75 and ms.raw == 1.25
    assert ms.skill == pytest.approx(-2 / 3)


def test_an_empty_generated_graph_is_nan_with_one_warning() -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    blank = OccupancyGrid(np.full(ideal.shape, 0.5, np.float32), ideal.spec)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pa = path_analysis(ideal, blank)
    fp = [w for w in caught if "no Voronoi graph" in str(w.message)]
    assert len(fp) == 1 and issubclass(fp[0].category, MetricWarning)
    assert math.isnan(pa.false_positive_rate) and math.isnan(pa.false_positive_length_rate)
    d = pa.to_dict()
    assert d["false_positive_rate"] is None and d["breach_rate"] is None


def test_cli_json_has_null_and_notes_for_undefined_figures(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    path = tmp_path / "blank.npz"
    OccupancyGrid(np.full(ideal.shape, 0.5, np.float32), ideal.spec).write(path)
    ideal_path = tmp_path / "corridor.npz"
    ideal.write(ideal_path)
    assert main(["score", str(ideal_path), str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["path_analysis"]["false_positive_rate"] is None
    assert d["cross_correlation"] is None
    assert any("no Voronoi graph" in n for n in d["undefined"])
    assert err == ""
    assert main(["score", str(ideal_path), str(path)]) == 0
    out, err = capsys.readouterr()
    assert "rate n/a" in out and "undefined" in out and err == ""


def test_cli_baselines_alone(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    ideal_path = tmp_path / "corridor.npz"
    worlds.ideal_map("corridor", resolution_m=0.1).write(ideal_path)
    assert main(["score", str(ideal_path), "--baselines"]) == 0
    out = capsys.readouterr().out
    for name in BASELINES:
        assert f"  {name} " in out
    assert main(["score", str(ideal_path), "--baselines", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["baselines"]) == set(BASELINES)
    assert d["baselines"]["blank"]["map_score_skill"] == 0.0


def test_cli_score_without_a_map_or_baselines_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as info:
        main(["score", "corridor"])
    assert info.value.code == 2


def test_suite_table_counts_undefined_runs_and_keeps_the_mean_of_the_rest() -> None:
    def row(seed: int, cc: float | None) -> dict:
        metrics = {"cross_correlation": cc, "map_score_normalised": 0.5}
        return {
            "world": "w",
            "paradigm": "p",
            "localisation": "true",
            "status": "ok",
            "seed": seed,
            "metrics_json": json.dumps(metrics),
        }

    # C of 0.2 and 0.4 (mean 0.300, sample std 0.141) and one run with no C.
    text = table([row(0, 0.2), row(1, None), row(2, 0.4)])
    line = text.splitlines()[2]
    assert "0.300 +- 0.141 (1 n/a)" in line
    assert "0.500 +- 0.000" in line
    assert table([row(0, None)]).splitlines()[2].split()[4] == "n/a"


# --- the star (issue: every paradigm failed it with an ideal narrow sonar) ------------------


def _dilated(ideal: OccupancyGrid, cells: int) -> OccupancyGrid:
    from mapbench.metrics.baselines import _grow

    occ = ideal.occupied
    for _ in range(cells):
        occ = _grow(occ)
    d = ideal.data.copy()
    d[occ] = 1.0
    return OccupancyGrid(d, ideal.spec)


@pytest.mark.parametrize("cells", [2, 3])
def test_walls_a_little_too_thick_do_not_fail_the_star(cells: int) -> None:
    # Every pair of the star has an endpoint at one of its 36-degree points, where the
    # clearance grows by sin(18 deg) = 0.31 m per metre along the spur: walls 0.1 m (2 cells)
    # too thick move the reachable end 0.32 m back, beyond the 0.26 m endpoint tolerance in the
    # plane, and failed every pair (FN 1.0) until the tolerance also walks back along the ideal
    # edge (clearance within 0.26 m of the endpoint's). A right-angled corner moves 0.14 m.
    ideal = worlds.ideal_map("star", resolution_m=0.05)
    pa = score(ideal, _dilated(ideal, cells)).path_analysis
    assert pa.failed_pair_count == 0 and pa.pairs == 15


def test_walls_far_too_thick_still_fail() -> None:
    # Walls 0.3 m too thick close the office's 0.9 m doors for a 0.26 m robot: the walk back
    # along the edges does not hide a real blockage.
    ideal = worlds.ideal_map("office", resolution_m=0.05)
    assert score(ideal, _dilated(ideal, 6)).path_analysis.false_negative_rate > 0.5


def test_the_tour_never_brings_a_sonar_nearer_a_wall_than_it_can_hear() -> None:
    # The tour used to drive onto the dead ends of the graph, where the robot's clearance is
    # its radius: at the star's points its sonars were 1-2 cm from the walls, under their 0.1 m
    # minimum range, so they read no echo and every map builder cleared 5 m wedges through the
    # walls (FP 0.55-0.82 and breach 0.40 with a perfect sonar). Now it turns where its sonars
    # are at least their minimum range from every wall: no reading's true axis distance is
    # under it.
    from mapbench.logs.sensorlog import PIONEER_3DX
    from mapbench.sim import simulate

    log = simulate("star", seed=0, rate_hz=2.0)
    assert np.nanmin(log.true_ranges_m) >= PIONEER_3DX.min_range_m


def test_a_perfect_narrow_sonar_maps_the_star_without_breaches() -> None:
    import dataclasses

    from mapbench.builders import build_map
    from mapbench.logs.sensorlog import PIONEER_3DX
    from mapbench.sim import simulate
    from mapbench.sim.simulate import SonarModel

    rig = dataclasses.replace(PIONEER_3DX, beam_width_rad=math.radians(4))
    sonar = SonarModel(
        critical_angle_rad=math.pi / 2, max_bounces=0, noise_base_m=0.0, noise_per_m=0.0
    )
    log = simulate("star", rig=rig, seed=0, sonar=sonar, rate_hz=5.0)
    ideal = worlds.ideal_map("star", resolution_m=0.05)
    r = score(ideal, build_map(log, "log-odds", resolution_m=0.05, pose="true"))
    pa = r.path_analysis
    assert pa.false_negative_rate == 0.0
    assert pa.false_positive_rate == 0.0 and pa.breach_rate == 0.0
