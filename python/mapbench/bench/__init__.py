"""Benchmark suites: suite files, the runner and the results store (DESIGN section 9)."""

from __future__ import annotations

from mapbench.bench.runner import execute, run_suite
from mapbench.bench.store import Store
from mapbench.bench.suite import DEFAULT_SUITE, RunSpec, Suite, default_suite, expand, load, loads

__all__ = [
    "DEFAULT_SUITE",
    "RunSpec",
    "Store",
    "Suite",
    "default_suite",
    "execute",
    "expand",
    "load",
    "loads",
    "run_suite",
]
