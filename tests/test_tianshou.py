"""SwarmTianshouVecEnv: the rows match SwarmVecEnv's (the SB3 path) step for step, done rows
carry their final observation and reset to the new episode's first, bad calls raise, and
Tianshou's own Collector gathers crash-ended episodes from it. Tianshou itself (which pins
pandas < 3) lives in scripts/test.sh's second venv; the adapter's semantics are tested here
without it."""

import numpy as np
import pytest
from _support import require, require_rllib

from swarm_env.integrations.tianshou import SwarmTianshouVecEnv

TIANSHOU_REASON = (
    "tianshou is not installed here (pip install 'swarm-env[tianshou]'; scripts/test.sh runs it in "
    "its second venv .venv-rllib with SWARM_ENV_REQUIRE_RLLIB=1)"
)


def test_rows_match_the_sb3_vecenv_step_for_step():
    require("stable_baselines3")
    from swarm_env.vector import SwarmVecEnv

    ts = SwarmTianshouVecEnv(num_worlds=3, scenario="random", seed=40)
    sb = SwarmVecEnv(num_worlds=3, scenario="random", seed=40)
    sb.seed(40)
    ts.seed(40)
    obs_ts, infos = ts.reset()
    obs_sb = sb.reset()
    np.testing.assert_array_equal(obs_ts, obs_sb)
    assert [i["world"] for i in infos] == [r // ts.n_drones for r in range(len(ts))]
    rng = np.random.default_rng(0)
    ended_worlds = crashed_episodes = 0
    for _ in range(120):
        a = rng.uniform(-1, 1, (len(ts), 3)).astype(np.float32)
        o, r, term, trunc, info = ts.step(a)
        o_sb, r_sb, d_sb, info_sb = sb.step(a)
        np.testing.assert_array_equal(r, r_sb)
        np.testing.assert_array_equal(term | trunc, d_sb)
        done = np.flatnonzero(term | trunc)
        for row in range(len(ts)):
            if row in done:
                # obs_next of a done row is its final observation; the reset gives the new first one.
                np.testing.assert_array_equal(o[row], info_sb[row]["terminal_observation"])
                assert info[row]["episode_crashed"] == info_sb[row]["episode_crashed"]
                assert bool(trunc[row]) == info_sb[row]["TimeLimit.truncated"]
            else:
                np.testing.assert_array_equal(o[row], o_sb[row])
                assert "episode_crashed" not in info[row]
        if len(done):
            worlds = set(done // ts.n_drones)
            # a world's episode ends for all its rows at once
            assert len(done) == len(worlds) * ts.n_drones
            ended_worlds += len(worlds)
            crashed_episodes += sum(info[w * ts.n_drones]["episode_crashed"] for w in worlds)
            first, _ = ts.reset(env_id=done)
            np.testing.assert_array_equal(first, o_sb[done])
    assert crashed_episodes > 0, "random actions should crash some episodes"
    assert ended_worlds >= crashed_episodes


def test_same_seed_same_rollout_and_seed_sequence_continues():
    def rollout(seed):
        env = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=seed)
        out = [env.reset()[0]]
        rng = np.random.default_rng(1)
        for _ in range(60):
            o, _, term, trunc, _ = env.step(rng.uniform(-1, 1, (len(env), 3)).astype(np.float32))
            out.append(o)
            done = np.flatnonzero(term | trunc)
            if len(done):
                out.append(env.reset(env_id=done)[0])
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])
    env = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=7)
    first = env.reset()[0]
    np.testing.assert_array_equal(env.reset(seed=7)[0], first)
    assert not np.array_equal(env.reset()[0], first)  # unseeded: each world continues its sequence


def test_subset_steps_give_the_other_rows_zero_actions():
    env = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=3)
    ref = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=3)
    env.reset()
    ref.reset()
    rows = np.arange(0, len(env), 2)
    a = np.full((len(rows), 3), 0.5, np.float32)
    o, r, *_ = env.step(a, id=rows)
    full = np.zeros((len(ref), 3), np.float32)
    full[rows] = 0.5
    o_ref, r_ref, *_ = ref.step(full)
    assert o.shape == (len(rows), env.observation_space.shape[0])
    np.testing.assert_array_equal(o, o_ref[rows])
    np.testing.assert_array_equal(r, r_ref[rows])


def test_bad_calls_raise_clear_errors():
    env = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=0)
    env.reset()
    n = len(env)
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros((n - 1, 3), np.float32))
    bad = np.zeros((n, 3), np.float32)
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="action of row 5"):
        env.step(bad)
    with pytest.raises(ValueError, match="id must be rows"):
        env.step(np.zeros((1, 3), np.float32), id=[n])
    with pytest.raises(ValueError, match="lists a row twice"):
        env.step(np.zeros((2, 3), np.float32), id=[1, 1])
    with pytest.raises(TypeError, match="env_id must be an int"):
        env.reset(env_id=[0.5])
    with pytest.raises(ValueError, match="mid-episode"):
        env.reset(env_id=[0])
    with pytest.raises(ValueError, match="num_worlds"):
        SwarmTianshouVecEnv(num_worlds=0)
    with pytest.raises(ValueError, match="seed"):
        SwarmTianshouVecEnv(num_worlds=2, seed=-1)
    # a done row must be reset before it is stepped again
    rng = np.random.default_rng(0)
    for _ in range(200):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
        done = np.flatnonzero(term | trunc)
        if len(done):
            break
    assert len(done)
    with pytest.raises(ValueError, match="ended its episode"):
        env.step(np.zeros((n, 3), np.float32))
    env.reset(env_id=done)
    env.step(np.zeros((n, 3), np.float32))
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()


def test_tianshou_collector_gathers_crash_ended_episodes():
    require_rllib("tianshou", reason=TIANSHOU_REASON)
    from tianshou.algorithm.algorithm_base import Policy
    from tianshou.data import Batch, Collector, VectorReplayBuffer

    rng = np.random.default_rng(0)

    class Uniform(Policy):
        """Uniform random actions in [−1, 1] (all the Collector needs of a policy)."""

        def forward(self, batch, state=None, **kwargs):
            return Batch(act=rng.uniform(-1, 1, (len(batch), 3)).astype(np.float32))

    env = SwarmTianshouVecEnv(num_worlds=2, scenario="random", seed=11)
    policy = Uniform(action_space=env.action_space, observation_space=env.observation_space, action_scaling=False)
    buffer = VectorReplayBuffer(4000, len(env))
    collector = Collector(policy, env, buffer)
    collector.reset()
    stats = collector.collect(n_step=len(env) * 100)
    assert stats.n_collected_steps == len(env) * 100
    assert stats.n_collected_episodes > 0
    batch = buffer.sample(0)[0]
    assert len(batch) == len(env) * 100
    assert batch.terminated.any(), "random actions should crash some drones"
    assert np.isfinite(batch.obs).all() and np.isfinite(batch.rew).all()
    # every done transition is a real row end: its world's N rows end together
    assert (batch.terminated | batch.truncated).sum() == stats.n_collected_episodes
    # evaluation by episodes (rows drop out as the count is reached) after a reset
    collector.reset()
    stats = collector.collect(n_episode=len(env) + 5)
    assert stats.n_collected_episodes == len(env) + 5
