#!/usr/bin/env bash
# The wheel a user without Rust installs: builds mapbench's abi3 wheel, installs it (binary
# packages only, so nothing is compiled) in a new venv whose PATH has no cargo or rustc, and
# runs there, from a folder outside the checkout, what the README says needs no Rust: the
# mapbench commands (describe a world, then a short simulate, build and score). Fails on the
# first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

started=$SECONDS
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python=.venv/bin/python
[ -x "$python" ] || python=$(command -v python3)

echo "== wheel: build"
"$python" -m pip wheel . --no-deps --quiet --wheel-dir "$work/dist"
wheel=$(echo "$work"/dist/mapbench-*.whl)
case "$(basename "$wheel")" in
  *-abi3-*) echo "built $(basename "$wheel") in $((SECONDS - started)) s" ;;
  *) echo "wheel_check: $(basename "$wheel") is not an abi3 wheel" >&2; exit 1 ;;
esac

# The same PATH less every folder holding a Rust toolchain.
rustless=""
IFS=: read -ra dirs <<<"$PATH"
for d in "${dirs[@]}"; do
  if [ -e "$d/cargo" ] || [ -e "$d/rustc" ] || [ -e "$d/rustup" ]; then continue; fi
  rustless="${rustless:+$rustless:}$d"
done

echo "== wheel: install in a new venv without cargo"
python3 -m venv "$work/venv"
export PATH="$work/venv/bin:$rustless"
export VIRTUAL_ENV="$work/venv"
if command -v cargo >/dev/null || command -v rustc >/dev/null; then
  echo "wheel_check: cargo is still on the PATH: $PATH" >&2
  exit 1
fi
t=$SECONDS
python -m pip install --quiet --no-compile --only-binary=:all: "$wheel"
echo "installed in $((SECONDS - t)) s"

echo "== wheel: run"
t=$SECONDS
mkdir "$work/run"
cd "$work/run"
python - "$work/venv" <<'PY'
import sys
from pathlib import Path

import mapbench
import mapbench._core

venv = Path(sys.argv[1]).resolve()
for module in (mapbench, mapbench._core):
    where = Path(module.__file__).resolve()
    if venv not in where.parents:
        sys.exit(f"wheel_check: {module.__name__} comes from {where}, not the wheel's venv")
print(f"mapbench {mapbench.__version__} from {Path(mapbench.__file__).parent}")
PY
mapbench worlds --describe star
mapbench simulate star --duration 60 -o star.log
mapbench build log-odds star.log -o star-log-odds.yaml
mapbench score star star-log-odds.yaml --plot star-log-odds.png
test -s star-log-odds.png
echo "ran in $((SECONDS - t)) s"
echo "wheel_check: the wheel installs and runs without Rust ($((SECONDS - started)) s in all)"
