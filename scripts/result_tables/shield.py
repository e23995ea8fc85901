"""Tables of the safety shield."""

from __future__ import annotations

import json
from collections.abc import Callable

from ._common import RESULTS

SHIELD_POLICIES = {
    "zero": "zero actions (cruise straight)",
    "random": "random",
    "repulsion": "`repulsion` expert ablation",
}


def shield_table() -> list[str]:
    rel = "shield/random_100ep_seed0.json"
    rows = json.loads((RESULTS / rel).read_text())
    lines = [
        "| policy | shield | colliding episodes | contacts | min obstacle distance, continuous (m) "
        "| intervention rate | infeasible rate |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        k = round(r["collision_rate"] * r["episodes"])
        on = "on" if r["shielded"] else "off"
        extra = f"{r['intervention_rate']:.3f} | {r['infeasible_rate']:.3f}" if r["shielded"] else "– | –"
        lines.append(
            f"| {SHIELD_POLICIES.get(r['policy'], r['policy'])} | {on} | {k} / {r['episodes']} | {r['contacts']} "
            f"| {r['min_obstacle_distance_continuous_m']:.2f} | {extra} |"
        )
    lines += ["", f"*Rendered from [`docs/results/{rel}`](docs/results/{rel}).*"]
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {"shield-effect": shield_table}
