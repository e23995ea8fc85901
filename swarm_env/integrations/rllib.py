"""Ray RLlib (new API stack) adapters of the swarm env, with one policy shared by all drones.

Needs ``pip install 'swarm-env[rllib]'`` (``ray[rllib]``, torch). ``import swarm_env`` never
imports this module (nor ray or torch).

Two ways to feed RLlib, both with the module id :data:`SHARED` for every drone
(``policy_mapping_fn`` = :func:`shared_policy_mapping_fn`) and RLlib's own PPO learner:

* :class:`SwarmRllibParallelEnv` — RLlib's ``ParallelPettingZooEnv`` over
  :class:`swarm_env.SwarmParallelEnv`, sampled by RLlib's own ``MultiAgentEnvRunner``
  (per-agent Python dicts and ``MultiAgentEpisode`` bookkeeping every step). It fixes the
  wrapper's end-of-episode trap: RLlib sets ``"__all__"`` only when *every* agent returned in a
  step is terminated, or every one truncated; a last step that mixes them (drones crash in the
  step the others reach the time limit) set neither, RLlib stepped the finished env again and the
  env runner died. Here the episode ends exactly when the ParallelEnv's ``agents`` is empty
  (``terminateds["__all__"]`` if every drone of that step terminated, else
  ``truncateds["__all__"]``). A crashed drone leaves, the others fly on (the ParallelEnv's rules).
* :class:`SwarmBatchEnvRunner` — an RLlib ``EnvRunner`` over the Rust batch
  (``_core.BatchEnv``: ``num_envs_per_env_runner`` worlds × N drones, one row per drone, as
  :class:`swarm_env.vector.SwarmVecEnv`). It runs the shared RLModule's exploration forward
  pass once per step on all rows, steps the batch in one call, and hands RLlib one
  ``SingleAgentEpisode`` per drone and episode chunk (agent ``drone_i``, module ``"shared"``),
  built from whole arrays at the end of the rollout. Episode rules are SwarmVecEnv's: when a
  drone of a world crashes the world's episode ends (crashed drones terminated, the others
  truncated and bootstrapped) and the world resets in Rust; at the time limit all are
  truncated.

Training worlds follow :mod:`swarm_env.protocol`: env runner ``w`` (1-based; 0 when the local
runner samples) owns the worlds keyed ``training_seed · 10 000 + (w − 1) · E + e`` for its
``E`` worlds ``e`` (the ParallelEnv path: its ``E`` copies). See :func:`env_config`.

Rewards are the env's per-drone rewards times ``reward_scale`` (env config; default 1).
"""

from __future__ import annotations

import itertools
import json
import math
import time
import uuid
from collections import deque
from collections.abc import Collection
from typing import Any

import gymnasium as gym
import numpy as np

try:
    import ray
    import torch
    from ray.rllib.core import COMPONENT_RL_MODULE
    from ray.rllib.core.columns import Columns
    from ray.rllib.env import INPUT_ENV_SINGLE_SPACES, INPUT_ENV_SPACES
    from ray.rllib.env.env_runner import EnvRunner
    from ray.rllib.env.single_agent_episode import SingleAgentEpisode
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.rllib.utils.checkpoints import Checkpointable
    from ray.rllib.utils.metrics import (
        EPISODE_LEN_MAX,
        EPISODE_LEN_MEAN,
        EPISODE_LEN_MIN,
        EPISODE_RETURN_MAX,
        EPISODE_RETURN_MEAN,
        EPISODE_RETURN_MIN,
        NUM_AGENT_STEPS_SAMPLED,
        NUM_AGENT_STEPS_SAMPLED_LIFETIME,
        NUM_ENV_STEPS_SAMPLED,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
        NUM_EPISODES,
        NUM_EPISODES_LIFETIME,
        NUM_MODULE_STEPS_SAMPLED,
        NUM_MODULE_STEPS_SAMPLED_LIFETIME,
        WEIGHTS_SEQ_NO,
    )
