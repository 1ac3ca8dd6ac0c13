"""Sweeps in suites ([sweep]) and the sonar surface setting."""

from __future__ import annotations

from pathlib import Path

import pytest

from mapbench.bench.suite import expand, load, loads, simulation_arguments
from mapbench.errors import FileFormatError

BASE = """
name = "sw"
seeds = 2
localisation = ["true"]
[worlds]
names = ["corridor"]
resolution_m = 0.1
[paradigms]
names = ["moravec-elfes", "konolige"]
[sim]
duration_s = 20
"""
ROOT = Path(__file__).resolve().parents[1]


def test_a_sweep_multiplies_the_runs_and_each_value_reaches_its_stage() -> None:
    suite = loads(
        BASE
        + """
[sweep]
"sonar.surface" = ["mirror", "rough", 0.3]
sim.rate_hz = [2.0, 5.0]
"paradigms.params.konolige.hazard" = [0.1, 0.3]
"""
    )
    runs = expand(suite)
    # 3 x 2 x 2 settings x (2 paradigms x 2 seeds).
    assert len(suite.variants) == 12 and len(runs) == 48
    assert len({r.run_id for r in runs}) == 48
    text = BASE + _sweep_text()
    assert [r.run_id for r in expand(loads(text))] == [r.run_id for r in expand(loads(text))]
    seen = set()
    for r in runs:
        c = r.config
        args = simulation_arguments(c)
        sweep = c["sweep"]
        # The simulator gets the swept surface and rate; the builder the swept parameter.
        assert args["sonar"].surface == sweep["sonar.surface"]
        assert args["rate_hz"] == sweep["sim.rate_hz"]
        if r.paradigm == "konolige":
            assert c["params"]["hazard"] == sweep["paradigms.params.konolige.hazard"]
        seen.add((sweep["sonar.surface"], sweep["sim.rate_hz"]))
    assert len(seen) == 6


def _sweep_text() -> str:
    return '\n[sweep]\n"sonar.critical_angle_deg" = [10.0, 45.0]\n'


def test_swept_values_reach_the_simulated_log() -> None:
    # Each critical angle's runs get a log of their own (the log key hashes the sonar).
    runs = expand(loads(BASE + _sweep_text()))
    keys = {r.config["sweep"]["sonar.critical_angle_deg"]: r.log_key for r in runs if r.seed == 0}
    assert len(set(keys.values())) == 2
    from mapbench.sim import simulate

    logs = {
        angle: simulate(**simulation_arguments(r.config))
        for r in runs
        if r.seed == 0 and r.paradigm == "konolige"
        for angle in [r.config["sweep"]["sonar.critical_angle_deg"]]
    }
    # A wider critical angle returns more direct echoes.
    shares = {a: float((log.kinds == 1).mean()) for a, log in logs.items()}
    assert shares[45.0] > shares[10.0]


def test_a_suite_without_sweep_keeps_its_run_ids() -> None:
    runs = expand(loads(BASE))
    assert all("sweep" not in r.config for r in runs)


@pytest.mark.parametrize(
    ("sweep", "key"),
    [
        ('"sonar.surface" = ["glass"]', "sweep.sonar.surface"),
        ('"sonar.critical_angle_deg" = [10.0, 95.0]', "sweep.sonar.critical_angle_deg"),
        ('"sim.rate_hz" = []', "sweep.sim.rate_hz"),
        ('"sim.rate_hz" = 5.0', "sweep.sim.rate_hz"),
        ('"name" = ["a", "b"]', "sweep.name"),
        ('"paradigms.params.log-odds.x" = [1]', "sweep.paradigms.params.log-odds.x"),
        ('"sonar.nonsense" = [1]', "sweep.sonar.nonsense"),
    ],
)
def test_bad_sweeps_name_the_key(sweep: str, key: str) -> None:
    with pytest.raises(FileFormatError) as info:
        loads(BASE + "\n[sweep]\n" + sweep + "\n")
    assert info.value.field == key, str(info.value)


def test_surface_setting() -> None:
    suite = loads(BASE + '\n[sonar]\nsurface = "rough"\n')
    assert suite.sonar["surface"] == "rough" and suite.sonar_model.diffuse_probability == 0.95
    assert loads(BASE).sonar["surface"] == "mirror"
    with pytest.raises(FileFormatError, match=r"sonar\.surface"):
        loads(BASE + "\n[sonar]\nsurface = 1.5\n")


def test_the_robustness_suite_loads_with_its_size() -> None:
    suite = load(ROOT / "suites" / "robustness.toml")
    assert len(suite.variants) == 9
    assert len(expand(suite)) == 9 * 6 * 6 * 2
