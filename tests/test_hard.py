"""The `hard` preset, the disturbance options and the per-encounter metrics from Python."""

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import swarm_env
from swarm_env import _core
from swarm_env.config import ScenarioConfig, SensorConfig, WindConfig, make_config
from swarm_env.expert import evaluate_expert, run_expert_episode


def test_hard_preset_layout_and_registration():
    cfg = make_config("hard")
    assert cfg == ScenarioConfig.hard()
    assert cfg.observation.max_obstacles == 5
    env = gym.make("swarm_env/SwarmHard-v0")
    assert env.observation_space.shape == (12 * (7 + 3 + 28 + 50),)
    par = swarm_env.parallel_env("hard")
    counts = set()
    for seed in range(40):
        par.reset(seed=seed)
        counts.add(len(par.core.obstacle_states()[0]))
    assert counts == {1, 2, 3, 4, 5}


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"wind": WindConfig(gust_sigma_mps2=(0.1, -0.2, 0.0))}, "wind.gust_sigma_mps2[1]"),
        ({"wind": WindConfig(gust_time_constant_s=0.0)}, "wind.gust_time_constant_s"),
        ({"wind": WindConfig(random_horizontal_mps2=(1.0, 0.5))}, "wind.random_horizontal_mps2"),
        ({"sensor": SensorConfig(dropout_probability=1.5)}, "sensor.dropout_probability"),
        ({"sensor": SensorConfig(dropout_mean_steps=0.5)}, "sensor.dropout_mean_steps"),
        ({"encounter_radius_m": -1.0}, "encounter_radius_m"),
    ],
)
def test_bad_disturbances_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        dataclasses.replace(ScenarioConfig.random(), **kwargs)


def test_disturbance_types_are_checked():
    with pytest.raises(ValueError, match=r"wind.gust_sigma_mps2\[0\]"):
        WindConfig(gust_sigma_mps2=(float("nan"), 0.0, 0.0))
    with pytest.raises(TypeError, match="wind must be a WindConfig"):
        ScenarioConfig(wind={"constant_mps2": (0, 0, 0)})
    with pytest.raises(ValueError, match=r"sensor\.delay_steps"):
        SensorConfig(delay_steps=-1)


def test_constant_wind_drift_through_the_parallel_env():
    w = (0.2, -0.1, 0.05)
    cfg = dataclasses.replace(ScenarioConfig.paper(), obstacles=(), wind=WindConfig(constant_mps2=w))
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=0)
    p0, v0, _ = env.core.drone_states()
    k = 50
    for _ in range(k):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    p, v, _ = env.core.drone_states()
    expect = p0 + k * 0.1 * v0 + 0.01 * np.array(w) * k * (k - 1) / 2
    np.testing.assert_allclose(p, expect, atol=1e-9)
    np.testing.assert_allclose(v, v0 + k * 0.1 * np.array(w), atol=1e-12)


def test_disturbances_off_leave_random_episodes_unchanged():
    # Zero-valued options are the defaults: the same episode, bit for bit.
    a = evaluate_expert("random", "pso-mpc", [5, 6])
    b = evaluate_expert(
        dataclasses.replace(
            ScenarioConfig.random(),
            wind=WindConfig(gust_time_constant_s=7.0),
            sensor=SensorConfig(dropout_mean_steps=4.0),
        ),
        "pso-mpc",
        [5, 6],
    )
    keys = ["min_obstacle_distance_continuous_m", "formation_rms_m", "pso_runs", "encounter_time_s"]
    assert [[r[k] for k in keys] for r in a] == [[r[k] for k in keys] for r in b]


def test_per_encounter_metrics_in_python():
    m, _ = run_expert_episode("paper", "pso-mpc-paper", seed=0)
    assert len(m["encounter_time_s"]) == 2 and all(t > 0 for t in m["encounter_time_s"])
    assert all(isinstance(r, int) and r >= 1 for r in m["encounter_pso_runs"])
    assert m["mean_encounter_time_s"] == pytest.approx(np.mean(m["encounter_time_s"]))
    assert min(m["obstacle_min_distance_continuous_m"]) == m["min_obstacle_distance_continuous_m"]
    # Without a controller the PSO counts are None, the geometry is still measured.
    env = swarm_env.parallel_env("paper")
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    mm = env.metrics()
    assert mm["encounter_pso_runs"] == [None, None] and mm["mean_encounter_pso_runs"] is None
    assert all(t is not None for t in mm["encounter_time_s"])


def test_hard_episodes_run_with_the_expert():
    rows = evaluate_expert("hard", "pso-mpc", [1_000_000, 1_000_001, 1_000_002])
    assert all(len(r["encounter_time_s"]) == len(r["obstacle_min_distance_continuous_m"]) for r in rows)
    assert json.loads(_core.preset_config_json("hard"))["sensor"]["delay_steps"] == 1


def test_evaluate_pools_the_encounters():
    from swarm_env.evaluate import evaluate, format_summary, summarize

    rows = evaluate("pso-mpc-paper", "paper", episodes=2, seed=0, progress=False)
    s = summarize(rows)
    pooled = s["per_encounter.encounter_time_s"]
    assert pooled["n"] == 4
    assert pooled["mean"] == pytest.approx(np.mean([t for r in rows for t in r["encounter_time_s"]]))
    assert s["per_encounter.encounter_pso_runs"]["n"] == 4
    assert "per_encounter.encounter_time_s" in format_summary("x", s)
