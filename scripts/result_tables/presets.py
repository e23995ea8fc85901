"""Tables of the `quadrotor` and `field` presets: held-out sets, step responses, speed."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from decimal import ROUND_HALF_UP, Decimal
from typing import Any

from ._common import RESULTS, colliding, load, pct, script, wilson


def field_table(directory: str = "heldout_12000000") -> list[str]:
    field_eval = script("field_eval")
    lines = list(field_eval.table_rows(RESULTS / "field" / directory))
    lines += ["", f"*Rendered from [`docs/results/field/{directory}/`](docs/results/field/{directory}/).*"]
    return lines


def quadrotor_table(directory: str = "heldout_10000000", seed: int = 10_000_000) -> list[str]:
    lines = [
        "| expert | dynamics | colliding episodes (95 % Wilson) | min obstacle distance, continuous (m) "
        "| min inter-drone distance (m) | formation RMS (m) |",
        "|---|---|---|---|---|---|",
    ]
    for policy in ("pso-mpc", "pso-mpc-paper"):
        for dynamics, scenario in (("quadrotor", "quadrotor"), ("point mass", "random")):
            s = load(f"quadrotor/{directory}/eval_{policy}_{scenario}_1000ep_seed{seed}.json")
            k, n = colliding(s), int(s["episodes"])
            lo, hi = wilson(k, n)

            def ms(key: str, s: dict[str, Any] = s) -> str:
                return f"{s[key]['mean']:.2f} ± {s[key]['std']:.2f}"

            lines.append(
                f"| `{policy}` | {dynamics} | {k} / {n:,} ({pct(lo)}–{pct(hi)} %) "
                f"| {ms('min_obstacle_distance_continuous_m')} | {ms('min_interdrone_distance_m')} "
                f"| {ms('formation_rms_m')} |"
            )
    lines += ["", f"*Rendered from [`docs/results/quadrotor/{directory}/`](docs/results/quadrotor/{directory}/).*"]
    return lines


def _sections(rel: str) -> list[tuple[str, list[list[str]]]]:
    """A ``bench.txt``-style file: each ``#`` comment block (its command) and the rows under it."""
    out: list[tuple[str, list[list[str]]]] = []
    for line in (RESULTS / rel).read_text().splitlines():
        if line.startswith("#"):
            if out and not out[-1][1]:
                out[-1] = (out[-1][0] + "\n" + line, [])
            else:
                out.append((line, []))
        elif line.strip():
            out[-1][1].append(line.split())
    return out


