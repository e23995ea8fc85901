#!/usr/bin/env python3
"""Tracker variants under field sensing: what each costs per step and how the adaptive expert
tracks and flies with each, on tuning seeds.

    python scripts/tracker_study.py --compare confirmation --seed 2820000 --episodes 2000
    python scripts/tracker_study.py --compare initiation --seed 2230000 --episodes 2000

``--compare`` picks the variants (:data:`VARIANTS`, changes of the ``field`` preset's
``TrackerConfig``): ``initiation`` (single-point against two-point, ``tracker.initiation``) or
``confirmation`` (M-of-N, the track score, and the score with the 1 m resolution merge,
``tracker.confirmation`` and ``tracker.merge_distance_m``).

Cost: CPU time per agent-step of a 256-world batch with random actions (``step_into``, as
``swarm-env bench``), ``random`` with position fixes against ``random`` with the ``field`` preset's
sensing (range–bearing, clutter, dropouts, delay) under each variant, in ``--rounds``
interleaved rounds (compare the variants within a round). Quality: the adaptive
expert on the ``field`` preset under each variant on the same seeds — colliding episodes,
GOSPA, ID switches, false tracks, track latency, prediction RMSE, formation RMS. Only tuning
seeds (2,000,000–2,999,999) are accepted. Writes ``docs/results/field/<compare>_<seed>_<episodes>.json``.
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
#: The variants of each comparison: name → changes of the ``field`` preset's TrackerConfig.
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "initiation": {"single_point": {"initiation": "single_point"}, "two_point": {"initiation": "two_point"}},
    "confirmation": {
        "m_of_n": {"confirmation": "m_of_n"},
        "score": {"confirmation": "score"},
        "score_merge_1m": {"confirmation": "score", "merge_distance_m": 1.0},
    },
}


def with_tracker(cfg: ScenarioConfig, **changes: Any) -> ScenarioConfig:
    return dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, **changes))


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


def cost(compare: str, rounds: int, steps: int) -> list[dict[str, float]]:
    base = swarm_env.make_config("random")
    rb = dataclasses.replace(base, sensor=swarm_env.make_config("field").sensor)
    names = VARIANTS[compare]
    variants = {"random": base, **{f"random+range_bearing {n}": with_tracker(rb, **c) for n, c in names.items()}}
    out = []
    for _ in range(rounds):
        row = {name: cpu_us_per_agent_step(c, steps) for name, c in variants.items()}
        row.update({f"ratio {n}": row[f"random+range_bearing {n}"] / row["random"] for n in names})
        print(json.dumps(row), flush=True)
        out.append(row)
    return out


def quality(compare: str, seed: int, episodes: int) -> list[dict[str, Any]]:
    field = swarm_env.make_config("field")
    seeds = list(range(seed, seed + episodes))
    out = []
    for name, changes in VARIANTS[compare].items():
        t0 = time.perf_counter()
        ms = _core.evaluate_expert(with_tracker(field, **changes).to_json(), expert_config("pso-mpc").to_json(), seeds)

        def mean(key: str, ms: list[dict[str, Any]] = ms) -> float:
            return float(np.nanmean([m[key] for m in ms]))

        row = {
            compare: name,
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


def main(argv: list[str] | None = None, *, compare: str | None = None, script: str = "tracker_study.py") -> int:
    """The study; with ``compare`` given (a wrapper's fixed comparison) ``--compare`` is not taken."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    if compare is None:
        ap.add_argument("--compare", choices=sorted(VARIANTS), required=True, help="which variants")
    ap.add_argument("--seed", type=int, required=True, help="first tuning seed")
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved cost rounds")
    ap.add_argument("--steps", type=int, default=300, help="batch steps per cost measurement")
    ap.add_argument("--out", help="output JSON (default docs/results/field/<compare>_<seed>_<episodes>.json)")
    args = ap.parse_args(argv)
    compare = compare or args.compare
    if args.episodes < 1 or args.rounds < 1 or args.steps < 1:
        ap.error("--episodes, --rounds and --steps must be ≥ 1")
    if not (TUNING_SEEDS.start <= args.seed and args.seed + args.episodes <= TUNING_SEEDS.stop):
        ap.error(f"--seed/--episodes must stay in the tuning seeds {TUNING_SEEDS.start:,}–{TUNING_SEEDS.stop - 1:,}")
    summary = {
        "command": f"python scripts/{script} " + " ".join(sys.argv[1:] if argv is None else argv),
        "seeds": [args.seed, args.seed + args.episodes - 1],
        "cost_cpu_us_per_agent_step": cost(compare, args.rounds, args.steps),
        "expert_on_field": quality(compare, args.seed, args.episodes),
    }
    default = ROOT / "docs/results/field" / f"{compare}_{args.seed}_{args.episodes}.json"
    out = Path(args.out) if args.out else default
    out.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
