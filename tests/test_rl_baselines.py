"""The training scripts in baselines/: --help, tiny smoke runs, BC on expert data."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _support import require

require("stable_baselines3")
require("torch")

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ["train_ppo.py", "train_sac.py", "train_bc.py"]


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
        "--timesteps",
        "3000",
        "--worlds",
        "2",
        "--n-steps",
        "32",
        "--batch-size",
        "256",
        "--init-from",
        str(bc / "bc.zip"),
        "--eval-episodes",
        "2",
        "--out",
        str(ppo),
        "--no-progress",
        "--tensorboard",
        str(tmp_path / "tb"),
    )
    assert r.returncode == 0, r.stderr
    check_model(ppo / "bc_ppo.zip", "PPO")
    check_png(ppo / "bc_ppo_curve.png")
    assert any((tmp_path / "tb").iterdir()), "TensorBoard logs written"

    from swarm_env import cli

    assert (
        cli.main(
            ["evaluate", "--policy", f"sb3:{ppo / 'bc_ppo.zip'}", "--episodes", "2", "--out", str(tmp_path), "--quiet"]
        )
        == 0
    )
    summary = json.loads((tmp_path / "eval_bc_ppo_random_2ep_seed0.json").read_text())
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

    obs, act = train_bc.collect(4, 150, "random", 0, "pso-mpc")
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
    assert all(b <= a + 1e-3 for a, b in zip(losses, losses[1:])), losses
    after = np.mean((mean_action() - act[busy]) ** 2)
    assert after < 0.7 * before, (before, after)
