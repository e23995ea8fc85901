"""SwarmVecEnv against the SB3 VecEnv contract, and SB3's own tools on it."""

import numpy as np
import pytest

from _support import require

require("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env.vector import SwarmVecEnv  # noqa: E402


def test_contract_shapes_dtypes_and_fresh_copies():
    venv = SwarmVecEnv(num_worlds=3, scenario="random", seed=0)
    assert venv.num_envs == 36
    obs = venv.reset()
    assert obs.shape == (36, 68) and obs.dtype == np.float32
    acts = np.zeros((36, 3), np.float32)
    o1, r, d, infos = venv.step(acts)
    assert o1.dtype == np.float32 and r.dtype == np.float32 and r.shape == (36,)
    assert d.dtype == bool and d.shape == (36,)
    assert isinstance(infos, list) and len(infos) == 36 and all(isinstance(i, dict) for i in infos)
    assert len({id(i) for i in infos}) == 36
    o2, *_ = venv.step(acts)
    assert not np.shares_memory(o1, o2) and not np.shares_memory(obs, o1)
    assert venv.get_attr("render_mode", [0, 5]) == [None, None]
    venv.set_attr("foo", 3)
    assert venv.get_attr("foo") == [3] * 36
    assert venv.env_is_wrapped(VecMonitor) == [False] * 36
    assert len(venv.env_method("world_metrics", indices=[0, 1])) == 2
    venv.set_options({"unused": 1})  # accepted (reset takes no options) and cleared by reset
    assert venv.reset().shape == (36, 68) and venv._options[0] == {}
    with pytest.raises(ValueError, match="drone_4"):
        bad = acts.copy()
        bad[16, 0] = np.nan
        venv.step(bad)


def test_time_limit_auto_reset_and_truncation_flags():
    venv = SwarmVecEnv(num_worlds=2, scenario=swarm_env.ScenarioConfig(obstacles=()), seed=1)
    venv.reset()
    zero = np.zeros((24, 3), np.float32)
    for k in range(1, 161):
        obs, r, dones, infos = venv.step(zero)
        if k < 160:
            assert not dones.any()
    assert dones.all()
    for i in infos:
        assert i["TimeLimit.truncated"] is True
        assert i["terminal_observation"].shape == (68,)
        assert i["terminal_observation"][6] == pytest.approx(1.0)  # progress at the end
    assert np.all(obs[:, 6] == 0.0), "auto-reset: the returned obs start the next episode"


def test_a_crash_ends_the_world_for_every_row():
    venv = SwarmVecEnv(num_worlds=2, scenario="paper", seed=0)
    venv.reset()
    zero = np.zeros((24, 3), np.float32)
    for _ in range(160):
        obs, r, dones, infos = venv.step(zero)
        if dones.any():
            break
    assert dones.all(), "both worlds fly the same paper crossing: both end on the front crash"
    crashed = [i for i, inf in enumerate(infos) if not inf["TimeLimit.truncated"]]
    assert crashed and all(i % 12 < 4 for i in crashed), crashed
    assert all(r[i] < -100 for i in crashed)
    others = [i for i in range(24) if i not in crashed]
    assert all(infos[i]["TimeLimit.truncated"] for i in others)


def test_seed_reproducibility():
    def run(seed):
        v = SwarmVecEnv(num_worlds=2, scenario="random", seed=123)
        assert v.seed(seed) == [seed + r // 12 for r in range(24)]
        out = [v.reset()]
        a = np.full((24, 3), 0.2, np.float32)
        for _ in range(50):
            out.append(v.step(a)[0])
        return np.stack(out)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_ppo_vecmonitor_vecnormalize_evaluate_policy():
    venv = VecNormalize(VecMonitor(SwarmVecEnv(num_worlds=2, scenario="random", seed=0)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=96, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 24 * 32)
    mean, std = evaluate_policy(model, venv, n_eval_episodes=4, warn=False)
    assert np.isfinite(mean) and np.isfinite(std)


def test_supersuit_path_on_the_parallel_env():
    ss = require("supersuit")
    env = swarm_env.parallel_env("random")
    env = ss.black_death_v3(env)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 1, num_cpus=0, base_class="stable_baselines3")
    # PPO(seed=...) crashes on SuperSuit's ConcatVecEnv, which has no seed() either (see
    # ENGINEERING_NOTES): this classic path is unseeded — one reason to prefer SwarmVecEnv.
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, n_epochs=1, device="cpu")
    model.learn(total_timesteps=12 * 16 * 2)
    obs = venv.reset()
    assert obs.shape == (12, 68)
