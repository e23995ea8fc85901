"""Bad input gets a clear Python exception and corrupts nothing."""

import math

import numpy as np
import pytest

import swarm_env
from swarm_env import ObstacleSpec, RandomObstacles, ScenarioConfig, SensorConfig, SwarmConfig


def fresh(scenario="paper"):
    env = swarm_env.parallel_env(scenario)
    env.reset(seed=0)
    return env


def zeros(env):
    return {a: np.zeros(3, np.float32) for a in env.agents}


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent_and_changes_nothing(bad):
    env = fresh()
    before = env.state().copy()
    acts = zeros(env)
    acts["drone_5"] = np.array([0.0, bad, 0.0], np.float32)
    with pytest.raises(ValueError, match="drone_5"):
        env.step(acts)
    assert np.array_equal(env.state(), before)
    obs, *_ = env.step(zeros(env))  # still usable
    assert all(np.isfinite(o).all() for o in obs.values())


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((3, 1)), np.zeros(4), "abc", None, [1, 2, "x"]])
def test_malformed_action_names_the_agent(bad):
    env = fresh()
    acts = zeros(env)
    acts["drone_2"] = bad
    with pytest.raises(ValueError, match="drone_2"):
        env.step(acts)


def test_unknown_and_missing_agents():
    env = fresh()
    acts = zeros(env)
    acts["drone_99"] = np.zeros(3)
    with pytest.raises(ValueError, match="drone_99"):
        env.step(acts)
    acts = zeros(env)
    del acts["drone_3"]
    with pytest.raises(ValueError, match="drone_3"):
        env.step(acts)
    with pytest.raises(TypeError):
        env.step([np.zeros(3)] * 12)


def test_out_of_range_actions_are_clipped():
    a = fresh()
    b = fresh()
    big = {k: np.array([50.0, -50.0, 7.0], np.float32) for k in a.agents}
    unit = {k: np.array([1.0, -1.0, 1.0], np.float32) for k in b.agents}
    oa = a.step(big)[0]
    ob = b.step(unit)[0]
    assert all(np.array_equal(oa[k], ob[k]) for k in oa)


def test_step_before_reset_and_after_end():
    env = swarm_env.parallel_env()
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    while env.agents:
        env.step(zeros(env))
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_actions_of_dead_agents_are_ignored():
    env = fresh()
    everyone = list(env.possible_agents)
    while len(env.agents) == 12:
        env.step({a: np.zeros(3, np.float32) for a in everyone})
    # Dead agents' entries (even NaN) are ignored.
    dead = [a for a in everyone if a not in env.agents]
    acts = {a: np.zeros(3, np.float32) for a in env.agents}
    acts[dead[0]] = np.array([np.nan] * 3)
    obs, *_ = env.step(acts)
    assert dead[0] not in obs


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"ts": 0.0}, "ts"),
        ({"ts": -0.1}, "ts"),
        ({"ts": math.nan}, "ts"),
        ({"horizon": 0}, "horizon"),
        ({"episode_steps": 0}, "episode_steps"),
        ({"safety_radius_m": -1.0}, "safety_radius_m"),
        ({"swarm": SwarmConfig(n_groups=0)}, "swarm.n_groups"),
        ({"swarm": SwarmConfig(max_acc=-1.0)}, "swarm.max_acc"),
        ({"swarm": SwarmConfig(max_acc_z=-3.0)}, "swarm.max_acc_z"),
        ({"swarm": SwarmConfig(slot_spacing_m=0.1)}, "swarm.slot_spacing_m"),
        ({"swarm": SwarmConfig(group_spacing_m=6.2)}, "swarm.slot_spacing_m"),
        ({"sensor": SensorConfig(noise_sigma_m=-0.1)}, "sensor.noise_sigma_m"),
        ({"obstacles": RandomObstacles(count=(3, 1))}, "obstacles.count"),
        ({"obstacles": RandomObstacles(crossing_angle_deg=(0.0, 90.0))}, "obstacles.crossing_angle_deg"),
        ({"obstacles": (ObstacleSpec((0, 0, 10), (0, 1, 0)),) * 4}, "observation.max_obstacles"),
    ],
)
def test_invalid_configuration_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        swarm_env.parallel_env("paper", **kwargs)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: SwarmConfig(max_acc=math.nan), "swarm.max_acc"),
        (lambda: SwarmConfig(n_groups=2.5), "swarm.n_groups"),
        (lambda: SwarmConfig(n_groups=-1), "swarm.n_groups"),
        (lambda: SwarmConfig(front_center_m=(0, 0)), "swarm.front_center_m"),
        (lambda: ObstacleSpec((0, 0, math.inf), (0, 0, 0)), "obstacle.position_m"),
        (lambda: ObstacleSpec((0, 0, 0), (0, 0, 0), motion="teleport"), "obstacle.motion"),
        (lambda: SensorConfig(noise_sigma_m="loud"), "sensor.noise_sigma_m"),
    ],
)
def test_malformed_sub_configs(make, field):
    with pytest.raises((ValueError, TypeError), match=field.replace(".", r"\.")):
        make()


def test_malformed_obstacle_lists_and_unknown_fields():
    with pytest.raises(TypeError, match="obstacles"):
        ScenarioConfig(obstacles=[{"position_m": (0, 0, 0)}])
    with pytest.raises(TypeError, match="obstacles"):
        ScenarioConfig(obstacles="two")
    with pytest.raises(TypeError, match="episode_stepz"):
        swarm_env.parallel_env("paper", episode_stepz=10)
    with pytest.raises(ValueError, match="scenario"):
        swarm_env.parallel_env("moon")
    with pytest.raises(ValueError, match="render_mode"):
        swarm_env.parallel_env("paper", render_mode="ascii")
    with pytest.raises(TypeError, match="seed"):
        swarm_env.parallel_env().reset(seed="abc")
    with pytest.raises(ValueError, match="seed"):
        swarm_env.parallel_env().reset(seed=-1)


def test_core_rejects_bad_json_and_state():
    from swarm_env import _core

    with pytest.raises(ValueError, match="config"):
        _core.CoreEnv("{not json")
    with pytest.raises(ValueError, match="tss"):
        _core.CoreEnv('{"tss": 1}')
    core = _core.CoreEnv(ScenarioConfig.paper().to_json(), 0)
    with pytest.raises(ValueError, match="state"):
        core.__setstate__(b"garbage")
    core.reset(0)
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((11, 3), np.float32))
    with pytest.raises(ValueError, match="render size"):
        core.render(0, 10)


def test_gym_bad_actions():
    import gymnasium as gym

    env = gym.make("swarm_env/Swarm-v0").unwrapped
    with pytest.raises(RuntimeError):
        env.step(np.zeros(36, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(35, np.float32))
    a = np.zeros(36, np.float32)
    a[3 * 4 + 2] = np.nan
    with pytest.raises(ValueError, match="drone_4"):
        env.step(a)


@pytest.mark.parametrize("field,value", [("particles", 10**9), ("iterations", 10**7)])
def test_expert_pso_sizes_are_bounded(field, value):
    from swarm_env.expert import ExpertConfig, PsoConfig

    with pytest.raises(ValueError, match=f"expert.pso.{field}"):
        ExpertConfig(pso=PsoConfig(**{field: value}))


def test_vector_env_render_size_is_checked():
    from _support import require

    require("stable_baselines3")
    from swarm_env.vector import SwarmVecEnv

    for bad in [(16, float("inf")), (8, 400), "big"]:
        with pytest.raises(ValueError, match="render_size"):
            SwarmVecEnv(num_worlds=1, render_size=bad)
