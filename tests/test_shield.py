"""The safety shield: its configuration, its three wrappers under the ecosystem checkers, and
what it buys (collisions of simple policies with and without it)."""

import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from _support import require
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import swarm_env
from swarm_env import _core
from swarm_env.shield import (
    SafetyShield,
    ShieldConfig,
    ShieldedGymEnv,
    ShieldedParallelEnv,
    evaluate_shield,
)


def test_config_defaults_match_rust_and_errors_name_the_field():
    assert json.loads(ShieldConfig().to_json()) == json.loads(_core.shield_default_config_json())
    for field, value in [
        ("horizon_steps", 1),
        ("obstacle_margin_m", 0.0),
        ("activation_band_m", -1.0),
        ("covariance_sigmas", -0.5),
        ("max_constraints", 0),
    ]:
        with pytest.raises(ValueError, match=f"shield.{field}"):
            ShieldConfig(**{field: value})
    with pytest.raises(ValueError, match=r"shield\.drone_margin_m"):
        ShieldConfig(drone_margin_m=float("nan"))
    with pytest.raises(TypeError, match=r"shield\.neighbors"):
        ShieldConfig(neighbors="yes")
    with pytest.raises(TypeError, match=r"shield\.horizon_steps"):
        ShieldConfig(horizon_steps="10")
    with pytest.raises(ValueError, match=r"shield\.bogus|unknown field"):
        _core.validate_shield_config('{"bogus": 1}')


def test_safe_proposal_passes_bit_unchanged_and_no_solver_runs():
    core = _core.CoreEnv(swarm_env.make_config("random").to_json(), 3)
    core.reset(3)
    sh = SafetyShield()
    rng = np.random.default_rng(0)
    a = rng.uniform(-1.3, 1.3, (12, 3)).astype(np.float32)  # out-of-range values included
    out, intervened, infeasible = sh.filter_core(core, a)
    assert out.dtype == np.float32 and out.shape == (12, 3)
    assert np.array_equal(out, a) and out.tobytes() == a.tobytes()
    assert not intervened.any() and not infeasible.any()
    assert sh.decisions == 12 and sh.interventions == 0 and sh.intervention_rate == 0.0
    assert sh._shield.stats()["solves"] == 0


def test_bad_input_raises_value_error_naming_the_argument():
    core = _core.CoreEnv(swarm_env.make_config("paper").to_json(), 0)
    sh = SafetyShield()
    with pytest.raises(TypeError):
        sh.filter_core(object(), np.zeros((12, 3), np.float32))
    core.reset(0)
    with pytest.raises(ValueError, match="actions must have shape"):
        sh.filter_core(core, np.zeros((11, 3)))
    with pytest.raises(ValueError, match="actions"):
        sh.filter_core(core, "nope")
    bad = np.zeros((12, 3), np.float32)
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions.*drone_4"):
        sh.filter_core(core, bad)
    raw = _core.Shield(ShieldConfig().to_json(), core)
    with pytest.raises(ValueError, match="actions must have shape"):
        raw.filter(core, np.zeros((12, 2), np.float32))
    batch = _core.BatchEnv(swarm_env.make_config("random").to_json(), [1, 2])
    bsh = _core.BatchShield(ShieldConfig().to_json(), batch)
    with pytest.raises(ValueError, match="actions must have shape"):
        bsh.filter(batch, np.zeros((12, 3), np.float32))
    with pytest.raises(ValueError, match="actions"):
        bsh.filter(batch, np.full((24, 3), np.inf, np.float32))
    done = _core.CoreEnv(swarm_env.make_config("paper").to_json(), 0)
    with pytest.raises(RuntimeError):
        _core.Shield(ShieldConfig().to_json(), done).filter(done, np.zeros((12, 3), np.float32))


