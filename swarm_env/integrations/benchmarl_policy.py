"""A policy trained by BenchMARL as an evaluation episode runner (``benchmarl:PATH.pt``).

``baselines/train_benchmarl.py`` saves the experiment's policy module (``torch.save``, with a
``PATH.swarm.json`` sidecar naming its training worlds and observation options).
:class:`BenchmarlPolicy` flies it like ``sb3:`` and ``rllib:`` models: one ParallelEnv episode per
held-out scenario, the policy's deterministic action (TorchRL's ``ExplorationType.DETERMINISTIC``)
for every drone from the core's observations, a crash ending that drone while the others fly on.
Needs the ``marl`` extra (BenchMARL, TorchRL).

The deterministic action of BenchMARL's default actor — a parameter-shared, decentralised
``MultiAgentMLP`` whose outputs a ``NormalParamExtractor`` splits into loc and scale, sampled
through a ``TanhNormal`` — is ``low + (high − low)·(tanh(loc) + 1)/2``. :class:`NumpyBenchmarlActor`
evaluates it with numpy (≈ 10× cheaper than the TensorDict call per step); the TorchRL module
stays the reference (``BenchmarlPolicy(..., numpy_actor=False)``) and policies of any other
structure use it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.integrations.policy_runner import Decide, EpisodeRunner, Layers, numpy_forward, numpy_layers


def sidecar_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_name(p.name.removesuffix(".pt") + ".swarm.json")


def write_sidecar(model_path: str | Path, **meta: Any) -> Path:
    path = sidecar_path(model_path)
    path.write_text(json.dumps(meta, indent=2, default=lambda o: None))
    return path


class NumpyBenchmarlActor:
    """The deterministic action of a saved BenchMARL actor, with numpy (see the module
    docstring). Raises ``TypeError`` for a policy of another structure (not parameter-shared,
    centralised, another distribution or head)."""

    def __init__(self, policy: Any) -> None:
        from tensordict.nn.distributions import NormalParamExtractor
        from torch import nn
        from torchrl.modules.distributions import TanhNormal

        try:
            actor = policy.module[0]
            head, dist = actor.module[0], actor.module[1]
            mlp, extractor = head.module[0].mlp, head.module[1].module
        except (AttributeError, IndexError, TypeError) as e:
            raise TypeError(f"NumpyBenchmarlActor: not BenchMARL's actor layout ({e})") from None
        if not getattr(mlp, "share_params", False) or getattr(mlp, "centralized", True):
            raise TypeError("NumpyBenchmarlActor needs a parameter-shared, decentralised MultiAgentMLP")
        if not isinstance(extractor, NormalParamExtractor) or dist.distribution_class is not TanhNormal:
            raise TypeError("NumpyBenchmarlActor needs a NormalParamExtractor head and a TanhNormal")
        # The shared weights live in mlp.params ("<layer index>.weight"); mlp._empty_net is the
        # layer sequence on the meta device.
        params = mlp.params.flatten_keys()
        layers: Layers = []
        for i, m in enumerate(mlp._empty_net):
            if isinstance(m, nn.Linear):
                w, b = params[f"{i}.weight"], params[f"{i}.bias"]
                layers.append(("linear", w.detach().numpy().T.copy(), b.detach().numpy().copy()))
            else:
                layers.extend(numpy_layers([m], "NumpyBenchmarlActor"))
        self.layers = layers
        kw = dist.distribution_kwargs
        self.low = np.asarray(kw["low"], np.float32).reshape(-1, kw["low"].shape[-1])[0]
        self.high = np.asarray(kw["high"], np.float32).reshape(-1, kw["high"].shape[-1])[0]
        self.act_dim = int(self.low.shape[0])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        loc = numpy_forward(self.layers, np.asarray(obs, np.float32))[..., : self.act_dim]
        out: np.ndarray = (self.low + (self.high - self.low) * (np.tanh(loc) + 1.0) / 2.0).astype(np.float32)
        return out


class BenchmarlPolicy(EpisodeRunner):
    """``episode_fn(cfg, seed)`` of a saved BenchMARL policy (see the module docstring).
    ``numpy_actor``: act through :class:`NumpyBenchmarlActor` when the policy has its
    structure (default), else always through the TorchRL module."""

    def __init__(
        self,
        model_path: str | Path,
        shield: Any = None,
        obstacle_slots: str | None = None,
        numpy_actor: bool = True,
    ) -> None:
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
        self.actor: NumpyBenchmarlActor | None = None
        if numpy_actor:
            try:
                self.actor = NumpyBenchmarlActor(self.policy)
            except TypeError:
                self.actor = None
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
        if self.actor is not None:
            return self.actor

        def decide(obs: np.ndarray) -> np.ndarray:
            td = TensorDict(
                {"agents": TensorDict({"observation": torch.from_numpy(obs)[None]}, batch_size=[1, len(obs)])},
                batch_size=[1],
            )
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                out = policy(td)
            return np.asarray(out.get(("agents", "action"))[0].numpy(), np.float32)

        return decide
