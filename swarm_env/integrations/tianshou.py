"""Tianshou's vector-env interface over the Rust batch: one row per drone, parameter sharing.

:class:`SwarmTianshouVecEnv` is what Tianshou's ``Collector`` takes in place of a
``DummyVectorEnv``: ``num_worlds × N`` rows (``len(env)``, ``env.env_num``), row e·N + i is
drone i of world e, every world stepped by one Rust call (the GIL released). One policy acts
for every drone (parameter sharing), so Tianshou's single-agent algorithms (PPO, SAC, …) train
the swarm through its documented ``Collector`` → ``Trainer`` path. Needs only ``tianshou`` (no
stable-baselines3); Tianshou 2.1 pins ``pandas < 3``, ``numba`` and ``virtualenv < 21``
(``pip install 'swarm-env[tianshou]'``).

Why not Tianshou's multi-agent manager over ``parallel_to_aec``: that path is turn-based (one
agent acts per env step). With simultaneous moves the parallel step's rewards land on the
transition of the last agent of each cycle — every other drone's transitions carry reward 0 —
and returns are bootstrapped across agents' interleaved transitions; the first crash ends the
whole AEC episode.

**Episode end** (SPEC §6, as :class:`~swarm_env.vector.SwarmVecEnv`): when any drone of a
world crashes, the episode ends for every row of that world — crashed rows
``terminated=True``, the others ``truncated=True`` (their own state is not terminal, so
Tianshou bootstraps them) — and at the time limit every row is ``truncated``. ``step`` returns a
done row's *final* observation as ``obs_next``; the batch has already reset the world in
Rust (the next seed of the world's own sequence), and the Collector's ``reset(env_id=…)`` of
the done rows returns the new episode's first observations. Every row's ``info`` holds
``"world"`` and ``"drone"``; a done row's also ``"episode_crashed"`` (did any drone of its
world crash: the episode's outcome).

**Subsets of rows.** ``step(action, id=rows)`` with fewer than every row (Tianshou's
``collect(n_episode=…)`` drops rows whose episode it no longer needs) steps every world and
gives the rows outside ``id`` a zero action; their results are kept for their next
``reset``. Train with ``collect(n_step=…)`` (every row, Tianshou's on-policy trainer does) and
evaluate with a reset before each collect (Tianshou's test collectors do).

**Seeding** (the evaluation protocol, :mod:`swarm_env.protocol`): ``seed=s`` (or ``seed(s)``,
or ``reset(seed=s)``) seeds world e with ``s + e`` at the next full reset; worlds that end
continue their own seed sequence. Training runs use seeds below
:data:`~swarm_env.protocol.EVAL_SEED_BASE`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from swarm_env import _core
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import _check_seed

__all__ = ["SwarmTianshouVecEnv"]


class SwarmTianshouVecEnv:
    """``num_worlds`` worlds × N drones as Tianshou's vector env (one row per drone).

    Observation and action spaces are the per-drone ones of :class:`swarm_env.SwarmParallelEnv`
    (``Box(-1, 1, (D,))`` and ``Box(-1, 1, (A,))``). ``reset`` returns ``(obs, infos)``,
    ``step`` returns ``(obs_next, rewards, terminated, truncated, infos)``, each with one
    entry per requested row (``infos`` an object array of dicts), as Tianshou's
    ``BaseVectorEnv``.

    Args:
        num_worlds: worlds stepped together (rows = ``num_worlds × N``).
        scenario: a preset name of :data:`swarm_env.config.PRESETS` or a ``ScenarioConfig``.
        seed: world e is seeded with ``seed + e`` at the first reset.
        **overrides: scenario fields to override (as :func:`swarm_env.config.make_config`).
    """

    is_async = False

    def __init__(
        self,
        num_worlds: int = 16,
        scenario: str | ScenarioConfig = "random",
        seed: int = 0,
        **overrides: Any,
    ) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        self.config = make_config(scenario, **overrides)
        self.num_worlds = int(num_worlds)
        self._seed = _check_seed(seed, self.num_worlds)
        self.batch = _core.BatchEnv(self.config.to_json(), [self._seed + e for e in range(self.num_worlds)])
        self.n_drones = self.batch.n_drones
        self.env_num = self.batch.rows
        self.observation_space = spaces.Box(-1.0, 1.0, (self.batch.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.batch.action_dim,), np.float32)
        self.waiting_id: list[int] = []
        self._next_seed: int | None = self._seed
        # The current observation of every row (after a world's auto-reset: its new episode's).
        self._obs = self.batch.observations()
        # Rows whose episode ended and that the caller has not reset yet.
        self._pending = np.zeros(self.env_num, dtype=bool)
        self._closed = False

    def __len__(self) -> int:
        return self.env_num

    def _rows(self, ids: int | Sequence[int] | np.ndarray | None, name: str) -> np.ndarray:
        if ids is None:
            return np.arange(self.env_num)
        rows = np.atleast_1d(np.asarray(ids))
        if rows.dtype.kind not in "iu" or rows.ndim != 1:
            raise TypeError(f"{name} must be an int or a 1-D sequence of ints, got {ids!r}")
        bad = (rows < 0) | (rows >= self.env_num)
        if bad.any():
            raise ValueError(f"{name} must be rows in [0, {self.env_num}), got {int(rows[bad][0])}")
        if len(np.unique(rows)) != len(rows):
            raise ValueError(f"{name} lists a row twice: {rows.tolist()}")
        return rows.astype(np.int64)

    def _infos(self, rows: np.ndarray) -> np.ndarray:
        infos = np.empty(len(rows), dtype=object)
        for k, r in enumerate(rows):
            infos[k] = {"world": int(r) // self.n_drones, "drone": int(r) % self.n_drones}
        return infos

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seeds world e with ``seed + e`` at the next full reset; returns each row's seed."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
        self._next_seed = _check_seed(seed, self.num_worlds)
        return [self._next_seed + r // self.n_drones for r in range(self.env_num)]

    def reset(
        self,
        env_id: int | Sequence[int] | np.ndarray | None = None,
        seed: int | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``env_id=None``: resets every world (seeded by ``seed`` or the last ``seed(s)``, else
        continuing each world's sequence). With ``env_id``: the rows must have ended since
        their last reset (the batch has reset their worlds); returns their new episode's first
        observations."""
        self._check_open()
        if env_id is None:
            if seed is not None:
                self.seed(seed)
            s = self._next_seed
            seeds = None if s is None else [s + e for e in range(self.num_worlds)]
            self._obs = self.batch.reset(seeds)
            self._next_seed = None
            self._pending[:] = False
            rows = np.arange(self.env_num)
        else:
            if seed is not None:
                raise ValueError("seed applies to a full reset only (env_id=None)")
            rows = self._rows(env_id, "env_id")
            running = rows[~self._pending[rows]]
            if len(running):
                r = int(running[0])
                raise ValueError(
                    f"env_id {r} (world {r // self.n_drones}, drone_{r % self.n_drones}) is mid-episode: "
                    "a row resets when its world's episode ends (reset(env_id=None) resets every world)"
                )
            self._pending[rows] = False
        return self._obs[rows], self._infos(rows)  # fancy indexing: a copy

    def step(
        self, action: np.ndarray, id: int | Sequence[int] | np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Steps every world; ``action`` has one row per entry of ``id`` (default: every row)."""
        self._check_open()
        rows = self._rows(id, "id")
        k = self.action_space.shape[0]
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (len(rows), k):
            raise ValueError(f"action must have shape ({len(rows)}, {k}) for {len(rows)} rows, got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            r = int(rows[np.argmax(bad)])
            raise ValueError(f"action of row {r} (world {r // self.n_drones}, drone_{r % self.n_drones}) is not finite")
        if self._pending[rows].any():
            r = int(rows[self._pending[rows]][0])
            raise ValueError(f"row {r} ended its episode: reset(env_id=[{r}]) before stepping it")
        full = np.zeros((self.env_num, k), dtype=np.float32)
        full[rows] = np.clip(a, -1.0, 1.0)
        obs, rewards, terminated, truncated, ended = self.batch.step(full)
        self._obs = obs
        # obs_next differs from the current observations only in the rows of ended worlds.
        obs_next = obs.copy() if len(ended) else obs
        n = self.n_drones
        crashed = {}
        for e in ended:
            obs_next[e * n : (e + 1) * n] = self.batch.final_observations(e)
            self._pending[e * n : (e + 1) * n] = True
            crashed[int(e)] = bool(terminated[e * n : (e + 1) * n].any())
        infos = self._infos(rows)
        for k_, r in enumerate(rows):
            e = int(r) // n
            if e in crashed:
                infos[k_]["episode_crashed"] = crashed[e]
        return obs_next[rows], rewards[rows], terminated[rows], truncated[rows], infos

    def render(self, **kwargs: Any) -> list[np.ndarray]:
        """World 0 as an (H, W, 3) frame, in a one-element list (as Tianshou's vector envs)."""
        return [self.batch.render(0)]

    def close(self) -> None:
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the env is closed")
