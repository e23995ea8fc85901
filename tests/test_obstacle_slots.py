"""The nearest-obstacle slot adapter (swarm_env.policy_runner.ObstacleSlots): a model trained
with fewer obstacle slots than the scenario sees the nearest visible estimates, by value against
the Rust layout of an env with fewer slots, and is refused without it."""

import numpy as np
import pytest

import swarm_env
from swarm_env.config import ObservationConfig, ObstacleSpec, ScenarioConfig
from swarm_env.policy_runner import ObstacleSlots, obstacle_slot_adapter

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
def test_with_few_obstacles_it_is_the_smaller_envs_observation_reordered(conflict):
    per = 14 if conflict else 10
    wide, narrow = _steps(_cfg(FIVE[:3], 5, conflict)), _steps(_cfg(FIVE[:3], 3, conflict))
    adapt = obstacle_slot_adapter(_cfg(FIVE[:3], 5, conflict), PREFIX + per * 3)
    assert (adapt.env_slots, adapt.model_slots, adapt.per) == (5, 3, per)
    for w, n in zip(wide, narrow):
        assert w.shape[1] == PREFIX + per * 5 and n.shape[1] == PREFIX + per * 3
        got = adapt(w)
        want = np.stack([_nearest_first(r, per, 3, 3) for r in n])  # the Rust 3-slot layout, sorted
        np.testing.assert_array_equal(got, want)
    assert adapt.dropped == 0 and adapt.decisions == 12 * len(wide)


def test_with_more_visible_obstacles_it_keeps_the_nearest_and_counts_the_rest():
    obs = _steps(_cfg(FIVE, 5))
    adapt = obstacle_slot_adapter(_cfg(FIVE, 5), PREFIX + 14 * 3)
    more = 0
    for o in obs:
        np.testing.assert_array_equal(adapt(o), np.stack([_nearest_first(r, 14, 5, 3) for r in o]))
        more += int(np.count_nonzero((o[:, PREFIX + 9 :: 14] > 0.5).sum(axis=1) > 3))
    assert more > 0, "the scenario must show some drone more than 3 obstacles"
    assert adapt.dropped == more


def test_padding_to_more_slots_and_bad_layouts():
    a = ObstacleSlots(PREFIX, 10, 3, 5)
    row = np.zeros((2, PREFIX + 30), np.float32)
    row[:, PREFIX + 9] = 1.0
    row[:, PREFIX] = 0.5
    out = a(row)
    assert out.shape == (2, PREFIX + 50)
    np.testing.assert_array_equal(out[:, : PREFIX + 10], row[:, : PREFIX + 10])
    assert not out[:, PREFIX + 10 :].any()
    with pytest.raises(ValueError, match="shape"):
        a(np.zeros((2, PREFIX + 31), np.float32))
    with pytest.raises(ValueError, match="k_neighbors"):
        obstacle_slot_adapter(_cfg(FIVE, 5), PREFIX + 14 * 3 + 1)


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


def test_it_matches_the_cores_nearest_slots():
    """The core's ObservationConfig(obstacle_slots="nearest") with 3 slots over the same 5
    obstacles is the reference (it ranks in f64, the adapter from the float32 observation)."""
    wide = _steps(_cfg(FIVE, 5))
    core = ScenarioConfig(
        obstacles=FIVE,
        observation=ObservationConfig(max_obstacles=3, conflict_features=True, obstacle_slots="nearest"),
    )
    narrow = _steps(core)
    adapt = obstacle_slot_adapter(_cfg(FIVE, 5), PREFIX + 14 * 3)
    for w, n in zip(wide, narrow):
        np.testing.assert_array_equal(adapt(w), n)
    assert adapt.dropped > 0
