"""Shared pieces of the training scripts: env construction, learning curves, evaluation."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env import evaluate as ev
from swarm_env import protocol
from swarm_env.config import ACTION_LEVELS
from swarm_env.integrations.sb3 import write_sidecar

# --activation: the hidden layers' nonlinearity, by the name of its torch.nn class.
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU"}


def base_parser(description: str, out_default: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument(
        "--scenario",
        choices=["paper", "random", "hard", "quadrotor", "field"],
        default="random",
        help="training scenario (the final evaluation flies the held-out scenarios of the same preset for hard, "
        "quadrotor and field, else of `random`)",
    )
    p.add_argument(
        "--action-level",
        choices=list(ACTION_LEVELS),
        default=None,
        help="DynamicsConfig.action of the training env (quadrotor only; default: the preset's, acceleration); "
        "recorded in the sidecar and applied at evaluation",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"training seed (0–{protocol.MAX_TRAINING_SEED}): seeds torch/numpy and keys the training worlds "
        f"seed·{protocol.TRAIN_SEED_STRIDE} + e (disjoint from the evaluation seeds)",
    )
    p.add_argument("--out", default=out_default, help="output directory (model, curve, evaluation)")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="write TensorBoard logs here")
    p.add_argument(
        "--eval-episodes", type=int, default=100, help="final evaluation episodes (held-out random or hard scenarios)"
    )
    p.add_argument(
        "--eval-seed", type=int, default=protocol.EVAL_SEED_BASE, help="first seed of the final (held-out) evaluation"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--conflict-features",
        action="store_true",
        help="observe per obstacle the time to closest approach and the predicted miss vector "
        "(ObservationConfig.conflict_features; recorded in the sidecar and applied at evaluation)",
    )
    p.add_argument(
        "--reward",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change a RewardConfig weight of the training env only, e.g. --reward obstacle_margin_m=4 "
        "(repeatable; recorded in the sidecar; evaluation reports the default reward)",
    )
    return p


def reward_overrides(args: argparse.Namespace) -> dict[str, float]:
    """``--reward FIELD=VALUE`` flags as a dict (``SystemExit`` naming a bad one)."""
    return parse_reward_items(getattr(args, "reward", []) or [], "--reward")


def parse_reward_items(items, flag: str) -> dict[str, float]:
    """``FIELD=VALUE`` strings (RewardConfig fields) as a dict; ``SystemExit`` naming ``flag``
    and the bad item."""
    import dataclasses

    from swarm_env.config import RewardConfig

    fields = {f.name for f in dataclasses.fields(RewardConfig)}
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            raise SystemExit(f"{flag} expects FIELD=VALUE with FIELD in {sorted(fields)}, got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise SystemExit(f"{flag} {name}: {value!r} is not a number") from None
    return out


def parse_obstacle_items(items, flag: str, preset: str) -> dict[str, Any]:
    """``obstacles.FIELD=VALUE`` strings as overrides of the preset's obstacle generator
    (``RandomObstacles``): a range field takes ``LO:HI``, a scalar one a number; ``SystemExit``
    naming ``flag`` and the bad item. The values are checked by the config itself."""
    import dataclasses

    from swarm_env.config import RandomObstacles, make_config

    if not items:
        return {}
    gen = make_config(preset).obstacles
    if not isinstance(gen, RandomObstacles):
        raise SystemExit(f"{flag}: obstacles.* needs a preset with random obstacles, not {preset!r}")
    current = {f.name: getattr(gen, f.name) for f in dataclasses.fields(gen)}
    out: dict[str, Any] = {}
    for item in items:
        name, _, value = item.partition("=")
        field = name.removeprefix("obstacles.")
        if field not in current:
            raise SystemExit(f"{flag} expects obstacles.FIELD=VALUE with FIELD in {sorted(current)}, got {item!r}")
        try:
            if isinstance(current[field], tuple):
                parts = [float(v) for v in value.split(":")]
                if len(parts) != len(current[field]):
                    raise ValueError
                ints = all(isinstance(v, int) for v in current[field])
                if ints and not all(v.is_integer() for v in parts):
                    raise ValueError
                out[field] = tuple(int(v) if ints else v for v in parts)
            else:
                out[field] = type(current[field])(float(value))
        except ValueError:
            shape = ":".join(["V"] * len(current[field])) if isinstance(current[field], tuple) else "V"
            raise SystemExit(f"{flag} obstacles.{field}: expected {shape}, got {value!r}") from None
    return out


def curriculum_stages(args: argparse.Namespace, total: int) -> list[dict[str, Any]]:
    """The training stages of ``--curriculum STEPS:FIELD=VALUE[,FIELD=VALUE]`` (in order), then
    the last stage on ``--reward`` and the preset's obstacles for the rest of ``total``
    agent-steps. A FIELD is a RewardConfig weight (over ``--reward``) or ``obstacles.FIELD``
    of the preset's obstacle generator (``obstacles.count=1:2``). Each stage is
    ``{"timesteps": n, "reward": {field: value}, "obstacles": {field: value}}``; ``SystemExit``
    naming a bad stage. Without ``--curriculum``: one stage."""
    base = reward_overrides(args)
    stages: list[dict[str, Any]] = []
    for text in getattr(args, "curriculum", []) or []:
        steps, sep, rest = text.partition(":")
        try:
            n = int(float(steps))
        except ValueError:
            n = 0
        if not sep or n <= 0 or not rest:
            raise SystemExit(f"--curriculum expects STEPS:FIELD=VALUE[,FIELD=VALUE] with STEPS > 0, got {text!r}")
        items = rest.split(",")
        obstacle_items = [i for i in items if i.startswith("obstacles.")]
        reward = parse_reward_items([i for i in items if not i.startswith("obstacles.")], "--curriculum")
        obstacles = parse_obstacle_items(obstacle_items, "--curriculum", getattr(args, "scenario", "random"))
        stages.append({"timesteps": n, "reward": {**base, **reward}, "obstacles": obstacles})
    left = total - sum(s["timesteps"] for s in stages)
    if left <= 0:
        raise SystemExit(f"--curriculum stages use {total - left} agent-steps, not fewer than --timesteps {total}")
    stages.append({"timesteps": left, "reward": base, "obstacles": {}})
    return stages


def staged_linear_lr(lr: float, start: int, length: int, total: int):
    """The learning rate of ``--lr-schedule linear`` for a stage trained by its own
    ``learn()`` call: ``lr·(1 − n/total)`` at ``n`` agent-steps of the whole run, from the
    progress SB3 passes (it runs 1 → 0 over n = 0 … start + length: a call continuing from
    ``start`` steps sets its horizon to start + length). One stage of the whole run:
    ``lr·progress``."""

    def schedule(progress: float) -> float:
        steps = (1.0 - progress) * (start + length)
        return lr * max(0.0, 1.0 - steps / total)

    return schedule


def scenario(args: argparse.Namespace, reward: dict[str, float] | None = None, obstacles: dict[str, Any] | None = None):
    """The training scenario config (preset + the observation options of the flags; the
    reward overrides of ``--reward``, or ``reward`` when given, e.g. a curriculum stage's, and
    a stage's obstacle-generator overrides ``obstacles``)."""
    import dataclasses

    from swarm_env.config import make_config

    cfg = make_config(args.scenario)
    level = getattr(args, "action_level", None)
    if level is not None and level != cfg.dynamics.action:
        if cfg.dynamics.model != "quadrotor" and level != "acceleration":
            raise SystemExit(f"--action-level {level} needs the quadrotor (--scenario quadrotor)")
        cfg = dataclasses.replace(cfg, dynamics=dataclasses.replace(cfg.dynamics, action=level))
    if getattr(args, "conflict_features", False):
        cfg = dataclasses.replace(cfg, observation=dataclasses.replace(cfg.observation, conflict_features=True))
    if reward is None:
        reward = reward_overrides(args)
    if reward:
        cfg = dataclasses.replace(cfg, reward=dataclasses.replace(cfg.reward, **reward))
    if obstacles:
        try:
            cfg = dataclasses.replace(cfg, obstacles=dataclasses.replace(cfg.obstacles, **obstacles))
        except (TypeError, ValueError) as e:
            raise SystemExit(f"--curriculum obstacles {obstacles}: {e}") from None
    return cfg


def eval_preset(training_scenario: str) -> str:
    """The preset of the final evaluation of a model trained on ``training_scenario``:
    ``hard``, ``quadrotor`` or ``field`` itself (``hard``'s 5 obstacle slots, the quadrotor's
    dynamics, the field sensing; the action level comes from the sidecar), else ``random``
    (the paper scenario is a single world)."""
    return training_scenario if training_scenario in ("hard", "quadrotor", "field") else "random"


def eval_scenario(args: argparse.Namespace) -> str:
    """:func:`eval_preset` of the run's ``--scenario``."""
    return eval_preset(args.scenario)


def world_seeds(args: argparse.Namespace, num_worlds: int, offset: int = 0) -> list[int]:
    """The protocol's keys of this run's training worlds (``offset`` selects a disjoint block
    of the same training seed, e.g. for validation worlds)."""
    seeds = protocol.train_world_seeds(args.seed, offset + num_worlds)
    return seeds[offset:]


def seed_everything(seed: int) -> None:
    """torch, numpy and random, without reseeding any env (the worlds keep the protocol's keys)."""
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(seed)


def learning_curve_callback(n_drones: int = 12):
    """An SB3 callback recording (timesteps, mean return over the row-episodes ended since
    the last record, their count, share of world-episodes with a crash) from VecMonitor's
    ``info["episode"]`` and SwarmVecEnv's ``info["episode_crashed"]``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.points: list[tuple[int, float, int, float]] = []
            self._buf: list[float] = []
            self._crash: list[bool] = []

        def _on_step(self) -> bool:
            for r, info in enumerate(self.locals.get("infos", [])):
                ep = info.get("episode")
                if ep is not None:
                    self._buf.append(float(ep["r"]))
                    if r % n_drones == 0 and "episode_crashed" in info:
                        self._crash.append(bool(info["episode_crashed"]))
            if len(self._buf) >= 64 * n_drones:
                rate = float(np.mean(self._crash)) if self._crash else float("nan")
                self.points.append((self.num_timesteps, float(np.mean(self._buf)), len(self._buf), rate))
                self.logger.record("swarm/crash_rate", rate)
                self._buf.clear()
                self._crash.clear()
            return True

    return Curve()


def throughput_callback(excluded=lambda: 0.0):
    """An SB3 callback timing the two phases of on-policy training: the rollouts (env steps,
    policy inference, buffer, and the callbacks' per-step work such as checkpoints) and the
    updates (everything between a rollout's end and the next one's start, and after the
    last). ``excluded()`` gives the seconds other callbacks have spent so far (the validation
    screen's evaluations), left out of the updates; put this callback last, so that it runs
    after them. :meth:`summary` gives the figures, with torch's intra-op thread count."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Throughput(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rollout_s = self.update_s = 0.0
            self._start: float | None = None
            self._end: tuple[float, float] | None = None  # (time, excluded()) at a rollout's end

        def _on_step(self) -> bool:
            return True

        def _close_update(self, now: float) -> None:
            if self._end is not None:
                t, x = self._end
                self.update_s += now - t - (excluded() - x)
                self._end = None

        def _on_rollout_start(self) -> None:
            self._start = time.perf_counter()
            self._close_update(self._start)

        def _on_rollout_end(self) -> None:
            now = time.perf_counter()
            if self._start is not None:
                self.rollout_s += now - self._start
            self._end = (now, excluded())

        def _on_training_end(self) -> None:
            self._close_update(time.perf_counter())

        def summary(self, agent_steps: int) -> dict[str, float]:
            import torch

            total = self.rollout_s + self.update_s
            return {
                "agent_steps": int(agent_steps),
                "rollout_s": round(self.rollout_s, 3),
                "update_s": round(self.update_s, 3),
                "agent_steps_per_s": round(agent_steps / total, 1) if total > 0 else float("nan"),
                "torch_threads": torch.get_num_threads(),
            }

    return Throughput()


def plot_learning(points, path: Path, title: str, xlabel: str = "agent-steps") -> Path:
    """Two panels over training: mean episode return per drone, and the share of episodes in
    which a drone crashed. ``points``: (x, return, count, crash rate) tuples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9.6, 3.4))
    if points:
        x = [p[0] for p in points]
        a.plot(x, [p[1] for p in points], lw=1.5, color="tab:blue")
        b.plot(x, [p[3] for p in points], lw=1.5, color="tab:red")
    a.set_ylabel("mean episode return per drone")
    b.set_ylabel("episodes with a crash")
    b.set_ylim(0, 1)
    for ax in (a, b):
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_curve(points: list[tuple[float, float]], path: Path, title: str, xlabel: str, ylabel: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    if points:
        x, y = zip(*points)
        ax.plot(x, y, lw=1.5, color="tab:blue")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def run_meta(args: argparse.Namespace, train_seeds: list[int], spec: dict[str, Any] | None) -> dict[str, Any]:
    """What a model's sidecar records about its run: the env's model spec, the training seed
    and worlds, the command, and the observation, dynamics and reward options."""
    dynamics = scenario(args).dynamics
    reward = reward_overrides(args)
    return {
        **(spec or {"obs": "local"}),
        "training_seed": args.seed,
        "train_world_seeds": protocol.seed_ranges(train_seeds),
        "eval_seeds_first": args.eval_seed,
        "scenario": args.scenario,
        "command": "python3 baselines/" + Path(sys.argv[0]).name + " " + " ".join(sys.argv[1:]),
        "observation": {
            "conflict_features": bool(getattr(args, "conflict_features", False)),
            **({"frame_stack": args.frame_stack} if getattr(args, "frame_stack", 1) > 1 else {}),
        },
        "dynamics": {"model": dynamics.model, "action": dynamics.action},
        **({"training_reward": reward} if reward else {}),
    }


def validation_selection_callback(args: argparse.Namespace, folder: Path, meta: Any):
    """An SB3 callback that saves the model (into ``folder``) once it has been trained on
    another ``--select-every`` agent-steps (checked before each rollout, and at the end of
    training, :meth:`finish_training`), evaluates each save on the **validation** scenarios
    ``--select-seed``… (``--select-episodes`` of them, the evaluation preset of
    :func:`eval_scenario`) and keeps the best: the lowest collision rate, ties broken by the
    lower formation RMS. ``meta()`` gives the sidecar fields of a save (the run's so far).
    ``points`` lists (agent-steps, collision rate, formation RMS) per save; ``best`` is
    (path, steps) of the chosen one. With ``--select-final-top K`` > 0, :meth:`finish_training`
    then re-ranks the K best saves on fresh validation scenarios (:func:`final_selection`);
    ``final`` holds that stage's record."""
    from stable_baselines3.common.callbacks import BaseCallback

    every, episodes, first_seed = int(args.select_every), args.select_episodes, args.select_seed
    if first_seed < protocol.TUNE_SEED_BASE:
        raise SystemExit(f"--select-seed must be a validation seed (≥ {protocol.TUNE_SEED_BASE}), got {first_seed}")

    class Select(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.points: list[tuple[int, float, float]] = []
            self.best: tuple[Path, int] | None = None
            self._best_key = (float("inf"), float("inf"))  # (collision rate, formation RMS) of best
            self._last = 0
            self.final: dict[str, Any] | None = None
            self.seconds = 0.0  # spent in the screen's saves and evaluations

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:  # after the update: trained on num_timesteps agent-steps
            if self.num_timesteps - self._last >= every:
                self._last = self.num_timesteps
                self.check()

        def finish_training(self) -> None:
            if not self.points or self.points[-1][0] != self.num_timesteps:
                self.check()
            top = int(getattr(args, "select_final_top", 0))
            if top > 0:
                self.final = final_selection(
                    folder,
                    self.points,
                    eval_scenario(args),
                    first_seed + episodes,
                    int(args.select_final_episodes),
                    top,
                )
                steps = int(self.final["chosen_agent_steps"])
                self.best = (folder / f"model_{steps}_steps.zip", steps)

        def check(self) -> None:
            t0 = time.perf_counter()
            try:
                self._check()
            finally:
                self.seconds += time.perf_counter() - t0

        def _check(self) -> None:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"model_{self.num_timesteps}_steps.zip"
            self.model.save(path)
            write_sidecar(path, "PPO", "shared", **meta())
            rows = ev.evaluate(f"sb3:{path}", eval_scenario(args), episodes=episodes, seed=first_seed, progress=False)
            s = ev.summarize(rows)
            rate, rms = float(s["collision_rate"]), float(s["formation_rms_m"]["mean"])
            self.points.append((self.num_timesteps, rate, rms))
            print(
                f"validation at {self.num_timesteps} agent-steps: collision rate {rate:.3f}, formation RMS {rms:.2f} m"
            )
            if (rate, rms) < self._best_key:
                self._best_key = (rate, rms)
                self.best = (path, self.num_timesteps)

    return Select()


def final_selection(
    folder: Path,
    points: list[tuple[int, float, float]] | list[list[float]],
    scenario: str,
    first_seed: int,
    episodes: int,
    top: int,
) -> dict[str, Any]:
    """The second stage of validation selection: the ``top`` saves of ``points`` (agent-steps,
    collision rate, formation RMS per save in ``folder``, as the screen of
    :func:`validation_selection_callback` records them) with the lowest (rate, RMS) are each
    evaluated on ``episodes`` **fresh** validation scenarios ``first_seed``… (disjoint from the
    screen's, so the screen's luck does not carry over); the lowest collision rate there wins,
    then the lower formation RMS, then the earlier save. Returns the stage's record for the
    sidecar: its rule, seeds, per-candidate (agent-steps, collisions, rate, RMS) and the choice."""
    if first_seed < protocol.TUNE_SEED_BASE:
        raise ValueError(f"first_seed must be a validation seed (≥ {protocol.TUNE_SEED_BASE}), got {first_seed}")
    if top < 1 or episodes < 1:
        raise ValueError(f"top and episodes must be ≥ 1, got {top} and {episodes}")
    ranked = sorted(((int(p[0]), float(p[1]), float(p[2])) for p in points), key=lambda p: (p[1], p[2], p[0]))
    final: list[tuple[int, int, float, float]] = []
    for steps, _, _ in ranked[:top]:
        rows = ev.evaluate(
            f"sb3:{folder / f'model_{steps}_steps.zip'}", scenario, episodes=episodes, seed=first_seed, progress=False
        )
        s = ev.summarize(rows)
        rate, rms = float(s["collision_rate"]), float(s["formation_rms_m"]["mean"])
        final.append((steps, round(rate * episodes), rate, rms))
        print(
            f"final validation of the save at {steps} agent-steps: collision rate {rate:.4f}, formation RMS {rms:.2f} m"
        )
    chosen = min(final, key=lambda p: (p[2], p[3], p[0]))
    return {
        "rule": f"the {top} best saves of the screen re-evaluated on fresh validation scenarios: lowest collision "
        "rate there, then formation RMS",
        "validation_seeds": [first_seed, first_seed + episodes - 1],
        "points": final,
        "chosen_agent_steps": chosen[0],
    }


def finish(
    model,
    out: Path,
    name: str,
    algo: str,
    mode: str,
    args: argparse.Namespace,
    info: dict[str, Any],
    train_seeds: list[int],
    spec: dict[str, Any] | None = None,
) -> None:
    """Saves the model (+ sidecar naming its training worlds), evaluates it like any other
    policy on the held-out seeds, unshielded and (with ``--eval-shield``) shielded, and writes
    the tables."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.zip"
    model.save(path)
    meta = {**run_meta(args, train_seeds, spec), **info}
    write_sidecar(path, algo, mode, **{k: v for k, v in meta.items() if not k.startswith("curve")})
    print(f"saved {path}")
    summaries: dict[str, Any] = {}
    if args.eval_episodes > 0:
        variants: list[tuple[str, Any]] = [("", None)]
        if getattr(args, "eval_shield", False):
            from swarm_env.shield import SafetyShield

            variants.append(("_shielded", SafetyShield()))
        for suffix, shield in variants:
            rows = ev.evaluate(
                f"sb3:{path}",
                eval_scenario(args),
                episodes=args.eval_episodes,
                seed=args.eval_seed,
                progress=not args.no_progress,
                shield=shield,
            )
            s = ev.summarize(rows)
            print(ev.format_summary(f"{name}{suffix} ({algo}, {mode})", s))
            ev.write_results(rows, s, out, f"eval_{name}{suffix}")
            summaries["evaluation" + suffix] = s
    (out / f"{name}_train.json").write_text(json.dumps({**meta, **summaries}, indent=2, default=lambda o: None))


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
