"""The BenchMARL task: MAPPO, IPPO and MASAC run on the presets through the native TorchRL env,
their losses averaged over the drones that acted (the mask)."""

from pathlib import Path

import numpy as np
import pytest
from _support import require

torch = require("torch")
require("benchmarl")

from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig  # noqa: E402
from benchmarl.experiment import Experiment  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402

from swarm_env.integrations.benchmarl import SwarmTask, _masked_mean, masked  # noqa: E402


def _train_script():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "train_benchmarl", Path(__file__).resolve().parents[1] / "baselines" / "train_benchmarl.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _config(worlds=4):
    """Three collections of ``worlds`` episodes, with the training script's CPU sizing."""
    return _train_script().experiment_config(
        worlds, 3, minibatch_iters=1, minibatches=2, optimizer_steps=4, train_batch=256
    )


@pytest.mark.parametrize("algorithm", [MappoConfig, IppoConfig, MasacConfig], ids=["MAPPO", "IPPO", "MASAC"])
def test_benchmarl_algorithms_train_on_the_task_with_masked_losses(algorithm):
    mlp = MlpConfig.get_from_yaml()
    experiment = Experiment(
        task=SwarmTask.RANDOM.get_from_yaml(),
        algorithm_config=masked(algorithm.get_from_yaml()),
        model_config=mlp,
        critic_model_config=mlp,
        seed=0,
        config=_config(),
    )
    experiment.run()
    assert experiment.total_frames == 3 * 4 * 160
    loss = experiment.algorithm.get_loss_and_updater("agents")[0]
    assert type(loss).__name__.startswith("Masked")
    assert all(torch.isfinite(p).all() for p in loss.parameters())


def test_task_specs_and_yaml():
    task = SwarmTask.HARD.get_from_yaml()
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=3, device="cpu")()
    assert task.group_map(env) == {"agents": [f"drone_{i}" for i in range(12)]}
    assert task.max_steps(env) == env.config.episode_steps
    assert set(task.observation_spec(env)["agents"].keys()) == {"observation"}
    assert task.state_spec(env)["state"].shape == (env._batch.state_dim,)
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def test_masked_mean_ignores_the_rows_of_drones_that_sat_out():
    v = torch.tensor([[1.0, 2.0, 1000.0], [3.0, -500.0, 4.0]])
    mask = torch.tensor([[True, True, False], [True, False, True]])
    assert _masked_mean(v, mask).item() == pytest.approx((1 + 2 + 3 + 4) / 4)
    assert _masked_mean(v[..., None], mask).item() == pytest.approx(2.5)  # a trailing singleton
    assert _masked_mean(torch.ones(5, 2), mask) is None  # misaligned shapes are refused


def test_training_script_saves_a_policy_that_evaluate_flies(tmp_path):
    """baselines/train_benchmarl.py end to end at a tiny budget: the saved policy and its
    sidecar fly as ``benchmarl:PATH`` in ``evaluate`` (deterministic: the same episode twice),
    and an evaluation on its training worlds is refused by the protocol."""
    import json

    from swarm_env.evaluate import evaluate

    mod = _train_script()
    args = ["--algorithm", "ippo", "--seed", "1", "--agent-steps", "15360", "--worlds", "4"]
    assert mod.main([*args, "--eval-episodes", "2", "--out", str(tmp_path)]) == 0
    run = tmp_path / "benchmarl_ippo_s1"
    meta = json.loads((run / "benchmarl_ippo_s1.swarm.json").read_text())
    assert (
        meta["train_world_seeds"] == [[10_000, 10_003]] and meta["local_obs_dim"] == 80
    )  # 68 + the conflict features (4 per obstacle slot)
    summary = json.loads((run / "eval_benchmarl_ippo_s1.json").read_text())
    assert summary["episodes"] == 2 and summary["seeds"] == [1_000_000, 1_000_001]
    policy = f"benchmarl:{run / 'benchmarl_ippo_s1.pt'}"
    a = evaluate(policy, "random", episodes=1, seed=1_000_005, progress=False)
    b = evaluate(policy, "random", episodes=1, seed=1_000_005, progress=False)
    assert a[0]["formation_rms_m"] == b[0]["formation_rms_m"] and a[0]["collisions"] == b[0]["collisions"]
    with pytest.raises(ValueError, match="train"):
        evaluate(policy, "random", episodes=1, seed=10_002, progress=False)


BENCHMARL_MODELS = sorted((Path(__file__).resolve().parents[1] / "models").glob("benchmarl_*.pt"))


@pytest.mark.parametrize("model", BENCHMARL_MODELS, ids=[m.stem for m in BENCHMARL_MODELS])
def test_committed_benchmarl_policies_reproduce_their_evaluation(model):
    """Each committed BenchMARL policy (≤ 5 MB, sidecar with training worlds below the held-out
    seeds) re-flies the first episodes of its committed held-out evaluation."""
    import csv
    import json

    from swarm_env.evaluate import evaluate

    assert model.stat().st_size <= 5 * 2**20
    meta = json.loads(model.with_name(model.stem + ".swarm.json").read_text())
    assert all(hi < 1_000_000 for _, hi in meta["train_world_seeds"])
    root = model.parents[1] / "docs" / "results" / "learned" / model.stem
    rows = list(csv.DictReader((root / f"eval_{model.stem}.csv").open()))
    assert len(rows) == 100 and int(rows[0]["seed"]) == 1_000_000
    got = evaluate(f"benchmarl:{model}", "random", episodes=2, seed=1_000_000, progress=False)
    for want, have in zip(rows[:2], got, strict=True):
        assert int(want["collisions"]) == have["collisions"]
        assert int(want["survivors"]) == have["survivors"]
        assert float(want["formation_rms_m"]) == pytest.approx(have["formation_rms_m"], rel=1e-3, abs=1e-3)


@pytest.mark.parametrize("model", BENCHMARL_MODELS, ids=[m.stem for m in BENCHMARL_MODELS])
def test_numpy_actor_gives_the_torchrl_modules_deterministic_action(model):
    """The numpy actor of a committed BenchMARL policy (what ``benchmarl:`` evaluation flies)
    against the TorchRL module it replaces, the reference: the same actions to float32
    rounding on random observations and along an episode flown by the reference."""
    import swarm_env
    from swarm_env.integrations.benchmarl_policy import BenchmarlPolicy

    fast = BenchmarlPolicy(model)
    ref = BenchmarlPolicy(model, numpy_actor=False)
    assert fast.actor is not None and ref.actor is None
    env = swarm_env.parallel_env(ref.scenario(swarm_env.make_config("random")))
    env.reset(seed=1_000_000)
    f, r = fast.start(env.core), ref.start(env.core)
    x = np.random.default_rng(0).uniform(-1, 1, (12, env.core.obs_dim)).astype(np.float32)
    np.testing.assert_allclose(f(x), r(x), atol=2e-6)
    for _ in range(40):
        obs = env.core.observations()
        want = r(obs)
        np.testing.assert_allclose(f(obs), want, atol=2e-6)
        env.step({a: want[i] for i, a in enumerate(env.possible_agents) if a in env.agents})
