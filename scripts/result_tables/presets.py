"""Tables of the `quadrotor` and `field` presets' held-out sets."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ._common import RESULTS, colliding, load, pct, script, wilson


def field_table() -> list[str]:
    field_eval = script("field_eval")
    lines = list(field_eval.table_rows(RESULTS / "field" / "heldout"))
    lines += ["", "*Rendered from [`docs/results/field/heldout/`](docs/results/field/heldout/).*"]
    return lines


def quadrotor_table() -> list[str]:
    lines = [
        "| expert | dynamics | colliding episodes (95 % Wilson) | min obstacle distance, continuous (m) "
        "| min inter-drone distance (m) | formation RMS (m) |",
        "|---|---|---|---|---|---|",
    ]
    for policy in ("pso-mpc", "pso-mpc-paper"):
        for dynamics, scenario in (("quadrotor", "quadrotor"), ("point mass", "random")):
            s = load(f"quadrotor/heldout/eval_{policy}_{scenario}_1000ep_seed7000000.json")
            k, n = colliding(s), int(s["episodes"])
            lo, hi = wilson(k, n)

            def ms(key: str, s: dict[str, Any] = s) -> str:
                return f"{s[key]['mean']:.2f} ± {s[key]['std']:.2f}"

            lines.append(
                f"| `{policy}` | {dynamics} | {k} / {n:,} ({pct(lo)}–{pct(hi)} %) "
                f"| {ms('min_obstacle_distance_continuous_m')} | {ms('min_interdrone_distance_m')} "
                f"| {ms('formation_rms_m')} |"
            )
    lines += ["", "*Rendered from [`docs/results/quadrotor/heldout/`](docs/results/quadrotor/heldout/).*"]
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {
    "field-heldout": field_table,
    "quadrotor-heldout": quadrotor_table,
}
