"""One evaluation episode of a learned policy: the loop shared by the SB3 and RLlib runners.

:func:`fly_episode` flies a reset ParallelEnv with a decision function, as the expert is
evaluated (a crash ends that drone, the others fly on), optionally through a safety shield,
and returns the episode's metrics with the inference time per step (and the shield's
intervention counts). :class:`EpisodeRunner` is the base of the callable episode runners
:func:`swarm_env.evaluate.evaluate` takes as ``episode_fn``
(:class:`swarm_env.integrations.sb3.SB3Policy`, :class:`swarm_env.integrations.rllib_policy.RllibPolicy`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import swarm_env
from swarm_env.config import ScenarioConfig

#: Maps the current per-drone observations (N, D) to actions (N, 3) in [-1, 1].
Decide = Callable[[np.ndarray], np.ndarray]

#: A torch MLP copied for numpy: ("linear", Wᵀ, b), ("tanh", None, None) or ("relu", None, None).
Layers = list[tuple[str, Any, Any]]


def numpy_layers(modules: Any, owner: str) -> Layers:
    """The torch ``nn.Linear`` / ``nn.Tanh`` / ``nn.ReLU`` sequence ``modules`` as numpy
    layers for :func:`numpy_forward`; any other layer raises ``TypeError`` naming ``owner``."""
    from torch import nn

    layers: Layers = []
    for m in modules:
        if isinstance(m, nn.Linear):
            layers.append(("linear", m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()))
        elif isinstance(m, nn.Tanh):
            layers.append(("tanh", None, None))
        elif isinstance(m, nn.ReLU):
            layers.append(("relu", None, None))
        else:
            raise TypeError(f"{owner}: unsupported layer {m!r}")
    return layers


def numpy_forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """The MLP of :func:`numpy_layers` applied to ``x`` (float32 rows)."""
    for kind, w, b in layers:
        if kind == "linear":
            x = x @ w + b
        elif kind == "tanh":
            x = np.tanh(x)
        else:
            x = np.maximum(x, 0.0)
    return x


def fly_episode(env: Any, decide: Decide, shield: Any = None) -> dict[str, Any]:
    """Flies ``env`` (a :class:`swarm_env.SwarmParallelEnv`, already reset) to its end.

    ``decide`` gets the core's observations each step; its time (and the shield's, when
    given) is ``inference_us_per_step``. With a :class:`swarm_env.shield.SafetyShield` the
    metrics also carry ``shield_interventions`` and ``shield_intervention_rate`` (per live
    drone-decision)."""
    core = env.core
    names = env.possible_agents
    spent = 0.0
    steps = interventions = decisions = 0
    while env.agents:
        obs = core.observations()
        t0 = time.perf_counter()
        act = np.asarray(decide(obs), np.float32)
        if shield is not None:
            act, intervened, _ = shield.filter_core(core, act)
            alive = np.asarray(core.alive())
            interventions += int(np.count_nonzero(np.asarray(intervened) & alive))
            decisions += int(np.count_nonzero(alive))
        spent += time.perf_counter() - t0
        steps += 1
        env.step({a: np.asarray(act[i], np.float32) for i, a in enumerate(names) if a in env.agents})
    m: dict[str, Any] = env.metrics()
    m["inference_us_per_step"] = 1e6 * spent / max(steps, 1)
    if shield is not None:
        m["shield_interventions"] = interventions
        m["shield_intervention_rate"] = interventions / max(decisions, 1)
    return m


#: Obstacle-slot adapters of :class:`EpisodeRunner` (``obstacle_slots=``).
OBSTACLE_SLOT_ADAPTERS = ("nearest",)


class NearestObstacles:
    """Shows a policy trained with ``S`` obstacle slots the ``S`` **nearest visible** obstacle
    estimates of any scenario (the ``"nearest"`` adapter of :class:`EpisodeRunner`), e.g. a
    model trained on ``random``'s 3 slots on ``hard``'s up to 5 obstacles.

    The selection is the core's: :meth:`scenario` makes the scenario observe through
    ``ObservationConfig(obstacle_slots="nearest")`` with ``S + 1`` slots (nearest first by
    estimated horizontal distance, ties by obstacle index, zero = absent); each row handed to
    the policy is its first ``prefix + per·S`` entries (own state, subgroup, neighbours and the
    ``S`` nearest). A filled slot ``S + 1`` means that drone saw more obstacles than the
    policy can: :attr:`dropped` counts those drone-decisions, :attr:`decisions` all of them.
    Under the ``random`` generator obstacles are drawn i.i.d. in slot order, so with no more
    than ``S`` visible this is a relabelling of the slots the policy met in training."""

    def __init__(self, cfg: ScenarioConfig, model_obs_dim: int) -> None:
        oc = cfg.observation
        width = 2 if oc.subgroup_feature == "grid_position" else cfg.swarm.n_groups
        self.prefix = 7 + width + 7 * oc.k_neighbors
        self.per = 14 if oc.conflict_features else 10
        slots, rest = divmod(model_obs_dim - self.prefix, self.per)
        if model_obs_dim < self.prefix or rest:
            raise ValueError(
                f"the model's observation has {model_obs_dim} entries, not {self.prefix} + {self.per}·slots "
                f"(the scenario's layout: 7 + W + 7·K with W = {width}, K = observation.k_neighbors = {oc.k_neighbors})"
            )
        self.model_slots = slots
        self.dropped = 0
        self.decisions = 0

    @property
    def model_dim(self) -> int:
        return self.prefix + self.per * self.model_slots

    def scenario(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """``cfg`` observing the ``model_slots + 1`` nearest visible obstacle estimates."""
        obs = dataclasses.replace(cfg.observation, obstacle_slots="nearest", max_obstacles=self.model_slots + 1)
        return dataclasses.replace(cfg, observation=obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float32)
        if x.ndim != 2 or x.shape[1] != self.model_dim + self.per:
            raise ValueError(f"observations must have shape (n, {self.model_dim + self.per}), got {x.shape}")
        self.dropped += int(np.count_nonzero(x[:, self.model_dim + 9] > 0.5))  # slot S + 1's visibility flag
        self.decisions += x.shape[0]
        return x[:, : self.model_dim]


class EpisodeRunner:
    """A learned policy as ``episode_fn(cfg, seed) -> metrics``: the scenario gets the
    observation options the policy was trained with (its sidecar, ``self.meta``), the episode
    is flown by :func:`fly_episode` with the decision function of :meth:`start`.

    A scenario with another number of obstacle slots (``observation.max_obstacles``, e.g.
    ``hard``'s 5 for a model trained on ``random``'s 3) is refused with ``ValueError``
    unless ``obstacle_slots="nearest"``: the policy then sees the nearest visible obstacle
    estimates (:class:`NearestObstacles`) and the metrics carry ``obstacle_slots_dropped_rate``
    (share of drone-decisions with more visible obstacles than the model's slots)."""

    meta: dict[str, Any]
    shield: Any = None
    obstacle_slots: str | None = None
    #: Where the sidecar should be, when the model was handed over without it.
    missing_sidecar: str | None = None

    def scenario(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """``cfg`` with the observation options and the action level the policy was trained
        with (sidecar: ``observation.conflict_features``, ``dynamics.action``). A level other
        than ``acceleration`` needs the quadrotor: on a point-mass scenario it is refused with
        ``ValueError``."""
        want = bool(self.meta.get("observation", {}).get("conflict_features", False))
        if cfg.observation.conflict_features != want:
            cfg = dataclasses.replace(cfg, observation=dataclasses.replace(cfg.observation, conflict_features=want))
        level = self.meta.get("dynamics", {}).get("action")
        if level is not None and level != cfg.dynamics.action:
            if cfg.dynamics.model != "quadrotor" and level != "acceleration":
                raise ValueError(
                    f"the policy was trained at dynamics.action = {level!r}, which needs the quadrotor; the scenario "
                    f"flies the {cfg.dynamics.model} (e.g. --scenario quadrotor){self._note()}"
                )
            cfg = dataclasses.replace(cfg, dynamics=dataclasses.replace(cfg.dynamics, action=str(level)))
        return cfg

    def start(self, core: Any) -> Decide:
        """The decision function for one episode of ``core`` (a ``_core.CoreEnv``, reset)."""
        raise NotImplementedError

    def model_obs_dim(self) -> int | None:
        """Entries of the drone's own observation the model was trained on (sidecar, else
        :meth:`model_sizes`), if known."""
        d = self.meta.get("local_obs_dim")
        return self.model_sizes()[0] if d is None else int(d)

    def model_sizes(self) -> tuple[int | None, int | None]:
        """(entries of the drone's own observation, of its action) the model's network takes and
        gives, read off the model itself (None where this runner cannot tell)."""
        return None, None

    def _note(self) -> str:
        if self.missing_sidecar is None:
            return ""
        return f"; its sidecar {self.missing_sidecar}, which records the observation options, is missing"

    def check_actions(self, core: Any) -> None:
        """``ValueError`` in the user's terms when the model's action size is not the scenario's."""
        got = self.model_sizes()[1]
        if got is not None and got != core.action_dim:
            raise ValueError(
                f"the model gives {got} action entries per drone, the scenario takes {core.action_dim} "
                f"(dynamics.action = {self.action_level(core)!r}){self._note()}"
            )

    @staticmethod
    def action_level(core: Any) -> str:
        import json

        return str(json.loads(core.config_json())["dynamics"]["action"])

    def __call__(self, cfg: ScenarioConfig, seed: int) -> dict[str, Any]:
        cfg = self.scenario(cfg)
        want = self.model_obs_dim()
        if self.obstacle_slots is not None and self.obstacle_slots not in OBSTACLE_SLOT_ADAPTERS:
            raise ValueError(
                f"obstacle_slots must be one of {OBSTACLE_SLOT_ADAPTERS} or None, got {self.obstacle_slots!r}"
            )
        env = swarm_env.parallel_env(cfg)
        env_dim = int(env.core.obs_dim)
        self.check_actions(env.core)
        if want is None or want == env_dim:
            env.reset(seed=seed)
            return fly_episode(env, self.start(env.core), self.shield)
        if self.obstacle_slots is None:
            raise ValueError(
                f"the model expects {want} observation entries per drone, the scenario gives {env_dim} "
                f"(observation.max_obstacles = {cfg.observation.max_obstacles}){self._note()}; "
                f"if it was trained with fewer obstacle slots, pass obstacle_slots='nearest' "
                f"(--obstacle-slots nearest) to show it the nearest visible obstacles"
            )
        adapt = NearestObstacles(cfg, want)
        env = swarm_env.parallel_env(adapt.scenario(cfg))
        env.reset(seed=seed)
        decide = self.start(env.core)
        m = fly_episode(env, lambda obs: decide(adapt(obs)), self.shield)
        m["obstacle_slots_dropped_rate"] = adapt.dropped / max(adapt.decisions, 1)
        return m
