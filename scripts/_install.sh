# shellcheck shell=bash
# Sourced by scripts/demo.sh and scripts/test.sh (from the repository root).
#
# swarm_python: sets PY to the Python to install into — the active virtual environment's
#   (VIRTUAL_ENV set), else the project's own venv ./.venv, created on first use. A system
#   Python (Debian/Ubuntu, PEP 668 "externally managed") is never installed into. When
#   `python3 -m venv` is unavailable (Debian's python3-venv missing) and we are root with
#   apt-get, python3-venv is installed first.
# swarm_rllib_python: sets PY to the second environment's Python, ./.venv-rllib (created on
#   first use; override with SWARM_ENV_RLLIB_VENV): Ray RLlib pins gymnasium 1.2.2, so it cannot
#   share the main environment (gymnasium 1.4); the suite runs in both.
# swarm_install EXTRAS: installs the project's dependencies (with EXTRAS, e.g. "test,rl"),
#   then builds the Rust extension and installs the project in editable mode, printing
#   cargo's progress.

swarm_die() {
  echo "error: $*" >&2
  exit 1
}

swarm_base_python() {
  local py
  for py in python3 python3.13 python3.12 python3.11 python; do
    if command -v "$py" >/dev/null 2>&1 &&
      "$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
      echo "$py"
      return 0
    fi
  done
  swarm_die "swarm-env needs Python ≥ 3.11 (python3 --version: $(python3 --version 2>&1 || echo none))"
}

swarm_make_venv() {
  local base dir="${1:-.venv}"
  base=$(swarm_base_python)
  echo "== creating the venv $dir with $(command -v "$base") ($("$base" --version 2>&1)) =="
  if "$base" -m venv "$dir" 2>/tmp/swarm-env-venv.err; then
    return 0
  fi
  rm -rf "$dir"
  if grep -qi "ensurepip\|venv" /tmp/swarm-env-venv.err && command -v apt-get >/dev/null 2>&1 &&
    [ "$(id -u)" -eq 0 ]; then
    local ver
    ver=$("$base" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    echo "== python3 -m venv is unavailable: installing Debian's python${ver}-venv (apt-get) =="
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y "python${ver}-venv" ||
      DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv
    "$base" -m venv "$dir" || swarm_die "cannot create $dir even after installing python3-venv"
  else
    cat /tmp/swarm-env-venv.err >&2
    swarm_die "cannot create a virtual environment with '$base -m venv' (on Debian/Ubuntu: apt-get install python3-venv)"
  fi
}

swarm_python() {
  if [ -n "${VIRTUAL_ENV:-}" ] && [ -x "$VIRTUAL_ENV/bin/python" ]; then
    PY="$VIRTUAL_ENV/bin/python"
    echo "== using the active virtual environment $VIRTUAL_ENV =="
  else
    if [ ! -x .venv/bin/python ]; then
      swarm_make_venv
    else
      echo "== using the project venv .venv =="
    fi
    PY="$PWD/.venv/bin/python"
  fi
  command -v cargo >/dev/null 2>&1 ||
    swarm_die "swarm-env builds a Rust extension: install Rust (cargo ≥ 1.85) first, e.g. with rustup"
  export PY
}

swarm_rllib_python() {
  local dir="${SWARM_ENV_RLLIB_VENV:-.venv-rllib}"
  if [ ! -x "$dir/bin/python" ]; then
    swarm_make_venv "$dir"
  else
    echo "== using the RLlib venv $dir =="
  fi
  PY="$(cd "$dir" && pwd)/bin/python"
  export PY
}

swarm_install() {
  local extras="$1"
  "$PY" -m pip install --upgrade pip
  # Dependencies first (with pip's download progress), read from pyproject.toml; the build
  # backend too, so the project build below can run without build isolation.
  local deps
  mapfile -t deps < <("$PY" - "$extras" <<'EOF'
import sys
import tomllib

with open("pyproject.toml", "rb") as f:
    doc = tomllib.load(f)
deps = list(doc["project"]["dependencies"]) + list(doc["build-system"]["requires"])
for extra in filter(None, sys.argv[1].split(",")):
    deps += doc["project"]["optional-dependencies"][extra]
print("\n".join(deps))
EOF
  )
  echo "== installing ${#deps[@]} dependencies (extras: ${extras:-none}) =="
  "$PY" -m pip install "${deps[@]}"
  # The extension is an abi3 module (_core.abi3.so); an older per-version build left in the
  # tree (_core.cpython-3XX-….so) would take precedence on import: remove it.
  rm -f swarm_env/_core.cpython-*.so
  echo "== building the Rust extension (release build: ≈ 3–5 min on 2 idle cores the first time) =="
  # -v: pip passes cargo's "Compiling …" lines through, so the build shows its progress.
  "$PY" -m pip install -v --no-deps --no-build-isolation -e .
}
