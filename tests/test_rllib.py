"""Ray RLlib: the adapters against the env's own reference paths, and a real 2-node Ray cluster
(``ray start --head`` + a second ``ray start`` node process, with a token and home directory of
their own) running shared-policy PPO with env runners on both nodes, checkpoint save/restore,
and a worker node killed mid-training.

ray[rllib] 2.61 pins gymnasium 1.2.2, so these tests run in the environment that has it
(scripts/test.sh's second venv, ``.venv-rllib``, with ``SWARM_ENV_REQUIRE_RLLIB=1``: there a
missing ray fails). Elsewhere they are skipped with that reason.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from _ray_cluster import Node, driver_token, generate_token, ray_env, wait_for
from _support import require_rllib

_EXTRA = "pip install 'swarm-env[rllib]'"
ray = require_rllib(
    "ray",
    "ray[rllib] is not installed here (it pins gymnasium 1.2.2; scripts/test.sh runs these tests "
    "in its second venv .venv-rllib with SWARM_ENV_REQUIRE_RLLIB=1)",
)
require_rllib("ray.rllib", f"ray without its rllib extra ({_EXTRA})")
require_rllib("torch", f"RLlib's PPO needs torch ({_EXTRA})")
# `ray start --ray-client-server-port` (the 2-node cluster's head) needs Ray's client extra.
require_rllib("grpc", f"grpcio (Ray's client extra) is missing ({_EXTRA})")
# swarm_env.vector (the batch runner's reference, SwarmVecEnv) builds on SB3's VecEnv.
require_rllib("stable_baselines3", f"stable-baselines3 is missing ({_EXTRA})")

import swarm_env  # noqa: E402
from swarm_env.integrations import rllib  # noqa: E402
from swarm_env.protocol import train_world_seeds  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


# -- the PettingZoo adapter: the end-of-episode trap -------------------------------------------


def _first_crash_with_survivors(max_seeds: int = 300) -> tuple[int, int]:
    """(seed, k): with zero actions on the random preset, drones crash in step k while others
    fly on."""
    for seed in range(max_seeds):
        env = swarm_env.parallel_env("random")
        env.reset(seed=seed)
        k = 0
        while env.agents:
            k += 1
            _, _, term, _, _ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
            if any(term.values()) and env.agents:
                return seed, k
    raise AssertionError("no episode with a crash and survivors found")


def test_parallel_adapter_ends_an_episode_whose_last_step_mixes_terminated_and_truncated():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    seed, k = _first_crash_with_survivors()
    # The time limit at step k: the crashing drones terminate, every other one is truncated.
    cfg = swarm_env.make_config("random", episode_steps=k)
    zero = np.zeros(3, np.float32)

    def run(wrapper):
        flags = []
        obs, _ = wrapper.reset(seed=seed)
        for _ in range(k):
            acts = dict.fromkeys(obs, zero)
            obs, _, term, trunc, _ = wrapper.step(acts)
            flags.append((dict(term), dict(trunc)))
        return flags

    stock = run(ParallelPettingZooEnv(swarm_env.SwarmParallelEnv(cfg)))
    term, trunc = stock[-1]
    per_agent = [v for a, v in term.items() if a != "__all__"]
    assert any(per_agent) and not all(per_agent)  # a mixed last step …
    assert not term["__all__"] and not trunc["__all__"]  # … that RLlib's wrapper does not end

    ours = rllib.SwarmRllibParallelEnv(
        {"scenario_json": cfg.to_json(), "training_seed": 0, "num_envs_per_env_runner": 1}
    )
    ours._first_seed = None  # reset with the test's seed instead of the protocol's key
    flags = run(ours)
    assert [f[0] for f in flags[:-1]] == [{**f[0]} for f in stock[:-1]]  # same per-agent flags
    assert not any(t["__all__"] or u["__all__"] for t, u in flags[:-1])
    term, trunc = flags[-1]
    assert trunc["__all__"] and not term["__all__"]
    assert ours.agents == []


def test_parallel_adapter_keys_copies_with_protocol_seeds():
    base = {**rllib.env_config("random", training_seed=3), "num_envs_per_env_runner": 2}
    rllib.SwarmRllibParallelEnv._copies.clear()
    a = rllib.SwarmRllibParallelEnv({**base, "worker_index": 2})
    b = rllib.SwarmRllibParallelEnv({**base, "worker_index": 2})
    assert [a._first_seed, b._first_seed] == train_world_seeds(3, 4)[2:4]
    obs_a, _ = a.reset(seed=123)  # RLlib's seed is ignored: the protocol key wins
    ref = swarm_env.parallel_env("random")
    obs_r, _ = ref.reset(seed=train_world_seeds(3, 4)[2])
    np.testing.assert_array_equal(obs_a["drone_0"], obs_r["drone_0"])


# -- the Rust-batch env runner against SwarmVecEnv ---------------------------------------------


def _local_config(**kw):
    return rllib.ppo_config("batch", num_env_runners=0, **kw)


@pytest.fixture(scope="module")
def local_ray():
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield
    if started:
        ray.shutdown()


def test_batch_runner_episodes_replay_exactly_on_swarmvecenv(local_ray):
    """The runner's episodes (observations, actions, rewards, terminal observations and flags,
    chunk boundaries) are what SwarmVecEnv gives for the same worlds and actions."""
    from swarm_env.vector import SwarmVecEnv

    E, T = 2, 120
    runner = rllib.SwarmBatchEnvRunner(config=_local_config(envs_per_runner=E, training_seed=5))
    assert runner.world_seeds == train_world_seeds(5, E)
    n, rows = runner.n_drones, runner.rows
    eps = runner.sample(num_timesteps=T * rows)
    assert sum(len(e) for e in eps) == T * rows
    # Regroup per row, in time order (episodes come world by world, chunk by chunk, drone by drone).
    per_row: dict[int, list] = {r: [] for r in range(rows)}
    for e in eps:
        world = int(e.multi_agent_episode_id.rsplit("-w", 1)[1])
        assert e.module_id == rllib.SHARED
        per_row[world * n + int(e.agent_id.split("_")[1])].append(e)
    actions = np.stack([np.concatenate([e.get_actions() for e in per_row[r]]) for r in range(rows)], axis=1)
    assert actions.shape == (T, rows, 3)

    venv = SwarmVecEnv(E, scenario="random", seed=train_world_seeds(5, E)[0])
    venv.seed(train_world_seeds(5, E)[0])  # reset world e with its key, as the runner does
    obs = venv.reset()
    ref_obs, ref_rew, ref_done, ref_final, ref_trunc = [], [], [], {}, {}
    for t in range(T):
        ref_obs.append(obs)
        obs, rew, done, infos = venv.step(np.clip(actions[t], -1, 1))
        ref_rew.append(rew)
        ref_done.append(done)
        for r in np.flatnonzero(done):
            ref_final[(t, r)] = infos[r]["terminal_observation"]
            ref_trunc[(t, r)] = infos[r]["TimeLimit.truncated"]
    ref_obs, ref_rew, ref_done = np.array(ref_obs), np.array(ref_rew), np.array(ref_done)
    assert ref_done.any(), "the rollout should cross episode ends"
    for r in range(rows):
        t = 0
        for e in per_row[r]:
            L = len(e)
            o = e.get_observations()
            np.testing.assert_array_equal(o[:-1], ref_obs[t : t + L, r])
            np.testing.assert_allclose(e.get_rewards(), ref_rew[t : t + L, r], rtol=1e-6)
            assert not ref_done[t : t + L - 1, r].any()
            if e.is_done:
                assert ref_done[t + L - 1, r]
                np.testing.assert_array_equal(o[-1], ref_final[(t + L - 1, r)])
                assert e.is_truncated == ref_trunc[(t + L - 1, r)]
                assert e.is_terminated == (not ref_trunc[(t + L - 1, r)])
            else:
                assert t + L == T  # only the last chunk is open, bootstrapped from the current obs
                np.testing.assert_array_equal(o[-1], obs[r])
            logp = e.get_extra_model_outputs("action_logp")
            assert logp.shape == (L,) and np.isfinite(logp).all()
            t += L
        assert t == T


def test_batch_runner_logp_matches_the_module_distribution(local_ray):
    import torch

    runner = rllib.SwarmBatchEnvRunner(config=_local_config(envs_per_runner=1))
    eps = runner.sample(num_timesteps=4 * runner.rows)
    mod = runner.module[rllib.SHARED]
    e = eps[0]
    obs = torch.from_numpy(np.asarray(e.get_observations()[:-1]))
    with torch.no_grad():
        inputs = mod.forward_exploration({"obs": obs})["action_dist_inputs"]
        logp = mod.get_exploration_action_dist_cls().from_logits(inputs).logp(torch.from_numpy(e.get_actions()))
    np.testing.assert_allclose(e.get_extra_model_outputs("action_logp"), logp.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(e.get_extra_model_outputs("action_dist_inputs"), inputs.numpy(), rtol=1e-6)


def test_ppo_trains_through_the_pettingzoo_adapter(local_ray):
    """RLlib's own MultiAgentEnvRunner over SwarmRllibParallelEnv: a PPO iteration with the
    shared module (random-action-like early policies end episodes with mixed last steps)."""
    cfg = rllib.ppo_config(
        "pettingzoo", num_env_runners=0, envs_per_runner=1, train_batch=2048, minibatch=512, epochs=1
    )
    algo = cfg.build_algo()
    try:
        r = algo.train()
        learned = r["learners"][rllib.SHARED]
        assert learned["num_module_steps_trained"] >= 2048
        assert np.isfinite(learned["policy_loss"]) and np.isfinite(learned["vf_loss"])
        assert set(r["env_runners"]["num_agent_steps_sampled"]) <= {f"drone_{i}" for i in range(12)}
        assert r["env_runners"]["num_episodes"] >= 1
    finally:
        algo.stop()


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="adapter"):
        rllib.ppo_config("vector")
    with pytest.raises(ValueError, match="envs_per_runner"):
        rllib.ppo_config(envs_per_runner=0)
    with pytest.raises(ValueError, match="num_learners"):
        rllib.ppo_config(num_learners=-1)
    with pytest.raises(ValueError, match="num_learners"):
        rllib.ppo_config(num_learners=4, minibatch=2)
    with pytest.raises(ValueError, match="reward_scale"):
        rllib.env_config(reward_scale=float("nan"))
    with pytest.raises(ValueError, match="training seed"):
        rllib.env_config(training_seed=100)


@pytest.mark.parametrize("name", ["rllib_s0", "rllib_3m_s0", "rllib_3m_s1", "rllib_3m_s2"])
def test_committed_rllib_model_reproduces_its_first_held_out_episodes(name):
    """The committed RLlib checkpoints (the README's RLlib results) re-fly their evaluations."""
    import csv

    from swarm_env import evaluate as ev

    model = ROOT / "models" / name
    assert sum(f.stat().st_size for f in model.rglob("*") if f.is_file()) <= 5 * 2**20
    meta = json.loads((model / "swarm.json").read_text())
    assert all(hi < 1_000_000 for _, hi in meta["train_world_seeds"])
    rows = list(csv.DictReader((ROOT / f"docs/results/learned/{name}/eval_rllib.csv").open()))
    assert len(rows) == 100 and int(rows[0]["seed"]) == 1_000_000
    got = ev.evaluate(f"rllib:{model}", "random", episodes=3, seed=1_000_000, progress=False)
    for want, have in zip(rows[:3], got):
        assert int(want["collisions"]) == have["collisions"]
        assert int(want["survivors"]) == have["survivors"]
        assert float(want["formation_rms_m"]) == pytest.approx(have["formation_rms_m"], rel=1e-3, abs=1e-3)
    summary = json.loads((ROOT / f"docs/results/learned/{name}/eval_rllib.json").read_text())
    assert summary["collision_rate"] == sum(int(r["collisions"]) > 0 for r in rows) / 100


def test_an_rllib_checkpoint_given_by_a_relative_path_loads(monkeypatch):
    """`swarm-env evaluate --policy rllib:models/rllib_s0` from the repository root: the
    relative directory reaches RLlib as an absolute path."""
    from swarm_env.integrations.rllib_policy import RllibPolicy, module_dir

    monkeypatch.chdir(ROOT)
    d = module_dir("models/rllib_s0")
    assert d.is_absolute() and d == (ROOT / "models/rllib_s0/learner_group/learner/rl_module/shared").resolve()
    pol = RllibPolicy("models/rllib_s0")
    x = np.random.default_rng(0).uniform(-1, 1, (12, pol.module.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(pol.act(x), pol.act_torch(x), atol=1e-5)


def test_an_rllib_checkpoint_without_its_sidecar_is_refused_in_the_users_terms(tmp_path):
    """rllib_s0 was trained with conflict features (80 entries per drone); without its
    sidecar the scenario's default observation has 68: refused before the first step."""
    import shutil

    from swarm_env import evaluate as ev

    bare = tmp_path / "rllib_s0"
    shutil.copytree(ROOT / "models" / "rllib_s0", bare)
    (bare / "swarm.json").unlink()
    with pytest.raises(ValueError) as e:
        ev.evaluate(f"rllib:{bare}", "random", episodes=1, progress=False)
    msg = str(e.value)
    assert "expects 80 observation entries per drone, the scenario gives 68" in msg, msg
    assert "sidecar" in msg and "missing" in msg, msg


# -- bad input to the script and the CLI -------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_address_fails_fast_with_a_clear_message(tmp_path):
    port = _free_port()
    t0 = time.perf_counter()
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "baselines/train_rllib.py"),
            "--address",
            f"127.0.0.1:{port}",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert f"no Ray head node reachable at 127.0.0.1:{port}" in out.stderr
    assert time.perf_counter() - t0 < 60
    bad = subprocess.run(
        [sys.executable, str(ROOT / "baselines/train_rllib.py"), "--address", "nowhere"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "--address must be 'auto' or HOST:PORT" in bad.stderr


def test_resume_refuses_a_checkpoint_of_another_training_seed(tmp_path):
    """Its training worlds would be recorded under the wrong seed: refused before Ray starts."""
    from swarm_env.integrations.rllib_policy import write_sidecar

    write_sidecar(tmp_path, training_seed=0, timesteps=10, train_seconds=1.0)
    bad = subprocess.run(
        [sys.executable, str(ROOT / "baselines/train_rllib.py"), "--resume", str(tmp_path), "--seed", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "was trained with --seed 0, not 1" in bad.stderr
    missing = subprocess.run(
        [sys.executable, str(ROOT / "baselines/train_rllib.py"), "--resume", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode == 2 and "no checkpoint directory" in missing.stderr


def test_cli_rejects_a_missing_checkpoint(tmp_path, capsys):
    from swarm_env.cli import main

    assert main(["evaluate", "--policy", f"rllib:{tmp_path / 'nope'}", "--episodes", "1"]) == 2
    assert "no such checkpoint directory" in capsys.readouterr().err


# -- a real 2-node cluster ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    """A head node and a worker node on 127.0.0.1, each offering one ``swarm_runner`` slot (so
    two env runners land one per node); stopped at the end, also on failure. The cluster has
    its own token (``ray get-auth-token --generate`` in a HOME of its own, which both nodes
    share), whatever ~/.ray/auth_token holds; this process drives it with that token."""
    if ray.is_initialized():
        ray.shutdown()
    tmp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # short: Ray's socket paths are limited
    home = tmp / "home"
    home.mkdir()
    port = _free_port()
    address = f"127.0.0.1:{port}"
    nodes: list[Node] = []
    stack = contextlib.ExitStack()
    try:
        token = generate_token(home)
        stack.enter_context(driver_token(token))
        nodes.append(
            Node(
                [
                    "--head",
                    "--node-ip-address=127.0.0.1",
                    f"--port={port}",
                    f"--temp-dir={tmp}",
                    "--num-cpus=2",
                    '--resources={"swarm_runner": 1, "swarm_head": 1}',
                    "--include-dashboard=false",
                    f"--ray-client-server-port={_free_port()}",
                    "--object-store-memory=300000000",
                ],
                tmp / "head.log",
                ray_env(home),
            )
        )

        def head_up():
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                return True
            except OSError:
                return nodes[0].proc.poll() is not None and pytest.fail((tmp / "head.log").read_text())

        wait_for(head_up, 60, "the head node")
        nodes.append(
            Node(
                [
                    f"--address={address}",
                    "--node-ip-address=127.0.0.1",
                    "--num-cpus=1",
                    '--resources={"swarm_runner": 1, "swarm_worker": 1}',
                    "--object-store-memory=300000000",
                ],
                tmp / "worker.log",
                ray_env(home),
            )
        )
        ray.init(address=address, log_to_driver=False)
        wait_for(lambda: len([n for n in ray.nodes() if n["Alive"]]) == 2, 90, "2 live nodes")
        yield {"address": address, "head": nodes[0], "worker": nodes[1], "tmp": tmp, "token": token, "home": home}
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for node in reversed(nodes):
            node.stop()
        stack.close()
        shutil.rmtree(tmp, ignore_errors=True)


def test_cluster_has_two_nodes_with_a_runner_slot_each(cluster):
    alive = [n for n in ray.nodes() if n["Alive"]]
    assert len(alive) == 2
    assert sorted(n["Resources"].get("swarm_runner", 0) for n in alive) == [1.0, 1.0]
    assert {k for n in alive for k in n["Resources"]} >= {"swarm_head", "swarm_worker"}


def _cluster_config():
    return rllib.ppo_config(
        "batch",
        num_env_runners=2,
        envs_per_runner=2,
        train_batch=2 * 2 * 12 * 32,
        minibatch=512,
        epochs=2,
        runner_resources={"swarm_runner": 1},
        sample_timeout_s=60.0,
    )


def _module_weights(algo) -> dict:
    state = algo.learner_group.get_state(components="learner/rl_module/shared")
    return state["learner"]["rl_module"]["shared"]


def test_shared_ppo_samples_on_both_nodes_and_restores_from_a_checkpoint(cluster, tmp_path):
    from ray.rllib.algorithms.algorithm import Algorithm

    from swarm_env import evaluate as ev
    from swarm_env.integrations.rllib_policy import RllibPolicy, write_sidecar
    from swarm_env.protocol import seed_ranges

    algo = _cluster_config().build_algo()
    try:
        before = {k: v.copy() for k, v in _module_weights(algo).items()}
        for _ in range(2):
            result = algo.train()
        assert result["learners"][rllib.SHARED]["num_module_steps_trained"] > 0
        after = _module_weights(algo)
        assert any(not np.array_equal(before[k], after[k]) for k in before), "PPO did not update the module"
        # Samples came from both nodes: each remote runner sampled, and they live on 2 nodes.
        per_runner = algo.env_runner_group.foreach_env_runner(
            lambda r: (ray.get_runtime_context().get_node_id(), r.num_env_steps_sampled_lifetime),
            local_env_runner=False,
        )
        assert len(per_runner) == 2
        assert {node for node, _ in per_runner} == {n["NodeID"] for n in ray.nodes() if n["Alive"]}
        assert all(steps >= 2 * 32 for _, steps in per_runner)
        ckpt = tmp_path / "ckpt"
        algo.save_to_path(str(ckpt))
        saved = {k: v.copy() for k, v in after.items()}
        iters = result["training_iteration"]
    finally:
        algo.stop()

    restored = Algorithm.from_checkpoint(str(ckpt))
    try:
        w = _module_weights(restored)
        assert set(w) == set(saved)
        for k in saved:
            np.testing.assert_array_equal(w[k], saved[k])
        r = restored.train()
        assert r["training_iteration"] == iters + 1
    finally:
        restored.stop()

    # The checkpoint is a swarm-env policy (held-out evaluation; training worlds refused).
    write_sidecar(ckpt, train_world_seeds=seed_ranges(train_world_seeds(0, 4)), observation={})
    pol = RllibPolicy(ckpt)
    x = np.random.default_rng(1).uniform(-1, 1, (12, pol.module.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(pol.act(x), pol.act_torch(x), atol=1e-5)
    rows = ev.evaluate(f"rllib:{ckpt}", "random", episodes=1, progress=False)
    assert rows[0]["seed"] == 1_000_000 and "collisions" in rows[0]
    with pytest.raises(ValueError, match="training worlds"):
        ev.evaluate(f"rllib:{ckpt}", "random", episodes=1, seed=2, progress=False)


def test_learners_on_both_nodes_train_data_parallel(cluster):
    """``num_learners=2`` pinned one per node: both learner actors take half of every batch,
    DDP keeps their modules identical after the update, and the update changed the module."""
    cfg = rllib.ppo_config(
        "batch",
        num_env_runners=0,
        envs_per_runner=2,
        train_batch=2 * 12 * 32,
        minibatch=256,
        epochs=1,
        num_learners=2,
        learner_resources={"swarm_runner": 1},
    )
    assert cfg.train_batch_size_per_learner == 2 * 12 * 16 and cfg.minibatch_size == 128
    algo = cfg.build_algo()

    def snapshot():
        out = algo.learner_group.foreach_learner(
            lambda learner: (
                ray.get_runtime_context().get_node_id(),
                {
                    k: v.copy()
                    for k, v in learner.get_state(components="rl_module/shared")["rl_module"]["shared"].items()
                },
            )
        )
        return [r.get() for r in out]

    try:
        before = snapshot()
        r = algo.train()
        after = snapshot()
    finally:
        algo.stop()
    assert r["learners"][rllib.SHARED]["num_module_steps_trained"] >= 2 * 12 * 32
    assert len(after) == 2
    assert {node for node, _ in after} == {n["NodeID"] for n in ray.nodes() if n["Alive"]}
    (_, w0), (_, w1) = after
    assert set(w0) == set(w1)
    for k in w0:
        np.testing.assert_array_equal(w0[k], w1[k])
    assert any(not np.array_equal(before[0][1][k], w0[k]) for k in w0), "the learners did not update"


@pytest.mark.parametrize("token", ["none", "another cluster's"])
def test_a_driver_without_the_clusters_token_fails_fast_with_a_clear_message(cluster, token, tmp_path):
    """``train_rllib.py --address`` with no token here, or with one the head does not accept:
    exit 2 within seconds, saying which, where it looked and how to fix it (not Ray's
    traceback, not its minute of retries)."""
    home = tmp_path / "home"
    home.mkdir()
    env = ray_env(home)
    if token != "none":
        env["RAY_AUTH_TOKEN"] = generate_token(tmp_path / "other")  # (another cluster's)
    t0 = time.perf_counter()
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "baselines/train_rllib.py"),
            "--address",
            cluster["address"],
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    err = out.stderr
    head = f"train_rllib.py: error: the Ray cluster at --address {cluster['address']} "
    if token == "none":
        assert head + "needs its authentication token and there is none here" in err, err
        assert f"nothing in {home / '.ray' / 'auth_token'}" in err, err
    else:
        assert head + "refused the authentication token from the variable RAY_AUTH_TOKEN" in err, err
    assert "run `ray get-auth-token` on the head node" in err, err
    assert "Traceback" not in err, err
    assert time.perf_counter() - t0 < 60


def test_losing_the_worker_node_mid_training_does_not_hang(cluster, tmp_path):
    """Runs train_rllib.py against the cluster and kills the worker node (its whole process
    group) after the first iteration: the run must finish — RLlib drops the lost env runner and
    goes on with the other one — within a bounded time (an error or a hang fails the test)."""
    if ray.is_initialized():
        ray.shutdown()  # the script is the driver now
    cmd = [
        sys.executable,
        str(ROOT / "baselines/train_rllib.py"),
        "--address",
        cluster["address"],
        "--env-runners",
        "2",
        "--envs-per-runner",
        "2",
        "--runner-resource",
        "swarm_runner",
        "--train-batch",
        str(2 * 2 * 12 * 32),
        "--minibatch",
        "512",
        "--epochs",
        "1",
        "--iterations",
        "4",
        "--eval-episodes",
        "0",
        "--checkpoint-every",
        "0",
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=ray_env(cluster["home"])
    )
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        t0 = time.monotonic()
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("iter    1"):
                cluster["worker"].kill()
                break
            assert time.monotonic() - t0 < 240, "no first iteration within 240 s:\n" + "".join(lines)
        else:
            pytest.fail("train_rllib.py ended before its first iteration:\n" + "".join(lines))
        rest, _ = proc.communicate(timeout=300)
        lines.append(rest)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("train_rllib.py hung after the worker node was killed:\n" + "".join(lines))
    finally:
        if proc.poll() is None:
            proc.kill()
    log = "".join(lines)
    # Finished: all 4 iterations, the last ones on the surviving env runner alone, and the
    # checkpoint written at the end records them.
    assert proc.returncode == 0, log
    assert "train_rllib.py: error:" not in log, log
    assert "iter    4" in log and "healthy runners 1" in log, log
    meta = json.loads((tmp_path / "run/checkpoint/swarm.json").read_text())
    assert meta["iterations"] == 4 and len(meta["runners"]) == 1, meta
