"""Shared pieces of the training scripts: env construction, learning curves, evaluation."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarm_env import evaluate as ev  # noqa: E402
from swarm_env.sb3_policy import write_sidecar  # noqa: E402


def base_parser(description: str, out_default: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", choices=["paper", "random"], default="random", help="training scenario")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=out_default, help="output directory (model, curve, evaluation)")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="write TensorBoard logs here")
    p.add_argument("--eval-episodes", type=int, default=100, help="final evaluation episodes (random scenarios)")
    p.add_argument("--eval-seed", type=int, default=0, help="first seed of the final evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def learning_curve_callback():
    """An SB3 callback recording (timesteps, mean return over the episodes ended since the
    last record) from VecMonitor's ``info["episode"]``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.points: list[tuple[int, float, int]] = []
            self._buf: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                ep = info.get("episode")
                if ep is not None:
                    self._buf.append(float(ep["r"]))
            if len(self._buf) >= 64:
                self.points.append((self.num_timesteps, float(np.mean(self._buf)), len(self._buf)))
                self._buf.clear()
            return True

    return Curve()


def plot_curve(points: list[tuple[float, float]], path: Path, title: str, xlabel: str, ylabel: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    if points:
        x, y = zip(*points)
        ax.plot(x, y, lw=1.5, color="tab:blue")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def finish(model, out: Path, name: str, algo: str, mode: str, args: argparse.Namespace, info: dict[str, Any]) -> None:
    """Saves the model (+ sidecar), evaluates it like any other policy and writes the table."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.zip"
    model.save(path)
    write_sidecar(path, algo, mode, **info)
    print(f"saved {path}")
    if args.eval_episodes > 0:
        rows = ev.evaluate(
            f"sb3:{path}", "random", episodes=args.eval_episodes, seed=args.eval_seed, progress=not args.no_progress
        )
        s = ev.summarize(rows)
        print(ev.format_summary(f"{name} ({algo}, {mode})", s))
        ev.write_results(rows, s, out, f"eval_{name}")
        (out / f"{name}_train.json").write_text(json.dumps({**info, "evaluation": s}, indent=2, default=lambda o: None))


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
