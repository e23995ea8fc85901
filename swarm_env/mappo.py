"""Alias of :mod:`swarm_env.integrations.sb3_mappo`, kept because committed checkpoints pickle this
path: ``models/mappo_s*.zip`` name ``swarm_env.mappo.CentralCriticPolicy`` as their policy class."""

from swarm_env.integrations.sb3_mappo import CentralCriticPolicy

__all__ = ["CentralCriticPolicy"]
