"""A safety shield usable around any policy.

Each step the shield minimally changes the proposed normalised actions of every live drone so
that the predicted separation from the obstacle *estimates* (the Kalman filters, never the
true obstacle states) and from neighbouring drones stays above a margin over a short
look-ahead. It is one small convex QP per drone that needs it (Clarabel, in Rust,
``rust/swarm-core/src/control/shield.rs``, whose module docs give the formulation); a safe proposal
passes through bit-unchanged and no solver runs.

* :class:`ShieldConfig` — the parameters (validated by the Rust core; errors name
  ``shield.<field>``).
* :class:`SafetyShield` — ``filter_core(core_env, actions)`` for any evaluator, and
  :meth:`SafetyShield.wrap` for the three env faces:
* :class:`ShieldedParallelEnv` (PettingZoo ``ParallelEnv``), :class:`ShieldedGymEnv`
  (Gymnasium centralised env), :class:`ShieldedVecEnv` (SB3 ``VecEnvWrapper`` over
  :class:`swarm_env.vector.SwarmVecEnv`, for training). Each reports per-drone
  ``{"intervened": bool, "infeasible": bool}`` in its infos under ``"shield"`` and exposes
  ``interventions``, ``decisions`` and ``intervention_rate``.
* :func:`evaluate_shield` — shielded vs unshielded episodes of simple policies (the README
  figures; ``python scripts/shield_eval.py``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from pettingzoo import ParallelEnv

from swarm_env import _core
from swarm_env.config import ScenarioConfig, _coerce, make_config


@dataclass(frozen=True)
class ShieldConfig:
    """Parameters of the safety shield. Distances are 3-D, centre to centre, in metres."""

    horizon_steps: int = 10
    """H, look-ahead in control steps over which the action is held (10 = 1 s at Ts = 0.1 s)."""
    obstacle_margin_m: float = 2.5
    """d_safe: predicted distance to every obstacle estimate kept ≥ this (contact radius: 1 m)."""
    drone_margin_m: float = 1.0
    """Predicted distance to every live neighbour kept ≥ this (contact: 0.5 m)."""
    activation_band_m: float = 1.0
    """Pairs whose proposed predicted distance is within this of the margin enter the QP."""
    covariance_sigmas: float = 1.0
    """κ: the obstacle margin grows by κ·σ(l), σ(l) the filter's l-step position std (m)."""
    neighbors: bool = True
    """Keep the separation from other drones too."""
    neighbor_range_m: float = 10.0
    """Only neighbours currently closer than this are considered."""
    max_constraints: int = 64
    """Cap on the barrier constraints of one QP (the closest pairs are kept)."""
    slack_penalty: float = 1000.0
    """ρ, cost per metre of constraint violation, in units of ‖Δa‖² (exact penalty)."""
    max_rounds: int = 3
    """QP solves per drone and step at most (each further solve adds the pairs the last one violates)."""
    actuator_lag_s: float = 0.0
    """τ of a first-order lag from the command to the achieved acceleration, s (0: the point mass,
    which applies a command at once). With τ > 0 the look-ahead starts from the acceleration the
    drone achieved in the last step, and the gap to the held command decays as e^(−t/τ): a
    quadrotor's flight controller must first turn its thrust axis."""
    escape_search: bool = False
    """When no action keeps every barrier on the proposal's side (the QP stays infeasible), also
    solve with each obstacle's barrier turned to pass it on each side in turn (±x, ±y, ±z, across
    the relative velocity) and keep the action whose predicted path enters the balls least
    (False: the proposal's side only)."""

    def __post_init__(self) -> None:
        _coerce(self, "shield.")  # bool fields too (shield.neighbors)
        _core.validate_shield_config(self.to_json())

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))


def _as_config(config: ShieldConfig | dict[str, Any] | None) -> ShieldConfig:
    if config is None:
        return ShieldConfig()
    if isinstance(config, ShieldConfig):
        return config
    if isinstance(config, dict):
        return ShieldConfig(**config)
    raise TypeError(f"config must be a ShieldConfig, a dict or None, got {type(config).__name__}")


def _actions_array(actions: Any, rows: int, name: str = "actions") -> np.ndarray:
    """(rows, 3) float32 C-contiguous copy of ``actions`` (a flat (3·rows,) is accepted), or a
    ValueError naming the argument."""
    try:
        a = np.array(actions, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} is not a numeric array: {actions!r}") from e
    if a.shape == (3 * rows,):
        a = a.reshape(rows, 3)
    if a.shape != (rows, 3):
        raise ValueError(f"{name} must have shape ({rows}, 3), got {a.shape}")
    return np.ascontiguousarray(a)


