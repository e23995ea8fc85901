"""One evaluation episode of a learned policy: the loop shared by the SB3 and RLlib runners.

:func:`fly_episode` flies a reset ParallelEnv with a decision function, as the expert is
evaluated (a crash ends that drone, the others fly on), optionally through a safety shield,
and returns the episode's metrics with the inference time per step (and the shield's
intervention counts). :class:`EpisodeRunner` is the base of the callable episode runners
:func:`swarm_env.evaluate.evaluate` takes as ``episode_fn``
(:class:`swarm_env.sb3_policy.SB3Policy`, :class:`swarm_env.rllib_policy.RllibPolicy`).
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


class EpisodeRunner:
    """A learned policy as ``episode_fn(cfg, seed) -> metrics``: the scenario gets the
    observation options the policy was trained with (its sidecar, ``self.meta``), the episode
    is flown by :func:`fly_episode` with the decision function of :meth:`start`."""

    meta: dict[str, Any]
    shield: Any = None

    def scenario(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """``cfg`` with the observation options the policy was trained with (sidecar)."""
        want = bool(self.meta.get("observation", {}).get("conflict_features", False))
        if cfg.observation.conflict_features == want:
            return cfg
        return dataclasses.replace(cfg, observation=dataclasses.replace(cfg.observation, conflict_features=want))

    def start(self, core: Any) -> Decide:
        """The decision function for one episode of ``core`` (a ``_core.CoreEnv``, reset)."""
        raise NotImplementedError

    def __call__(self, cfg: ScenarioConfig, seed: int) -> dict[str, Any]:
        env = swarm_env.parallel_env(self.scenario(cfg))
        env.reset(seed=seed)
        return fly_episode(env, self.start(env.core), self.shield)
