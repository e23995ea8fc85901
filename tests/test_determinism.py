"""Same seed → identical episodes (through crashes); pickling mid-episode continues exactly."""

import pickle

import numpy as np
import pytest

import swarm_env


def rollout(env, seed, n_steps=None, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    k = 0
    while env.agents and (n_steps is None or k < n_steps):
        actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        trace.append(env.step(actions))
        k += 1
    return trace


def assert_same(t1, t2):
    assert len(t1) == len(t2)
    for a, b in zip(t1, t2):
        if isinstance(a, dict):
            a, b = (a,), (b,)
        for d1, d2 in zip(a, b):
            assert d1.keys() == d2.keys()
            for k in d1:
                if isinstance(d1[k], np.ndarray):
                    assert np.array_equal(d1[k], d2[k])
                else:
                    assert d1[k] == d2[k]


@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_full_episode_determinism_through_crashes(scenario):
    t1 = rollout(swarm_env.parallel_env(scenario), seed=7)
    t2 = rollout(swarm_env.parallel_env(scenario), seed=7)
    assert_same(t1, t2)
    crashes = sum(any(step[2].values()) for step in t1[1:])
    assert crashes > 0, "the episode must go through drone crashes to test them"
    # A different seed changes the episode (obstacles and/or sensor noise).
    e1, e3 = swarm_env.parallel_env(scenario), swarm_env.parallel_env(scenario)
    e1.reset(seed=7)
    e3.reset(seed=8)
    assert not np.array_equal(e1.state(), e3.state())


def test_reset_without_seed_continues_and_reseeding_repeats():
    env = swarm_env.parallel_env("random")
    env.reset(seed=3)
    first = env.state()
    env.reset()
    second = env.state()
    env.reset(seed=3)
    again = env.state()
    assert np.array_equal(first, again)
    assert not np.array_equal(first, second)


@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_pickle_mid_episode_continues_identically(scenario):
    env = swarm_env.parallel_env(scenario)
    rng = np.random.default_rng(0)
    env.reset(seed=11)
    for _ in range(40):
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    assert clone.agents == env.agents
    rest = []
    for e in (env, clone):
        r = np.random.default_rng(1)
        out = []
        while e.agents:
            out.append(e.step({a: r.uniform(-1, 1, 3).astype(np.float32) for a in e.agents}))
        rest.append(out)
    assert len(rest[0]) > 0
    assert_same(rest[0], rest[1])
    assert env.metrics() == clone.metrics()


def test_observations_are_fresh_arrays():
    env = swarm_env.parallel_env()
    o1, _ = env.reset(seed=0)
    o2, *_ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert not np.shares_memory(o1["drone_0"], o2["drone_0"])
    o2["drone_0"][:] = 5.0  # the caller may scribble on what it got
    o3, *_ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert np.all(np.abs(o3["drone_0"]) <= 1.0)


def test_pickle_before_reset_and_without_obstacles():
    import cloudpickle

    for env in (swarm_env.parallel_env("paper", obstacles=()), swarm_env.parallel_env("random")):
        clone = cloudpickle.loads(cloudpickle.dumps(env))
        a, _ = env.reset(seed=1)
        b, _ = clone.reset(seed=1)
        assert all(np.array_equal(a[k], b[k]) for k in a)