class _Counting:
    """Intervention counters shared by the shield and its wrappers."""

    interventions: int
    decisions: int
    infeasible: int

    def _init_counts(self) -> None:
        self.interventions = 0
        self.decisions = 0
        self.infeasible = 0

    def _count(self, intervened: np.ndarray, infeasible: np.ndarray, live: np.ndarray) -> None:
        self.decisions += int(live.sum())
        self.interventions += int((intervened & live).sum())
        self.infeasible += int((infeasible & live).sum())

    @property
    def intervention_rate(self) -> float:
        """Interventions per live drone decision so far (0 before the first)."""
        return self.interventions / self.decisions if self.decisions else 0.0

    def reset_stats(self) -> None:
        self._init_counts()


class SafetyShield(_Counting):
    """The shield for single worlds (a ``_core.CoreEnv``: ``ParallelEnv.core``,
    ``SwarmGymEnv.core``).

    ``filter_core(core, actions)`` takes the proposed normalised actions ``(N, 3)`` (or a flat
    ``(3N,)``) for the env's current state and returns ``(actions (N, 3) float32, intervened
    (N,) bool, infeasible (N,) bool)``. Rows of crashed drones are returned unchanged and not
    counted. ``interventions`` / ``decisions`` / ``intervention_rate`` / ``infeasible`` count
    live drone decisions since construction (or :meth:`reset_stats`).
    """

    def __init__(self, config: ShieldConfig | dict[str, Any] | None = None) -> None:
        self.config = _as_config(config)
        self._shield: _core.Shield | None = None
        self._init_counts()

    def filter_core(self, core: _core.CoreEnv, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not isinstance(core, _core.CoreEnv):
            raise TypeError(f"core must be a swarm_env._core.CoreEnv (env.core), got {type(core).__name__}")
        a = _actions_array(actions, core.n_drones)
        if self._shield is None:
            self._shield = _core.Shield(self.config.to_json(), core)
        out, intervened, infeasible = self._shield.filter(core, a)
        self._count(intervened, infeasible, np.asarray(core.alive(), dtype=bool))
        return out, intervened, infeasible

    def wrap(self, env: Any) -> Any:
        """The shielded form of ``env``: a PettingZoo ParallelEnv (with ``.core``), a Gymnasium
        swarm env, or an SB3 VecEnv over :class:`~swarm_env.vector.SwarmVecEnv`."""
        if isinstance(env, ParallelEnv):
            return ShieldedParallelEnv(env, self)
        if isinstance(env, gym.Env):
            return ShieldedGymEnv(env, self)
        try:
            from stable_baselines3.common.vec_env.base_vec_env import VecEnv
        except ImportError:  # pragma: no cover - without the rl extra nothing is an SB3 VecEnv
            pass
        else:
            if isinstance(env, VecEnv):
                from swarm_env.vector import ShieldedVecEnv

                return ShieldedVecEnv(env, self.config)
        raise TypeError(f"cannot shield {type(env).__name__}: expected a ParallelEnv, a gymnasium Env or an SB3 VecEnv")

    def __getstate__(self) -> dict[str, Any]:
        d = self.__dict__.copy()
        d["_shield"] = None  # rebuilt on first use (it holds only scratch buffers)
        return d


def _core_of(env: Any) -> _core.CoreEnv:
    """The env's core, which must take acceleration actions (the shield filters those)."""
    for obj in (env, getattr(env, "unwrapped", None)):
        core = getattr(obj, "core", None) if obj is not None else None
        if isinstance(core, _core.CoreEnv):
            if core.action_dim != 3:
                raise ValueError(
                    'the shield filters acceleration actions: dynamics.action must be "acceleration", '
                    f"the env's actions have {core.action_dim} entries"
                )
            return core
    raise TypeError(f"expected a swarm_env env with a .core (CoreEnv), got {type(env).__name__}")


AnyParallelEnv = ParallelEnv[str, npt.NDArray[Any], Any]
"""A PettingZoo ParallelEnv of the swarm (agents by name, array observations)."""


class ShieldedParallelEnv(AnyParallelEnv):
    """A PettingZoo ``ParallelEnv`` whose actions pass through a :class:`SafetyShield`.

    Same spaces, agents, observations, rewards and ends as the wrapped env; every step's
    ``infos[agent]["shield"]`` is ``{"intervened": bool, "infeasible": bool}``. Counters:
    ``interventions``, ``decisions``, ``intervention_rate`` (those of the shield)."""

    def __init__(self, env: AnyParallelEnv, shield: SafetyShield | ShieldConfig | dict[str, Any] | None = None) -> None:
        self.env = env
        self.shield = shield if isinstance(shield, SafetyShield) else SafetyShield(shield)
        self._core = _core_of(env)
        self.metadata = dict(getattr(env, "metadata", {}))
        self.metadata["name"] = f"shielded_{self.metadata.get('name', 'env')}"
        self.possible_agents = env.possible_agents
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.render_mode = getattr(env, "render_mode", None)
        if hasattr(env, "state_space"):
            self.state_space = env.state_space

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @agents.setter
    def agents(self, value: list[str]) -> None:
        self.env.agents = value

    @property
    def observation_spaces(self) -> dict[str, gym.spaces.Space[npt.NDArray[Any]]]:
        return self.env.observation_spaces

    @observation_spaces.setter
    def observation_spaces(self, value: dict[str, gym.spaces.Space[npt.NDArray[Any]]]) -> None:
        self.env.observation_spaces = value

    @property
    def action_spaces(self) -> dict[str, gym.spaces.Space[Any]]:
        return self.env.action_spaces

    @action_spaces.setter
    def action_spaces(self, value: dict[str, gym.spaces.Space[Any]]) -> None:
        self.env.action_spaces = value

    def observation_space(self, agent: str) -> gym.spaces.Space[npt.NDArray[Any]]:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> gym.spaces.Space[Any]:
        return self.env.action_space(agent)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, npt.NDArray[Any]], dict[str, dict[str, Any]]]:
        return self.env.reset(seed=seed, options=options)

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, npt.NDArray[Any]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if not self._core.started or not self.env.agents:
            return self.env.step(actions)  # raises the env's RuntimeError
        n = len(self.possible_agents)
        buf = np.zeros((n, 3), np.float32)
        live = set(self.env.agents)
        for agent, a in actions.items():
            i = self._index.get(agent)
            if i is None:
                raise ValueError(
                    f"unknown agent {agent!r}; agents are {self.possible_agents[0]} … {self.possible_agents[-1]}"
                )
            if agent not in live:
                continue
            try:
                row = np.asarray(a, dtype=np.float32)
            except (TypeError, ValueError) as e:
                raise ValueError(f"action of {agent} is not a numeric array: {a!r}") from e
            if row.shape != (3,):
                raise ValueError(f"action of {agent} must have shape (3,), got {row.shape}")
            if not np.isfinite(row).all():
                raise ValueError(f"action of {agent} is not finite: {row}")
            buf[i] = row
        missing = [a for a in self.env.agents if a not in actions]
        if missing:
            raise ValueError(f"missing actions for live agents {missing}")
        out, intervened, infeasible = self.shield.filter_core(self._core, buf)
        filtered = {a: (out[self._index[a]] if a in live else actions[a]) for a in actions}
        obs, rew, term, trunc, infos = self.env.step(filtered)
        for a in infos:
            i = self._index[a]
            infos[a]["shield"] = {"intervened": bool(intervened[i]), "infeasible": bool(infeasible[i])}
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self) -> np.ndarray | str | list[Any] | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def metrics(self) -> dict[str, Any]:
        """The episode's metrics so far (those of the wrapped env's core)."""
        return self._core.metrics()

    @property
    def core(self) -> _core.CoreEnv:
        return self._core

    @property
    def unwrapped(self) -> AnyParallelEnv:
        return self.env.unwrapped

    @property
    def interventions(self) -> int:
        return self.shield.interventions

    @property
    def decisions(self) -> int:
        return self.shield.decisions

    @property
    def intervention_rate(self) -> float:
        return self.shield.intervention_rate


