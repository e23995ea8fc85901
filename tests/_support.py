"""Helpers shared by the tests."""

import importlib
import os

import pytest


def require(module: str):
    """Imports an optional dependency. Without it the test is skipped — unless
    SWARM_ENV_REQUIRE_ALL=1 (set by scripts/test.sh, so CI), where a missing dependency fails
    the test instead of letting a skip pass as success."""
    if os.environ.get("SWARM_ENV_REQUIRE_ALL") == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module)


def require_rllib(module: str, reason: str | None = None):
    """Imports a dependency of the rllib extra (ray[rllib] 2.61 pins gymnasium 1.2.2, so it
    lives in scripts/test.sh's second venv, .venv-rllib). Without it the whole module is
    skipped with the reason — unless SWARM_ENV_REQUIRE_RLLIB=1 (that second venv), where a
    missing one fails here: that environment must have it."""
    if os.environ.get("SWARM_ENV_REQUIRE_RLLIB") == "1":
        return importlib.import_module(module)
    return pytest.importorskip(
        module,
        reason=reason
        or (
            f"{module} is not installed here (pip install 'swarm-env[rllib]'; scripts/test.sh runs the "
            "RLlib tests in its second venv .venv-rllib with SWARM_ENV_REQUIRE_RLLIB=1)"
        ),
    )