def test_batch_shield_equals_single_shields():
    cfg = swarm_env.make_config("random").to_json()
    seeds = [4, 9]
    batch = _core.BatchEnv(cfg, seeds)
    bsh = _core.BatchShield(ShieldConfig().to_json(), batch)
    cores = [_core.CoreEnv(cfg, s) for s in seeds]
    for c, s in zip(cores, seeds):
        c.reset(s)
    singles = [SafetyShield() for _ in seeds]
    zero = np.zeros((24, 3), np.float32)
    hit = 0
    for _ in range(100):
        out, iv, _ = bsh.filter(batch, zero)
        for e, (c, sh) in enumerate(zip(cores, singles)):
            o, i, _ = sh.filter_core(c, zero[:12])
            assert np.array_equal(out[12 * e : 12 * (e + 1)], o)
            assert np.array_equal(iv[12 * e : 12 * (e + 1)], i)
            c.step(o)
        hit += int(iv.sum())
        *_, ended = batch.step(out)
        if ended or any(c.done for c in cores):
            break
    assert hit > 0, "the test must exercise interventions"
    assert bsh.stats()["interventions"] == sum(s.interventions for s in singles)


@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_parallel_wrapper_passes_parallel_api_test(scenario):
    env = SafetyShield().wrap(swarm_env.parallel_env(scenario))
    assert isinstance(env, ShieldedParallelEnv)
    parallel_api_test(env, num_cycles=1000)


def test_parallel_wrapper_reports_interventions_and_filters():
    env = ShieldedParallelEnv(swarm_env.parallel_env("random", seed=0))
    ref = swarm_env.parallel_env("random", seed=0)
    env.reset(seed=5)
    ref.reset(seed=5)
    shield = SafetyShield()
    seen = 0
    while env.agents:
        zero = {a: np.zeros(3, np.float32) for a in env.agents}
        filt, iv, _ = shield.filter_core(ref.core, np.zeros((12, 3), np.float32))
        obs, _, _, _, infos = env.step(zero)
        obs_r, *_ = ref.step({a: filt[int(a.split("_")[1])] for a in ref.agents})
        assert set(infos) == set(obs)
        for a, info in infos.items():
            assert set(info["shield"]) == {"intervened", "infeasible"}
            assert isinstance(info["shield"]["intervened"], bool)
            assert info["shield"]["intervened"] == bool(iv[int(a.split("_")[1])])
            np.testing.assert_array_equal(obs[a], obs_r[a])
        seen += sum(i["shield"]["intervened"] for i in infos.values())
    assert seen > 0 and env.interventions == seen
    assert env.decisions > 0 and 0 < env.intervention_rate < 1
    with pytest.raises(RuntimeError):
        env.step({})
    env.reset(seed=1)
    with pytest.raises(ValueError, match="missing actions"):
        env.step({"drone_0": np.zeros(3)})
    with pytest.raises(ValueError, match="drone_3 is not finite"):
        env.step({a: np.full(3, np.nan) if a == "drone_3" else np.zeros(3) for a in env.agents})
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({"drone_99": np.zeros(3)})


