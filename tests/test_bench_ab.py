"""``benchmarks.ab``, the in-process comparison of two builds of the kernels: both builds load
side by side as modules of their own, run in turns, and their maps are compared."""

from __future__ import annotations

from pathlib import Path

import pytest
from benchmarks import ab

from mapbench import _core


def test_two_copies_of_a_build_load_apart_and_make_the_same_maps(tmp_path: Path) -> None:
    so = Path(_core.__file__)
    a = ab.load_core(so, tmp_path, "a")
    b = ab.load_core(so, tmp_path, "b")
    assert a is not b and a.GridBuilder is not b.GridBuilder
    for name in ("moravec-elfes", "laser"):
        got = ab.compare(ab.workload(name, 20.0, laser_s=5.0), a, b, rounds=2)
        assert got["same"] and got["cells"] == 0 and got["max_diff"] == 0.0, name
        assert got["best_a"] > 0 and got["best_b"] > 0
        assert got["low"] <= got["median"] <= got["high"]
    text = ab.report({"laser": got}, ("A.so", "B.so"), (0.5, 0.5, 0.5))
    assert "| laser |" in text and "identical" in text


def test_a_missing_build_or_workload_is_said(tmp_path: Path) -> None:
    so = Path(_core.__file__)
    with pytest.raises(SystemExit):
        ab.main([str(tmp_path / "none.so"), str(so)])
    with pytest.raises(SystemExit):
        ab.main([str(so), str(so), "--workloads", "konolige,nonsense"])


def test_differing_maps_are_counted() -> None:
    # Two fake builds: B's map differs from A's in two cells, by 0.25 at most.
    from types import SimpleNamespace

    import numpy as np

    a = SimpleNamespace(map=np.full((3, 3), 0.5))
    b = SimpleNamespace(map=np.full((3, 3), 0.5))
    b.map[0, 0], b.map[2, 1] = 0.75, 0.4
    times = iter([1.0, 2.0, 2.0, 1.0])  # A then B, then B then A: ratios 0.5, 0.5
    got = ab.compare(lambda core: (next(times), core.map), a, b, rounds=2)  # type: ignore[arg-type]
    assert not got["same"] and got["cells"] == 2 and got["max_diff"] == 0.25
    assert got["median"] == 0.5 and got["best_a"] == 1.0 and got["best_b"] == 2.0
    assert "differ: 2 cells, up to 0.25" in ab.report({"x": got}, ("A", "B"), (0.0, 0.0, 0.0))


def test_the_grid_kernels_swap_their_module(tmp_path: Path) -> None:
    # The distance transform and the Voronoi graph through mapbench.kernels with its _core
    # swapped for the call, on the benchmarks' map (whose harness needs the bench peers).
    pytest.importorskip("skimage", reason="benchmarks' map harness needs pip install -e '.[bench]'")
    pytest.importorskip("cv2", reason="benchmarks' map harness needs pip install -e '.[bench]'")
    from mapbench import kernels

    so = Path(_core.__file__)
    a = ab.load_core(so, tmp_path, "a")
    b = ab.load_core(so, tmp_path, "b")
    for name in ("edt", "voronoi"):
        got = ab.compare(ab.workload(name, 0.0, side=256), a, b, rounds=2)
        assert got["same"] and got["cells"] == 0, name
    assert kernels._core is _core  # put back
