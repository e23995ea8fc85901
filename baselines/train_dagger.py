#!/usr/bin/env python3
"""DAgger with the batched PSO-MPC expert: the learner flies, the expert labels what it visits.

    python baselines/train_dagger.py --rounds 12 --round-steps 480 --worlds 16 --seed 0
    python baselines/train_dagger.py --teacher runs/teacher/ppo_privileged.zip --conflict-features
                                     # distil a (privileged) trained policy instead of the expert

Round 0 is behaviour cloning: the expert flies (β = 1). In round i ≥ 1 each world is flown, at
every step, by the expert with probability β_i = β₀ · decay^(i−1) and by the current learner
otherwise (Ross et al., 2011, "A reduction of imitation learning and structured prediction to
no-regret online learning"). The batched expert (Rust, one controller per world) runs
alongside the learner's worlds and labels **every** visited state: its internal plan (held
subgroup shifts, phase, return ramp) follows the trajectory actually flown, exactly as in its
own closed loop. The labels aggregate over rounds and the policy is refit on all of them
(warm-started) by least squares on the Gaussian's mean; its log-std is then set to the
residual's maximum-likelihood value (so PPO can fine-tune the result).

Validation: a disjoint block of worlds of the same training seed is flown by the current
learner alone (β = 0) each round and labelled by the expert; its loss (mean squared error to
the expert's labels on the learner's own state distribution, never trained on) and its crash
rate are the learning curve. Everything lands in <out>/NAME.zip (+ sidecar; ``--name``, default
dagger), the curve <out>/NAME_curve.png, TensorBoard (--tensorboard) and the final held-out evaluation.

``--teacher ZIP`` labels with a trained shared SB3 policy instead (:class:`TeacherLabels`):
teacher → student distillation. A privileged teacher (``train_ppo.py --privileged``: it reads
the world's global state, true obstacle states included) labels each drone's state from its
own observation and the global state; the student learns from the drone's observation alone,
on the states its own flying reaches. The student's scenario and observation flags must be
the teacher's (checked against its sidecar).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import common
import numpy as np


class Dataset:
    """Aggregated (observation, expert label) pairs in growing preallocated arrays."""

    def __init__(self, obs_dim: int, capacity: int = 1 << 20) -> None:
        self.obs = np.empty((capacity, obs_dim), np.float32)
        self.act = np.empty((capacity, 3), np.float32)
        self.n = 0

    def add(self, obs: np.ndarray, act: np.ndarray) -> None:
        m = len(obs)
        if self.n + m > len(self.obs):
            cap = max(2 * len(self.obs), self.n + m)
            self.obs = np.resize(self.obs, (cap, self.obs.shape[1]))
            self.act = np.resize(self.act, (cap, 3))
        self.obs[self.n : self.n + m] = obs
        self.act[self.n : self.n + m] = np.clip(act, -1.0, 1.0)
        self.n += m


class TeacherLabels:
    """A trained shared SB3 policy as DAgger's labeller: ``act(batch)`` is its deterministic
    action for every row of ``batch`` from the input it was trained on — the drone's
    observation, followed by the world's global state for a privileged teacher (sidecar
    ``"obs": "local+state"``). Raises ValueError for a teacher of another kind or of another
    scenario or observation layout than ``args``'s."""

    def __init__(self, path: str, batch, args) -> None:
        from swarm_env.integrations.sb3 import NumpyActor, load_model

        model, self.meta = load_model(path)
        obs_mode = self.meta.get("obs", "local")
        if self.meta.get("mode") != "shared" or obs_mode not in ("local", "local+state"):
            raise ValueError(
                f"--teacher {path}: needs a shared policy on the drone's observation (+ the global state), got mode "
                f"{self.meta.get('mode')!r} with obs {obs_mode!r}"
            )
        if self.meta.get("residual") or int(self.meta.get("observation", {}).get("frame_stack", 1)) != 1:
            raise ValueError(f"--teacher {path}: a residual or frame-stacked teacher cannot label single states")
        for field, want, got in (
            ("scenario", args.scenario, self.meta.get("scenario", "random")),
            (
                "dynamics.action",
                getattr(args, "action_level", None) or "acceleration",  # every preset flies at acceleration by default
                self.meta.get("dynamics", {}).get("action", "acceleration"),
            ),
            (
                "conflict_features",
                args.conflict_features,
                self.meta.get("observation", {}).get("conflict_features", False),
            ),
        ):
            if want != got:
                raise ValueError(f"--teacher {path} was trained with {field} = {got!r}, this run has {want!r}")
        self.with_state = obs_mode == "local+state"
        width = batch.obs_dim + (batch.state_dim if self.with_state else 0)
        if model.observation_space.shape != (width,):
            raise ValueError(
                f"--teacher {path} reads {model.observation_space.shape} per drone; this scenario gives ({width},)"
            )
        try:
            self.actor = NumpyActor(model.policy)
        except TypeError as e:  # e.g. a SAC policy: not a diagonal-Gaussian actor-critic MLP
            raise ValueError(f"--teacher {path}: {e}") from None

    def act(self, batch) -> np.ndarray:
        obs = batch.observations()
        if self.with_state:
            obs = np.concatenate([obs, np.repeat(batch.states(), batch.n_drones, axis=0)], axis=1)
        return self.actor(obs)


