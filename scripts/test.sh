#!/usr/bin/env bash
# Installs everything the test suite needs and runs all of it: the gates (rustfmt, clippy,
# ruff, mypy), the documentation build, the Rust core's tests (cargo test), the Python tests
# (pytest), including the RL extras (torch, SB3), and a packaging check (the wheel built by
# maturin, installed into a clean venv, run from there).
# Installs into the active virtual environment, else into the project venv ./.venv (created
# here). The first run downloads ≈ 5.8 GB (torch with its CUDA wheels) and takes ≈ 10 min
# to install and build, plus ≈ 15 min of tests on 2 cores.
# Then the whole pytest suite again in a second environment, ./.venv-rllib, with Ray RLlib
# (ray[rllib] 2.61 pins gymnasium 1.2.2, the oldest gymnasium the package supports; the first
# environment resolves the newest, 1.4): there tests/test_rllib.py (a real 2-node Ray cluster)
# is required, in the first it is skipped with that reason. Torch comes from pip's cache (if
# pip caches), the extension's build reuses cargo's target/. Measured: 8.7 min to install and
# build without a pip cache, ≈ 16 min of tests on the loaded 2-core machine.
# Set SWARM_ENV_SKIP_RLLIB_ENV=1 to skip this part.
# Any failure fails the script; pytest's "no tests collected" (exit 5) is a failure too.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_install.sh
t0=$SECONDS
phase() { echo "== [$((SECONDS - t0)) s] $* =="; }
swarm_python
# The project with its test, benchmark-reference, RL (torch comes with SB3) and docs extras.
swarm_install "test,bench,rl,docs"

# The gates (CONTRIBUTING.md, "Gates"); .pre-commit-config.yaml runs the same commands.
phase "gates: rustfmt, clippy, ruff check, ruff format, mypy --strict (rules in Cargo/pyproject.toml)"
gate_start=$SECONDS
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
"$PY" -m ruff check .
"$PY" -m ruff format --check .
"$PY" -m mypy # [tool.mypy]: strict, the whole swarm_env package
echo "gates passed in $((SECONDS - gate_start)) s"

# The documentation site, warnings as errors (docs/_build/html).
phase "docs"
bash scripts/docs.sh --no-install

phase "cargo test (swarm-core)"
cargo test --locked

phase "pytest"
# Optional dependencies must be present here: a missing one fails instead of skipping.
export SWARM_ENV_REQUIRE_ALL=1
export MPLBACKEND=Agg
# Property-based tests run their CI profile (≥ 1,000 examples per strategy).
export HYPOTHESIS_PROFILE=ci
run_pytest() {
  "$PY" -c 'import gymnasium, sys; print(f"== pytest with gymnasium {gymnasium.__version__} ({sys.prefix}) ==")'
  set +e
  "$PY" -m pytest "$@" -q
  local status=$?
  set -e
  if [ "$status" -eq 5 ]; then
    echo "pytest collected no tests: failing" >&2
    exit 1
  fi
  if [ "$status" -ne 0 ]; then
    exit "$status"
  fi
}
run_pytest tests

phase "packaging: the wheel (dist/), installed into a clean venv"
bash scripts/check_wheel.sh "$PY"

if [ "${SWARM_ENV_SKIP_RLLIB_ENV:-0}" != "1" ]; then
  phase "second environment: gymnasium 1.2.2 with Ray RLlib (.venv-rllib)"
  # One torch for both environments: the second is held to the first's version, which uv links
  # from its cache (nothing downloaded or stored twice).
  constraints=$(mktemp)
  trap 'rm -f "$constraints"' EXIT
  "$PY" -c 'import importlib.metadata as m; print("torch==" + m.version("torch"))' >"$constraints"
  swarm_rllib_python
  swarm_install "test,bench,rl,rllib" -c "$constraints"
  "$PY" -c 'import gymnasium; v = gymnasium.__version__; assert v.startswith("1.2."), f"expected gymnasium 1.2.x, got {v}"'
  # The RLlib tests (a real 2-node cluster) must run here: a missing ray fails them. The
  # property-based tests run their dev profile (100 examples) here: they test the Rust core,
  # which the first environment already gave ≥ 1,000 examples per strategy.
  export SWARM_ENV_REQUIRE_RLLIB=1 HYPOTHESIS_PROFILE=dev
  run_pytest tests
fi
phase "all passed"
