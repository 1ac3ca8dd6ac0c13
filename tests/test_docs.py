"""The documentation runs as written: every page of ``docs/`` (and the README) is executed in a
fresh folder, its examples in the order a reader meets them, with the output compared with
what the page shows (``...`` stands for any text).

- ``>>>`` examples are doctests, sharing one namespace per page.
- ``console`` blocks (``.. code-block:: console`` in reST, a ``console`` fence in markdown)
  hold ``$ mapbench ...`` commands, each followed by its output (stdout, and stderr too when
  the command fails); they run in-process through :func:`mapbench.cli.main`, and a command
  that fails must show the ``mapbench: error:`` line it prints. As in a new process, modules
  the page's Python imported from the folder are forgotten first, and the folder is on the
  import path only when the command says ``PYTHONPATH=.``. Other shell commands (an install,
  ``dask scheduler``) go in ``sh`` blocks, which are shown and not run.
- ``.. literalinclude:: FILE`` shows a file beside the page; it is copied into the folder
  first, as a reader saves it.
- A comment ``.. shared data: PATH`` names a file of the shared data folder (``PATH`` under
  it, e.g. ``logs/intel-corrected.log.gz``) that the page reads from its working folder, as
  a reader who downloaded it would: it is linked into the folder first, and the page is
  skipped, saying so, when the shared data is absent.

The API pages are checked too: ``docs/api.rst`` lists every module of the package.
"""

from __future__ import annotations

import contextlib
import doctest
import importlib
import io
import os
import pkgutil
import re
import shlex
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import mapbench
from mapbench.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.rst") if "api" not in p.relative_to(DOCS).parts[:-1])
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

_RST_CONSOLE = re.compile(r"^\.\. code-block:: console\n((?:\n|[ \t]+.*\n)+)", re.MULTILINE)
_MD_CONSOLE = re.compile(r"^```console\n(.*?)^```\n", re.MULTILINE | re.DOTALL)


def segments(text: str, markdown: bool) -> list[tuple[str, int, str]]:
    """The page as ``(kind, line, text)`` pieces in order: ``"text"`` (read for doctests) and
    ``"console"`` (a console block, dedented)."""
    pattern = _MD_CONSOLE if markdown else _RST_CONSOLE
    out: list[tuple[str, int, str]] = []
    pos = 0
    for m in pattern.finditer(text):
        out.append(("text", text.count("\n", 0, pos), text[pos : m.start()]))
        body = m.group(1)
        lines = [ln for ln in body.splitlines()]
        indent = min((len(ln) - len(ln.lstrip()) for ln in lines if ln.strip()), default=0)
        out.append(
            ("console", text.count("\n", 0, m.start()) + 1, "\n".join(ln[indent:] for ln in lines))
        )
        pos = m.end()
    out.append(("text", text.count("\n", 0, pos), text[pos:]))
    if markdown:
        # A fence line closes a doctest's expected output, as a blank line would.
        out = [
            (k, n, re.sub(r"^```.*$", "", t, flags=re.MULTILINE) if k == "text" else t)
            for k, n, t in out
        ]
    return out


@contextlib.contextmanager
def import_path(*folders: str) -> Iterator[None]:
    """``folders`` first on the import path, for the duration."""
    saved = list(sys.path)
    sys.path[:0] = [os.path.abspath(f) for f in folders]
    importlib.invalidate_caches()
    try:
        yield
    finally:
        sys.path[:] = saved


def forget_modules_from(folder: Path) -> None:
    """Drops the modules imported from ``folder`` (a new process would not have them)."""
    for name, module in list(sys.modules.items()):
        where = getattr(module, "__file__", None)
        if where and Path(where).resolve().is_relative_to(folder.resolve()):
            del sys.modules[name]


def run_console(block: str, where: str, folder: Path) -> list[str]:
    """Runs the ``$ mapbench`` commands of one console block in ``folder`` (the working
    folder, holding nothing but what the page made); returns the mismatches."""
    problems = []
    commands: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        if line.startswith("$ "):
            commands.append((line[2:], []))
        elif commands:
            commands[-1][1].append(line)
        elif line.strip():
            problems.append(f"{where}: output before any command: {line!r}")
    checker = doctest.OutputChecker()
    for command, shown in commands:
        argv = shlex.split(command)
        env: dict[str, str] = {}
        while argv and re.fullmatch(r"[A-Z_]+=.*", argv[0]):
            key, _, value = argv.pop(0).partition("=")
            env[key] = value
        if set(env) - {"PYTHONPATH"}:
            problems.append(f"{where}: {command!r}: only PYTHONPATH=... may precede mapbench")
            continue
        if argv[0] != "mapbench":
            problems.append(f"{where}: {command!r}: console blocks run mapbench commands only")
            continue
        out, err = io.StringIO(), io.StringIO()
        forget_modules_from(folder)
        folders = env["PYTHONPATH"].split(os.pathsep) if "PYTHONPATH" in env else []
        with (
            import_path(*folders),
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
        ):
            code = main(argv[1:])
        got = out.getvalue() + (err.getvalue() if code else "")
        want = "\n".join(shown).strip() + "\n"
        if not checker.check_output(want, got.strip() + "\n", FLAGS):
            problems.append(f"{where}: $ {command} (exit {code})\nshown:\n{want}got:\n{got}")
        elif code and "mapbench: error:" not in want:
            problems.append(f"{where}: $ {command} failed (exit {code}):\n{got}")
    return problems