def rollout(batch, expert, policy, steps: int, beta: float, rng: np.random.Generator, data: Dataset | None):
    """Flies the batch for ``steps`` steps: per world and step the expert with probability
    ``beta``, else the learner; the expert labels every state. Returns (episodes ended,
    episodes with a crash, mean return per drone of the ended episodes, label MSE of the
    learner's actions on the visited states)."""
    n = batch.n_drones
    ended = crashed = 0
    returns: list[float] = []
    se, cnt = 0.0, 0
    for _ in range(steps):
        obs = batch.observations()
        label = expert.act(batch)
        own = policy(obs)
        se += float(np.sum((own - np.clip(label, -1, 1)) ** 2))
        cnt += own.size
        if beta >= 1.0:
            act = label
        elif beta <= 0.0:
            act = own
        else:
            use_expert = np.repeat(rng.random(batch.num_worlds) < beta, n)
            act = np.where(use_expert[:, None], label, own).astype(np.float32)
        if data is not None:
            data.add(obs, label)
        _, _, _, _, done = batch.step(np.ascontiguousarray(act, dtype=np.float32))
        for e in done:
            end = batch.episode_end(e)
            ended += 1
            crashed += int(end["crashed"] > 0)
            returns.append(float(end["mean_return"]))
    return ended, crashed, (float(np.mean(returns)) if returns else math.nan), se / max(cnt, 1)


