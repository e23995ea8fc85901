#!/usr/bin/env python3
"""Behaviour cloning from the batched PSO-MPC expert (the adaptive variant by default).

    python baselines/train_bc.py --demo-steps 2000 --epochs 30

Collects (observation, expert action) pairs with the Rust batch (BatchEnv + BatchExpert),
fits a PPO-compatible Gaussian MLP policy by maximum likelihood, and saves it as
<out>/bc.zip — loadable by PPO, so `train_ppo.py --init-from <out>/bc.zip` fine-tunes it.
Also writes <out>/bc_loss.png and the final evaluation table.
"""

from __future__ import annotations

from pathlib import Path

import common
import numpy as np


def collect(world_seeds: list[int], steps: int, scenario, policy: str):
    """Expert demonstrations: obs (M, D) float32 and actions (M, 3) float32."""
    from swarm_env import _core
    from swarm_env.config import make_config
    from swarm_env.expert import expert_config

    batch = _core.BatchEnv(make_config(scenario).to_json(), list(world_seeds))
    expert = _core.BatchExpert(expert_config(policy).to_json(), batch)
    obs = np.empty((steps, batch.rows, batch.obs_dim), np.float32)
    act = np.empty((steps, batch.rows, 3), np.float32)
    for k in range(steps):
        obs[k] = batch.observations()
        act[k] = expert.act(batch)
        batch.step(act[k])
    return obs.reshape(-1, batch.obs_dim), act.reshape(-1, 3)


def train_bc(
    model, obs: np.ndarray, act: np.ndarray, epochs: int, batch_size: int, lr: float, seed: int, progress: bool = True
) -> list[float]:
    """Maximum-likelihood fit of the policy's Gaussian to the expert's actions; returns the
    mean loss of each epoch."""
    import torch

    policy = model.policy
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    o = torch.as_tensor(obs)
    a = torch.as_tensor(np.clip(act, -1.0, 1.0))
    g = torch.Generator().manual_seed(seed)
    losses = []
    try:
        from tqdm.auto import trange
    except ImportError:  # pragma: no cover
        trange = range
    it = trange(epochs, desc="BC epochs") if progress else range(epochs)
    for _ in it:
        perm = torch.randperm(len(o), generator=g)
        total, n = 0.0, 0
        for i in range(0, len(o), batch_size):
            idx = perm[i : i + batch_size]
            dist = policy.get_distribution(o[idx])
            loss = -dist.log_prob(a[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
            n += len(idx)
        losses.append(total / n)
    return losses


def main(argv=None) -> int:
    p = common.base_parser(__doc__.splitlines()[0], "runs/bc")
    p.add_argument("--expert", default="pso-mpc", help="expert policy to imitate")
    p.add_argument("--worlds", type=int, default=16)
    p.add_argument("--demo-steps", type=int, default=1000, help="batch steps of demonstrations (× worlds × 12 pairs)")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--batch-size", type=int, default=4096)
    p.add_argument("--lr", type=float, default=1e-3)
    args = p.parse_args(argv)

    from stable_baselines3 import PPO

    from swarm_env.vector import SwarmVecEnv

    common.seed_everything(args.seed)
    seeds = common.world_seeds(args, args.worlds)
    with common.Timer() as tc:
        obs, act = collect(seeds, args.demo_steps, common.scenario(args), args.expert)
    print(f"collected {len(obs):,} demonstrations in {tc.seconds:.1f} s ({len(obs) / tc.seconds:,.0f}/s)")
    venv = SwarmVecEnv(args.worlds, scenario=common.scenario(args), seed=seeds[0])
    model = PPO(
        "MlpPolicy",
        venv,
        policy_kwargs={"net_arch": [128, 128]},
        device="cpu",
        tensorboard_log=args.tensorboard,
    )
    with common.Timer() as tt:
        losses = train_bc(model, obs, act, args.epochs, args.batch_size, args.lr, args.seed, not args.no_progress)
    print(f"BC loss (negative log-likelihood): {losses[0]:.3f} → {losses[-1]:.3f} in {tt.seconds:.1f} s")
    out = Path(args.out)
    common.plot_curve(
        list(enumerate(losses, start=1)),
        out / "bc_loss.png",
        "Behaviour cloning of the PSO-MPC expert",
        "epoch",
        "negative log-likelihood",
    )
    common.finish(
        model,
        out,
        "bc",
        "PPO",
        "shared",
        args,
        {
            "expert": args.expert,
            "demonstrations": len(obs),
            "collect_seconds": tc.seconds,
            "train_seconds": tt.seconds,
            "losses": losses,
        },
        seeds,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