except ImportError as e:  # pragma: no cover - exercised without the rllib extra
    raise ImportError(f"swarm_env.integrations.rllib needs ray[rllib]: pip install 'swarm-env[rllib]' ({e})") from e

from swarm_env import _core
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import SwarmParallelEnv
from swarm_env.protocol import TRAIN_SEED_STRIDE, train_world_seeds

#: The module id of the policy every drone uses.
SHARED = "shared"


def shared_policy_mapping_fn(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """RLlib ``policy_mapping_fn``: every drone → :data:`SHARED`."""
    return SHARED


def env_config(
    scenario: str | ScenarioConfig = "random", training_seed: int = 0, reward_scale: float = 1.0
) -> dict[str, Any]:
    """The ``env_config`` both adapters read: the scenario (as JSON, so it travels to remote
    env runners), the protocol's training seed (keys the worlds) and the reward scale."""
    cfg = make_config(scenario)
    train_world_seeds(training_seed, 1)  # validates the training seed
    if not (isinstance(reward_scale, (int, float)) and math.isfinite(reward_scale) and reward_scale > 0):
        raise ValueError(f"reward_scale must be a finite number > 0, got {reward_scale!r}")
    return {"scenario_json": cfg.to_json(), "training_seed": int(training_seed), "reward_scale": float(reward_scale)}


def _scenario(config: dict[str, Any]) -> ScenarioConfig:
    js = config.get("scenario_json")
    if js is not None:
        return ScenarioConfig.from_core(json.loads(js))
    return make_config(config.get("scenario", "random"))


def runner_world_seeds(training_seed: int, worker_index: int | None, num_worlds: int) -> list[int]:
    """The protocol keys of the ``num_worlds`` worlds of env runner ``worker_index`` (0 or
    None: the local runner, which shares runner 1's block: it samples only without remote
    runners)."""
    w = max(int(worker_index or 0), 1)
    if w * num_worlds > TRAIN_SEED_STRIDE:
        raise ValueError(
            f"env runner {w} × {num_worlds} worlds exceeds the {TRAIN_SEED_STRIDE} training worlds of one seed"
        )
    return train_world_seeds(training_seed, w * num_worlds)[(w - 1) * num_worlds :]


# -- the PettingZoo path ----------------------------------------------------------------------


class SwarmRllibParallelEnv(ParallelPettingZooEnv):  # type: ignore[misc]  # ray is untyped
    """RLlib ``MultiAgentEnv`` over :class:`swarm_env.SwarmParallelEnv` (see the module doc).

    Build it from an RLlib ``EnvContext`` / dict made by :func:`env_config`: copy ``k`` (in
    creation order) of env runner ``w`` seeds its first reset with the protocol key
    ``runner_world_seeds(seed, w, num_envs)[k]`` (a seed RLlib passes to that first reset, from
    ``config.debugging(seed=…)``, is ignored in favour of the key); later resets without a seed
    continue its stream, an explicit seed reseeds."""

    _copies: dict[int, itertools.count[int]] = {}  # noqa: RUF012 - per-process creation counter per runner

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        config = dict(config or {})
        cfg = _scenario(config)
        worker = int(getattr(config, "worker_index", 0) or config.get("worker_index", 0) or 0)
        num_envs = int(config.get("num_envs_per_env_runner", 1))
        k = next(self._copies.setdefault(worker, itertools.count())) % max(num_envs, 1)
        self._first_seed: int | None = runner_world_seeds(int(config.get("training_seed", 0)), worker, num_envs)[k]
        self.reward_scale = float(config.get("reward_scale", 1.0))
        super().__init__(SwarmParallelEnv(cfg, seed=self._first_seed))
        self.agents = list(self.par_env.agents)
        self.possible_agents = list(self.par_env.possible_agents)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, Any]:
        if self._first_seed is not None:  # the first reset: the protocol's key, whatever RLlib passes
            seed, self._first_seed = self._first_seed, None
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, infos or {}

    def step(self, action_dict: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        obs, rew, term, trunc, infos = self.par_env.step(action_dict)
        # Fresh dicts (RLlib writes "__all__" into them).
        obs, term, trunc, infos = dict(obs), dict(term), dict(trunc), dict(infos)
        if self.reward_scale != 1.0:
            rew = {a: float(r) * self.reward_scale for a, r in rew.items()}
        else:
            rew = dict(rew)
        self.agents = list(self.par_env.agents)
        ended = not self.agents
        all_terminated = ended and all(term.values())
        term["__all__"] = all_terminated
        trunc["__all__"] = ended and not all_terminated
        return obs, rew, term, trunc, infos


def make_parallel_env(config: dict[str, Any] | None = None) -> SwarmRllibParallelEnv:
    """Env creator for ``tune.register_env`` / ``PPOConfig().environment(env=…)``."""
    return SwarmRllibParallelEnv(config)


# -- the Rust-batch path ----------------------------------------------------------------------


class SwarmBatchEnvRunner(EnvRunner, Checkpointable):  # type: ignore[misc]  # ray is untyped
    """An RLlib ``EnvRunner`` stepping ``num_envs_per_env_runner`` worlds of the Rust batch
    with the shared RLModule (see the module doc). Use it with
    ``config.env_runners(env_runner_cls=SwarmBatchEnvRunner)``, a multi-agent config whose
    policies are ``{"shared"}``, ``env_config`` from :func:`env_config`, and
    ``count_steps_by="agent_steps"`` (one row per drone is one agent-step).

    ``sample()`` collects ``rollout_fragment_length`` steps of every row (``"auto"``: the
    runner's share of the train batch, in agent-steps, divided by its rows, rounded up) and
    returns one ``SingleAgentEpisode`` per row and episode chunk; ``sample(num_episodes=k)``
    (evaluation) runs until ``k`` world-episodes ended. Metrics: RLlib's step and episode
    counters (an episode is one world's episode; its return sums the drones' returns) and
    ``swarm_crash_rate`` (share of ended world-episodes in which a drone crashed)."""

    def __init__(self, config: Any, **kwargs: Any) -> None:
        super().__init__(config=config, **kwargs)
        if not self.config.is_multi_agent:
            raise ValueError(
                "SwarmBatchEnvRunner needs a multi-agent config: config.multi_agent(policies={'shared'}, …)"
            )
        env_cfg = dict(self.config.env_config or {})
        self.scenario = _scenario(env_cfg)
        self.training_seed = int(env_cfg.get("training_seed", 0))
        self.reward_scale = float(env_cfg.get("reward_scale", 1.0))
        self.num_worlds = int(self.config.num_envs_per_env_runner)
        probe = _core.BatchEnv(self.scenario.to_json(), [0])
        self.n_drones = int(probe.n_drones)
        self.obs_dim = int(probe.obs_dim)
        del probe
        self.agent_ids = [f"drone_{i}" for i in range(self.n_drones)]
        self.obs_space = gym.spaces.Box(-1.0, 1.0, (self.obs_dim,), np.float32)
        self.act_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.spaces = kwargs.get("spaces") or self._spaces()
        self.batch: Any = None
        self._obs: np.ndarray | None = None
        if (
            self.worker_index is None
            or self.worker_index > 0
            or self.config.create_env_on_local_worker
            or self.config.num_env_runners == 0
        ):
            self.make_env()
        # RLlib's connector pipelines are kept for the Algorithm's state bookkeeping (merging
        # and checkpointing connector states); sampling does not go through them.
        self._env_to_module = self.config.build_env_to_module_connector(env=None, spaces=self.spaces)
        self._module_to_env = self.config.build_module_to_env_connector(env=None, spaces=self.spaces)
        self.module: Any = None
        self.make_module()
        self._weights_seq_no = 0
        self._ep_return = np.zeros(self.num_worlds, np.float64)
        self._ep_len = np.zeros(self.num_worlds, np.int64)
        self._ep_start = np.full(self.num_worlds, time.perf_counter())
        self._ep_t = np.zeros(self.num_worlds, np.int64)
        self._done_eps: list[tuple[int, float, float, bool]] = []
        self._crash_window: deque[bool] = deque(maxlen=max(int(self.config.metrics_num_episodes_for_smoothing), 1))

    # -- construction ----------------------------------------------------------------------
    def _spaces(self) -> dict[str, tuple[gym.Space[Any], gym.Space[Any]]]:
        obs = gym.spaces.Dict(dict.fromkeys(self.agent_ids, self.obs_space))
        act = gym.spaces.Dict(dict.fromkeys(self.agent_ids, self.act_space))
        return {
            INPUT_ENV_SPACES: (obs, act),
            INPUT_ENV_SINGLE_SPACES: (obs, act),
            SHARED: (self.obs_space, self.act_space),
        }

    def get_spaces(self) -> dict[str, tuple[gym.Space[Any], gym.Space[Any]]]:
        return self.spaces

    def make_env(self) -> None:
        seeds = runner_world_seeds(self.training_seed, self.worker_index, self.num_worlds)
        self.world_seeds = seeds
        self.batch = _core.BatchEnv(self.scenario.to_json(), seeds)
        self._obs = self.batch.reset(seeds)
        self.rows = int(self.batch.rows)

    def make_module(self) -> None:
        spec = self.config.get_multi_rl_module_spec(spaces=self.spaces, inference_only=True)
        self.module = spec.build()

    def assert_healthy(self) -> None:
        assert self.batch is not None and self.module is not None

    def stop(self) -> None:
        self.batch = None

    # -- sampling --------------------------------------------------------------------------
    def _fragment(self) -> int:
        rfl = self.config.rollout_fragment_length
        if rfl != "auto":
            return max(int(rfl), 1)
        per_runner = self.config.total_train_batch_size / max(int(self.config.num_env_runners or 0), 1)
        return max(math.ceil(per_runner / self.rows), 1)  # type: ignore[no-any-return]

    def _act(self, obs: np.ndarray, explore: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actions (unclipped), their log-probabilities and the distribution inputs."""
        mod = self.module[SHARED]
        with torch.no_grad():
            batch = {Columns.OBS: torch.from_numpy(obs)}
            out = mod.forward_exploration(batch) if explore else mod.forward_inference(batch)
            inputs = out[Columns.ACTION_DIST_INPUTS]
            cls = mod.get_exploration_action_dist_cls() if explore else mod.get_inference_action_dist_cls()
            dist = cls.from_logits(inputs)
            if not explore:
                dist = dist.to_deterministic()
            a = dist.sample()
            logp = dist.logp(a) if explore else torch.zeros(a.shape[0])
        return a.numpy(), logp.numpy(), inputs.numpy()

    def sample(
        self,
        *,
        num_timesteps: int | None = None,
        num_episodes: int | None = None,
        explore: bool | None = None,
        random_actions: bool = False,
        force_reset: bool = False,
        **kwargs: Any,
    ) -> list[SingleAgentEpisode]:
        if self.batch is None:
            raise RuntimeError("this env runner has no env (the local runner with remote env runners)")
        explore = self.config.explore if explore is None else bool(explore)
        if force_reset or num_episodes is not None:
            self._obs = self.batch.reset(None)
            self._ep_return[:] = 0.0
            self._ep_len[:] = 0
            self._ep_t[:] = 0
            self._ep_start[:] = time.perf_counter()
        n, rows = self.n_drones, self.rows
        if num_timesteps is not None:
            steps = max(math.ceil(num_timesteps / rows), 1)
        elif num_episodes is not None:
            steps = None
        else:
            steps = self._fragment()
        cap = steps if steps is not None else 64
        obs_buf = np.empty((cap + 1, rows, self.obs_dim), np.float32)
        act_buf = np.empty((cap, rows, 3), np.float32)
        logp_buf = np.empty((cap, rows), np.float32)
        din_buf: np.ndarray | None = None
        rew_buf = np.empty((cap, rows), np.float32)
        term_buf = np.zeros((cap, rows), bool)
        trunc_buf = np.zeros((cap, rows), bool)
        finals: dict[tuple[int, int], np.ndarray] = {}  # (t, world) → final obs (n, D)
        obs = self._obs
        assert obs is not None
        t = 0
        episodes_done = 0
        while (t < steps) if steps is not None else (episodes_done < (num_episodes or 0)):
            if t == cap:  # grow (num_episodes mode)
                cap *= 2
                obs_buf = np.concatenate([obs_buf, np.empty_like(obs_buf[: cap - t])])
                act_buf, logp_buf, rew_buf, din_buf, term_buf, trunc_buf = (
                    np.concatenate([b, np.zeros_like(b)])
                    for b in (act_buf, logp_buf, rew_buf, din_buf, term_buf, trunc_buf)
                )
            obs_buf[t] = obs
            if random_actions:
                a = np.random.uniform(-1.0, 1.0, (rows, 3)).astype(np.float32)
                logp = np.zeros(rows, np.float32)
                din = np.zeros((rows, 6), np.float32)
            else:
                a, logp, din = self._act(obs, explore)
            if din_buf is None:
                din_buf = np.empty((cap, rows, din.shape[1]), np.float32)
            act_buf[t], logp_buf[t], din_buf[t] = a, logp, din
            obs, rew, term, trunc, ended = self.batch.step(np.clip(a, -1.0, 1.0).astype(np.float32))
            rew_buf[t] = rew * self.reward_scale
            term_buf[t] = term
            trunc_buf[t] = trunc & ~term
            self._ep_return += rew_buf[t].reshape(self.num_worlds, n).sum(axis=1)
            self._ep_len += 1
            for e in ended:
                e = int(e)
                finals[(t, e)] = self.batch.final_observations(e)
                crashed = bool(term[e * n : (e + 1) * n].any())
                now = time.perf_counter()
                self._done_eps.append(
                    (int(self._ep_len[e]), float(self._ep_return[e]), now - self._ep_start[e], crashed)
                )
                self._ep_return[e] = 0.0
                self._ep_len[e] = 0
                self._ep_start[e] = now
                episodes_done += 1
            t += 1
        self._obs = obs
        obs_buf[t] = obs
        total = t
        episodes = self._episodes(total, obs_buf, act_buf, logp_buf, din_buf, rew_buf, term_buf, trunc_buf, finals)
        self._log_sampled(total)
        return episodes

    def _episodes(
        self,
        total: int,
        obs_buf: np.ndarray,
        act_buf: np.ndarray,
        logp_buf: np.ndarray,
        din_buf: Any,
        rew_buf: np.ndarray,
        term_buf: np.ndarray,
        trunc_buf: np.ndarray,
        finals: dict[tuple[int, int], np.ndarray],
    ) -> list[Any]:
        """One SingleAgentEpisode per row and episode chunk, from the rollout arrays."""
        n = self.n_drones
        out: list[SingleAgentEpisode] = []
        ends_by_world: dict[int, list[int]] = {}
        for t, e in finals:
            ends_by_world.setdefault(e, []).append(t)
        for e in range(self.num_worlds):
            cuts = sorted(ends_by_world.get(e, []))
            start = 0
            t0 = int(self._ep_t[e])
            for end in [*cuts, None]:
                stop = total if end is None else end + 1
                if stop <= start:
                    continue
                ma_id = f"{uuid.uuid4().hex}-w{e}"  # one id per world-episode chunk; names the world
                for i in range(n):
                    r = e * n + i
                    if end is None:
                        last = obs_buf[total, r][None]
                    else:
                        last = finals[(end, e)][i][None]
                    observations = np.concatenate([obs_buf[start:stop, r], last])
                    out.append(
                        SingleAgentEpisode(
                            id_=f"{ma_id}{i}",
                            observations=observations,
                            observation_space=self.obs_space,
                            actions=act_buf[start:stop, r].copy(),
                            action_space=self.act_space,
                            rewards=rew_buf[start:stop, r].copy(),
                            infos=[{} for _ in range(stop - start + 1)],
                            terminated=bool(end is not None and term_buf[end, r]),
                            truncated=bool(end is not None and not term_buf[end, r]),
                            extra_model_outputs={
                                Columns.ACTION_LOGP: logp_buf[start:stop, r].copy(),
                                Columns.ACTION_DIST_INPUTS: din_buf[start:stop, r].copy(),
                                WEIGHTS_SEQ_NO: np.full(stop - start, self._weights_seq_no),
                            },
                            t_started=t0,
                            len_lookback_buffer=0,
                            agent_id=self.agent_ids[i],
                            module_id=SHARED,
                            multi_agent_episode_id=ma_id,
                        )
                    )
                t0 = 0 if end is not None else t0 + (stop - start)
                start = stop
            self._ep_t[e] = t0
        return out

    # -- metrics ---------------------------------------------------------------------------
    def _log_sampled(self, steps: int) -> None:
        m = self.metrics
        env_steps = steps * self.num_worlds
        m.log_value(NUM_ENV_STEPS_SAMPLED, env_steps, reduce="sum")
        m.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, env_steps, reduce="lifetime_sum", with_throughput=True)
        self.num_env_steps_sampled_lifetime += env_steps
        for aid in self.agent_ids:
            m.log_value((NUM_AGENT_STEPS_SAMPLED, aid), env_steps, reduce="sum")
            m.log_value((NUM_AGENT_STEPS_SAMPLED_LIFETIME, aid), env_steps, reduce="lifetime_sum")
        m.log_value((NUM_MODULE_STEPS_SAMPLED, SHARED), steps * self.rows, reduce="sum")
        m.log_value((NUM_MODULE_STEPS_SAMPLED_LIFETIME, SHARED), steps * self.rows, reduce="lifetime_sum")

    def get_metrics(self) -> dict[str, Any]:
        m = self.metrics
        win = max(1, math.ceil(self.config.metrics_num_episodes_for_smoothing / (self.config.num_env_runners or 1)))
        for length, ret, sec, crashed in self._done_eps:
            m.log_value(NUM_EPISODES, 1, reduce="sum")
            m.log_value(NUM_EPISODES_LIFETIME, 1, reduce="lifetime_sum")
            m.log_dict(
                {EPISODE_LEN_MEAN: length, EPISODE_RETURN_MEAN: ret, "swarm_crash_rate": float(crashed)}, window=win
            )
            m.log_dict({EPISODE_LEN_MIN: length, EPISODE_RETURN_MIN: ret}, reduce="min", window=win)
            m.log_dict({EPISODE_LEN_MAX: length, EPISODE_RETURN_MAX: ret}, reduce="max", window=win)
            del sec
        self._done_eps.clear()
        return m.reduce()  # type: ignore[no-any-return]

    # -- state (weights sync, checkpoints) -------------------------------------------------
    def get_state(
        self,
        components: str | Collection[str] | None = None,
        *,
        not_components: str | Collection[str] | None = None,
        **kwargs: Any,
    ) -> dict[str, Any]:
        from ray.rllib.core import COMPONENT_ENV_TO_MODULE_CONNECTOR, COMPONENT_MODULE_TO_ENV_CONNECTOR

        state: dict[str, Any] = {NUM_ENV_STEPS_SAMPLED_LIFETIME: self.num_env_steps_sampled_lifetime}
        if self._check_component(COMPONENT_RL_MODULE, components, not_components):
            state[COMPONENT_RL_MODULE] = self.module.get_state(
                components=self._get_subcomponents(COMPONENT_RL_MODULE, components),
                not_components=self._get_subcomponents(COMPONENT_RL_MODULE, not_components),
                **kwargs,
            )
            state[WEIGHTS_SEQ_NO] = self._weights_seq_no
        if self._check_component(COMPONENT_ENV_TO_MODULE_CONNECTOR, components, not_components):
            state[COMPONENT_ENV_TO_MODULE_CONNECTOR] = self._env_to_module.get_state()
        if self._check_component(COMPONENT_MODULE_TO_ENV_CONNECTOR, components, not_components):
            state[COMPONENT_MODULE_TO_ENV_CONNECTOR] = self._module_to_env.get_state()
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        from ray.rllib.core import COMPONENT_ENV_TO_MODULE_CONNECTOR, COMPONENT_MODULE_TO_ENV_CONNECTOR

        if COMPONENT_ENV_TO_MODULE_CONNECTOR in state:
            self._env_to_module.set_state(state[COMPONENT_ENV_TO_MODULE_CONNECTOR])
        if COMPONENT_MODULE_TO_ENV_CONNECTOR in state:
            self._module_to_env.set_state(state[COMPONENT_MODULE_TO_ENV_CONNECTOR])
        if COMPONENT_RL_MODULE in state:
            seq = state.get(WEIGHTS_SEQ_NO, 0)
            if seq == 0 or self._weights_seq_no < seq:
                s = state[COMPONENT_RL_MODULE]
                if isinstance(s, ray.ObjectRef):
                    s = ray.get(s)
                self.module.set_state(s)
            if seq > 0:
                self._weights_seq_no = seq
        if NUM_ENV_STEPS_SAMPLED_LIFETIME in state:
            self.num_env_steps_sampled_lifetime = state[NUM_ENV_STEPS_SAMPLED_LIFETIME]

    def get_ctor_args_and_kwargs(self) -> tuple[tuple[()], dict[str, Any]]:
        return ((), {"config": self.config})

    def get_checkpointable_components(self) -> list[tuple[str, Any]]:
        return [(COMPONENT_RL_MODULE, self.module)]

    # -- diagnostics -----------------------------------------------------------------------
    def node_id(self) -> str:
        """The Ray node this runner lives on (tests check placement)."""
        return str(ray.get_runtime_context().get_node_id())


# -- the PPO config ---------------------------------------------------------------------------

ADAPTERS = ("batch", "pettingzoo")


def ppo_config(
    adapter: str = "batch",
    scenario: str | ScenarioConfig = "random",
    training_seed: int = 0,
    num_env_runners: int = 1,
    envs_per_runner: int = 16,
    train_batch: int | None = None,
    minibatch: int = 4096,
    epochs: int = 5,
    lr: float = 3e-4,
    net: tuple[int, ...] | list[int] = (128, 128),
    reward_scale: float = 1.0,
    runner_resources: dict[str, float] | None = None,
    restart_failed_env_runners: bool = True,
    sample_timeout_s: float = 120.0,
    health_probe_timeout_s: float = 10.0,
    num_learners: int = 0,
    learner_resources: dict[str, float] | None = None,
) -> Any:
    """RLlib's PPO (new API stack) with one module ``"shared"`` for every drone.

    ``adapter``: ``"batch"`` (:class:`SwarmBatchEnvRunner`) or ``"pettingzoo"``
    (:class:`SwarmRllibParallelEnv` in RLlib's ``MultiAgentEnvRunner``). ``envs_per_runner``:
    worlds per env runner. ``train_batch``: agent-steps per iteration (default: 128 steps of
    every row of every runner). ``runner_resources``: custom Ray resources each env runner
    requests (pins runners to nodes that offer them). Steps are counted in agent-steps.
    ``restart_failed_env_runners``: a lost env runner (its node died) is dropped from
    sampling and restarted when resources allow; training goes on with the healthy ones
    (health probes time out after ``health_probe_timeout_s``). Off: the first failure raises.

    ``num_learners``: 0 updates the module in this (driver) process; L ≥ 1 starts L learner
    actors (one CPU each, anywhere in the cluster; ``learner_resources`` pins them like
    ``runner_resources``) that train data-parallel (torch DDP over gloo: each learner takes
    1/L of every iteration's batch and of every minibatch, gradients are averaged), so
    ``train_batch`` and ``minibatch`` stay the totals of one update whatever L is."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    if adapter not in ADAPTERS:
        raise ValueError(f"adapter must be one of {ADAPTERS}, got {adapter!r}")
    for name, v in (("num_env_runners", num_env_runners), ("envs_per_runner", envs_per_runner)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "num_env_runners" else 1):
            raise ValueError(f"{name} must be an int ≥ {0 if name == 'num_env_runners' else 1}, got {v!r}")
    if isinstance(num_learners, bool) or not isinstance(num_learners, int) or num_learners < 0:
        raise ValueError(f"num_learners must be an int ≥ 0, got {num_learners!r}")
    ec = {**env_config(scenario, training_seed, reward_scale), "num_envs_per_env_runner": envs_per_runner}
    n = make_config(scenario).n_drones
    rows = max(num_env_runners, 1) * envs_per_runner * n
    if train_batch is None:
        train_batch = 128 * rows
    shards = max(num_learners, 1)
    if train_batch < shards or minibatch < shards:
        raise ValueError(f"train_batch ({train_batch}) and minibatch ({minibatch}) must be ≥ num_learners ({shards})")
    cfg = (
        PPOConfig()
        .framework("torch")
        .environment(env="swarm_env_rllib_parallel" if adapter == "pettingzoo" else None, env_config=ec)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=envs_per_runner,
            rollout_fragment_length="auto",
            custom_resources_per_env_runner=dict(runner_resources or {}),
            sample_timeout_s=sample_timeout_s,
            **({"env_runner_cls": SwarmBatchEnvRunner} if adapter == "batch" else {}),
        )
        .multi_agent(
            policies={SHARED},
            policy_mapping_fn=shared_policy_mapping_fn,
            count_steps_by="agent_steps",
        )
        .rl_module(
            rl_module_spec=RLModuleSpec(
                model_config=DefaultModelConfig(fcnet_hiddens=list(net), fcnet_activation="tanh", vf_share_layers=False)
            )
        )
        .learners(
            num_learners=num_learners,
            num_cpus_per_learner=1,
            custom_resources_per_learner=dict(learner_resources or {}),
        )
        .training(
            train_batch_size_per_learner=-(-int(train_batch) // shards),
            minibatch_size=-(-int(minibatch) // shards),
            num_epochs=int(epochs),
            lr=float(lr),
            gamma=0.99,
            lambda_=0.95,
            clip_param=0.2,
            vf_clip_param=1e6,
            entropy_coeff=0.0,
            use_kl_loss=False,
        )
        .fault_tolerance(
            restart_failed_env_runners=restart_failed_env_runners,
            env_runner_health_probe_timeout_s=float(health_probe_timeout_s),
            delay_between_env_runner_restarts_s=5.0,
        )
        .debugging(seed=int(training_seed))
    )
    if adapter == "pettingzoo":
        from ray.tune.registry import register_env

        register_env("swarm_env_rllib_parallel", _parallel_env_creator)
    return cfg


def _parallel_env_creator(ctx: Any) -> SwarmRllibParallelEnv:
    cfg = dict(ctx)
    cfg["worker_index"] = getattr(ctx, "worker_index", 0)
    cfg.setdefault("num_envs_per_env_runner", getattr(ctx, "num_envs_per_env_runner", 1))
    return SwarmRllibParallelEnv(cfg)
