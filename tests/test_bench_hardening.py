"""Hostile suites and runs (issue 16): suite files and settings that would not finish or not
fit are refused at load naming the key; user code that exits, crashes or hangs fails its run
only; one runner per output folder; an ok row is final; a full disk and a read-only folder
are one line. Each case through the API and the CLI (exit 1, one line, no traceback)."""

from __future__ import annotations

import contextlib
import ctypes
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mapbench import worlds
from mapbench.bench import Store, expand, load, loads, run_suite
from mapbench.bench.executors import close_child, kernel_threads, run_in_child
from mapbench.bench.store import folder_lock, make_row
from mapbench.bench.suite import MAX_SUITE_BYTES
from mapbench.cli import main
from mapbench.errors import FileFormatError, MapbenchError
from test_bench import TINY, _suite_text

BIN = Path(sys.executable).parent
MAPBENCH = str(BIN / "mapbench")
HERE = Path(__file__).resolve().parent


def _cli(*args: str, **kw: object) -> subprocess.CompletedProcess[str]:
    """``mapbench ARGS`` in a new process that can import this module's user classes."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [MAPBENCH, *args], capture_output=True, text=True, timeout=300, env=env, check=False, **kw
    )


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    """The CLI's single error line (exit 1, nothing on stdout, no traceback)."""
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mapbench: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


# Suite files: refused at load, before anything is allocated, naming the key.

DEEP_ARRAY = "x = " + "[" * 2000 + "]" * 2000
DEEP_TABLE = "x = " + "{a = " * 500 + "1" + "}" * 500


