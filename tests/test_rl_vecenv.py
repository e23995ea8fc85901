"""SwarmVecEnv against the SB3 VecEnv contract, and SB3's own tools on it."""

import json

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
        obs, _r, dones, infos = venv.step(zero)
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
        _obs, r, dones, infos = venv.step(zero)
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


def test_observe_state_rows_carry_the_worlds_global_state():
    venv = SwarmVecEnv(num_worlds=2, scenario="random", seed=4, observe_state=True)
    plain = SwarmVecEnv(num_worlds=2, scenario="random", seed=4)
    d, s = venv.local_obs_dim, venv.state_dim
    assert venv.observation_space.shape == (d + s,) and s == venv.batch.state_dim
    obs, ref = venv.reset(), plain.reset()
    np.testing.assert_array_equal(obs[:, :d], ref)
    states = venv.batch.states()
    for r in range(24):
        np.testing.assert_array_equal(obs[r, d:], states[r // 12])
    assert venv.observation_space.contains(obs[0])
    zero = np.zeros((24, 3), np.float32)
    for _ in range(200):
        obs, _, dones, infos = venv.step(zero)
        plain.step(zero)
        if dones.any():
            break
    assert dones.any()
    r = int(np.argmax(dones))
    e = r // 12
    term = infos[r]["terminal_observation"]
    assert term.shape == (d + s,)
    np.testing.assert_array_equal(term[d:], venv.batch.final_state(e))
    assert term[6] == pytest.approx(1.0) or infos[r]["episode_crashed"]


def test_residual_applies_expert_plus_bounded_correction():
    from swarm_env import _core
    from swarm_env.expert import expert_config

    venv = SwarmVecEnv(num_worlds=1, scenario="paper", seed=0, residual="pso-mpc", residual_scale=0.25)
    d = venv.local_obs_dim
    assert venv.observation_space.shape == (d + 3,)
    venv.seed(0)
    obs = venv.reset()
    # The same world flown by the expert alone, plus the same correction.
    env = _core.CoreEnv(venv.config.to_json(), 0)
    env.reset(0)
    ex = _core.Expert(expert_config("pso-mpc").to_json(), env)
    corr = np.tile(np.array([[0.4, -1.0, 3.0]], np.float32), (12, 1))  # 3.0 is clipped to 1 first
    for _ in range(30):
        base = ex.act(env)
        np.testing.assert_allclose(obs[:, d:], base, atol=1e-6)
        np.testing.assert_array_equal(obs[:, :d], env.observations())
        env.step(np.clip(base + 0.25 * np.clip(corr, -1, 1), -1, 1).astype(np.float32))
        obs, *_ = venv.step(corr)
    with pytest.raises(ValueError, match="residual"):
        SwarmVecEnv(num_worlds=1, residual="nope")
    with pytest.raises(ValueError, match="residual_scale"):
        SwarmVecEnv(num_worlds=1, residual="pso-mpc", residual_scale=0.0)


def test_residual_sidecar_pins_the_expert_config():
    """A residual model replays on the expert it trained with, even after the defaults change."""
    from swarm_env.expert import ExpertConfig, expert_config
    from swarm_env.integrations.sb3 import residual_expert_config

    spec = SwarmVecEnv(num_worlds=1, residual="pso-mpc").model_spec()["residual"]
    assert residual_expert_config(spec) == expert_config("pso-mpc")
    custom = ExpertConfig.adaptive(trigger_time_s=2.0, mpc_solver="clarabel")
    assert residual_expert_config({**spec, "expert_config": json.loads(custom.to_json())}) == custom
    # A sidecar from before issue 8 names the expert only: that expert had issue 8's mechanisms off.
    old = {"expert": "pso-mpc", "scale": 0.3}
    assert residual_expert_config(old) == ExpertConfig.adaptive_legacy()
    assert residual_expert_config({**old, "expert": "pso-mpc-paper"}) == ExpertConfig.adaptive_legacy(
        variant="paper", d_min_m=2.0
    )
    with pytest.raises(ValueError, match=r"residual\.expert"):
        residual_expert_config({**old, "expert": "nope"})
    # A pinned config written before a field existed gets that field's "off" value (the
    # behaviour it was trained with), not today's default.
    pinned = json.loads(ExpertConfig.adaptive().to_json())
    for f in ("settle_steps", "subgroup_separation_m", "turn_prediction", "coast_through_dropouts"):
        del pinned[f]
    got = residual_expert_config({**spec, "expert_config": pinned})
    assert (got.settle_steps, got.subgroup_separation_m, got.turn_prediction, got.coast_through_dropouts) == (
        0,
        0.0,
        False,
        False,
    )
    assert got.trigger_time_s == ExpertConfig.adaptive().trigger_time_s


def test_numpy_actor_equals_sb3_predict_and_mappo_actor_ignores_the_state():
    import torch

    from swarm_env.integrations.sb3 import NumpyActor
    from swarm_env.integrations.sb3_mappo import CentralCriticPolicy

    venv = SwarmVecEnv(num_worlds=1, scenario="random", seed=2)
    model = PPO("MlpPolicy", venv, device="cpu", policy_kwargs={"net_arch": [32, 16]}, seed=0)
    with torch.no_grad():  # make the mean non-trivial (an untrained head is near zero)
        model.policy.action_net.weight.mul_(50.0)
        model.policy.action_net.bias[0] = 3.0  # the x component saturates: clipping is part of the action
    obs = venv.reset()
    want, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(NumpyActor(model.policy)(obs), want, atol=1e-5)
    assert np.abs(want).max() == 1.0, "clipping to the action space is part of the action"

    cv = SwarmVecEnv(num_worlds=1, scenario="random", seed=2, observe_state=True)
    m = PPO(CentralCriticPolicy, cv, device="cpu", policy_kwargs={"local_obs_dim": cv.local_obs_dim}, seed=0)
    o = cv.reset()
    o2 = o.copy()
    o2[:, cv.local_obs_dim :] = np.random.default_rng(0).uniform(-1, 1, o2[:, cv.local_obs_dim :].shape)
    a1, _ = m.predict(o, deterministic=True)
    a2, _ = m.predict(o2, deterministic=True)
    np.testing.assert_array_equal(a1, a2)  # the actor reads the own observation only
    with torch.no_grad():
        v1 = m.policy.predict_values(torch.as_tensor(o))
        v2 = m.policy.predict_values(torch.as_tensor(o2))
    assert not torch.allclose(v1, v2), "the critic reads the global state"
    np.testing.assert_allclose(NumpyActor(m.policy)(o), a1, atol=1e-5)
    # Saved and loaded (custom policy kwargs survive), it still acts identically.
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        m.save(Path(tmp) / "m.zip")
        back = PPO.load(Path(tmp) / "m.zip", device="cpu")
        np.testing.assert_array_equal(back.predict(o, deterministic=True)[0], a1)
