"""The tiny suite on a real Dask cluster, started as separate processes the way the README
tells users (``dask scheduler``, ``dask worker tcp://HOST:PORT --nthreads 1``), gives the same
rows as an inline run; an unreachable scheduler is one clear error, in the API and the CLI."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapbench.bench import Store, load, run_suite
from mapbench.errors import MapbenchError
from test_bench import TINY_RUNS, stable

distributed = pytest.importorskip(
    "distributed", reason="the Dask executor needs dask[distributed], which is not installed"
)

BIN = Path(sys.executable).parent
DASK = BIN / "dask"
WORKERS = 2
#: Bound on the cluster coming up: scheduler file written and every worker registered.
STARTUP_S = 60.0
UNREACHABLE = "tcp://127.0.0.1:1"
MAPBENCH_RUN = (str(BIN / "mapbench"), "run")


def _tail(log: Path, lines: int = 30) -> str:
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return f"({log} not written)"
    return "\n".join(text.splitlines()[-lines:])


class Cluster:
    """A ``dask scheduler`` and its ``dask worker`` processes, each in its own session (so
    that the nanny's worker child is stopped with it)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.procs: list[tuple[str, subprocess.Popen[bytes], Path]] = []
        self.address = ""

    def start(self, name: str, *args: str) -> None:
        log = self.folder / f"{name}.log"
        with log.open("wb") as f:
            proc = subprocess.Popen(
                [str(DASK), *args],
                stdin=subprocess.DEVNULL,
                stdout=f,
                stderr=subprocess.STDOUT,
                cwd=self.folder,
                start_new_session=True,
            )
        self.procs.append((name, proc, log))

    def fail(self, why: str) -> None:
        logs = "\n".join(f"--- {name} ({log}):\n{_tail(log)}" for name, _, log in self.procs)
        pytest.fail(f"Dask cluster did not come up: {why}\n{logs}", pytrace=False)

    def check_alive(self) -> None:
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                self.fail(f"{name} exited with code {proc.returncode}")

    def wait_for_scheduler(self, scheduler_file: Path, deadline: float) -> str:
        while True:
            self.check_alive()
            try:
                info = json.loads(scheduler_file.read_text())
                return str(info["address"])
            except (OSError, ValueError, KeyError):
                pass  # not written yet, or half written
            if time.monotonic() > deadline:
                self.fail(f"no scheduler file {scheduler_file} after {STARTUP_S:g} s")
            time.sleep(0.1)

    def wait_for_workers(self, n: int, deadline: float) -> None:
        with distributed.Client(self.address, timeout="10s") as client:
            while True:
                self.check_alive()
                try:
                    client.wait_for_workers(n, timeout=1)
                    return
                except TimeoutError:
                    pass
                if time.monotonic() > deadline:
                    got = len(client.scheduler_info(n_workers=-1)["workers"])
                    self.fail(f"{got} of {n} workers registered after {STARTUP_S:g} s")

    def stop(self) -> None:
        # Workers first (they would otherwise try to reconnect), then the scheduler.
        for _, proc, _ in reversed(self.procs):
            self._stop(proc)

    @staticmethod
    def _stop(proc: subprocess.Popen[bytes]) -> None:
        if proc.poll() is None:
            _signal_group(proc, signal.SIGTERM)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
        # Anything left in its session (a worker process orphaned by its nanny).
        _signal_group(proc, signal.SIGKILL)


def _signal_group(proc: subprocess.Popen[bytes], sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)  # the group id is the pid: start_new_session=True


@pytest.fixture
def dask_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The address of a running scheduler with ``WORKERS`` single-threaded workers; every
    process is stopped at teardown, also when the test or the start-up fails."""
    if not DASK.is_file():
        pytest.skip(f"the dask command-line program is not installed ({DASK} not found)")
    folder = tmp_path_factory.mktemp("cluster")
    scheduler_file = folder / "scheduler.json"
    cluster = Cluster(folder)
    deadline = time.monotonic() + STARTUP_S
    try:
        # --port 0: a free port, read back from the scheduler file. --no-dashboard alone
        # still serves HTTP on :8787 (0.0.0.0), so give it a free local port too.
        cluster.start(
            "scheduler",
            "scheduler",
            "--host=127.0.0.1",
            "--port=0",
            "--no-dashboard",
            "--dashboard-address=127.0.0.1:0",
            f"--scheduler-file={scheduler_file}",
        )
        cluster.address = cluster.wait_for_scheduler(scheduler_file, deadline)
        for i in range(WORKERS):
            cluster.start(
                f"worker-{i}",
                "worker",
                cluster.address,
                "--nthreads=1",
                "--host=127.0.0.1",
                "--no-dashboard",
                "--dashboard-address=127.0.0.1:0",
                f"--local-directory={folder / f'worker-{i}'}",
                "--death-timeout=60",
            )
        cluster.wait_for_workers(WORKERS, deadline)
        yield cluster.address
    finally:
        cluster.stop()


def test_dask_cluster_gives_identical_rows(
    dask_cluster: str, inline_run: Path, tiny_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "cluster-out"
    calls: list[tuple[int, int, int]] = []
    db = run_suite(
        load(tiny_file), scheduler=dask_cluster, output=out, progress=lambda *a: calls.append(a)
    )
    assert db == out / "results.sqlite"
    assert calls[0] == (0, 0, TINY_RUNS) and calls[-1] == (TINY_RUNS, 0, TINY_RUNS)
    with Store(out) as a, Store(inline_run.parent) as b:
        got, want = a.rows(), b.rows()
    assert len(got) == TINY_RUNS
    for r in got:
        assert r["status"] == "ok", r["error"]
        # The workers wrote the artefacts into the shared output folder.
        assert (out / "runs" / r["run_id"] / "map.npz").is_file()
    assert [r["run_id"] for r in got] == [r["run_id"] for r in want]
    assert {r["run_id"]: json.loads(r["metrics_json"]) for r in got} == {
        r["run_id"]: json.loads(r["metrics_json"]) for r in want
    }
    assert stable(got) == stable(want)
    assert len(list((out / "logs").glob("*.log.gz"))) == 4


#: Dask's connect timeout for the unreachable-scheduler tests, instead of its default 30 s:
#: the runner leaves the timeout to Dask's configuration, so users and tests can set it.
CONNECT_TIMEOUT = "2s"
CONNECT_ENV = "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT"
#: What Dask's error says when it gave up after the configured timeout (its default is 30 s):
#: the tests check the timeout that was applied from the message, not from the wall clock,
#: which on a shared machine says nothing.
APPLIED_TIMEOUT = "after 2 s"


def test_unreachable_scheduler_is_one_error(tiny_file: Path, tmp_path: Path) -> None:
    import dask

    with (
        dask.config.set({"distributed.comm.timeouts.connect": CONNECT_TIMEOUT}),
        pytest.raises(MapbenchError) as info,
    ):
        run_suite(load(tiny_file), scheduler=UNREACHABLE, output=tmp_path)
    message = str(info.value)
    assert message.startswith(f"cannot reach the Dask scheduler at {UNREACHABLE}: ")
    assert message.endswith(APPLIED_TIMEOUT), message
    assert "\n" not in message
    assert isinstance(info.value.__cause__, OSError)
    with Store(tmp_path) as store:
        assert store.rows() == []


@pytest.mark.parametrize("address", ["http://127.0.0.1:8786", "tcp://127.0.0.1:port", "tcp://"])
def test_malformed_scheduler_address_is_one_error(
    tiny_file: Path, tmp_path: Path, address: str
) -> None:
    with pytest.raises(MapbenchError) as info:
        run_suite(load(tiny_file), scheduler=address, output=tmp_path)
    assert str(info.value).startswith(f"cannot reach the Dask scheduler at {address}: ")
    assert "\n" not in str(info.value)
    assert isinstance(info.value.__cause__, ValueError)


def test_cli_unreachable_scheduler_prints_one_line(tiny_file: Path, tmp_path: Path) -> None:
    """The connect timeout comes from Dask's environment variable."""
    proc = subprocess.run(
        [*MAPBENCH_RUN, str(tiny_file), "--scheduler", UNREACHABLE, "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={**os.environ, CONNECT_ENV: CONNECT_TIMEOUT},
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == ""
    # Exactly the one error line: no traceback, no progress bar left behind.
    prefix = f"mapbench: error: cannot reach the Dask scheduler at {UNREACHABLE}: "
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix), proc.stderr
    assert lines[0].endswith(APPLIED_TIMEOUT), f"{CONNECT_ENV} was not honoured: {lines[0]}"