@pytest.mark.parametrize("env_id", ["swarm_env/Swarm-v0", "swarm_env/SwarmRandom-v0"])
def test_gym_wrapper_passes_check_env(env_id):
    env = ShieldedGymEnv(gym.make(env_id).unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # Two warnings are about the checker, not the env: no render_mode (render checks skipped)
    # and "different from the unwrapped version" (it is a wrapper: that is the point).
    messages = [
        str(w.message)
        for w in caught
        if "render_mode" not in str(w.message) and "different from the unwrapped" not in str(w.message)
    ]
    assert messages == [], messages
    # Wrapping the gym.make'd env (TimeLimit etc.) works too, and info reports the shield.
    wrapped = SafetyShield().wrap(gym.make(env_id))
    assert isinstance(wrapped, ShieldedGymEnv)
    wrapped.reset(seed=0)
    total = 0
    while True:
        _, r, term, trunc, info = wrapped.step(np.zeros(36, np.float32))
        assert isinstance(r, float) and info["shield"]["intervened"].shape == (12,)
        total += info["shield"]["interventions"]
        if term or trunc:
            break
    assert total == wrapped.interventions and wrapped.decisions > 0
    with pytest.raises(ValueError, match="action must have shape"):
        wrapped.reset(seed=0)
        wrapped.step(np.zeros(35, np.float32))


def test_sb3_sanity_check_of_the_gym_wrapper():
    require("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_check_env(ShieldedGymEnv(gym.make("swarm_env/SwarmRandom-v0").unwrapped), warn=True)


def test_vecenv_wrapper_filters_reports_and_trains():
    require("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from swarm_env.shield import ShieldedVecEnv
    from swarm_env.vector import SwarmVecEnv

    venv = SwarmVecEnv(num_worlds=2, scenario="random", seed=3)
    shielded = SafetyShield().wrap(VecMonitor(venv))
    assert isinstance(shielded, ShieldedVecEnv)
    obs = shielded.reset()
    assert obs.shape == (24, venv.observation_space.shape[0])
    # Against an independent BatchEnv + BatchShield with the same seeds.
    ref = _core.BatchEnv(venv.config.to_json(), [3, 4])
    ref.reset()  # SwarmVecEnv.reset() without seeds continues each world's sequence
    ref_sh = _core.BatchShield(ShieldConfig().to_json(), ref)
    seen = 0
    for _ in range(200):
        zero = np.zeros((24, 3), np.float32)
        exp, iv, _ = ref_sh.filter(ref, zero)
        ref_obs, *_ = ref.step(exp)
        obs, rew, dones, infos = shielded.step(zero)
        np.testing.assert_array_equal(obs, ref_obs)
        assert [i["shield"]["intervened"] for i in infos] == iv.tolist()
        assert rew.dtype == np.float32 and dones.dtype == bool
        seen += int(iv.sum())
    assert seen > 0 and shielded.interventions == seen and shielded.decisions == 200 * 24
    assert 0 < shielded.intervention_rate < 1
    with pytest.raises(ValueError, match="actions"):
        shielded.step_async(np.zeros((23, 3)))
    with pytest.raises(ValueError, match="row 5"):
        a = np.zeros((24, 3))
        a[5, 0] = np.nan
        shielded.step_async(a)
    model = PPO("MlpPolicy", shielded, n_steps=16, batch_size=96, n_epochs=1, seed=0)
    model.learn(2 * 16 * 24)
    from stable_baselines3.common.vec_env import DummyVecEnv

    with pytest.raises(TypeError, match="SwarmVecEnv"):
        ShieldedVecEnv(DummyVecEnv([lambda: gym.make("CartPole-v1")]))


def test_safety_shield_pickles():
    sh = SafetyShield(ShieldConfig(horizon_steps=12))
    core = _core.CoreEnv(swarm_env.make_config("paper").to_json(), 0)
    core.reset(0)
    sh.filter_core(core, np.zeros((12, 3), np.float32))
    sh2 = pickle.loads(pickle.dumps(sh))
    assert sh2.config == sh.config and sh2.decisions == sh.decisions
    out, *_ = sh2.filter_core(core, np.zeros((12, 3), np.float32))
    assert out.shape == (12, 3)


@pytest.mark.parametrize(
    "policy, unshielded_at_least",
    # Measured on these 20 seeds: zero 1.00 → 0.00, random 0.35 → 0.00 (100 seeds: see README).
    [("zero", 0.8), ("random", 0.2)],
)
def test_shield_cuts_collisions_of_simple_policies(policy, unshielded_at_least):
    off = evaluate_shield(policy, shielded=False, episodes=20, seed=0)
    on = evaluate_shield(policy, shielded=True, episodes=20, seed=0)
    assert off["collision_rate"] >= unshielded_at_least, off
    assert on["collision_rate"] <= 0.05, on
    assert on["contacts"] < off["contacts"] / 5
    assert 0 < on["intervention_rate"] < 0.2


def test_shield_uses_the_estimates():
    """With a very noisy sensor the filters' estimates differ from the truth; the shield's
    decisions follow the estimates: the same world with another sensor noise stream (same
    truth, other estimates) gets other decisions."""
    cfg = swarm_env.make_config("paper", sensor=swarm_env.SensorConfig(noise_sigma_m=2.0))
    outs = []
    for seed in (0, 1):
        core = _core.CoreEnv(cfg.to_json(), seed)
        core.reset(seed)
        sh = SafetyShield()
        acts = []
        for _ in range(60):
            a, *_ = sh.filter_core(core, np.zeros((12, 3), np.float32))
            acts.append(a)
            core.step(np.zeros((12, 3), np.float32))  # the truth does not depend on the shield
        true_pos, est_pos, *_ = core.obstacle_states()
        assert np.abs(true_pos - est_pos).max() > 0.2
        outs.append((np.array(acts), true_pos))
    # paper obstacles are explicit and constant velocity: the truth is identical across seeds
    np.testing.assert_allclose(outs[0][1], outs[1][1])
    assert not np.array_equal(outs[0][0], outs[1][0])
