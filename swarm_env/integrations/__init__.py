"""Trainer integrations: the env and learned policies with stable-baselines3, Ray RLlib,
TorchRL, BenchMARL and Tianshou.

Each module needs its extra (``pip install 'swarm-env[rl]'`` for SB3, ``'swarm-env[rllib]'``
for RLlib); ``import swarm_env`` imports none of them.

* :mod:`swarm_env.integrations.sb3`: trained SB3 models as policies (``--policy sb3:PATH.zip``);
* :mod:`swarm_env.integrations.sb3_mappo`: the centralised critic for parameter-shared PPO;
* :mod:`swarm_env.integrations.rllib`: the RLlib adapters (the Rust batch as an env runner,
  the PettingZoo path) and their PPO config;
* :mod:`swarm_env.integrations.rllib_policy`: RLlib checkpoints as policies
  (``--policy rllib:CHECKPOINT``);
* :mod:`swarm_env.integrations.rllib_bench`: sampling throughput of the RLlib adapters;
* :mod:`swarm_env.integrations.policy_runner`: the evaluation episode both policy kinds fly;
* :mod:`swarm_env.integrations.torchrl`: the native TorchRL env (the ``marl`` extra);
* :mod:`swarm_env.integrations.benchmarl`: the BenchMARL tasks and the masked losses, and
  :mod:`swarm_env.integrations.benchmarl_policy`: BenchMARL checkpoints as policies;
* :mod:`swarm_env.integrations.tianshou`: Tianshou's vector-env interface over the batch.
"""
