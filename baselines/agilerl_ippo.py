#!/usr/bin/env python3
"""AgileRL IPPO on the fixed agent set: a few thousand steps with crashed drones in the dicts.

AgileRL 2.58 pins pettingzoo < 1.27 and needs peft and transformers, so it lives in its own
environment, beside the checkout (the package's compiled module is found on PYTHONPATH):

    python3 -m venv /tmp/agile && /tmp/agile/bin/pip install agilerl peft transformers gymnasium
    PYTHONPATH=. /tmp/agile/bin/python baselines/agilerl_ippo.py

Without :class:`swarm_env.fixed_agents.FixedAgentSet`, AgileRL fills a crashed drone's entries
with NaN placeholders that reach its loss; with it, every drone is in every step's dicts until
the episode ends. Prints the number of sat-out drone-steps seen and whether every weight is
finite after training (the committed output: docs/results/learned/agilerl/ippo_fixed_agents.txt).
"""

from __future__ import annotations

import numpy as np
import torch
from agilerl.algorithms import IPPO
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy

import swarm_env
from swarm_env.fixed_agents import FixedAgentSet


class Counting(FixedAgentSet):
    """Counts the drone-steps reported as sat out."""

    sat_out = 0

    def step(self, actions):  # type: ignore[no-untyped-def]
        out = super().step(actions)
        type(self).sat_out += sum(not i["active"] for i in out[4].values())
        return out


def main() -> int:
    torch.manual_seed(0)
    env = Counting(swarm_env.parallel_env("random", seed=0))
    env.reset(seed=0)
    agents = env.possible_agents
    agent = IPPO(
        observation_spaces=[env.observation_space(a) for a in agents],
        action_spaces=[env.action_space(a) for a in agents],
        agent_ids=agents,
        batch_size=256,
        learn_step=512,
        update_epochs=2,
        net_config={"encoder_config": {"hidden_size": [64]}, "head_config": {"hidden_size": [64]}},
    )
    steps = 3072
    pop, fitnesses = train_multi_agent_on_policy(
        env, "swarm_env/SwarmRandom-v0", "IPPO", [agent], max_steps=steps, evo_steps=1024, verbose=False
    )
    params = list(pop[0].actors.parameters()) + list(pop[0].critics.parameters())
    finite = all(bool(torch.isfinite(p).all()) for p in params)
    print(f"AgileRL IPPO, {steps} env steps, {sum(p.numel() for p in params)} parameters")
    print(f"sat-out drone-steps in the dicts: {Counting.sat_out}")
    print(f"every weight finite: {finite}")
    print(f"fitness (AgileRL's evaluation return): {[float(np.mean(f)) for f in fitnesses if np.size(f)]}")
    return 0 if finite and Counting.sat_out > 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
