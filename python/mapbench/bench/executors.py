"""Where runs are carried out: in child processes of this one (``jobs`` at a time), or on a
Dask cluster, each run there too in a child process of the Dask worker.

Every run executes in a child process (:class:`Child`) that the runner can stop: a run that
outlives its wall-clock timeout is killed and recorded as failed; a run whose user code calls
``sys.exit`` or raises ``KeyboardInterrupt`` is recorded as failed with that error; one whose
process ends without an answer (``os._exit``, a segfault, the out-of-memory killer) as failed
with the exit code or signal. Each of these fails its run only: the next run gets a new child.

A child is a fresh interpreter (``subprocess``, so Dask's daemonic workers may start one too)
with the parent's ``sys.path`` and working folder, that reads runs from a socket and answers
with their rows. It runs in a session of its own (stopping it stops the processes its user
code started too) and ignores ``SIGINT`` (a Ctrl-C in the terminal stops the runner, which
stops its children); it writes its standard output to the parent's standard error (the
results table stays alone on standard output), and exits when its parent does: on Linux the
kernel kills it (``PR_SET_PDEATHSIG``), elsewhere a watchdog thread notices within a second,
and an idle child also sees its socket close.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from mapbench.bench.suite import RunSpec
from mapbench.errors import MapbenchError

__all__ = ["Child", "close_child", "run_dask", "run_in_child", "run_local"]

_BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

#: How often a child checks that its parent is alive, and the runner that its children are [s].
_WATCH_S = 1.0
#: How long a child may take to exit when asked to, before it is killed [s].
_EXIT_GRACE_S = 5.0


class ChildDied(Exception):
    """The child process ended without the row of its run (the message says how)."""


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "stopped answering"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed by {name}"
    return f"exited with code {code}"


#: The child's first lines: ignore Ctrl-C, take the parent's ``sys.path`` (which may be what
#: finds mapbench itself), then serve (its kernels on at most ``argv[3]`` threads, 0: all cores).
_BOOT = """\
import signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)
from multiprocessing.connection import Connection
conn = Connection(int(sys.argv[1]))
sys.path[:] = conn.recv()
from mapbench.bench.executors import _serve
_serve(conn, int(sys.argv[2]), int(sys.argv[3]))
"""


def kernel_threads(workers: int) -> int:
    """The threads each of ``workers`` processes on this machine gives its kernels: the cores
    this process may run on shared among them, at least 1. A suite keeps every core busy with
    one run a worker, so a kernel that spread its batch over all cores (the simulator's sonar
    scan) would only contend with the other workers: on 2 cores, a 10 Hz office log's
    simulation took 40 % more CPU time on two threads than on one (for 20 % less wall time)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, cores // max(1, workers))


class Child:
    """A child process that carries out runs one at a time (see the module docstring), in a
    session of its own, so that stopping it stops what its user code started too; its kernels
    run on at most ``threads`` threads (0: all cores; the results do not depend on it)."""

    def __init__(self, threads: int = 0) -> None:
        parent_end, child_end = socket.socketpair()
        try:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    _BOOT,
                    str(child_end.fileno()),
                    str(os.getpid()),
                    str(threads),
                ],
                pass_fds=(child_end.fileno(),),
                stdin=subprocess.DEVNULL,
                stdout=sys.stderr.fileno() if _has_fileno(sys.stderr) else None,
                start_new_session=True,
            )
        finally:
            child_end.close()
        self.conn = Connection(parent_end.detach())
        self.conn.send(list(sys.path))
        self.spec: RunSpec | None = None
        self.deadline = 0.0

    def start(self, spec: RunSpec, folder: Path, timeout_s: float) -> None:
        """Send ``spec`` to be carried out in ``folder``, to be answered within ``timeout_s``."""
        self.spec = spec
        self.deadline = time.monotonic() + timeout_s
        self.conn.send((spec, str(folder)))

    def answer(self) -> dict[str, Any]:
        """The row of the run sent, once :attr:`conn` is readable.

        Raises
        ------
        ChildDied
            The process ended (or closed its socket) before answering.
        """
        try:
            row: dict[str, Any] = self.conn.recv()
        except (EOFError, OSError):
            self.kill()
            raise ChildDied(_died(self.proc.returncode)) from None
        self.spec = None
        return row

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """Stop the process and its session now, and reap the process."""
        # Its group outlives it while a process it started is left; gone once all are.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()
        self.conn.close()

    def close(self) -> None:
        """Ask the process to exit (it is killed if it does not, or is busy)."""
        if self.spec is None and self.proc.poll() is None:
            try:
                self.conn.send(None)
                self.proc.wait(timeout=_EXIT_GRACE_S)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self.kill()


