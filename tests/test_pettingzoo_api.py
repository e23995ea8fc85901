"""PettingZoo's own test battery on our envs (paper, random, hard and a 120-drone grid of the
large family, with deaths)."""

import dataclasses
import functools
import sys
import types

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import swarm_env

# 30 diamonds in a 4-column grid with 4–10 scaled crossing obstacles (ScenarioConfig.large).
LARGE_120 = swarm_env.ScenarioConfig.large(30)
# The quadrotor preset at its default acceleration level and at the other action levels.
QUADROTOR_LEVELS = [
    pytest.param(
        swarm_env.make_config("quadrotor", dynamics=swarm_env.DynamicsConfig(model="quadrotor", action=level)),
        id=f"quadrotor-{level}",
    )
    for level in ("attitude_thrust", "body_rates_thrust", "motor_speeds")
]
# Range–bearing sensing with the track score and the 1 m merge (docs/field.md, "Large swarms"):
# on the field preset and on the 120-drone grid.
SCORE_TRACKER = swarm_env.TrackerConfig(confirmation="score", merge_distance_m=1.0)
FIELD_SCORE = dataclasses.replace(swarm_env.make_config("field"), tracker=SCORE_TRACKER)
LARGE_120_FIELD_SCORE = dataclasses.replace(
    LARGE_120,
    sensor=dataclasses.replace(LARGE_120.sensor, model="range_bearing"),
    tracker=SCORE_TRACKER,
)
SCENARIOS = [
    "paper",
    "random",
    "hard",
    pytest.param(LARGE_120, id="large-120"),
    "quadrotor",
    *QUADROTOR_LEVELS,
    "field",
    pytest.param(FIELD_SCORE, id="field-score"),
    pytest.param(LARGE_120_FIELD_SCORE, id="large-120-field-score"),
]


def _cycles(scenario, n: int = 1000) -> int:
    """Fewer cycles for the 120-drone swarm (each cycle checks every agent): stays short."""
    return n if isinstance(scenario, str) or scenario.n_drones < 100 else n * 3 // 20


def test_large_120_is_the_120_drone_grid():
    assert LARGE_120.n_drones == 120 and LARGE_120.swarm.columns == 4


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_api(scenario):
    parallel_api_test(swarm_env.parallel_env(scenario), num_cycles=_cycles(scenario))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_seed(scenario):
    parallel_seed_test(lambda: swarm_env.parallel_env(scenario), num_cycles=_cycles(scenario, 500))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_aec_api(scenario):
    api_test(swarm_env.env(scenario), num_cycles=_cycles(scenario))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_aec_seed(scenario):
    seed_test(lambda: swarm_env.env(scenario), num_cycles=_cycles(scenario, 500))


def test_max_cycles():
    max_cycles_test(sys.modules["swarm_env"])


def test_max_cycles_large_120():
    mod = types.SimpleNamespace(
        env=functools.partial(swarm_env.env, LARGE_120),
        parallel_env=functools.partial(swarm_env.parallel_env, LARGE_120),
    )
    max_cycles_test(mod)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_state(scenario):
    state_test(swarm_env.env(scenario), swarm_env.parallel_env(scenario))


@pytest.mark.parametrize("scenario", ["paper", pytest.param(LARGE_120, id="large-120")])
def test_render(scenario):
    render_test(lambda render_mode=None: swarm_env.env(scenario, render_mode=render_mode))


def test_random_actions_kill_drones_and_they_leave_agents():
    """The checkers above must have seen agent deaths: random actions crash drones."""
    env = swarm_env.parallel_env("random")
    # The same world without the crash penalty (rewards do not affect the dynamics): the
    # rewards of the two differ by exactly the penalty on the step a drone crashes, else not.
    twin = swarm_env.parallel_env("random", reward=dataclasses.replace(env.config.reward, collision=0.0))
    penalty = env.config.reward.collision
    deaths = 0
    for seed in range(5):
        env.reset(seed=seed)
        twin.reset(seed=seed)
        while env.agents:
            before = list(env.agents)
            actions = {a: env.action_space(a).sample() for a in env.agents}
            obs, rew, term, trunc, infos = env.step(actions)
            _, rew0, term0, _, _ = twin.step(actions)
            assert term0 == term
            for a in before:
                assert rew[a] - rew0[a] == pytest.approx(-penalty if term[a] else 0.0, abs=1e-9), (a, term[a])
            assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(before)
            for a in before:
                if term[a]:
                    deaths += 1
                    assert a not in env.agents
                    assert infos[a]["cause"] in ("obstacle_collision", "drone_collision", "out_of_bounds", "ground")
                    assert rew[a] <= -penalty  # every other term is ≤ 0
            if not env.agents and any(trunc.values()):
                # At the time limit every remaining agent is truncated.
                assert all(trunc[a] or term[a] for a in before)
                assert "metrics" in infos[before[0]]
    assert deaths > 0


def test_paper_zero_action_front_drones_collide():
    env = swarm_env.parallel_env("paper")
    env.reset(seed=0)
    crashed = []
    while env.agents:
        _, rew, term, _, infos = env.step({a: np.zeros(3, np.float32) for a in env.agents})
        for a, t in term.items():
            if t:
                crashed.append(a)
                assert infos[a]["cause"] == "obstacle_collision"
                assert rew[a] < -100.0
    assert crashed and all(int(a.split("_")[1]) < 4 for a in crashed)
    m = env.metrics()
    assert m["obstacle_collisions"] == len(crashed)
    assert m["min_obstacle_distance_continuous_m"] < 1.0
