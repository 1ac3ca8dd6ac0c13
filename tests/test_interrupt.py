"""Ctrl-C (issue 16): ``mapbench`` interrupted prints one line, no traceback, exits 130, and
leaves a results file that a second ``mapbench run`` resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mapbench.bench import Store, load, run_suite
from test_bench import TINY, TINY_RUNS, _count, stable

TESTS = Path(__file__).resolve().parent


class Stuck:
    """A map builder that never finishes its first reading: the suite is still running when
    it is interrupted, however fast the machine runs the other runs."""

    def __init__(self, grid, rig, **params):  # type: ignore[no-untyped-def]
        pass

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        time.sleep(3600)

    def occupancy(self):  # type: ignore[no-untyped-def]
        raise AssertionError("never reached")


# The CLI as the console script runs it.
CLI = "import sys; from mapbench.cli import main; sys.exit(main())"


def _sigint_by_default() -> None:
    """SIGINT to its default action in the runner (before it starts Python), as in a
    terminal's foreground job. A shell without job control starts a background job (``cmd &``)
    with SIGINT ignored, a test run started that way passes it on, and a Python that starts
    with SIGINT ignored keeps ignoring it (no KeyboardInterrupt): the test would then time out
    whatever the CLI does (what the failures of this test in background runs were)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _ok_rows(db: Path) -> int:
    return _count(db, "WHERE status = 'ok'")


@pytest.mark.parametrize("group", [False, True], ids=["runner", "terminal-group"])
def test_ctrl_c_is_one_line_exit_130_and_resumable(
    inline_run: Path, tiny_file: Path, tmp_path: Path, group: bool
) -> None:
    # SIGINT to the runner alone, and to its whole process group as a terminal's Ctrl-C
    # sends it (the runs' child processes ignore it; the runner stops them).
    # The tiny suite with a paradigm that hangs, so it cannot end before it is interrupted.
    names = 'names = ["konolige", "moravec-elfes+lfp"]'
    assert names in TINY
    suite = tmp_path / "stuck.toml"
    suite.write_text(TINY.replace(names, names[:-1] + ', "test_interrupt:Stuck"]'))
    out = tmp_path / "out"
    db = out / "results.sqlite"
    # Output to files, not pipes: nothing reads a pipe before the signal, and a runner blocked
    # writing its progress to a full pipe would not get to handle it.
    out_file, err_file = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with out_file.open("w") as out_f, err_file.open("w") as err_f:
        proc = subprocess.Popen(
            [sys.executable, "-c", CLI, "run", str(suite), "-o", str(out), "--jobs", "1"],
            stdout=out_f,
            stderr=err_f,
            start_new_session=True,
            preexec_fn=_sigint_by_default,
            env={**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), *sys.path])},
        )
    try:
        deadline = time.monotonic() + 120.0
        while _ok_rows(db) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the suite ended before it could be interrupted"
        if group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    stdout, stderr = out_file.read_text(), err_file.read_text()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and stdout == "", (stdout, stderr)
    assert stderr.strip().splitlines()[-1] == "mapbench: interrupted", stderr
    assert stderr.count("mapbench:") == 1, stderr
    interrupted = _ok_rows(db)
    assert 2 <= interrupted < TINY_RUNS  # the stuck runs are not recorded
    # The folder is not left locked, and a second run (of the tiny suite: the same runs, less
    # the stuck ones) does only the runs left.
    calls: list[tuple[int, int, int]] = []
    run_suite(load(tiny_file), jobs=1, output=out, progress=lambda *a: calls.append(a))
    assert calls[-1][2] == TINY_RUNS - interrupted
    with Store(out) as resumed, Store(inline_run.parent) as reference:
        rows = resumed.rows()
        assert len({r["run_id"] for r in rows}) == len(rows) == TINY_RUNS
        assert stable(rows) == stable(reference.rows())


def test_ctrl_c_in_any_command_is_the_same_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mapbench import cli

    def interrupted(args):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_cmd_worlds", interrupted)
    assert cli.main(["worlds"]) == 130
    captured = capsys.readouterr()
    assert captured.err == "mapbench: interrupted\n" and captured.out == ""
