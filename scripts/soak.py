#!/usr/bin/env python3
"""Soak benchmark: resident memory over long runs must not grow (no leaks).

    python3 scripts/soak.py                 # 1,000,000 env steps, 100,000 expert steps
    python3 scripts/soak.py --env-steps 200000 --expert-steps 20000

Runs (1) the Rust core `CoreEnv.step` with random actions on the `random` preset, resetting
whenever an episode ends, (2) the PettingZoo ParallelEnv (dicts, fresh arrays) for a tenth as
many steps, and (3) the adaptive PSO-MPC expert flying `CoreEnv` episodes; for each it prints
the resident set size (RSS, /proc/self/statm) after a warm-up of 5 % of the steps and at the end.
Exit code 1 when any growth exceeds --limit-mb (default 1 MB).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _soak(step, steps: int) -> tuple[float, float, float]:
    """Calls ``step()`` ``steps`` times; (RSS after the 5 % warm-up, RSS at the end, seconds)."""
    warm = max(steps // 20, 1)
    before = 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        if k == warm:
            before = rss_mb()
        step()
    return before, rss_mb(), time.perf_counter() - t0


def _core_env(seed: int):
    from swarm_env import _core
    from swarm_env.config import make_config

    env = _core.CoreEnv(make_config("random").to_json(), seed)
    env.reset(seed)
    return env


def soak_core(steps: int, seed: int) -> tuple[float, float, float]:
    env = _core_env(seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, (64, env.n_drones, 3)).astype(np.float32)
    k = iter(range(steps))

    def step() -> None:
        env.step(acts[next(k) % 64])
        if env.done:
            env.reset()

    return _soak(step, steps)


def soak_parallel(steps: int, seed: int) -> tuple[float, float, float]:
    import swarm_env

    env = swarm_env.parallel_env("random")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)

    def step() -> None:
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
        if not env.agents:
            env.reset()

    return _soak(step, steps)


def soak_expert(steps: int, seed: int) -> tuple[float, float, float]:
    from swarm_env import _core
    from swarm_env.expert import expert_config

    env = _core_env(seed)
    ex = _core.Expert(expert_config("pso-mpc").to_json(), env)

    def step() -> None:
        env.step(ex.act(env))
        if env.done:
            env.reset()

    return _soak(step, steps)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument("--env-steps", type=int, default=1_000_000)
    p.add_argument("--expert-steps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--limit-mb", type=float, default=1.0, help="allowed RSS growth after warm-up, MB")
    args = p.parse_args(argv)
    worst = 0.0
    runs = (
        ("CoreEnv.step", soak_core, args.env_steps),
        ("ParallelEnv.step", soak_parallel, args.env_steps // 10),
        ("expert act + step", soak_expert, args.expert_steps),
    )
    print(
        f"{'what':<20} {'steps':>10} {'RSS after warm-up (MB)':>23} {'RSS at end (MB)':>16} {'growth (MB)':>12} {'s':>7}"
    )
    for name, fn, steps in runs:
        before, after, secs = fn(steps, args.seed)
        worst = max(worst, after - before)
        print(f"{name:<20} {steps:>10,} {before:>23.2f} {after:>16.2f} {after - before:>12.3f} {secs:>7.1f}")
    ok = worst <= args.limit_mb
    print(f"largest growth {worst:.3f} MB: {'ok' if ok else 'over'} the {args.limit_mb} MB limit")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
