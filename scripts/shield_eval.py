#!/usr/bin/env python3
"""Shielded vs unshielded collision rates of simple policies (the README's "Safety shield"
figures). Usage: python scripts/shield_eval.py [--episodes 100] [--seed 0] [--json out.json]"""

from __future__ import annotations

import argparse
import json

from swarm_env.shield import SIMPLE_POLICIES, evaluate_shield


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="random")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    args = p.parse_args()
    rows = []
    print(
        "| policy | shield | collision rate | contacts | min obstacle distance, continuous (m) | intervention rate | infeasible rate | shield µs / 12-drone step |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for policy in SIMPLE_POLICIES:
        for shielded in (False, True):
            r = evaluate_shield(
                policy, shielded=shielded, scenario=args.scenario, episodes=args.episodes, seed=args.seed
            )
            rows.append(r)
            on = "on" if shielded else "off"
            extra = (
                f"{r['intervention_rate']:.4f} | {r['infeasible_rate']:.4f} | {r['shield_us_per_step']:.0f}"
                if shielded
                else "– | – | –"
            )
            print(
                f"| {policy} | {on} | {r['collision_rate']:.2f} | {r['contacts']} | "
                f"{r['min_obstacle_distance_continuous_m']:.2f} | {extra} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
