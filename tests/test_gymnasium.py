"""Gymnasium's and SB3's checkers on the centralised env."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from _support import require
from gymnasium.utils.env_checker import check_env

import swarm_env

# The registered ids, and a 120-drone grid of the large family (ScenarioConfig.large(30)).
# The quadrotor's id (acceleration level) and its other action levels.
QUADROTOR_LEVELS = ("attitude_thrust", "body_rates_thrust", "motor_speeds")
IDS = [
    "swarm_env/Swarm-v0",
    "swarm_env/SwarmRandom-v0",
    "swarm_env/SwarmHard-v0",
    "large-120",
    "swarm_env/SwarmQuadrotor-v0",
    *(f"quadrotor-{level}" for level in QUADROTOR_LEVELS),
    "swarm_env/SwarmField-v1",
]


def _make(env_id, **kw):
    if env_id == "large-120":
        return gym.make("swarm_env/Swarm-v0", scenario=swarm_env.ScenarioConfig.large(30), **kw)
    if env_id.startswith("quadrotor-"):
        level = env_id.removeprefix("quadrotor-")
        dyn = swarm_env.DynamicsConfig(model="quadrotor", action=level)
        return gym.make("swarm_env/SwarmQuadrotor-v0", dynamics=dyn, **kw)
    return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_without_warnings(env_id):
    env = _make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # check_env itself warns when render_mode is None (it then skips its render checks);
    # that one is about the checker's coverage, not about the env. Nothing else may warn.
    messages = [
        str(w.message) for w in caught if "render" not in str(w.message).lower() or "render_mode" not in str(w.message)
    ]
    assert messages == [], messages
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_with_rendering(env_id):
    env = _make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_make_episode_runs_to_the_configured_limit():
    env = gym.make("swarm_env/Swarm-v0", scenario=swarm_env.ScenarioConfig(obstacles=()))
    assert env.spec.max_episode_steps is None  # the env ends its own episodes (episode_steps)
    obs, info = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    steps = 0
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        steps += 1
        assert type(r) is float and type(term) is bool and type(trunc) is bool
        if term or trunc:
            break
    assert steps == 160 and trunc and not term
    assert info["metrics"]["survivors"] == 12


def test_a_crash_terminates_the_centralised_episode():
    env = gym.make("swarm_env/Swarm-v0")
    env.reset(seed=0)
    while True:
        _, _r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        if term or trunc:
            break
    assert term and not trunc
    assert "obstacle_collision" in info["causes"].values()
    with pytest.raises(RuntimeError):
        env.unwrapped.step(np.zeros(env.action_space.shape, np.float32))


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    require("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = _make(env_id)
    if env_id == "large-120":
        assert env.unwrapped.config.n_drones == 120
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    # SB3 advises symmetric/normalised Box spaces: ours already are; nothing may warn.
    assert [str(w.message) for w in caught] == []
