#!/usr/bin/env bash
# Installs everything the test suite needs and runs all of it: the Rust core's tests
# (cargo test) and the Python tests (pytest), including the RL extras (torch, SB3).
# Any failure fails the script; pytest's "no tests collected" (exit 5) is a failure too.
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --upgrade pip
# The project with its test, benchmark-reference and RL extras (torch comes with SB3).
python3 -m pip install --quiet -e ".[test,bench,rl]"

echo "== cargo test (swarm-core) =="
cargo test --locked

echo "== pytest =="
# Optional dependencies must be present here: a missing one fails instead of skipping.
export SWARM_ENV_REQUIRE_ALL=1
export MPLBACKEND=Agg
set +e
python3 -m pytest tests -q
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "pytest collected no tests: failing" >&2
  exit 1
fi
exit "$status"