@pytest.mark.parametrize(
    ("old", "new", "field", "expected"),
    [
        # Seed counts that allocated the range (MemoryError) or overflowed it.
        ("seeds = 2", "seeds = 1000000000", "seeds", "a count in 1..10000"),
        ("seeds = 2", "seeds = 9223372036854775808", "seeds", "within 64 bits"),
        ("seeds = 2", "seeds = [9223372036854775807, -1]", "seeds", "0..2**63-1"),
        # Settings that passed loading and then failed or ran on in every run.
        ("[sim]", "[sonar]\nnormal_radius_cells = 1000000000\n[sim]", "sonar.normal_radius_cells",
         "an integer in 1..16, got 1000000000"),
        ("[sim]", "[sonar]\nray_step_deg = 1e-9\n[sim]", "sonar.ray_step_deg",
         "rays per cone, more than the limit of 10001"),
        ("duration_s = 15.0", "duration_s = 15.0\nrate_hz = 1e6", "sim.rate_hz", "(0, 100]"),
        ("duration_s = 15.0", "duration_s = 1e7", "sim.duration_s", "(0, 86400]"),
        ("duration_s = 15.0", "speed_mps = 1e9", "sim.speed_mps", "[0.01, 10]"),
        ("duration_s = 15.0", "speed_mps = 1e-9", "sim.speed_mps", "[0.01, 10]"),
        ("duration_s = 15.0", "turn_rate_radps = 1e300", "sim.turn_rate_radps", "[0.01, 10]"),
        ("duration_s = 15.0", "odometry_noise = [1e308, 0, 0, 0]", "sim.odometry_noise",
         "[0, 10]"),
        # Each within its range, the product beyond what one run may hold or simulate:
        # 86400 s x 100 Hz x 16 sonars; the whole tour at 0.01 m/s and 100 Hz; 10001 rays,
        # 17 traces each, for an hour at 10 Hz.
        ("duration_s = 15.0", "duration_s = 86400\nrate_hz = 100", "sim.duration_s",
         "8640001 steps x 16 transducers = 138240016 readings per run, more than the limit"),
        ("duration_s = 15.0", "speed_mps = 0.01\nrate_hz = 100", "sim.rate_hz",
         "readings per run, more than the limit"),
        ("duration_s = 15.0", "duration_s = 3600\n[sonar]\nray_step_deg = 0.003\nmax_bounces = 16",
         "sonar", "more than the limit of 1e+12; expected a larger sonar.ray_step_deg"),
        ("resolution_m = 0.1", "resolution_m = 0.001", "worlds.resolution_m",
         "cells, more than the limit of 16777216"),
        ("[sim]", "[robot]\ntransducers = [[1e300, 0, 0]]\n[sim]", "robot.transducers",
         "within [-10, 10]"),
        ("[sim]", "[robot]\nmax_range_m = 1e308\n[sim]", "robot.max_range_m", "(0, 1000]"),
        ("[sim]", "[metrics]\ndetect_range_m = 1e308\n[sim]", "metrics.detect_range_m",
         "(0, 1000]"),
        ("[sim]", "[run]\ntimeout_s = 0\n[sim]", "run.timeout_s", "(0, 604800]"),
        ("[sim]", "[run]\ntimeout = 5\n[sim]", "run.timeout", "unknown key"),
        ("duration_s = 15.0", "waypoints = [[1e308, 0], [1, 0.8]]", "sim.waypoints",
         "within [-1e+06, 1e+06]"),
        # Dotted keys nest without brackets: caught after parsing.
        ("[sim]", "[paradigms.params.konolige]\n" + ".".join(["a"] * 20) + " = 1\n[sim]",
         "paradigms.params.konolige." + ".".join(["a"] * 14), "nested more than 16 levels"),
    ],
)  # fmt: skip
def test_hostile_settings_are_refused_at_load(
    old: str, new: str, field: str, expected: str
) -> None:
    with pytest.raises(FileFormatError) as info:
        loads(_suite_text(**{old: new}), source="bad.toml")
    assert info.value.field == field
    assert expected in info.value.reason
    assert len(str(info.value)) < 400


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # A 5000-digit integer anywhere, even in a key the suite does not know.
        (TINY + "n = " + "9" * 5000 + "\n", "not valid TOML: Exceeds the limit (4300 digits)"),
        (TINY + DEEP_ARRAY, "arrays or tables nested 2000 deep, more than the limit of 16"),
        (TINY + DEEP_TABLE, "nested 500 deep, more than the limit of 16"),
        (TINY + "# " + "x" * MAX_SUITE_BYTES, f"more than the limit of {MAX_SUITE_BYTES}"),
    ],
)
def test_hostile_toml_is_one_error(text: str, expected: str) -> None:
    with pytest.raises(FileFormatError) as info:
        loads(text, source="bad.toml")
    assert str(info.value).startswith("bad.toml: ") and expected in str(info.value)
    assert len(str(info.value)) < 400


def test_brackets_in_strings_and_comments_are_not_nesting() -> None:
    text = TINY.replace('name = "tiny"', 'name = "' + "[{" * 40 + '"  # ' + "[" * 40)
    text += "[paradigms.params.konolige]\n" + "# ]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]\n"
    assert loads(text).name == "[{" * 40


_TOML_TEXT = st.text(alphabet="[]{}#'\"\\ab\n=", max_size=12)
_TOML_VALUES = st.recursive(
    st.integers(-5, 5) | _TOML_TEXT | st.builds(lambda s: ("'", s), _TOML_TEXT),
    lambda inner: st.lists(inner, max_size=3),
    max_leaves=12,
)


def _toml_value(v: object) -> str:
    """TOML for ``v``: arrays, integers, basic strings (JSON's escapes are TOML's) and, for
    ``("'", text)``, a literal string when ``text`` can be one (else a multi-line basic one)."""
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, tuple):
        text = v[1]
        if "'" not in text and "\n" not in text:
            return f"'{text}'"
        return '"""' + json.dumps(text)[1:-1] + '"""'
    return json.dumps(v)


def _plain(v: object) -> object:
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v[1] if isinstance(v, tuple) else v


def _depth(v: object) -> int:
    return 1 + max(map(_depth, v), default=0) if isinstance(v, list) else 0


