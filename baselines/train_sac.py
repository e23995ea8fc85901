#!/usr/bin/env python3
"""SAC (off-policy) on the shared drone rows of SwarmVecEnv.

    python baselines/train_sac.py --timesteps 1000000 --worlds 4

Every row is a transition of the shared per-drone policy (so one batch step adds
worlds × 12 transitions to the replay buffer). Writes <out>/sac.zip, <out>/sac_curve.png and
the final evaluation table.
"""

from __future__ import annotations

from pathlib import Path

import common


def main(argv=None) -> int:
    p = common.base_parser(__doc__.splitlines()[0], "runs/sac")
    p.add_argument("--timesteps", type=float, default=5e5, help="agent-steps (rows × steps)")
    p.add_argument("--worlds", type=int, default=4)
    p.add_argument("--gradient-steps", type=int, default=4, help="gradient steps per batch step")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--lr", type=float, default=3e-4)
    args = p.parse_args(argv)

    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from swarm_env.vector import SwarmVecEnv

    common.seed_everything(args.seed)
    seeds = common.world_seeds(args, args.worlds)
    venv = VecNormalize(
        VecMonitor(SwarmVecEnv(args.worlds, scenario=common.scenario(args), seed=seeds[0])),
        norm_obs=False,
        norm_reward=True,
    )
    model = SAC(
        "MlpPolicy",
        venv,
        learning_rate=args.lr,
        buffer_size=args.buffer_size,
        batch_size=args.batch_size,
        train_freq=1,
        gradient_steps=args.gradient_steps,
        learning_starts=2000,
        gamma=0.99,
        policy_kwargs={"net_arch": [128, 128]},
        device="cpu",
        tensorboard_log=args.tensorboard,
        verbose=0,
    )
    curve = common.learning_curve_callback()
    with common.Timer() as t:
        model.learn(total_timesteps=int(args.timesteps), callback=curve, progress_bar=not args.no_progress)
    out = Path(args.out)
    common.plot_learning(curve.points, out / "sac_curve.png", "SAC: the shared drone policy in training")
    common.finish(
        model,
        out,
        "sac",
        "SAC",
        "shared",
        args,
        {"timesteps": int(args.timesteps), "train_seconds": t.seconds, "worlds": args.worlds, "curve": curve.points},
        seeds,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
