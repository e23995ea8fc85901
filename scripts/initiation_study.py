#!/usr/bin/env python3
"""Single-point against two-point track initiation (``tracker.initiation``) under field sensing:
what each costs per step and how the adaptive expert tracks and flies with each, on tuning seeds.

    python scripts/initiation_study.py --seed 2230000 --episodes 2000

Cost: CPU time per agent-step of a 256-world batch with random actions (``step_into``, as
``swarm-env bench``), ``random`` with position fixes against ``random`` with the ``field`` preset's
sensing (range–bearing, clutter, dropouts, delay) under each initiation, in ``--rounds``
interleaved rounds (compare the variants within a round). Quality: the adaptive
expert on the ``field`` preset under each initiation on the same seeds — colliding episodes,
GOSPA, ID switches, false tracks, track latency, prediction RMSE, formation RMS. Only tuning
seeds (2,000,000–2,999,999) are accepted. Writes ``docs/results/field/initiation_<seed>_<episodes>.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from swarm_env import _core
from swarm_env.config import ScenarioConfig
from swarm_env.expert import expert_config
from swarm_env.protocol import TUNING_SEEDS

ROOT = Path(__file__).resolve().parent.parent
INITIATIONS = ("single_point", "two_point")


def with_initiation(cfg: ScenarioConfig, initiation: str) -> ScenarioConfig:
    return dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, initiation=initiation))


def cpu_us_per_agent_step(cfg: ScenarioConfig, steps: int, worlds: int = 256) -> float:
    batch = _core.BatchEnv(cfg.to_json(), list(range(worlds)))
    rows = batch.rows
    acts = np.random.default_rng(0).uniform(-1, 1, (8, rows, batch.action_dim)).astype(np.float32)
    obs = np.zeros((rows, batch.obs_dim), np.float32)
    rew = np.zeros(rows, np.float32)
    term = np.zeros(rows, bool)
    trunc = np.zeros(rows, bool)
    t = time.process_time()
    for k in range(steps):
        batch.step_into(acts[k % 8], obs, rew, term, trunc)
    return (time.process_time() - t) / (steps * rows) * 1e6


def cost(rounds: int, steps: int) -> list[dict[str, float]]:
    base = swarm_env.make_config("random")
    rb = dataclasses.replace(base, sensor=swarm_env.make_config("field").sensor)
    variants = {"random": base, **{f"random+range_bearing {i}": with_initiation(rb, i) for i in INITIATIONS}}
    out = []
    for _ in range(rounds):
        row = {name: cpu_us_per_agent_step(c, steps) for name, c in variants.items()}
        row.update({f"ratio {i}": row[f"random+range_bearing {i}"] / row["random"] for i in INITIATIONS})
        print(json.dumps(row), flush=True)
        out.append(row)
    return out


def quality(seed: int, episodes: int) -> list[dict[str, Any]]:
    field = swarm_env.make_config("field")
    seeds = list(range(seed, seed + episodes))
    out = []
    for init in INITIATIONS:
        t0 = time.perf_counter()
        ms = _core.evaluate_expert(with_initiation(field, init).to_json(), expert_config("pso-mpc").to_json(), seeds)

        def mean(key: str, ms: list[dict[str, Any]] = ms) -> float:
            return float(np.nanmean([m[key] for m in ms]))

        row = {
            "initiation": init,
            "colliding_episodes": int(sum(m["collisions"] > 0 for m in ms)),
            "gospa_m": mean("gospa_m"),
            "gospa_localisation_m": mean("gospa_localisation_m"),
            "id_switches_per_episode": mean("id_switches"),
            "false_tracks_per_step": mean("false_tracks_per_step"),
            "track_latency_s": mean("track_latency_s"),
            "kf_prediction_rmse_m": mean("kf_prediction_rmse_m"),
            "formation_rms_m": mean("formation_rms_m"),
            "min_obstacle_distance_continuous_m": float(np.min([m["min_obstacle_distance_continuous_m"] for m in ms])),
            "wall_s": time.perf_counter() - t0,
        }
        print(json.dumps(row), flush=True)
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, required=True, help="first tuning seed")
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved cost rounds")
    ap.add_argument("--steps", type=int, default=300, help="batch steps per cost measurement")
    ap.add_argument("--out", help="output JSON (default docs/results/field/initiation_<seed>_<episodes>.json)")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.rounds < 1 or args.steps < 1:
        ap.error("--episodes, --rounds and --steps must be ≥ 1")
    if not (TUNING_SEEDS.start <= args.seed and args.seed + args.episodes <= TUNING_SEEDS.stop):
        ap.error(f"--seed/--episodes must stay in the tuning seeds {TUNING_SEEDS.start:,}–{TUNING_SEEDS.stop - 1:,}")
    summary = {
        "command": "python scripts/initiation_study.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "seeds": [args.seed, args.seed + args.episodes - 1],
        "cost_cpu_us_per_agent_step": cost(args.rounds, args.steps),
        "expert_on_field": quality(args.seed, args.episodes),
    }
    out = Path(args.out) if args.out else ROOT / "docs/results/field" / f"initiation_{args.seed}_{args.episodes}.json"
    out.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
