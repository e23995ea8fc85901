#!/usr/bin/env python3
"""Renders the results tables of the README and the docs from the committed result files.

    python scripts/render_tables.py           # rewrites every table between its markers
    python scripts/render_tables.py --check   # exit 1 if a table differs from its files

A table lives between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` in README.md,
``docs/*.md`` or a ``docs/results/**/README.md``; NAME is a key of :data:`TABLES`. Each
renderer reads only committed files under ``docs/results/`` (named in the table's caption
line), so a table and its files cannot disagree: ``tests/test_tables.py`` runs ``--check``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
sys.path.insert(0, str(ROOT / "baselines"))

from aggregate import FIGURES, cell  # noqa: E402

MARKER = re.compile(r"(<!-- table:([a-z0-9-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.S)


def _load(rel: str) -> dict[str, Any]:
    return dict(json.loads((RESULTS / rel).read_text()))


def _wilson(k: int, n: int) -> tuple[float, float]:
    from swarm_env.protocol import wilson

    return wilson(k, n)


def _colliding(s: dict[str, Any]) -> int:
    if "collision_episodes" in s:
        return int(s["collision_episodes"])
    return round(float(s["collision_rate"]) * int(s["episodes"]))


def _pct(x: float) -> str:
    return f"{100 * x:.2f}"


def _seeds(s: dict[str, Any]) -> str:
    lo, hi = s["seeds"]
    return f"{lo:,}–{hi:,}"


# The expert on each preset: (scenario, expert policy, summary file under docs/results/).
EXPERT_ROWS = (
    ("random", "pso-mpc", "expert/sealed/random_pso-mpc.json"),
    ("random", "pso-mpc-paper", "expert/sealed/random_pso-mpc-paper.json"),
    ("hard", "pso-mpc", "expert/sealed/hard_pso-mpc.json"),
    ("hard", "pso-mpc-paper", "expert/sealed/hard_pso-mpc-paper.json"),
    ("quadrotor", "pso-mpc", "quadrotor/heldout/eval_pso-mpc_quadrotor_1000ep_seed7000000.json"),
    ("quadrotor", "pso-mpc-paper", "quadrotor/heldout/eval_pso-mpc-paper_quadrotor_1000ep_seed7000000.json"),
    ("field", "pso-mpc", "field/heldout/range_bearing_pso-mpc.json"),
    ("field", "pso-mpc-paper", "field/heldout/range_bearing_pso-mpc-paper.json"),
)


def expert_table() -> list[str]:
    lines = [
        "| scenario | expert | held-out seeds | colliding episodes | 95 % Wilson (%) "
        "| min obstacle distance (m) | formation RMS (m) | source |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario, policy, rel in EXPERT_ROWS:
        s = _load(rel)
        k, n = _colliding(s), int(s["episodes"])
        lo, hi = _wilson(k, n)
        d = s["min_obstacle_distance_continuous_m"]["mean"]
        rms = s["formation_rms_m"]["mean"]
        lines.append(
            f"| `{scenario}` | `{policy}` | {_seeds(s)} | {k} / {n:,} | {_pct(lo)}–{_pct(hi)} "
            f"| {d:.2f} | {rms:.2f} | [{Path(rel).name}](docs/results/{rel}) |"
        )
    return lines


def _study_row(label: str, rel: str) -> str:
    """One row of a ``scripts/hard_study.py`` summary: colliding episodes, Wilson, means with CIs."""
    s = _load(rel)
    k, n = _colliding(s), int(s["episodes"])
    lo, hi = _wilson(k, n)
    d, rms = s["min_obstacle_distance_continuous_m"], s["formation_rms_m"]
    pe = s["per_encounter"]
    return (
        f"| {label} | {_seeds(s)} | {k} / {n:,} | {_pct(lo)}–{_pct(hi)} "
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


HELDOUT_100 = ("pso-mpc", "pso-mpc-legacy", "pso-mpc-paper", "no-prediction", "no-pso", "repulsion", "random")


def heldout_100_table() -> list[str]:
    lines = [
        "| policy | colliding episodes | 95 % Wilson (%) | min obstacle distance, continuous (m) | formation RMS (m) "
        "| final formation RMS (m) | mean agent return | PSO runs | control step, median (µs) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def ms(e: dict[str, Any], fmt: str = "{:.2f}") -> str:
        return f"{fmt.format(e['mean'])} ± {fmt.format(e['std'])}"

    for policy in HELDOUT_100:
        s = _load(f"expert/heldout_100/eval_{policy}_random_100ep_seed1000000.json")
        k, n = _colliding(s), int(s["episodes"])
        lo, hi = _wilson(k, n)
        pso = ms(s["pso_runs"], "{:.1f}") if policy not in ("random", "no-pso", "repulsion") else "–"
        step = f"{s['control_step_us_median']['mean']:.1f}" if policy != "random" else "–"
        lines.append(
            f"| `{policy}` | {k} / {n} | {_pct(lo)}–{_pct(hi)} | {ms(s['min_obstacle_distance_continuous_m'])} "
            f"| {ms(s['formation_rms_m'])} | {ms(s['final_formation_rms_m'], '{:.3f}')} "
            f"| {ms(s['mean_agent_return'], '{:.1f}')} | {pso} | {step} |"
        )
    lines.append("")
    lines.append("*Rendered from [`docs/results/expert/heldout_100/`](docs/results/expert/heldout_100/).*")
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
    d = _load("expert/paper_scenario/metrics.json")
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
        lo, hi = _wilson(k, n)
        lines.append(f"| {name} | {k} / {n} | {_pct(lo)}–{_pct(hi)} | {worst} |")
    lines += ["", f"*Rendered from [`docs/results/{rel}`](docs/results/{rel}).*"]
    return lines


def field_table() -> list[str]:
    field_eval = _script("field_eval")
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
            s = _load(f"quadrotor/heldout/eval_{policy}_{scenario}_1000ep_seed7000000.json")
            k, n = _colliding(s), int(s["episodes"])
            lo, hi = _wilson(k, n)

            def ms(key: str, s: dict[str, Any] = s) -> str:
                return f"{s[key]['mean']:.2f} ± {s[key]['std']:.2f}"

            lines.append(
                f"| `{policy}` | {dynamics} | {k} / {n:,} ({_pct(lo)}–{_pct(hi)} %) "
                f"| {ms('min_obstacle_distance_continuous_m')} | {ms('min_interdrone_distance_m')} "
                f"| {ms('formation_rms_m')} |"
            )
    lines += ["", "*Rendered from [`docs/results/quadrotor/heldout/`](docs/results/quadrotor/heldout/).*"]
    return lines


def _script(name: str) -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"_swarm_scripts_{name}", ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
        r, h = (_load(f"expert/design/{folder}{sc}_pso-mpc.json") for sc in ("random", "hard"))
        d = " / ".join(f"{x['min_obstacle_distance_continuous_m']['mean']:.2f}" for x in (r, h))
        rms = " / ".join(f"{x['formation_rms_m']['mean']:.2f}" for x in (r, h))
        k = " / ".join(f"{_colliding(x)} of {int(x['episodes']):,}" for x in (r, h))
        link = f"[`design/{folder}`](docs/results/expert/design/{folder})"
        lines.append(f"| {name} | {fields} | {k} | {d} | {rms} | {link} |")
    return lines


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
    "expert": expert_table,
    "expert-sealed": lambda: study_table("expert/sealed"),
    "expert-design": lambda: study_table("expert/design"),
    "expert-configurations": configurations_table,
    "expert-checks": checks_table,
    "expert-heldout-100": heldout_100_table,
    "expert-paper": paper_table,
    "expert-perturbed": perturbed_table,
    "field-heldout": field_table,
    "shield-effect": shield_table,
    "quadrotor-heldout": quadrotor_table,
    "learned": lambda: _learned("learned/summary.json", COMPACT),
    "learned-full": lambda: _learned("learned/summary.json", ALL),
    "learned-hard-full": lambda: _learned("learned/summary_hard.json", ALL),
}


def targets() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted(RESULTS.rglob("README.md"))]


def _relink(lines: list[str], path: Path) -> list[str]:
    """Links are written relative to the repository root; rewrite them for ``path``'s folder."""
    base = os.path.relpath(RESULTS, path.parent).replace(os.sep, "/") + "/"
    return [line.replace("](docs/results/", "](" + base) for line in lines]


def render(path: Path) -> tuple[str, list[str]]:
    """The file's text with every table re-rendered, and the table names found in it."""
    text = path.read_text()
    found: list[str] = []

    def sub(m: re.Match[str]) -> str:
        name = m[2]
        if name not in TABLES:
            raise SystemExit(f"{path.relative_to(ROOT)}: unknown table {name!r} (known: {sorted(TABLES)})")
        found.append(name)
        return m[1] + "\n".join(_relink(TABLES[name](), path)) + "\n" + m[4]

    return MARKER.sub(sub, text), found


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="fail if a table differs from its files")
    args = p.parse_args(argv)
    stale = []
    for path in targets():
        new, found = render(path)
        if not found:
            continue
        if new != path.read_text():
            stale.append(path.relative_to(ROOT))
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print("tables out of date (run python scripts/render_tables.py): " + ", ".join(map(str, stale)))
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
