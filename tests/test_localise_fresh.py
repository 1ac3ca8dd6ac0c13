"""The fresh run a map is localised with is simulated with the sonar model and world materials
of the log the map was built from (recorded in the log's meta by the simulator, or given to
``mapbench localise`` as options), and the output says which were used."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mapbench import worlds
from mapbench.errors import MapbenchError
from mapbench.localise import fresh_log
from mapbench.localise.stage import FRESH_SEED_OFFSET, recorded_materials, recorded_sonar
from mapbench.logs.carmen import read_carmen, write_carmen
from mapbench.sim import SonarModel, simulate

RES_M = 0.1
ROUGH = SonarModel(surface="rough", critical_angle_rad=math.radians(30.0))
# The cluttered world's first obstacle given its own material, the other walls the sonar's.
MATERIALS = {"obstacle 0": "smooth"}


def _world():  # type: ignore[no-untyped-def]
    return worlds.get("cluttered").with_materials(MATERIALS)


@pytest.fixture(scope="module")
def rough_log(tmp_path_factory):  # type: ignore[no-untyped-def]
    """A rough-sonar run of the cluttered world with a material, as read back from its file."""
    path = tmp_path_factory.mktemp("fresh") / "run.log"
    write_carmen(simulate(_world(), seed=4, resolution_m=RES_M, duration_s=15.0, sonar=ROUGH), path)
    return read_carmen(path)


def _same(a, b) -> bool:  # type: ignore[no-untyped-def]
    return bool(
        np.array_equal(a.ranges_m, b.ranges_m, equal_nan=True)
        and np.array_equal(a.true_poses, b.true_poses)
        and np.array_equal(a.odom_poses, b.odom_poses)
    )


def test_the_simulator_records_its_sonar_model_and_materials(rough_log) -> None:  # type: ignore[no-untyped-def]
    assert rough_log.meta["sonar"] == ROUGH.to_dict()
    assert recorded_sonar(rough_log) == ROUGH
    assert rough_log.meta["materials"] == recorded_materials(rough_log) == MATERIALS
    assert SonarModel(**SonarModel().to_dict()) == SonarModel()
    # A world without materials records none.
    plain = simulate("corridor", seed=0, resolution_m=RES_M, duration_s=1.0)
    assert "materials" not in plain.meta and plain.meta["sonar"] == SonarModel().to_dict()


def test_the_fresh_run_has_the_logs_sonar_model_and_materials(rough_log) -> None:  # type: ignore[no-untyped-def]
    fresh = fresh_log(rough_log)
    # The same run simulated by hand with the recorded settings, bit for bit ...
    expected = simulate(
        _world(), seed=4 + FRESH_SEED_OFFSET, resolution_m=RES_M, duration_s=None, sonar=ROUGH,
        rig=rough_log.rig,
    )  # fmt: skip
    assert _same(fresh, expected)
    assert fresh.meta["sonar"] == ROUGH.to_dict() and fresh.meta["materials"] == MATERIALS
    # ... and not the run with the default sonar in the world by name (what it was before).
    default = simulate("cluttered", seed=4 + FRESH_SEED_OFFSET, resolution_m=RES_M,
                       rig=rough_log.rig)  # fmt: skip
    assert not np.array_equal(fresh.ranges_m, default.ranges_m, equal_nan=True)


def test_given_settings_win_over_the_recorded_ones(rough_log) -> None:  # type: ignore[no-untyped-def]
    mirror = SonarModel()
    fresh = fresh_log(rough_log, seed=9, sonar=mirror, materials={"obstacle 0": "rough"})
    w = worlds.get("cluttered").with_materials({"obstacle 0": "rough"})
    assert _same(fresh, simulate(w, seed=9, resolution_m=RES_M, sonar=mirror, rig=rough_log.rig))
    assert fresh.meta["materials"] == {"obstacle 0": "rough"}


def test_a_log_without_recorded_settings_gets_the_defaults() -> None:
    log = simulate("corridor", seed=1, resolution_m=RES_M, duration_s=5.0)
    del log.meta["sonar"]  # as a log written before the simulator recorded it
    assert recorded_sonar(log) is None and recorded_materials(log) == {}
    fresh = fresh_log(log)
    assert fresh.meta["sonar"] == SonarModel().to_dict()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"surface": "velvet"}, "meta 'sonar': surface must be one of"),
        ({"colour": 1}, "meta 'sonar': .*colour"),
        ("rough", "meta 'sonar' must be an object"),
    ],
)
def test_bad_recorded_sonar_settings_are_named(value, message) -> None:  # type: ignore[no-untyped-def]
    log = simulate("corridor", seed=1, resolution_m=RES_M, duration_s=1.0)
    log.meta["sonar"] = value
    with pytest.raises(MapbenchError, match=message):
        fresh_log(log)


def test_cli_localise_uses_and_reports_the_logs_sonar(rough_log, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from mapbench.cli import main

    src = tmp_path / "run.log"
    write_carmen(rough_log, src)
    worlds.ideal_map("cluttered", resolution_m=RES_M).write(tmp_path / "map.npz")
    base = [str(tmp_path / "map.npz"), str(src), "--particles", "100", "--min-particles", "50",
            "--log-seed", "5", "--no-ideal"]  # fmt: skip
    assert main(["localise", *base, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["log"]
    assert out["sonar"] == ROUGH.to_dict() and out["materials"] == MATERIALS
    assert out["sonar_from"] == "as the log records"
    assert out["materials_from"] == "as the log records"
    assert main(["localise", *base, "--surface", "0.5", "--critical-angle-deg", "20",
                 "--material", "obstacle 0=rough", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)["log"]
    assert out["sonar"]["surface"] == 0.5
    assert out["sonar"]["critical_angle_rad"] == pytest.approx(math.radians(20.0))
    assert out["sonar"]["max_bounces"] == ROUGH.max_bounces
    assert out["sonar_from"] == "--surface and --critical-angle-deg over as the log records"
    assert out["materials"] == {"obstacle 0": "rough"}
    assert main(["localise", *base]) == 0
    text = capsys.readouterr().out
    assert "sonar: surface rough, critical angle 30 deg (as the log records); " in text
    assert "materials: obstacle 0=smooth (as the log records)" in text


def test_cli_localise_bad_surface_is_one_line(rough_log, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from mapbench.cli import main

    write_carmen(rough_log, tmp_path / "run.log")
    worlds.ideal_map("cluttered", resolution_m=RES_M).write(tmp_path / "map.npz")
    for extra in (["--surface", "velvet"], ["--material", "obstacle 0"]):
        code = main(["localise", str(tmp_path / "map.npz"), str(tmp_path / "run.log"), *extra])
        err = capsys.readouterr().err
        assert code == 1 and err.startswith("mapbench: error:") and err.count("\n") == 1
