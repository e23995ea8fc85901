#!/usr/bin/env bash
# Builds the documentation site into docs/_build/html with warnings as errors (Sphinx, furo,
# MyST; the API reference by sphinx-autoapi from the sources and swarm_env/_core.pyi).
#
#   bash scripts/docs.sh               # installs the package with its docs extra, then builds
#   bash scripts/docs.sh --no-install  # builds with what the venv has (scripts/test.sh does this)
#
# Installs into the active virtual environment, else into the project venv ./.venv (as
# scripts/test.sh). The package itself is needed: the CLI help, the configuration tables and
# the environment summary are generated from it (docs/_ext/swarm_docs.py).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_install.sh
swarm_python
if [ "${1:-}" != "--no-install" ]; then
  swarm_install "docs"
fi
echo "== docs: sphinx -W (warnings are errors) =="
start=$SECONDS
rm -rf docs/_build/html docs/api
# -E: a fresh environment every time (no stale pages); -n is not used: references to
# numpy/torch types have no inventory offline.
"$PY" -m sphinx -b html -W --keep-going -E -q docs docs/_build/html
echo "docs built in $((SECONDS - start)) s: docs/_build/html/index.html"
