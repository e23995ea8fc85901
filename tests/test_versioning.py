"""Versions: one version for the crates and the package, and the env ids pinned by a fingerprint.

The env ids carry a version (``swarm_env/Swarm-v0``, ``swarm_v0``) that must be bumped when the
default observation, the reward or the dynamics change (the environment's version history).
``test_the_episodes_match_their_fingerprint`` replays fixed episodes of the paper, random, quadrotor and field presets and
compares observations, rewards, ends and metrics with the recorded ones; when it fails
because of an intended change, bump the ids, add the version to the history in
``SwarmParallelEnv``'s docstring and re-record: ``python tests/test_versioning.py --record``.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import re
import sys
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from packaging.version import Version

import swarm_env
from swarm_env import _core

ROOT = Path(__file__).resolve().parents[1]
FINGERPRINT = ROOT / "tests" / "fixtures" / "swarm_v0_fingerprint.npz"
SNAPSHOT_EVERY = 20
METRICS = (
    "min_obstacle_distance_m",
    "min_obstacle_distance_continuous_m",
    "min_interdrone_distance_m",
    "collisions",
    "out_of_bounds",
    "survivors",
    "formation_rms_m",
    "final_formation_rms_m",
    "kf_prediction_rmse_m",
    "mean_agent_return",
)
# The tracker's metrics, pinned for the presets sensed by range and bearing.
TRACKING_METRICS = (
    "gospa_m",
    "gospa_localisation_m",
    "missed_targets_per_step",
    "false_tracks_per_step",
    "id_switches",
)
EPISODES = (("paper", 7), ("random", 7), ("random", 11), ("quadrotor", 7), ("field", 7))


def _toml(path: Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def test_one_version_for_the_crates_the_package_and_the_changelog():
    version = _toml(ROOT / "Cargo.toml")["workspace"]["package"]["version"]
    for crate in ("swarm-core", "swarm-py"):
        assert _toml(ROOT / "rust" / crate / "Cargo.toml")["package"]["version"] == {"workspace": True}, crate
    project = _toml(ROOT / "pyproject.toml")["project"]
    assert "version" in project["dynamic"] and "version" not in project  # maturin takes Cargo's
    assert _core.__version__ == version  # CARGO_PKG_VERSION compiled into the extension
    assert swarm_env.__version__ == version
    assert Version(importlib.metadata.version("swarm-env")) == Version(version)
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(version)}\]", changelog, re.M), f"CHANGELOG.md has no [{version}] section"
    assert re.search(r"^## \[Unreleased\]", changelog, re.M)


def test_the_ids_and_the_version_history_say_what_each_version_is():
    ids = sorted(i for i in gym.registry if i.startswith("swarm_env/"))
    assert ids == [
        "swarm_env/Swarm-v0",
        "swarm_env/SwarmField-v1",
        "swarm_env/SwarmHard-v0",
        "swarm_env/SwarmQuadrotor-v0",
        "swarm_env/SwarmRandom-v0",
    ]
    assert swarm_env.parallel_env().metadata["name"] == "swarm_v0"
    doc = inspect.getdoc(swarm_env.SwarmParallelEnv) or ""
    history = doc.split("## Version History", 1)[1]
    assert "**v0**" in history and "bumped" in history
    assert "**SwarmField-v1**" in history
    # An id of an earlier version is refused by Gymnasium's registry, naming the current one.
    with pytest.raises(gym.error.DeprecatedEnv, match="SwarmField-v1"):
        gym.make("swarm_env/SwarmField-v0")


def _action(k: int, i: int) -> np.ndarray:
    """A fixed, closed-form action sequence (no RNG whose stream could move): drone 0 pushes
    sideways until it leaves bounds, the others weave a little and meet the obstacles."""
    if i == 0:
        return np.array([0.0, 0.5, 0.0], np.float32)
    return np.array(
        [0.3 * np.sin(0.3 * k + 0.9 * i), 0.3 * np.sin(0.25 * k + 1.3 * i), 0.2 * np.sin(0.35 * k + 0.5 * i)],
        np.float32,
    )


def _episode(scenario: str, seed: int) -> dict[str, np.ndarray]:
    env = swarm_env.parallel_env(scenario)
    env.reset(seed=seed)
    names = env.possible_agents
    n, t_max = len(names), env.config.episode_steps
    d = env.observation_space(names[0]).shape[0]
    rewards = np.full((t_max, n), np.nan)
    ended = np.zeros((t_max, n), np.int8)  # 1 terminated, 2 truncated
    causes = np.zeros((t_max, n), np.int8)
    obs_snap = np.zeros((t_max // SNAPSHOT_EVERY, n, d), np.float32)
    state_snap = np.zeros((t_max // SNAPSHOT_EVERY, env.state_space.shape[0]), np.float32)
    k = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step({a: _action(k, i) for i, a in enumerate(names) if a in env.agents})
        for a, r in rew.items():
            i = names.index(a)
            rewards[k, i] = r
            ended[k, i] = 1 if term[a] else 2 if trunc[a] else 0
            causes[k, i] = swarm_env.parallel.CAUSES.index(infos[a].get("cause", "none"))
        if (k + 1) % SNAPSHOT_EVERY == 0:
            for a, o in obs.items():
                obs_snap[(k + 1) // SNAPSHOT_EVERY - 1, names.index(a)] = o
            state_snap[(k + 1) // SNAPSHOT_EVERY - 1] = env.state()
        k += 1
    m = env.metrics()
    keys = METRICS + (TRACKING_METRICS if env.config.sensor.model == "range_bearing" else ())
    return {
        "steps": np.array(k),
        "rewards": rewards,
        "ended": ended,
        "causes": causes,
        "obs": obs_snap,
        "state": state_snap,
        "metrics": np.array([float(m[key]) for key in keys]),
    }


def _fingerprint() -> dict[str, np.ndarray]:
    out = {}
    for scenario, seed in EPISODES:
        for key, value in _episode(scenario, seed).items():
            out[f"{scenario}_{seed}_{key}"] = value
    return out


def test_the_episodes_match_their_fingerprint():
    want = np.load(FINGERPRINT)
    got = _fingerprint()
    assert sorted(want.files) == sorted(got), "the fingerprint's layout changed"
    bump = "the observation, reward or dynamics changed: bump the env id (see this module's docstring)"
    for key in sorted(got):
        if key.endswith(("_steps", "_ended", "_causes")):
            np.testing.assert_array_equal(got[key], want[key], err_msg=f"{key}: {bump}")
        else:
            # Observations are float32; sums of rewards and metrics float64.
            np.testing.assert_allclose(got[key], want[key], rtol=1e-5, atol=1e-6, err_msg=f"{key}: {bump}")


def test_the_fingerprint_covers_crashes_and_the_time_limit():
    """Otherwise it would not pin the termination rules."""
    want = np.load(FINGERPRINT)
    ended = np.concatenate([want[k].ravel() for k in want.files if k.endswith("_ended")])
    causes = np.concatenate([want[k].ravel() for k in want.files if k.endswith("_causes")])
    assert (ended == 1).any() and (ended == 2).any()
    assert len(set(causes[causes > 0].tolist())) >= 2  # at least two kinds of crash


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_versioning.py --record")
    FINGERPRINT.parent.mkdir(exist_ok=True)
    np.savez_compressed(FINGERPRINT, **_fingerprint())
    print(f"recorded {FINGERPRINT.relative_to(ROOT)} ({FINGERPRINT.stat().st_size} bytes)")