def fit(model, data: Dataset, steps: int, batch_size: int, lr: float, gen) -> float:
    """Least squares of the policy's mean action on the aggregate; returns the mean loss of
    the last 10 % of the steps. Sets log-std to the residual's ML value afterwards."""
    import torch

    policy = model.policy
    # The actor only: the critic is untouched and the log-std is set in closed form below.
    actor = [p for n_, p in policy.named_parameters() if n_.startswith(("mlp_extractor.policy_net", "action_net"))]
    opt = torch.optim.Adam(actor, lr=lr)
    o = torch.from_numpy(data.obs[: data.n])
    a = torch.from_numpy(data.act[: data.n])
    tail: list[float] = []
    for k in range(steps):
        idx = torch.randint(0, data.n, (min(batch_size, data.n),), generator=gen)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(o[idx])))
        loss = ((mean - a[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if k >= steps - max(steps // 10, 1):
            tail.append(loss.item())
    with torch.no_grad():
        sub = torch.randint(0, data.n, (min(data.n, 200_000),), generator=gen)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(o[sub])))
        sd = ((mean - a[sub]) ** 2).mean(0).sqrt().clamp_min(1e-3)
        policy.log_std.copy_(sd.log())
    return float(np.mean(tail))


def main(argv=None) -> int:
    p = common.base_parser(__doc__.splitlines()[0], "runs/dagger")
    p.add_argument("--expert", default=None, help="expert policy that labels the states (default: pso-mpc)")
    p.add_argument(
        "--teacher",
        default=None,
        metavar="ZIP",
        help="label with this trained shared SB3 policy instead of --expert (e.g. train_ppo.py --privileged's)",
    )
    p.add_argument("--worlds", type=int, default=16, help="training worlds (rows = worlds × 12)")
    p.add_argument("--val-worlds", type=int, default=4, help="validation worlds (flown by the learner alone)")
    p.add_argument("--rounds", type=int, default=12, help="DAgger rounds, the behaviour-cloning one (i = 0) included")
    p.add_argument("--round-steps", type=int, default=480, help="batch steps flown per round")
    p.add_argument("--val-steps", type=int, default=320, help="batch steps of the validation worlds per round")
    p.add_argument("--beta0", type=float, default=0.5, help="expert share β₁ (in round i = 1)")
    p.add_argument("--beta-decay", type=float, default=0.6, help="β_i = β0 · decay^(i−1)")
    p.add_argument("--fit-steps", type=int, default=600, help="gradient steps per round")
    p.add_argument("--batch-size", type=int, default=2048)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--name", default="dagger", help="model name (<out>/NAME.zip, eval_NAME.*)")
    p.add_argument("--net", type=int, nargs="+", default=[128, 128], help="hidden layer sizes")
    p.add_argument("--activation", choices=list(common.ACTIVATIONS), default="tanh", help="hidden-layer activation")
    p.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (the expert uses the cores)")
    p.add_argument("--eval-shield", action="store_true", help="also evaluate with the safety shield")
    args = p.parse_args(argv)
    if args.teacher and args.expert:
        p.error("--teacher and --expert are two labellers: give one")
    args.expert = args.expert or ("pso-mpc" if not args.teacher else None)

    import torch
    from stable_baselines3 import PPO
    from tqdm.auto import tqdm

    from swarm_env import _core
    from swarm_env.expert import expert_config
    from swarm_env.integrations.sb3 import NumpyActor
    from swarm_env.vector import SwarmVecEnv

    torch.set_num_threads(args.torch_threads)
    common.seed_everything(args.seed)
    seeds = common.world_seeds(args, args.worlds)
    val_seeds = common.world_seeds(args, args.val_worlds, offset=args.worlds)
    cfg = common.scenario(args)
    cfg_json = cfg.to_json()
    batch = _core.BatchEnv(cfg_json, seeds)
    vbatch = _core.BatchEnv(cfg_json, val_seeds)
    teacher = None
    if args.teacher:
        try:
            teacher = TeacherLabels(args.teacher, batch, args)
        except (ValueError, FileNotFoundError) as e:
            p.error(str(e))
        expert = vexpert = teacher
        teacher_worlds = [k for a, b in teacher.meta.get("train_world_seeds", []) for k in range(a, b + 1)]
    else:
        teacher_worlds = []
        ex_json = expert_config(args.expert).to_json()
        expert = _core.BatchExpert(ex_json, batch)
        vexpert = _core.BatchExpert(ex_json, vbatch)
    venv = SwarmVecEnv(args.worlds, scenario=cfg, seed=seeds[0])
    model = PPO(
        "MlpPolicy",
        venv,
        policy_kwargs={
            "net_arch": list(args.net),
            "activation_fn": getattr(torch.nn, common.ACTIVATIONS[args.activation]),
        },
        device="cpu",
        tensorboard_log=args.tensorboard,
    )
    writer = None
    if args.tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(Path(args.tensorboard) / "dagger"))
    rng = np.random.default_rng(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    data = Dataset(batch.obs_dim, capacity=args.rounds * args.round_steps * batch.rows)
    curve: list[dict] = []
    bar = tqdm(range(args.rounds), desc="DAgger rounds", disable=args.no_progress)
    with common.Timer() as t:
        for i in bar:
            beta = 1.0 if i == 0 else args.beta0 * args.beta_decay ** (i - 1)
            actor = NumpyActor(model.policy)
            t0 = time.perf_counter()
            ended, crashed, _ret, _ = rollout(batch, expert, actor, args.round_steps, beta, rng, data)
            t1 = time.perf_counter()
            loss = fit(model, data, args.fit_steps, args.batch_size, args.lr, gen)
            t2 = time.perf_counter()
            actor = NumpyActor(model.policy)
            v_end, v_crash, v_ret, v_loss = rollout(vbatch, vexpert, actor, args.val_steps, 0.0, rng, None)
            t3 = time.perf_counter()
            point = {
                "round": i,
                "beta": beta,
                "samples": data.n,
                "train_loss": loss,
                "val_loss": v_loss,
                "val_episodes": v_end,
                "val_crash_rate": v_crash / v_end if v_end else math.nan,
                "val_return": v_ret,
                "rollout_crash_rate": crashed / ended if ended else math.nan,
                "rollout_s": t1 - t0,
                "fit_s": t2 - t1,
                "validation_s": t3 - t2,
            }
            curve.append(point)
            if writer is not None:
                for k, v in point.items():
                    if k != "round":
                        writer.add_scalar(f"dagger/{k}", v, i)
            bar.set_postfix(
                beta=f"{beta:.2f}", loss=f"{loss:.4f}", val=f"{v_loss:.4f}", crash=f"{point['val_crash_rate']:.2f}"
            )
            if args.no_progress:
                print(
                    f"round {i:2d} β={beta:.3f} samples={data.n:,} train={loss:.4f} val={v_loss:.4f} "
                    f"val crash={point['val_crash_rate']:.2f} ({v_end} ep) "
                    f"[{t1 - t0:.0f} s fly, {t2 - t1:.0f} s fit, {t3 - t2:.0f} s validate]",
                    flush=True,
                )
    if writer is not None:
        writer.close()
    print(f"DAgger: {args.rounds} rounds, {data.n:,} labelled states in {t.seconds:.0f} s")
    out = Path(args.out)
    common.plot_learning(
        [(c["samples"], c["val_return"], c["val_episodes"], c["val_crash_rate"]) for c in curve],
        out / f"{args.name}_curve.png",
        "DAgger: the learner on its own validation worlds",
        xlabel="labelled states",
    )
    common.finish(
        model,
        out,
        args.name,
        "PPO",
        "shared",
        args,
        {
            "expert": args.expert,
            **(
                {
                    "teacher": {
                        "path": args.teacher,
                        "obs": teacher.meta.get("obs", "local"),
                        "train_world_seeds": teacher.meta.get("train_world_seeds"),
                    }
                }
                if teacher
                else {}
            ),
            "rounds": args.rounds,
            "labelled_states": int(data.n),
            "train_seconds": t.seconds,
            "net": list(args.net),
            "activation": args.activation,
            "val_world_seeds": val_seeds,
            "curve_rounds": curve,
        },
        # The student learnt from the teacher's worlds too: its evaluation refuses them as well.
        sorted(set(seeds + val_seeds + teacher_worlds)),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
