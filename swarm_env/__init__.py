"""swarm-env: a Rust-backed multi-agent RL environment of a UAV swarm that keeps formation
while avoiding moving obstacles (Sineglazov & Taranov's hybrid PSO-MPC scenario).

Quick start::

    import swarm_env
    env = swarm_env.parallel_env(scenario="paper")          # PettingZoo ParallelEnv
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

    import gymnasium as gym
    genv = gym.make("swarm_env/Swarm-v0")                  # centralised Gymnasium env
"""

from __future__ import annotations

from typing import Any

from swarm_env import _core
from swarm_env.config import (
    FilterConfig,
    ObservationConfig,
    ObstacleSpec,
    RandomObstacles,
    RewardConfig,
    ScenarioConfig,
    SensorConfig,
    SwarmConfig,
    make_config,
)
from swarm_env.expert import ExpertConfig, PsoMpcExpert
from swarm_env.gym_env import SwarmGymEnv
from swarm_env.parallel import SwarmParallelEnv
from swarm_env.shield import SafetyShield, ShieldConfig

__version__ = _core.__version__

__all__ = [
    "ExpertConfig",
    "FilterConfig",
    "ObservationConfig",
    "ObstacleSpec",
    "PsoMpcExpert",
    "RandomObstacles",
    "RewardConfig",
    "SafetyShield",
    "ScenarioConfig",
    "SensorConfig",
    "ShieldConfig",
    "SwarmConfig",
    "SwarmGymEnv",
    "SwarmParallelEnv",
    "env",
    "make_config",
    "parallel_env",
]


def parallel_env(
    scenario: str | ScenarioConfig = "paper", render_mode: str | None = None, **kwargs: Any
) -> SwarmParallelEnv:
    """The PettingZoo ``ParallelEnv`` (see :class:`SwarmParallelEnv` for spaces, rewards, ends)."""
    return SwarmParallelEnv(scenario, render_mode, **kwargs)


def env(scenario: str | ScenarioConfig = "paper", render_mode: str | None = None, **kwargs: Any):
    """The PettingZoo AEC form (``parallel_to_aec`` of :func:`parallel_env`)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, render_mode, **kwargs))


def _register() -> None:
    import gymnasium

    for env_id, scenario in (("swarm_env/Swarm-v0", "paper"), ("swarm_env/SwarmRandom-v0", "random")):
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="swarm_env.gym_env:SwarmGymEnv",
                max_episode_steps=160,
                kwargs={"scenario": scenario},
                vector_entry_point="swarm_env.gym_vector:SwarmVectorEnv",
            )


_register()
