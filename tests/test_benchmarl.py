"""The BenchMARL task: MAPPO, IPPO and MASAC run on the presets through the native TorchRL env,
their losses averaged over the drones that acted (the mask)."""

import tempfile

import pytest
from _support import require

torch = require("torch")
require("benchmarl")

from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402

from swarm_env.integrations.benchmarl import SwarmTask, _masked_mean, masked  # noqa: E402


def _config(worlds=4):
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    frames = worlds * 160
    cfg.max_n_frames = 3 * frames
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = frames
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = worlds
    cfg.on_policy_n_minibatch_iters = 1
    cfg.on_policy_minibatch_size = frames // 2
    cfg.off_policy_n_optimizer_steps = 4
    cfg.off_policy_train_batch_size = 256
    cfg.off_policy_init_random_frames = 0
    cfg.evaluation = False
    cfg.loggers = []
    cfg.create_json = False
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    cfg.save_folder = tempfile.mkdtemp()
    return cfg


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
