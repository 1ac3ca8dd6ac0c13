"""Sphinx configuration of the mapbench documentation (``bash scripts/docs.sh`` builds it into
``site/``, warnings as errors).

The API pages (``api/<module>.rst``) are written at build time, one for each ``api/<module>``
line of ``api.rst``'s table of contents, so adding a module is one line there.
"""

from __future__ import annotations

import importlib
import re
import sys
import types
from pathlib import Path
from typing import Any

import mapbench

project = "mapbench"
author = "the mapbench authors"
project_copyright = "the mapbench authors"
release = version = mapbench.__version__

extensions = ["sphinx.ext.autodoc", "numpydoc"]

root_doc = "index"
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_title = f"mapbench {release}"
html_theme_options = {"description": "benchmarking occupancy-grid map building"}

# Every cross reference must resolve: an unresolved one is a warning, and the build turns
# warnings into errors (-W). Other projects' names cannot be checked offline (no intersphinx):
# they are accepted as written.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|pandas|pd|matplotlib|scipy|dask|distributed|shapely|rosbags)(\..*)?"),
    (r"py:.*", r"(os|pathlib|collections|typing|enum|sqlite3|argparse|concurrent|json)\..*"),
]

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
# numpydoc's Parameters sections give the types; the signatures stay short.
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# A References section need not be cited in the text (numpydoc lists it as it is); a citation
# that is cited and missing still fails.
suppress_warnings = ["ref.citation"]

_HERE = Path(__file__).parent


def _api_modules() -> list[str]:
    """The modules listed in api.rst's toctree, in order."""
    return re.findall(r"^\s+api/(\S+)\s*$", (_HERE / "api.rst").read_text(), re.MULTILINE)


def _page(name: str) -> str:
    """The page of one module: its docstring and members (``__all__`` where it has one); a
    package's page documents only what it defines and lists its exports, linked to where
    they are documented."""
    module = importlib.import_module(name)
    lines = [name, "=" * len(name), "", f".. automodule:: {name}"]
    if hasattr(module, "__path__"):
        lines.append("   :ignore-module-all:")
        # What the package exports from its modules (constants have no home of their own).
        exports = [
            (n, home)
            for n in getattr(module, "__all__", ())
            if (home := _home(f"{name}.{n}")) and home.rsplit(".", 1)[0] != name
        ]
        if exports:
            lines += ["", "Exports", "-------", ""]
            lines += [f"- :py:obj:`{n} <{home}>`" for n, home in exports]
    return "\n".join(lines) + "\n"


def _write_api_pages(app: Any) -> None:
    folder = _HERE / "api"
    folder.mkdir(exist_ok=True)
    for name in _api_modules():
        path = folder / f"{name}.rst"
        text = _page(name)
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)


def _home(name: str) -> str | None:
    """Where the object named ``name`` (``package.attr...``) is defined, as
    ``module.qualname`` (a module's own name for a module); ``None`` when it imports
    nowhere."""
    parts = name.split(".")
    # Attributes first: a package's ``simulate`` is the function it exports, not its module.
    for cut in [*range(len(parts) - 1, 0, -1), len(parts)]:
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                # A dataclass field without a default is not a class attribute.
                fields = getattr(obj, "__dataclass_fields__", {})
                if attr in fields and attr == parts[-1]:
                    return f"{_home_of(obj)}.{attr}"
                return None
            obj = getattr(obj, attr)
        return _home_of(obj) or name
    return None


def _home_of(obj: Any) -> str | None:
    if isinstance(obj, types.ModuleType):
        return obj.__name__
    module = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    return f"{module}.{qualname}" if module and qualname else None


def _resolve(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """A Python reference Sphinx did not find: one that names an object by where it is
    exported (``mapbench.metrics.score``, as users write it) links to where it is
    documented; one that names a real object outside the reference (private, or not in its
    module's ``__all__``, or an instance attribute of the class it is written in) is shown as
    code, unlinked; one whose name exists nowhere in mapbench (renamed or deleted) stays
    unresolved and fails the build."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    here, klass = node.get("py:module"), node.get("py:class")
    # As Python would look the name up: in the class, the module, the packages above it.
    candidates = [target]
    if here:
        parts = here.split(".")
        candidates[:0] = [f"{'.'.join(parts[:i])}.{target}" for i in range(len(parts), 0, -1)]
        if klass:
            candidates.insert(0, f"{here}.{klass}.{target}")
    domain = env.get_domain("py")
    for name in candidates:
        home = _home(name)
        if home is None:
            continue
        if home in domain.objects:
            return domain.resolve_any_xref(env, node["refdoc"], app.builder, home, node, contnode)[
                0
            ][1]
        return contnode
    # A docstring re-exported into another module's page is read in that module's context:
    # a bare name of its own module is found among the package's modules.
    if "." not in target and any(
        name.startswith("mapbench.") and hasattr(module, target)
        for name, module in list(sys.modules.items())
    ):
        return contnode
    # An instance attribute (set in __init__) cannot be looked up on its class.
    if node["reftype"] == "attr" and klass:
        return contnode
    return None


def setup(app: Any) -> None:
    app.connect("builder-inited", _write_api_pages)
    app.connect("missing-reference", _resolve)
