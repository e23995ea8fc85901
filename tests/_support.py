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
