"""Trainer-facing vector envs over the Rust batch (many worlds stepped in one call).

* :class:`SwarmVecEnv` — a stable-baselines3 ``VecEnv`` with **one row per drone** across
  all worlds (parameter sharing): ``num_envs = num_worlds × N``. Needs stable-baselines3
  (``pip install swarm-env[rl]``).

Episode end (SPEC §6): when any drone of a world crashes, the episode ends for every row of
that world — crashed rows with ``done=True`` and ``TimeLimit.truncated=False``, the other rows
with ``done=True`` and ``TimeLimit.truncated=True`` (their own state is not terminal, so SB3
bootstraps them) — and the world resets inside Rust. No row ever reports a fake transition of
a dead drone. At the time limit every row is done with ``TimeLimit.truncated=True``. Every
done row carries ``infos[i]["terminal_observation"]`` and ``infos[i]["episode_crashed"]`` (did any
drone of its world crash: the episode's outcome, for learning curves). ``seed(s)`` seeds world e with
``s + e`` at the next ``reset()``; worlds that end are reset with the next seed of their own
sequence, so a run is reproducible from its seeds.

Two options extend each row's observation (the first ``D`` entries are always the drone's own
observation, so an actor that reads only those is a decentralised policy):

* ``observe_state=True`` appends the world's global state (``S`` entries, the env's
  ``state()``): the input of a centralised critic (MAPPO-style; see
  :class:`swarm_env.integrations.sb3_mappo.CentralCriticPolicy`, whose actor reads the first ``D`` entries only).
* ``residual="pso-mpc"`` (any expert policy name) makes the learner's action a bounded
  correction of the expert's: the batched expert runs alongside, the applied action is
  ``clip(a_expert + residual_scale · a, −1, 1)`` and the expert's action (3 entries) is
  appended to the observation. In ``terminal_observation`` the appended expert action is the
  one applied in the last step (the world has been reset when the expert could act again).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from swarm_env import _core
from swarm_env._render import RENDER_MODES, HumanViewer, check_render_size
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import _check_seed
from swarm_env.shield import ShieldConfig, _actions_array, _as_config

try:
    from stable_baselines3.common.vec_env.base_vec_env import (
        VecEnv,
        VecEnvIndices,
        VecEnvObs,
        VecEnvStepReturn,
        VecEnvWrapper,
    )
except ImportError as e:  # pragma: no cover - exercised without the rl extra
    raise ImportError("swarm_env.vector needs stable-baselines3: pip install 'swarm-env[rl]'") from e


class SwarmVecEnv(VecEnv):
    """An SB3 ``VecEnv``: ``num_worlds`` worlds × N drones, one row per drone.

    Observation and action spaces are the per-drone ones of
    :class:`swarm_env.SwarmParallelEnv` (``Box(-1, 1, (D,))`` and ``Box(-1, 1, (3,))``);
    rewards are the per-drone rewards. Arrays returned are fresh copies.

    ``get_attr``/``set_attr``/``env_method`` act on the single batch object behind all rows
    (the value is repeated for every requested index); ``env_is_wrapped`` is always False;
    ``render()`` shows world 0; ``set_options`` is accepted and unused (reset takes none).
    """

    def __init__(
        self,
        num_worlds: int = 16,
        scenario: str | ScenarioConfig = "random",
        seed: int = 0,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (800, 400),
        observe_state: bool = False,
        residual: str | None = None,
        residual_scale: float = 0.3,
        **overrides: Any,
    ) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.config = make_config(scenario, **overrides)
        self.num_worlds = int(num_worlds)
        self.render_mode = render_mode
        self._render_size = check_render_size(render_size)
        self._viewer: HumanViewer | None = None
        seed = _check_seed(seed, self.num_worlds)
        self._world_seeds = [seed + e for e in range(self.num_worlds)]
        self.batch = _core.BatchEnv(self.config.to_json(), self._world_seeds)
        self.n_drones = self.batch.n_drones
        self.local_obs_dim = d = self.batch.obs_dim
        self.observe_state = bool(observe_state)
        self.residual = residual
        self.residual_scale = float(residual_scale)
        self._expert: _core.BatchExpert | None = None
        self._expert_actions: np.ndarray | None = None
        if residual is not None:
            from swarm_env.expert import EXPERT_POLICIES, expert_config

            if residual not in EXPERT_POLICIES:
                raise ValueError(f"residual must be one of {EXPERT_POLICIES} or None, got {residual!r}")
            if not (0.0 < self.residual_scale <= 2.0):
                raise ValueError(f"residual_scale must be in (0, 2], got {residual_scale!r}")
            self._expert_json = expert_config(residual).to_json()
            self._expert = _core.BatchExpert(self._expert_json, self.batch)
            self._expert_actions = self._expert.act(self.batch)  # a fresh array
        self.state_dim = self.batch.state_dim if self.observe_state else 0
        full = d + self.state_dim + (3 if residual is not None else 0)
        self.action_dim = self.batch.action_dim
        super().__init__(
            num_envs=self.batch.rows,
            observation_space=spaces.Box(-1.0, 1.0, (full,), np.float32),
            action_space=spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32),
        )
        self._actions: np.ndarray | None = None

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        # seed() sets every row's seed (world e's on each of its rows) or none of them.
        world_seeds = [self._seeds[e * self.n_drones] for e in range(self.num_worlds)]
        seeds = None if world_seeds[0] is None else [int(s) for s in world_seeds if s is not None]
        obs = self.batch.reset(seeds)
        self._reset_seeds()
        self._reset_options()
        if self._expert is not None:
            self._expert_actions = self._expert.act(self.batch)  # a fresh array
        return self._compose(obs)

    def _compose(self, obs: np.ndarray) -> np.ndarray:
        """Appends the options' entries (global state, expert action) to the rows' own obs."""
        if not self.observe_state and self._expert is None:
            return obs
        parts = [obs]
        if self.observe_state:
            parts.append(np.repeat(self.batch.states(), self.n_drones, axis=0))
        if self._expert_actions is not None:
            parts.append(self._expert_actions)
        return np.concatenate(parts, axis=1)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds world e with ``seed + e`` at the next reset; returns the seed of each row."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
        seed = _check_seed(seed, self.num_worlds)
        self._seeds = [seed + r // self.n_drones for r in range(self.num_envs)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float32)
        k = self.action_dim
        if a.shape == (self.num_envs * k,):
            a = a.reshape(self.num_envs, k)
        if a.shape != (self.num_envs, k):
            raise ValueError(f"actions must have shape ({self.num_envs}, {k}), got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(
                f"action of row {r} (world {r // self.n_drones}, drone_{r % self.n_drones}) is not finite: {a[r]}"
            )
        self._actions = a

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        applied = self._actions
        last_expert = self._expert_actions
        if last_expert is not None:
            applied = np.clip(last_expert + self.residual_scale * np.clip(applied, -1.0, 1.0), -1.0, 1.0)
            applied = applied.astype(np.float32)
        obs, rewards, terminated, truncated, ended = self.batch.step(applied)
        self._actions = None
        if self._expert is not None:
            self._expert_actions = self._expert.act(self.batch)  # a fresh array
        obs = self._compose(obs)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        n = self.n_drones
        for e in ended:
            crashed = bool(terminated[e * n : (e + 1) * n].any())
            final = self.batch.final_observations(e)
            if self.observe_state or last_expert is not None:
                parts = [final]
                if self.observe_state:
                    parts.append(np.repeat(self.batch.final_state(e)[None, :], n, axis=0))
                if last_expert is not None:
                    parts.append(last_expert[e * n : (e + 1) * n])
                final = np.concatenate(parts, axis=1)
            for i in range(n):
                r = e * n + i
                infos[r]["terminal_observation"] = final[i]
                infos[r]["TimeLimit.truncated"] = bool(truncated[r] and not terminated[r])
                infos[r]["episode_crashed"] = crashed
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.batch.render(0, *self._render_size)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """World 0 as an (H, W, 3) frame (``rgb_array``) or in a window (``human``)."""
        mode = mode or self.render_mode
        if mode is None:
            import warnings

            warnings.warn("render() called without a render_mode", stacklevel=2)
            return None
        frame = self.batch.render(0, *self._render_size)
        if mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(10)
        self._viewer.show(frame)
        return None

    # -- extras -----------------------------------------------------------------------------
    def model_spec(self) -> dict[str, Any]:
        """What a model trained on this env needs at evaluation (written into its sidecar)."""
        return {
            "obs": "local" + ("+state" if self.observe_state else "") + ("+expert" if self._expert else ""),
            "local_obs_dim": self.local_obs_dim,
            "residual": None
            if self.residual is None
            else {
                "expert": self.residual,
                "scale": self.residual_scale,
                # The expert's full config, so the model replays on the same expert whatever the defaults.
                "expert_config": json.loads(self._expert_json),
            },
        }

    def world_metrics(self, e: int = 0) -> dict[str, Any]:
        """Metrics of world e's current episode."""
        return self.batch.world_metrics(e)


