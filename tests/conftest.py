import importlib
import os

import matplotlib

matplotlib.use("Agg")  # render_mode="human" must work headless in tests

import pytest


def require(module: str):
    """Imports an optional dependency. Without it the test is skipped — unless
    SWARM_ENV_REQUIRE_ALL=1 (set by .ci/run), where a missing dependency fails the test
    instead of letting a skip pass as success."""
    if os.environ.get("SWARM_ENV_REQUIRE_ALL") == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module)
