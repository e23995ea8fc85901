"""Trainer-facing vector envs over the Rust batch (many worlds stepped in one call).

* :class:`SwarmVecEnv` — a stable-baselines3 ``VecEnv`` with **one row per drone** across
  all worlds (parameter sharing): ``num_envs = num_worlds × N``. Needs stable-baselines3
  (``pip install swarm-env[rl]``).

Episode end (SPEC §6): when any drone of a world crashes, the episode ends for every row of
that world — crashed rows with ``done=True`` and ``TimeLimit.truncated=False``, the other rows
with ``done=True`` and ``TimeLimit.truncated=True`` (their own state is not terminal, so SB3
bootstraps them) — and the world resets inside Rust. No row ever reports a fake transition of
a dead drone. At the time limit every row is done with ``TimeLimit.truncated=True``. Every
done row carries ``infos[i]["terminal_observation"]``. ``seed(s)`` seeds world e with
``s + e`` at the next ``reset()``; worlds that end are reset with the next seed of their own
sequence, so a run is reproducible from its seeds.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces

from swarm_env import _core
from swarm_env._render import RENDER_MODES, HumanViewer
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import _check_seed

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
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
        **overrides: Any,
    ) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.config = make_config(scenario, **overrides)
        self.num_worlds = int(num_worlds)
        self.render_mode = render_mode
        self._render_size = (int(render_size[0]), int(render_size[1]))
        self._viewer: HumanViewer | None = None
        seed = _check_seed(seed, self.num_worlds)
        self._world_seeds = [seed + e for e in range(self.num_worlds)]
        self.batch = _core.BatchEnv(self.config.to_json(), self._world_seeds)
        self.n_drones = self.batch.n_drones
        d = self.batch.obs_dim
        super().__init__(
            num_envs=self.batch.rows,
            observation_space=spaces.Box(-1.0, 1.0, (d,), np.float32),
            action_space=spaces.Box(-1.0, 1.0, (3,), np.float32),
        )
        self._actions: np.ndarray | None = None

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seeds = None
        if self._seeds[0] is not None:
            seeds = [int(self._seeds[e * self.n_drones]) for e in range(self.num_worlds)]
        obs = self.batch.reset(seeds)
        self._reset_seeds()
        self._reset_options()
        return obs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds world e with ``seed + e`` at the next reset; returns the seed of each row."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
        seed = _check_seed(seed, self.num_worlds)
        self._seeds = [seed + r // self.n_drones for r in range(self.num_envs)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float32)
        if a.shape == (self.num_envs * 3,):
            a = a.reshape(self.num_envs, 3)
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(
                f"action of row {r} (world {r // self.n_drones}, drone_{r % self.n_drones}) is not finite: {a[r]}"
            )
        self._actions = a

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, rewards, terminated, truncated, ended = self.batch.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        n = self.n_drones
        for e in ended:
            final = self.batch.final_observations(e)
            for i in range(n):
                r = e * n + i
                infos[r]["terminal_observation"] = final[i]
                infos[r]["TimeLimit.truncated"] = bool(truncated[r] and not terminated[r])
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        idx = list(self._get_indices(indices))
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.batch.render(0, *self._render_size)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """World 0 as an (H, W, 3) frame (``rgb_array``) or in a window (``human``)."""
        mode = mode or self.render_mode
        if mode is None:
            import warnings

            warnings.warn("render() called without a render_mode")
            return None
        frame = self.batch.render(0, *self._render_size)
        if mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(10)
        self._viewer.show(frame)
        return None

    # -- extras -----------------------------------------------------------------------------
    def world_metrics(self, e: int = 0) -> dict[str, Any]:
        """Metrics of world e's current episode."""
        return self.batch.world_metrics(e)
