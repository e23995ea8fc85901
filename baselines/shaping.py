"""Potential-based reward shaping on the predicted conflict (training only).

The potential of a drone's observation (conflict features on: per visible obstacle slot the
time to closest approach t* ∈ [0, 5 s] and the predicted miss vector m at t*)::

    Φ(o) = −w · Σ_visible  max(0, 1 − ‖m‖ / d0)² · (1 − t* / T)      T = 5 s (the feature's cap)

and each step adds F = γ·Φ(o') − Φ(o) to the env's reward (Ng, Harada & Russell 1999:
potential-based shaping leaves the optimal policies unchanged). At an episode's end Φ(o') is
the potential of ``terminal_observation`` when the row was truncated (bootstrapped, so the
state is not terminal) and 0 when the drone itself crashed. Evaluation never sees the shaping:
the env's reward and metrics are unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

#: Cap of the conflict features' time to closest approach, s (env/observation.rs CONFLICT_TIME_CAP_S).
T_CAP_S = 5.0
#: Scale of the predicted miss vector, m (env/observation.rs CONFLICT_MISS_SCALE).
MISS_SCALE_M = 10.0


def conflict_potential(obs: np.ndarray, prefix: int, slots: int, weight: float, d0_m: float) -> np.ndarray:
    """Φ of each row of ``obs`` (rows, ≥ prefix + 14·slots): see the module docstring."""
    blocks = np.asarray(obs, np.float64)[:, prefix : prefix + 14 * slots].reshape(len(obs), slots, 14)
    visible = blocks[:, :, 9] > 0.5
    t = blocks[:, :, 10] * T_CAP_S
    miss = np.linalg.norm(blocks[:, :, 11:14] * MISS_SCALE_M, axis=2)
    danger = np.maximum(0.0, 1.0 - miss / d0_m) ** 2 * (1.0 - t / T_CAP_S)
    return -weight * np.where(visible, danger, 0.0).sum(axis=1)


class ConflictShaping(VecEnvWrapper):
    """Adds γ·Φ(o') − Φ(o) to every row's reward (``swarm_env.vector.SwarmVecEnv`` with
    conflict features, possibly under wrappers that keep its observations)."""

    def __init__(self, venv: Any, prefix: int, slots: int, weight: float, d0_m: float, gamma: float) -> None:
        super().__init__(venv)
        if weight < 0 or d0_m <= 0 or not 0 < gamma <= 1:
            raise ValueError(f"shaping needs weight ≥ 0, d0 > 0 and γ in (0, 1], got {weight}, {d0_m}, {gamma}")
        self.prefix, self.slots, self.weight, self.d0, self.gamma = prefix, slots, weight, d0_m, gamma
        self._phi: np.ndarray | None = None

    def _potential(self, obs: np.ndarray) -> np.ndarray:
        return conflict_potential(obs, self.prefix, self.slots, self.weight, self.d0)

    def reset(self):
        obs = self.venv.reset()
        self._phi = self._potential(obs)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi_next = self._potential(obs)
        target = phi_next.copy()
        for r in np.flatnonzero(dones):
            info = infos[r]
            if info.get("TimeLimit.truncated", False):
                target[r] = self._potential(info["terminal_observation"][None, :])[0]
            else:
                target[r] = 0.0
        assert self._phi is not None, "step before reset"
        shaped = rewards + (self.gamma * target - self._phi).astype(np.float32)
        self._phi = phi_next
        return obs, shaped.astype(np.float32), dones, infos
