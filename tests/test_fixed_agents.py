"""FixedAgentSet: crashed drones stay in the dicts until the episode ends, and skrl's IPPO and
MAPPO (which index every agent at every step) train on it."""

import dataclasses

import numpy as np
import pytest
from _support import require

import swarm_env
from swarm_env.fixed_agents import FixedAgentSet


def _random_actions(env, rng):
    return {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}


def test_crashed_drones_stay_until_the_episode_ends():
    env = FixedAgentSet(swarm_env.parallel_env("random"))
    inner = env.unwrapped
    rng = np.random.default_rng(0)
    sat_out = crash_ends = time_limit_ends = 0
    for seed in range(8):
        obs, infos = env.reset(seed=seed)
        assert list(obs) == env.possible_agents and all(i["active"] for i in infos.values())
        gone: set[str] = set()
        while env.agents:
            assert env.agents == env.possible_agents
            live = list(inner.agents)
            o, r, t, u, i = env.step(_random_actions(env, rng))
            for d in (o, r, t, u, i):
                assert list(d) == env.possible_agents
            for a in gone:
                assert not o[a].any() and r[a] == 0.0 and t[a] and not u[a] and i[a]["active"] is False
                sat_out += 1
            for a in live:
                assert i[a]["active"] is True
                if t[a]:
                    assert "cause" in i[a]
            gone |= {a for a in live if t[a]}
        assert "metrics" in i[env.possible_agents[0]]
        if any(u.values()):
            time_limit_ends += 1
            assert all(t[a] != u[a] for a in env.possible_agents), "each drone is done exactly one way"
        else:
            crash_ends += 1
    assert sat_out > 0 and time_limit_ends > 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_actions_of_crashed_drones_are_ignored_and_bad_input_named():
    env = FixedAgentSet(swarm_env.parallel_env("random"))
    env.reset(seed=3)
    with pytest.raises(ValueError, match="missing actions"):
        env.step({"drone_0": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({**{a: np.zeros(3, np.float32) for a in env.agents}, "drone_99": np.zeros(3)})
    with pytest.raises(TypeError, match="dict"):
        env.step([0, 0, 0])
    # The same episode with and without actions for the crashed drones.
    a = FixedAgentSet(swarm_env.parallel_env("random"))
    b = FixedAgentSet(swarm_env.parallel_env("random"))
    a.reset(seed=1)
    b.reset(seed=1)
    rng = np.random.default_rng(1)
    while a.agents:
        acts = _random_actions(a, rng)
        live = set(b.unwrapped.agents)
        oa = a.step({k: v * 0 + 9.0 if k not in live else v for k, v in acts.items()})[0]
        ob = b.step({k: v for k, v in acts.items() if k in live})[0]
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])


class _Counting(FixedAgentSet):
    """Counts the drone-steps reported as sat out (the case skrl cannot index without the wrapper)."""

    sat_out = 0

    def step(self, actions):
        out = super().step(actions)
        type(self).sat_out += sum(not i["active"] for i in out[4].values())
        return out


def _skrl_models(env, centralised):
    torch = require("torch")
    nn = torch.nn
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model

    class Policy(GaussianMixin, Model):
        def __init__(self, observation_space, action_space, device):
            Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
            GaussianMixin.__init__(self, clip_actions=True)
            self.net = nn.Sequential(nn.Linear(self.num_observations, 32), nn.Tanh(), nn.Linear(32, self.num_actions))
            self.log_std = nn.Parameter(torch.zeros(self.num_actions))

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {"log_std": self.log_std}

    class Value(DeterministicMixin, Model):
        def __init__(self, space, device, key):
            Model.__init__(self, observation_space=space, device=device)
            DeterministicMixin.__init__(self)
            self.key = key
            self.net = nn.Sequential(nn.Linear(space.shape[0], 32), nn.Tanh(), nn.Linear(32, 1))

        def compute(self, inputs, role=""):
            return self.net(inputs[self.key]), {}

    models = {}
    for a in env.possible_agents:
        value = (
            Value(env.state_space(a), env.device, "states")
            if centralised
            else Value(env.observation_space(a), env.device, "observations")
        )
        models[a] = {"policy": Policy(env.observation_space(a), env.action_space(a), env.device), "value": value}
    return models


def _per_agent_cfg(cls, agents, **kw):
    """skrl 2.1's MultiAgentCfg.expand rejects a field whose default is an empty dict (so
    ``IPPO_CFG()`` fails on any env): give such fields one empty dict per agent."""
    for f in dataclasses.fields(cls):
        if f.name not in kw and f.default_factory is dict:
            kw[f.name] = {a: {} for a in agents}
    return cls(**kw)


@pytest.mark.parametrize("algo", ["IPPO", "MAPPO"])
def test_skrl_trains_on_the_fixed_agent_set(algo):
    torch = require("torch")
    require("skrl")
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.multi_agents.torch.ippo import IPPO, IPPO_CFG
    from skrl.multi_agents.torch.mappo import MAPPO, MAPPO_CFG
    from skrl.trainers.torch import SequentialTrainer

    torch.manual_seed(0)
    _Counting.sat_out = 0
    env = wrap_env(_Counting(swarm_env.parallel_env("random", seed=0)), wrapper="pettingzoo")
    agents = env.possible_agents
    models = _skrl_models(env, centralised=algo == "MAPPO")
    memories = {a: RandomMemory(memory_size=32, num_envs=env.num_envs, device=env.device) for a in agents}
    cls, cfg_cls = (IPPO, IPPO_CFG) if algo == "IPPO" else (MAPPO, MAPPO_CFG)
    agent = cls(
        possible_agents=agents,
        models=models,
        memories=memories,
        observation_spaces=env.observation_spaces,
        state_spaces=env.state_spaces,
        action_spaces=env.action_spaces,
        device=env.device,
        cfg=_per_agent_cfg(cfg_cls, agents, rollouts=32, learning_epochs=1, mini_batches=1),
    )
    # The env is closed here, not by skrl's atexit hook (which logs after pytest has closed
    # its captured streams).
    trainer = SequentialTrainer(
        env=env,
        agents=agent,
        cfg={"timesteps": 640, "headless": True, "disable_progressbar": True, "close_environment_at_exit": False},
    )
    try:
        trainer.train()
    finally:
        env.close()
    assert _Counting.sat_out > 0, "the run must contain crashed drones flying on in the dicts"
    for m in models.values():
        for net in m.values():
            assert all(torch.isfinite(p).all() for p in net.parameters())
