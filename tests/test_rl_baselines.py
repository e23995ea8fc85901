"""The training scripts in baselines/: --help, tiny smoke runs, BC on expert data."""

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _support import require

require("stable_baselines3")
require("torch")
require("tensorboard")  # the rl extra: the smoke runs log with --tensorboard

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["train_ppo.py", "train_sac.py", "train_bc.py", "train_dagger.py"]


def check_png(path, min_bytes=10_000):
    """A real figure: a PNG that decodes to a non-blank RGB(A) image, not just a file."""
    import matplotlib.image

    assert path.stat().st_size > min_bytes, path
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100, img.shape
    assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 10, "a blank figure"


def check_model(path, algo):
    """The saved model loads and acts on a real observation: (3,) actions in [-1, 1]."""
    import stable_baselines3

    import swarm_env

    model = getattr(stable_baselines3, algo).load(path, device="cpu")
    env = swarm_env.parallel_env("random")
    obs, _ = env.reset(seed=0)
    act, _ = model.predict(np.stack(list(obs.values())), deterministic=True)
    assert act.shape == (12, 3) and np.all(np.abs(act) <= 1.0), act
    assert model.observation_space.shape == (68,)


def tiny_ppo(timesteps=1500):
    """train_ppo.py flags of a smoke run: 2 worlds, 32-step rollouts (768 agent-steps each)."""
    return ["--timesteps", str(timesteps), "--worlds", "2", "--n-steps", "32", "--batch-size", "256", "--no-progress"]


