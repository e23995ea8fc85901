"""A Gymnasium 1.x ``VectorEnv`` of the centralised env, backed by the Rust batch.

``gymnasium.make_vec("swarm_env/Swarm-v0", num_envs=E)`` builds it (the ids register it as
their ``vector_entry_point``). Each sub-env is :class:`swarm_env.SwarmGymEnv`: observation
``(N·D,)``, action ``(3N,)``, reward the mean over the drones, terminated on the first
crash, truncated at the time limit. Autoreset mode is **same-step**: the step that ends an
episode returns the first observation of the next one, with the last observation and info
in ``infos["final_obs"]`` / ``infos["final_info"]`` (masks ``infos["_final_obs"]``,
``infos["_final_info"]``). A final info holds, like the single env's last info, the episode's
``"metrics"`` and (when drones crashed) ``"causes"`` (agent name → cause), plus
``"episode_end"`` (mean return, length, crashed, collisions).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from swarm_env import _core
from swarm_env._render import RENDER_MODES, check_render_size
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import CAUSES, _check_seed

try:
    from gymnasium.vector import AutoresetMode

    _SAME_STEP: Any = AutoresetMode.SAME_STEP
except ImportError:  # pragma: no cover - gymnasium < 1.1
    _SAME_STEP = "SameStep"


Array = npt.NDArray[Any]


class SwarmVectorEnv(VectorEnv[Array, Array, Array]):
    # An instance attribute of VectorEnv (each instance sets its own, render_fps = 1 / Ts);
    # this class value is what gym.make_vec reads before construction.
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": RENDER_MODES,
        "render_fps": 10,
        "autoreset_mode": _SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 8,
        scenario: str | ScenarioConfig = "paper",
        render_mode: str | None = None,
        seed: int = 0,
        max_episode_steps: int | None = None,
        render_size: tuple[int, int] = (800, 400),
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        if max_episode_steps is not None:
            overrides.setdefault("episode_steps", int(max_episode_steps))
        self.config = make_config(scenario, **overrides)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.ts}
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self._render_size = check_render_size(render_size)
        seed = _check_seed(seed, self.num_envs)
        self._batch = _core.BatchEnv(self.config.to_json(), [seed + e for e in range(self.num_envs)])
        n, d = self._batch.n_drones, self._batch.obs_dim
        self.n_drones = n
        self.single_observation_space = spaces.Box(-1.0, 1.0, (n * d,), np.float32)
        self._action_dim = self._batch.action_dim
        self.single_action_space = spaces.Box(-1.0, 1.0, (self._action_dim * n,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            first = _check_seed(seed, self.num_envs)
            seeds = [first + e for e in range(self.num_envs)]
        else:
            if isinstance(seed, (bool, str, bytes)) or not hasattr(seed, "__len__"):
                raise TypeError(f"seed must be an int or a list of {self.num_envs} ints, got {seed!r}")
            seeds = [_check_seed(s, name=f"seed[{i}]") for i, s in enumerate(seed)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        super().reset(seed=seeds[0] if seeds is not None else None)
        obs = self._batch.reset(seeds)
        return obs.reshape(self.num_envs, -1), {}

    def step(self, actions: Any) -> tuple[Array, Array, Array, Array, dict[str, Any]]:
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            e = int(np.argmax(~np.isfinite(a).all(axis=1)))
            raise ValueError(f"actions of env {e} are not finite")
        obs, rew, term, trunc, ended = self._batch.step(a.reshape(-1, self._action_dim))
        n = self.n_drones
        rewards = rew.reshape(self.num_envs, n).mean(axis=1).astype(np.float64)
        terminated = np.asarray(term.reshape(self.num_envs, n).any(axis=1))
        truncated = np.asarray(trunc.reshape(self.num_envs, n).all(axis=1) & ~terminated)
        infos: dict[str, Any] = {}
        if ended:
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            mask = np.zeros(self.num_envs, dtype=bool)
            for e in ended:
                final_obs[e] = self._batch.final_observations(e).reshape(-1)
                info: dict[str, Any] = {
                    "episode_end": self._batch.episode_end(e),
                    "metrics": self._batch.final_metrics(e),
                }
                crashed = {f"drone_{i}": CAUSES[c] for i, c in enumerate(self._batch.final_causes(e)) if c}
                if crashed:
                    info["causes"] = crashed
                final_info[e] = info
                mask[e] = True
            infos = {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info, "_final_info": mask.copy()}
        return obs.reshape(self.num_envs, -1), rewards, terminated, truncated, infos

    def render(self) -> tuple[npt.NDArray[np.uint8], ...] | None:
        """One (H, W, 3) uint8 frame per sub-env (Gymnasium's ``VectorEnv.render`` contract, as
        ``SyncVectorEnv``), or None without a render mode."""
        if self.render_mode is None:
            return None
        return tuple(self._batch.render(e, *self._render_size) for e in range(self.num_envs))