Array = npt.NDArray[Any]


class ShieldedGymEnv(gym.Wrapper[Array, Array, Array, Array], gym.utils.RecordConstructorArgs):
    """A Gymnasium wrapper of the centralised swarm env (``SwarmGymEnv``, or ``gym.make`` of a
    swarm id) whose flat ``(3N,)`` action passes through a :class:`SafetyShield`.

    ``info["shield"]`` holds ``intervened`` and ``infeasible`` (bool arrays, one per drone)
    and ``interventions`` (int, this step). Counters: ``interventions``, ``decisions``,
    ``intervention_rate``."""

    def __init__(self, env: Any, shield: SafetyShield | ShieldConfig | dict[str, Any] | None = None) -> None:
        shield = shield if isinstance(shield, SafetyShield) else SafetyShield(shield)
        # Recorded so that gym.make / check_env can recreate the wrapper (a fresh shield).
        gym.utils.RecordConstructorArgs.__init__(self, shield=shield.config)
        gym.Wrapper.__init__(self, env)
        self.shield = shield
        self._core = _core_of(env)

    def step(self, action: Any) -> tuple[Array, SupportsFloat, bool, bool, dict[str, Any]]:
        a = _actions_array(action, self._core.n_drones, "action")
        if not np.isfinite(a).all():
            raise ValueError(f"action is not finite: {a.reshape(-1)}")
        if not self._core.started or self._core.done:
            return self.env.step(a.reshape(-1))  # raises the env's RuntimeError
        out, intervened, infeasible = self.shield.filter_core(self._core, a)
        obs, reward, terminated, truncated, info = self.env.step(out.reshape(-1))
        info["shield"] = {
            "intervened": intervened,
            "infeasible": infeasible,
            "interventions": int(intervened.sum()),
        }
        return obs, reward, terminated, truncated, info

    @property
    def interventions(self) -> int:
        return self.shield.interventions

    @property
    def decisions(self) -> int:
        return self.shield.decisions

    @property
    def intervention_rate(self) -> float:
        return self.shield.intervention_rate


