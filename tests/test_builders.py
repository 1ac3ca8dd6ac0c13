"""Map builders: the plugin protocol and loading of user classes, presets and their parameters,
linear feature prediction on simulated logs, and whole maps built from simulated and real logs.

The floors asserted on simulated logs were measured with the seeds used here (and a couple of
others) and set a little below the worst of them; they are quoted beside each assertion.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mapbench import worlds
from mapbench.builders import (
    Lfp,
    LfpFilter,
    LfpParams,
    MapBuilder,
    Preprocess,
    build_map,
    check_occupancy,
    grid_for,
    load_class,
    make,
    names,
    paradigm_table,
    paradigms,
    parse_params,
)
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import GridSpec, OccupancyGrid
from mapbench.kernels import distance_transform
from mapbench.logs import (
    PIONEER_3DX,
    ReadingKind,
    SensorLog,
    SensorRig,
    Transducer,
    read_radish,
    read_udacity_sonar,
)
from mapbench.mapfiles import read_map
from mapbench.metrics import score
from mapbench.sim import SonarModel, simulate


class MyBuilder:
    """A user builder: per cell, echo endpoints are hits and points along the beam axis before
    them misses (no-echo readings count nothing); p = hits / (hits + misses), 0.5 unseen."""

    def __init__(self, grid, rig, *, step_cells=0.5):  # type: ignore[no-untyped-def]
        self.grid, self.rig, self.step = grid, rig, step_cells * grid.resolution_m
        self.hits = np.zeros(grid.shape)
        self.seen = np.zeros(grid.shape)

    def _mark(self, counts, x, y):  # type: ignore[no-untyped-def]
        rows, cols = self.grid.world_to_cell(x, y)
        inside = self.grid.contains(rows, cols)
        np.add.at(counts, (rows[inside], cols[inside]), 1.0)

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        x, y, th = pose
        m = self.rig.poses()
        sx = x + math.cos(th) * m[:, 0] - math.sin(th) * m[:, 1]
        sy = y + math.sin(th) * m[:, 0] + math.cos(th) * m[:, 1]
        dx, dy = np.cos(th + m[:, 2]), np.sin(th + m[:, 2])
        echo = ranges_m < self.rig.max_range_m
        for i in np.flatnonzero(echo):
            d = np.arange(0.0, ranges_m[i] - self.grid.resolution_m, self.step)
            self._mark(self.seen, sx[i] + d * dx[i], sy[i] + d * dy[i])
        ends = (sx + ranges_m * dx)[echo], (sy + ranges_m * dy)[echo]
        self._mark(self.hits, *ends)
        self._mark(self.seen, *ends)

    def occupancy(self):  # type: ignore[no-untyped-def]
        p = np.divide(self.hits, self.seen, out=np.full(self.grid.shape, 0.5), where=self.seen > 0)
        return p.astype(np.float32)


class NotABuilder:
    def occupancy(self) -> np.ndarray:
        return np.zeros((1, 1), np.float32)


class BadOutput(MyBuilder):
    def occupancy(self):  # type: ignore[no-untyped-def]
        out = super().occupancy()
        out[0, 0] = np.nan
        return out


NOT_A_CLASS = 3

SPEC = GridSpec(0.1, rows=4, cols=5)

#: Floors of (occupied cells near walls, free cells inside the world that are ideal free) on
#: the corridor, seed 3, 60 s; measured 0.52 / 0.79, 0.69 / 0.80, 0.59 / 0.80, 0.60 / 0.81,
#: 0.80 / 0.82, 0.74 / 0.79, 0.74 / 0.80 in this order, with Konolige's evidence shared over
#: the arc, Matthies-Elfes's band behind the surface and the tour turning short of dead ends.
#: (With the tour driving into the corridor's end corners, whose corner reflections it heard
#: from up close, the Elfes presets and konolige had 0.94-0.99 near walls in this first
#: minute.) A sanity floor on one minute of one tour, not a measure of the paradigms.
CORRIDOR_FLOORS = {
    "konolige": (0.45, 0.75),
    "konolige+lfp": (0.6, 0.75),
    "log-odds": (0.5, 0.75),
    "matthies-elfes": (0.55, 0.75),
    "matthies-elfes+lfp": (0.7, 0.75),
    "moravec-elfes": (0.65, 0.75),
    "moravec-elfes+lfp": (0.65, 0.75),
}

#: Share of occupied cells in maps of the real logs (measured 0.014, 0.056, 0.022 for the
#: Udacity log, 0.024 for the Intel log): a sanity band, neither empty nor mostly walls.
REAL_OCCUPIED_BAND = (0.005, 0.15)


@pytest.fixture(scope="module")
def corridor_log() -> SensorLog:
    return simulate("corridor", seed=3, duration_s=60)


@pytest.fixture(scope="module")
def corridor_ideal() -> OccupancyGrid:
    return worlds.ideal_map("corridor")


def wall_and_free_shares(grid: OccupancyGrid, ideal: OccupancyGrid) -> tuple[float, float]:
    """Share of the map's occupied cells within 0.15 m of an ideal wall, and share of its free
    cells inside the world (where the ideal map is known) that are ideal free.

    Outside the world the ideal map is unknown; sonar cones of no-echo readings (48 % of the
    corridor's readings: walls met obliquely) clear space there, beyond the walls, in every
    paradigm, which the first share of free cells printed (all free cells) shows."""
    assert grid.spec == ideal.spec
    near_wall = distance_transform(ideal.occupied, resolution_m=ideal.resolution_m) <= 0.15
    occupied, free = grid.occupied, grid.free
    print(f"free cells that are ideal free, all: {float(ideal.free[free].mean()):.3f}")
    inside = free & ~ideal.unknown_cells
    return float(near_wall[occupied].mean()), float(ideal.free[inside].mean())


# --- protocol and loading ---------------------------------------------------------------------


def test_user_class_follows_the_protocol() -> None:
    assert isinstance(MyBuilder(SPEC, PIONEER_3DX), MapBuilder)
    assert not isinstance(NotABuilder(), MapBuilder)


def test_load_class_finds_a_class_of_the_test_module() -> None:
    assert load_class("test_builders:MyBuilder").__name__ == "MyBuilder"


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("no_such_module_here:X", "cannot import module 'no_such_module_here'"),
        ("test_builders:Missing", "has no attribute 'Missing'"),
        ("test_builders:NOT_A_CLASS", "is not a class"),
        ("test_builders:NotABuilder", r"no integrate\(pose, ranges_m\) method"),
    ],
)
def test_load_class_errors_name_the_problem(name: str, message: str) -> None:
    with pytest.raises(MapbenchError, match=message):
        load_class(name)


@pytest.mark.parametrize("name", ["MyBuilder", "test_builders:", ":MyBuilder"])
def test_load_class_needs_module_and_class(name: str) -> None:
    with pytest.raises(InvalidInputError, match="'module:Class'"):
        load_class(name)


def test_load_class_from_a_file_on_the_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "my_plugin_mod.py").write_text(
        "import numpy as np\n"
        "class Flat:\n"
        "    def __init__(self, grid, rig, value=0.25):\n"
        "        self.out = np.full(grid.shape, value, np.float32)\n"
        "    def integrate(self, pose, ranges_m):\n"
        "        pass\n"
        "    def occupancy(self):\n"
        "        return self.out\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    builder = make("my_plugin_mod:Flat", SPEC, PIONEER_3DX, value=0.75)
    assert np.all(builder.occupancy() == 0.75)


def test_check_occupancy_converts_and_rejects() -> None:
    out = check_occupancy(np.ones(SPEC.shape, np.int64), SPEC, "b")
    assert out.dtype == np.float32 and out.flags.c_contiguous
    bad = {
        "has shape": np.zeros((5, 4)),
        "non-finite": np.full(SPEC.shape, np.inf),
        "probabilities lie in": np.full(SPEC.shape, -0.5),
        "must hold numbers": np.zeros(SPEC.shape, bool),
    }
    for message, array in bad.items():
        with pytest.raises(InvalidInputError, match=f"map builder 'b'.*{message}"):
            check_occupancy(array, SPEC, "b")


# --- presets, make, parameters ----------------------------------------------------------------


def test_preset_names() -> None:
    base = ["konolige", "matthies-elfes", "moravec-elfes"]
    assert names() == sorted([*base, *(f"{b}+lfp" for b in base), "log-odds"])


def test_make_unknown_name_lists_the_presets() -> None:
    with pytest.raises(InvalidInputError, match=r"unknown paradigm 'elfes'; known: konolige, "):
        make("elfes", SPEC, PIONEER_3DX)


def test_sonar_paradigms_refuse_a_laser_rig() -> None:
    laser = SensorRig("fan", "laser", (Transducer(0.0, 0.0, 0.0),), 0.0, 0.0, 30.0)
    for name in ("moravec-elfes", "konolige+lfp", "matthies-elfes"):
        with pytest.raises(InvalidInputError, match="does not model laser sensors"):
            make(name, SPEC, laser)


def test_make_user_class_with_bad_parameters() -> None:
    with pytest.raises(InvalidInputError, match="cannot make 'test_builders:MyBuilder'"):
        make("test_builders:MyBuilder", SPEC, PIONEER_3DX, nonsense=1)


def test_paradigms_list_sources_and_lfp_parameters() -> None:
    listed = paradigms()
    assert [p["name"] for p in listed] == names()
    for p in listed:
        assert p["description"] and p["source"]
        lfp = "critical_angle_rad" in p["parameters"]
        assert lfp == p["name"].endswith("+lfp")
        if lfp:
            assert "O'Sullivan" in p["source"]
            assert p["parameters"]["critical_angle_rad"] == pytest.approx(math.radians(22.5))
    table = paradigm_table()
    for name in names():
        assert f"\n{name}\n" in f"\n{table}\n"


def test_parse_params_values() -> None:
    got = parse_params(["a=1", "b=-2.5e-1", "c=true", "d=False", "e=clip", " f = 3 "])
    assert got == {"a": 1, "b": -0.25, "c": True, "d": False, "e": "clip", "f": 3}
    assert isinstance(got["a"], int) and parse_params([]) == {}


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["a"], "'a' must be key=value"),
        (["=1"], "'=1': '' is not a parameter name"),
        (["a b=1"], "is not a parameter name"),
        (["a="], "'a=' has no value"),
        (["a=1", "a=2"], "'a' is given twice"),
        (["a=nan"], "'a=nan': the value must be finite"),
    ],
)
def test_parse_params_errors_name_the_item(items: list[str], message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        parse_params(items)


# --- linear feature prediction ----------------------------------------------------------------


def specular_detection(seed: int, **params: object) -> tuple[float, float]:
    """Precision and recall of LFP's specular flags on echo readings against the simulator's
    MULTIPATH readings (no-echo readings, flagged or not, are left out), on 120 s in the star
    world with the true poses."""
    log = simulate("star", seed=seed, duration_s=120)
    lfp = LfpFilter(log.rig, **params)
    flagged = np.zeros(log.ranges_m.shape, bool)
    for k in range(log.steps):
        _, keep = lfp.filter(tuple(log.true_poses[k]), log.ranges_m[k])
        flagged[k] = ~keep
    echo = ~log.no_echo
    multipath = (log.kinds == ReadingKind.MULTIPATH) & echo
    hits = int((flagged & multipath).sum())
    return hits / max(int((flagged & echo).sum()), 1), hits / int(multipath.sum())


@pytest.mark.parametrize("seed", [1, 2])
def test_lfp_detects_specular_readings(seed: int) -> None:
    precision, recall = specular_detection(seed)
    print(f"lfp on star seed {seed}: precision {precision:.3f} recall {recall:.3f}")
    # Measured with the defaults: seed 1 0.904 / 0.350, seed 2 0.854 / 0.286
    # (seeds 3 and 4: 0.847 / 0.247, 0.912 / 0.339).
    assert precision >= 0.80
    assert recall >= 0.25


def wall_rig_steps() -> list[tuple[tuple[float, float, float], np.ndarray]]:
    """A robot driving along a wall 1 m to its left (y = 1), front sonars seeing open space."""
    m = PIONEER_3DX.poses()
    steps = []
    for x in np.arange(0.0, 3.0, 0.1):
        ranges = np.full(PIONEER_3DX.n, PIONEER_3DX.max_range_m)
        for i, (_, ty, yaw) in enumerate(m):
            if math.sin(yaw) > 0.3:  # beams towards the wall
                ranges[i] = (1.0 - ty) / math.sin(yaw)
        steps.append(((float(x), 0.0, 0.0), ranges))
    return steps


def test_lfp_fits_the_wall_and_flags_a_long_oblique_reading() -> None:
    lfp = LfpFilter(PIONEER_3DX, refit_every_s=0.1)
    for pose, ranges in wall_rig_steps():
        lfp.filter(pose, ranges)
    (_, y0), (_, y1) = lfp.segments[0]
    assert y0 == pytest.approx(1.0, abs=0.02) and y1 == pytest.approx(1.0, abs=0.02)
    # Transducer 1 looks 50 degrees left: 40 degrees of incidence on the wall, beyond 22.5.
    ranges = wall_rig_steps()[-1][1].copy()
    ranges[1] = 3.0
    before = ranges.copy()
    out, keep = lfp.filter((3.0, 0.0, 0.0), ranges)
    assert np.array_equal(ranges, before)  # the input is not modified
    assert keep.tolist() == [i != 1 for i in range(16)]
    assert np.isnan(out[1])  # discarded: no reading, not a no-echo one
    assert lfp.last is not None
    assert lfp.last.predicted_m[1] == pytest.approx(
        (1.0 - 0.119) / math.sin(math.radians(50)), abs=0.05
    )
    assert lfp.last.incidence_rad[1] == pytest.approx(math.radians(40), abs=0.03)


def test_lfp_clip_replaces_a_specular_reading_by_the_prediction() -> None:
    lfp = LfpFilter(PIONEER_3DX, refit_every_s=0.1, action="clip")
    for pose, ranges in wall_rig_steps():
        lfp.filter(pose, ranges)
    ranges = wall_rig_steps()[-1][1].copy()
    ranges[1] = 3.0
    out, keep = lfp.filter((3.0, 0.0, 0.0), ranges)
    assert not keep[1] and out[1] == pytest.approx(lfp.last.predicted_m[1])


def test_lfp_confidence_from_residual_and_incidence() -> None:
    """Transducer 1 at 40 degrees of incidence (past the critical angle 22.5 by more than the
    5-degree margin: s = 1), reading 3 m where the wall is predicted at r_pred: agreement
    exp(-(3 - r_pred)^2 / (2 0.15^2)) = 0 to 1e-30, confidence 1 - (1 - 0) 1 = 0. A reading
    0.1 m longer than predicted: agreement exp(-0.5 (0.1 / 0.15)^2) = 0.800737, confidence
    0.800737. Shorter than predicted, or the head-on transducer 0 (incidence 0 on the wall: s
    = 0): confidence 1. With the critical angle at 40 degrees (s = smoothstep(35, 45, 40) =
    0.5), the 0.1-m-long reading: 1 - 0.199263 x 0.5 = 0.900368."""
    lfp = LfpFilter(PIONEER_3DX, refit_every_s=0.1)
    for pose, ranges in wall_rig_steps():
        lfp.filter(pose, ranges)
    base = wall_rig_steps()[-1][1].copy()
    lfp.filter((3.0, 0.0, 0.0), base)
    assert lfp.last is not None
    predicted = lfp.last.predicted_m[1]
    cases = [(3.0, 0.0), (predicted + 0.1, 0.800737), (predicted - 0.1, 1.0)]
    for r1, want in cases:
        ranges = base.copy()
        ranges[1] = r1
        lfp.filter((3.0, 0.0, 0.0), ranges)
        assert lfp.last.confidence[1] == pytest.approx(want, abs=1e-6)
        assert lfp.last.confidence[0] == 1.0
    assert lfp.last.agreement[1] == pytest.approx(math.exp(-0.5 * (0.1 / 0.15) ** 2), abs=1e-6)
    wide = LfpFilter(PIONEER_3DX, refit_every_s=0.1, critical_angle_rad=lfp.last.incidence_rad[1])
    for pose, ranges in wall_rig_steps():
        wide.filter(pose, ranges)
    ranges = base.copy()
    ranges[1] = predicted + 0.1
    wide.filter((3.0, 0.0, 0.0), ranges)
    assert wide.last is not None
    assert wide.last.confidence[1] == pytest.approx(1 - (1 - 0.800737) * 0.5, abs=1e-5)


def test_lfp_weaken_gives_the_builder_the_confidences() -> None:
    """With action="weaken" no reading is discarded: the builder integrates each with its
    confidence as weight, which for the built-in kernels is integrate_weighted."""
    spec = GridSpec(0.05, -1.0, -1.0, rows=120, cols=120)
    calls: list[tuple[np.ndarray, np.ndarray]] = []

    class Recorder(MyBuilder):
        def integrate_weighted(self, pose, ranges_m, weights):  # type: ignore[no-untyped-def]
            calls.append((np.array(ranges_m), np.array(weights)))

    lfp = Lfp(Recorder(spec, PIONEER_3DX), PIONEER_3DX, refit_every_s=0.1, action="weaken")
    steps = wall_rig_steps()
    for pose, ranges in steps:
        lfp.integrate(pose, ranges)
    ranges = steps[-1][1].copy()
    ranges[1] = 3.0
    lfp.integrate((3.0, 0.0, 0.0), ranges)
    got_ranges, weights = calls[-1]
    np.testing.assert_array_equal(got_ranges, ranges)
    assert lfp.filter.last is not None
    np.testing.assert_array_equal(weights, lfp.filter.last.confidence)
    assert weights[1] == pytest.approx(0.0, abs=1e-9) and weights[0] == 1.0
    with pytest.raises(InvalidInputError, match="integrate_weighted"):
        Lfp(MyBuilder(spec, PIONEER_3DX), PIONEER_3DX, action="weaken")
    grid = build_map(
        simulate("corridor", seed=3, duration_s=10),
        "konolige+lfp",
        resolution_m=0.1,
        params={"action": "weaken"},
    )
    assert (grid.data > 0.5).any() and (grid.data < 0.5).any()


@pytest.mark.parametrize("action", ["discard", "clip", "weaken"])
@pytest.mark.parametrize("paradigm", ["moravec-elfes+lfp", "konolige+lfp"])
def test_lfp_in_blocks_gives_the_step_by_step_map(paradigm: str, action: str) -> None:
    # Lfp.integrate_steps filters step by step and hands the kernel whole blocks (what
    # build_map does): the map of one Lfp.integrate per step, to the bit, and the same count of
    # readings judged specular; the inputs are not modified. A wrapped builder without
    # integrate_steps is fed step by step.
    log = simulate("office", seed=2, duration_s=40)
    spec = GridSpec(0.05, -1.0, -1.0, rows=300, cols=360)
    poses = np.asarray(log.true_poses, np.float64)
    ranges = np.asarray(log.ranges_m, np.float64)
    kept = (poses.copy(), ranges.copy())
    params = {"action": action, "step_s": 0.1}
    one, blocks = make(paradigm, spec, log.rig, **params), make(paradigm, spec, log.rig, **params)
    assert isinstance(one, Lfp) and isinstance(blocks, Lfp)
    for (x, y, th), r in zip(poses.tolist(), ranges, strict=True):
        one.integrate((x, y, th), r)
    for k in range(0, len(poses), 37):
        blocks.integrate_steps(poses[k : k + 37], ranges[k : k + 37])
    np.testing.assert_array_equal(blocks.occupancy(), one.occupancy())
    assert blocks.discarded == one.discarded > 0  # some readings were judged specular
    np.testing.assert_array_equal(poses, kept[0])
    np.testing.assert_array_equal(ranges, kept[1])
    if action != "weaken":
        calls: list[int] = []

        class Stepper(MyBuilder):
            def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
                calls.append(len(ranges_m))

        Lfp(Stepper(spec, log.rig), log.rig, **params).integrate_steps(poses[:10], ranges[:10])
        assert calls == [log.rig.n] * 10
    with pytest.raises(InvalidInputError, match="expected"):
        blocks.integrate_steps(poses[:3], ranges[:2])


def test_lfp_is_deterministic() -> None:
    log = simulate("star", seed=5, duration_s=20)
    outs = []
    for _ in range(2):
        lfp = LfpFilter(log.rig, seed=9)
        outs.append(
            np.array(
                [lfp.filter(p, r)[0] for p, r in zip(log.true_poses, log.ranges_m, strict=True)]
            )
        )
    assert np.array_equal(outs[0], outs[1], equal_nan=True)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"window": 3}, "unknown parameter.*window"),
        ({"action": "drop"}, "action must be"),
        ({"critical_angle_rad": 2.0}, "critical_angle_rad must lie in"),
        ({"min_inliers": 1}, "min_inliers must be an integer >= 2"),
        ({"inlier_m": 0.0}, "inlier_m must be a number > 0"),
        ({"step_s": 0.0}, "step_s must be a number > 0"),
        ({"window_s": -1.0}, "window_s must be a number > 0"),
        ({"window_steps": 100}, "unknown parameter.*window_steps"),
    ],
)
def test_lfp_parameters_are_checked(params: dict[str, object], message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        LfpParams.from_dict(params)


def test_lfp_durations_become_step_counts() -> None:
    # 10 s of window at 10 Hz is 100 steps, at 2 Hz 20; a refit every 0.5 s at 2 Hz is every
    # step (0.25 rounds to 0, and at least one step is taken).
    p = LfpParams(step_s=0.1)
    assert (p.steps(p.window_s), p.steps(p.consistency_s), p.steps(p.refit_every_s)) == (100, 10, 5)
    p = LfpParams(step_s=0.5)
    assert (p.steps(p.window_s), p.steps(p.consistency_s), p.steps(p.refit_every_s)) == (20, 2, 1)
    assert LfpParams(step_s=4.0).steps(1.0) == 1


def test_build_map_gives_lfp_the_logs_step_period(monkeypatch: pytest.MonkeyPatch) -> None:
    # The +lfp presets get step_s = the log's median step period unless it is given.
    from mapbench.builders import lfp as lfp_module
    from mapbench.sim import simulate

    seen: list[float] = []
    original = lfp_module.LfpFilter.__init__

    def spy(self: LfpFilter, rig: SensorRig, **params: object) -> None:
        original(self, rig, **params)
        seen.append(self.params.step_s)

    monkeypatch.setattr(lfp_module.LfpFilter, "__init__", spy)
    log = simulate("corridor", seed=0, duration_s=4.0, rate_hz=4.0)
    build_map(log, "moravec-elfes+lfp", resolution_m=0.1)
    build_map(log, "moravec-elfes+lfp", resolution_m=0.1, params={"step_s": 0.3})
    build_map(log, "moravec-elfes", resolution_m=0.1)  # no filter, no step_s
    assert seen == [pytest.approx(0.25), 0.3]


def test_lfp_wrapper_filters_before_integrating() -> None:
    spec = GridSpec(0.05, -1.0, -1.0, rows=60, cols=100)
    inner = MyBuilder(spec, PIONEER_3DX)
    wrapped = Lfp(inner, PIONEER_3DX, refit_every_s=0.1)
    assert isinstance(wrapped, MapBuilder)
    for pose, ranges in wall_rig_steps():
        wrapped.integrate(pose, ranges)
    ranges = wall_rig_steps()[-1][1].copy()
    ranges[1] = 3.0
    wrapped.integrate((3.0, 0.0, 0.0), ranges)
    assert wrapped.discarded == 1
    assert wrapped.occupancy() is not None and inner.hits.sum() > 0


# --- building maps ----------------------------------------------------------------------------


def test_grid_covers_the_readings_on_resolution_multiples(corridor_log: SensorLog) -> None:
    spec = grid_for(corridor_log, np.asarray(corridor_log.true_poses), 0.05)
    assert spec.origin_yaw_rad == 0.0
    for origin in (spec.origin_x_m, spec.origin_y_m):
        assert origin / 0.05 == pytest.approx(round(origin / 0.05), abs=1e-9)
    log = corridor_log
    poses = np.asarray(log.true_poses)
    echo = ~log.no_echo
    heading = poses[:, 2:3] + log.rig.poses()[None, :, 2]  # transducer offsets are < 0.3 m
    xs = (poses[:, 0:1] + log.ranges_m * np.cos(heading))[echo]
    ys = (poses[:, 1:2] + log.ranges_m * np.sin(heading))[echo]
    rows, cols = spec.world_to_cell(xs, ys)
    assert spec.contains(rows, cols).all()
    assert spec.width_m <= xs.max() - xs.min() + 2 * 0.3 + 3 * 0.05
    assert spec.height_m <= ys.max() - ys.min() + 2 * 0.3 + 3 * 0.05


def test_build_map_with_a_user_class(
    corridor_log: SensorLog, corridor_ideal: OccupancyGrid
) -> None:
    calls = []
    grid = build_map(
        corridor_log,
        "test_builders:MyBuilder",
        spec=corridor_ideal.spec,
        params={"step_cells": 0.5},
        progress=lambda done, total: calls.append((done, total)),
    )
    near_wall, free_ok = wall_and_free_shares(grid, corridor_ideal)
    print(f"user builder on corridor: occupied near walls {near_wall:.3f}, free ok {free_ok:.3f}")
    # Measured with seeds 1, 2, 3: near walls 0.92, 0.85, 0.91; free inside the world and
    # ideal free 0.90, 0.89, 0.90 (axis rays pass walls where an off-axis ray echoed later).
    assert near_wall >= 0.8 and free_ok >= 0.85
    assert calls[-1] == (corridor_log.steps, corridor_log.steps)
    odometry = build_map(corridor_log, "test_builders:MyBuilder", pose="odometry")
    assert odometry.occupied.any()


def test_build_map_checks_the_user_output(corridor_log: SensorLog) -> None:
    with pytest.raises(InvalidInputError, match=r"'test_builders:BadOutput'.*non-finite"):
        build_map(corridor_log, "test_builders:BadOutput")


def test_build_map_errors(corridor_log: SensorLog) -> None:
    with pytest.raises(InvalidInputError, match="pose must be 'true' or 'odometry'"):
        build_map(corridor_log, "test_builders:MyBuilder", pose="slam")
    no_truth = SensorLog(
        rig=corridor_log.rig,
        times_s=corridor_log.times_s,
        odom_poses=corridor_log.odom_poses,
        ranges_m=corridor_log.ranges_m,
    )
    with pytest.raises(InvalidInputError, match="no true poses"):
        build_map(no_truth, "test_builders:MyBuilder")
    with pytest.raises(InvalidInputError, match="resolution_m must be > 0"):
        build_map(corridor_log, "test_builders:MyBuilder", resolution_m=0.0)


@pytest.mark.shared_data
def test_real_logs_build_with_a_user_class_and_lfp(shared_data: Path, tmp_path: Path) -> None:
    logs = shared_data / "logs"
    udacity = read_udacity_sonar(
        logs / "udacity-sonar-measurement.txt", logs / "udacity-sonar-poses.txt"
    )
    intel = read_radish(logs / "intel-corrected.log.gz")
    for name, log in (("udacity", udacity), ("intel", intel)):
        grid = build_map(log, "test_builders:MyBuilder", resolution_m=0.1)
        grid.write(tmp_path / f"{name}.yaml", image=f"{name}.png")
        back = read_map(tmp_path / f"{name}.yaml")
        assert back.shape == grid.shape
        occupied = float(grid.occupied.mean())
        print(f"{name}: {grid.shape} cells, occupied {occupied:.3f}")
        assert REAL_OCCUPIED_BAND[0] <= occupied <= REAL_OCCUPIED_BAND[1]


# --- the presets over the compiled kernels ----------------------------------------------------


def test_rust_builder_takes_the_rig_and_metres() -> None:
    spec = GridSpec(0.1, rows=10, cols=10)
    builder = make("moravec-elfes", spec, PIONEER_3DX, range_error_m=0.3)
    params = builder.params()
    assert params["max_range"] == pytest.approx(50.0)  # 5 m in 0.1 m cells
    assert params["min_range"] == pytest.approx(1.0)
    assert params["beam_width"] == pytest.approx(math.radians(30))
    assert params["range_error"] == pytest.approx(3.0)
    default = make("matthies-elfes", spec, PIONEER_3DX).params()
    assert default["sigma_range"] == pytest.approx(0.5)  # 0.05 m, whatever the cell size
    with pytest.raises(InvalidInputError, match=r"unknown parameter.*bogus.*known: "):
        make("konolige", spec, PIONEER_3DX, bogus=1.0)
    with pytest.raises(InvalidInputError, match="moravec-elfes: range_error must be > 0"):
        make("moravec-elfes+lfp", spec, PIONEER_3DX, range_error_m=0.0)
    with pytest.raises(InvalidInputError, match="lfp: unknown parameter"):
        LfpFilter(PIONEER_3DX, range_error_m=0.1)


@pytest.mark.parametrize("kind", ["moravec-elfes", "matthies-elfes", "konolige"])
def test_nan_readings_are_skipped(kind: str) -> None:
    # A NaN reading (one LFP discarded) must leave the map as if the transducer had not fired:
    # the same step without it, through a rig without that transducer, gives the same map.

    spec = GridSpec(0.05, -3.0, -3.0, rows=120, cols=120)
    ranges = np.linspace(0.8, 5.0, PIONEER_3DX.n)  # the last one: no echo
    pose = (0.2, -0.1, 0.3)
    blank = make(kind, spec, PIONEER_3DX)
    blank.integrate(pose, np.full(PIONEER_3DX.n, np.nan))
    assert (blank.occupancy() == 0.5).all()
    for k in (0, 3, PIONEER_3DX.n - 1):
        with_nan = make(kind, spec, PIONEER_3DX)
        r = ranges.copy()
        r[k] = np.nan
        with_nan.integrate(pose, r)
        rig = dataclasses.replace(
            PIONEER_3DX,
            transducers=tuple(t for i, t in enumerate(PIONEER_3DX.transducers) if i != k),
        )
        without = make(kind, spec, rig)
        without.integrate(pose, np.delete(ranges, k))
        np.testing.assert_array_equal(with_nan.occupancy(), without.occupancy())
    # ... and the reading does count when it is there (transducer 3, 10 degrees, shares few
    # cells with its neighbours: elsewhere Konolige's pose buckets may let a later reading
    # from the same pose overwrite an earlier one's evidence entirely).
    full = make(kind, spec, PIONEER_3DX)
    full.integrate(pose, ranges)
    r = ranges.copy()
    r[3] = np.nan
    with_nan = make(kind, spec, PIONEER_3DX)
    with_nan.integrate(pose, r)
    assert not np.array_equal(full.occupancy(), with_nan.occupancy())


@pytest.mark.parametrize("kind", ["moravec-elfes", "matthies-elfes", "konolige", "log-odds"])
def test_build_map_in_blocks_equals_step_by_step(kind: str, corridor_log: SensorLog) -> None:
    # build_map hands the kernels blocks of steps (RustBuilder.integrate_steps); the map must
    # be the one integrate() gives step by step, unknown poses skipped in both.
    from mapbench.builders.build import grid_for

    assert corridor_log.true_poses is not None
    poses = np.array(corridor_log.true_poses, np.float64)
    poses[5:9] = np.nan  # steps whose pose is unknown
    log = dataclasses.replace(corridor_log, true_poses=poses)
    built = build_map(log, kind, resolution_m=0.1, pose="true")
    stepwise = make(kind, grid_for(log, poses, 0.1), log.rig)
    for pose, ranges in zip(poses, log.ranges_m, strict=True):
        if np.isfinite(pose).all():
            stepwise.integrate((float(pose[0]), float(pose[1]), float(pose[2])), ranges)
    np.testing.assert_array_equal(built.data, stepwise.occupancy())


def test_preset_output_is_a_map_of_the_grid() -> None:
    spec = GridSpec(0.05, -2.0, -2.0, rows=80, cols=80)
    for name in names():
        builder = make(name, spec, PIONEER_3DX)
        assert isinstance(builder, MapBuilder)
        assert np.all(builder.occupancy() == 0.5)
        builder.integrate((0.0, 0.0, 0.0), np.full(PIONEER_3DX.n, 1.0))
        out = check_occupancy(builder.occupancy(), spec, name)
        assert (out > 0.5).any() and (out < 0.5).any()


@pytest.mark.parametrize("name", names())
def test_every_preset_maps_the_corridor(
    name: str, corridor_log: SensorLog, corridor_ideal: OccupancyGrid
) -> None:
    grid = build_map(corridor_log, name, spec=corridor_ideal.spec)
    near_wall, free_ok = wall_and_free_shares(grid, corridor_ideal)
    print(f"{name} on corridor: occupied near walls {near_wall:.3f}, free ok {free_ok:.3f}")
    floor_wall, floor_free = CORRIDOR_FLOORS[name]
    assert near_wall >= floor_wall and free_ok >= floor_free


@pytest.mark.shared_data
def test_real_logs_build_with_presets(shared_data: Path, tmp_path: Path) -> None:
    logs = shared_data / "logs"
    udacity = read_udacity_sonar(
        logs / "udacity-sonar-measurement.txt", logs / "udacity-sonar-poses.txt"
    )
    intel = read_radish(logs / "intel-corrected.log.gz")
    runs = [("udacity", udacity, n, 0.05) for n in ("moravec-elfes", "konolige+lfp", "log-odds")]
    runs.append(("intel", intel, "log-odds", 0.1))
    for label, log, name, resolution_m in runs:
        grid = build_map(log, name, resolution_m=resolution_m)
        stem = f"{label}-{name}"
        grid.write(tmp_path / f"{stem}.yaml", image=f"{stem}.png")
        assert (tmp_path / f"{stem}.png").is_file()
        occupied = float(grid.occupied.mean())
        print(f"{stem}: {grid.shape} cells, occupied {occupied:.3f}")
        assert REAL_OCCUPIED_BAND[0] <= occupied <= REAL_OCCUPIED_BAND[1]


# --- the ideal sensor -------------------------------------------------------------------------

#: A perfect narrow sonar: the Pioneer's ring with a 4-degree beam, every surface echoing (the
#: critical angle 90 degrees, no mirror bounces) and no range noise.
IDEAL_NARROW_RIG = dataclasses.replace(PIONEER_3DX, beam_width_rad=math.radians(4.0))
IDEAL_SONAR = SonarModel(
    critical_angle_rad=math.pi / 2, max_bounces=0, noise_base_m=0.0, noise_per_m=0.0
)

#: The presets held to the ideal-sensor bounds (every sonar preset).
IDEAL_PRESETS = [
    "moravec-elfes",
    "moravec-elfes+lfp",
    "matthies-elfes",
    "matthies-elfes+lfp",
    "konolige",
    "konolige+lfp",
    "log-odds",
]


@pytest.fixture(scope="session")
def ideal_narrow_logs() -> dict[str, tuple[OccupancyGrid, SensorLog]]:
    """A whole tour of ``office`` and ``maze`` (seed 0, 10 Hz, 0.05 m) with the perfect narrow
    sonar and their ideal maps, simulated once per session."""
    out = {}
    for world in ("office", "maze"):
        log = simulate(world, rig=IDEAL_NARROW_RIG, seed=0, sonar=IDEAL_SONAR)
        out[world] = (worlds.ideal_map(world), log)
    return out


@pytest.mark.parametrize("world", ["office", "maze"])
@pytest.mark.parametrize("name", IDEAL_PRESETS)
def test_every_preset_maps_a_world_with_a_perfect_narrow_sensor(
    name: str, world: str, ideal_narrow_logs: dict[str, tuple[OccupancyGrid, SensorLog]]
) -> None:
    """With true poses and a perfect narrow sensor every paradigm must map the world almost
    perfectly for navigation: path analysis's FN and FP rates at most 0.05.

    Measured at seed 0 (FN / FP): office 0 / 0 for every preset but log-odds (0 / 0.04); maze
    0 / 0 for every preset; seed 1 the same but konolige office 0 / 0.01, log-odds 0 / 0.03.
    Before Konolige's evidence was shared over the arc (and alpha had its floor), konolige
    missed on FN (office 0.12, maze 0.11); before Matthies-Elfes's band moved behind the surface
    and its no-echo readings from a blocked blind zone were mixed, matthies-elfes missed on FP
    (office 0.11, maze 0.42).
    """
    ideal, log = ideal_narrow_logs[world]
    grid = build_map(log, name, spec=ideal.spec)
    pa = score(ideal, grid).path_analysis
    print(
        f"{name} on {world}, ideal narrow sensor: FN {pa.false_negative_rate:.3f} "
        f"({pa.failed_pair_count} of {pa.pairs}), FP {pa.false_positive_rate:.3f}"
    )
    assert pa.pairs > 0 and len(pa.endpoints) > 0
    assert pa.false_negative_rate <= 0.05
    assert pa.false_positive_rate <= 0.05


def test_konolige_cell_credit_on_the_ideal_sensor_is_reported(
    ideal_narrow_logs: dict[str, tuple[OccupancyGrid, SensorLog]],
) -> None:
    """The single-cell hit credit (the ablation) on the maze log: reported, and it differs from
    the shared credit. It gives every cell of an echo's arc the echo's full credit, so it
    leaves more phantom cells (ideal free cells seen with p > 0.5; measured 0.101 shared, 0.186
    single-cell)."""
    for world in ("maze",):
        ideal, log = ideal_narrow_logs[world]
        shares = {}
        for credit in ("arc", "cell"):
            grid = build_map(log, "konolige", spec=ideal.spec, params={"hit_credit": credit})
            pa = score(ideal, grid).path_analysis
            seen = ideal.free & (grid.data != 0.5)
            shares[credit] = float((grid.data[seen] > 0.5).mean())
            print(
                f"konolige hit_credit={credit} on {world}: FN {pa.false_negative_rate:.3f}, "
                f"FP {pa.false_positive_rate:.3f}, phantom share {shares[credit]:.4f}"
            )
        assert shares["arc"] < shares["cell"]


def test_hit_credit_is_given_by_name() -> None:
    spec = GridSpec(0.05, rows=30, cols=30)
    for credit, number in (("arc", 1.0), ("cell", 0.0)):
        b = make("konolige", spec, PIONEER_3DX, hit_credit=credit)
        assert b.params()["hit_credit"] == number  # type: ignore[attr-defined]
    with pytest.raises(InvalidInputError, match="hit_credit must be one of cell, arc"):
        make("konolige", spec, PIONEER_3DX, hit_credit="all")
    (konolige,) = [p for p in paradigms() if p["name"] == "konolige"]
    assert konolige["parameters"]["hit_credit"] == "arc"


@pytest.mark.parametrize("name", ["moravec-elfes", "matthies-elfes", "konolige", "log-odds"])
def test_reading_weights_weaken_readings(name: str, corridor_log: SensorLog) -> None:
    """Weights 1 give the map of no weights and weights 0 leave the map unknown, over 200
    steps. One echo between 1.5 and 4 m into the empty map with weight 0.5: the
    log-odds paradigms add half its increment (logit p halves); Konolige's mixture gives
    ``ln((Lambda + 1) / 2)`` with ``Lambda = exp(logit p)`` of the full reading (its ``w`` is
    0 on the empty map); Moravec-Elfes's ``Emp`` halves (``pE -> pE / 2``) where it wins."""
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    poses, ranges = corridor_log.true_poses[:200], corridor_log.ranges_m[:200]

    def built(p: np.ndarray, r: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
        b = make(name, ideal.spec, corridor_log.rig)
        b.integrate_steps(p, r, weights)  # type: ignore[attr-defined]
        return b.occupancy().astype(np.float64)

    plain = built(poses, ranges, None)
    np.testing.assert_array_equal(built(poses, ranges, np.ones(ranges.shape)), plain)
    assert (built(poses, ranges, np.zeros(ranges.shape)) == 0.5).all()
    k, j = np.argwhere((ranges > 1.5) & (ranges < 4.0))[0]
    one = np.full((1, ranges.shape[1]), np.nan)
    one[0, j] = ranges[k, j]
    full = built(poses[k : k + 1], one, None)
    half = built(poses[k : k + 1], one, np.full(one.shape, 0.5))
    touched = full != 0.5
    assert touched.sum() > 10 and (half[~touched] == 0.5).all()
    logit = lambda q: np.log(q / (1 - q))  # noqa: E731
    if name == "konolige":
        want = np.log((np.exp(logit(full[touched])) + 1) / 2)
    elif name == "moravec-elfes":
        free = full < 0.5
        want = None
        np.testing.assert_allclose(half[free] - 0.5, (full[free] - 0.5) / 2, atol=1e-6)
    else:
        want = logit(full[touched]) / 2
    if want is not None:
        np.testing.assert_allclose(logit(half[touched]), want, atol=1e-4)


# --- Moravec and Elfes's preprocessing --------------------------------------------------------


def test_preprocessing_is_off_by_default_and_rejects_limits(corridor_log: SensorLog) -> None:
    """Without the options the preset is the bare builder (its maps unchanged); with
    reject_limits the no-echo readings (and any below min range) are discarded, so the map
    equals the bare builder's with those readings made NaN."""
    spec = worlds.ideal_map("corridor", resolution_m=0.1).spec
    rig = corridor_log.rig
    assert not isinstance(make("moravec-elfes", spec, rig), Preprocess)
    poses, ranges = corridor_log.true_poses[:300], corridor_log.ranges_m[:300]
    rejecting = make("moravec-elfes", spec, rig, reject_limits=True)
    bare = make("moravec-elfes", spec, rig)
    masked = np.where((ranges < rig.min_range_m) | (ranges >= rig.max_range_m), np.nan, ranges)
    assert np.isnan(masked).any()
    for k in range(len(poses)):
        rejecting.integrate(tuple(poses[k]), ranges[k])
        bare.integrate(tuple(poses[k]), masked[k])
    np.testing.assert_array_equal(rejecting.occupancy(), bare.occupancy())
    with pytest.raises(InvalidInputError, match="average_pose must be true or false"):
        make("konolige", spec, rig, average_pose="yes")


def test_preprocessing_averages_the_readings_of_one_pose() -> None:
    """Three steps at one pose with readings 1.0, 1.2 and NaN then 1.4 for transducer 0 give
    one step of their means (1.2 and 1.2: NaN left out) when the pose changes; a step at a new
    pose is held until the map is asked for."""
    spec = GridSpec(0.05, -3.0, -3.0, rows=120, cols=120)
    b = make("log-odds", spec, PIONEER_3DX, average_pose=True)
    ref = make("log-odds", spec, PIONEER_3DX)
    first = [np.full(16, 1.0), np.full(16, 1.2), np.full(16, 1.4)]
    first[2][0] = np.nan
    first[1][0] = 1.4
    for r in first:
        b.integrate((0.0, 0.0, 0.0), r)
    assert isinstance(b, Preprocess) and b.pending == 3
    b.integrate((0.5, 0.0, 0.0), np.full(16, 2.0))
    assert b.pending == 1
    mean = np.full(16, 1.2)
    ref.integrate((0.0, 0.0, 0.0), mean)
    ref.integrate((0.5, 0.0, 0.0), np.full(16, 2.0))
    np.testing.assert_array_equal(b.occupancy(), ref.occupancy())
    assert b.pending == 0