@given(_TOML_VALUES, _TOML_TEXT)
def test_nesting_depth_counts_arrays_not_brackets_in_strings_or_comments(
    value: object, comment: str
) -> None:
    from mapbench.bench.suite import _nesting_depth, _toml

    text = f"x = {_toml_value(value)}  # {comment.replace(chr(10), ' ')}\n"
    assert _toml().loads(text) == {"x": _plain(value)}  # the test's TOML is TOML
    assert _nesting_depth(text) == _depth(value)


def test_values_in_messages_are_cut() -> None:
    seeds = ", ".join(["-1"] * 50_000)
    with pytest.raises(FileFormatError) as info:
        loads(_suite_text(**{"seeds = 2": f"seeds = [{seeds}]"}))
    assert info.value.field == "seeds" and len(str(info.value)) < 200


def test_special_and_large_files_are_refused_before_reading(tmp_path: Path) -> None:
    fifo = tmp_path / "suite.toml"
    os.mkfifo(fifo)
    with pytest.raises(FileFormatError, match="not a regular file"):
        load(fifo)  # opening it would wait for a writer; reading it, for ever
    with pytest.raises(FileFormatError, match="not a regular file"):
        load("/dev/zero")
    big = tmp_path / "big.toml"
    big.write_text(TINY + "# " + "x" * MAX_SUITE_BYTES)
    with pytest.raises(FileFormatError, match=f"bytes, more than the limit of {MAX_SUITE_BYTES}"):
        load(big)


def test_map_world_resolution_must_be_a_multiple_of_the_maps(tmp_path: Path) -> None:
    from mapbench import worlds

    worlds.ideal_map("corridor", 0.1).write(tmp_path / "corr.yaml")
    text = TINY.replace('"corridor", "star"', '"corr.yaml"')
    with pytest.raises(FileFormatError) as info:
        loads(text.replace("resolution_m = 0.1", "resolution_m = 0.15"), base=tmp_path)
    assert info.value.field == "worlds.resolution_m"
    assert "not a whole multiple of the map's native resolution 0.1 m" in info.value.reason
    assert loads(text.replace("resolution_m = 0.1", "resolution_m = 0.2"), base=tmp_path)


@pytest.mark.parametrize("world", ["corridor", "star"])
def test_the_planned_drive_takes_as_long_as_the_simulated_one(world: str) -> None:
    # The load-time estimate of a whole tour's steps: the simulator's count, up to the turns
    # of another order of the same edges (the run's tour seed is drawn from its seed).
    from mapbench.bench.suite import _drive_s, simulation_arguments
    from mapbench.kernels import traversable
    from mapbench.logs import PIONEER_3DX
    from mapbench.sim import simulate
    from mapbench.sim.simulate import turn_clearance
    from mapbench.sim.tour import voronoi_tour

    suite = loads(_suite_text(**{"duration_s = 15.0": "rate_hz = 1.0"}))
    (spec,) = [r for r in expand(suite) if r.world == world][:1]
    log = simulate(**simulation_arguments(spec.config))
    w = worlds.load(world)
    ideal = w.rasterise(0.1)
    trav = traversable(ideal, robot_radius_m=0.26)
    cells = voronoi_tour(
        ideal,
        trav,
        ideal.spec.world_to_cell(*w.start[:2]),
        seed=0,
        turn_clearance_m=turn_clearance(PIONEER_3DX),
    )
    drive_s = _drive_s(cells, ideal.spec, w.start, suite.sim)
    steps = math.floor(drive_s * 1.0) + 1
    assert abs(len(log.times_s) - steps) <= 0.05 * steps


def test_run_timeout_is_a_setting_outside_the_run_ids() -> None:
    base = loads(TINY)
    assert base.run == {"timeout_s": 3600.0}
    quick = loads(TINY + "[run]\ntimeout_s = 5\n")
    assert quick.run == {"timeout_s": 5.0}
    assert [r.run_id for r in expand(quick)] == [r.run_id for r in expand(base)]


