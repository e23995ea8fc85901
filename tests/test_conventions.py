"""Farama conventions: registries (Gymnasium and PettingZoo), PettingZoo's versioned module
layout, metadata, and episodes whose length is the configured ``episode_steps`` through every
constructor (no registration-level time limit overrides the config)."""

import importlib

import gymnasium as gym
import numpy as np
import pettingzoo
import pytest

import swarm_env
from swarm_env import ScenarioConfig

CFG_200 = ScenarioConfig(obstacles=(), episode_steps=200)  # nothing to crash into: runs to the limit


def test_versioned_module_layout_and_metadata():
    mod = importlib.import_module("swarm_env.swarm_v0")
    for name in ("env", "raw_env", "parallel_env"):
        assert callable(getattr(mod, name))
    par = mod.parallel_env()
    assert par.metadata["name"] == "swarm_v0" == mod.__name__.rsplit(".", 1)[1]
    aec = mod.env()
    raw = mod.raw_env()
    assert aec.metadata["name"] == raw.metadata["name"] == "swarm_v0"
    assert isinstance(raw, pettingzoo.AECEnv) and isinstance(aec, pettingzoo.AECEnv)
    # The order-enforcing wrapper is what distinguishes env from raw_env.
    assert type(aec).__name__ == "OrderEnforcingWrapper" and type(raw).__name__ != "OrderEnforcingWrapper"


@pytest.mark.parametrize("ts, fps", [(0.1, 10.0), (0.05, 20.0), (0.25, 4.0)])
def test_render_fps_is_one_frame_per_control_step(ts, fps):
    assert swarm_env.parallel_env("paper", ts=ts).metadata["render_fps"] == pytest.approx(fps)
    assert gym.make("swarm_env/Swarm-v0", ts=ts).unwrapped.metadata["render_fps"] == pytest.approx(fps)
    # The class attribute stays the paper's figure; an instance never changes another's.
    assert swarm_env.SwarmParallelEnv.metadata["render_fps"] == 10


def test_gymnasium_ids_have_no_time_limit_and_run_the_configured_length():
    for env_id in ("swarm_env/Swarm-v0", "swarm_env/SwarmRandom-v0", "swarm_env/SwarmHard-v0"):
        assert gym.spec(env_id).max_episode_steps is None
    for env in (
        gym.make("swarm_env/Swarm-v0", scenario=CFG_200),
        gym.make("swarm_env/Swarm-v0", obstacles=(), episode_steps=200),
    ):
        env.reset(seed=0)
        steps, term, trunc = 0, False, False
        while not (term or trunc):
            _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
            steps += 1
        assert (steps, term, trunc) == (200, False, True)
        assert info["metrics"]["steps"] == 200


def test_make_vec_runs_the_configured_length_and_reports_the_final_info():
    venv = gym.make_vec("swarm_env/Swarm-v0", num_envs=3, scenario=CFG_200)
    venv.reset(seed=5)
    a = np.zeros(venv.action_space.shape, np.float32)
    for k in range(1, 201):
        _, _, term, trunc, infos = venv.step(a)
        if k < 200:
            assert not term.any() and not trunc.any(), k
    assert trunc.all() and not term.any()
    assert infos["_final_info"].all()
    for e in range(3):
        fi = infos["final_info"][e]
        assert fi["metrics"]["steps"] == 200 and fi["metrics"]["survivors"] == 12
        assert "causes" not in fi  # nobody crashed
        assert fi["episode_end"]["length"] == 200


def test_make_vec_final_info_names_the_causes_of_a_crash():
    venv = gym.make_vec("swarm_env/Swarm-v0", num_envs=2)  # paper scenario: zero actions hit the obstacle
    venv.reset(seed=0)
    a = np.zeros(venv.action_space.shape, np.float32)
    single = gym.make("swarm_env/Swarm-v0")
    single.reset(seed=0)
    for _ in range(200):
        _, _, term, _, infos = venv.step(a)
        _, _, s_term, _, s_info = single.step(np.zeros(single.action_space.shape, np.float32))
        if term.any():
            break
    assert term.all() and s_term  # same seed, same world: the single env crashes on the same step
    fi = infos["final_info"][0]
    assert fi["causes"] == s_info["causes"] and set(fi["causes"].values()) == {"obstacle_collision"}
    assert fi["metrics"]["obstacle_collisions"] == s_info["metrics"]["obstacle_collisions"] > 0
    assert fi["metrics"]["steps"] == s_info["metrics"]["steps"]


@pytest.mark.skipif(not hasattr(pettingzoo, "register"), reason="PettingZoo < 1.28 has no registry")
def test_pettingzoo_registry_parallel_and_aec():
    for kind in ("parallel", "aec"):
        for env_id in ("swarm_env/Swarm-v0", "swarm_env/SwarmRandom-v0", "swarm_env/SwarmHard-v0"):
            assert pettingzoo.spec(kind, env_id).entry_point.startswith("swarm_env.swarm_v0:")
    par = pettingzoo.make("parallel", "swarm_env/Swarm-v0", scenario=CFG_200)
    assert isinstance(par, swarm_env.SwarmParallelEnv)
    par.reset(seed=0)
    steps = 0
    while par.agents:
        _, _, term, trunc, _ = par.step({a: np.zeros(3, np.float32) for a in par.agents})
        steps += 1
    assert steps == 200 and all(trunc.values()) and not any(term.values()) and len(trunc) == 12
    assert pettingzoo.make("parallel", "swarm_env/SwarmRandom-v0").config.obstacles == swarm_env.RandomObstacles()
    assert pettingzoo.make("parallel", "swarm_env/SwarmHard-v0").config == swarm_env.ScenarioConfig.hard()
    # PettingZoo's max_cycles is the alias of episode_steps.
    aec = pettingzoo.make("aec", "swarm_env/Swarm-v0", scenario=CFG_200, max_cycles=200)
    aec.reset(seed=0)
    cycles = 0
    for agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else np.zeros(3, np.float32))
        if agent == "drone_11" and not (term or trunc):
            cycles += 1
    assert cycles == 200
