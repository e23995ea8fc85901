"""Property-based tests of the Python API: random configurations, action dicts, seeds,
corrupted pickles and call orders either work or raise a clear Python exception
(``ValueError`` / ``TypeError``; ``RuntimeError`` for a step outside an episode). A Rust panic
would surface as ``pyo3_runtime.PanicException``, a ``BaseException`` that these tests do not
catch, and an abort would kill the test process: both fail.

Profiles (``conftest.py``): ``ci`` (1,000 examples per strategy; chosen when ``CI=true`` or
``HYPOTHESIS_PROFILE=ci``, which ``scripts/test.sh`` sets) and ``dev`` (100).
"""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarm_env
import swarm_env.gym_vector
from swarm_env import (
    ObservationConfig,
    ObstacleSpec,
    RandomObstacles,
    RewardConfig,
    ScenarioConfig,
    SensorConfig,
    SwarmConfig,
    _core,
)

CLEAR = (ValueError, TypeError)

# -- strategies ---------------------------------------------------------------------------

odd_numbers = st.sampled_from(
    [0, -1, -(2**70), 2**64, 2**70, 10**400, float("nan"), float("inf"), -float("inf"), 1e300, True, "3", None]
)


def num(lo: float, hi: float):
    """Mostly ordinary floats, sometimes something odd."""
    return st.one_of(st.floats(lo, hi, allow_nan=False), odd_numbers)


def count(lo: int, hi: int):
    """Mostly small ints, sometimes at or past the core's bounds, sometimes absurd."""
    return st.one_of(
        st.integers(lo, hi),
        st.integers(lo, hi),
        st.sampled_from([4096, 4097, 2**20, 2**34, 2**63 - 1, 2**64, -3]),
        odd_numbers,
    )


vec3 = st.one_of(st.tuples(num(-100, 100), num(-100, 100), num(-100, 100)), st.just((1.0, 2.0)), st.just("abc"))


def _build(builder, **kw):
    """Constructs a config piece; a clear error is a valid outcome, reported as None."""
    try:
        return builder(**kw)
    except CLEAR:
        return None


@st.composite
def scenarios(draw):
    swarm = _build(
        SwarmConfig,
        n_groups=draw(count(1, 4)),
        drones_per_group=draw(count(1, 5)),
        slot_spacing_m=draw(num(0.1, 6)),
        front_center_m=draw(vec3),
        max_acc=draw(num(0, 10)),
    )
    if draw(st.booleans()):
        obstacles = tuple(
            o
            for o in (
                _build(
                    ObstacleSpec,
                    position_m=draw(vec3),
                    velocity_mps=draw(vec3),
                    motion=draw(st.sampled_from(["constant_velocity", "constant_turn", "random_accel", "warp"])),
                    turn_rate_rad_s=draw(num(-1, 1)),
                    accel_sigma_mps2=draw(num(0, 2)),
                )
                for _ in range(draw(st.integers(0, 4)))
            )
            if o is not None
        )
    else:
        lo, hi = draw(count(0, 3)), draw(count(0, 4))
        obstacles = _build(RandomObstacles, count=(lo, hi), speed_mps=(draw(num(0, 5)), draw(num(5, 12))))
    kw = {
        "swarm": swarm,
        "obstacles": obstacles,
        "sensor": _build(SensorConfig, noise_sigma_m=draw(num(0, 1))),
        "reward": _build(RewardConfig, formation=draw(num(0, 1)), collision=draw(num(0, 200))),
        "observation": _build(
            ObservationConfig,
            k_neighbors=draw(count(0, 6)),
            max_obstacles=draw(count(1, 5)),
            obstacle_range_m=draw(num(1, 100)),
        ),
        "ts": draw(num(0.01, 0.5)),
        "horizon": draw(count(1, 20)),
        "episode_steps": draw(count(1, 40)),
    }
    return {k: v for k, v in kw.items() if v is not None}


seeds = st.one_of(
    st.integers(0, 2**64 - 1),
    st.integers(-(2**80), 2**80),
    st.sampled_from([-1, 2**64, 2**64 - 1, True, 1.5, "7", None, np.int64(3), np.uint64(2**63), np.int32(-4)]),
)


def action_values():
    return st.one_of(
        st.just(np.zeros(3, np.float32)),
        st.lists(st.floats(-2, 2, allow_nan=False, width=32), min_size=3, max_size=3).map(np.array),
        st.lists(st.floats(width=32), min_size=0, max_size=5),
        st.sampled_from([None, "abc", 1.0, [1, 2, "x"], np.zeros((3, 1)), np.full(3, np.nan), {"a": 1}, b"xyz"]),
    )


