"""The Rust batch and the Gymnasium vector env (no RL dependencies needed)."""

import gymnasium as gym
import numpy as np
import pytest

import swarm_env
from swarm_env import _core
from swarm_env.config import make_config
from swarm_env.expert import ExpertConfig, PsoMpcExpert


def test_batch_equals_single_envs_with_the_same_seeds():
    cfg = make_config("random")
    seeds = [5, 6, 7, 100]
    batch = _core.BatchEnv(cfg.to_json(), seeds)
    singles = [_core.CoreEnv(cfg.to_json(), s) for s in seeds]
    single_obs = [c.reset(s) for c, s in zip(singles, seeds)]
    np.testing.assert_array_equal(batch.observations(), np.concatenate(single_obs))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(500):
        a = rng.uniform(-1, 1, (batch.rows, 3)).astype(np.float32)
        obs, rew, term, trunc, ended = batch.step(a)
        for e, core in enumerate(singles):
            o, r, te, _tr, _acting, _ = core.step(a[12 * e : 12 * (e + 1)])
            rows = slice(12 * e, 12 * (e + 1))
            np.testing.assert_array_equal(rew[rows], np.float32(r))
            np.testing.assert_array_equal(term[rows], te)
            done = any(te) or core.done
            assert (e in ended) == done
            if done:
                np.testing.assert_array_equal(batch.final_observations(e), o)
                assert (term[rows] ^ trunc[rows]).all(), "every row of an ended world is done exactly once"
                ends += 1
                o = core.reset(None)
            np.testing.assert_array_equal(obs[rows], o)
    assert ends >= 5


def test_batch_rejects_bad_input_without_side_effects():
    batch = _core.BatchEnv(make_config("paper").to_json(), [0, 1])
    before = batch.observations()
    a = np.zeros((batch.rows, 3), np.float32)
    a[5, 1] = np.nan
    with pytest.raises(ValueError):
        batch.step(a)
    with pytest.raises(ValueError, match="shape"):
        batch.step(np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="seeds"):
        batch.reset([1])
    with pytest.raises(ValueError, match="num_worlds"):
        _core.BatchEnv(make_config("paper").to_json(), [])
    with pytest.raises(ValueError, match="world index"):
        batch.final_observations(2)
    np.testing.assert_array_equal(batch.observations(), before)


def test_step_into_preallocated_buffers():
    batch = _core.BatchEnv(make_config("paper").to_json(), [0, 1, 2])
    ref = _core.BatchEnv(make_config("paper").to_json(), [0, 1, 2])
    obs = np.zeros((batch.rows, batch.obs_dim), np.float32)
    rew = np.zeros(batch.rows, np.float32)
    term = np.zeros(batch.rows, bool)
    trunc = np.zeros(batch.rows, bool)
    a = np.full((batch.rows, 3), 0.1, np.float32)
    for _ in range(50):
        batch.step_into(a, obs, rew, term, trunc)
        o2, r2, _t2, _tr2, _ = ref.step(a)
        np.testing.assert_array_equal(obs, o2)
        np.testing.assert_array_equal(rew, r2)


def test_batched_expert_matches_the_single_expert():
    cfg = make_config("paper")
    batch = _core.BatchEnv(cfg.to_json(), [3, 4])
    bex = _core.BatchExpert(ExpertConfig().to_json(), batch)
    env = swarm_env.parallel_env("paper")
    env.reset(seed=4)
    ex = PsoMpcExpert(env, "pso-mpc")
    for _ in range(60):
        a = bex.act(batch)
        single = ex.act_array()
        np.testing.assert_array_equal(a[12:], single)
        batch.step(a)
        env.step({ag: single[i] for i, ag in enumerate(env.possible_agents) if ag in env.agents})


def test_gymnasium_make_vec_same_step_autoreset():
    venv = gym.make_vec("swarm_env/Swarm-v0", num_envs=3, scenario=swarm_env.ScenarioConfig(obstacles=()))
    assert venv.num_envs == 3 and venv.single_action_space.shape == (36,)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 12 * 68) and obs.dtype == np.float32
    zero = np.zeros(venv.action_space.shape, np.float32)
    for k in range(1, 161):
        obs, rew, term, trunc, infos = venv.step(zero)
        assert rew.shape == (3,) and term.dtype == bool
        if k < 160:
            assert not trunc.any() and not infos
    assert trunc.all() and not term.any()
    assert infos["_final_obs"].all()
    assert infos["final_obs"][0].shape == (12 * 68,)
    # Same-step autoreset: the returned observation starts the next episode (progress 0).
    assert np.all(obs.reshape(3, 12, 68)[:, :, 6] == 0.0)
    venv.close()


def test_gymnasium_vector_env_renders_one_frame_per_sub_env():
    """VectorEnv.render's contract (as SyncVectorEnv): a tuple with every sub-env's frame."""
    venv = gym.make_vec("swarm_env/SwarmRandom-v0", num_envs=2, render_mode="rgb_array", render_size=(96, 48))
    venv.reset(seed=[3, 4])
    act = np.full(venv.action_space.shape, 0.2, np.float32)
    for _ in range(40):
        venv.step(act)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    for e, seed in enumerate((3, 4)):
        single = swarm_env.SwarmGymEnv("random", render_mode="rgb_array", render_size=(96, 48))
        single.reset(seed=seed)
        for _ in range(40):
            single.step(act[e])
        assert frames[e].shape == (48, 96, 3) and frames[e].dtype == np.uint8
        np.testing.assert_array_equal(frames[e], single.render())  # world e, not world 0 twice
    assert not np.array_equal(frames[0], frames[1])
    assert gym.make_vec("swarm_env/Swarm-v0", num_envs=2).render() is None


def test_gymnasium_vector_env_is_seeded():
    a = gym.make_vec("swarm_env/SwarmRandom-v0", num_envs=2)
    b = gym.make_vec("swarm_env/SwarmRandom-v0", num_envs=2)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    act = np.full(a.action_space.shape, 0.3, np.float32)
    for _ in range(30):
        ra = a.step(act)
        rb = b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
