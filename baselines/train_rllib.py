#!/usr/bin/env python3
"""Parameter-shared PPO with Ray RLlib (new API stack), on one machine or a Ray cluster.

    python baselines/train_rllib.py --timesteps 1500000 --conflict-features           # local Ray
    ray get-auth-token --generate                     # on the head machine: ~/.ray/auth_token
    ray start --head --port 6379                      # on the head machine
    ray start --address HEAD_IP:6379                  # on every other machine, with the head's token
    python baselines/train_rllib.py --address auto --env-runners 8 --envs-per-runner 16 ...

Ray 2.61 authenticates every node and driver with the cluster's token (``RAY_AUTH_TOKEN``, else
the file ``RAY_AUTH_TOKEN_PATH`` names, else ``~/.ray/auth_token``); without it, or with
another, ``--address`` fails within seconds with a message saying which and how to fix it.

One RLModule ``"shared"`` flies every drone (``policy_mapping_fn`` → ``"shared"``). Env runners
(``--env-runners``, Ray actors placed anywhere in the cluster) each step ``--envs-per-runner``
worlds: ``--adapter batch`` (default) steps the Rust batch (swarm_env.integrations.rllib.SwarmBatchEnvRunner),
``--adapter pettingzoo`` RLlib's MultiAgentEnvRunner over ParallelPettingZooEnv. The learner
(PPO updates) runs in this driver process, or with ``--num-learners L`` in L learner actors
(one CPU each, anywhere in the cluster, ``--learner-resource`` pins them) that train
data-parallel on 1/L of every batch and minibatch each.

Writes <out>/checkpoint (``algo.save_to_path``; also every ``--checkpoint-every`` iterations)
with a sidecar <out>/checkpoint/swarm.json (training worlds, observation options, budget),
RLlib's per-iteration results (<out>/logs: result.json, progress.csv and TensorBoard events),
a progress line per iteration, <out>/rllib_curve.png, and the final evaluation on held-out
seeds with the project's own evaluation (``swarm-env evaluate --policy rllib:<out>/checkpoint``):
<out>/eval_rllib.{csv,json} and <out>/rllib_train.json.
"""

from __future__ import annotations

import json
import math
import os
import socket
import sys
import time
from pathlib import Path

import common

from swarm_env import protocol


def parse_address(address: str | None) -> str | None:
    """``None`` (start a local Ray), ``"auto"`` or ``"HOST:PORT"``; ValueError otherwise."""
    if address is None or address == "auto":
        return address
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address must be 'auto' or HOST:PORT, got {address!r}")
    return address


