#!/usr/bin/env bash
# Fuzzes each map and log reader with atheris (libFuzzer) for SECONDS seconds (default 30), one
# after the other (six harnesses: 2 minutes at CI's 20 s), from seed corpora made at run time
# from the shared real maps and logs and small bags written there (fuzz/seeds.py; nothing is
# copied into the repo). Installs the `fuzz` extra's requirements (pyproject.toml) into .venv
# when absent. Exits non-zero on the first finding, with the input libFuzzer saved (crash-*,
# in the scratch folder printed). Usage: bash fuzz/run.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
py=.venv/bin/python
if ! "$py" -c "import atheris" 2>/dev/null; then
  reqs=$("$py" - <<'PY'
try:
    import tomllib
except ImportError:  # Python 3.10: tomli, a dependency of mapbench there
    import tomli as tomllib
with open("pyproject.toml", "rb") as f:
    print(" ".join(tomllib.load(f)["project"]["optional-dependencies"]["fuzz"]))
PY
)
  # shellcheck disable=SC2086
  "$py" -m pip install --quiet $reqs
fi
scratch=$(mktemp -d -t mapbench-fuzz-XXXXXX)
export MAPBENCH_FUZZ_SCRATCH="$scratch"
echo "== fuzz: scratch folder $scratch"
"$py" fuzz/seeds.py "$scratch/seeds" >/dev/null
for harness in yaml pgm image npz log bag; do
  echo "== fuzz $harness for ${seconds}s"
  mkdir -p "$scratch/corpus-$harness" "$scratch/out-$harness"
  # The first folder gets libFuzzer's new inputs; the seeds are only read. One input may take
  # 10 s and the process 2 GiB (the readers cap their decoding at 64 MiB here).
  (cd "$scratch/out-$harness" && "$OLDPWD/$py" "$OLDPWD/fuzz/fuzz_$harness.py" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
    -print_final_stats=1 "$scratch/corpus-$harness" "$scratch/seeds/$harness" 2>&1 | tail -n 12)
done
rm -rf "$scratch"  # kept only when there is a finding, for its crash-* input
echo "== fuzz: no finding"