def fresh(scenario="paper", seed=0):
    env = swarm_env.parallel_env(scenario, seed=seed)
    env.reset(seed=seed)
    return env


SETTINGS = {"suppress_health_check": [HealthCheck.too_slow, HealthCheck.filter_too_much], "deadline": None}

# -- properties ---------------------------------------------------------------------------


@settings(**SETTINGS)
@given(kw=scenarios(), seed=st.integers(0, 2**64 - 1), steps=st.integers(0, 4))
def test_random_configs_are_rejected_clearly_or_run(kw, seed, steps):
    try:
        cfg = ScenarioConfig(**kw)
    except CLEAR:
        return
    # A valid config is accepted by every face and its episodes run.
    env = swarm_env.parallel_env(cfg, seed=seed)
    obs, _ = env.reset(seed=seed)
    assert len(obs) == cfg.n_drones
    for _ in range(steps):
        if not env.agents:
            break
        env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.state().shape == env.state_space.shape
    # The core's JSON layout round-trips (fields a motion model does not use are dropped).
    again = ScenarioConfig.from_core(cfg.to_core())
    assert again.to_core() == cfg.to_core()


@settings(**SETTINGS)
@given(
    actions=st.dictionaries(
        st.one_of(st.sampled_from([f"drone_{i}" for i in range(14)]), st.integers(0, 3), st.just("x")),
        action_values(),
        max_size=14,
    ),
    fill=st.booleans(),
)
def test_random_action_dicts_work_or_raise_clearly_and_change_nothing(actions, fill):
    env = fresh()
    if fill:  # mostly complete dicts, so that the valid path is exercised too
        actions = {**{a: np.zeros(3, np.float32) for a in env.agents}, **actions}
    before = env.state().copy()
    try:
        obs, rew, term, trunc, infos = env.step(actions)
    except CLEAR:
        assert np.array_equal(env.state(), before), "a rejected step must not move the world"
        assert env.core.step_index == 0
        return
    assert env.core.step_index == 1
    assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos)
    assert all(type(r) is float for r in rew.values())


@settings(**SETTINGS)
@given(seed=seeds)
def test_random_seeds_work_or_raise_clearly_everywhere(seed):
    def valid(s, count=1):
        return (
            isinstance(s, (int, np.integer)) and not isinstance(s, bool) and 0 <= int(s) <= 2**64 - count
        ) or s is None

    par = swarm_env.parallel_env("paper", seed=0)
    genv = swarm_env.SwarmGymEnv("paper", seed=0)
    for reset in (par.reset, genv.reset):
        try:
            reset(seed=seed)
            assert valid(seed), f"seed {seed!r} was accepted"
        except CLEAR:
            assert not valid(seed), f"seed {seed!r} was rejected"
    vec = swarm_env.gym_vector.SwarmVectorEnv(num_envs=2)
    try:
        vec.reset(seed=seed)
        assert valid(seed, 2)
    except CLEAR:
        assert not valid(seed, 2)
    try:
        swarm_env.gym_vector.SwarmVectorEnv(num_envs=2, seed=seed if seed is not None else 0)
    except CLEAR:
        assert not valid(seed, 2)


@settings(**SETTINGS)
@given(seed=seeds)
def test_random_seeds_in_the_sb3_vec_env(seed):
    from _support import require

    require("stable_baselines3")
    from swarm_env.vector import SwarmVecEnv

    ok = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and 0 <= int(seed) <= 2**64 - 2
    try:
        venv = SwarmVecEnv(num_worlds=2, scenario="paper", seed=seed)
        assert ok
        venv.seed(seed)
        venv.reset()
    except CLEAR:
        assert not ok


_STATES: dict[str, bytes] = {}


def _saved(kind: str) -> bytes:
    """A core state mid-episode (and a whole pickled env), built once per kind."""
    if kind not in _STATES:
        env = fresh("random", seed=3)
        for _ in range(12):
            env.step({a: np.full(3, 0.3, np.float32) for a in env.agents})
        _STATES["core"] = env.core.__getstate__()
        _STATES["pickle"] = pickle.dumps(env)
    return _STATES[kind]


