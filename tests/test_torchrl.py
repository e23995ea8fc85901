"""The native TorchRL env: TorchRL's own checker, equality with the ParallelEnv, crashed drones
masked while the others fly on, partial resets, seeding, a collector and TorchRL's MAPPO loop."""

import numpy as np
import pytest
from _support import require

torch = require("torch")
require("torchrl")

from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env.integrations.torchrl import SwarmTorchEnv  # noqa: E402


@pytest.mark.parametrize(
    ("scenario", "worlds"), [("paper", 2), ("random", 4), ("hard", 3), ("quadrotor", 2), ("field", 2), ("large", 1)]
)
def test_check_env_specs_on_every_preset(scenario, worlds):
    env = SwarmTorchEnv(scenario, num_worlds=worlds, seed=5)
    check_env_specs(env, seed=5)
    n = env.n_drones
    assert env.batch_size == torch.Size([worlds])
    assert env.observation_spec["agents", "observation"].shape[:2] == (worlds, n)
    assert env.action_spec["agents", "action"].shape == (worlds, n, env._batch.action_dim)
    assert env.full_done_spec["agents", "terminated"].shape == (worlds, n, 1)


def _collector_class():
    import torchrl.collectors as c

    return getattr(c, "Collector", None) or c.SyncDataCollector  # renamed in torchrl 0.11


def _act(rng, worlds, n, a_dim):
    return rng.uniform(-1.0, 1.0, (worlds, n, a_dim)).astype(np.float32)


def test_rollout_equals_parallel_envs_and_crashed_drones_sit_out():
    """World e of seed s flies exactly the episodes of a ParallelEnv reset with s + e (and
    without a seed after each end); a crashed drone is masked, zero and 0-reward until the
    world's episode ends, while the others fly on."""
    worlds, seed = 3, 11
    env = SwarmTorchEnv("random", num_worlds=worlds, seed=seed)
    par = [swarm_env.parallel_env("random") for _ in range(worlds)]
    pobs = [p.reset(seed=seed + e)[0] for e, p in enumerate(par)]
    td = env.reset()
    n, rng = env.n_drones, np.random.default_rng(0)
    names = par[0].possible_agents
    flew_on = ends = 0
    for _ in range(500):
        for e in range(worlds):
            for i, a in enumerate(names):
                if a in pobs[e]:
                    assert td["agents", "mask"][e, i]
                    np.testing.assert_array_equal(td["agents", "observation"][e, i].numpy(), pobs[e][a])
                else:
                    assert not td["agents", "mask"][e, i]
        acts = _act(rng, worlds, n, 3)
        td.set(("agents", "action"), torch.from_numpy(acts))
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        for e, p in enumerate(par):
            live = list(p.agents)
            o, r, t, u, _ = p.step({a: acts[e, names.index(a)] for a in live})
            for i, a in enumerate(names):
                if a in o:
                    np.testing.assert_array_equal(nxt["agents", "observation"][e, i].numpy(), o[a])
                    assert nxt["agents", "reward"][e, i, 0].item() == np.float32(r[a])
                    assert bool(nxt["agents", "terminated"][e, i, 0]) == t[a]
                    assert bool(nxt["agents", "truncated"][e, i, 0]) == u[a]
                else:  # sat out: zero observation and reward, never done again
                    assert not nxt["agents", "mask"][e, i]
                    assert not nxt["agents", "observation"][e, i].any()
                    assert nxt["agents", "reward"][e, i, 0].item() == 0.0
                    assert not nxt["agents", "done"][e, i, 0]
            assert bool(nxt["done"][e, 0]) == (not p.agents)
            if p.agents and len(p.agents) < n:
                flew_on += 1
            if not p.agents:
                ends += 1
                assert bool(nxt["truncated"][e, 0]) == any(u.values())
                assert bool(nxt["terminated"][e, 0]) == (not any(u.values()))
                pobs[e] = p.reset()[0]
            else:
                pobs[e] = {a: o[a] for a in p.agents}
    assert ends >= 3 and flew_on > 0, (ends, flew_on)