def link_shared_data(text: str, folder: Path) -> None:
    """Links each file a ``.. shared data: PATH`` comment names into ``folder``; skips the
    page when one is absent."""
    from conftest import SHARED_DATA

    for name in re.findall(r"^\.\. shared data: (\S+)$", text, re.MULTILINE):
        source = SHARED_DATA / name
        if not source.is_file():
            pytest.skip(f"needs {name} of the shared data folder {SHARED_DATA} (absent)")
        (folder / source.name).symlink_to(source)


def run_page(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    link_shared_data(text, Path.cwd())
    for name in re.findall(r"^\.\. literalinclude:: (\S+)", text, re.MULTILINE):
        shutil.copy(path.parent / name, Path.cwd() / Path(name).name)
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    globs: dict[str, object] = {"__name__": f"page_{path.stem}"}
    problems: list[str] = []
    report: list[str] = []
    for kind, line, piece in segments(text, markdown=path.suffix == ".md"):
        if kind == "console":
            problems += run_console(piece, f"{path.name}:{line}", Path.cwd())
            continue
        test = parser.get_doctest(piece, globs, path.name, str(path), line)
        with import_path(""):  # as in an interpreter started here
            runner.run(test, out=report.append, clear_globs=False)
    if runner.failures:
        problems.append("".join(report))
    return problems


@pytest.mark.parametrize("page", [*PAGES, ROOT / "README.md"], ids=lambda p: p.name)
def test_page_runs_as_written(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    try:
        problems = run_page(page)
    finally:
        forget_modules_from(tmp_path)
    assert not problems, "\n\n".join(problems)


def test_the_api_reference_lists_every_module() -> None:
    listed = set(re.findall(r"^\s+api/(\S+)\s*$", (DOCS / "api.rst").read_text(), re.MULTILINE))
    modules = {"mapbench"} | {
        info.name
        for info in pkgutil.walk_packages(mapbench.__path__, "mapbench.")
        if not info.name.split(".")[-1].startswith("_")
    }
    assert not modules - listed, (
        f"add a line 'api/NAME' to docs/api.rst for {sorted(modules - listed)}"
    )
    assert not listed - modules, (
        f"docs/api.rst lists modules that do not exist: {sorted(listed - modules)}"
    )


def test_console_blocks_are_checked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checker itself: a wrong output, a failing command shown as success, a
    non-mapbench command and a module imported from the folder without ``PYTHONPATH=.`` are
    all reported."""
    monkeypatch.chdir(tmp_path)
    assert run_console("$ mapbench worlds\n...\ncorridor  one long ...\n...", "t", tmp_path) == []
    assert run_console("$ mapbench worlds\nno such world", "t", tmp_path)
    assert run_console("$ mapbench worlds --describe nowhere\n...", "t", tmp_path)
    failed = "$ mapbench worlds --describe nowhere\nmapbench: error: ..."
    assert run_console(failed, "t", tmp_path) == []
    assert run_console("$ ls\n", "t", tmp_path)
    assert run_console("$ HOME=. mapbench worlds\n...", "t", tmp_path)
    (tmp_path / "blank_builder.py").write_text(
        "import numpy as np\n"
        "class Blank:\n"
        "    def __init__(self, grid, rig): self.shape = grid.shape\n"
        "    def integrate(self, pose, ranges_m): pass\n"
        "    def occupancy(self): return np.full(self.shape, 0.5, np.float32)\n"
    )
    main(["simulate", "corridor", "--duration", "2", "-o", "c.log"])
    build = "mapbench build blank_builder:Blank c.log -o b.yaml\nwrote b.yaml: ..."
    with import_path(""):
        importlib.import_module("blank_builder")  # as a page's Python would have
    problems = run_console(f"$ {build}", "t", tmp_path)
    assert len(problems) == 1 and "No module named 'blank_builder'" in problems[0]
    assert run_console(f"$ PYTHONPATH=. {build}", "t", tmp_path) == []
    forget_modules_from(tmp_path)
