"""A centralised critic for parameter-shared PPO (MAPPO-style) in stable-baselines3.

MAPPO (Yu et al., 2022, "The surprising effectiveness of PPO in cooperative multi-agent games")
trains one actor shared by all agents on each agent's own observation and a critic on the
global state. Here each row of :class:`swarm_env.vector.SwarmVecEnv` built with
``observe_state=True`` is ``[own observation (D), global state (S)]``;
:class:`CentralCriticPolicy` is SB3's ``ActorCriticPolicy`` whose actor network reads the
first ``local_obs_dim`` entries only and whose critic reads the whole row. At execution the
policy is decentralised: the action depends on the drone's own observation alone.

    from stable_baselines3 import PPO
    from swarm_env.integrations.sb3_mappo import CentralCriticPolicy
    venv = SwarmVecEnv(16, observe_state=True)
    PPO(CentralCriticPolicy, venv, policy_kwargs={"local_obs_dim": venv.local_obs_dim})

Needs the rl extra (torch, stable-baselines3).
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn


def _mlp(in_dim: int, sizes: list[int], activation_fn: type[nn.Module]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    last = in_dim
    for h in sizes:
        layers += [nn.Linear(last, h), activation_fn()]
        last = h
    return nn.Sequential(*layers), last


class SplitMlpExtractor(nn.Module):
    """SB3's ``MlpExtractor`` with the actor restricted to the first ``local_dim`` features.

    Same attribute names as SB3's (``policy_net``, ``value_net``, ``latent_dim_pi``,
    ``latent_dim_vf``), so tools that read an ``MlpExtractor`` read this one too."""

    def __init__(
        self,
        feature_dim: int,
        local_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        device: th.device | str = "auto",
    ) -> None:
        super().__init__()
        if not 0 < local_dim <= feature_dim:
            raise ValueError(f"local_obs_dim must be in 1…{feature_dim}, got {local_dim}")
        pi = net_arch.get("pi", []) if isinstance(net_arch, dict) else list(net_arch)
        vf = net_arch.get("vf", []) if isinstance(net_arch, dict) else list(net_arch)
        self.local_dim = int(local_dim)
        self.policy_net, self.latent_dim_pi = _mlp(self.local_dim, pi, activation_fn)
        self.value_net, self.latent_dim_vf = _mlp(feature_dim, vf, activation_fn)

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        latent: th.Tensor = self.policy_net(features[..., : self.local_dim])
        return latent

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        latent: th.Tensor = self.value_net(features)
        return latent


class CentralCriticPolicy(ActorCriticPolicy):
    """Decentralised actor on the own observation, centralised critic on the whole row.

    ``local_obs_dim`` is the length of the own observation at the start of each row
    (``SwarmVecEnv.local_obs_dim``). Use with the default flatten features extractor and
    ``share_features_extractor=True`` (the default), so the features are the raw row."""

    def __init__(self, *args: Any, local_obs_dim: int, **kwargs: Any) -> None:
        self.local_obs_dim = int(local_obs_dim)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        # SB3 annotates mlp_extractor as MlpExtractor but uses only its interface (forward,
        # forward_actor, forward_critic, latent_dim_pi/vf), and its own custom-policy guide
        # assigns a plain nn.Module here; SplitMlpExtractor provides that interface.
        self.mlp_extractor = SplitMlpExtractor(  # type: ignore[assignment]
            self.features_dim, self.local_obs_dim, self.net_arch, self.activation_fn, self.device
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["local_obs_dim"] = self.local_obs_dim
        return data
