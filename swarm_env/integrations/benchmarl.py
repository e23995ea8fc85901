"""swarm-env as a BenchMARL environment: the presets as tasks, on the native TorchRL env.

A run (docs: "Use it with your library" has one with a small budget)::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from swarm_env.integrations.benchmarl import SwarmTask, masked

    experiment = Experiment(
        task=SwarmTask.RANDOM.get_from_yaml(),       # or PAPER, HARD, QUADROTOR, FIELD
        algorithm_config=masked(MappoConfig.get_from_yaml()),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=ExperimentConfig.get_from_yaml(),
    )
    experiment.run()

Needs ``benchmarl`` (``pip install 'swarm-env[marl]'``). Each task's YAML
(``swarm_env/integrations/benchmarl_conf/<task>.yaml``) holds top-level
:class:`~swarm_env.config.ScenarioConfig` overrides (empty: the preset as it is). The env is
:class:`~swarm_env.integrations.torchrl.SwarmTorchEnv` with BenchMARL's ``num_envs`` worlds,
keyed by the experiment seed as the evaluation protocol keys training worlds (:func:`world_seed`);
the task's state (``"state"``) feeds centralised critics.

**Crashed drones.** BenchMARL's losses average over every agent row, so the rows of drones that
sat out after a crash would enter them with zero observations. :func:`masked` returns the same
algorithm config whose losses average over the rows where ``("agents", "mask")`` is True only
(the drone acted in that step): the loss module is built by the algorithm as usual and then
reduces its per-element terms (``reduction="none"``) with the mask, for every BenchMARL
algorithm whose TorchRL loss supports ``reduction`` (MAPPO, IPPO, MASAC, ISAC, …).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

try:
    import torch
    from benchmarl.algorithms.common import AlgorithmConfig
    from benchmarl.environments.common import Task, TaskClass
    from benchmarl.utils import _read_yaml_config
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
except ImportError as e:  # pragma: no cover - exercised without the marl extra
    raise ImportError("swarm_env.integrations.benchmarl needs benchmarl: pip install 'swarm-env[marl]'") from e

from swarm_env.integrations.torchrl import GROUP, SwarmTorchEnv
from swarm_env.protocol import MAX_TRAINING_SEED, TRAIN_SEED_STRIDE

__all__ = ["SwarmTask", "SwarmTaskClass", "masked"]

CONF = Path(__file__).parent / "benchmarl_conf"


def world_seed(seed: int | None) -> int:
    """The first world seed of BenchMARL's experiment seed: a training seed t (0–99) keys its
    worlds by the evaluation protocol, t · 10,000 + e (:func:`swarm_env.protocol.train_world_seeds`),
    so they stay below the held-out seeds; any other seed is used as it is."""
    if seed is not None and 0 <= seed <= MAX_TRAINING_SEED:
        return seed * TRAIN_SEED_STRIDE
    return seed or 0


class SwarmTaskClass(TaskClass):  # type: ignore[misc]
    """One swarm-env preset as a BenchMARL task (continuous actions, one group ``"agents"``)."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("swarm-env tasks have continuous actions only (continuous_actions=True)")
        overrides = copy.deepcopy(self.config)
        scenario = self.name.lower()
        first = world_seed(seed)
        return lambda: SwarmTorchEnv(scenario, num_worlds=num_envs, seed=first, device=device, **overrides)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.config.episode_steps)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: [f"drone_{i}" for i in range(env.n_drones)]}

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        del spec[(GROUP, "mask")]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "swarm_env"


class SwarmTask(Task):  # type: ignore[misc]
    """The presets as BenchMARL tasks; ``get_from_yaml()`` reads this package's task configs."""

    PAPER = None
    RANDOM = None
    HARD = None
    QUADROTOR = None
    FIELD = None

    @staticmethod
    def associated_class() -> type[SwarmTaskClass]:
        return SwarmTaskClass

    def get_from_yaml(self, path: str | None = None) -> SwarmTaskClass:
        config = _read_yaml_config(str(path or CONF / f"{self.name.lower()}.yaml")) or {}
        return SwarmTaskClass(name=self.name, config=dict(config))


def _masked_mean(value: torch.Tensor, mask: torch.Tensor) -> torch.Tensor | None:
    """Mean of ``value`` over the elements of the drones that acted: ``mask`` (batch…, agents)
    aligned with ``value``'s trailing dims (…, batch…, agents[, 1]); None if they do not align."""
    m = mask.to(value.dtype)
    if value.shape[-m.dim() :] != m.shape:
        m = m.unsqueeze(-1)
        if value.shape[-m.dim() :] != m.shape:
            return None
    w = torch.broadcast_to(m, value.shape)
    return (value * w).sum() / w.sum().clamp_min(1.0)


class _MaskedLoss:
    """Mixin for a TorchRL loss built with ``reduction="none"``: every ``loss_*`` term is
    averaged over the rows of drones that acted (``(group, "mask")``), other entries plainly."""

    _mask_key: tuple[str, str]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = super().forward(tensordict)  # type: ignore[misc]
        mask = tensordict.get(self._mask_key)
        reduced: dict[str, torch.Tensor] = {}
        for key in list(out.keys()):
            v = out.get(key)
            if not isinstance(v, torch.Tensor):
                continue
            if key.startswith("loss"):
                m = _masked_mean(v, mask)
                if m is None:
                    raise ValueError(
                        f"{key} of shape {tuple(v.shape)} does not align with the mask {tuple(mask.shape)}"
                    )
                reduced[key] = m
            else:
                reduced[key] = (
                    v.float().mean() if v.dim() and v.is_floating_point() else v.reshape(-1)[0] if v.dim() else v
                )
        return TensorDict(reduced, batch_size=[])


def _mask_loss(loss: Any, group: str) -> Any:
    loss.reduction = "none"
    cls = type(loss)
    loss.__class__ = type(f"Masked{cls.__name__}", (_MaskedLoss, cls), {"_mask_key": (group, "mask")})
    return loss


def _masked_classes(config_cls: type[AlgorithmConfig]) -> type[AlgorithmConfig]:
    """The masked twin of a BenchMARL algorithm config class (and of its algorithm), made once
    and kept as module attributes so that BenchMARL can pickle them."""
    name = f"Masked{config_cls.__name__}"
    if name in globals():
        return globals()[name]  # type: ignore[no-any-return]
    base = config_cls.associated_class()

    def _get_loss(self: Any, group: str, policy_for_loss: Any, continuous: bool) -> tuple[Any, bool]:
        loss, has_target = base._get_loss(self, group, policy_for_loss, continuous)
        return _mask_loss(loss, group), has_target

    algo = type(f"Masked{base.__name__}", (base,), {"_get_loss": _get_loss, "__module__": __name__})
    cfg = type(name, (config_cls,), {"__module__": __name__, "associated_class": staticmethod(lambda: algo)})
    cfg = dataclasses.dataclass(cfg)
    globals()[algo.__name__], globals()[name] = algo, cfg
    return cfg


def masked(config: AlgorithmConfig) -> AlgorithmConfig:
    """``config`` (any BenchMARL algorithm config) whose losses ignore the rows of drones that
    sat out after a crash (see the module docstring)."""
    cls = _masked_classes(type(config))
    return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(config)})


def _register_all() -> None:
    import benchmarl.algorithms as algorithms

    for n in dir(algorithms):
        c = getattr(algorithms, n)
        if isinstance(c, type) and issubclass(c, AlgorithmConfig) and c is not AlgorithmConfig:
            _masked_classes(c)


_register_all()
