"""Alias of :mod:`swarm_env.integrations.rllib`, kept because committed checkpoints pickle this
path: ``models/rllib_*/**/class_and_ctor_args.pkl`` name ``swarm_env.rllib_env.SwarmBatchEnvRunner``."""

from swarm_env.integrations.rllib import SwarmBatchEnvRunner

__all__ = ["SwarmBatchEnvRunner"]
