#!/usr/bin/env python3
"""Aggregates evaluation summaries over training seeds: mean and 95 % t-interval per method.

    python baselines/aggregate.py "PPO=runs/ppo_s*/eval_ppo.json" "DAgger=runs/dagger_s*/eval_dagger.json" \\
        --json docs/results/learned/summary.json

Each argument is LABEL=GLOB (one evaluation summary JSON per training seed, all on the same
held-out scenarios); an expert's single summary (no training seed) is a group of one and gets
the Wilson interval of its collision rate instead; a group of runs also gets its pooled count
(colliding episodes of all its episodes) with that count's Wilson interval. Prints the README's
markdown table.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
from pathlib import Path
from typing import Any

from swarm_env.protocol import mean_ci, wilson

FIGURES = (
    ("collision_rate", "collision rate", "{:.3f}"),
    ("formation_rms_m", "formation RMS (m)", "{:.2f}"),
    ("min_obstacle_distance_continuous_m", "min obstacle distance, continuous (m)", "{:.2f}"),
    ("mean_agent_return", "mean episode reward per drone", "{:.1f}"),
    ("inference_us_per_step", "inference per 12-drone step (µs)", "{:.0f}"),
    ("shield_intervention_rate", "shield interventions (per drone-step)", "{:.3f}"),
    ("obstacle_slots_dropped_rate", "decisions with more visible obstacles than slots", "{:.3f}"),
)


def _value(s: dict[str, Any], key: str) -> float:
    v = s.get(key)
    if isinstance(v, dict):
        return float(v["mean"])
    if v is None:
        return math.nan
    return float(v)


def aggregate(label: str, paths: list[str]) -> dict[str, Any]:
    summaries = [json.loads(Path(p).read_text()) for p in sorted(paths)]
    out: dict[str, Any] = {"label": label, "runs": len(summaries), "files": sorted(paths)}
    seeds = {tuple(s["seeds"]) for s in summaries if s.get("seeds")}
    if len(seeds) > 1:
        raise SystemExit(f"{label}: the runs were evaluated on different scenarios: {sorted(seeds)}")
    out["eval_seeds"] = list(seeds.pop()) if seeds else None
    out["episodes_per_run"] = [s["episodes"] for s in summaries]
    for key, _, _ in FIGURES:
        vals = [_value(s, key) for s in summaries]
        if key == "inference_us_per_step" and all(math.isnan(v) for v in vals):
            vals = [_value(s, "control_step_us_median") for s in summaries]
        out[key] = {**mean_ci(vals), "per_run": vals}
    if len(summaries) == 1:
        s = summaries[0]
        k = round(s["collision_rate"] * s["episodes"])
        out["collision_rate"]["wilson95"] = list(wilson(k, s["episodes"]))
    else:
        # Every run's episodes pooled: colliding episodes of all episodes, with its Wilson interval.
        k = sum(round(s["collision_rate"] * s["episodes"]) for s in summaries)
        n = sum(s["episodes"] for s in summaries)
        out["collision_rate"]["pooled"] = {"colliding": k, "episodes": n, "wilson95": list(wilson(k, n))}
    return out


def cell(entry: dict[str, Any], fmt: str) -> str:
    m = entry["mean"]
    if not math.isfinite(m):
        return "–"
    if entry.get("n", 0) >= 2 and math.isfinite(entry.get("half_width", math.nan)):
        text = f"{fmt.format(m)} ± {fmt.format(entry['half_width'])}"
        if "pooled" in entry:
            p = entry["pooled"]
            lo, hi = p["wilson95"]
            text += f" ({p['colliding']:,} / {p['episodes']:,}: [{fmt.format(lo)}, {fmt.format(hi)}])"
        return text
    if "wilson95" in entry:
        lo, hi = entry["wilson95"]
        return f"{fmt.format(m)} [{fmt.format(lo)}, {fmt.format(hi)}]"
    return fmt.format(m)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("groups", nargs="+", help="LABEL=GLOB of evaluation summary JSONs (one per training seed)")
    p.add_argument("--json", default=None, help="write the aggregate here")
    args = p.parse_args(argv)
    rows = []
    for g in args.groups:
        label, sep, pattern = g.partition("=")
        if not sep:
            raise SystemExit(f"expected LABEL=GLOB, got {g!r}")
        paths = glob.glob(pattern)
        if not paths:
            raise SystemExit(f"{label}: no file matches {pattern!r}")
        rows.append(aggregate(label, paths))
    keys = [k for k, _, _ in FIGURES if any(math.isfinite(r[k]["mean"]) for r in rows)]
    names = {k: n for k, n, _ in FIGURES}
    fmts = {k: f for k, _, f in FIGURES}
    print("| policy | runs | " + " | ".join(names[k] for k in keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for r in rows:
        print(f"| {r['label']} | {r['runs']} | " + " | ".join(cell(r[k], fmts[k]) for k in keys) + " |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
