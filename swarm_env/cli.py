"""The ``swarm-env`` command line: ``demo``, ``bench``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import swarm_env

# The paper's reported outcome (Sineglazov & Taranov, §IV): targets to compare against.
PAPER_FIGURES = {
    "min_obstacle_distance_m": 1.49,
    "avoidance_time_s": 2.70,
    "response_delay_s": 0.0,
    "pso_runs": 11,
}


def _json_default(o):
    if isinstance(o, float) and not np.isfinite(o):
        return None
    raise TypeError(type(o).__name__)


def _finite(m: dict) -> dict:
    return {k: (v if not (isinstance(v, float) and not np.isfinite(v)) else None) for k, v in m.items()}


def cmd_demo(args: argparse.Namespace) -> int:
    """One episode of the paper scenario: metrics printed and saved, frames rendered."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = swarm_env.parallel_env("paper", render_mode="rgb_array", render_size=(800, 400))
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    frames = []
    snap_steps = {0, 40, 60, 100}
    k = 0
    while env.agents:
        if k in snap_steps:
            frames.append((k, env.render()))
        if args.policy == "zero":
            actions = {a: np.zeros(3, np.float32) for a in env.agents}
        else:
            actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        env.step(actions)
        k += 1
    frames.append((k, env.render()))
    metrics = env.metrics()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(frames), 1, figsize=(8, 4 * len(frames)))
    for ax, (step, frame) in zip(np.atleast_1d(axes), frames):
        ax.imshow(frame)
        ax.set_title(f"paper scenario, policy={args.policy}, t = {step * env.config.ts:.1f} s "
                     "(left: top view x–y, right: side view x–z)", fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    png = out / "paper_rollout.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    (out / "metrics.json").write_text(json.dumps({"policy": args.policy, "seed": args.seed, **_finite(metrics)}, indent=2))

    print(f"paper scenario, policy={args.policy}, seed={args.seed}")
    print(f"{'metric':<38} {'this run':>12} {'paper':>8}")
    for key, val in metrics.items():
        ref = PAPER_FIGURES.get(key)
        v = f"{val:.3f}" if isinstance(val, float) else str(val)
        print(f"{key:<38} {v:>12} {'' if ref is None else ref:>8}")
    print(f"\nwrote {png} and {out / 'metrics.json'}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm_env import bench

    res = bench.run(seconds=args.seconds)
    bench.print_report(res)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=_json_default))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-env", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="run the paper scenario, print its metrics, write figures")
    d.add_argument("--policy", choices=["zero", "random"], default="zero",
                   help="zero: coast in formation (no avoidance); random: uniform actions")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", default="out", help="output directory (default: ./out)")
    d.set_defaults(func=cmd_demo)
    b = sub.add_parser("bench", help="print throughput figures")
    b.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    b.add_argument("--json", default=None, help="also write the figures to this JSON file")
    b.set_defaults(func=cmd_bench)
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
