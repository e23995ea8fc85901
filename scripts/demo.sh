#!/usr/bin/env bash
# Installs swarm-env and runs the main job: the paper scenario, its metrics and figures (./out).
# Installs into the active virtual environment, else into the project venv ./.venv (created
# here; a PEP 668 system Python is never touched). Downloads ≈ 60 MB of Python packages and
# builds the Rust extension: ≈ 4–6 min on 2 cores the first time, seconds afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_install.sh
swarm_python
swarm_install ""
"$(dirname "$PY")/swarm-env" demo "$@"
