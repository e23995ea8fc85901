#!/usr/bin/env python3
"""Prints the README's comparison table from evaluation summaries (JSON written by
`swarm-env evaluate` and by the training scripts), all on the same random scenarios.

    python baselines/results_table.py out/eval_random_random_100ep_seed0.json runs/ppo/eval_ppo.json ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def cell(s: dict, key: str, fmt: str = "{:.2f}") -> str:
    v = s.get(key)
    if not v:
        return "–"
    return f"{fmt.format(v['mean'])} ± {fmt.format(v['std'])}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("summaries", nargs="+", help="LABEL=PATH.json (or PATH.json)")
    args = p.parse_args(argv)
    print(
        "| policy | collision rate | formation RMS (m) | min obstacle distance, continuous (m) | mean episode reward (per drone) | inference per step (µs) |"
    )
    print("|---|---|---|---|---|---|")
    for item in args.summaries:
        label, _, path = item.rpartition("=")
        s = json.loads(Path(path).read_text())
        label = label or Path(path).stem
        inf = s.get("inference_us_per_step") or s.get("control_step_us_median")
        inf_txt = "–" if not inf else (f"{inf['mean']:.0f}" if inf["mean"] >= 10 else f"{inf['mean']:.1f}")
        print(
            f"| {label} | {s['collision_rate']:.2f} | {cell(s, 'formation_rms_m')} | "
            f"{cell(s, 'min_obstacle_distance_continuous_m')} | {cell(s, 'mean_agent_return', '{:.1f}')} | {inf_txt} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
