#!/usr/bin/env bash
# Builds the abi3 wheel with maturin into dist/ (one wheel for every CPython ≥ 3.11 on this
# platform: the artefact a user installs with `pip install dist/swarm_env-*.whl`, no Rust
# needed), installs it (non-editable; with pip, as a user would, or with the uv that
# SWARM_ENV_UV names, as scripts/test.sh does) into a fresh venv with only its own
# dependencies, and runs `swarm-env demo` and a smoke test from outside the source tree, so
# nothing of the repository is importable. Usage: scripts/check_wheel.sh [PYTHON] (PYTHON must
# have maturin; scripts/test.sh passes the project venv's). SWARM_ENV_WHEEL_DIR overrides dist/.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python3}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
maturin=$(dirname "$PY")/maturin
[ -x "$maturin" ] || maturin=maturin
dist="${SWARM_ENV_WHEEL_DIR:-dist}"
mkdir -p "$dist"
dist=$(cd "$dist" && pwd)
rm -f "$dist"/swarm_env-*.whl
# PyO3 configured for the base interpreter, as scripts/_install.sh's editable build is: cargo
# reuses that build instead of compiling the bindings again.
base=$("$PY" -c 'import os, sys; print(os.path.realpath(sys._base_executable))')
"$maturin" build --release --locked --interpreter "$base" --out "$dist"
wheel=$(ls "$dist"/swarm_env-*.whl)
echo "built $wheel"
case "$(basename "$wheel")" in
  *-abi3-*) ;;
  *) echo "the wheel is not abi3: $(basename "$wheel")" >&2; exit 1 ;;
esac
"$PY" -m venv "$work/venv"
if [ -n "${SWARM_ENV_UV:-}" ] && [ -x "$SWARM_ENV_UV" ]; then
  # From scripts/test.sh: uv, so the wheel's dependencies come from the cache the project venv
  # was installed from (not downloaded again); pip still checks what it installed.
  "$SWARM_ENV_UV" pip install --python "$work/venv/bin/python" "$wheel"
else
  "$work/venv/bin/python" -m pip install "$wheel"
fi
"$work/venv/bin/python" -m pip check
cd "$work"
"$work/venv/bin/swarm-env" demo --out "$work/out"
test -s "$work/out/metrics.json"
"$work/venv/bin/python" - <<'PYEOF'
import pathlib

import gymnasium as gym
import numpy as np
import pettingzoo

import swarm_env

root = pathlib.Path(swarm_env.__file__).resolve().parent
assert "site-packages" in root.parts, f"imported from the source tree: {root}"
assert (root / "py.typed").exists() and (root / "_core.pyi").exists()
env = swarm_env.parallel_env("random")
obs, _ = env.reset(seed=0)
steps = 0
while env.agents:
    env.step({a: env.action_space(a).sample() for a in env.agents})
    steps += 1
assert steps >= 1 and "min_obstacle_distance_m" in env.metrics()
g = gym.make("swarm_env/Swarm-v0", render_mode="rgb_array")
g.reset(seed=0)
assert g.render().shape == (400, 800, 3)
p = pettingzoo.make("parallel", "swarm_env/Swarm-v0")
p.reset(seed=1)
print(f"wheel smoke test: ok ({swarm_env.__version__} from {root})")
PYEOF