@pytest.mark.parametrize(
    "change",
    ["seeds = 1000000000", "seeds = " + "9" * 5000, "seeds = " + "[" * 100 + "]" * 100],
)
@pytest.mark.parametrize("command", [("run",), ("suite", "show")])
def test_cli_hostile_suite_is_one_line(
    change: str, command: tuple[str, ...], tmp_path: Path
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace("seeds = 2", change))
    proc = (
        _cli(*command, str(path), "-o", str(tmp_path / "out"))
        if command == ("run",)
        else _cli(*command, str(path))
    )
    assert str(path) in _one_error_line(proc)
    assert proc.stdout == ""


# User code that exits, crashes or hangs: its run fails, the rest finish.

ONE_RUN = """
seeds = [0]
localisation = ["true"]
[worlds]
names = ["corridor"]
resolution_m = 0.1
[paradigms]
names = [{names}]
[sim]
duration_s = 5.0
"""


class _Builder:
    def __init__(self, grid, rig, **params):  # type: ignore[no-untyped-def]
        self.shape = (grid.rows, grid.cols)
        self.params = params

    def occupancy(self):  # type: ignore[no-untyped-def]
        return np.full(self.shape, 0.5)


class Exiter(_Builder):
    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        sys.exit(0)


class HardExiter(_Builder):
    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        os._exit(0)


class Interrupter(_Builder):
    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt


class Segfaulter(_Builder):
    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        ctypes.string_at(0)  # reads address 0: SIGSEGV


class Hanger(_Builder):
    """Marks ``params["flags"]/<pid>`` on its first reading, then sleeps for ever."""

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        if "flags" in self.params:
            (Path(self.params["flags"]) / str(os.getpid())).touch()
        while True:
            time.sleep(1)


class Spawner(_Builder):
    """Starts a long ``sleep`` on its first reading, marks its pid in ``params["flags"]``,
    then sleeps for ever."""

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        sleeper = subprocess.Popen(["sleep", "1000"])
        (Path(self.params["flags"]) / str(sleeper.pid)).touch()
        while True:
            time.sleep(1)


class ThreadReporter(_Builder):
    """Fails with the cap on its process's kernel threads in the message."""

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        from mapbench import _core

        cap = _core.set_default_threads(0)
        _core.set_default_threads(cap)
        raise RuntimeError(f"kernel threads {cap}")


def _names(*classes: str) -> str:
    return ", ".join(f'"{c}"' if c == "konolige" else f'"{__name__}:{c}"' for c in classes)


@pytest.mark.parametrize("jobs", [1, 2])
def test_user_code_that_exits_or_crashes_fails_its_run_only(jobs: int, tmp_path: Path) -> None:
    suite = loads(
        ONE_RUN.format(
            names=_names("Exiter", "HardExiter", "Interrupter", "Segfaulter", "konolige")
        )
    )
    run_suite(suite, jobs=jobs, output=tmp_path)
    with Store(tmp_path) as store:
        rows = {r["paradigm"].rpartition(":")[2]: r for r in store.rows()}
    assert rows["konolige"]["status"] == "ok"
    errors = {k: r["error"] for k, r in rows.items() if k != "konolige"}
    assert all(rows[k]["status"] == "failed" for k in errors)
    assert errors["Exiter"] == "SystemExit: 0"
    assert errors["Interrupter"] == "KeyboardInterrupt: "
    assert errors["HardExiter"].startswith("the run's process exited with code 0 before it")
    assert errors["Segfaulter"].startswith("the run's process was killed by SIGSEGV before it")