def test_partial_reset_of_a_running_world_and_seeding():
    env = SwarmTorchEnv("random", num_worlds=3, seed=0)
    env.set_seed(100)
    td = env.reset()
    again = SwarmTorchEnv("random", num_worlds=3, seed=100).reset()
    assert (td["agents", "observation"] == again["agents", "observation"]).all()
    for _ in range(5):
        td = env.rand_step(td)
        td = env.step_mdp(td) if hasattr(env, "step_mdp") else td["next"]
    before = td["agents", "observation"].clone()
    reset = TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3])
    td.update(reset)
    td = env.reset(td)
    assert (td["agents", "observation"][0] == before[0]).all() and (td["agents", "observation"][2] == before[2]).all()
    fresh = swarm_env.parallel_env("random")
    fresh.reset(seed=101)
    second = fresh.reset()[0]  # the world's sequence continues: its second episode
    np.testing.assert_array_equal(td["agents", "observation"][1].numpy(), np.stack(list(second.values())))


def test_a_collector_runs_and_bad_input_is_a_clear_error():
    env = SwarmTorchEnv("random", num_worlds=4, seed=0)
    collector = _collector_class()(env, None, frames_per_batch=4 * 50, total_frames=4 * 200)
    batches = list(collector)
    assert len(batches) == 4 and batches[0].batch_size == torch.Size([4, 50])
    collector.shutdown()
    with pytest.raises(ValueError, match="num_worlds"):
        SwarmTorchEnv("random", num_worlds=0)
    with pytest.raises(ValueError, match="seed"):
        SwarmTorchEnv("random", num_worlds=4, seed=2**64 - 2)
    with pytest.raises(TypeError, match="seed"):
        SwarmTorchEnv("random", num_worlds=1, seed=1.5)
    with pytest.raises(ValueError, match="episode_steps"):
        SwarmTorchEnv("random", num_worlds=1, episode_steps=0)
    td = env.reset()
    td.set(("agents", "action"), torch.full((4, 12, 3), float("nan")))
    with pytest.raises(ValueError, match="drone"):
        env.step(td)


def test_torchrl_mappo_loop_trains_with_the_mask():
    """TorchRL's multi-agent PPO tutorial loop (MultiAgentMLP actor and centralised critic,
    ClipPPOLoss with GAE on the agents' done keys), the sat-out rows weighted out of the
    loss by the mask: finite losses and weights after a few iterations."""
    from tensordict.nn import TensorDictModule
    from tensordict.nn.distributions import NormalParamExtractor
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(0)
    env = SwarmTorchEnv("random", num_worlds=8, seed=0)
    n, d, a = env.n_drones, env._batch.obs_dim, env._batch.action_dim
    policy_net = torch.nn.Sequential(
        MultiAgentMLP(d, 2 * a, n, centralised=False, share_params=True, depth=2, num_cells=64),
        NormalParamExtractor(),
    )
    module = TensorDictModule(
        policy_net, in_keys=[("agents", "observation")], out_keys=[("agents", "loc"), ("agents", "scale")]
    )
    policy = ProbabilisticActor(
        module,
        spec=env.full_action_spec_unbatched if hasattr(env, "full_action_spec_unbatched") else env.action_spec,
        in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[("agents", "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )
    critic = TensorDictModule(
        MultiAgentMLP(d, 1, n, centralised=True, share_params=True, depth=2, num_cells=64),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "state_value")],
    )
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, normalize_advantage=False, reduction="none")
    loss.set_keys(
        reward=("agents", "reward"),
        action=("agents", "action"),
        value=("agents", "state_value"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
        sample_log_prob=("agents", "action_log_prob"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), 3e-4)
    collector = _collector_class()(env, policy, frames_per_batch=8 * 64, total_frames=8 * 64 * 3)
    masked = 0
    for batch in collector:
        with torch.no_grad():
            loss.value_estimator(
                batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params
            )
        mask = batch["agents", "mask"].float()  # (worlds, time, drones): the drone acted at this step
        masked += int((mask == 0).sum())
        out = loss(batch)
        total = sum(((out[k] * mask).sum() / mask.sum()) for k in ("loss_objective", "loss_critic", "loss_entropy"))
        assert torch.isfinite(total)
        optim.zero_grad()
        total.backward()
        optim.step()
    collector.shutdown()
    assert all(torch.isfinite(p).all() for p in loss.parameters())
    assert masked > 0, "the batches must contain sat-out drones for the mask to matter"
