#!/usr/bin/env python3
"""Parameter-shared PPO over SwarmVecEnv (one row per drone across many worlds).

    python baselines/train_ppo.py --timesteps 20000000 --worlds 16
    python baselines/train_ppo.py --init-from runs/bc/bc.zip     # BC → PPO

Writes <out>/ppo.zip (+ .swarm.json), <out>/ppo_curve.png, the final evaluation table
(<out>/eval_ppo.{csv,json}) on 100 random scenarios, and optional TensorBoard logs.
"""

from __future__ import annotations

from pathlib import Path

import common


def main(argv=None) -> int:
    p = common.base_parser(__doc__.splitlines()[0], "runs/ppo")
    p.add_argument("--timesteps", type=float, default=2e6, help="agent-steps (rows × steps)")
    p.add_argument("--worlds", type=int, default=16, help="worlds in the batch (rows = worlds × 12)")
    p.add_argument("--n-steps", type=int, default=128, help="rollout length per row")
    p.add_argument("--batch-size", type=int, default=4096)
    p.add_argument("--n-epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--init-from", default=None, metavar="ZIP", help="start from this PPO policy (e.g. BC's)")
    p.add_argument("--name", default=None, help="model name (default: ppo, or bc_ppo with --init-from)")
    args = p.parse_args(argv)

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from swarm_env.vector import SwarmVecEnv

    venv = VecNormalize(
        VecMonitor(SwarmVecEnv(args.worlds, scenario=args.scenario, seed=args.seed)),
        norm_obs=False,
        norm_reward=True,
        gamma=0.99,
    )
    if args.init_from:
        model = PPO.load(
            args.init_from,
            env=venv,
            device="cpu",
            tensorboard_log=args.tensorboard,
            custom_objects={
                "learning_rate": args.lr,
                "n_steps": args.n_steps,
                "batch_size": args.batch_size,
                "n_epochs": args.n_epochs,
            },
        )
    else:
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=args.n_steps,
            batch_size=args.batch_size,
            n_epochs=args.n_epochs,
            learning_rate=args.lr,
            gamma=0.99,
            gae_lambda=0.95,
            ent_coef=0.0,
            seed=args.seed,
            policy_kwargs={"net_arch": [128, 128]},
            tensorboard_log=args.tensorboard,
            device="cpu",
            verbose=0,
        )
    curve = common.learning_curve_callback()
    with common.Timer() as t:
        model.learn(
            total_timesteps=int(args.timesteps),
            callback=curve,
            progress_bar=not args.no_progress,
            reset_num_timesteps=True,
        )
    name = args.name or ("bc_ppo" if args.init_from else "ppo")
    out = Path(args.out)
    common.plot_curve(
        [(x, y) for x, y, _ in curve.points],
        out / f"{name}_curve.png",
        f"{name}: mean episode return of the shared drone policy",
        "agent-steps",
        "mean episode return per drone",
    )
    common.finish(
        model,
        out,
        name,
        "PPO",
        "shared",
        args,
        {
            "timesteps": int(args.timesteps),
            "train_seconds": t.seconds,
            "worlds": args.worlds,
            "init_from": args.init_from,
            "curve": curve.points,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
