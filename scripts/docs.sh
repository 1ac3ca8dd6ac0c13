#!/usr/bin/env bash
# Builds the documentation site from docs/ into site/ with Sphinx and numpydoc. Warnings are
# errors: a broken cross reference, a docstring numpydoc cannot parse or a page outside the
# table of contents fails the build. Installs the `docs` extra of pyproject.toml into .venv
# (made by scripts/test.sh, or made here), without reinstalling mapbench when it is there.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
fi
.venv/bin/python -c 'import mapbench' 2>/dev/null || .venv/bin/python -m pip install --quiet .
.venv/bin/python - <<'PY' >.venv/docs-requirements.txt
import sys

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib
with open("pyproject.toml", "rb") as f:
    print("\n".join(tomllib.load(f)["project"]["optional-dependencies"]["docs"]))
PY
.venv/bin/python -m pip install --quiet -r .venv/docs-requirements.txt

echo "== docs: sphinx-build -W (into site/)"
rm -rf site
.venv/bin/python -m sphinx -W --keep-going -n -E -q -b html docs site
echo "docs: built site/index.html"