def _died(code: int | None) -> str:
    return (
        f"the run's process {_describe_exit(code)} before it finished (os._exit in user code, "
        f"a crash in native code, out of memory or killed)"
    )


def _has_fileno(stream: Any) -> bool:
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    return True


def _failed(spec: RunSpec, error: str) -> dict[str, Any]:
    from mapbench.bench.runner import _row

    return _row(spec, error, None, {})


def _timed_out(spec: RunSpec, timeout_s: float) -> dict[str, Any]:
    return _failed(spec, f"the run took longer than its timeout of {timeout_s:g} s (run.timeout_s)")


def run_local(
    runs: list[RunSpec],
    folder: Path,
    jobs: int,
    timeout_s: float,
    finished: Callable[[dict[str, Any]], None],
) -> None:
    """Every run of ``runs`` in ``jobs`` child processes, ``finished(row)`` called in this
    thread as each ends (ok, failed, timed out or its process died). A child that died or was
    stopped is replaced; every child is stopped when this returns or raises."""
    pending = list(reversed(runs))
    children: list[Child] = []
    threads = kernel_threads(jobs)
    try:
        while pending or any(c.spec is not None for c in children):
            # Start the idle children on the next runs, and new ones up to jobs.
            for c in list(children):
                if c.spec is None and pending:
                    spec = pending.pop()
                    try:
                        c.start(spec, folder, timeout_s)
                    except OSError:  # it died while idle: the run goes to a new child
                        pending.append(spec)
                        c.kill()
                        children.remove(c)
            while pending and len(children) < jobs:
                child = Child(threads)
                children.append(child)
                child.start(pending.pop(), folder, timeout_s)
            busy = [c for c in children if c.spec is not None]
            now = time.monotonic()
            wake = min(min(c.deadline for c in busy) - now, _WATCH_S)
            ready = set(wait([c.conn for c in busy], timeout=max(wake, 0.0)))
            now = time.monotonic()
            for c in busy:
                spec = c.spec
                assert spec is not None
                # A process that ended has closed its socket too (unless a process it started
                # holds it open): readable now, though maybe not when wait() returned.
                if c.conn in ready or (not c.alive() and c.conn.poll(0)):
                    try:
                        row = c.answer()
                    except ChildDied as e:
                        row = _failed(spec, str(e))
                elif now >= c.deadline:
                    c.kill()
                    row = _timed_out(spec, timeout_s)
                elif not c.alive():
                    c.kill()
                    row = _failed(spec, _died(c.proc.returncode))
                else:
                    continue
                if c.spec is not None:  # killed: replaced when a run is waiting
                    children.remove(c)
                finished(row)
    finally:
        for c in children:
            c.close()


_LOCAL = threading.local()


def run_in_child(spec: RunSpec, folder: str, timeout_s: float, threads: int = 0) -> dict[str, Any]:
    """Carry out one run in a child process of this one, reused by the next call from this
    thread (its kernels on at most ``threads`` threads, 0: all cores); a run that outlives
    ``timeout_s`` or whose process dies gets a failed row. The Dask executor submits this, so
    that user code and timeouts stop runs, not Dask workers."""
    child: Child | None = getattr(_LOCAL, "child", None)
    try:
        if child is None:
            raise OSError
        child.start(spec, Path(folder), timeout_s)
    except OSError:  # none yet, or it died while idle
        if child is not None:
            child.kill()
        child = _LOCAL.child = Child(threads)
        child.start(spec, Path(folder), timeout_s)
    if child.conn.poll(timeout_s):
        try:
            return child.answer()
        except ChildDied as e:
            _LOCAL.child = None
            return _failed(spec, str(e))
    child.kill()
    _LOCAL.child = None
    return _timed_out(spec, timeout_s)


def close_child() -> None:
    """Stop this thread's child of :func:`run_in_child`, if it has one, and reap it (the next
    call starts a new one). A thread that called :func:`run_in_child` and will not call it
    again calls this; otherwise the idle child lives until this process exits, and its
    ``Popen`` is collected while it still runs (a ``ResourceWarning``)."""
    child: Child | None = getattr(_LOCAL, "child", None)
    _LOCAL.child = None
    if child is not None:
        child.close()