class ShieldedVecEnv(VecEnvWrapper):
    """An SB3 ``VecEnvWrapper`` over :class:`~swarm_env.vector.SwarmVecEnv` (possibly under
    other wrappers that leave actions alone, e.g. ``VecMonitor``, ``VecNormalize``) that
    filters every row's action through a ``_core.BatchShield`` (Rust, parallel over worlds)
    before the batch steps. Works during training: the learner's stored actions are its own
    proposals; the env executes the filtered ones.

    ``infos[row]["shield"] = {"intervened": bool, "infeasible": bool}``; counters
    ``interventions``, ``decisions``, ``intervention_rate`` (running, since construction or
    :meth:`reset_stats`) and ``last_intervention_rate`` (the last step's fraction of rows)."""

    def __init__(self, venv: Any, config: ShieldConfig | dict[str, Any] | None = None) -> None:
        super().__init__(venv)
        self.config = _as_config(config)
        base = getattr(venv, "unwrapped", venv)
        batch = getattr(base, "batch", None)
        if not isinstance(batch, _core.BatchEnv):
            raise TypeError(f"expected a swarm_env.vector.SwarmVecEnv (with .batch), got {type(base).__name__}")
        if batch.rows != self.num_envs:
            raise TypeError("the wrapped VecEnv must have one row per drone of its batch")
        self.batch = batch
        self._shield = _core.BatchShield(self.config.to_json(), batch)
        self._flags: tuple[np.ndarray, np.ndarray] | None = None
        self.interventions = 0
        self.decisions = 0
        self.infeasible = 0
        self.last_intervention_rate = 0.0

    @property
    def intervention_rate(self) -> float:
        return self.interventions / self.decisions if self.decisions else 0.0

    def reset_stats(self) -> None:
        self.interventions = self.decisions = self.infeasible = 0

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        a = _actions_array(actions, self.num_envs)
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(f"actions: row {r} is not finite: {a[r]}")
        out, intervened, infeasible = self._shield.filter(self.batch, a)
        self._flags = (intervened, infeasible)
        k = int(intervened.sum())
        self.interventions += k
        self.decisions += self.num_envs
        self.infeasible += int(infeasible.sum())
        self.last_intervention_rate = k / self.num_envs
        self.venv.step_async(out)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self._flags is not None:
            intervened, infeasible = self._flags
            for r, info in enumerate(infos):
                info["shield"] = {"intervened": bool(intervened[r]), "infeasible": bool(infeasible[r])}
            self._flags = None
        return obs, rewards, dones, infos

    def __getstate__(self) -> dict[str, Any]:  # pragma: no cover - SB3 pickles the policy, not the env
        raise TypeError("ShieldedVecEnv is not picklable (it holds the Rust batch shield)")
