"""The Examples sections of the docstrings run as doctests, one test per module of the installed
package, so that a stale example fails here rather than misleads a reader. Every module must
also import cleanly on its own (warnings are errors under this suite's settings)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import mapbench

# The compiled extension has no Python docstrings with examples.
SKIP = {"mapbench._core"}


def module_names() -> list[str]:
    names = ["mapbench"] + [
        info.name
        for info in pkgutil.walk_packages(mapbench.__path__, "mapbench.")
        if info.name not in SKIP
    ]
    return sorted(names)


def test_every_module_is_found() -> None:
    names = module_names()
    for expected in ("mapbench.cli", "mapbench.grid", "mapbench.mapfiles", "mapbench.worlds"):
        assert expected in names


@pytest.mark.parametrize("name", module_names())
def test_doctests(name: str) -> None:
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS, verbose=False)
    report: list[str] = []
    for test in finder.find(module, name):
        runner.run(test, out=report.append)
    assert runner.failures == 0, "".join(report)
