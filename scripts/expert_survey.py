#!/usr/bin/env python3
"""An expert's (by default the adaptive one's) contact rate on a large range of tuning seeds of
one preset (rates near 0.1 % need tens of thousands of episodes to be resolved), every contact
classified and checked for avoidability (``hard_study.contacts_with_escapes``).

    python scripts/expert_survey.py --scenario quadrotor --seed 2110000 --episodes 20000
    python scripts/expert_survey.py --scenario field --seed 2210000 --episodes 10000
    python scripts/expert_survey.py --scenario quadrotor --seed 2400000 --episodes 100000 --shield off

Writes ``docs/results/<scenario>/survey_<seed>_<episodes>.json``: the colliding episodes with
their Wilson interval, the mean formation RMS and minimum obstacle distance, and one record
per contact (cause, warning time, the avoidability LP's verdict on the point mass's limits —
a relaxation on the quadrotor, which must first turn its thrust axis). The avoidability check
needs scipy (``pip install -e '.[analysis]'``). Only tuning seeds (2,000,000–2,999,999) are
accepted: held-out ranges are evaluated once, by the scripts that report them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

import swarm_env
from swarm_env import _core
from swarm_env.expert import expert_config, run_expert_episode
from swarm_env.protocol import TUNING_SEEDS, wilson

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hard_study  # the contact classification and the avoidability LP

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="quadrotor", help="a preset of swarm_env.config.PRESETS")
    ap.add_argument("--policy", default="pso-mpc", choices=["pso-mpc", "pso-mpc-paper"], help="the expert variant")
    ap.add_argument("--seed", type=int, required=True, help="first tuning seed")
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument(
        "--shield",
        default="default",
        choices=["default", "off", "escape"],
        help="the expert's quadrotor shield stage: the policy's own (default), none (off), or the "
        "policy's with escape_search on (escape)",
    )
    ap.add_argument(
        "--out",
        default=None,
        help="output JSON (default docs/results/<scenario>/survey_<seed>_<episodes>[_<shield>].json)",
    )
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be ≥ 1, got {args.episodes}")
    if not (TUNING_SEEDS.start <= args.seed and args.seed + args.episodes <= TUNING_SEEDS.stop):
        ap.error(
            f"--seed/--episodes must stay in the tuning seeds {TUNING_SEEDS.start:,}–{TUNING_SEEDS.stop - 1:,}, "
            f"got {args.seed:,}–{args.seed + args.episodes - 1:,}"
        )
    cfg = swarm_env.make_config(args.scenario)
    expert = expert_config(args.policy)
    if args.shield == "off":
        expert = dataclasses.replace(expert, quadrotor_shield=None)
    elif args.shield == "escape":
        if expert.quadrotor_shield is None:
            ap.error(f"--shield escape: the {args.policy} policy has no quadrotor shield stage")
        expert = dataclasses.replace(
            expert, quadrotor_shield=dataclasses.replace(expert.quadrotor_shield, escape_search=True)
        )
    seeds = list(range(args.seed, args.seed + args.episodes))
    t0 = time.perf_counter()
    ms = _core.evaluate_expert(cfg.to_json(), expert.to_json(), seeds)
    wall = time.perf_counter() - t0
    colliding = [s for s, m in zip(seeds, ms) if m["collisions"] > 0]
    lo, hi = wilson(len(colliding), len(seeds))
    contacts = []
    for seed in colliding:
        m, tr = run_expert_episode(cfg, expert, seed=seed, record=True)
        assert tr is not None
        for c in hard_study.contacts_with_escapes(m, tr, cfg):
            c["seed"] = seed
            c["verdict"] = (
                "avoidable (point-mass relaxation)" if c["avoidable_from_trigger"] else "no escape found (not a proof)"
            )
            contacts.append(c)
            print(json.dumps({k: c[k] for k in ("seed", "drone", "obstacle", "cause", "verdict")}), flush=True)
    out = (
        Path(args.out)
        if args.out
        else ROOT
        / "docs"
        / "results"
        / args.scenario
        / f"survey_{args.seed}_{args.episodes}{'' if args.shield == 'default' else '_shield_' + args.shield}.json"
    )
    summary = {
        "command": "python scripts/expert_survey.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "scenario": args.scenario,
        "policy": args.policy,
        "quadrotor_shield": dataclasses.asdict(expert.quadrotor_shield) if expert.quadrotor_shield else None,
        "seeds": [seeds[0], seeds[-1]],
        "episodes": len(seeds),
        "colliding_episodes": len(colliding),
        "collision_rate_wilson95": [lo, hi],
        "colliding_seeds": colliding,
        "formation_rms_m": float(np.mean([m["formation_rms_m"] for m in ms])),
        "min_obstacle_distance_continuous_m": float(np.mean([m["min_obstacle_distance_continuous_m"] for m in ms])),
        "wall_s": wall,
        "contacts": contacts,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1, default=hard_study._json_default) + "\n")
    print(
        f"{args.scenario}: {len(colliding)} / {len(seeds):,} colliding (Wilson {100 * lo:.3f}–{100 * hi:.3f} %), "
        f"{wall:.0f} s; wrote {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
