"""Typed configuration: Python defaults mirror the Rust presets; configs round-trip."""

import dataclasses
import json

import pytest

import swarm_env
from swarm_env import _core
from swarm_env.config import ObstacleSpec, RandomObstacles, ScenarioConfig, make_config


@pytest.mark.parametrize(
    "name, make",
    [
        ("paper", ScenarioConfig.paper),
        ("random", ScenarioConfig.random),
        ("hard", ScenarioConfig.hard),
        ("large", ScenarioConfig.large),
    ],
)
def test_python_defaults_match_the_rust_presets(name, make):
    assert json.loads(make().to_json()) == json.loads(_core.preset_config_json(name))
    assert ScenarioConfig.from_core(json.loads(_core.preset_config_json(name))) == make()


def test_large_preset_is_a_grid_of_diamonds_with_scaled_obstacles():
    cfg = make_config("large")
    assert cfg.n_drones == 1200 and (cfg.swarm.columns, cfg.swarm.drones_per_group) == (15, 4)
    assert isinstance(cfg.obstacles, RandomObstacles)
    assert tuple(cfg.obstacles.count) == (10, 30)
    assert tuple(cfg.obstacles.crossing_offset_m) == (-4.0, 194.0)
    # A constant-size observation: the 5 nearest visible obstacles, the subgroup's grid position.
    ob = cfg.observation
    assert (ob.max_obstacles, ob.obstacle_slots, ob.subgroup_feature) == (5, "nearest", "grid_position")
    small = ScenarioConfig.large(3)
    assert dataclasses.replace(small, observation=ScenarioConfig.random().observation) == ScenarioConfig.random()
    core = _core.CoreEnv(cfg.to_json(), 0)
    obs = core.reset(0)
    assert obs.shape == (1200, 7 + 2 + 7 * 4 + 10 * 5) == (1200, 87)
    # The state keeps every obstacle the scenario can have (30 slots).
    assert core.state_dim == 7 * 1200 + 13 * 30 + 1
    for g in (3, 30, 1000):
        assert _core.CoreEnv(ScenarioConfig.large(g).to_json(), 0).obs_dim == 87
    with pytest.raises(ValueError, match="n_groups"):
        ScenarioConfig.large(0)
    with pytest.raises(TypeError, match="n_groups"):
        ScenarioConfig.large(2.5)
    with pytest.raises(ValueError, match="columns"):
        dataclasses.replace(cfg, swarm=dataclasses.replace(cfg.swarm, columns=0))


def test_overrides_and_aliases():
    cfg = make_config("random", episode_steps=50, ts=0.05)
    assert cfg.episode_steps == 50 and cfg.ts == 0.05 and isinstance(cfg.obstacles, RandomObstacles)
    assert make_config("paper", max_cycles=7).episode_steps == 7
    env = swarm_env.parallel_env("paper", max_cycles=7)
    assert env.config.episode_steps == 7


def test_explicit_obstacles_and_motion_models():
    obstacles = (
        ObstacleSpec((60, -20, 10), (0, 6, 0)),
        ObstacleSpec((90, 20, 10), (0, -5, 0), motion="constant_turn", turn_rate_rad_s=0.1),
        ObstacleSpec((120, 20, 10), (0, -5, 0), motion="random_accel", accel_sigma_mps2=0.5),
    )
    cfg = ScenarioConfig(obstacles=obstacles)
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=0)
    true, _est, _vel, _pred = env.core.obstacle_states()
    assert true.shape == (3, 3)
    assert abs(true[0] - (60, -20, 10)).max() < 1e-12
    assert ScenarioConfig.from_core(json.loads(cfg.to_json())) == cfg


def test_other_swarm_sizes():
    cfg = ScenarioConfig(swarm=swarm_env.SwarmConfig(n_groups=2, drones_per_group=6))
    env = swarm_env.parallel_env(cfg)
    obs, _ = env.reset(seed=0)
    assert len(obs) == 12
    assert env.observation_space("drone_0").shape == (7 + 2 + 7 * 4 + 10 * 3,)


def test_replace_revalidates():
    with pytest.raises(ValueError, match="horizon"):
        dataclasses.replace(ScenarioConfig.paper(), horizon=0)


def test_observation_options_are_validated_by_name():
    from swarm_env.config import ObservationConfig

    with pytest.raises(ValueError, match=r"observation\.obstacle_slots"):
        ObservationConfig(obstacle_slots="closest")
    with pytest.raises(TypeError, match=r"observation\.subgroup_feature"):
        ObservationConfig(subgroup_feature=1)
    # Scenario order needs a slot per obstacle; the nearest-obstacle slots take any number.
    few = dataclasses.replace(ScenarioConfig.large(30).observation, obstacle_slots="scenario_order")
    with pytest.raises(ValueError, match=r"observation\.max_obstacles"):
        dataclasses.replace(ScenarioConfig.large(30), observation=few)
    cfg = dataclasses.replace(
        ScenarioConfig.paper(), observation=ObservationConfig(max_obstacles=1, obstacle_slots="nearest")
    )
    core = _core.CoreEnv(cfg.to_json(), 0)
    assert core.obs_dim == 7 + 3 + 28 + 10 and core.state_dim == 7 * 12 + 13 * 2 + 1
