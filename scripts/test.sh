#!/usr/bin/env bash
# Installs everything the test suite needs and runs all of it: the gates (rustfmt, clippy,
# ruff, mypy), the documentation build, the Rust core's tests (cargo test), the Python tests
# (pytest), including the RL extras (torch, SB3), and a packaging check (the abi3 wheel built
# by maturin into dist/, installed into a clean venv, run from there).
# Installs into the active virtual environment, else into the project venv ./.venv (created
# here), with uv (scripts/_install.sh); needs only cargo and python3 on PATH.
# Then a second environment, ./.venv-rllib, with Ray RLlib (ray[rllib] 2.61 pins gymnasium
# 1.2.2, the oldest gymnasium the package supports; the first environment resolves the newest,
# 1.4) and Tianshou (it pins pandas < 3): there tests/test_rllib.py (a real 2-node Ray
# cluster), tests/test_rllib_hosts.py (a head and a worker on two hosts: network namespaces,
# root) and the Tianshou tests are required, in the first they are skipped with that reason. The second venv is held to the first's torch, which uv hard-links
# from its cache: torch and its CUDA wheels (≈ 3.1 GB) are downloaded and stored once.
# What the second environment re-runs — the whole pytest suite, decided on measurement: the
# Rust core is tested once, in the first (cargo test; the hypothesis properties at their
# 1,000-example profile, 100 here); every Python test drives the envs through gymnasium's
# spaces and PettingZoo's API, many through SB3's or Ray's wrappers, so all of them depend on
# gymnasium's version, and the files that test nothing of it (expert, config, MPC reference,
# docs, stubs) take < 10 s of its ≈ 2–5 min (test_rllib.py ≈ 50–65 s, the SB3 training
# smoke runs ≈ 40–100 s, depending on load), plus ≈ 85–110 s for test_rllib_hosts.py (the
# two-host cluster; load averages 1–3).
# Measured from a fresh clone (Debian's python3 on the stock PATH, CI=true, empty
# uv/pip/cargo caches, 2 cores shared with other Rust builds, load ≈ 3.5):
# 3.81 GB received (eth0; uv's downloads 3.6 GB, torch's 3.1 GB of them), 7.1 GiB of venvs
# (one du over both: 6.5 + 0.6 GiB; uv's cache shares their files), green in 14.9 min
# (install and release build 2.0, gates 2.8, docs 0.2, cargo test 3.5, pytest 2.5, wheel 0.2,
# second venv 3.7). Four fresh-clone runs on those shared cores (load average 2.5–3.7; the
# caches empty or warm changes < 1 min): 12.7, 14.9, 16.8 and 18.1 min — the compile steps
# (release build, clippy, cargo test: ≈ 6–8 min) and the pytest runs scale with the load; idle
# cores not measured. Re-runs (venvs and cargo's build kept): ≈ 7 min.
# Set SWARM_ENV_SKIP_RLLIB_ENV=1 to skip the second environment.
# Any failure fails the script; pytest's "no tests collected" (exit 5) is a failure too.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_install.sh
t0=$SECONDS
phase() { echo "== [$((SECONDS - t0)) s] $* =="; }
swarm_python
# The project with its test, benchmark-reference, RL (torch comes with SB3) and docs extras.
swarm_install "test,bench,rl,marl,replay,docs"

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
# Debian's Chromium for tests/test_replay_viewer.py (a replay in Rerun's web viewer, screenshotted
# headless); as root with apt-get (CI) it is installed when missing, else the test needs it on PATH.
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "== chromium (for tests/test_replay_viewer.py) is missing: installing it (apt-get) =="
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y chromium
fi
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
  swarm_install "test,bench,rl,marl,replay,rllib,tianshou" -c "$constraints"
  "$PY" -c 'import gymnasium; v = gymnasium.__version__; assert v.startswith("1.2."), f"expected gymnasium 1.2.x, got {v}"'
  # The RLlib tests (a real 2-node cluster; tests/test_rllib_hosts.py: a head and a worker in
  # two network namespaces, made with iproute2's `ip netns` as root — CI runs as root, and
  # SWARM_ENV_REQUIRE_ALL=1 turns its skip where they cannot be made into a failure) must run
  # here: a missing ray fails them. The property-based tests run their dev profile (100
  # examples) here: they test the Rust core, which the first environment already gave ≥ 1,000
  # examples per strategy.
  # (/usr/sbin is not on the stock PATH that CI runs with; the test looks there too.)
  if ! PATH="$PATH:/usr/sbin:/sbin" command -v ip >/dev/null 2>&1 && [ "$(id -u)" -eq 0 ] &&
    command -v apt-get >/dev/null 2>&1; then
    echo "== iproute2 (ip netns, for tests/test_rllib_hosts.py) is missing: installing it (apt-get) =="
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y iproute2
  fi
  export SWARM_ENV_REQUIRE_RLLIB=1 HYPOTHESIS_PROFILE=dev
  run_pytest tests
fi
phase "all passed"
