"""PettingZoo's versioned module layout for swarm-env (``metadata["name"] == "swarm_v0"``).

``env`` is the wrapped AEC env, ``raw_env`` the AEC env without PettingZoo's order-enforcing
wrapper, ``parallel_env`` the :class:`~swarm_env.SwarmParallelEnv`. All take the arguments
of :class:`~swarm_env.SwarmParallelEnv` (``scenario``, ``render_mode``, ``seed``,
``render_size``, config overrides such as ``episode_steps`` or its alias ``max_cycles``).
The same constructors are registered in PettingZoo's registry on ``import swarm_env``::

    import pettingzoo, swarm_env
    par = pettingzoo.make("parallel", "swarm_env/Swarm-v0")       # or SwarmRandom-v0
    aec = pettingzoo.make("aec", "swarm_env/Swarm-v0", episode_steps=200)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from swarm_env.config import ScenarioConfig
from swarm_env.parallel import SwarmParallelEnv

if TYPE_CHECKING:
    from pettingzoo import AECEnv

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(
    scenario: str | ScenarioConfig = "paper", render_mode: str | None = None, **kwargs: Any
) -> SwarmParallelEnv:
    """The PettingZoo ``ParallelEnv`` (see :class:`SwarmParallelEnv` for spaces, rewards, ends)."""
    return SwarmParallelEnv(scenario, render_mode, **kwargs)


def raw_env(
    scenario: str | ScenarioConfig = "paper", render_mode: str | None = None, **kwargs: Any
) -> AECEnv[str, Any, Any]:
    """The AEC form without wrappers (PettingZoo's ``parallel_to_aec_wrapper``)."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(scenario, render_mode, **kwargs))


def env(
    scenario: str | ScenarioConfig = "paper", render_mode: str | None = None, **kwargs: Any
) -> AECEnv[str, Any, Any]:
    """The AEC form (``parallel_to_aec`` of :func:`parallel_env`: order-enforcing wrapper)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, render_mode, **kwargs))