def field_speed_table() -> list[str]:
    rate: dict[tuple[int, str], float] = {}
    core: dict[tuple[int, str], float] = {}
    instructions: dict[str, int] = {}
    paired: dict[tuple[int, str], str] = {}
    steps = 0
    for head, rows in _sections("field/bench.txt"):
        if head.startswith("# paired"):
            for worlds, variant, median, *_ in rows[1:]:
                paired[int(worlds), variant] = median
        elif "bench_batch" in head:
            for worlds, scenario, engine, *_ in rows[1:]:
                rate[int(worlds), scenario] = float(engine.replace(",", ""))
        elif "env_profile --" in head:
            for drones, model, us in rows[1:]:
                core[int(drones), model] = float(us)
        elif "callgrind" in head:
            m = re.search(r"([\d,]+) steps of 12 drones", head)
            assert m, head
            steps = int(m[1].replace(",", ""))
            instructions = {model: int(n.replace(",", "")) for model, n in rows}

    def m(x: float) -> str:
        return f"{x / 1e6:.2f} M"

    def k(model: str) -> str:
        return f"{instructions[model] / steps / 1000:.1f} k"

    def us(model: str) -> str:
        return f"{core[12, model]:.2f} / {core[1200, model]:.2f} µs"

    def x(worlds: int, model: str) -> str:
        return f"{float(paired[worlds, 'random+' + model]):.2f}×"

    def ratio(model: str) -> str:
        return f"{instructions[model] / instructions['position']:.2f}×"

    single = "range_bearing_single_point"
    return [
        "| figure | position fixes | range–bearing + tracker | the same, single-point initiation |",
        "|---|---|---|---|",
        f"| `random`, 1 world × 12 drones (engine `step_into`) | {m(rate[1, 'random'])} agent-steps/s "
        f"| {m(rate[1, 'random+range_bearing'])} | {m(rate[1, 'random+' + single])} |",
        f"| `random`, 256 worlds × 12 drones | {m(rate[256, 'random'])} | {m(rate[256, 'random+range_bearing'])} "
        f"| {m(rate[256, 'random+' + single])} |",
        "| time per agent-step in units of `random`'s, 1 / 256 worlds (paired rounds, median) | 1 "
        f"| {x(1, 'range_bearing')} / {x(256, 'range_bearing')} | {x(1, single)} / {x(256, single)} |",
        "| `quadrotor` vs `field` (which adds `hard`'s wind, dropouts and delay), 256 worlds × 12 drones "
        f"| {m(rate[256, 'quadrotor'])} | {m(rate[256, 'field'])} | – |",
        f"| instructions per 12-drone step, `random` (callgrind) | {k('position')} "
        f"| {k('range_bearing')} ({ratio('range_bearing')}) | {k(single)} ({ratio(single)}) |",
        f"| core step per drone, 12 / 1,200 drones (one thread) | {us('position')} | {us('range_bearing')} "
        f"| {us(single)} |",
        "",
        "*Rendered from [`docs/results/field/bench.txt`](docs/results/field/bench.txt).*",
    ]