def __getattr__(name: str) -> Any:
    # ShieldedVecEnv lives in swarm_env.vector (it needs stable-baselines3, hence torch): importing
    # swarm_env or this module must not pull the RL stack in.
    if name == "ShieldedVecEnv":
        from swarm_env.vector import ShieldedVecEnv

        return ShieldedVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- measurement ------------------------------------------------------------------------------

PolicyFn = Callable[[_core.CoreEnv, np.random.Generator], np.ndarray]


def _zero_policy(core: _core.CoreEnv, rng: np.random.Generator) -> np.ndarray:
    return np.zeros((core.n_drones, 3), np.float32)


def _random_policy(core: _core.CoreEnv, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (core.n_drones, 3)).astype(np.float32)


SIMPLE_POLICIES = ("zero", "random", "repulsion")
"""Policies of :func:`evaluate_shield`: zero accelerations (the formation cruises straight),
uniform random actions, and the expert's repulsion-only ablation (PD to the slot plus
repulsion)."""


def evaluate_shield(
    policy: str = "random",
    shield: ShieldConfig | dict[str, Any] | None = None,
    *,
    shielded: bool = True,
    scenario: str | ScenarioConfig = "random",
    episodes: int = 100,
    seed: int = 0,
    **overrides: Any,
) -> dict[str, Any]:
    """Runs ``episodes`` episodes (seeds ``seed …``) of a simple policy with or without the
    shield, the way the expert is evaluated (a crash ends that drone, the others fly on).
    Returns the collision rate (episodes with any contact), contacts, crash rate, mean
    minimum continuous obstacle distance, the shield's intervention and infeasible rates
    (per live drone decision) and its cost per 12-drone step (µs, mean, wall clock)."""
    if policy not in SIMPLE_POLICIES:
        raise ValueError(f"policy must be one of {SIMPLE_POLICIES}, got {policy!r}")
    cfg = make_config(scenario, **overrides)
    sh = SafetyShield(shield)
    coll = crashed = contacts = 0
    min_d: list[float] = []
    t_filter, n_filter = 0.0, 0
    for s in range(seed, seed + episodes):
        core = _core.CoreEnv(cfg.to_json(), s)
        core.reset(s)
        rng = np.random.default_rng(s)
        expert = None
        if policy == "repulsion":
            from swarm_env.expert import expert_config

            expert = _core.Expert(expert_config("repulsion").to_json(), core)
        while not core.done:
            if expert is not None:
                a = expert.act(core)
            elif policy == "zero":
                a = _zero_policy(core, rng)
            else:
                a = _random_policy(core, rng)
            if shielded:
                t0 = time.perf_counter()
                a, _, _ = sh.filter_core(core, a)
                t_filter += time.perf_counter() - t0
                n_filter += 1
            core.step(a)
        m = core.metrics()
        contacts += int(m["collisions"])
        coll += int(m["collisions"] > 0)
        crashed += int(m["survivors"] < core.n_drones)
        min_d.append(float(m["min_obstacle_distance_continuous_m"]))
    return {
        "policy": policy,
        "shielded": shielded,
        "episodes": episodes,
        "collision_rate": coll / episodes,
        "contacts": contacts,
        "crash_rate": crashed / episodes,
        "min_obstacle_distance_continuous_m": float(np.mean(min_d)),
        "intervention_rate": sh.intervention_rate if shielded else 0.0,
        "infeasible_rate": sh.infeasible / sh.decisions if shielded and sh.decisions else 0.0,
        "shield_us_per_step": 1e6 * t_filter / n_filter if n_filter else 0.0,
    }
