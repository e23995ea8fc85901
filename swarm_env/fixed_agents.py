"""A fixed agent set: every drone stays in the dicts until the episode ends.

PettingZoo's rule, which :class:`~swarm_env.SwarmParallelEnv` follows, is that an agent that
terminates leaves ``agents`` and the step dicts. Some libraries index every agent at every step
(skrl's IPPO/MAPPO raise ``KeyError`` once a drone has left; AgileRL fills the gap with NaN
placeholders that reach its loss). :class:`FixedAgentSet` keeps the crashed drones in:

* ``agents`` is ``possible_agents`` for the whole episode, and ``[]`` once it ended;
* a drone that crashed is reported at every later step with a zero observation, reward 0.0,
  ``terminations[a] = True``, ``truncations[a] = False`` and ``infos[a] = {"active": False}``;
  its actions are ignored (and may be omitted); the live drones' infos carry
  ``"active": True`` (and ``"cause"`` in their crash step, as the env gives it);
* the episode still ends for everyone at the time limit (the live drones truncated, the crashed
  ones terminated) or when the last drone crashes; the final step's infos carry ``"metrics"``
  for every drone.

Use it as ``FixedAgentSet(swarm_env.parallel_env("random"))``; it is a PettingZoo
``BaseParallelWrapper``, so ``state()``, ``render()``, the spaces and ``unwrapped`` pass through.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

__all__ = ["FixedAgentSet"]


class FixedAgentSet(BaseParallelWrapper):  # type: ignore[type-arg]
    """Keeps every drone in the step dicts until the episode ends (see the module docstring)."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.agents: list[str] = []
        self._gone: set[str] = set()

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self._gone = set()
        self.agents = list(self.env.possible_agents)
        return obs, {a: {**infos.get(a, {}), "active": True} for a in self.agents}

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]]:
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.env.possible_agents]
        if unknown:
            raise ValueError(f"unknown agents {unknown}; agents are {self.env.possible_agents[0]} …")
        live = self.env.agents
        # A live drone without an action is left for the env to reject, naming it.
        obs, rew, term, trunc, infos = self.env.step({a: actions[a] for a in live if a in actions})
        for a in infos:
            infos[a] = {**infos[a], "active": True}
        for a in self._gone:
            obs[a] = np.zeros(self.observation_space(a).shape, self.observation_space(a).dtype)
            rew[a] = 0.0
            term[a] = True
            trunc[a] = False
            infos[a] = {"active": False}
        self._gone |= {a for a in live if term.get(a, False)}
        if not self.env.agents:
            metrics = next((i["metrics"] for i in infos.values() if "metrics" in i), None)
            if metrics is not None:
                for a in self._gone:
                    infos[a].setdefault("metrics", metrics)
            self.agents = []
        order = self.env.possible_agents
        return (
            {a: obs[a] for a in order},
            {a: float(rew[a]) for a in order},
            {a: bool(term[a]) for a in order},
            {a: bool(trunc[a]) for a in order},
            {a: infos[a] for a in order},
        )