def field_large_swarms_table() -> list[str]:
    ((_command, rows),) = _sections("field/large_swarms.txt")
    lines = [
        "| drones | sensing, tracker | drones flying | obstacles | confirmed tracks | tentative tracks "
        "| share of steps at `max_tracks` | false tracks | missed targets | ID switches per episode | GOSPA (m) "
        "| measurements per drone | step per drone (µs) | step per measurement (µs) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for drones, tracker, *figures, us, us_per_measurement in rows[1:]:
        if tracker == "position":
            label = "position fixes"
        else:
            opts = dict(kv.split("=") for kv in tracker.split(","))
            confirmation = {"m_of_n": "M-of-N", "score": "score"}[opts["confirmation"]]
            label = (
                f"range–bearing, {confirmation}, `merge_distance_m` {opts['merge_distance_m']}, "
                f"`clutter_rate` {opts['clutter_rate']}"
            )
        lines.append(f"| {int(drones):,} | {label} | {' | '.join(figures)} | {us} | {us_per_measurement} |")
    lines += ["", "*Rendered from [`docs/results/field/large_swarms.txt`](docs/results/field/large_swarms.txt).*"]
    return lines


# Step responses of the flight controller: (label, the line's words in step_responses.txt, the bound
# that `flight_controller_step_responses_are_within_documented_bounds` checks).
STEP_RESPONSES = (
    ("acceleration a_x = 3 m/s²", "acceleration 3.0 m/s²", "≤ 0.3 s, ≤ 5 %, ≤ 0.75 s"),
    ("roll 0.2 rad", "roll 0.2 rad", "≤ 0.3 s, ≤ 5 %, ≤ 0.75 s"),
    ("roll rate 1 rad/s", "roll rate 1 rad/s", "≤ 0.15 s, ≤ 25 %, ≤ 0.5 s"),
)
STEP_LINE = re.compile(r"^(\S+) (.+): rise ([\d.]+) s, overshoot (-?[\d.]+) %, settling ([\d.]+) s$")


def quadrotor_steps_table() -> list[str]:
    found: dict[tuple[str, str], tuple[str, str, str]] = {}
    for line in (RESULTS / "quadrotor" / "step_responses.txt").read_text().splitlines():
        m = STEP_LINE.match(line)
        if m:
            found[m[1], m[2]] = (m[3], m[4], m[5])
    presets = list(dict.fromkeys(p for p, _ in found))

    def s2(x: str) -> str:  # the printed 3 decimals to 2, halves up (0.695 → 0.70)
        return str(Decimal(x).quantize(Decimal("0.01"), rounding=ROUND_HALF_UP))

    def fmt(rise: str, over: str, settle: str) -> str:
        return f"{s2(rise)} s, {max(0.0, float(over)):.0f} %, {s2(settle)} s"

    lines = [
        f"| response | {presets[0]}: rise 10→90 %, overshoot, 5 % settling | " + " | ".join(presets[1:]) + " | bound |",
        "|---|" + "---|" * (len(presets) + 1),
    ]
    for label, key, bound in STEP_RESPONSES:
        lines.append(f"| {label} | " + " | ".join(fmt(*found[p, key]) for p in presets) + f" | {bound} |")
    lines += [
        "",
        "*Overshoot 0 % where the response stays below its target. Rendered from "
        "[`docs/results/quadrotor/step_responses.txt`](docs/results/quadrotor/step_responses.txt).*",
    ]
    return lines


def _load_list(rel: str) -> list[dict[str, Any]]:
    return list(json.loads((RESULTS / rel).read_text()))


def quadrotor_speed_table() -> list[str]:
    runs = _load_list("quadrotor/bench_expert_batch.json")
    batch = {r["scenario"]: r for r in runs if "scenario" in r}
    expert = {r["dynamics"]: r for r in runs if "dynamics" in r}
    scaling = {
        dyn: {r["drones"]: r for r in load(f"quadrotor/bench_scaling_{dyn}.json")["scaling"]}
        for dyn in ("point_mass", "quadrotor")
    }
    pm, q = batch["random"], batch["quadrotor"]
    assert pm["worlds"] == q["worlds"], (pm, q)

    def core(dyn: str) -> str:
        return f"{scaling[dyn][120]['core_grid_us']:.2f} / {scaling[dyn][1200]['core_grid_us']:.2f} µs"

    def step(dyn: str) -> str:
        return f"{expert[dyn]['step_us_median']:.1f} / {expert[dyn]['step_us_p95']:.0f} µs"

    return [
        "| figure | point mass | quadrotor |",
        "|---|---|---|",
        f"| batch of {pm['worlds']} worlds × 12 drones, random actions (engine `step_into`) "
        f"| {pm['engine_agent_steps_per_s'] / 1e6:.2f} M agent-steps/s | {q['engine_agent_steps_per_s'] / 1e6:.2f} M agent-steps/s |",
        f"| the same through SB3's `SwarmVecEnv` | {pm['vecenv_agent_steps_per_s'] / 1e6:.2f} M "
        f"| {q['vecenv_agent_steps_per_s'] / 1e6:.2f} M |",
        f"| core step per drone, N = 120 / 1,200 (one thread) | {core('point_mass')} | {core('quadrotor')} |",
        f"| expert control step, paper scenario (median / p95) | {step('point_mass')} | {step('quadrotor')} |",
        "",
        "*Rendered from [`docs/results/quadrotor/bench_expert_batch.json`](docs/results/quadrotor/bench_expert_batch.json), "
        "[`bench_scaling_point_mass.json`](docs/results/quadrotor/bench_scaling_point_mass.json) and "
        "[`bench_scaling_quadrotor.json`](docs/results/quadrotor/bench_scaling_quadrotor.json).*",
    ]


TABLES: dict[str, Callable[[], list[str]]] = {
    "field-heldout": field_table,
    "field-heldout-v0": lambda: field_table("heldout_11000000"),
    "field-heldout-no-shield": lambda: field_table("heldout"),
    "quadrotor-heldout": quadrotor_table,
    "quadrotor-heldout-no-shield": lambda: quadrotor_table("heldout", 7_000_000),
    "field-speed": field_speed_table,
    "field-large-swarms": field_large_swarms_table,
    "quadrotor-step-responses": quadrotor_steps_table,
    "quadrotor-speed": quadrotor_speed_table,
}
