# shellcheck shell=bash
# Sourced by scripts/demo.sh and scripts/test.sh (from the repository root).
#
# swarm_python: sets PY to the Python to install into — the active virtual environment's
#   (VIRTUAL_ENV set), else the project's own venv ./.venv, created on first use — and puts that
#   environment's bin/ first on PATH, as activating it would. (maturin's PEP 517 backend runs the
#   `maturin` executable from PATH; without this a build from a venv that is not activated fails
#   with "FileNotFoundError: 'maturin'" on a machine with no other maturin.) A system Python
#   (Debian/Ubuntu, PEP 668 "externally managed") is never installed into. When
#   `python3 -m venv` is unavailable (Debian's python3-venv missing) and we are root with
#   apt-get, python3-venv is installed first.
# swarm_rllib_python: the same for the second environment, ./.venv-rllib (created on first use;
#   override with SWARM_ENV_RLLIB_VENV): Ray RLlib pins gymnasium 1.2.2, so it cannot share the
#   main environment (gymnasium 1.4).
# swarm_install EXTRAS: installs the project's dependencies (with EXTRAS, e.g. "test,rl"), then
#   builds the Rust extension and installs the project in editable mode, printing cargo's
#   progress. The dependencies are installed by uv (from PyPI, bootstrapped with pip into the
#   first environment): one download per package into uv's cache (~/.cache/uv, or
#   UV_CACHE_DIR), hard-linked into every venv on the same filesystem, so torch is downloaded
#   and stored once for both environments. SWARM_ENV_INSTALLER=pip uses pip instead.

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
  # (named by the interpreter the venv is based on: python3 may be a venv's, first on PATH)
  echo "== creating the venv $dir with $("$base" -c 'import sys; print(sys._base_executable)') ($("$base" --version 2>&1)) =="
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

# The environment's bin/ first on PATH (what `source bin/activate` does): build backends and
# tools run from PATH (maturin's PEP 517 backend calls `maturin`) find the environment's own.
swarm_use_env_path() {
  local bin
  bin=$(dirname "$PY")
  case ":$PATH:" in
    ":$bin:"*) ;;
    *) export PATH="$bin:$PATH" ;;
  esac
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
    swarm_die "swarm-env builds a Rust extension: install Rust (cargo ≥ 1.89) first, e.g. with rustup"
  export PY
  swarm_use_env_path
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
  swarm_use_env_path
}

# Sets SWARM_ENV_UV to the uv that installs the dependencies (empty with
# SWARM_ENV_INSTALLER=pip): the one already set (the first environment's, reused for the
# second), else the environment's own, else one installed into it with pip, else one on PATH.
swarm_uv() {
  if [ "${SWARM_ENV_INSTALLER:-uv}" = pip ]; then
    SWARM_ENV_UV=""
    return 0
  fi
  # TLS certificates from the system's store, as Debian's pip uses (uv's default is its own
  # bundle, which fails behind a proxy whose CA only the system store has).
  export UV_SYSTEM_CERTS="${UV_SYSTEM_CERTS:-1}"
  if [ -n "${SWARM_ENV_UV:-}" ] && [ -x "$SWARM_ENV_UV" ]; then
    return 0
  fi
  SWARM_ENV_UV="$(dirname "$PY")/uv"
  if [ ! -x "$SWARM_ENV_UV" ]; then
    if "$PY" -m pip --version >/dev/null 2>&1; then
      echo "== installing uv into $(dirname "$(dirname "$PY")") (pip) =="
      "$PY" -m pip install --disable-pip-version-check "uv==0.13.*"
    elif command -v uv >/dev/null 2>&1; then
      SWARM_ENV_UV=$(command -v uv)
    else
      swarm_die "$PY has neither pip nor uv: install one of them (or make the venv with python3 -m venv)"
    fi
  fi
  export SWARM_ENV_UV
}

# Installs packages (pip's arguments) into PY's environment, with uv or pip.
swarm_pip_install() {
  if [ -n "${SWARM_ENV_UV:-}" ]; then
    "$SWARM_ENV_UV" pip install --python "$PY" "$@"
  else
    "$PY" -m pip install --disable-pip-version-check "$@"
  fi
}

swarm_install() {
  local extras="$1"
  shift
  swarm_uv
  # Dependencies first (with the installer's download progress), read from pyproject.toml; the
  # build backend too, so the project build below can run without build isolation. Further
  # arguments (e.g. "-c constraints.txt") go to the installer.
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
  echo "== installing ${#deps[@]} dependencies (extras: ${extras:-none}) with ${SWARM_ENV_UV:-pip} =="
  swarm_pip_install "${deps[@]}" "$@"
  # The extension is an abi3 module (_core.abi3.so); an older per-version build left in the
  # tree (_core.cpython-3XX-….so) would take precedence on import: remove it.
  rm -f swarm_env/_core.cpython-*.so
  echo "== building the Rust extension (release build: ≈ 3–5 min on 2 idle cores the first time) =="
  # PyO3 configured for the venv's base interpreter (maturin's use-base-python): every venv made
  # from one Python builds the same extension, so the second reuses cargo's build of the first.
  export MATURIN_PEP517_USE_BASE_PYTHON="${MATURIN_PEP517_USE_BASE_PYTHON:-1}"
  # -v: pip passes cargo's "Compiling …" lines through, so the build shows its progress (uv's -v,
  # used only for a venv without pip, shows them among its own debug lines).
  if "$PY" -m pip --version >/dev/null 2>&1; then
    "$PY" -m pip install --disable-pip-version-check -v --no-deps --no-build-isolation -e .
  else
    "$SWARM_ENV_UV" pip install --python "$PY" -v --no-deps --no-build-isolation -e .
  fi
}
