#!/usr/bin/env python3
"""Parameter-shared PPO over SwarmVecEnv (one row per drone across many worlds).

    python baselines/train_ppo.py --timesteps 20000000 --worlds 16
    python baselines/train_ppo.py --init-from runs/bc/bc.zip     # BC → PPO
    python baselines/train_ppo.py --critic state                 # MAPPO: centralised critic
    python baselines/train_ppo.py --residual pso-mpc             # residual on top of the expert
    python baselines/train_ppo.py --privileged                   # a teacher for train_dagger.py --teacher
    python baselines/train_ppo.py --reward obstacle_margin_m=3 --curriculum 2e6:obstacle_margin_m=4
                                                                 # 2 M steps at a 4 m margin, then 3 m

Writes <out>/ppo.zip (+ .swarm.json), <out>/ppo_curve.png, the final evaluation table
(<out>/eval_ppo.{csv,json}) on 100 held-out random scenarios, and optional TensorBoard logs.

``--critic state`` trains swarm_env.integrations.sb3_mappo.CentralCriticPolicy: the shared actor reads each drone's
own observation, the critic the world's global state as well (rows of SwarmVecEnv with
observe_state=True). ``--privileged`` gives the actor that input too: a privileged teacher (it
reads the true obstacle states and every drone's state, so it is no standalone policy) for
``train_dagger.py --teacher`` to distil into a student on the drone's own observation.
``--residual EXPERT`` makes the learner output a bounded correction
(``--residual-scale``) on top of the batched expert's action. ``--curriculum`` trains in stages, each on its own reward
overrides and on fresh training worlds (the next block of the training seed's keys); the
sidecar lists the stages (``curriculum``) and every world (``train_world_seeds``).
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
    p.add_argument("--name", default=None, help="model name (default: ppo, mappo, residual_ppo or bc_ppo)")
    p.add_argument(
        "--critic", choices=["shared", "state"], default="shared", help="value input: own obs, or + global state"
    )
    p.add_argument(
        "--privileged",
        action="store_true",
        help="actor and critic read the drone's observation and the world's global state (true obstacle states, "
        "every drone's state): a privileged teacher for train_dagger.py --teacher, not a standalone policy",
    )
    p.add_argument("--net", type=int, nargs="+", default=[128, 128], help="hidden layer sizes (actor and critic)")
    p.add_argument(
        "--activation",
        choices=list(common.ACTIVATIONS),
        default="tanh",
        help="hidden-layer activation of actor and critic (SB3's default tanh; relu is cheaper on CPU, where torch's "
        "tanh can cost as much as a 128-wide layer's matrix product)",
    )
    p.add_argument("--residual", default=None, metavar="EXPERT", help="learn a correction on top of this expert")
    p.add_argument("--residual-scale", type=float, default=0.3, help="bound of the residual correction")
    p.add_argument("--eval-shield", action="store_true", help="also evaluate with the safety shield")
    p.add_argument(
        "--log-std-init", type=float, default=0.0, help="initial log-std of the Gaussian actor (SB3's default 0)"
    )
    p.add_argument(
        "--shaping-weight",
        type=float,
        default=0.0,
        help="weight w of the potential-based conflict shaping (baselines/shaping.py; needs --conflict-features; 0 = off)",
    )
    p.add_argument("--shaping-d0", type=float, default=4.0, help="miss distance (m) below which the shaping's Φ < 0")
    p.add_argument(
        "--frame-stack",
        type=int,
        default=1,
        metavar="K",
        help="the policy reads each drone's last K observations, oldest first (SB3's VecFrameStack; zeros before "
        "the episode's first; recorded in the sidecar and applied at evaluation; 1 = off)",
    )
    p.add_argument(
        "--curriculum",
        action="append",
        default=[],
        metavar="STEPS:FIELD=VALUE[,FIELD=VALUE]",
        help="a training stage before the last: STEPS agent-steps with these RewardConfig fields over --reward "
        "and obstacles.FIELD=LO:HI overrides of the preset's obstacle generator, e.g. "
        "2e6:obstacles.count=1:1,obstacles.speed_mps=3:6 (repeatable, in order); the last stage trains the rest "
        "of --timesteps on --reward and the preset's obstacles",
    )
    p.add_argument(
        "--lr-schedule",
        choices=["constant", "linear"],
        default="constant",
        help="learning rate over training: constant --lr, or decayed linearly from --lr to 0",
    )
    p.add_argument(
        "--select-every",
        type=float,
        default=0,
        help="every this many agent-steps (and at the end) evaluate the model on validation scenarios and keep "
        "the best (lowest collision rate, then formation RMS) as the run's model; 0 = off, keep the last",
    )
    p.add_argument("--select-episodes", type=int, default=200, help="validation episodes per --select-every check")
    p.add_argument(
        "--select-seed", type=int, default=2_000_000, help="first validation seed of --select-every (≥ 2,000,000)"
    )
    p.add_argument(
        "--select-final-top",
        type=int,
        default=0,
        metavar="K",
        help="after training, re-evaluate the K best saves of --select-every on --select-final-episodes fresh "
        "validation scenarios (the seeds after --select-episodes') and keep the best there; 0 = off",
    )
    p.add_argument(
        "--select-final-episodes", type=int, default=1000, help="validation episodes per --select-final-top save"
    )
    p.add_argument(
        "--checkpoint-every",
        type=float,
        default=0,
        help="also save the model every this many agent-steps (<out>/checkpoints/; 0 = off)",
    )
    args = p.parse_args(argv)
    if args.select_final_top < 0 or args.select_final_episodes < 1:
        p.error("--select-final-top must be ≥ 0 and --select-final-episodes ≥ 1")
    if args.select_final_top > 0 and args.select_every <= 0:
        p.error("--select-final-top re-ranks the saves of --select-every: set --select-every")
    if args.frame_stack < 1:
        p.error(f"--frame-stack must be ≥ 1, got {args.frame_stack}")
    if args.frame_stack > 1 and (args.critic == "state" or args.residual or args.init_from):
        p.error("--frame-stack needs the drone's own observation alone (no --critic state, --residual, --init-from)")
    if args.privileged and (args.critic == "state" or args.residual or args.init_from or args.frame_stack > 1):
        p.error(
            "--privileged trains a plain shared policy on [observation, global state] (no --critic state, "
            "--residual, --init-from or --frame-stack)"
        )
    if args.select_every > 0 and (args.residual or args.critic == "state"):
        p.error("--select-every evaluates shared PPO policies on the drone's own observation")
    if args.shaping_weight > 0 and not args.conflict_features:
        p.error("--shaping-weight needs --conflict-features (it reads the predicted miss vector)")

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor, VecNormalize

    from swarm_env.vector import SwarmVecEnv

    common.seed_everything(args.seed)
    stages = common.curriculum_stages(args, int(args.timesteps))
    if len(stages) > 1 and (args.init_from or args.residual or args.shaping_weight > 0):
        p.error("--curriculum does not combine with --init-from, --residual or --shaping-weight")

    last_norm = None  # the latest stage's VecNormalize (its running return statistics carry over)

    def make_venv(stage: dict, offset: int):
        """Stage worlds: the training seed's keys offset…offset+worlds−1, this stage's reward and obstacles."""
        nonlocal last_norm
        seeds = common.world_seeds(args, args.worlds, offset)
        raw = SwarmVecEnv(
            args.worlds,
            scenario=common.scenario(args, stage["reward"], stage["obstacles"]),
            seed=seeds[0],
            observe_state=args.critic == "state" or args.privileged,
            residual=args.residual,
            residual_scale=args.residual_scale,
        )
        monitored = VecMonitor(raw)  # episode returns of the env's own reward (learning curve)
        if args.shaping_weight > 0:
            from shaping import ConflictShaping

            oc = raw.config.observation
            monitored = ConflictShaping(
                monitored,
                prefix=7 + raw.config.swarm.n_groups + 7 * oc.k_neighbors,
                slots=oc.max_obstacles,
                weight=args.shaping_weight,
                d0_m=args.shaping_d0,
                gamma=0.99,
            )
        venv = VecNormalize(monitored, norm_obs=False, norm_reward=True, gamma=0.99)
        if last_norm is not None:
            # A later curriculum stage keeps the running return statistics the critic's value
            # scale was learnt with (a fresh normaliser would restart them at each switch).
            venv.ret_rms = last_norm.ret_rms
        last_norm = venv
        stage["return_stats_count_at_start"] = float(venv.ret_rms.count)  # provenance, in the sidecar
        return raw, seeds, venv if args.frame_stack == 1 else VecFrameStack(venv, args.frame_stack)

    raw, seeds, venv = make_venv(stages[0], 0)
    policy: object = "MlpPolicy"
    policy_kwargs: dict = {
        "net_arch": list(args.net),
        "log_std_init": args.log_std_init,
        "activation_fn": getattr(torch.nn, common.ACTIVATIONS[args.activation]),
    }
    if args.critic == "state":
        from swarm_env.integrations.sb3_mappo import CentralCriticPolicy

        policy = CentralCriticPolicy
        policy_kwargs["local_obs_dim"] = raw.local_obs_dim
    # The schedule SB3 calls with the remaining progress (1 → 0); PPO.load gets it too, so a
    # fine-tuned run decays as its sidecar says.
    learning_rate = args.lr if args.lr_schedule == "constant" else (lambda left: args.lr * left)
    if args.init_from:
        model = PPO.load(
            args.init_from,
            env=venv,
            device="cpu",
            tensorboard_log=args.tensorboard,
            custom_objects={
                "learning_rate": learning_rate,
                "n_steps": args.n_steps,
                "batch_size": args.batch_size,
                "n_epochs": args.n_epochs,
            },
        )
    else:
        model = PPO(
            policy,
            venv,
            n_steps=args.n_steps,
            batch_size=args.batch_size,
            n_epochs=args.n_epochs,
            learning_rate=learning_rate,
            gamma=0.99,
            gae_lambda=0.95,
            ent_coef=0.0,
            policy_kwargs=policy_kwargs,
            tensorboard_log=args.tensorboard,
            device="cpu",
            verbose=0,
        )
    curve = common.learning_curve_callback()
    callbacks: list = [curve]
    if args.checkpoint_every > 0:
        from stable_baselines3.common.callbacks import CheckpointCallback

        # save_freq counts VecEnv steps, i.e. num_envs agent-steps each.
        every = max(1, int(args.checkpoint_every) // raw.num_envs)
        callbacks.append(CheckpointCallback(every, str(Path(args.out) / "checkpoints"), name_prefix="model"))
    select = None
    if args.select_every > 0:
        select = common.validation_selection_callback(
            args,
            Path(args.out) / "validation",
            lambda: {**common.run_meta(args, seeds, raw.model_spec()), "timesteps_so_far": model.num_timesteps},
        )
        callbacks.append(select)
    # Last: it times the rollouts and updates around the other callbacks' work.
    speed = common.throughput_callback(lambda: select.seconds if select is not None else 0.0)
    callbacks.append(speed)
    with common.Timer() as t:
        for i, stage in enumerate(stages):
            if i > 0:
                raw, stage_seeds, venv = make_venv(stage, i * args.worlds)
                seeds = seeds + stage_seeds
                model.set_env(venv)
            before = model.num_timesteps if i > 0 else 0
            if args.lr_schedule == "linear" and len(stages) > 1:
                # One decay over the whole run, not one per stage's learn() call (the saved
                # model keeps its last stage's, from which PPO.load rebuilds lr_schedule).
                model.learning_rate = common.staged_linear_lr(args.lr, before, stage["timesteps"], int(args.timesteps))
                model._setup_lr_schedule()
            model.learn(
                total_timesteps=stage["timesteps"],
                callback=callbacks,
                progress_bar=not args.no_progress,
                reset_num_timesteps=i == 0,
            )
            stage["agent_steps"] = model.num_timesteps - before  # whole rollouts: ≥ the stage's timesteps
    throughput = speed.summary(model.num_timesteps)
    print(
        f"training throughput: {throughput['agent_steps_per_s']:,.0f} agent-steps/s "
        f"(rollouts {throughput['rollout_s']:.1f} s, updates {throughput['update_s']:.1f} s; "
        "without the validation screen)"
    )
    selection = None
    if select is not None:
        select.finish_training()
        assert select.best is not None
        model = PPO.load(select.best[0], device="cpu")
        selection = {
            "rule": "lowest validation collision rate, then formation RMS",
            "validation_seeds": [args.select_seed, args.select_seed + args.select_episodes - 1],
            "chosen_agent_steps": select.best[1],
            "points": select.points,
            **({"final": select.final} if select.final else {}),
        }
    name = args.name or (
        "bc_ppo"
        if args.init_from
        else "mappo"
        if args.critic == "state"
        else "residual_ppo"
        if args.residual
        else "ppo_privileged"
        if args.privileged
        else "ppo"
    )
    out = Path(args.out)
    common.plot_learning(curve.points, out / f"{name}_curve.png", f"{name}: the shared drone policy in training")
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
            "throughput": throughput,
            "worlds": args.worlds,
            "init_from": args.init_from,
            "critic": args.critic,
            "privileged": args.privileged,
            "net": list(args.net),
            # The network's own (PPO.load keeps a loaded policy's, whatever --activation says).
            "activation": model.policy.activation_fn.__name__.lower(),
            "log_std_init": args.log_std_init,
            "shaping": None
            if args.shaping_weight <= 0
            else {"kind": "conflict potential", "weight": args.shaping_weight, "d0_m": args.shaping_d0},
            **({"curriculum": stages} if len(stages) > 1 else {}),
            "lr_schedule": args.lr_schedule,
            **({"selection": selection} if selection else {}),
            "curve": curve.points,
        },
        seeds,
        raw.model_spec(),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
