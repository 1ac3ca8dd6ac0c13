#!/usr/bin/env bash
# Installs mapbench with its test extras into .venv and runs every check CI runs:
# rustfmt, clippy, cargo test, ruff (lint and format) and pytest. Fails on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet '.[test]'

echo "== cargo fmt";    cargo fmt --all --check
echo "== cargo clippy"; cargo clippy --quiet --all-targets -- -D warnings
echo "== cargo test";   cargo test --quiet
# (Two commands: under set -e a failure on the left of && would not stop the script.)
echo "== ruff";         .venv/bin/ruff check .
echo "== ruff format";  .venv/bin/ruff format --check .
echo "== pytest";       .venv/bin/python -m pytest