def run_dask(
    runs: list[RunSpec],
    folder: Path,
    scheduler: str | None,
    dask_local: int | None,
    timeout_s: float,
    finished: Callable[[dict[str, Any]], None],
) -> None:
    """Every run of ``runs`` on the Dask cluster at ``scheduler`` or on a ``LocalCluster`` of
    ``dask_local`` workers, each in a child process of its worker (:func:`run_in_child`);
    ``finished(row)`` is called in this thread as each ends."""
    import asyncio
    import gc

    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise MapbenchError(
            "the Dask executor needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    if not runs:
        return
    # A remote cluster's machines and workers are its own: their kernels keep all cores. The
    # local cluster's workers share this machine's cores, as run_local's do.
    threads = 0
    if scheduler is not None:
        # The connect timeout is Dask's own setting (distributed.comm.timeouts.connect, 30 s
        # by default; DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s in the environment).
        try:
            client = Client(scheduler)
        except (OSError, TimeoutError, asyncio.TimeoutError, ValueError) as e:
            # OSError: refused, unresolvable or timed out (distributed raises OSError("Timed
            # out trying to connect ...") from the last CommClosedError, an OSError too);
            # asyncio.TimeoutError (the builtin TimeoutError since 3.11): no handshake reply;
            # ValueError: a malformed address (unknown scheme, missing or non-numeric port).
            #
            # The half-built Client is left to the garbage collector, and its __del__ takes the
            # lock that every Client holds while it starts its event loop (distributed's
            # LoopRunner): collected while the next Client starts, the process deadlocks. So
            # free it here: drop the tracebacks that hold its frames, and collect now.
            seen: set[int] = set()
            link: BaseException | None = e
            while link is not None and id(link) not in seen:
                seen.add(id(link))
                link.__traceback__ = None
                link = link.__cause__ or link.__context__
            gc.collect()
            raise MapbenchError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from e
        cluster = None
    else:
        import dask

        # Dask's nanny caps BLAS at one thread per worker; numpy's float64 dot product sums in
        # an order that depends on the BLAS thread count, so the map score would differ from a
        # local run in the last bits. Local workers keep this process's BLAS settings instead.
        environ = {
            k: v
            for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
            if k not in _BLAS_THREAD_VARS
        }
        environ.update({k: os.environ[k] for k in _BLAS_THREAD_VARS if k in os.environ})
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
            # The scheduler serves HTTP (metrics, and the dashboard when bokeh is installed)
            # even with dashboard_address=None, on port 8787 unless told otherwise: a free
            # local port, so that two clusters on one machine do not collide.
            # (Without a count Dask starts about one worker a core.)
            threads = kernel_threads(dask_local) if dask_local else 1
            cluster = LocalCluster(
                n_workers=dask_local,
                threads_per_worker=1,
                processes=True,
                dashboard_address="127.0.0.1:0",
            )
        client = Client(cluster)
    try:
        # pure=False: every run is submitted once; its key must not be shared with a
        # cached result from another client.
        futures = {
            client.submit(run_in_child, r, str(folder), timeout_s, threads, pure=False): r
            for r in runs
        }
        for f in as_completed(futures):
            try:
                row = f.result()
            except Exception as e:
                # run_in_child() returns a failed row for anything a run does; what arrives
                # here is Dask's own: a worker that died on this run more often than the
                # scheduler allows (KilledWorker), a lost connection. Recorded, and the
                # suite goes on.
                row = _failed(
                    futures[f], f"the Dask worker failed on this run: {type(e).__name__}: {e}"
                )
            finished(row)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _exit_with_parent(parent_pid: int) -> None:
    """End this process when the process ``parent_pid`` ends."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still ends it

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(_WATCH_S)
        os._exit(1)

    if os.getppid() != parent_pid:  # the parent died before the above took effect
        os._exit(1)
    threading.Thread(target=watch, name="mapbench-parent-watch", daemon=True).start()


def _serve(conn: Connection, parent_pid: int, threads: int = 0) -> None:
    """The child's main loop (after :data:`_BOOT`): runs until ``None`` or EOF, its kernels on
    at most ``threads`` threads (0: all cores)."""
    _exit_with_parent(parent_pid)
    from mapbench import _core
    from mapbench.bench.runner import _row, execute

    _core.set_default_threads(threads)

    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        spec, folder = message
        try:
            row = execute(spec, folder)
        except BaseException as e:  # user code's SystemExit, KeyboardInterrupt too
            row = _row(spec, f"{type(e).__name__}: {e}", None, {})
        try:
            conn.send(row)
        except OSError:  # the parent is gone
            return
