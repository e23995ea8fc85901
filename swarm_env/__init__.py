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

The trainer integrations (stable-baselines3, Ray RLlib) are in :mod:`swarm_env.integrations`,
each behind its extra; importing ``swarm_env`` imports none of them.
"""

from __future__ import annotations

from swarm_env import _core
from swarm_env.config import (
    DynamicsConfig,
    FilterConfig,
    ObservationConfig,
    ObstacleSpec,
    QuadrotorParams,
    RandomObstacles,
    RangeBearingConfig,
    RewardConfig,
    ScenarioConfig,
    SensorConfig,
    SwarmConfig,
    TrackerConfig,
    WindConfig,
    make_config,
)
from swarm_env.expert import ExpertConfig, PsoMpcExpert
from swarm_env.gym_env import SwarmGymEnv
from swarm_env.parallel import SwarmParallelEnv
from swarm_env.shield import SafetyShield, ShieldConfig
from swarm_env.swarm_v0 import env, parallel_env, raw_env

__version__ = _core.__version__

__all__ = [
    "DynamicsConfig",
    "ExpertConfig",
    "FilterConfig",
    "ObservationConfig",
    "ObstacleSpec",
    "PsoMpcExpert",
    "QuadrotorParams",
    "RandomObstacles",
    "RangeBearingConfig",
    "RewardConfig",
    "SafetyShield",
    "ScenarioConfig",
    "SensorConfig",
    "ShieldConfig",
    "SwarmConfig",
    "SwarmGymEnv",
    "SwarmParallelEnv",
    "TrackerConfig",
    "WindConfig",
    "env",
    "make_config",
    "parallel_env",
    "raw_env",
]


def _register() -> None:
    """Registers the ids in Gymnasium's registry and, with PettingZoo ≥ 1.28, in PettingZoo's
    (parallel and AEC). No ``max_episode_steps`` / ``max_cycles``: the env ends its own
    episodes at the configured ``episode_steps`` (an override such as
    ``gym.make(id, episode_steps=200)`` is honoured)."""
    import gymnasium
    import pettingzoo

    ids = (
        ("swarm_env/Swarm-v0", "paper"),
        ("swarm_env/SwarmRandom-v0", "random"),
        ("swarm_env/SwarmHard-v0", "hard"),
        ("swarm_env/SwarmQuadrotor-v0", "quadrotor"),
        ("swarm_env/SwarmField-v1", "field"),
    )
    for env_id, scenario in ids:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="swarm_env.gym_env:SwarmGymEnv",
                kwargs={"scenario": scenario},
                vector_entry_point="swarm_env.gym_vector:SwarmVectorEnv",
            )
    if hasattr(pettingzoo, "register"):  # the registry is new in PettingZoo 1.28
        for env_id, scenario in ids:
            kwargs = {"scenario": scenario}
            if env_id not in pettingzoo.parallel_registry:
                pettingzoo.register("parallel", env_id, entry_point="swarm_env.swarm_v0:parallel_env", kwargs=kwargs)
            if env_id not in pettingzoo.aec_registry:
                pettingzoo.register("aec", env_id, entry_point="swarm_env.swarm_v0:env", kwargs=kwargs)


_register()