@pytest.mark.parametrize("jobs", [1, 2, 3])
def test_workers_share_the_cores_among_their_kernels(jobs: int, tmp_path: Path) -> None:
    # Each of `jobs` workers caps its kernels at the cores shared among the workers (2 cores
    # and 2 workers: one thread each), at least 1: the workers keep the cores busy already.
    suite = loads(ONE_RUN.format(names=_names("ThreadReporter", "konolige")))
    run_suite(suite, jobs=jobs, output=tmp_path)
    with Store(tmp_path) as store:
        rows = {r["paradigm"].rpartition(":")[2]: r for r in store.rows()}
    cores = len(os.sched_getaffinity(0))
    assert kernel_threads(jobs) == max(1, cores // jobs)
    assert rows["ThreadReporter"]["error"] == f"RuntimeError: kernel threads {kernel_threads(jobs)}"
    assert rows["konolige"]["status"] == "ok"


def test_the_kernel_thread_cap_does_not_change_results() -> None:
    # The simulator's sonar scan on one thread and on all: the same log (its batches of 256
    # readings and more are spread over the threads).
    from mapbench import _core
    from mapbench.sim import simulate

    logs = []
    for cap in (1, 0):
        before = _core.set_default_threads(cap)
        try:
            logs.append(simulate("star", duration_s=60.0, seed=3))
        finally:
            _core.set_default_threads(before)
    np.testing.assert_array_equal(logs[0].ranges_m, logs[1].ranges_m)
    assert logs[0].ranges_m.size >= 2 * 256  # enough readings for two threads


def test_cli_run_with_a_user_class_that_exits_records_it(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(ONE_RUN.format(names=_names("Exiter", "HardExiter", "konolige")))
    proc = _cli("run", str(path), "--jobs", "1", "-o", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    failed = [line for line in proc.stdout.splitlines() if line.startswith("failed: ")]
    assert len(failed) == 2 and any(line.endswith("SystemExit: 0") for line in failed)
    assert "konolige" in proc.stdout and "report: " in proc.stdout
    with Store(tmp_path / "out") as store:
        assert len(store.rows()) == 3 and len(store.done_ids()) == 1


def test_a_run_past_its_timeout_is_stopped_and_recorded(tmp_path: Path) -> None:
    suite = loads(ONE_RUN.format(names=_names("Hanger")) + "[run]\ntimeout_s = 2\n")
    run_suite(suite, jobs=1, output=tmp_path)
    with Store(tmp_path) as store:
        (row,) = store.rows()
    assert row["status"] == "failed"
    assert row["error"] == "the run took longer than its timeout of 2 s (run.timeout_s)"


def test_a_timed_out_run_takes_the_processes_it_started_with_it(tmp_path: Path) -> None:
    flags = tmp_path / "flags"
    flags.mkdir()
    suite = loads(
        ONE_RUN.format(names=_names("Spawner"))
        + f'[paradigms.params."{__name__}:Spawner"]\nflags = "{flags}"\n[run]\ntimeout_s = 3\n'
    )
    run_suite(suite, jobs=1, output=tmp_path / "out")
    (sleeper,) = (int(p.name) for p in flags.iterdir())
    deadline = time.monotonic() + 10
    while _running(sleeper) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _running(sleeper)


def test_run_in_child_times_out_then_carries_on(tmp_path: Path) -> None:
    # What each Dask task calls: a hanging run is stopped, the next gets a new child.
    (hang,) = expand(loads(ONE_RUN.format(names=_names("Hanger"))))
    (ok,) = expand(loads(ONE_RUN.format(names=_names("konolige"))))
    try:
        assert run_in_child(hang, str(tmp_path), 2.0)["error"].startswith(
            "the run took longer than its timeout of 2 s"
        )
        assert run_in_child(ok, str(tmp_path), 600.0)["status"] == "ok"
    finally:
        # The child that ran ``ok`` waits for this thread's next run: pytest's main thread
        # has none, so it would idle until the session ends and be collected still running.
        close_child()


DRIVER = """\
import sys
from mapbench.bench import loads, run_suite

if __name__ == "__main__":
    run_suite(loads(open(sys.argv[1]).read()), jobs=2, output=sys.argv[2])
"""


def test_children_exit_when_the_runner_is_killed(tmp_path: Path) -> None:
    # Two runs hang in the runner's two children; SIGKILL to the runner alone. Its stdout and
    # stderr pipes reach EOF only when every process holding them (the children) has exited.
    flags = tmp_path / "flags"
    flags.mkdir()
    suite = tmp_path / "s.toml"
    suite.write_text(
        ONE_RUN.format(names=_names("Hanger")).replace("seeds = [0]", "seeds = [0, 1]")
        + f'[paradigms.params."{__name__}:Hanger"]\nflags = "{flags}"\n'
    )
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, str(driver), str(suite), str(tmp_path / "out")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        deadline = time.monotonic() + 120
        while len(list(flags.iterdir())) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.1)
        children = [int(p.name) for p in flags.iterdir()]
        assert len(children) == 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)  # TimeoutExpired: a child still holds the pipes
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    # Closing the pipes is part of exiting; the rest follows at once.
    deadline = time.monotonic() + 10
    while (running := [pid for pid in children if _running(pid)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert running == []


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc; elsewhere existence)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state not in ("Z", "X")


# One runner per output folder.

HOLDER = """\
import sys
from mapbench.bench.store import folder_lock

with folder_lock(sys.argv[1]):
    print("held", flush=True)
    sys.stdin.read()
"""


def test_a_second_runner_on_a_folder_is_refused(tiny_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    with subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    ) as holder:
        try:
            assert holder.stdout is not None and holder.stdout.readline() == "held\n"
            message = f"{out.resolve()} is in use by another mapbench run (pid {holder.pid} on "
            with pytest.raises(MapbenchError, match=message.replace("(", r"\(")):
                run_suite(load(tiny_file), jobs=1, output=out)
            line = _one_error_line(_cli("run", str(tiny_file), "-o", str(out)))
            assert message in line
            assert "wait for it to finish or give another output folder" in line
        finally:
            holder.kill()
    # The lock goes with its holder's process, killed or not.
    with folder_lock(out), folder_lock(out):  # and this process may take it twice
        pass
    with Store(out) as store:
        assert store.rows() == []


def _row(run_id: str, status: str, error: str | None = None) -> dict:
    return make_row(
        run_id=run_id,
        world="corridor",
        paradigm="konolige",
        seed=0,
        localisation="true",
        config_json="{}",
        status=status,
        error=error,
        metrics={"cross_correlation": 0.5} if status == "ok" else None,
        timings={},
    )


def test_an_ok_row_is_final(tmp_path: Path) -> None:
    with Store(tmp_path) as store:
        store.record(_row("a", "ok"))
        store.record(_row("a", "failed", "later attempt"))  # never replaces an ok row
        store.record(_row("b", "failed", "first"))
        store.record(_row("b", "failed", "second"))  # the latest failure is kept
        store.record(_row("c", "failed", "first"))
        store.record(_row("c", "ok"))  # an ok row replaces a failed one
        got = {r["run_id"]: (r["status"], r["error"]) for r in store.rows()}
    assert got == {"a": ("ok", None), "b": ("failed", "second"), "c": ("ok", None)}


# A full disk, a read-only folder.


class _FullDisk:
    """A connection whose writes fail as SQLite's do on a full disk."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def execute(self, sql: str, *args: object) -> object:
        if sql.lstrip().upper().startswith("INSERT"):
            raise sqlite3.OperationalError("database or disk is full")
        return self.conn.execute(sql, *args)

    def __getattr__(self, name: str) -> object:
        return getattr(self.conn, name)

    def __enter__(self) -> object:
        return self.conn.__enter__()

    def __exit__(self, *exc: object) -> object:
        return self.conn.__exit__(*exc)


def test_full_disk_stops_the_suite_with_one_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Simulated (the write raises SQLite's full-disk error); a real full tmpfs is below.
    from mapbench.bench import store

    real = store.open_db
    monkeypatch.setattr(store, "open_db", lambda path: _FullDisk(real(path)))
    path = tmp_path / "s.toml"
    path.write_text(ONE_RUN.format(names=_names("konolige")))
    with pytest.raises(MapbenchError, match=r"cannot record run [0-9a-f]{16} \(database or disk"):
        run_suite(load(path), jobs=1, output=tmp_path / "api")
    assert main(["run", str(path), "--jobs", "1", "-o", str(tmp_path / "cli")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mapbench: error: ") and "disk is full" in err[0]


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A fresh 2 MiB tmpfs (needs the right to mount: root in CI), unmounted afterwards."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _fill(folder: Path) -> None:
    with contextlib.suppress(OSError), open(folder / "filler", "wb") as f:
        while True:
            f.write(b"\0" * 65536)
            f.flush()


@pytest.mark.parametrize("database_open", [True, False])
def test_a_really_full_disk_is_one_line(database_open: bool, tmpfs: Path, tmp_path: Path) -> None:
    # A real full disk (a small tmpfs filled up). With the database open elsewhere (its -wal
    # and -shm files exist) the run's artefact write fails first, then recording its failed
    # row; with it closed, SQLite cannot create those files, which it calls a disk I/O error.
    path = tmp_path / "s.toml"
    path.write_text(ONE_RUN.format(names=_names("konolige")))
    out = tmpfs / "out"
    with folder_lock(out), Store(out):
        pass  # the folder, its lock file and the database exist; then the disk fills
    with contextlib.ExitStack() as stack:
        if database_open:
            stack.enter_context(Store(out))
        _fill(tmpfs)
        line = _one_error_line(_cli("run", str(path), "--jobs", "1", "-o", str(out)))
    db = out / "results.sqlite"
    if database_open:
        assert f"{db}: cannot record run " in line and "(database or disk is full;" in line
    else:
        assert f"{db}: cannot open the results database to write (disk I/O error;" in line
    assert "bytes free on its disk" in line


def _remount_read_only(mnt: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)


KILLED_WRITER = """\
import os, sys
from mapbench.bench.store import Store

store = Store(sys.argv[1])
store.conn.execute("PRAGMA wal_autocheckpoint=0")
for row in eval(sys.argv[2]):
    store.record(row)
os._exit(0)  # killed: the runs stay in the -wal file
"""


@pytest.mark.parametrize("case", ["closed", "killed", "killed-no-shm"])
def test_a_read_only_folder_with_a_wal_database(
    case: str, inline_run: Path, tmpfs: Path, tmp_path: Path, tiny_file: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    out = tmpfs / "out"
    rows = Store.open_existing(inline_run)
    try:
        from mapbench.bench.store import rows as all_rows

        reference = all_rows(rows)
    finally:
        rows.close()
    if case == "closed":
        with Store(out) as store:
            for r in reference:
                store.record(r)
    else:
        subprocess.run([sys.executable, "-c", KILLED_WRITER, str(out), repr(reference)], check=True)
        assert (out / "results.sqlite-wal").is_file()
        if case == "killed-no-shm":
            (out / "results.sqlite-shm").unlink()
    _remount_read_only(tmpfs)
    db = out / "results.sqlite"
    # results and report read it (the report written elsewhere) ...
    assert main(["results", str(db)]) == 0
    assert "+-" in capsys.readouterr().out
    assert main(["report", str(db), "-o", str(tmp_path / "report")]) == 0
    capsys.readouterr()
    conn = Store.open_existing(db)
    try:
        assert all_rows(conn) == reference
    finally:
        conn.close()
    # ... and run, which must write, is one line.
    assert main(["run", str(tiny_file), "-o", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [f"mapbench: error: {out}: cannot lock the output folder: Read-only file system"]
    assert main(["report", str(db), "-o", str(out / "report")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mapbench: error: ")
