"""The Gymnasium centralised single-agent face: one policy commands every drone."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from swarm_env import _core
from swarm_env._render import RENDER_MODES, RenderMixin
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import CAUSES, _check_seed, _initial_seed


class SwarmGymEnv(RenderMixin, gym.Env[npt.NDArray[np.float32], npt.NDArray[np.float32]]):
    """The swarm as one centralised agent (Gymnasium API).

    ## Description
    The same world as :class:`swarm_env.SwarmParallelEnv` (see its docstring for the physics,
    sensing and per-drone features), with one agent that commands all N drones.

    ## Action Space
    ``Box(-1, 1, (A·N,), float32)``: drone i's normalised action in ``action[A·i:A·i+A]`` —
    with the default ``acceleration`` level (A = 3) u_xy = a_xy·6 m/s² projected on the disc,
    u_z = a_z·3 m/s²; the quadrotor's other levels take A = 4 (see the ParallelEnv's action
    table). Finite values outside [-1, 1] are clipped, NaN/inf raise ``ValueError``.

    ## Observation Space
    ``Box(-1, 1, (N·D,), float32)``: the N per-drone observations of the ParallelEnv,
    concatenated in drone order (paper: 12 × 68 = 816). Rows of drones that crashed earlier
    are zero.

    ## Rewards
    The mean over the drones acting in the step of their per-drone rewards (formation,
    obstacle proximity, separation, effort; −100 for a crashing drone).

    ## Starting State
    As the ParallelEnv: drones in their slots at cruise velocity, filters from a first
    measurement.

    ## Episode End
    **Terminated** when any drone crashes (a centralised policy has no partial episodes; the
    cause is in ``info["causes"]``). **Truncated** at ``episode_steps`` (160 unless
    overridden, e.g. ``gym.make(id, episode_steps=200)``); the registered ids carry no
    ``TimeLimit``: the env ends its own episodes. The final step's ``info["metrics"]`` holds
    the episode metrics. Stepping a finished episode raises ``RuntimeError``.

    ## Arguments
    ``gym.make("swarm_env/Swarm-v0", render_mode=None, seed=None, render_size=(800, 400), **overrides)``
    with the same ``scenario`` / ``overrides`` as the ParallelEnv
    (``swarm_env/SwarmRandom-v0`` uses ``scenario="random"``).
    """

    # An instance attribute of gymnasium.Env (each instance sets its own, render_fps = 1 / Ts);
    # this class value is what gym.make reads before construction.
    metadata: dict[str, Any] = {"name": "swarm_v0", "render_modes": RENDER_MODES, "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | ScenarioConfig = "paper",
        render_mode: str | None = None,
        *,
        seed: int | None = None,
        render_size: tuple[int, int] = (800, 400),
        **overrides: Any,
    ) -> None:
        self._init_render(render_mode, render_size)
        self.config: ScenarioConfig = make_config(scenario, **overrides)
        self._core = _core.CoreEnv(self.config.to_json(), _initial_seed(seed))
        # One frame per control step: real time at 1 / Ts frames per second.
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.ts}
        self.n_drones = self._core.n_drones
        d = self._core.obs_dim
        self.action_dim = self._core.action_dim
        self.action_space = spaces.Box(-1.0, 1.0, (self.action_dim * self.n_drones,), np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (self.n_drones * d,), np.float32)
        self._ended = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Starts an episode: ``(observation (N·D,) float32, {})``. ``seed`` reseeds every
        stream of the world (Gymnasium's rule); without it the episode continues the sequence."""
        seed = None if seed is None else _check_seed(seed)  # TypeError / ValueError before Gymnasium's own check
        super().reset(seed=seed)
        obs = self._core.reset(seed)
        self._ended = False
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), {}

    def step(self, action: Any) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Applies the flat ``(A·N,)`` action (A = 3, or 4 at the quadrotor's other levels): ``(observation, reward, terminated, truncated,
        info)`` as described in the class docstring (``info["metrics"]`` at the end)."""
        if self._ended:
            raise RuntimeError("step() called before reset() or after the episode ended; call reset()")
        try:
            a = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError) as e:
            raise ValueError(f"action is not a numeric array: {action!r}") from e
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        obs, rew, term, trunc, acting, causes = self._core.step(a.reshape(self.n_drones, self.action_dim))
        n_act = sum(acting)
        reward = float(sum(r for r, on in zip(rew, acting) if on) / max(n_act, 1))
        terminated = bool(any(term))
        truncated = bool(not terminated and any(trunc))
        info: dict[str, Any] = {}
        crashed = {f"drone_{i}": CAUSES[c] for i, c in enumerate(causes) if c}
        if crashed:
            info["causes"] = crashed
        if terminated or truncated or self._core.done:
            self._ended = True
            info["metrics"] = self._core.metrics()
            truncated = truncated or not terminated
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), reward, terminated, truncated, info

    def state(self) -> npt.NDArray[np.float32]:
        """The global state (see the ParallelEnv docstring)."""
        return self._core.state()

    @property
    def core(self) -> _core.CoreEnv:
        return self._core
