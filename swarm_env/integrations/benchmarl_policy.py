"""A policy trained by BenchMARL as an evaluation episode runner (``benchmarl:PATH.pt``).

``baselines/train_benchmarl.py`` saves the experiment's policy module (``torch.save``, with a
``PATH.swarm.json`` sidecar naming its training worlds and observation options).
:class:`BenchmarlPolicy` flies it like ``sb3:`` and ``rllib:`` models: one ParallelEnv episode per
held-out scenario, the policy's deterministic action (TorchRL's ``ExplorationType.DETERMINISTIC``)
for every drone from the core's observations, a crash ending that drone while the others fly on.
Needs the ``marl`` extra (BenchMARL, TorchRL).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.integrations.policy_runner import Decide, EpisodeRunner


def sidecar_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_name(p.name.removesuffix(".pt") + ".swarm.json")


def write_sidecar(model_path: str | Path, **meta: Any) -> Path:
    path = sidecar_path(model_path)
    path.write_text(json.dumps(meta, indent=2, default=lambda o: None))
    return path


class BenchmarlPolicy(EpisodeRunner):
    """``episode_fn(cfg, seed)`` of a saved BenchMARL policy (see the module docstring)."""

    def __init__(self, model_path: str | Path, shield: Any = None, obstacle_slots: str | None = None) -> None:
        import torch

        path = Path(model_path)
        if not path.is_file():
            raise ValueError(f"no BenchMARL policy at {path}")
        sp = sidecar_path(path)
        self.meta: dict[str, Any] = json.loads(sp.read_text()) if sp.exists() else {}
        if not sp.exists():
            self.missing_sidecar = str(sp)
        self.policy = torch.load(path, weights_only=False, map_location="cpu")
        self.policy.eval()
        self.shield = shield
        self.obstacle_slots = obstacle_slots

    def model_sizes(self) -> tuple[int | None, int | None]:
        d, a = self.meta.get("local_obs_dim"), self.meta.get("action_dim")
        return (None if d is None else int(d)), (None if a is None else int(a))

    def start(self, core: Any) -> Decide:
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        policy = self.policy

        def decide(obs: np.ndarray) -> np.ndarray:
            td = TensorDict(
                {"agents": TensorDict({"observation": torch.from_numpy(obs)[None]}, batch_size=[1, len(obs)])},
                batch_size=[1],
            )
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                out = policy(td)
            return np.asarray(out.get(("agents", "action"))[0].numpy(), np.float32)

        return decide
