#!/usr/bin/env python3
"""MAPPO, IPPO or MASAC by BenchMARL on the native TorchRL env, losses masked to the drones that acted.

    python baselines/train_benchmarl.py --algorithm mappo --seed 0 --agent-steps 1536000
    python baselines/train_benchmarl.py --algorithm masac --seed 1 --out runs/benchmarl

BenchMARL's YAML defaults for the algorithm, the MLP model (256 × 256, tanh) and the experiment,
except the sizing below (CPU, no evaluation during training, no loggers). The task is
``SwarmTask.RANDOM`` with ``--conflict-features`` as the SB3 rows (ObservationConfig); the worlds
are keyed by the protocol's training seeds (t · 10,000 + e). Writes <out>/<name>.pt (the policy
module) + .swarm.json (sidecar), then evaluates it on the 100 held-out ``random`` scenarios
(``swarm-env evaluate --policy benchmarl:<out>/<name>.pt`` flies the same) into
<out>/eval_<name>.{csv,json}, and <out>/<name>_train.json (command, budget, wall time).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from swarm_env import _core, protocol
from swarm_env import evaluate as ev
from swarm_env.config import ObservationConfig, make_config
from swarm_env.integrations.benchmarl import SwarmTask, masked, world_seed
from swarm_env.integrations.benchmarl_policy import write_sidecar

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}


def experiment_config(
    worlds: int,
    batches: int,
    minibatch_iters: int = 4,
    minibatches: int = 4,
    optimizer_steps: int = 64,
    train_batch: int = 512,
) -> ExperimentConfig:
    """BenchMARL's experiment defaults sized for the CPU: ``batches`` collections of ``worlds``
    whole episodes (160 steps), no evaluation during training, no loggers, no checkpoints."""
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    frames_per_batch = worlds * 160
    cfg.max_n_frames = batches * frames_per_batch
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = worlds
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = frames_per_batch
    cfg.on_policy_n_minibatch_iters = minibatch_iters
    cfg.on_policy_minibatch_size = frames_per_batch // minibatches
    cfg.off_policy_n_optimizer_steps = optimizer_steps
    cfg.off_policy_train_batch_size = train_batch
    cfg.off_policy_init_random_frames = 0
    cfg.evaluation = False
    cfg.loggers = []
    cfg.create_json = False
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    cfg.save_folder = tempfile.mkdtemp(prefix="benchmarl_")
    return cfg


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algorithm", choices=sorted(ALGORITHMS), required=True)
    p.add_argument("--seed", type=int, default=0, help="training seed t (0–99): worlds t·10000 + e")
    p.add_argument("--agent-steps", type=int, default=1_536_000, help="budget in agent-steps (frames × 12 drones)")
    p.add_argument("--worlds", type=int, default=32, help="worlds per collection (BenchMARL's n_envs_per_worker)")
    p.add_argument("--out", default="runs/benchmarl")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--no-conflict-features", action="store_true")
    args = p.parse_args(argv)
    protocol.train_world_seeds(args.seed, args.worlds)  # validates the training seed
    torch.manual_seed(args.seed)
    name = f"benchmarl_{args.algorithm}_s{args.seed}"
    out = Path(args.out) / name
    out.mkdir(parents=True, exist_ok=True)

    frames_per_batch = args.worlds * 160
    n_drones = 12
    batches = max(1, round(args.agent_steps / (frames_per_batch * n_drones)))
    cfg = experiment_config(args.worlds, batches)
    overrides = {} if args.no_conflict_features else {"observation": ObservationConfig(conflict_features=True)}
    task = SwarmTask.RANDOM.get_task(config=overrides)
    mlp = MlpConfig.get_from_yaml()
    experiment = Experiment(
        task=task,
        algorithm_config=masked(ALGORITHMS[args.algorithm].get_from_yaml()),
        model_config=mlp,
        critic_model_config=mlp,
        seed=args.seed,
        config=cfg,
    )
    t0 = time.perf_counter()
    experiment.run()
    wall = time.perf_counter() - t0
    path = out / f"{name}.pt"
    torch.save(experiment.policy, path)
    first = world_seed(args.seed)
    env_cfg = make_config("random", **overrides)
    meta = {
        "algo": f"BenchMARL {args.algorithm.upper()} (masked losses)",
        "training_seed": args.seed,
        "train_world_seeds": [[first, first + args.worlds - 1]],
        "eval_seeds_first": protocol.EVAL_SEED_BASE,
        "scenario": "random",
        "command": "python3 baselines/train_benchmarl.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "observation": {"conflict_features": not args.no_conflict_features},
        "local_obs_dim": _core.CoreEnv(env_cfg.to_json(), 0).obs_dim,
        "action_dim": 3,
        "agent_steps": cfg.max_n_frames * n_drones,
        "frames": cfg.max_n_frames,
        "worlds": args.worlds,
        "train_seconds": wall,
    }
    write_sidecar(path, **meta)
    print(f"saved {path} ({wall:.0f} s, {cfg.max_n_frames * n_drones / wall:,.0f} agent-steps/s)")
    if args.eval_episodes > 0:
        rows = ev.evaluate(f"benchmarl:{path}", "random", episodes=args.eval_episodes, progress=False)
        s = ev.summarize(rows)
        print(ev.format_summary(name, s))
        ev.write_results(rows, s, out, f"eval_{name}")
        meta["evaluation"] = s
    (out / f"{name}_train.json").write_text(json.dumps(meta, indent=2, default=lambda o: None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
