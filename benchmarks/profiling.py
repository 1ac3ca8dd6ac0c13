"""``python -m benchmarks --profile NAME``: where the time of a named workload goes.

A workload is set up (maps tiled, logs simulated: not profiled) in a child process, which then
waits; the profiler attaches to it and the workload runs. The profiler is py-spy (``--native``,
so Rust frames of ``mapbench._core`` show beside the Python ones) when it is installed, else
perf (``perf record -g``, native frames only), else cProfile (Python functions only, run in
this process); the report says which. It is written to ``benchmarks/profiles/NAME.md``: the
tool, the machine's load, the frames with the most samples of their own and the most samples
under them, and for py-spy the collapsed stacks beside it (``NAME.folded``, the input of
``flamegraph.pl`` or speedscope).
"""

from __future__ import annotations

import cProfile
import io
import os
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

PROFILES = Path(__file__).resolve().parent / "profiles"

#: Samples per second for py-spy and perf.
RATE_HZ = 100
#: Rows of each table in the report.
TOP = 30
#: The hash suffix of a mangled Rust symbol (``::h0123456789abcdef``), left out of the tables.
_RUST_HASH = re.compile(r"::h[0-9a-f]{16}")


def _tiled(side: int) -> Any:
    from benchmarks.__main__ import load_source

    source, _ = load_source()
    return source.tiled(side)


def _generated(ideal: Any) -> Any:
    from benchmarks.__main__ import DISTORTION, DISTORTION_SEED
    from mapbench.distort import distort

    kind, severity = DISTORTION
    return distort(ideal, kind, severity, seed=DISTORTION_SEED)


def _suite_spec(world: str) -> Any:
    from mapbench.bench import default_suite, expand

    return next(r for r in expand(default_suite()) if r.world == world)


def setup_score(side: int) -> Callable[[], Any]:
    """A cold ``score`` of the tiled plan against its salt-and-pepper copy."""
    from mapbench.metrics import score

    ideal = _tiled(side)
    gen = _generated(ideal)
    return lambda: score(ideal, gen)


def setup_score_prepared(side: int) -> Callable[[], Any]:
    """``score`` of the same pair against the ideal prepared beforehand (not profiled)."""
    from mapbench.metrics import prepare, score

    ideal = _tiled(side)
    gen = _generated(ideal)
    prepared = prepare(ideal)
    return lambda: score(prepared, gen)


def setup_prepare(side: int) -> Callable[[], Any]:
    """``prepare`` of the tiled plan."""
    from mapbench.metrics import prepare

    ideal = _tiled(side)
    return lambda: prepare(ideal)


def setup_suite_run(side: int) -> Callable[[], Any]:
    """One run of the default suite (the office, its first paradigm and seed) in a fresh
    folder, as the first run of a world executes: simulate, build, prepare, score."""
    from mapbench.bench.runner import execute

    spec = _suite_spec("office")
    folder = Path(tempfile.mkdtemp(prefix="mapbench-profile-"))
    return lambda: execute(spec, folder)


def setup_build(side: int) -> Callable[[], Any]:
    """Building the map of that run from its simulated log (the simulation not profiled)."""
    from mapbench.bench.suite import simulation_arguments
    from mapbench.builders import build_map
    from mapbench.sim import simulate

    spec = _suite_spec("office")
    cfg = spec.config
    log = simulate(**simulation_arguments(cfg))
    return lambda: build_map(
        log,
        cfg["paradigm"],
        resolution_m=cfg["resolution_m"],
        pose=cfg["localisation"],
        params=cfg["params"],
    )


WORKLOADS: dict[str, tuple[str, Callable[[int], Callable[[], Any]]]] = {
    "score": ("a cold score of an N x N pair", setup_score),
    "score-prepared": ("a score of an N x N pair against a prepared ideal", setup_score_prepared),
    "prepare": ("prepare() of an N x N ideal map", setup_prepare),
    "suite-run": ("one default-suite run (office), from simulation to score", setup_suite_run),
    "build": ("building one default-suite map (office, its first paradigm)", setup_build),
}


def child(name: str, side: int) -> None:
    """The workload's process: set up, say ``ready``, wait for a line, run, say ``done``."""
    call = WORKLOADS[name][1](side)
    print("ready", flush=True)
    sys.stdin.readline()
    t0 = time.perf_counter()
    call()
    print(f"done {time.perf_counter() - t0:.6f}", flush=True)


CHILD = "import sys; from benchmarks.profiling import child; child(sys.argv[1], int(sys.argv[2]))"


def _py_spy() -> str | None:
    """py-spy on the PATH or beside this Python (a virtual environment's bin folder)."""
    beside = Path(sys.executable).parent / "py-spy"
    return shutil.which("py-spy") or (str(beside) if beside.is_file() else None)


def _tool() -> str:
    if _py_spy():
        return "py-spy"
    if shutil.which("perf"):
        return "perf"
    return "cProfile"


def _start_child(name: str, side: int) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, name, str(side)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert proc.stdout is not None and proc.stdin is not None
    line = proc.stdout.readline().strip()
    if line != "ready":
        proc.kill()
        raise RuntimeError(f"the {name} workload failed to set up (said {line!r})")
    return proc


