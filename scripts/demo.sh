#!/usr/bin/env bash
# Installs swarm-env and runs the main job: the paper scenario, its metrics and figures (./out).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet -e .
swarm-env demo "$@"
