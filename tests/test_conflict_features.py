"""ObservationConfig.conflict_features: the extra per-obstacle entries, by value."""

import dataclasses

import numpy as np
import pytest

import swarm_env
from swarm_env.config import make_config


def _cfg(on: bool):
    cfg = make_config("random")
    return dataclasses.replace(cfg, observation=dataclasses.replace(cfg.observation, conflict_features=on))


def test_layout_off_is_unchanged_and_on_adds_four_per_obstacle():
    off, on = swarm_env.parallel_env(_cfg(False)), swarm_env.parallel_env(_cfg(True))
    assert off.observation_space("drone_0").shape == (68,)
    assert on.observation_space("drone_0").shape == (68 + 4 * 3,)
    o_off, _ = off.reset(seed=3)
    o_on, _ = on.reset(seed=3)
    for _ in range(30):
        acts = {a: np.zeros(3, np.float32) for a in off.agents}
        o_off, *_ = off.step(acts)
        o_on, *_ = on.step(acts)
    base = 7 + 3 + 7 * 4
    for a in off.agents:
        np.testing.assert_array_equal(o_on[a][:base], o_off[a][:base])
        for s in range(3):  # the v0 entries of each obstacle slot are unchanged
            np.testing.assert_array_equal(
                o_on[a][base + 14 * s : base + 14 * s + 10], o_off[a][base + 10 * s : base + 10 * s + 10]
            )


def test_time_to_closest_approach_and_miss_vector_by_value():
    env = swarm_env.parallel_env(_cfg(True))
    env.reset(seed=11)
    for _ in range(25):
        obs, *_ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    pos, vel, _ = env.core.drone_states()
    _, est_p, est_v, _ = env.core.obstacle_states()
    base = 7 + 3 + 7 * 4
    checked = 0
    for i, a in enumerate(env.possible_agents):
        if a not in obs:
            continue
        for o in range(len(est_p)):
            slot = obs[a][base + 14 * o : base + 14 * (o + 1)]
            rel = est_p[o] - pos[i]
            if np.hypot(rel[0], rel[1]) >= 60.0:
                assert not slot.any()
                continue
            w = est_v[o] - vel[i]
            t = float(np.clip(-rel @ w / (w @ w), 0.0, 5.0))
            miss = rel + t * w
            assert slot[9] == 1.0
            assert slot[10] == pytest.approx(t / 5.0, abs=1e-6)
            np.testing.assert_allclose(slot[11:14], np.clip(miss / 10.0, -1, 1), atol=1e-6)
            checked += 1
    assert checked >= 12, "obstacles must be in range of most drones at 2.5 s"


def test_flag_is_type_checked():
    from swarm_env.config import ObservationConfig

    with pytest.raises(TypeError, match=r"observation\.conflict_features"):
        ObservationConfig(conflict_features=1)
