"""Shared helpers of the table renderers: the results folder, loading, intervals, formats."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def load(rel: str) -> dict[str, Any]:
    return dict(json.loads((RESULTS / rel).read_text()))


def wilson(k: int, n: int) -> tuple[float, float]:
    from swarm_env.protocol import wilson

    return wilson(k, n)


def colliding(s: dict[str, Any]) -> int:
    if "collision_episodes" in s:
        return int(s["collision_episodes"])
    return round(float(s["collision_rate"]) * int(s["episodes"]))


def pct(x: float) -> str:
    return f"{100 * x:.2f}"


def seeds(s: dict[str, Any]) -> str:
    lo, hi = s["seeds"]
    return f"{lo:,}–{hi:,}"


def script(name: str) -> Any:
    """A study script of ``scripts/`` as a module (its table functions are the source of truth)."""
    spec = importlib.util.spec_from_file_location(f"_swarm_scripts_{name}", ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
