"""Tables of the PSO-MPC expert: presets, sealed, design, check sets, paper scenario, perturbed."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ._common import RESULTS, colliding, load, pct, seeds, wilson

# The expert on each preset: (scenario, expert policy, summary file under docs/results/).
EXPERT_ROWS = (
    ("random", "pso-mpc", "expert/sealed/random_pso-mpc.json"),
    ("random", "pso-mpc-paper", "expert/sealed/random_pso-mpc-paper.json"),
    ("hard", "pso-mpc", "expert/sealed/hard_pso-mpc.json"),
    ("hard", "pso-mpc-paper", "expert/sealed/hard_pso-mpc-paper.json"),
    ("quadrotor", "pso-mpc", "quadrotor/heldout_10000000/eval_pso-mpc_quadrotor_1000ep_seed10000000.json"),
    ("quadrotor", "pso-mpc-paper", "quadrotor/heldout_10000000/eval_pso-mpc-paper_quadrotor_1000ep_seed10000000.json"),
    ("field", "pso-mpc", "field/heldout_12000000/range_bearing_pso-mpc.json"),
    ("field", "pso-mpc-paper", "field/heldout_12000000/range_bearing_pso-mpc-paper.json"),
)


def expert_table() -> list[str]:
    lines = [
        "| scenario | expert | held-out seeds | colliding episodes | 95 % Wilson (%) "
        "| min obstacle distance (m) | formation RMS (m) | source |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario, policy, rel in EXPERT_ROWS:
        s = load(rel)
        k, n = colliding(s), int(s["episodes"])
        lo, hi = wilson(k, n)
        d = s["min_obstacle_distance_continuous_m"]["mean"]
        rms = s["formation_rms_m"]["mean"]
        lines.append(
            f"| `{scenario}` | `{policy}` | {seeds(s)} | {k} / {n:,} | {pct(lo)}–{pct(hi)} "
            f"| {d:.2f} | {rms:.2f} | [{Path(rel).name}](docs/results/{rel}) |"
        )
    return lines


def _study_row(label: str, rel: str) -> str:
    """One row of a ``scripts/hard_study.py`` summary: colliding episodes, Wilson, means with CIs."""
    s = load(rel)
    k, n = colliding(s), int(s["episodes"])
    lo, hi = wilson(k, n)
    d, rms = s["min_obstacle_distance_continuous_m"], s["formation_rms_m"]
    pe = s["per_encounter"]
    return (
        f"| {label} | {seeds(s)} | {k} / {n:,} | {pct(lo)}–{pct(hi)} "
        f"| {d['mean']:.2f} [{d['lo']:.2f}, {d['hi']:.2f}] | {rms['mean']:.2f} [{rms['lo']:.2f}, {rms['hi']:.2f}] "
        f"| {pe['encounter_time_s']['mean']:.2f} | {pe['pso_runs']['mean']:.1f} | [{Path(rel).name}](docs/results/{rel}) |"
    )


_STUDY_HEADER = [
    "| scenario, expert | seeds | colliding episodes | 95 % Wilson (%) | min obstacle distance, continuous (m) [95 % CI] "
    "| formation RMS (m) [95 % CI] | encounter time (s) | PSO runs per encounter | source |",
    "|---|---|---|---|---|---|---|---|---|",
]


def study_table(folder: str, policies: tuple[str, ...] = ("pso-mpc", "pso-mpc-paper")) -> list[str]:
    lines = list(_STUDY_HEADER)
    for scenario in ("random", "hard"):
        for policy in policies:
            rel = f"{folder}/{scenario}_{policy}.json"
            if (RESULTS / rel).exists():
                lines.append(_study_row(f"`{scenario}`, `{policy}`", rel))
    return lines


def checks_table() -> list[str]:
    lines = [_STUDY_HEADER[0].replace("scenario, expert", "set: scenario"), _STUDY_HEADER[1]]
    sets = (
        ("design", "design"),
        ("check", "check_3000000"),
        ("check", "check_5000000"),
        ("check", "check_6000000_10k"),
    )
    for role, folder in (*sets, ("sealed", "sealed")):
        for scenario in ("random", "hard"):
            lines.append(_study_row(f"{role}: `{scenario}`", f"expert/{folder}/{scenario}_pso-mpc.json"))
    return lines


HELDOUT_POLICIES = ("pso-mpc", "pso-mpc-legacy", "pso-mpc-paper", "no-prediction", "no-pso", "repulsion", "random")


def heldout_1000_table() -> list[str]:
    lines = [
        "| policy | colliding episodes | 95 % Wilson (%) | min obstacle distance, continuous (m) | formation RMS (m) "
        "| final formation RMS (m) | mean agent return | PSO runs | control step, median (µs) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def ms(e: dict[str, Any], fmt: str = "{:.2f}") -> str:
        return f"{fmt.format(e['mean'])} ± {fmt.format(e['std'])}"

    for policy in HELDOUT_POLICIES:
        s = load(f"expert/heldout_1000/eval_{policy}_random_1000ep_seed1000000.json")
        k, n = colliding(s), int(s["episodes"])
        lo, hi = wilson(k, n)
        pso = ms(s["pso_runs"], "{:.1f}") if policy not in ("random", "no-pso", "repulsion") else "–"
        step = f"{s['control_step_us_median']['mean']:.1f}" if policy != "random" else "–"
        lines.append(
            f"| `{policy}` | {k} / {n} | {pct(lo)}–{pct(hi)} | {ms(s['min_obstacle_distance_continuous_m'])} "
            f"| {ms(s['formation_rms_m'])} | {ms(s['final_formation_rms_m'], '{:.3f}')} "
            f"| {ms(s['mean_agent_return'], '{:.1f}')} | {pso} | {step} |"
        )
    lines.append("")
    lines.append("*Rendered from [`docs/results/expert/heldout_1000/`](docs/results/expert/heldout_1000/).*")
    return lines


PAPER_ROWS = (
    ("collisions", "collisions", None, "{:.0f}"),
    ("min distance to an obstacle, sampled (m)", "min_obstacle_distance_m", "min_obstacle_distance_m", "{:.2f}"),
    ("min distance, continuous between steps (m)", "min_obstacle_distance_continuous_m", None, "{:.2f}"),
    ("PSO runs", "pso_runs", "pso_runs", "{:.0f}"),
    ("avoidance time, merged period (s)", "avoidance_time_s", "avoidance_time_s", "{:.1f}"),
    ("encounter time per obstacle, mean (s)", "mean_encounter_time_s", "mean_encounter_time_s", "{:.1f}"),
    ("PSO runs per encounter, mean", "mean_encounter_pso_runs", "mean_encounter_pso_runs", "{:.1f}"),
    ("response delay (s)", "response_delay_s", "response_delay_s", "{:.1f}"),
    ("formation RMS over the episode (m)", "formation_rms_m", None, "{:.2f}"),
    ("formation RMS at the end (m)", "final_formation_rms_m", None, "{:.3f}"),
    ("max altitude excursion (m)", "max_altitude_excursion_m", None, "{:.1f}"),
)


def paper_table() -> list[str]:
    d = load("expert/paper_scenario/metrics.json")
    runs = d["runs"]
    names = list(runs)
    lines = ["| metric | paper (reported) | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for label, key, paper_key, fmt in PAPER_ROWS:
        reported = d["paper_reported"].get(paper_key) if paper_key else None
        cells = [fmt.format(runs[n][key]) if runs[n].get(key) is not None else "–" for n in names]
        lines.append(f"| {label} | {'–' if reported is None else reported} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        f"*`swarm-env demo` (scenario `{d['scenario']}`, seed {d['seed']}), rendered from "
        "[`docs/results/expert/paper_scenario/metrics.json`](docs/results/expert/paper_scenario/metrics.json).*"
    )
    return lines


def perturbed_table() -> list[str]:
    rel = "expert/perturbed/runs_300.txt"
    last = (RESULTS / rel).read_text().strip().splitlines()[-1]
    m = re.fullmatch(
        r"collision rate: paper (\d+)/(\d+), adaptive (\d+)/\d+; worst dmin paper ([\d.]+), adaptive ([\d.]+)", last
    )
    if m is None:
        raise SystemExit(f"{rel}: unexpected summary line {last!r}")
    n = int(m[2])
    lines = [
        "| variant | colliding episodes | 95 % Wilson (%) | worst min obstacle distance, continuous (m) |",
        "|---|---|---|---|",
    ]
    for name, k, worst in (("`pso-mpc-paper`", int(m[1]), m[4]), ("`pso-mpc`", int(m[3]), m[5])):
        lo, hi = wilson(k, n)
        lines.append(f"| {name} | {k} / {n} | {pct(lo)}–{pct(hi)} | {worst} |")
    lines += ["", f"*Rendered from [`docs/results/{rel}`](docs/results/{rel}).*"]
    return lines


# The adaptive variant's configurations on the design set: (name, fields, folder under expert/design).
CONFIGURATIONS = (
    ("the defaults, `ExpertConfig()`, `pso-mpc`", "every mechanism at its default", ""),
    ("superseded defaults v2", "v1 + `settle_steps` 20, `subgroup_separation_m` 2.5", "superseded_defaults_v2/"),
    (
        "superseded defaults v1",
        "`trigger_time_s` 3, `uncertainty_margin_sigmas` 0.5, manoeuvre margin 2 / 2 m, delay compensation, "
        "`replan_interval_steps` 5; `settle_steps` 0, `subgroup_separation_m` 0, `turn_prediction` and "
        "`coast_through_dropouts` off, `plan_consistency_weight` 0, repulsion 1.5 m / k 8",
        "superseded_defaults_v1/",
    ),
    (
        "the legacy adaptive expert, `ExpertConfig.adaptive_legacy()`, `pso-mpc-legacy`",
        "every mechanism off: fixed 22 m trigger, constant d_min, no delay compensation, no re-planning, "
        "SPEC repulsion 1.5 m / k 8",
        "pso-mpc-legacy/",
    ),
)


def configurations_table() -> list[str]:
    lines = [
        "| configuration | fields | colliding episodes `random` / `hard` | min distance `random` / `hard` (m) "
        "| formation RMS `random` / `hard` (m) | files |",
        "|---|---|---|---|---|---|",
    ]
    for name, fields, folder in CONFIGURATIONS:
        r, h = (load(f"expert/design/{folder}{sc}_pso-mpc.json") for sc in ("random", "hard"))
        d = " / ".join(f"{x['min_obstacle_distance_continuous_m']['mean']:.2f}" for x in (r, h))
        rms = " / ".join(f"{x['formation_rms_m']['mean']:.2f}" for x in (r, h))
        k = " / ".join(f"{colliding(x)} of {int(x['episodes']):,}" for x in (r, h))
        link = f"[`design/{folder}`](docs/results/expert/design/{folder})"
        lines.append(f"| {name} | {fields} | {k} | {d} | {rms} | {link} |")
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {
    "expert": expert_table,
    "expert-sealed": lambda: study_table("expert/sealed"),
    "expert-design": lambda: study_table("expert/design"),
    "expert-configurations": configurations_table,
    "expert-checks": checks_table,
    "expert-heldout-1000": heldout_1000_table,
    "expert-paper": paper_table,
    "expert-perturbed": perturbed_table,
}
