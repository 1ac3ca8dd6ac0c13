"""The ideal analysed once (mapbench.metrics.prepare): every figure of score(prepared, generated)
equals the one the metric families give computed from the ideal map directly, and the file a
suite caches it in is checked before it is trusted."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mapbench import GridSpec, OccupancyGrid, read_map, worlds
from mapbench.distort import distort
from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.kernels import voronoi_graph
from mapbench.metrics import (
    IdealAnalysis,
    MetricWarning,
    baselines,
    cross_correlation,
    map_score,
    occupied_map_score,
    path_analysis,
    prepare,
    reachable_space,
    score,
    trivial_maps,
    worst_map,
)
from mapbench.metrics.prepared import analysis_key, read_analysis, write_analysis


def reference(ideal: OccupancyGrid, gen: OccupancyGrid, **s: object) -> dict[str, object]:
    """Every figure from the metric functions on the ideal map itself (what score computed
    before the analysis existed): R, W and the ideal graph recomputed, no path length kept."""
    radius = s.get("robot_radius_m", 0.26)
    reach = reachable_space(ideal, robot_radius_m=radius)
    worst = worst_map(ideal, detect_range_m=s.get("detect_range_m", 5.0), reachable=reach)
    graph = voronoi_graph(ideal, robot_radius_m=radius, min_branch_m=s.get("min_branch_m", 0.5))
    pa = path_analysis(
        ideal,
        gen,
        robot_radius_m=radius,
        min_branch_m=s.get("min_branch_m", 0.5),
        reachable=reach,
        ideal_graph=graph,
    )
    return {
        "cross_correlation": cross_correlation(ideal, gen),
        "map_score": map_score(ideal, gen, reachable=reach, worst=worst).to_dict(),
        "occupied_map_score": occupied_map_score(
            ideal, gen, reachable=reach, worst=worst
        ).to_dict(),
        "path_analysis": pa.to_dict(),
        "ratios": pa.path_length_ratios.tolist(),
        "failed": pa.failed_pairs.tolist(),
        "endpoints": pa.endpoints.tolist(),
        "colliding": pa.colliding_edges,
        "gen_graph": pa.generated_graph.to_dict(),
        "ideal_graph": pa.ideal_graph.to_dict(),
    }


def figures(r: object) -> dict[str, object]:
    """The same figures from a ScoreResult."""
    pa = r.path_analysis  # type: ignore[attr-defined]
    return {
        "cross_correlation": r.cross_correlation,  # type: ignore[attr-defined]
        "map_score": r.map_score.to_dict(),  # type: ignore[attr-defined]
        "occupied_map_score": r.occupied_map_score.to_dict(),  # type: ignore[attr-defined]
        "path_analysis": pa.to_dict(),
        "ratios": pa.path_length_ratios.tolist(),
        "failed": pa.failed_pairs.tolist(),
        "endpoints": pa.endpoints.tolist(),
        "colliding": pa.colliding_edges,
        "gen_graph": pa.generated_graph.to_dict(),
        "ideal_graph": pa.ideal_graph.to_dict(),
    }


def same(a: dict[str, object], b: dict[str, object]) -> None:
    """Equal, NaN equal to NaN (np.testing compares nested lists and dicts that way)."""
    np.testing.assert_equal(a, b)


def generated_maps(ideal: OccupancyGrid) -> dict[str, OccupancyGrid]:
    maps = dict(trivial_maps(ideal))
    maps["ideal"] = ideal
    for kind, severity in (("salt_and_pepper", 0.2), ("shift", 0.3)):
        maps[kind] = distort(ideal, kind, severity, seed=3)
    return maps


@pytest.mark.parametrize("world", worlds.names())
def test_prepared_equals_the_cold_path_on_every_builtin_world(world: str) -> None:
    ideal = worlds.ideal_map(world, resolution_m=0.1)
    before = ideal.data.copy()
    prepared = prepare(ideal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        for name, gen in generated_maps(ideal).items():
            want = reference(ideal, gen)
            same(figures(score(prepared, gen)), want)
            same(figures(score(ideal, gen)), want), name
    np.testing.assert_array_equal(ideal.data, before)  # the ideal map is not modified


def test_settings_come_from_the_analysis_and_a_different_one_is_refused() -> None:
    ideal = worlds.ideal_map("loop", resolution_m=0.1)
    prepared = prepare(ideal, robot_radius_m=0.2, detect_range_m=3.0, min_branch_m=0.3)
    gen = distort(ideal, "salt_and_pepper", 0.1, seed=1)
    r = score(prepared, gen)
    assert r.settings["robot_radius_m"] == 0.2 and r.settings["detect_range_m"] == 3.0
    assert r.settings["endpoint_tolerance_m"] == 0.2
    same(
        figures(r), reference(ideal, gen, robot_radius_m=0.2, detect_range_m=3.0, min_branch_m=0.3)
    )
    # The same value given again is fine; another one is refused, naming the setting.
    assert score(prepared, gen, robot_radius_m=0.2).to_dict() == r.to_dict()
    with pytest.raises(InvalidInputError, match=r"robot_radius_m=0\.2.*robot_radius_m=0\.26"):
        score(prepared, gen, robot_radius_m=0.26)
    with pytest.raises(InvalidInputError, match="start"):
        score(prepared, gen, start=(1.0, 1.0))
    # The settings of the generated side may differ between scores of one analysis.
    u = score(prepared, gen, unknown_traversable=True, known_only=True)
    assert u.settings["unknown_traversable"] and u.settings["known_only"]
    assert u.cross_correlation == cross_correlation(ideal, gen, known_only=True)


def test_a_start_is_kept_and_checked() -> None:
    ideal = worlds.ideal_map("office", resolution_m=0.1)
    reach = reachable_space(ideal)
    x, y = ideal.spec.cell_to_world(*reach.start_cell)
    prepared = prepare(ideal, start=(x, y))
    assert prepared.settings["start"] == [x, y]
    assert score(prepared, ideal).to_dict() == score(ideal, ideal, start=(x, y)).to_dict()
    with pytest.raises(MapbenchError, match="outside"):
        prepare(ideal, start=(-100.0, -100.0))


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(8, 40),
    st.integers(8, 40),
    st.floats(0.0, 0.4),
    st.floats(0.0, 0.5),
)
def test_prepared_equals_the_cold_path_on_random_grids(
    seed: int, rows: int, cols: int, p_wall: float, p_flip: float
) -> None:
    rng = np.random.default_rng(seed)
    ideal_data = np.where(rng.random((rows, cols)) < p_wall, 1.0, 0.0).astype(np.float32)
    ideal_data[rng.random((rows, cols)) < 0.05] = 0.5
    ideal = OccupancyGrid(ideal_data, GridSpec(0.1, rows=rows, cols=cols))
    flip = rng.random((rows, cols)) < p_flip
    gen = OccupancyGrid(
        np.where(flip, rng.random((rows, cols)), ideal_data).astype(np.float32), ideal.spec
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        try:
            want = reference(ideal, gen, robot_radius_m=0.1)
        except MapbenchError as e:  # nothing reachable: prepare says the same
            with pytest.raises(type(e), match=r"reachable|clearance"):
                prepare(ideal, robot_radius_m=0.1)
            return
        prepared = prepare(ideal, robot_radius_m=0.1, max_path_sources=int(seed % 3))
        same(figures(score(prepared, gen)), want)
        same(figures(score(ideal, gen, robot_radius_m=0.1)), want)


@pytest.mark.shared_data
def test_prepared_equals_the_cold_path_on_a_real_map(shared_data) -> None:  # type: ignore[no-untyped-def]
    ideal = read_map(shared_data / "maps" / "stage-cave.yaml")
    prepared = prepare(ideal)
    for kind, severity in (("salt_and_pepper", 0.2), ("blur", 0.5)):
        gen = distort(ideal, kind, severity, seed=2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MetricWarning)
            want = reference(ideal, gen)
            same(figures(score(prepared, gen)), want)
            same(figures(score(ideal, gen)), want)


def test_baselines_take_an_analysis() -> None:
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    a = baselines(ideal)
    b = baselines(prepare(ideal))
    assert list(a) == list(b)
    for name in a:
        same(a[name].to_dict(), b[name].to_dict())


# The file.


@pytest.fixture(scope="module")
def office() -> tuple[OccupancyGrid, IdealAnalysis]:
    ideal = worlds.ideal_map("office", resolution_m=0.1)
    return ideal, prepare(ideal)


def test_an_analysis_read_back_scores_the_same(office, tmp_path) -> None:  # type: ignore[no-untyped-def]
    ideal, prepared = office
    path = tmp_path / "a.npz"
    write_analysis(prepared, path)
    back = read_analysis(path, ideal, prepared.settings)
    assert back.paths.distances and set(back.paths.distances) == set(prepared.paths.distances)
    for gen in generated_maps(ideal).values():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MetricWarning)
            same(figures(score(back, gen)), figures(score(prepared, gen)))
    np.testing.assert_array_equal(back.reachable.mask, prepared.reachable.mask)
    np.testing.assert_array_equal(back.ideal_graph.skeleton, prepared.ideal_graph.skeleton)
    np.testing.assert_array_equal(back.worst_map().data, prepared.worst_map().data)


def test_a_mismatched_analysis_file_is_refused(office, tmp_path) -> None:  # type: ignore[no-untyped-def]
    ideal, prepared = office
    path = tmp_path / "a.npz"
    write_analysis(prepared, path)
    other = {**prepared.settings, "robot_radius_m": 0.3}
    with pytest.raises(FileFormatError, match="other settings"):
        read_analysis(path, ideal, other)
    moved = OccupancyGrid(ideal.data, GridSpec(0.1, 1.0, 0.0, 0.0, *ideal.shape))
    with pytest.raises(FileFormatError, match="another ideal map"):
        read_analysis(path, moved, prepared.settings)
    data = ideal.data.copy()
    data[0, 0] = 0.5 if data[0, 0] != 0.5 else 1.0
    with pytest.raises(FileFormatError, match="another ideal map"):
        read_analysis(path, OccupancyGrid(data, ideal.spec), prepared.settings)
    assert analysis_key(prepared.settings) != analysis_key(other)
    assert analysis_key(prepared.settings) == analysis_key(dict(prepared.settings))


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_corrupt_analysis_file_is_refused(office, tmp_path, damage: str) -> None:  # type: ignore[no-untyped-def]
    ideal, prepared = office
    path = tmp_path / "a.npz"
    write_analysis(prepared, path)
    raw = bytearray(path.read_bytes())
    if damage == "truncate":
        raw = raw[: len(raw) // 2]
    elif damage == "flip":
        raw[len(raw) // 3] ^= 0xFF
    elif damage == "garbage":
        raw = bytearray(b"not a zip file at all" * 10)
    else:
        raw = bytearray()
    path.write_bytes(bytes(raw))
    with pytest.raises(FileFormatError, match=str(path.name)):
        read_analysis(path, ideal, prepared.settings)


def test_an_array_that_does_not_match_its_digest_is_refused(office, tmp_path) -> None:  # type: ignore[no-untyped-def]
    # A well-formed archive whose arrays were changed after the digest was taken (a zip
    # member's CRC would not catch a rewrite like this one).
    import json

    ideal, prepared = office
    path = tmp_path / "a.npz"
    write_analysis(prepared, path)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["components"] = arrays["components"] + 1
    np.savez(path, **arrays)
    with pytest.raises(FileFormatError, match="SHA-256"):
        read_analysis(path, ideal, prepared.settings)
    header = json.loads(str(arrays["header"][()]))
    header["format"] = 999
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
    with pytest.raises(FileFormatError, match="format"):
        read_analysis(path, ideal, prepared.settings)
