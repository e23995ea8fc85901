#!/usr/bin/env python3
"""The adaptive expert's quadrotor settings (``ExpertConfig.quadrotor_lag_s``, ``quadrotor_r``)
on the ``quadrotor`` preset's tuning seeds only: 2,100,000–2,101,999 (where they were chosen)
and 2,102,000–2,103,999 (the check). Writes docs/results/quadrotor/tuning.json.

Usage: python scripts/quadrotor_tuning.py [--out docs/results/quadrotor/tuning.json]"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from swarm_env import _core
from swarm_env.config import make_config
from swarm_env.expert import expert_config

SETS = {"choose": (2_100_000, 2_000), "check": (2_102_000, 2_000)}
GRID = [(0.0, 0.1), (0.0, 1.0), (0.05, 1.0), (0.1, 1.0), (0.15, 1.0), (0.2, 1.0), (0.15, 2.0)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/results/quadrotor/tuning.json")
    args = ap.parse_args()
    cfg = make_config("quadrotor").to_json()
    base = json.loads(expert_config("pso-mpc").to_json())
    rows = []
    for name, (start, n) in SETS.items():
        seeds = list(range(start, start + n))
        for lag, r in GRID:
            ms = _core.evaluate_expert(cfg, json.dumps({**base, "quadrotor_lag_s": lag, "quadrotor_r": r}), seeds)
            row = {
                "set": name,
                "seeds": [start, start + n - 1],
                "quadrotor_lag_s": lag,
                "quadrotor_r": r,
                "colliding_episodes": sum(m["collisions"] > 0 for m in ms),
                "colliding_seeds": [s for s, m in zip(seeds, ms) if m["collisions"] > 0],
                "formation_rms_m": float(np.mean([m["formation_rms_m"] for m in ms])),
                "min_obstacle_distance_continuous_m": float(
                    np.mean([m["min_obstacle_distance_continuous_m"] for m in ms])
                ),
            }
            rows.append(row)
            print(
                f"{name} lag {lag:.2f} s, R {r}: {row['colliding_episodes']} colliding of {n}, "
                f"formation RMS {row['formation_rms_m']:.3f} m",
                flush=True,
            )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