def run(script, *args, timeout=120):
    return subprocess.run(
        [sys.executable, str(ROOT / "baselines" / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.mark.parametrize("script", SCRIPTS)
def test_help(script):
    r = run(script, "--help")
    assert r.returncode == 0, r.stderr
    assert "--out" in r.stdout and "--tensorboard" in r.stdout


def test_bc_then_ppo_then_evaluate(tmp_path):
    bc = tmp_path / "bc"
    r = run(
        "train_bc.py",
        "--demo-steps",
        "40",
        "--epochs",
        "3",
        "--worlds",
        "2",
        "--eval-episodes",
        "2",
        "--out",
        str(bc),
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    check_model(bc / "bc.zip", "PPO")  # BC saves a PPO model
    assert json.loads((bc / "bc.swarm.json").read_text())
    check_png(bc / "bc_loss.png")
    assert json.loads((bc / "eval_bc.json").read_text())["episodes"] == 2

    ppo = tmp_path / "ppo"
    r = run(
        "train_ppo.py",
        *tiny_ppo(3000),
        "--init-from",
        str(bc / "bc.zip"),
        "--lr-schedule",
        "linear",
        "--eval-episodes",
        "2",
        "--out",
        str(ppo),
        "--tensorboard",
        str(tmp_path / "tb"),
    )
    assert r.returncode == 0, r.stderr
    check_model(ppo / "bc_ppo.zip", "PPO")
    from stable_baselines3 import PPO

    # --lr-schedule linear reaches the fine-tuned model, not only its sidecar.
    assert PPO.load(ppo / "bc_ppo.zip", device="cpu").lr_schedule(0.25) == pytest.approx(0.25 * 3e-4)
    assert json.loads((ppo / "bc_ppo.swarm.json").read_text())["lr_schedule"] == "linear"
    check_png(ppo / "bc_ppo_curve.png")
    assert any((tmp_path / "tb").iterdir()), "TensorBoard logs written"

    from swarm_env import cli

    assert (
        cli.main(
            ["evaluate", "--policy", f"sb3:{ppo / 'bc_ppo.zip'}", "--episodes", "2", "--out", str(tmp_path), "--quiet"]
        )
        == 0
    )
    summary = json.loads((tmp_path / "eval_bc_ppo_random_2ep_seed1000000.json").read_text())
    assert summary["episodes"] == 2 and summary["inference_us_per_step"]["mean"] > 0


def test_sac_smoke(tmp_path):
    r = run(
        "train_sac.py",
        "--timesteps",
        "3000",
        "--worlds",
        "1",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path),
        "--no-progress",
        "--batch-size",
        "64",
        "--gradient-steps",
        "1",
    )
    assert r.returncode == 0, r.stderr
    check_model(tmp_path / "sac.zip", "SAC")
    check_png(tmp_path / "sac_curve.png")
    assert json.loads((tmp_path / "sac.swarm.json").read_text())["algo"] == "SAC"


def test_bc_loss_decreases_on_expert_data():
    sys.path.insert(0, str(ROOT / "baselines"))
    import train_bc
    from stable_baselines3 import PPO

    from swarm_env.vector import SwarmVecEnv

    obs, act = train_bc.collect([0, 1, 2, 3], 150, "random", "pso-mpc")
    assert obs.shape == (4 * 12 * 150, 68) and act.shape == (4 * 12 * 150, 3)
    assert np.abs(act).max() <= 1.0 + 1e-6 and np.abs(act).mean() > 0.001
    import torch

    model = PPO("MlpPolicy", SwarmVecEnv(1), seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    busy = np.nonzero(np.abs(act).max(axis=1) > 0.05)[0][:3000]
    assert len(busy) > 500, "the expert must be doing something in these demonstrations"

    def mean_action():
        with torch.no_grad():
            return model.policy.get_distribution(torch.as_tensor(obs[busy])).distribution.mean.numpy()

    before = np.mean((mean_action() - act[busy]) ** 2)
    losses = train_bc.train_bc(model, obs, act, epochs=15, batch_size=1024, lr=1e-3, seed=0, progress=False)
    assert losses[-1] < losses[0] - 0.3, losses
    assert all(b <= a + 1e-3 for a, b in itertools.pairwise(losses)), losses
    after = np.mean((mean_action() - act[busy]) ** 2)
    assert after < 0.7 * before, (before, after)


def test_sidecar_names_training_worlds_and_evaluation_refuses_them(tmp_path):
    r = run(
        "train_ppo.py",
        "--timesteps",
        "2000",
        "--worlds",
        "2",
        "--n-steps",
        "32",
        "--batch-size",
        "256",
        "--seed",
        "3",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path),
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ppo.swarm.json").read_text())
    assert meta["training_seed"] == 3 and meta["train_world_seeds"] == [[30000, 30001]]
    ev = json.loads((tmp_path / "eval_ppo.json").read_text())
    assert ev["seeds"] == [1_000_000, 1_000_000], "the final evaluation runs on held-out seeds"
    from swarm_env import evaluate

    with pytest.raises(ValueError, match="training worlds"):
        evaluate.evaluate(f"sb3:{tmp_path / 'ppo.zip'}", "random", episodes=2, seed=30000, progress=False)


def test_mappo_and_residual_smoke(tmp_path):
    common = tiny_ppo()
    m = ["--critic", "state", "--reward", "obstacle_margin_m=4", "--eval-episodes", "1", "--out", str(tmp_path / "m")]
    r = run("train_ppo.py", *common, *m)
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "m" / "mappo.swarm.json").read_text())
    assert meta["obs"] == "local+state" and meta["local_obs_dim"] == 68
    assert meta["training_reward"] == {"obstacle_margin_m": 4.0}
    for bad, msg in (("nope=1", "FIELD=VALUE"), ("proximity=x", "not a number"), ("proximity", "FIELD=VALUE")):
        r = run("train_ppo.py", *common, "--reward", bad, "--out", str(tmp_path / "bad"))
        assert r.returncode != 0 and msg in r.stderr, (bad, r.stderr)
    r = run("train_ppo.py", *common, "--residual", "pso-mpc", "--eval-episodes", "1", "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "r" / "residual_ppo.swarm.json").read_text())
    from swarm_env.expert import expert_config

    assert meta["obs"] == "local+expert"
    pinned = json.loads(expert_config("pso-mpc").to_json())
    assert meta["residual"] == {"expert": "pso-mpc", "scale": 0.3, "expert_config": pinned}
    assert json.loads((tmp_path / "r" / "eval_residual_ppo.json").read_text())["episodes"] == 1


def test_dagger_smoke_and_validation_curve(tmp_path):
    r = run(
        "train_dagger.py",
        "--rounds",
        "3",
        "--round-steps",
        "40",
        "--val-steps",
        "40",
        "--worlds",
        "2",
        "--val-worlds",
        "1",
        "--fit-steps",
        "60",
        "--batch-size",
        "512",
        "--net",
        "64",
        "64",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path),
        "--no-progress",
        "--tensorboard",
        str(tmp_path / "tb"),
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    info = json.loads((tmp_path / "dagger_train.json").read_text())
    rounds = info["curve_rounds"]
    assert [c["round"] for c in rounds] == [0, 1, 2]
    assert rounds[0]["beta"] == 1.0 and rounds[1]["beta"] == 0.5 and rounds[2]["beta"] == pytest.approx(0.3)
    assert rounds[2]["samples"] == 3 * 40 * 24, "every visited state of every round is labelled and kept"
    assert all(c["val_loss"] > 0 for c in rounds)
    assert info["train_world_seeds"] == [[0, 2]], "training and validation worlds are both recorded"
    assert (tmp_path / "dagger.zip").exists() and (tmp_path / "dagger_curve.png").exists()
    assert any((tmp_path / "tb").rglob("events.*"))


def test_dagger_labels_follow_the_learners_trajectory():
    """The batched expert labels states the learner reached: with the learner flying, the
    states differ from the expert's own closed loop, and the labels are the expert's actions
    for exactly those states (equal to a fresh expert replaying the learner's trajectory)."""
    sys.path.insert(0, str(ROOT / "baselines"))
    import train_dagger

    from swarm_env import _core
    from swarm_env.config import make_config
    from swarm_env.expert import expert_config

    cfg, ex = make_config("random").to_json(), expert_config("pso-mpc").to_json()
    b = _core.BatchEnv(cfg, [5, 6])
    bex = _core.BatchExpert(ex, b)
    data = train_dagger.Dataset(b.obs_dim, capacity=10)
    learner = lambda obs: np.full((len(obs), 3), 0.05, np.float32)  # noqa: E731  a poor learner: drifts
    _ended, *_ = train_dagger.rollout(b, bex, learner, 60, 0.0, np.random.default_rng(0), data)
    assert data.n == 60 * 24  # (world 1 may end; world 0 is replayed below)
    # Replay: a single env of world 0 driven by the same learner, with its own expert labelling.
    env = _core.CoreEnv(cfg, 5)
    env.reset(5)
    solo = _core.Expert(ex, env)
    own = _core.CoreEnv(cfg, 5)  # the expert's own closed loop from the same start, for contrast
    own.reset(5)
    own_ex = _core.Expert(ex, own)
    for k in range(60):
        np.testing.assert_array_equal(env.observations(), data.obs[k * 24 : k * 24 + 12])
        own.step(own_ex.act(own))
        np.testing.assert_allclose(solo.act(env), data.act[k * 24 : k * 24 + 12], atol=1e-6)
        env.step(np.full((12, 3), 0.05, np.float32))
    assert np.abs(own.observations()[:, :3] - env.observations()[:, :3]).max() > 0.05, "the learner's states differ"


def test_conflict_shaping_potential_by_value_and_telescoping():
    """Φ by closed form for one slot, and over a real rollout the shaping terms telescope:
    Σ γᵏ F_k = γᵀ Φ(o_T) − Φ(o_0) per row while no episode ends (γ = 1 here)."""
    sys.path.insert(0, str(ROOT / "baselines"))
    from shaping import ConflictShaping, conflict_potential

    from swarm_env.config import make_config
    from swarm_env.vector import SwarmVecEnv

    prefix, per = 7 + 3 + 28, 14
    row = np.zeros((1, prefix + per * 3), np.float32)
    slot = row[0, prefix + per : prefix + 2 * per]  # the second slot
    slot[9] = 1.0  # visible
    slot[10] = 2.0 / 5.0  # t* = 2 s
    slot[11:14] = np.array([1.2, -1.6, 0.0]) / 10.0  # miss 2 m
    want = -3.0 * (1 - 2.0 / 4.0) ** 2 * (1 - 2.0 / 5.0)
    assert conflict_potential(row, prefix, 3, 3.0, 4.0)[0] == pytest.approx(want, rel=1e-6)
    slot[9] = 0.0  # invisible: no potential
    assert conflict_potential(row, prefix, 3, 3.0, 4.0)[0] == 0.0

    import dataclasses

    cfg = make_config("random")
    cfg = dataclasses.replace(cfg, observation=dataclasses.replace(cfg.observation, conflict_features=True))
    raw, plain = SwarmVecEnv(2, scenario=cfg, seed=7), SwarmVecEnv(2, scenario=cfg, seed=7)
    env = ConflictShaping(raw, prefix, 3, weight=5.0, d0_m=6.0, gamma=1.0)
    obs0 = env.reset()
    plain.reset()
    total = np.zeros(env.num_envs)
    rng = np.random.default_rng(0)
    moved = False
    for _ in range(60):
        a = rng.uniform(-0.3, 0.3, (env.num_envs, 3)).astype(np.float32)
        obs, r, done, _ = env.step(a)
        _, r_plain, done_plain, _ = plain.step(a)
        assert not done.any() and not done_plain.any()
        total += r - r_plain
        moved |= bool(np.any(r != r_plain))
    assert moved, "the rollout must come near an obstacle for the shaping to act"
    phi = lambda o: conflict_potential(o, prefix, 3, 5.0, 6.0)  # noqa: E731
    np.testing.assert_allclose(total, phi(obs) - phi(obs0), atol=1e-3)


def test_ppo_shaping_and_checkpoint_flags(tmp_path):
    common = tiny_ppo()
    r = run("train_ppo.py", *common, "--shaping-weight", "5", "--eval-episodes", "0", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "--shaping-weight needs --conflict-features" in r.stderr
    out = tmp_path / "s"
    r = run(
        "train_ppo.py",
        *common,
        "--conflict-features",
        "--shaping-weight",
        "5",
        "--log-std-init",
        "-1",
        "--activation",
        "relu",
        "--checkpoint-every",
        "768",
        "--eval-episodes",
        "0",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((out / "ppo.swarm.json").read_text())
    assert meta["shaping"] == {"kind": "conflict potential", "weight": 5.0, "d0_m": 4.0}
    assert meta["log_std_init"] == -1.0
    assert {p.name for p in (out / "checkpoints").glob("*.zip")} == {"model_768_steps.zip", "model_1536_steps.zip"}
    from stable_baselines3 import PPO

    policy = PPO.load(out / "ppo.zip", device="cpu").policy
    assert float(policy.log_std.detach().mean()) < -0.5
    assert meta["activation"] == "relu"
    speed = meta["throughput"]
    assert speed["agent_steps"] == 1536 and speed["rollout_s"] > 0 and speed["update_s"] > 0
    assert 1536 / speed["agent_steps_per_s"] == pytest.approx(speed["rollout_s"] + speed["update_s"], abs=2e-3)
    assert speed["torch_threads"] >= 1
    kinds = {type(m).__name__ for m in policy.mlp_extractor.modules()}
    assert "ReLU" in kinds and "Tanh" not in kinds, kinds


def test_curriculum_stages_parse_obstacle_overrides_only_where_given():
    """A reward-only stage needs no obstacle generator (the paper preset has fixed obstacles);
    obstacle items need random obstacles and integer counts."""
    import argparse

    sys.path.insert(0, str(ROOT / "baselines"))
    import common

    def stages(preset, *items):
        return common.curriculum_stages(argparse.Namespace(scenario=preset, curriculum=list(items), reward=[]), 1000)

    assert stages("paper", "100:proximity=2") == [
        {"timesteps": 100, "reward": {"proximity": 2.0}, "obstacles": {}},
        {"timesteps": 900, "reward": {}, "obstacles": {}},
    ]
    assert stages("hard", "100:obstacles.count=1:2,obstacles.accel_sigma_mps2=0.2")[0]["obstacles"] == {
        "count": (1, 2),
        "accel_sigma_mps2": 0.2,
    }
    for preset, item, msg in [
        ("paper", "100:obstacles.count=1:1", "needs a preset with random obstacles"),
        ("random", "100:obstacles.count=1.5:2", "expected V:V"),
    ]:
        with pytest.raises(SystemExit, match=msg):
            stages(preset, item)


def test_staged_linear_lr_decays_once_over_the_whole_run():
    """A stage continuing from `start` agent-steps gets SB3's progress 1 − n/(start + length)
    and answers the whole run's linear decay lr·(1 − n/total)."""
    sys.path.insert(0, str(ROOT / "baselines"))
    import common

    total, lr = 1000, 3e-4
    first = common.staged_linear_lr(lr, 0, 400, total)
    second = common.staged_linear_lr(lr, 400, 600, total)
    for n in (0, 100, 400):
        assert first(1 - n / 400) == pytest.approx(lr * (1 - n / total))
    for n in (400, 700, 1000):
        assert second(1 - n / 1000) == pytest.approx(lr * (1 - n / total))
    assert second(0.0) == 0.0 and common.staged_linear_lr(lr, 900, 200, total)(0.0) == 0.0  # overshoot: 0


def test_throughput_callback_splits_rollouts_from_updates_and_leaves_out_the_screen(monkeypatch):
    sys.path.insert(0, str(ROOT / "baselines"))
    import common

    clock = iter([0.0, 2.0, 10.0, 11.0, 15.0])  # start, end, start, end, training end
    monkeypatch.setattr(common.time, "perf_counter", lambda: next(clock))
    screen = [0.0]
    cb = common.throughput_callback(lambda: screen[0])
    cb._on_rollout_start()
    cb._on_rollout_end()
    screen[0] = 5.0  # the screen evaluates between the update and the next rollout
    cb._on_rollout_start()
    cb._on_rollout_end()
    cb._on_training_end()
    # rollouts: 2 + 1 s; updates: (10 − 2 − 5) + (15 − 11) s.
    summary = cb.summary(100)
    assert summary.pop("torch_threads") >= 1
    assert summary == {"agent_steps": 100, "rollout_s": 3.0, "update_s": 7.0, "agent_steps_per_s": 10.0}


def test_ppo_trains_and_evaluates_on_hard(tmp_path):
    """--scenario hard: 5 obstacle slots in training, and the final evaluation flies `hard`."""
    common = tiny_ppo()
    r = run("train_ppo.py", *common, "--scenario", "hard", "--eval-episodes", "1", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ppo.swarm.json").read_text())
    assert meta["scenario"] == "hard" and meta["local_obs_dim"] == 7 + 3 + 7 * 4 + 10 * 5
    assert json.loads((tmp_path / "eval_ppo.json").read_text())["episodes"] == 1


def test_ppo_on_the_quadrotor_at_body_rates_records_and_applies_the_action_level(tmp_path):
    """--scenario quadrotor --action-level body_rates_thrust: 4 action entries, the level in the
    sidecar, the final evaluation on `quadrotor` at that level; a point-mass scenario refuses
    the model (and the flag) with a message naming the level."""
    import stable_baselines3

    from swarm_env.evaluate import evaluate

    common = tiny_ppo()
    r = run(
        "train_ppo.py",
        *common,
        "--scenario",
        "quadrotor",
        "--action-level",
        "body_rates_thrust",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ppo.swarm.json").read_text())
    assert meta["scenario"] == "quadrotor"
    assert meta["dynamics"] == {"model": "quadrotor", "action": "body_rates_thrust"}
    model = stable_baselines3.PPO.load(tmp_path / "ppo.zip", device="cpu")
    assert model.action_space.shape == (4,)
    assert json.loads((tmp_path / "eval_ppo.json").read_text())["episodes"] == 1
    rows = evaluate(f"sb3:{tmp_path / 'ppo.zip'}", "quadrotor", episodes=1, seed=1_000_000, progress=False)
    assert len(rows) == 1 and np.isfinite(rows[0]["formation_rms_m"])
    with pytest.raises(ValueError, match=r"body_rates_thrust.*needs the quadrotor"):
        evaluate(f"sb3:{tmp_path / 'ppo.zip'}", "random", episodes=1, seed=1_000_000, progress=False)
    r = run(
        "train_ppo.py", *common, "--action-level", "motor_speeds", "--eval-episodes", "0", "--out", str(tmp_path / "x")
    )
    assert r.returncode != 0 and "needs the quadrotor" in r.stderr


def test_ppo_frame_stack_trains_and_evaluation_stacks_as_vecframestack(tmp_path):
    """--frame-stack 3: the network reads 3 × 68 entries; the sidecar records it; evaluation
    feeds each drone's last 3 observations, oldest first, zeros before the first — the same
    input SB3's VecFrameStack gives in training (checked action for action on one world)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecFrameStack

    import swarm_env
    from swarm_env.evaluate import evaluate
    from swarm_env.integrations.sb3 import SB3Policy
    from swarm_env.vector import SwarmVecEnv

    common = tiny_ppo()
    r = run("train_ppo.py", *common, "--frame-stack", "3", "--eval-episodes", "1", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ppo.swarm.json").read_text())
    assert meta["observation"]["frame_stack"] == 3 and meta["local_obs_dim"] == 68
    model = PPO.load(tmp_path / "ppo.zip", device="cpu")
    assert model.observation_space.shape == (3 * 68,)
    assert json.loads((tmp_path / "eval_ppo.json").read_text())["episodes"] == 1

    runner = SB3Policy(tmp_path / "ppo.zip")
    env = swarm_env.parallel_env("random")
    env.reset(seed=1_000_000)
    decide = runner.start(env.core)
    venv = VecFrameStack(SwarmVecEnv(1, scenario="random", seed=1_000_000), 3)
    venv.seed(1_000_000)
    stacked = venv.reset()
    for _ in range(6):
        obs = env.core.observations()
        ours = decide(obs)
        theirs, _ = model.predict(stacked, deterministic=True)
        np.testing.assert_allclose(ours, theirs, atol=1e-5)
        env.step({a: ours[i] for i, a in enumerate(env.possible_agents) if a in env.agents})
        stacked, _, dones, _ = venv.step(theirs)
        assert not dones.any()
    rows = evaluate(f"sb3:{tmp_path / 'ppo.zip'}", "random", episodes=1, seed=1_000_000, progress=False)
    assert len(rows) == 1 and np.isfinite(rows[0]["formation_rms_m"])
    r = run("train_ppo.py", *common, "--frame-stack", "2", "--critic", "state", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "--frame-stack needs" in r.stderr


def test_ppo_curriculum_trains_in_stages_on_fresh_worlds(tmp_path):
    """--curriculum STEPS:FIELD=VALUE: the stages in order, each on its reward and its own
    block of the training seed's worlds (all in the sidecar); bad stages are refused."""
    common = tiny_ppo(3000)
    r = run(
        "train_ppo.py",
        *common,
        "--seed",
        "3",
        "--reward",
        "obstacle_margin_m=3",
        "--curriculum",
        "1000:obstacle_margin_m=4,proximity=2,obstacles.count=1:1,obstacles.speed_mps=3:6",
        "--lr-schedule",
        "linear",
        "--eval-episodes",
        "0",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ppo.swarm.json").read_text())
    stages = meta["curriculum"]
    assert [s["reward"] for s in stages] == [{"obstacle_margin_m": 4.0, "proximity": 2.0}, {"obstacle_margin_m": 3.0}]
    assert [s["obstacles"] for s in stages] == [{"count": [1, 1], "speed_mps": [3.0, 6.0]}, {}]
    assert meta["lr_schedule"] == "linear"
    # One decay over the whole run: SB3 starts the last stage's learn() call at progress
    # 1 − 1536/(1536 + 2000); the rate there is the run's at 1,536 of 3,000 agent-steps, not the
    # 3e-4·progress a decay of its own would give.
    from stable_baselines3 import PPO

    schedule = PPO.load(tmp_path / "ppo.zip", device="cpu").lr_schedule
    assert schedule(1 - 1536 / 3536) == pytest.approx(3e-4 * (1 - 1536 / 3000))
    assert schedule(0.0) == 0.0
    assert [s["timesteps"] for s in stages] == [1000, 2000]
    # Whole rollouts of 2 worlds × 12 drones × 32 steps = 768 agent-steps.
    assert [s["agent_steps"] for s in stages] == [1536, 2304]
    # The reward normaliser's running return statistics carry over into the second stage (one
    # sample per row and step of the first: 1,536), not restarted at SB3's epsilon count.
    assert stages[0]["return_stats_count_at_start"] < 1.0
    assert stages[1]["return_stats_count_at_start"] == pytest.approx(1536, abs=1)
    assert meta["train_world_seeds"] == [[30000, 30003]] and meta["training_reward"] == {"obstacle_margin_m": 3.0}
    for bad, msg in [
        ("3000:obstacle_margin_m=4", "not fewer than --timesteps"),
        ("x:proximity=1", "STEPS > 0"),
        ("1000:obstacles.count=2", "obstacles.count: expected V:V"),
        ("1000:obstacles.colour=1", "obstacles.FIELD=VALUE with FIELD in"),
        ("1000:obstacles.count=3:1", "--curriculum obstacles"),
    ]:
        r = run("train_ppo.py", *common, "--curriculum", bad, "--out", str(tmp_path / "x"))
        assert r.returncode != 0 and msg in r.stderr, r.stderr


def test_ppo_selects_its_model_on_validation_scenarios(tmp_path):
    """--select-every: each save is evaluated on the validation scenarios (never the held-out
    ones), the one with the lowest collision rate (then formation RMS) is the run's model, and
    the sidecar records the rule, the seeds and every point; --lr-schedule linear decays to 0."""
    from stable_baselines3 import PPO

    common = tiny_ppo(3000)
    args = ["--lr-schedule", "linear", "--select-every", "1500", "--select-episodes", "2", "--eval-episodes", "0"]
    r = run("train_ppo.py", *common, *args, "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    sel = json.loads((tmp_path / "ppo.swarm.json").read_text())["selection"]
    assert sel["validation_seeds"] == [2_000_000, 2_000_001]
    steps = [p[0] for p in sel["points"]]
    assert steps == [1536, 3072]  # after each whole rollout of 768 agent-steps past 1500, and at the end
    best = min(sel["points"], key=lambda p: (p[1], p[2]))
    assert sel["chosen_agent_steps"] == best[0]
    chosen = PPO.load(tmp_path / "validation" / f"model_{best[0]}_steps.zip", device="cpu")
    saved = PPO.load(tmp_path / "ppo.zip", device="cpu")
    for a, b in zip(chosen.policy.parameters(), saved.policy.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())
    assert saved.lr_schedule(0.25) == pytest.approx(0.25 * 3e-4)
    r = run("train_ppo.py", *common, "--select-every", "1500", "--select-seed", "1000000", "--out", str(tmp_path / "x"))
    assert r.returncode != 0 and "validation seed" in r.stderr


def test_ppo_final_selection_reranks_the_best_saves_on_fresh_validation_scenarios(tmp_path):
    """--select-final-top K: the K best saves of the screen are evaluated again on the
    validation seeds right after the screen's, and the best there is the run's model;
    baselines/select_final.py applies the same stage to a finished run and evaluates the
    chosen save once on the held-out seeds."""
    from stable_baselines3 import PPO

    common = tiny_ppo(3000)
    screen = ["--select-every", "700", "--select-episodes", "2", "--eval-episodes", "0"]
    final = ["--select-final-top", "2", "--select-final-episodes", "3"]
    r = run("train_ppo.py", *common, *screen, *final, "--out", str(tmp_path), timeout=240)
    assert r.returncode == 0, r.stderr
    sel = json.loads((tmp_path / "ppo.swarm.json").read_text())["selection"]
    assert [p[0] for p in sel["points"]] == [768, 1536, 2304, 3072]
    top2 = [p[0] for p in sorted(sel["points"], key=lambda p: (p[1], p[2], p[0]))[:2]]
    fin = sel["final"]
    assert fin["validation_seeds"] == [2_000_002, 2_000_004]  # disjoint from the screen's 2,000,000–2,000,001
    assert [p[0] for p in fin["points"]] == top2
    for _, collisions, rate, _ in fin["points"]:
        assert collisions == round(rate * 3) and 0 <= collisions <= 3
    best = min(fin["points"], key=lambda p: (p[2], p[3], p[0]))
    assert sel["chosen_agent_steps"] == fin["chosen_agent_steps"] == best[0]
    chosen = PPO.load(tmp_path / "validation" / f"model_{best[0]}_steps.zip", device="cpu")
    saved = PPO.load(tmp_path / "ppo.zip", device="cpu")
    for a, b in zip(chosen.policy.parameters(), saved.policy.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())

    # the same stage on the finished run, one candidate: the screen's best, then held out once
    args = ["--run", str(tmp_path), "--from", "ppo", "--name", "again", "--top", "1", "--episodes", "2"]
    r = run("select_final.py", *args, "--eval-episodes", "2", "--no-progress", timeout=240)
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "again.swarm.json").read_text())
    assert meta["selection"]["final"]["points"][0][0] == top2[0] == meta["selection"]["chosen_agent_steps"]
    assert meta["selection"]["final"]["validation_seeds"] == [2_000_002, 2_000_003]
    assert meta["selection_command"].startswith("python3 baselines/select_final.py --run")
    assert (tmp_path / "validation" / f"model_{top2[0]}_steps.zip").read_bytes() == (
        tmp_path / "again.zip"
    ).read_bytes()
    held = json.loads((tmp_path / "eval_again.json").read_text())
    assert held["episodes"] == 2 and held["seeds"][0] == 1_000_000
    for bad, msg in [(["--name", "ppo"], "must differ"), (["--top", "0"], "≥ 1")]:
        r = run("select_final.py", "--run", str(tmp_path), "--from", "ppo", "--name", "x", *bad)
        assert r.returncode != 0 and msg in r.stderr, r.stderr
    r = run("train_ppo.py", *common, "--select-final-top", "2", "--out", str(tmp_path / "y"))
    assert r.returncode != 0 and "--select-every" in r.stderr
    r = run("select_final.py", "--help")
    assert r.returncode == 0 and "--top" in r.stdout and "fresh" in r.stdout


def test_privileged_teacher_distils_into_a_student_on_the_drones_own_observation(tmp_path):
    """train_ppo.py --privileged: the actor reads [observation, global state] (sidecar
    "local+state"); train_dagger.py --teacher labels every visited state with that teacher's
    deterministic action on exactly that input, and the student reads the observation alone."""
    teacher = tmp_path / "t" / "ppo_privileged.zip"
    r = run("train_ppo.py", *tiny_ppo(), "--privileged", "--eval-episodes", "1", "--out", str(tmp_path / "t"))
    assert r.returncode == 0, r.stderr
    meta = json.loads(teacher.with_name("ppo_privileged.swarm.json").read_text())
    assert meta["obs"] == "local+state" and meta["privileged"] is True and meta["local_obs_dim"] == 68
    r = run("train_ppo.py", *tiny_ppo(), "--privileged", "--critic", "state", "--out", str(tmp_path / "bad"))
    assert r.returncode != 0 and "--privileged" in r.stderr

    sys.path.insert(0, str(ROOT / "baselines"))
    import train_dagger
    from stable_baselines3 import PPO

    from swarm_env import _core
    from swarm_env.config import make_config

    b = _core.BatchEnv(make_config("random").to_json(), [7, 8])
    args = type("Args", (), {"scenario": "random", "conflict_features": False})()
    labels = train_dagger.TeacherLabels(str(teacher), b, args)
    model = PPO.load(teacher, device="cpu")
    for _ in range(3):
        x = np.concatenate([b.observations(), np.repeat(b.states(), b.n_drones, axis=0)], axis=1)
        want, _ = model.predict(x, deterministic=True)
        np.testing.assert_allclose(labels.act(b), want, atol=1e-5)
        b.step(np.ascontiguousarray(want, dtype=np.float32))
    args.conflict_features = True
    with pytest.raises(ValueError, match="conflict_features"):
        train_dagger.TeacherLabels(str(teacher), b, args)

    out = tmp_path / "s"
    r = run(
        "train_dagger.py",
        *("--teacher", str(teacher), "--rounds", "2", "--round-steps", "30", "--val-steps", "30", "--worlds", "2"),
        *("--val-worlds", "1", "--fit-steps", "40", "--batch-size", "256", "--net", "32", "32", "--activation", "relu"),
        *("--seed", "3", "--eval-episodes", "1", "--out", str(out), "--no-progress"),
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    student = json.loads((out / "dagger.swarm.json").read_text())
    assert student["obs"] == "local" and student["expert"] is None and student["activation"] == "relu"
    assert student["teacher"]["obs"] == "local+state" and student["teacher"]["path"] == str(teacher)
    # Its own worlds (seed 3: 2 training + 1 validation) and the teacher's (seed 0) are all training worlds.
    assert student["train_world_seeds"] == [[0, 1], [30000, 30002]]
    assert PPO.load(out / "dagger.zip", device="cpu").observation_space.shape == (68,)
    r = run("train_dagger.py", "--teacher", str(teacher), "--conflict-features", "--out", str(tmp_path / "x"))
    assert r.returncode != 0 and "conflict_features" in r.stderr
    r = run("train_dagger.py", "--teacher", str(teacher), "--expert", "pso-mpc", "--out", str(tmp_path / "x"))
    assert r.returncode != 0 and "give one" in r.stderr
    r = run(
        "train_dagger.py",
        "--teacher",
        str(teacher),
        "--scenario",
        "quadrotor",
        "--action-level",
        "body_rates_thrust",
        "--out",
        str(tmp_path / "x"),
    )
    assert r.returncode != 0 and "scenario" in r.stderr
