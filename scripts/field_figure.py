#!/usr/bin/env python3
"""Tracks against the truth on one ``field`` episode flown by the adaptive PSO-MPC expert: the
figure of docs/field.md (top view: true obstacle paths, every drone's detections and clutter,
the confirmed tracks by id, the swarm's centre) and the episode's tracking metrics.

Usage: python scripts/field_figure.py [--seed 4] [--out docs/field_tracks.png]"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import swarm_env
from swarm_env.evaluate import TRACKING_KEYS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--out", default="docs/field_tracks.png")
    args = ap.parse_args()

    env = swarm_env.parallel_env("field")
    env.reset(seed=args.seed)
    expert = swarm_env.PsoMpcExpert(env)
    truth: list[np.ndarray] = []
    dets: list[np.ndarray] = []
    clutter: list[np.ndarray] = []
    tracks: dict[int, list[np.ndarray]] = {}
    centre: list[np.ndarray] = []
    while True:
        core = env.core
        scan = core.scan()
        src = scan["source"]
        dets.append(scan["z"][src >= 0])
        clutter.append(scan["z"][src < 0])
        truth.append(core.obstacle_states()[0])
        t = core.tracks()
        for i, p in zip(t["id"], t["position"], strict=True):
            tracks.setdefault(int(i), []).append(p)
        pos, *_ = core.drone_states()
        centre.append(pos.mean(axis=0))
        if not env.agents:
            break
        env.step(expert.act())
    m = env.core.metrics()

    fig, ax = plt.subplots(figsize=(9, 5.2))
    tr = np.array(truth)
    for j in range(tr.shape[1]):
        ax.plot(tr[:, j, 0], tr[:, j, 1], color="0.6", lw=5, alpha=0.5, label="obstacle (truth)" if j == 0 else None)
    d = np.concatenate(dets)
    c = np.concatenate(clutter)
    ax.scatter(d[:, 0], d[:, 1], s=2, color="tab:blue", alpha=0.35, label="detections")
    ax.scatter(c[:, 0], c[:, 1], s=6, marker="x", color="tab:red", alpha=0.35, lw=0.6, label="clutter")
    cmap = plt.get_cmap("tab10")
    for n, (i, ps) in enumerate(sorted(tracks.items())):
        p = np.array(ps)
        ax.plot(p[:, 0], p[:, 1], color=cmap(n % 10), lw=1.6, label=f"track {i}")
    ce = np.array(centre)
    ax.plot(ce[:, 0], ce[:, 1], "k--", lw=1, label="swarm centre")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(
        f"field, seed {args.seed}: GOSPA {m['gospa_m']:.2f} m, {m['id_switches']} id switches, "
        f"{m['false_tracks_per_step']:.2f} false tracks/step"
    )
    ax.legend(loc="upper left", fontsize=7, ncol=2, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(
        {k: m[k] for k in TRACKING_KEYS}
        | {"collisions": m["collisions"], "min_obstacle_distance_continuous_m": m["min_obstacle_distance_continuous_m"]}
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
