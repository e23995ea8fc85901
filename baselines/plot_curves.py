#!/usr/bin/env python3
"""The learning-curve figure of the README from training runs (their <name>_train.json files).

    python baselines/plot_curves.py docs/learning_curves.png \\
        "PPO=runs/protocol/ppo_s*/ppo_train.json" "MAPPO=runs/protocol/mappo_s*/mappo_train.json" \\
        --dagger "DAgger=runs/protocol/dagger_s*/dagger_train.json"

Top row: return per drone and share of episodes with a crash over agent-steps for the RL runs
(mean over the training seeds matching each glob, moving average; the band spans the seeds'
min–max). Then DAgger's validation loss and validation crash rate per round (``--dagger``), and
the validation checks of runs trained with ``--select-every`` (``--selection``: collision rate
and formation RMS on the validation scenarios per check, one line per seed, the kept save
circled).
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np


def _load(pattern: str) -> list[dict]:
    paths = sorted(glob.glob(pattern))
    if not paths:
        raise SystemExit(f"no file matches {pattern!r}")
    return [json.loads(Path(p).read_text()) for p in paths]


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    k = max(1, min(k, len(y)))
    return np.convolve(y, np.ones(k) / k, mode="valid")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="PNG to write")
    p.add_argument("runs", nargs="*", help="LABEL=GLOB of RL runs' <name>_train.json")
    p.add_argument("--dagger", nargs="*", default=[], help="LABEL=GLOB of DAgger runs' dagger_train.json")
    p.add_argument(
        "--selection", nargs="*", default=[], help="LABEL=GLOB of --select-every runs' sidecars (*.swarm.json)"
    )
    p.add_argument("--smooth", type=int, default=5, help="moving-average window (points)")
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = 1 + bool(args.dagger) + bool(args.selection)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 3.4 * rows), squeeze=False)
    for item in args.runs:
        label, _, pattern = item.partition("=")
        curves = [np.array([c[:4] for c in r["curve"]], float) for r in _load(pattern) if r.get("curve")]
        curves = [c for c in curves if len(c)]
        if not curves:
            continue
        # Points come every 64 worlds' episodes, so seeds have different x: smooth each run,
        # then interpolate all onto the x range they share.
        lo = max(c[min(args.smooth, len(c)) - 1, 0] for c in curves)
        hi = min(c[-1, 0] for c in curves)
        xs = np.linspace(lo, hi, 60) if hi > lo else np.array([hi])
        for col, idx in ((0, 1), (1, 3)):
            ys = []
            for c in curves:
                k = min(args.smooth, len(c))
                ys.append(np.interp(xs, c[k - 1 :, 0], _smooth(c[:, idx], k)))
            ys = np.array(ys)
            line = axes[0][col].plot(
                xs / 1e6,
                ys.mean(0),
                lw=1.6,
                marker="o" if len(xs) == 1 else None,
                label=f"{label} ({len(curves)} seeds)",
            )[0]
            if len(curves) > 1:
                axes[0][col].fill_between(xs / 1e6, ys.min(0), ys.max(0), color=line.get_color(), alpha=0.15)
    axes[0][0].set_ylabel("episode return per drone")
    axes[0][1].set_ylabel("episodes with a crash (training)")
    axes[0][1].set_ylim(0, 1)
    for ax in axes[0]:
        ax.set_xlabel("training agent-steps (millions)")
        ax.grid(alpha=0.3)
    if args.runs:
        axes[0][0].legend(fontsize=8)
    for item in args.dagger:
        label, _, pattern = item.partition("=")
        runs = [r["curve_rounds"] for r in _load(pattern)]
        n = min(len(r) for r in runs)
        x = np.arange(n)
        for col, key in ((0, "val_loss"), (1, "val_crash_rate")):
            ys = np.array([[c[key] for c in r[:n]] for r in runs], float)
            line = axes[1][col].plot(
                x, np.nanmean(ys, 0), lw=1.6, marker="o", ms=3, label=f"{label} ({len(runs)} seeds)"
            )[0]
            if len(runs) > 1:
                axes[1][col].fill_between(x, np.nanmin(ys, 0), np.nanmax(ys, 0), color=line.get_color(), alpha=0.15)
    if args.dagger:
        axes[1][0].set_ylabel("validation loss (MSE to the expert)")
        axes[1][1].set_ylabel("validation episodes with a crash")
        axes[1][1].set_ylim(0, 1)
        for ax in axes[1]:
            ax.set_xlabel("DAgger round (0 = behaviour cloning)")
            ax.grid(alpha=0.3)
        axes[1][0].legend(fontsize=8)
    for item in args.selection:
        label, _, pattern = item.partition("=")
        ax_rate, ax_rms = axes[rows - 1]
        for meta in _load(pattern):
            sel = meta["selection"]
            pts = np.array(sel["points"], float)
            chosen = pts[pts[:, 0] == sel["chosen_agent_steps"]][0]
            seed = meta["training_seed"]
            line = ax_rate.plot(pts[:, 0] / 1e6, pts[:, 1], marker="o", ms=3, lw=1.4, label=f"{label}, seed {seed}")[0]
            ax_rms.plot(pts[:, 0] / 1e6, pts[:, 2], marker="o", ms=3, lw=1.4, color=line.get_color())
            for ax, y in ((ax_rate, chosen[1]), (ax_rms, chosen[2])):
                ax.plot([chosen[0] / 1e6], [y], "o", ms=10, mfc="none", color=line.get_color())
    if args.selection:
        ax_rate, ax_rms = axes[rows - 1]
        ax_rate.set_ylabel("validation episodes with a collision")
        ax_rms.set_ylabel("validation formation RMS (m)")
        for ax in axes[rows - 1]:
            ax.set_xlabel("training agent-steps (millions); circled: the kept save")
            ax.grid(alpha=0.3)
        ax_rate.legend(fontsize=8)
    fig.suptitle("Learned policies on random scenarios (band: min–max over training seeds)")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