def check_reachable(address: str, timeout: float) -> None:
    """Fails fast (ConnectionError) when no Ray head listens at HOST:PORT: Ray itself retries
    for a minute or more before giving up on an unreachable GCS."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise ConnectionError(
            f"no Ray head node reachable at {address} ({e}); start one with `ray start --head --port {port}` "
            f"or pass the address `ray start` printed"
        ) from e


def token_source() -> tuple[str | None, str]:
    """Where Ray reads this machine's authentication token from, in Ray's order (the variable
    RAY_AUTH_TOKEN, else the file RAY_AUTH_TOKEN_PATH names, else ~/.ray/auth_token): (the
    source, or None when none holds a token; what was looked at)."""
    if os.environ.get("RAY_AUTH_TOKEN", "").strip():
        return "the variable RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN"
    named = os.environ.get("RAY_AUTH_TOKEN_PATH")
    path = Path(named) if named else Path.home() / ".ray" / "auth_token"
    where = f"RAY_AUTH_TOKEN_PATH={named}" if named else str(path)
    try:
        has = bool(path.read_text().strip())
    except OSError:
        has = False
    return (where if has else None), where


def auth_error(address: str, ray_message: str) -> str:
    """The refusal of a cluster's token authentication, in the user's terms: no token here, or
    one the head does not accept — and where the right one comes from."""
    source, where = token_source()
    if where == "RAY_AUTH_TOKEN":  # it wins over the files: that is where the head's token goes
        put = "in the variable RAY_AUTH_TOKEN (it takes precedence over any token file)"
    elif where.startswith("RAY_AUTH_TOKEN_PATH="):
        put = f"in the file {where.split('=', 1)[1]} (RAY_AUTH_TOKEN_PATH)"
    else:
        put = f"in {where} here (or in the variable RAY_AUTH_TOKEN)"
    fix = f"run `ray get-auth-token` on the head node and put its output {put}"
    first = ray_message.split(". ", 1)[0].strip().rstrip(".")
    if source is None:
        what = (
            f"the Ray cluster at --address {address} needs its authentication token and there is none here "
            f"(no RAY_AUTH_TOKEN, nothing in {where})"
        )
    elif "InvalidAuthToken" in ray_message:
        what = (
            f"the Ray cluster at --address {address} refused the authentication token from {source}: "
            "it is not the token of that cluster's head"
        )
    else:  # e.g. a head started with RAY_AUTH_MODE=disabled, which refuses any token
        what = f"cannot authenticate to the Ray cluster at --address {address} with the token from {source}"
    return f"{what}; {fix} (Ray: {first})"


def connect(address: str | None, timeout: float) -> None:
    import ray
    from ray.exceptions import AuthenticationError

    if address is None:
        ray.init(include_dashboard=False)
        return
    if address != "auto":
        check_reachable(address, timeout)
    try:
        ray.init(address=address)
    except AuthenticationError as e:  # a ConnectionError too: the token is missing or not the cluster's
        raise ConnectionError(auth_error(address, e.message)) from e
    except (ConnectionError, RuntimeError) as e:
        raise ConnectionError(f"cannot join the Ray cluster at --address {address}: {e}") from e


def parse_resources(items: list[str], flag: str) -> dict[str, float]:
    """``NAME[=AMOUNT]`` items (AMOUNT defaults to 1) as Ray custom resources."""
    resources = {}
    for item in items:
        name, _, amount = item.partition("=")
        try:
            value = float(amount or 1)
        except ValueError:
            value = float("nan")
        if not name or not (math.isfinite(value) and value > 0):
            raise ValueError(f"{flag} {item!r}: expected NAME or NAME=AMOUNT with a positive number")
        resources[name] = value
    return resources


def cluster_summary() -> dict:
    import ray

    nodes = [n for n in ray.nodes() if n.get("Alive")]
    return {
        "nodes": len(nodes),
        "cpus": sum(n["Resources"].get("CPU", 0) for n in nodes),
        "node_ips": sorted(n["NodeManagerAddress"] for n in nodes),
    }


def runner_report(algo) -> list[dict]:
    """Per remote env runner: node id and address, lifetime env-steps sampled (healthy runners)."""
    out = algo.env_runner_group.foreach_env_runner(
        lambda r: {
            "node_id": __import__("ray").get_runtime_context().get_node_id(),
            "node_ip": __import__("ray").util.get_node_ip_address(),
            "worker_index": r.worker_index,
            "env_steps_sampled": int(r.num_env_steps_sampled_lifetime),
        },
        local_env_runner=False,
    )
    return sorted(out, key=lambda d: d["worker_index"])


class ResultLogger:
    """RLlib's per-iteration results: every numeric entry as a TensorBoard scalar (tensorboardX,
    a Ray dependency; tag = the result's key path) and one JSON line per iteration in
    ``result.json``."""

    def __init__(self, logdir: Path) -> None:
        from tensorboardX import SummaryWriter

        self.tb = SummaryWriter(str(logdir))
        self.json = (logdir / "result.json").open("a")

    @staticmethod
    def _flat(d, prefix=""):
        for k, v in d.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                yield from ResultLogger._flat(v, key + "/")
            elif (isinstance(v, (int, float)) and not isinstance(v, bool)) or (hasattr(v, "dtype") and v.ndim == 0):
                yield key, float(v)

    def write(self, result: dict, iteration: int) -> None:
        flat = dict(self._flat(result))
        for k, v in flat.items():
            if math.isfinite(v):
                self.tb.add_scalar(k, v, iteration)
        self.tb.flush()
        self.json.write(json.dumps({"iteration": iteration, **flat}) + "\n")
        self.json.flush()

    def close(self) -> None:
        self.tb.close()
        self.json.close()


def main(argv=None) -> int:
    p = common.base_parser(__doc__.splitlines()[0], "runs/rllib")
    p.add_argument(
        "--address", default=None, help="Ray cluster to join: auto or HOST:PORT (default: start a local Ray)"
    )
    p.add_argument("--connect-timeout", type=float, default=5.0, help="seconds to wait for the head's port")
    p.add_argument("--adapter", choices=["batch", "pettingzoo"], default="batch", help="env runner type")
    p.add_argument("--env-runners", type=int, default=1, help="remote env runners (0: sample in this process)")
    p.add_argument("--envs-per-runner", type=int, default=16, help="worlds per env runner (rows = worlds × 12)")
    p.add_argument("--timesteps", type=float, default=1.5e6, help="training budget in agent-steps")
    p.add_argument("--iterations", type=int, default=None, help="stop after this many iterations instead")
    p.add_argument("--train-batch", type=int, default=None, help="agent-steps per iteration (default 128 × rows)")
    p.add_argument("--minibatch", type=int, default=4096)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--net", type=int, nargs="+", default=[128, 128], help="hidden layer sizes (actor and critic)")
    p.add_argument("--reward-scale", type=float, default=0.05, help="rewards are multiplied by this in training")
    p.add_argument(
        "--runner-resource",
        action="append",
        default=[],
        metavar="NAME[=AMOUNT]",
        help="custom Ray resource each env runner requests (pins runners to nodes started with it)",
    )
    p.add_argument(
        "--num-learners",
        type=int,
        default=0,
        help="learner actors training data-parallel (0: update in this process); batch sizes stay totals",
    )
    p.add_argument(
        "--learner-resource",
        action="append",
        default=[],
        metavar="NAME[=AMOUNT]",
        help="custom Ray resource each learner actor requests (pins learners to nodes started with it)",
    )
    p.add_argument(
        "--checkpoint-every", type=int, default=10, help="iterations between checkpoints (0: only at the end)"
    )
    p.add_argument(
        "--resume",
        default=None,
        metavar="CHECKPOINT",
        help="continue from this algorithm checkpoint (same --seed; the sidecar records it and the total time)",
    )
    p.add_argument("--no-restart", action="store_true", help="do not restart failed env runners (fail instead)")
    args = p.parse_args(argv)

    try:
        address = parse_address(args.address)
    except ValueError as e:
        p.error(str(e))
    for name in ("env_runners", "num_learners"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be ≥ 0")
    if args.envs_per_runner < 1 or not (math.isfinite(args.timesteps) and args.timesteps > 0):
        p.error("--envs-per-runner must be ≥ 1 and --timesteps > 0")
    if not 0 <= args.seed <= protocol.MAX_TRAINING_SEED:
        p.error(f"--seed must be in 0…{protocol.MAX_TRAINING_SEED}")
    try:
        resources = parse_resources(args.runner_resource, "--runner-resource")
        learner_resources = parse_resources(args.learner_resource, "--learner-resource")
    except ValueError as e:
        p.error(str(e))

    prior: dict = {}
    if args.resume:
        from swarm_env.integrations.rllib_policy import read_sidecar

        if not Path(args.resume).is_dir():
            p.error(f"--resume {args.resume!r}: no checkpoint directory there")
        prior = read_sidecar(args.resume)
        if prior.get("training_seed", args.seed) != args.seed:
            p.error(
                f"--resume {args.resume!r} was trained with --seed {prior['training_seed']}, not {args.seed}: "
                "its training worlds would be mislabelled"
            )

    try:
        connect(address, args.connect_timeout)
    except ConnectionError as e:
        print(f"train_rllib.py: error: {e}", file=sys.stderr)
        return 2

    from ray.rllib.algorithms.algorithm import Algorithm

    from swarm_env.integrations import rllib
    from swarm_env.integrations.rllib_policy import write_sidecar

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    logdir = Path(args.tensorboard).resolve() if args.tensorboard else out / "logs"
    logdir.mkdir(parents=True, exist_ok=True)
    cfg = rllib.ppo_config(
        args.adapter,
        common.scenario(args),
        training_seed=args.seed,
        num_env_runners=args.env_runners,
        envs_per_runner=args.envs_per_runner,
        train_batch=args.train_batch,
        minibatch=args.minibatch,
        epochs=args.epochs,
        lr=args.lr,
        net=args.net,
        reward_scale=args.reward_scale,
        runner_resources=resources,
        restart_failed_env_runners=not args.no_restart,
        num_learners=args.num_learners,
        learner_resources=learner_resources,
    )
    n_worlds = max(args.env_runners, 1) * args.envs_per_runner
    train_seeds = protocol.train_world_seeds(args.seed, n_worlds)
    print(
        f"Ray cluster: {cluster_summary()}; {args.env_runners} env runner(s) × {args.envs_per_runner} worlds "
        f"({args.adapter}), {args.num_learners or 'local'} learner(s), train batch "
        f"{cfg.train_batch_size_per_learner * max(args.num_learners, 1)} agent-steps",
        flush=True,
    )
    if args.resume:
        algo = Algorithm.from_checkpoint(str(Path(args.resume).resolve()))
    else:
        algo = cfg.build_algo()
    log = ResultLogger(logdir)
    ckpt = out / "checkpoint"
    curve: list[tuple[int, float, int, float]] = []
    t_start = time.perf_counter()
    it = 0
    steps = 0
    budget = int(args.timesteps)
    status = 0
    try:
        while (it < args.iterations) if args.iterations is not None else (steps < budget):
            t0 = time.perf_counter()
            r = algo.train()
            it += 1
            log.write(r, it)
            er = r.get("env_runners", {})
            lifetime = er.get("num_agent_steps_sampled_lifetime", {})
            steps = int(sum(lifetime.values())) if isinstance(lifetime, dict) else int(lifetime or 0)
            ret = float(er.get("episode_return_mean", float("nan")))
            crash = float(er.get("swarm_crash_rate", float("nan")))
            curve.append((steps, ret / 12.0, int(er.get("num_episodes", 0) or 0), crash))
            sampled = sum(er.get("num_agent_steps_sampled", {}).values()) if er.get("num_agent_steps_sampled") else 0
            dt = time.perf_counter() - t0
            lrn = r.get("learners", {}).get(rllib.SHARED, {})
            print(
                f"iter {it:4d}  agent-steps {steps:>10,}  return/drone {ret / 12.0:8.2f}  crash {crash:5.2f}  "
                f"vf_loss {float(lrn.get('vf_loss', float('nan'))):8.3f}  {dt:5.1f} s  "
                f"{sampled / dt:8,.0f} agent-steps/s (sample+learn)  healthy runners {algo.env_runner_group.num_healthy_remote_workers()}",
                flush=True,
            )
            if args.checkpoint_every and it % args.checkpoint_every == 0:
                algo.save_to_path(str(ckpt))
    except Exception as e:  # a lost node with restarts off, a learner error: a clear message, no hang
        print(
            f"train_rllib.py: error: training stopped at iteration {it + 1}: {type(e).__name__}: {e}", file=sys.stderr
        )
        status = 1
    train_seconds = time.perf_counter() - t_start
    runners = runner_report(algo) if args.env_runners > 0 else []
    algo.save_to_path(str(ckpt))
    algo.stop()
    log.close()
    meta = {
        "algo": "PPO (RLlib)",
        "mode": "shared",
        "obs": "local",
        "module_id": rllib.SHARED,
        "adapter": args.adapter,
        "training_seed": args.seed,
        "train_world_seeds": protocol.seed_ranges(train_seeds),
        "eval_seeds_first": args.eval_seed,
        "scenario": args.scenario,
        "observation": {"conflict_features": bool(args.conflict_features)},
        **({"training_reward": common.reward_overrides(args)} if common.reward_overrides(args) else {}),
        "command": "python3 baselines/train_rllib.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "timesteps": steps,
        "iterations": it,
        "train_seconds": train_seconds,
        "env_runners": args.env_runners,
        "envs_per_runner": args.envs_per_runner,
        "num_learners": args.num_learners,
        "net": list(args.net),
        "reward_scale": args.reward_scale,
        "ray_cluster": cluster_summary(),
        "runners": runners,
        "train_seconds_total": train_seconds + float(prior.get("train_seconds_total", prior.get("train_seconds", 0.0))),
    }
    if args.resume:
        meta["resumed_from"] = {
            "checkpoint": args.resume,
            **{k: prior.get(k) for k in ("timesteps", "iterations", "train_seconds_total", "train_seconds", "command")},
        }
    write_sidecar(ckpt, **meta)
    print(f"saved {ckpt} ({it} iterations, {steps:,} agent-steps, {train_seconds:.0f} s)")
    for rr in runners:
        print(
            f"  env runner {rr['worker_index']} on node {rr['node_id'][:12]} ({rr['node_ip']}): "
            f"{rr['env_steps_sampled']:,} env-steps"
        )
    common.plot_learning(curve, out / "rllib_curve.png", "RLlib PPO: the shared drone policy in training")
    summaries = {}
    if status == 0 and args.eval_episodes > 0:
        from swarm_env import evaluate as ev

        rows = ev.evaluate(
            f"rllib:{ckpt}",
            common.eval_scenario(args),
            episodes=args.eval_episodes,
            seed=args.eval_seed,
            progress=not args.no_progress,
        )
        s = ev.summarize(rows)
        print(ev.format_summary("rllib (PPO, shared)", s))
        ev.write_results(rows, s, out, "eval_rllib")
        summaries["evaluation"] = s
    (out / "rllib_train.json").write_text(
        json.dumps({**meta, "curve": curve, **summaries}, indent=2, default=lambda o: None)
    )
    return status


if __name__ == "__main__":
    raise SystemExit(main())
