"""The suite's localisation stage with and without the cache of the ideal map's localisation:
``python -m benchmarks.ideal_localise``.

A small suite (the default suite's settings, paradigms and localisation sources on two of its
worlds and one seed, with the default ``[localise]`` table) is
run twice run by run, interleaved, in this process (as one child of the runner does, one run
after another): once as the runner runs it, the ideal's localisation cached per fresh log,
settings and seed (:mod:`mapbench.localise.ideal_cache`), once with the cache turned off (every
run localises on the ideal again, as before the cache). Each variant has its own output
folder; the logs there are simulated before the timing. The table sums the runs'
``localise`` timings; the rows of the two variants are checked to be identical.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import mapbench
from mapbench.bench import execute, loads
from mapbench.bench.runner import _log
from mapbench.bench.suite import expand
from mapbench.localise import ideal_cache
from mapbench.localise.bench import fresh_seed

SUITE = """
name = "ideal-localise-bench"
seeds = 1
localisation = ["true", "odometry"]
[worlds]
names = ["corridor", "office"]
resolution_m = 0.05
[paradigms]
names = ["moravec-elfes", "matthies-elfes", "konolige", "moravec-elfes+lfp",
         "matthies-elfes+lfp", "konolige+lfp"]
[sim]
rate_hz = 2.0
[localise]
"""


def _uncached(folder: Path, key: str, steps: int, compute: Any) -> tuple[Any, str]:
    return compute(), "computed"


def main() -> None:
    from dataclasses import replace

    specs = expand(loads(SUITE))
    load0 = os.getloadavg()[0]
    print("# The ideal map's localisation, cached and not\n")
    print(f"- {os.cpu_count()} cores, one used; mapbench {mapbench.__version__}; "
          f"load average {load0:.2f} at the start")  # fmt: skip
    print(f"- suite: {len(specs)} runs (corridor and office x 6 paradigms x 2 localisation "
          "sources, 1 seed, the default suite's 0.05 m grid, full tours at 2 Hz; default "
          "[localise]: tracking, 2000 particles)\n")  # fmt: skip
    real = ideal_cache.cached_ideal
    with tempfile.TemporaryDirectory() as tmp:
        folders = {"cached": Path(tmp) / "cached", "uncached": Path(tmp) / "uncached"}
        # The building and fresh logs first, so that the stage times hold no simulation.
        for folder in folders.values():
            for spec in specs:
                _log(folder, spec)
                cfg = spec.config
                seed = fresh_seed(cfg["seed"])
                fresh = {**cfg, "seed": seed}
                _log(folder, replace(spec, seed=seed, config_json=json.dumps(fresh)))
        ideal_cache.clear_memory()
        total = {"cached": 0.0, "uncached": 0.0}
        rows: dict[str, list[str]] = {"cached": [], "uncached": []}
        wall = time.perf_counter()
        for spec in specs:
            for name in ("uncached", "cached"):
                ideal_cache.cached_ideal = _uncached if name == "uncached" else real  # type: ignore[assignment]
                try:
                    row = execute(spec, folders[name])
                finally:
                    ideal_cache.cached_ideal = real  # type: ignore[assignment]
                if row["status"] != "ok":
                    raise SystemExit(f"{spec.run_id}: {row['error']}")
                total[name] += json.loads(row["timings_json"])["localise"]
                rows[name].append(row["metrics_json"])
        wall = time.perf_counter() - wall
    same = rows["cached"] == rows["uncached"]
    print("| variant | localise stage, sum over runs [s] | per run [s] |")
    print("|---|---:|---:|")
    for name in ("uncached", "cached"):
        print(f"| {name} | {total[name]:.1f} | {total[name] / len(specs):.2f} |")
    print(f"\n- speed-up of the stage: {total['uncached'] / total['cached']:.2f}x; "
          f"rows identical: {'yes' if same else 'NO'}; {wall:.0f} s in all; load average "
          f"{os.getloadavg()[0]:.2f} at the end")  # fmt: skip


if __name__ == "__main__":
    main()
