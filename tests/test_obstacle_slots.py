"""The nearest-obstacle adapter (swarm_env.integrations.policy_runner.NearestObstacles): a model trained with
fewer obstacle slots than the scenario sees the nearest visible estimates (the core's
ObservationConfig(obstacle_slots="nearest")), checked by value against a Python ranking of the
scenario-order layout, counts the decisions with more visible obstacles than its slots, and is
refused without it."""

import numpy as np
import pytest

import swarm_env
from swarm_env.config import ObservationConfig, ObstacleSpec, ScenarioConfig
from swarm_env.integrations.policy_runner import NearestObstacles

PREFIX = 7 + 3 + 7 * 4

# Obstacles crossing the paper swarm's path ahead of it (positions m, velocities m/s).
FIVE = (
    ObstacleSpec((75.0, -19.0, 10.0), (0.0, 6.0, 0.0)),
    ObstacleSpec((40.0, 25.0, 10.0), (0.0, -7.0, 0.0)),
    ObstacleSpec((55.0, -5.0, 11.0), (-3.0, 2.0, 0.0)),
    ObstacleSpec((30.0, 12.0, 9.0), (1.0, -4.0, 0.0)),
    ObstacleSpec((20.0, -30.0, 10.0), (2.0, 8.0, 0.0)),
)


def _cfg(obstacles, slots: int, conflict: bool = True) -> ScenarioConfig:
    return ScenarioConfig(
        obstacles=obstacles, observation=ObservationConfig(max_obstacles=slots, conflict_features=conflict)
    )


def _steps(cfg, n: int = 20):
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=5)
    out = []
    for _ in range(n):
        out.append(env.core.observations())
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    return out


def _nearest_first(row: np.ndarray, per: int, slots: int, keep: int) -> np.ndarray:
    """Reference: a python loop over the slots of one observation row."""
    blocks = [row[PREFIX + per * s : PREFIX + per * (s + 1)] for s in range(slots)]
    vis = [(float(np.hypot(b[0], b[1])), s) for s, b in enumerate(blocks) if b[9] > 0.5]
    out = np.zeros(PREFIX + per * keep, np.float32)
    out[:PREFIX] = row[:PREFIX]
    for k, (_, s) in enumerate(sorted(vis)[:keep]):
        out[PREFIX + per * k : PREFIX + per * (k + 1)] = blocks[s]
    return out


@pytest.mark.parametrize("conflict", [False, True])
@pytest.mark.parametrize("obstacles", [FIVE[:3], FIVE], ids=["3 obstacles", "5 obstacles"])
def test_the_model_sees_the_nearest_visible_estimates_and_the_rest_is_counted(conflict, obstacles):
    per = 14 if conflict else 10
    wide = _cfg(obstacles, 5, conflict)
    adapt = NearestObstacles(wide, PREFIX + per * 3)
    assert (adapt.model_slots, adapt.per, adapt.model_dim) == (3, per, PREFIX + per * 3)
    seen = _steps(adapt.scenario(wide))  # the core's nearest layout, one slot more than the model's
    more = 0
    for w, n in zip(_steps(wide), seen):
        assert w.shape[1] == PREFIX + per * 5 and n.shape[1] == PREFIX + per * 4
        want = np.stack([_nearest_first(r, per, 5, 3) for r in w])  # ranked here from scenario order
        np.testing.assert_array_equal(adapt(n), want)
        more += int(np.count_nonzero((w[:, PREFIX + 9 :: per] > 0.5).sum(axis=1) > 3))
    assert adapt.decisions == 12 * len(seen) and adapt.dropped == more
    assert (more > 0) == (len(obstacles) > 3), "5 obstacles must show some drone more than 3"


def test_padding_to_more_slots_and_bad_layouts():
    three = _cfg(FIVE[:3], 3, conflict=False)
    adapt = NearestObstacles(three, PREFIX + 10 * 5)  # a model with 5 slots on a 3-obstacle scenario
    for o in _steps(adapt.scenario(three)):
        out = adapt(o)
        assert out.shape == (12, PREFIX + 50)
        assert not out[:, PREFIX + 30 :].any(), "slots beyond the scenario's obstacles are absent"
    with pytest.raises(ValueError, match="shape"):
        adapt(np.zeros((2, PREFIX + 50), np.float32))
    with pytest.raises(ValueError, match="k_neighbors"):
        NearestObstacles(_cfg(FIVE, 5), PREFIX + 14 * 3 + 1)


def test_models_with_fewer_slots_are_refused_on_hard_unless_adapted():
    from pathlib import Path

    from _support import require

    require("stable_baselines3")

    from swarm_env import evaluate as ev

    model = Path(__file__).resolve().parents[1] / "models" / "ppo_s0.zip"
    with pytest.raises(ValueError, match="obstacle_slots"):
        ev.evaluate(f"sb3:{model}", "hard", episodes=1, progress=False)
    with pytest.raises(ValueError, match="obstacle_slots applies"):
        ev.evaluate("pso-mpc", "hard", episodes=1, progress=False, obstacle_slots="nearest")
    (m,) = ev.evaluate(f"sb3:{model}", "hard", episodes=1, progress=False, obstacle_slots="nearest")
    assert 0.0 <= m["obstacle_slots_dropped_rate"] <= 1.0
