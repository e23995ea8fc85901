"""Evaluating policies over many seeded episodes (``swarm-env evaluate``)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from threadpoolctl import threadpool_limits

import swarm_env
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.expert import EXPERT_POLICIES, evaluate_expert
from swarm_env.protocol import EVAL_SEED_BASE, check_disjoint, wilson

if TYPE_CHECKING:
    from tqdm import tqdm

    from swarm_env.replay import EnvRecorder

POLICIES = (*EXPERT_POLICIES, "random")
#: The prefixes of learned policies (a saved model or checkpoint after the colon).
LEARNED_PREFIXES = ("sb3:", "rllib:", "benchmarl:")
#: How the learned policy kinds are written, for messages.
LEARNED_FORMS = "sb3:PATH.zip, rllib:CHECKPOINT or benchmarl:PATH.pt"

#: The tracker's figures in ``metrics()`` (``range_bearing`` sensing only).
TRACKING_KEYS = (
    "gospa_m",
    "gospa_localisation_m",
    "missed_targets_per_step",
    "false_tracks_per_step",
    "id_switches",
    "track_latency_s",
)

#: Figures summarised as mean ± std (when present), in this order.
SUMMARY_KEYS = (
    "min_obstacle_distance_m",
    "min_obstacle_distance_continuous_m",
    "min_interdrone_distance_m",
    "collisions",
    "formation_rms_m",
    "final_formation_rms_m",
    "max_altitude_excursion_m",
    "kf_prediction_rmse_m",
    *TRACKING_KEYS,
    "mean_agent_return",
    "survivors",
    "pso_runs",
    "avoidance_time_s",
    "mean_encounter_time_s",
    "mean_encounter_pso_runs",
    "response_delay_s",
    "mpc_fallbacks",
    "control_step_us_median",
    "control_step_us_p95",
    "pso_us_median",
    "mpc_solve_us_median",
    "inference_us_per_step",
    "shield_intervention_rate",
    "obstacle_slots_dropped_rate",
)


#: Per-obstacle lists pooled over episodes into ``per_encounter.*`` summaries.
PER_ENCOUNTER_KEYS = ("encounter_time_s", "encounter_pso_runs", "obstacle_min_distance_continuous_m")


def _progress(total: int, desc: str, enabled: bool) -> tqdm[Any]:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="ep", disable=not enabled)


def run_random_policy(cfg: ScenarioConfig, seed: int, recorder: EnvRecorder | None = None) -> dict[str, Any]:
    """One episode with uniformly random actions (seeded) through the ParallelEnv; with
    ``recorder`` (:class:`swarm_env.replay.EnvRecorder`) every step is recorded."""
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while env.agents:
        if recorder is not None:
            recorder.capture(env.core)
        a = rng.uniform(-1.0, 1.0, (len(env.agents), 3)).astype(np.float32)
        env.step({ag: a[i] for i, ag in enumerate(env.agents)})
    if recorder is not None:
        recorder.finish(env.core)
    return env.metrics()


def _recorded_episode(
    fn: Callable[[ScenarioConfig, int], dict[str, Any]], cfg: ScenarioConfig, seed: int, path: Path, title: str
) -> dict[str, Any]:
    """One episode of a non-expert policy (``random`` or a learned runner) flown with an
    :class:`swarm_env.replay.EnvRecorder` feeding on every step, and its recording written."""
    from swarm_env import replay
    from swarm_env.integrations.policy_runner import EpisodeRunner

    rec = replay.EnvRecorder()
    if fn is run_random_policy:
        m = run_random_policy(cfg, seed, recorder=rec)
    elif isinstance(fn, EpisodeRunner):
        m = replay.RecordingRunner(fn, rec)(cfg, seed)
    else:
        raise ValueError("recording needs an expert policy, 'random', sb3:PATH.zip or rllib:CHECKPOINT")
    replay.write_recording(path, rec.trace(), rec.config or cfg, metrics=m, title=title)
    return m


def evaluate(
    policy: str,
    scenario: str | ScenarioConfig = "random",
    episodes: int = 100,
    seed: int = EVAL_SEED_BASE,
    progress: bool = True,
    episode_fn: Callable[[ScenarioConfig, int], dict[str, Any]] | None = None,
    shield: Any = None,
    obstacle_slots: str | None = None,
    record: str | Path | None = None,
    record_episodes: int | None = None,
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Per-episode metrics of ``policy`` over seeds ``seed … seed+episodes−1``.

    ``policy`` is an expert name (:data:`swarm_env.expert.EXPERT_POLICIES`), ``"random"``,
    ``"sb3:PATH.zip"``, ``"rllib:CHECKPOINT"`` (:mod:`swarm_env.integrations.rllib_policy`), or anything else together with ``episode_fn(cfg, seed) -> metrics``.
    The default seeds are the held-out evaluation scenarios of :mod:`swarm_env.protocol`; an
    SB3 model whose sidecar names training worlds among ``seeds`` is refused (``ValueError``).
    ``shield`` (a :class:`swarm_env.shield.SafetyShield`) filters an SB3 policy's actions.
    ``obstacle_slots="nearest"`` lets an sb3:/rllib: model trained with fewer obstacle slots
    than the scenario has see the nearest visible ones
    (:class:`swarm_env.integrations.policy_runner.NearestObstacles`); without it such a model is refused.

    ``record`` (a directory) also writes a Rerun recording (:mod:`swarm_env.replay`) of each
    episode, or of the first ``record_episodes``, as ``<policy>_<scenario>_seed<seed>.rrd``
    (:func:`swarm_env.replay.recording_path`); it needs the ``replay`` extra. An expert
    policy's episodes are evaluated in parallel as without it, and the recorded ones flown
    once more with the trace on (the same episodes: the closed loop is deterministic); the
    other policies' recorded episodes are the evaluated ones, recorded from the env as they fly
    (:class:`swarm_env.replay.EnvRecorder`). Not with ``episode_fn`` (it flies its own env)."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an int ≥ 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int ≥ 0, got {seed!r}")
    episodes, seed = int(episodes), int(seed)
    cfg = make_config(scenario, **overrides)
    seeds = list(range(seed, seed + episodes))
    if shield is not None and not policy.startswith(LEARNED_PREFIXES):
        raise ValueError(f"shield applies to {LEARNED_FORMS} policies")
    if obstacle_slots is not None and not policy.startswith(LEARNED_PREFIXES):
        raise ValueError(f"obstacle_slots applies to {LEARNED_FORMS} policies")
    recorded: dict[int, Path] = {}
    scenario_name = scenario if isinstance(scenario, str) else "a custom scenario"
    if record is not None:
        from swarm_env import replay

        if episode_fn is not None:
            raise ValueError("record: an episode_fn flies its own env; record a named policy (see swarm_env.replay)")
        if record_episodes is not None and (
            isinstance(record_episodes, bool)
            or not isinstance(record_episodes, (int, np.integer))
            or record_episodes < 1
        ):
            raise ValueError(f"record_episodes must be an int ≥ 1 or None (every episode), got {record_episodes!r}")
        replay.require_rerun()
        name = scenario if isinstance(scenario, str) else cfg
        for s in seeds[: episodes if record_episodes is None else int(record_episodes)]:
            recorded[s] = replay.recording_path(record, policy, name, s)
    elif record_episodes is not None:
        raise ValueError("record_episodes needs record (the directory of the recordings)")
    bar = _progress(episodes, policy, progress)
    out: list[dict[str, Any]] = []
    try:
        if episode_fn is None and policy in EXPERT_POLICIES:
            chunk = 8
            for i in range(0, episodes, chunk):
                part = seeds[i : i + chunk]
                out.extend(evaluate_expert(cfg, policy, part))
                bar.update(len(part))
            if recorded:
                from swarm_env import replay

                for s, path in recorded.items():
                    replay.record_expert_episode(path, cfg, policy, s, title=f"{policy} on {scenario_name}, seed {s}")
        else:
            fn = episode_fn
            if fn is None and policy == "random":
                fn = run_random_policy
            elif fn is None and policy.startswith("sb3:"):
                from swarm_env.integrations.sb3 import SB3Policy

                pol = SB3Policy(policy[4:], shield=shield, obstacle_slots=obstacle_slots)
                check_disjoint(pol.meta, seeds, f"model {policy[4:]}")
                fn = pol
            elif fn is None and policy.startswith("rllib:"):
                from swarm_env.integrations.rllib_policy import RllibPolicy

                rpol = RllibPolicy(policy[6:], shield=shield, obstacle_slots=obstacle_slots)
                check_disjoint(rpol.meta, seeds, f"checkpoint {policy[6:]}")
                fn = rpol
            elif fn is None and policy.startswith("benchmarl:"):
                from swarm_env.integrations.benchmarl_policy import BenchmarlPolicy

                bpol = BenchmarlPolicy(policy[10:], shield=shield, obstacle_slots=obstacle_slots)
                check_disjoint(bpol.meta, seeds, f"model {policy[10:]}")
                fn = bpol
            if fn is None:
                raise ValueError(f"unknown policy {policy!r}; expected one of {POLICIES}, {LEARNED_FORMS}")
            # One BLAS thread for the per-step forward: a 12-row MLP is too small to share, and
            # beside other jobs a multi-threaded BLAS spins (≈ 6× slower inference measured).
            with threadpool_limits(limits=1, user_api="blas"):
                for s in seeds:
                    out.append(
                        _recorded_episode(fn, cfg, s, recorded[s], f"{policy} on {scenario_name}, seed {s}")
                        if s in recorded
                        else fn(cfg, s)
                    )
                    bar.update(1)
    finally:
        bar.close()
    for s, m in zip(seeds, out):
        m["seed"] = s
    return out


def _finite_values(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    vals = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, bool) or v is None:
            continue
        if isinstance(v, (int, float)) and math.isfinite(v):
            vals.append(float(v))
    return vals


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Collision rate (episodes with any collision) and mean ± std of every figure."""
    n = len(rows)
    k = sum(1 for r in rows if r.get("collisions", 0) > 0)
    seeds = [r["seed"] for r in rows if "seed" in r]
    summary: dict[str, Any] = {
        "episodes": n,
        "seeds": [min(seeds), max(seeds)] if seeds else None,
        "collision_rate": k / n if n else math.nan,
        "collision_rate_wilson95": list(wilson(k, n)),
        "crash_rate": sum(1 for r in rows if r.get("survivors", 0) < _n_drones(r)) / n if n else math.nan,
    }
    for key in SUMMARY_KEYS:
        vals = _finite_values(rows, key)
        if vals:
            summary[key] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)), "n": len(vals)}
    # Per encounter (one obstacle, conflict-zone entry to clear), pooled over the episodes.
    for key in PER_ENCOUNTER_KEYS:
        vals = [float(v) for r in rows for v in r.get(key) or [] if v is not None and math.isfinite(v)]
        if vals:
            summary[f"per_encounter.{key}"] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)), "n": len(vals)}
    return summary