def _go(proc: subprocess.Popen[str]) -> float:
    assert proc.stdout is not None and proc.stdin is not None
    proc.stdin.write("go\n")
    proc.stdin.flush()
    line = proc.stdout.readline().split()
    proc.wait()
    if not line or line[0] != "done":
        raise RuntimeError("the workload did not finish")
    return float(line[1])


def _folded_tables(folded: str) -> tuple[int, list[tuple[int, str]], list[tuple[int, str]]]:
    """Samples, (samples, frame) by own samples and by samples under the frame."""
    own: Counter[str] = Counter()
    under: Counter[str] = Counter()
    total = 0
    for line in folded.splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = [_RUST_HASH.sub("", f) for f in stack.split(";")]
        total += n
        own[frames[-1]] += n
        for f in set(frames):
            under[f] += n
    return (
        total,
        [(n, f) for f, n in own.most_common(TOP)],
        [(n, f) for f, n in under.most_common(TOP)],
    )


def _table(total: int, rows: list[tuple[int, str]]) -> str:
    out = ["| samples | share | frame |", "|---:|---:|---|"]
    for n, f in rows:
        out.append(f"| {n} | {n / max(total, 1):.1%} | `{f.replace('|', '/')}` |")
    return "\n".join(out)


def _with_py_spy(name: str, side: int, out: Path) -> tuple[str, float]:
    proc = _start_child(name, side)
    folded = out.with_suffix(".folded")
    spy = subprocess.Popen(
        [
            _py_spy() or "py-spy",
            "record",
            "--native",
            "--rate",
            str(RATE_HZ),
            "--format",
            "raw",
            "--output",
            str(folded),
            "--pid",
            str(proc.pid),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.0)  # py-spy attaches
    seconds = _go(proc)
    _, err = spy.communicate(timeout=60)
    if not folded.is_file():
        raise RuntimeError(f"py-spy wrote no profile: {err.strip()[-500:]}")
    total, own, under = _folded_tables(folded.read_text())
    body = (
        f"{total} samples at {RATE_HZ} Hz (py-spy --native: Python and native frames; the "
        f"collapsed stacks are in `{folded.name}`).\n\n"
        "### Most samples in the frame itself\n\n" + _table(total, own) + "\n\n"
        "### Most samples in or under the frame\n\n" + _table(total, under)
    )
    return body, seconds


def _with_perf(name: str, side: int, out: Path) -> tuple[str, float]:
    proc = _start_child(name, side)
    data = out.with_suffix(".perf.data")
    rec = subprocess.Popen(
        ["perf", "record", "-F", str(RATE_HZ), "-g", "-o", str(data), "-p", str(proc.pid)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.0)
    seconds = _go(proc)
    rec.communicate(timeout=60)
    report = subprocess.run(
        [
            "perf",
            "report",
            "--stdio",
            "--no-children",
            "-g",
            "none",
            "--sort",
            "dso,symbol",
            "-i",
            str(data),
            "--percent-limit",
            "0.5",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    data.unlink(missing_ok=True)
    lines = [ln for ln in report.stdout.splitlines() if ln.strip() and not ln.startswith("#")]
    body = (
        "perf record -g (native frames only: the Python functions show as the interpreter's "
        "frame evaluation).\n\n```\n" + "\n".join(lines[:200]) + "\n```"
    )
    return body, seconds


def _with_cprofile(name: str, side: int) -> tuple[str, float]:
    call = WORKLOADS[name][1](side)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    call()
    prof.disable()
    seconds = time.perf_counter() - t0
    text = io.StringIO()
    stats = pstats.Stats(prof, stream=text)
    stats.sort_stats("tottime").print_stats(TOP)
    stats.sort_stats("cumulative").print_stats(TOP)
    body = (
        "cProfile (neither py-spy nor perf is installed: Python functions only; a Rust kernel "
        "is the `built-in method` that calls it).\n\n```\n" + text.getvalue().strip() + "\n```"
    )
    return body, seconds


def profile(name: str, side: int, tool: str | None = None, folder: Path = PROFILES) -> Path:
    """Profiles workload ``name`` (at side ``side`` where it has one) and returns the report's
    path."""
    if name not in WORKLOADS:
        raise SystemExit(f"unknown workload {name!r}; known: {', '.join(WORKLOADS)}")
    tool = tool or _tool()
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{name}.md"
    load0 = os.getloadavg()[0]
    if tool == "py-spy":
        body, seconds = _with_py_spy(name, side, out)
    elif tool == "perf":
        body, seconds = _with_perf(name, side, out)
    else:
        body, seconds = _with_cprofile(name, side)
    from benchmarks.__main__ import _cpu_model

    sized = name in ("score", "score-prepared", "prepare")
    head = [
        f"# Profile: {name}",
        "",
        f"- workload: {WORKLOADS[name][0]}" + (f", N = {side}" if sized else ""),
        f"- profiler: {tool}; the workload took {seconds:.3f} s under it",
        f"- machine: {_cpu_model()}, {os.cpu_count()} cores; 1-minute load average "
        f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after",
        f"- command: `python -m benchmarks --profile {name}"
        + (f" --profile-side {side}" if sized else "")
        + "`",
        "",
    ]
    out.write_text("\n".join(head) + "\n" + body + "\n")
    return out
