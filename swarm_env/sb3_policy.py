"""Trained stable-baselines3 models as swarm-env policies (``--policy sb3:PATH.zip``).

Models saved by the scripts in ``baselines/`` carry a sidecar ``PATH.swarm.json`` saying which
algorithm trained them and in which mode: ``"shared"`` (one policy per drone on the
per-drone observation, as over :class:`swarm_env.vector.SwarmVecEnv`) or ``"central"`` (one
policy for the whole swarm on the Gymnasium env's flat observation).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from swarm_env.config import ScenarioConfig


def sidecar_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_name(p.name.removesuffix(".zip") + ".swarm.json")


def write_sidecar(model_path: str | Path, algo: str, mode: str, **extra: Any) -> Path:
    path = sidecar_path(model_path)
    path.write_text(json.dumps({"algo": algo, "mode": mode, **extra}, indent=2))
    return path


def load_model(model_path: str | Path):
    """(model, mode) for a saved SB3 model."""
    import stable_baselines3 as sb3

    path = Path(model_path)
    if not path.exists():
        raise FileNotFoundError(f"no SB3 model at {path}")
    meta = {"algo": "PPO", "mode": "shared"}
    if sidecar_path(path).exists():
        meta.update(json.loads(sidecar_path(path).read_text()))
    algo = getattr(sb3, meta["algo"], None)
    if algo is None:
        raise ValueError(f"unknown SB3 algorithm {meta['algo']!r} in {sidecar_path(path)}")
    return algo.load(path, device="cpu"), meta["mode"]


class SB3Policy:
    """Callable episode runner for :func:`swarm_env.evaluate.evaluate` (``episode_fn``)."""

    def __init__(self, model_path: str | Path) -> None:
        self.model, self.mode = load_model(model_path)
        if self.mode not in ("shared", "central"):
            raise ValueError(f"unknown policy mode {self.mode!r}")

    def __call__(self, cfg: ScenarioConfig, seed: int) -> dict[str, Any]:
        env = swarm_env.parallel_env(cfg)
        env.reset(seed=seed)
        names = env.possible_agents
        spent = 0.0
        steps = 0
        while env.agents:
            obs = env.core.observations()
            t0 = time.perf_counter()
            if self.mode == "shared":
                act, _ = self.model.predict(obs, deterministic=True)
            else:
                act, _ = self.model.predict(obs.reshape(-1), deterministic=True)
                act = np.asarray(act).reshape(len(names), 3)
            spent += time.perf_counter() - t0
            steps += 1
            env.step({a: np.asarray(act[i], np.float32) for i, a in enumerate(names) if a in env.agents})
        m = env.metrics()
        m["inference_us_per_step"] = 1e6 * spent / max(steps, 1)
        return m
