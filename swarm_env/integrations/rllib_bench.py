"""Sampling throughput of the RLlib adapters next to SwarmVecEnv, on the same worlds.

    python -m swarm_env.integrations.rllib_bench --worlds 16 --seconds 5 [--json out.json]

One process, one env runner (RLlib's local runner, no Ray actors; each ``sample()`` collects
what one training iteration's does, 128 steps of every row): agent-steps per second
(one drone's step is one agent-step) over ``--worlds`` worlds of the ``random`` preset, keyed
by the protocol's training seeds, for

* ``SwarmVecEnv`` alone (uniform random actions): the Rust batch's ceiling;
* ``SwarmVecEnv`` + the shared policy's forward pass every step (the same torch MLP RLlib
  builds, sampling actions from its Gaussian): what any trainer's sampler must at least pay;
* ``SwarmBatchEnvRunner.sample()`` (:mod:`swarm_env.integrations.rllib`): the Rust batch inside RLlib,
  with the RLModule's exploration pass, log-probabilities and the episode objects;
* RLlib's ``MultiAgentEnvRunner.sample()`` over ``SwarmRllibParallelEnv`` (the PettingZoo path,
  ``--worlds`` env copies in RLlib's vector env).

Each figure is the best of ``--repeats`` timed windows of ``--seconds`` (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def _best_rate(fn: Callable[[], int], seconds: float, repeats: int) -> float:
    """Agent-steps/s: ``fn()`` returns the agent-steps it did; best of ``repeats`` windows."""
    fn()  # warm-up
    best = 0.0
    for _ in range(repeats):
        n = 0
        t0 = time.perf_counter()
        while True:
            n += fn()
            dt = time.perf_counter() - t0
            if dt >= seconds:
                break
        best = max(best, n / dt)
    return best


def run(worlds: int = 16, seconds: float = 5.0, repeats: int = 3, pettingzoo: bool = True) -> dict[str, Any]:
    import ray
    import torch

    from swarm_env.integrations.rllib import SHARED, SwarmBatchEnvRunner, ppo_config
    from swarm_env.vector import SwarmVecEnv

    torch.set_num_threads(1)
    if not ray.is_initialized():
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    res: dict[str, Any] = {"worlds": worlds, "drones_per_world": 12, "seconds": seconds, "repeats": repeats}
    cfg = ppo_config("batch", num_env_runners=0, envs_per_runner=worlds)
    runner = SwarmBatchEnvRunner(config=cfg)
    rows = runner.rows
    res["rows"] = rows
    steps_per_sample = runner._fragment()  # what one training sample() collects (128 steps by default)
    res["steps_per_sample"] = steps_per_sample

    venv = SwarmVecEnv(worlds, scenario="random", seed=runner.world_seeds[0])
    venv.reset()
    rng = np.random.default_rng(0)

    def vec_random() -> int:
        venv.step(rng.uniform(-1, 1, (rows, 3)).astype(np.float32))
        return rows

    res["swarmvecenv_random"] = _best_rate(vec_random, seconds, repeats)

    module = runner.module[SHARED]
    obs = venv.reset()

    def vec_policy() -> int:
        nonlocal obs
        with torch.no_grad():
            out = module.forward_exploration({"obs": torch.from_numpy(obs)})
            a = module.get_exploration_action_dist_cls().from_logits(out["action_dist_inputs"]).sample().numpy()
        step = venv.step(np.clip(a, -1, 1).astype(np.float32))
        obs = np.asarray(step[0])
        return rows

    res["swarmvecenv_policy"] = _best_rate(vec_policy, seconds, repeats)

    def batch_runner() -> int:
        eps = runner.sample(num_timesteps=steps_per_sample * rows)
        return sum(len(e) for e in eps)

    res["rllib_batch_runner"] = _best_rate(batch_runner, seconds, repeats)
    runner.stop()

    if pettingzoo:
        from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

        pcfg = ppo_config("pettingzoo", num_env_runners=0, envs_per_runner=worlds)
        pcfg.disable_env_checking = True
        ma = MultiAgentEnvRunner(config=pcfg)

        def ma_runner() -> int:
            eps = ma.sample(num_timesteps=steps_per_sample * rows)
            return sum(e.agent_steps() for e in eps)

        res["rllib_pettingzoo_runner"] = _best_rate(ma_runner, seconds, max(1, repeats - 1))
        ma.stop()
    return res


LABELS = {
    "swarmvecenv_random": "SwarmVecEnv, random actions (Rust batch alone)",
    "swarmvecenv_policy": "SwarmVecEnv + shared-policy forward pass",
    "rllib_batch_runner": "RLlib SwarmBatchEnvRunner (Rust batch)",
    "rllib_pettingzoo_runner": "RLlib MultiAgentEnvRunner + ParallelPettingZooEnv",
}


def print_report(res: dict[str, Any]) -> None:
    ref = res["swarmvecenv_policy"]
    print(
        f"sampling throughput, one env runner (one process), {res['worlds']} worlds × "
        f"{res['drones_per_world']} drones = {res['rows']} rows, best of {res['repeats']} × {res['seconds']:.0f} s"
    )
    print(f"{'sampler':<52} {'agent-steps/s':>14} {'vs SwarmVecEnv+policy':>22}")
    for k, label in LABELS.items():
        if k in res:
            print(f"{label:<52} {res[k]:>14,.0f} {res[k] / ref:>21.2f}×")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=16, help="worlds per env runner")
    p.add_argument("--seconds", type=float, default=5.0, help="length of one timed window")
    p.add_argument("--repeats", type=int, default=3, help="timed windows per figure (best is kept)")
    p.add_argument("--no-pettingzoo", action="store_true", help="skip the (slow) PettingZoo path")
    p.add_argument("--json", default=None, help="also write the figures here")
    args = p.parse_args(argv)
    if args.worlds < 1 or not (0 < args.seconds <= 600) or args.repeats < 1:
        p.error("--worlds ≥ 1, --seconds in (0, 600], --repeats ≥ 1")
    res = run(args.worlds, args.seconds, args.repeats, pettingzoo=not args.no_pettingzoo)
    print_report(res)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
