"""Tables of the learned policies (aggregates of baselines/aggregate.py)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable

from ._common import RESULTS, ROOT

sys.path.insert(0, str(ROOT / "baselines"))
from aggregate import FIGURES, cell


def _learned(rel: str, keys: Iterable[str]) -> list[str]:
    rows = json.loads((RESULTS / rel).read_text())
    names = {k: n for k, n, _ in FIGURES}
    fmts = {k: f for k, _, f in FIGURES}
    keys = [k for k in keys if any(math.isfinite(r[k]["mean"]) for r in rows)]
    lines = ["| policy | runs | " + " | ".join(names[k] for k in keys) + " |", "|---|---|" + "---|" * len(keys)]
    for r in rows:
        lines.append(f"| {r['label']} | {r['runs']} | " + " | ".join(cell(r[k], fmts[k]) for k in keys) + " |")
    lines.append("")
    lines.append(f"*Rendered from [`docs/results/{rel}`](docs/results/{rel}).*")
    return lines


COMPACT = ("collision_rate", "formation_rms_m", "min_obstacle_distance_continuous_m", "inference_us_per_step")
ALL = tuple(k for k, _, _ in FIGURES)


TABLES: dict[str, Callable[[], list[str]]] = {
    "learned": lambda: _learned("learned/summary.json", COMPACT),
    "learned-full": lambda: _learned("learned/summary.json", ALL),
    "learned-hard-full": lambda: _learned("learned/summary_hard.json", ALL),
    "learned-quadrotor": lambda: _learned("learned/summary_quadrotor.json", ALL),
    "learned-field": lambda: _learned("learned/summary_field.json", ALL),
}
