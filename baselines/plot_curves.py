#!/usr/bin/env python3
"""One learning-curve figure from several training runs (their <name>_train.json files).

python baselines/plot_curves.py docs/learning_curves.png PPO=runs/ppo/ppo_train.json BC→PPO=runs/bc_ppo/bc_ppo_train.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="PNG to write")
    p.add_argument("runs", nargs="+", help="LABEL=PATH_train.json")
    p.add_argument("--smooth", type=int, default=25, help="moving-average window (points)")
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for item in args.runs:
        label, _, path = item.partition("=")
        pts = np.array([(x, y) for x, y, _ in json.loads(Path(path).read_text())["curve"]])
        if len(pts) == 0:
            continue
        k = max(1, min(args.smooth, len(pts)))
        y = np.convolve(pts[:, 1], np.ones(k) / k, mode="valid")
        ax.plot(pts[k - 1 :, 0] / 1e6, y, lw=1.6, label=label)
    ax.set_xlabel("training agent-steps (millions)")
    ax.set_ylabel("episode return per drone")
    ax.set_title("Parameter-shared PPO on random scenarios (moving average)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
