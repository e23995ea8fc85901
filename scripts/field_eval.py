#!/usr/bin/env python3
"""The experts under field sensing: the ``field`` preset (range–bearing sensors, clutter,
misses, the multi-target tracker) against the same scenario sensed as labelled position fixes
(``SensorConfig.model="position"``, every other setting equal: the quadrotor, the ``hard``
preset's wind, dropouts and delay), each with the adaptive and the paper expert; every
adaptive-expert contact classified and checked for avoidability as in ``scripts/hard_study.py``.

    nice -n 10 python scripts/field_eval.py evaluate --episodes 1000 --seed 12000000
    python scripts/field_eval.py collisions      # traces + avoidability (needs scipy: .[analysis])
    python scripts/field_eval.py table           # the docs/field.md table from the files

Outputs in ``docs/results/field/heldout_12000000/`` (``--out``; earlier sets, each kept with the
configuration it was run with: ``heldout_11000000/`` — ``SwarmField-v0``, single-point track
initiation — and ``heldout/`` — seeds 8,000,000+, ``SwarmField-v0`` and the expert before its
quadrotor shield stage): ``{sensing}_{policy}.{json,csv}`` (summary with
95 % intervals, per episode), ``collisions.json`` (one record per adaptive-expert contact: cause, warning time,
avoidability).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import swarm_env
from swarm_env.evaluate import evaluate, summarize, write_results
from swarm_env.expert import run_expert_episode

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hard_study  # the contact classification and the avoidability LP

OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "field" / "heldout_12000000"
SENSING = ("range_bearing", "position")
POLICIES = ("pso-mpc", "pso-mpc-paper")


def config(sensing: str) -> swarm_env.ScenarioConfig:
    """``field``, or ``field`` with its sensor switched to labelled position fixes."""
    cfg = swarm_env.ScenarioConfig.field()
    if sensing == "position":
        cfg = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, model="position"))
    return cfg


def cmd_evaluate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for sensing in args.sensing:
        for policy in args.policies:
            t0 = time.perf_counter()
            rows = evaluate(policy, config(sensing), episodes=args.episodes, seed=args.seed, progress=False)
            s = summarize(rows)
            s["collision_episodes"] = sum(1 for r in rows if r["collisions"] > 0)
            s["colliding_seeds"] = [r["seed"] for r in rows if r["collisions"] > 0]
            s["command"] = " ".join(sys.argv)
            s["sensing"], s["policy"] = sensing, policy
            s["wall_s"] = time.perf_counter() - t0
            write_results(rows, s, out, f"{sensing}_{policy}")
            print(
                f"{sensing:>13} {policy:<14} collisions {s['collision_episodes']}/{s['episodes']} "
                f"dmin {s['min_obstacle_distance_continuous_m']['mean']:.3f}  "
                f"rms {s['formation_rms_m']['mean']:.3f}  ({s['wall_s']:.0f} s)",
                flush=True,
            )
    return 0


def cmd_collisions(args: argparse.Namespace) -> int:
    out = Path(args.out)
    records: list[dict[str, Any]] = []
    for sensing in args.sensing:
        cfg = config(sensing)
        summary = json.loads((out / f"{sensing}_{args.policy}.json").read_text())
        for seed in summary["colliding_seeds"]:
            m, tr = run_expert_episode(cfg, args.policy, seed=seed, record=True)
            for c in hard_study.contacts_with_escapes(m, tr, cfg):
                c["verdict"] = (
                    "avoidable (point-mass relaxation)"
                    if c["avoidable_from_trigger"]
                    else "no escape found (not a proof: see scripts/hard_study.py)"
                )
                c.update(sensing=sensing, seed=seed, policy=args.policy)
                c["episode_gospa_m"] = m.get("gospa_m")
                records.append(c)
                print(json.dumps({k: c[k] for k in ("sensing", "seed", "drone", "obstacle", "cause", "verdict")}))
    (out / "collisions.json").write_text(
        json.dumps({"command": " ".join(sys.argv), "contacts": records}, indent=1, default=hard_study._json_default)
    )
    return 0


def table_rows(out: Path) -> list[str]:
    """The docs/field.md table, from the summaries in ``out``."""
    rows = [
        "| expert | sensing | colliding episodes (95 % Wilson) | min obstacle distance, continuous (m) "
        "| min inter-drone distance (m) | formation RMS (m) | GOSPA (m) | missed targets / step | false tracks / step | ID switches / episode |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for policy in POLICIES:
        for sensing in SENSING:
            s = json.loads((out / f"{sensing}_{policy}.json").read_text())
            lo, hi = s["collision_rate_wilson95"]

            def ms(key: str, s: dict[str, Any] = s) -> str:
                v = s.get(key)
                return "–" if v is None else f"{v['mean']:.2f} ± {v['std']:.2f}"

            rows.append(
                f"| `{policy}` | {sensing} | {s['collision_episodes']} / {s['episodes']:,} "
                f"({100 * lo:.2f}–{100 * hi:.2f} %) | {ms('min_obstacle_distance_continuous_m')} "
                f"| {ms('min_interdrone_distance_m')} | {ms('formation_rms_m')} | {ms('gospa_m')} | {ms('missed_targets_per_step')} "
                f"| {ms('false_tracks_per_step')} | {ms('id_switches')} |"
            )
    return rows


def cmd_table(args: argparse.Namespace) -> int:
    print("\n".join(table_rows(Path(args.out))))
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("evaluate")
    e.add_argument("--episodes", type=int, default=1000)
    e.add_argument("--seed", type=int, default=12_000_000)
    e.add_argument("--sensing", nargs="+", choices=SENSING, default=list(SENSING))
    e.add_argument("--policies", nargs="+", choices=POLICIES, default=list(POLICIES))
    e.set_defaults(func=cmd_evaluate)
    c = sub.add_parser("collisions")
    c.add_argument("--policy", default="pso-mpc", choices=POLICIES)
    c.add_argument("--sensing", nargs="+", choices=SENSING, default=list(SENSING))
    c.set_defaults(func=cmd_collisions)
    t = sub.add_parser("table")
    t.set_defaults(func=cmd_table)
    for sp in (e, c, t):
        sp.add_argument("--out", default=str(OUT), help="directory of the summaries, traces and analysis")
    args = p.parse_args()
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