def _n_drones(r: dict[str, Any]) -> int:
    return int(
        r.get("survivors", 0)
        + r.get("obstacle_collisions", 0)
        + r.get("drone_collisions", 0)
        + r.get("out_of_bounds", 0)
    )


def format_summary(name: str, s: dict[str, Any]) -> str:
    lines = [
        f"policy {name}: {s['episodes']} episodes",
        f"  {'collision rate':<38} {s['collision_rate']:.3f}"
        + (
            " (95 % Wilson {:.3f}–{:.3f})".format(*s["collision_rate_wilson95"])
            if "collision_rate_wilson95" in s
            else ""
        ),
        f"  {'crash rate (any drone lost)':<38} {s['crash_rate']:.3f}",
    ]
    for k in (*SUMMARY_KEYS, *(f"per_encounter.{e}" for e in PER_ENCOUNTER_KEYS)):
        if k in s:
            v = s[k]
            lines.append(
                f"  {k:<38} {v['mean']:>10.3f} ± {v['std']:<8.3f}"
                + ("" if v["n"] == s["episodes"] else f" (n={v['n']})")
            )
    return "\n".join(lines)


def write_results(
    rows: list[dict[str, Any]], summary: dict[str, Any], out_dir: str | Path, name: str
) -> tuple[Path, Path]:
    """Per-episode CSV and summary JSON."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{name}.csv"
    keys = sorted({k for r in rows for k, v in r.items() if not isinstance(v, (list, dict))})
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in keys})
    json_path = out / f"{name}.json"
    json_path.write_text(json.dumps(summary, indent=2, default=lambda o: None))
    return csv_path, json_path