@settings(**SETTINGS)
@given(
    flips=st.lists(st.tuples(st.integers(0, 2**31), st.integers(0, 7)), min_size=1, max_size=4),
    cut=st.one_of(st.none(), st.integers(0, 2**31)),
)
def test_core_states_with_flipped_bits_are_rejected_clearly_or_work(flips, cut):
    b = bytearray(_saved("core"))
    for at, bit in flips:
        b[at % len(b)] ^= 1 << bit
    if cut is not None:
        del b[cut % len(b) :]
    core = _core.CoreEnv(swarm_env.ScenarioConfig.random().to_json(), 0)
    try:
        core.__setstate__(bytes(b))
    except ValueError as e:
        assert "state" in str(e) or "configuration" in str(e)
        return
    # Restored: it must be usable (or refuse a step with a clear error).
    n = core.n_drones
    try:
        for _ in range(3):
            core.step(np.zeros((n, 3), np.float32))
    except (ValueError, RuntimeError):
        pass
    core.observations()
    core.state()
    core.metrics()
    core.render(64, 32)
    core.reset(None)
    core.step(np.zeros((n, 3), np.float32))


@settings(**SETTINGS)
@given(flips=st.lists(st.tuples(st.integers(0, 2**31), st.integers(0, 7)), min_size=1, max_size=3))
def test_whole_pickles_with_flipped_bits_never_panic(flips):
    b = bytearray(_saved("pickle"))
    for at, bit in flips:
        b[at % len(b)] ^= 1 << bit
    try:
        env = pickle.loads(bytes(b))
    except Exception:  # pickle's own errors (UnpicklingError, EOFError, …) or ours: all clear
        return  # a PanicException is a BaseException and is not caught here
    try:
        if getattr(env, "agents", None):
            env.step({a: np.zeros(3, np.float32) for a in env.agents})
        env.reset(seed=1)
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    except Exception:
        pass  # a corrupted Python attribute may raise anything Python raises; never a panic


OPS = st.sampled_from(["reset", "reset_seed", "step", "step_bad", "render", "state", "metrics", "pickle", "close"])


@settings(**SETTINGS)
@given(ops=st.lists(OPS, max_size=25), seed=st.integers(0, 2**32))
def test_random_call_orders_work_or_raise_clearly(ops, seed):
    env = swarm_env.parallel_env("random", render_mode="rgb_array", seed=seed, render_size=(64, 32), episode_steps=8)
    started = False
    for op in ops:
        if op in ("reset", "reset_seed"):
            env.reset(seed=seed if op == "reset_seed" else None)
            started = True
        elif op in ("step", "step_bad"):
            acts = {a: np.zeros(3, np.float32) for a in env.agents}
            if op == "step_bad":
                acts["drone_0"] = np.full(3, np.inf, np.float32)
            try:
                env.step(acts)
                assert started and op == "step"
            except RuntimeError:
                assert not started or not env.agents
            except ValueError:
                assert op == "step_bad" or not started
        elif op == "render":
            frame = env.render()
            assert frame.shape == (32, 64, 3)
        elif op == "state":
            assert env.state().shape == env.state_space.shape
        elif op == "metrics":
            assert isinstance(env.metrics(), dict)
        elif op == "pickle":
            back = pickle.loads(pickle.dumps(env))
            assert back.agents == env.agents
            assert np.array_equal(back.state(), env.state())
            env = back
        elif op == "close":
            env.close()


@settings(**SETTINGS)
@given(
    overrides=st.dictionaries(
        st.sampled_from(["episode_steps", "horizon", "ts", "max_cycles", "bogus", "swarm"]),
        st.one_of(count(1, 30), num(0.01, 1)),
        max_size=3,
    ),
    size=st.tuples(count(16, 200), count(16, 200)),
)
def test_random_keyword_arguments_of_the_constructors(overrides, size):
    for make in (
        lambda: swarm_env.parallel_env("paper", render_size=size, **overrides),
        lambda: gym.make("swarm_env/Swarm-v0", render_size=size, **overrides),
    ):
        try:
            env = make()
        except CLEAR:
            continue
        env.reset(seed=0)
        env.close()


def test_profiles_run_enough_examples():
    """In CI each strategy runs ≥ 1,000 examples (the issue's requirement): the `ci` profile,
    which CI may not leave unset. scripts/test.sh's second environment (gymnasium 1.2.2 + RLlib)
    names the `dev` profile explicitly: the first environment already ran the 1,000 each."""
    import os

    profile = os.environ.get("HYPOTHESIS_PROFILE")
    if profile == "ci" or (os.environ.get("CI") == "true" and profile is None):
        assert settings.default.max_examples >= 1000


def test_dataclasses_replace_revalidates():
    cfg = ScenarioConfig.paper()
    try:
        dataclasses.replace(cfg, horizon=2**34)
    except ValueError as e:
        assert "horizon" in str(e)
    else:
        raise AssertionError("horizon = 2**34 must be rejected")
