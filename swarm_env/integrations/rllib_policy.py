"""RLlib checkpoints as swarm-env policies (``swarm-env evaluate --policy rllib:CHECKPOINT``).

``CHECKPOINT`` is a directory written by ``Algorithm.save_to_path`` (``baselines/train_rllib.py``
writes ``<out>/checkpoint``) or the shared RLModule's own directory inside it
(``…/learner_group/learner/rl_module/shared``). Its sidecar ``CHECKPOINT/swarm.json`` (written
by the training script) names the training worlds (:mod:`swarm_env.protocol` refuses
evaluation seeds among them) and the observation options, applied at evaluation.

The action is deterministic: the mean of the module's Gaussian (``forward_inference``),
clipped to [-1, 1]. Ray and torch are imported only when a policy is loaded.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.integrations.policy_runner import Decide, EpisodeRunner, Layers, numpy_forward, numpy_layers

SIDECAR = "swarm.json"
MODULE_SUBDIR = ("learner_group", "learner", "rl_module")


def write_sidecar(checkpoint: str | Path, **meta: Any) -> Path:
    path = Path(checkpoint) / SIDECAR
    path.write_text(json.dumps(meta, indent=2, default=lambda o: None))
    return path


def read_sidecar(checkpoint: str | Path) -> dict[str, Any]:
    """The sidecar of a checkpoint (looked up in the checkpoint and, for a module directory,
    in the algorithm checkpoint four levels up); defaults without one."""
    meta: dict[str, Any] = {"mode": "shared", "obs": "local", "module_id": "shared"}
    p = Path(checkpoint)
    for d in (p, *list(p.parents)[:4]):
        if (d / SIDECAR).is_file():
            meta.update(json.loads((d / SIDECAR).read_text()))
            break
    return meta


def module_dir(checkpoint: str | Path, module_id: str = "shared") -> Path:
    """The RLModule directory of ``module_id`` in an algorithm checkpoint (or ``checkpoint``
    itself when it is a module directory), as an absolute path (RLlib reads a relative one as
    a URI without a scheme). FileNotFoundError when neither."""
    p = Path(checkpoint).resolve()
    if not p.is_dir():
        raise FileNotFoundError(f"no RLlib checkpoint directory at {p}")
    cand = p.joinpath(*MODULE_SUBDIR, module_id)
    if cand.is_dir():
        return cand
    if (p / "module_state.pkl").is_file() or any(p.glob("module_state*")):
        return p
    raise FileNotFoundError(
        f"{p} is neither an RLlib algorithm checkpoint with module {module_id!r} "
        f"({'/'.join(MODULE_SUBDIR)}/{module_id}) nor an RLModule checkpoint"
    )


class NumpyModuleActor:
    """The deterministic action of RLlib's default PPO module (MLP actor encoder + ``pi`` head,
    diagonal Gaussian whose first half of ``action_dist_inputs`` is the mean) evaluated with
    numpy: what ``forward_inference`` + the deterministic distribution give, without torch's
    per-call overhead. Raises ``TypeError`` for other module layouts."""

    def __init__(self, module: Any) -> None:
        try:
            enc = module.encoder.actor_encoder.net.mlp
            head = module.pi.net.mlp
        except AttributeError as e:
            raise TypeError(f"not RLlib's default PPO MLP module: {type(module).__name__}") from e
        self.layers: Layers = numpy_layers([*enc, *head], "NumpyModuleActor")
        out = self.layers[-1][1].shape[1]
        self.act_dim = int(np.prod(module.action_space.shape))
        if out != 2 * self.act_dim:
            raise TypeError(f"expected a diagonal Gaussian head (2 × {self.act_dim} outputs), got {out}")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = numpy_forward(self.layers, np.asarray(obs, np.float32))
        act: np.ndarray = np.clip(x[..., : self.act_dim], -1.0, 1.0).astype(np.float32)
        return act


class RllibPolicy(EpisodeRunner):
    """Callable episode runner for :func:`swarm_env.evaluate.evaluate` (``episode_fn``), the
    RLlib counterpart of :class:`swarm_env.integrations.sb3.SB3Policy`: one ParallelEnv episode, a
    crash ends that drone, the others fly on; ``shield`` filters the actions when given."""

    def __init__(self, checkpoint: str | Path, shield: Any = None, obstacle_slots: str | None = None) -> None:
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.meta = read_sidecar(checkpoint)
        if not any((d / SIDECAR).is_file() for d in (Path(checkpoint), *list(Path(checkpoint).parents)[:4])):
            self.missing_sidecar = str(Path(checkpoint) / SIDECAR)
        if self.meta.get("mode", "shared") != "shared" or self.meta.get("obs", "local") != "local":
            raise ValueError(f"unsupported RLlib policy (mode {self.meta.get('mode')!r}, obs {self.meta.get('obs')!r})")
        self.module = RLModule.from_checkpoint(str(module_dir(checkpoint, self.meta.get("module_id", "shared"))))
        self.module.eval()
        self._torch = torch
        self.shield = shield
        self.obstacle_slots = obstacle_slots
        try:
            self.actor: NumpyModuleActor | None = NumpyModuleActor(self.module)
        except TypeError:
            self.actor = None

    def model_sizes(self) -> tuple[int | None, int | None]:
        """The module's observation and action sizes per drone."""
        obs = getattr(getattr(self.module, "observation_space", None), "shape", None)
        act = getattr(getattr(self.module, "action_space", None), "shape", None)
        return (
            int(obs[0]) if obs is not None and len(obs) == 1 else None,
            int(act[0]) if act is not None and len(act) == 1 else None,
        )

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, 3) for observations (n, D): the numpy copy of the actor
        when the module has the default layout, else the module's own torch forward pass."""
        if self.actor is not None:
            return self.actor(obs)
        return self.act_torch(obs)

    def act_torch(self, obs: np.ndarray) -> np.ndarray:
        """The same through the RLModule's ``forward_inference`` (torch)."""
        torch = self._torch
        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.from_numpy(np.asarray(obs, np.float32))})
            dist = self.module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
            a = np.asarray(dist.to_deterministic().sample().numpy(), np.float32)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def start(self, core: Any) -> Decide:
        """The decision function for one episode: :meth:`act` on the local observations."""
        return self.act
