"""The ``swarm-env`` command line: ``demo``, ``evaluate``, ``bench``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm_env.plots import Trace

# The paper's reported outcome (Sineglazov & Taranov, §IV): targets to compare against.
PAPER_FIGURES = {
    "min_obstacle_distance_m": 1.49,
    "avoidance_time_s": 2.70,
    "response_delay_s": 0.0,
    "pso_runs": 11,
    # The paper's figures are per encounter (one obstacle, trigger to clear).
    "mean_encounter_time_s": 2.70,
    "mean_encounter_pso_runs": 11,
}

# The expert preset behind each demo run (for its d_min in the figures).
EXPERT_PRESETS = {"paper variant": "paper", "adaptive variant": "adaptive"}

DEMO_KEYS = (
    "collisions",
    "min_obstacle_distance_m",
    "min_obstacle_distance_continuous_m",
    "min_interdrone_distance_m",
    "pso_runs",
    "avoidance_time_s",
    "avoidance_periods_s",
    "mean_encounter_time_s",
    "encounter_time_s",
    "mean_encounter_pso_runs",
    "encounter_pso_runs",
    "obstacle_min_distance_continuous_m",
    "response_delay_s",
    "formation_rms_m",
    "final_formation_rms_m",
    "max_altitude_excursion_m",
    "kf_prediction_rmse_m",
    "mpc_fallbacks",
    "control_step_us_median",
    "control_step_us_p95",
    "pso_us_median",
    "mpc_solve_us_median",
)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3f}" if math.isfinite(v) else "∞"
    if isinstance(v, list):
        return "[" + ", ".join("–" if x is None else str(x) if isinstance(x, int) else f"{x:.1f}" for x in v) + "]"
    return str(v)


def cmd_demo(args: argparse.Namespace) -> int:
    """The paper scenario with both expert variants: metrics vs the paper, figures."""
    import swarm_env
    from swarm_env import _core, plots
    from swarm_env.expert import run_expert_episode

    _check_seed(args.seed)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create the output directory {str(out)!r}: {e}") from e
    runs = {"paper variant": "pso-mpc-paper", "adaptive variant": "pso-mpc"}
    if args.record is not None:
        _require_replay()
    metrics: dict[str, dict[str, Any]] = {}
    traces: dict[str, Trace] = {}
    for label, policy in runs.items():
        m, tr = run_expert_episode("paper", policy, seed=args.seed, record=True)
        metrics[label], traces[label] = m, tr

    print(f"paper scenario (SPEC §1), seed {args.seed}: the hybrid PSO-MPC expert\n")
    print(f"{'metric':<36} {'paper (reported)':>17} {'paper variant':>15} {'adaptive variant':>17}")
    for k in DEMO_KEYS:
        ref = PAPER_FIGURES.get(k)
        print(
            f"{k:<36} {_fmt(ref):>17} {_fmt(metrics['paper variant'].get(k)):>15} {_fmt(metrics['adaptive variant'].get(k)):>17}"
        )

    cfg = swarm_env.ScenarioConfig.paper()
    files = [
        plots.plot_trajectories_3d(traces, out / "trajectories_3d.png"),
        plots.plot_altitude(traces, out / "altitude.png"),
        plots.plot_min_distance(
            traces,
            out / "min_distance.png",
            cfg.safety_radius_m,
            {
                label: json.loads(_core.expert_preset_json(preset))["d_min_m"]
                for label, preset in EXPERT_PRESETS.items()
            },
            {label: m["min_obstacle_distance_continuous_m"] for label, m in metrics.items()},
        ),
        plots.plot_shifts(traces, out / "shifts.png"),
    ]
    doc = {
        "scenario": "paper",
        "seed": args.seed,
        "paper_reported": PAPER_FIGURES,
        "runs": {label: {k: _clean(v) for k, v in m.items()} for label, m in metrics.items()},
    }
    (out / "metrics.json").write_text(json.dumps(doc, indent=2))
    if args.record is not None:
        from swarm_env import replay

        rec_dir = out if args.record == "" else Path(args.record)
        for label, policy in runs.items():
            files.append(
                replay.write_recording(
                    replay.recording_path(rec_dir, policy, "paper", args.seed),
                    traces[label],
                    cfg,
                    metrics=metrics[label],
                    title=f"demo: {label} ({policy}) on paper, seed {args.seed}",
                )
            )
    print("\nwrote " + ", ".join(str(p) for p in [out / "metrics.json", *files]))
    return 0


def _require_replay() -> None:
    """--record needs the Rerun SDK: a usage error naming the extra when it is missing."""
    from swarm_env.replay import require_rerun

    try:
        require_rerun()
    except ImportError as e:
        raise UsageError(f"--record: {e}") from e


class UsageError(Exception):
    """A bad command-line value: printed as one line, exit code 2 (argparse's convention)."""


def _fail(command: str, message: str) -> int:
    print(f"swarm-env {command}: error: {message}", file=sys.stderr)
    return 2


def _check_seed(seed: int, count: int = 1) -> None:
    if not 0 <= seed <= 2**64 - count:
        raise UsageError(f"--seed must be in [0, 2**64 - {count}], got {seed}")


def cmd_evaluate(args: argparse.Namespace) -> int:
    from swarm_env import evaluate as ev

    learned = args.policy.startswith(ev.LEARNED_PREFIXES)
    if args.policy not in ev.POLICIES and not learned:
        raise UsageError(
            f"unknown policy {args.policy!r}; expected one of {', '.join(ev.POLICIES)}, {ev.LEARNED_FORMS}"
        )
    if args.policy.startswith("benchmarl:") and not Path(args.policy[10:]).is_file():
        raise UsageError(f"no such policy file: {args.policy[10:]!r} (from --policy {args.policy})")
    if args.policy.startswith("sb3:") and not Path(args.policy[4:]).is_file():
        raise UsageError(f"no such model file: {args.policy[4:]!r} (from --policy {args.policy})")
    if args.policy.startswith("rllib:") and not Path(args.policy[6:]).is_dir():
        raise UsageError(f"no such checkpoint directory: {args.policy[6:]!r} (from --policy {args.policy})")
    if args.episodes < 1:
        raise UsageError(f"--episodes must be ≥ 1, got {args.episodes}")
    if args.record_episodes is not None:
        if args.record is None:
            raise UsageError("--record-episodes needs --record DIR")
        if args.record_episodes < 1:
            raise UsageError(f"--record-episodes must be ≥ 1, got {args.record_episodes}")
    if args.record is not None:
        _require_replay()
    _check_seed(args.seed, args.episodes)
    shield = None
    if args.obstacle_slots is not None and not learned:
        raise UsageError(f"--obstacle-slots applies to {ev.LEARNED_FORMS} policies")
    if args.shield:
        if not learned:
            raise UsageError(f"--shield applies to {ev.LEARNED_FORMS} policies")
        from swarm_env.shield import SafetyShield

        shield = SafetyShield()
    try:
        rows = ev.evaluate(
            args.policy,
            args.scenario,
            episodes=args.episodes,
            seed=args.seed,
            progress=not args.quiet,
            shield=shield,
            obstacle_slots=args.obstacle_slots,
            record=args.record,
            record_episodes=args.record_episodes,
        )
    except ImportError as e:
        extra = "rllib" if args.policy.startswith("rllib:") else "rl"
        raise UsageError(f"{args.policy} needs an optional dependency: {e} (pip install 'swarm-env[{extra}]')") from e
    except (ValueError, OSError) as e:  # e.g. a model for another scenario, an unreadable zip, training seeds
        raise UsageError(f"cannot evaluate {args.policy}: {e}") from e
    s = ev.summarize(rows)
    print(ev.format_summary(args.policy, s))
    tag = Path(args.policy.split(":", 1)[1]).stem if learned else args.policy
    if args.policy.startswith("rllib:"):  # …/NAME or …/NAME/checkpoint → rllib_NAME
        d = Path(args.policy[6:]).resolve()
        tag = "rllib_" + (d.parent.name if d.name == "checkpoint" else d.name).removeprefix("rllib_")
    if shield is not None:
        tag += "_shielded"
    name = f"eval_{tag}_{args.scenario}_{args.episodes}ep_seed{args.seed}"
    csv_path, json_path = ev.write_results(rows, s, args.out, name)
    print(f"\nwrote {csv_path} and {json_path}")
    if args.record is not None:
        k = args.episodes if args.record_episodes is None else min(args.record_episodes, args.episodes)
        print(f"wrote {k} Rerun recording(s) to {args.record} (open with: rerun FILE.rrd)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm_env import bench

    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise UsageError(f"--seconds must be in (0, 3600], got {args.seconds}")
    if args.drones is not None:
        try:
            sizes = tuple(int(x) for x in args.drones.split(","))
        except ValueError:
            raise UsageError(f"--drones must be comma-separated integers, got {args.drones!r}") from None
        if not sizes or any(n % 4 or not 4 <= n <= 4096 for n in sizes):
            raise UsageError(f"--drones: every size must be a multiple of 4 in [4, 4096], got {args.drones!r}")
        res = {"scaling": bench.bench_scaling(sizes, seconds=args.seconds, dynamics=args.dynamics)}
        bench.print_scaling(res["scaling"])
        if args.plot:
            print(f"wrote {bench.plot_scaling(res['scaling'], args.plot)}")
    else:
        res = bench.run(seconds=args.seconds)
        bench.print_report(res)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=lambda o: None))
    return 0


def main(argv: list[str] | None = None) -> int:
    from swarm_env.config import PRESETS as SCENARIO_PRESETS
    from swarm_env.evaluate import POLICIES
    from swarm_env.protocol import EVAL_SEED_BASE

    fmt = argparse.ArgumentDefaultsHelpFormatter  # every --help shows the defaults
    p = argparse.ArgumentParser(
        prog="swarm-env", description="swarm-env: UAV swarm environment and PSO-MPC expert", formatter_class=fmt
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser(
        "demo", help="the paper scenario with both expert variants: metrics and figures", formatter_class=fmt
    )
    d.add_argument("--seed", type=int, default=0, help="episode seed")
    d.add_argument("--out", default="out", help="output directory")
    d.add_argument(
        "--record",
        nargs="?",
        const="",
        default=None,
        metavar="DIR",
        help="also write a Rerun recording (.rrd) of each run to DIR (without DIR: next to the figures, in --out); "
        "needs pip install 'swarm-env[replay]'",
    )
    d.set_defaults(func=cmd_demo)
    e = sub.add_parser("evaluate", help="a policy over many seeded episodes: table of metrics", formatter_class=fmt)
    e.add_argument(
        "--policy",
        default="pso-mpc",
        help=f"one of {', '.join(POLICIES)}, sb3:PATH.zip or rllib:DIR (baselines/)",
    )
    e.add_argument("--scenario", choices=list(SCENARIO_PRESETS), default="random", help="scenario preset")
    e.add_argument("--episodes", type=int, default=100, help="number of episodes (≥ 1)")
    e.add_argument(
        "--seed",
        type=int,
        default=EVAL_SEED_BASE,
        help="first seed (episodes use seed, seed+1, …); the default starts the held-out evaluation scenarios, "
        "disjoint from every training world of baselines/ (swarm_env.protocol)",
    )
    e.add_argument(
        "--shield", action="store_true", help="filter an sb3:/rllib: policy's actions with the safety shield"
    )
    e.add_argument(
        "--obstacle-slots",
        choices=["nearest"],
        default=None,
        help="a model trained with fewer obstacle slots than the scenario's (e.g. random's 3 on hard's 5) "
        "sees the nearest visible obstacle estimates, nearest first (swarm_env.integrations.policy_runner.NearestObstacles)",
    )
    e.add_argument("--out", default="out", help="directory for the CSV (per episode) and JSON (summary)")
    e.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="also write a Rerun recording (.rrd) of every episode to DIR, as POLICY_SCENARIO_seedSEED.rrd "
        "(see --record-episodes); needs pip install 'swarm-env[replay]'",
    )
    e.add_argument(
        "--record-episodes",
        type=int,
        default=None,
        metavar="K",
        help="with --record: record only the first K episodes (default: every episode)",
    )
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_evaluate)
    b = sub.add_parser("bench", help="print throughput figures", formatter_class=fmt)
    b.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    b.add_argument("--json", default=None, help="also write the figures to this JSON file")
    b.add_argument(
        "--drones",
        default=None,
        help="comma-separated swarm sizes (multiples of 4, e.g. 12,120,1200): only the per-drone step cost "
        "vs N of the core, the ParallelEnv, the batch and the expert on the large scenario family",
    )
    b.add_argument("--plot", default=None, help="with --drones: write the per-drone cost vs N plot to this PNG")
    b.add_argument(
        "--dynamics",
        choices=["point_mass", "quadrotor"],
        default="point_mass",
        help="with --drones: the drones' dynamics model",
    )
    b.set_defaults(func=cmd_bench)
    args = p.parse_args(argv)
    try:
        status: int = args.func(args)
        return status
    except UsageError as e:
        return _fail(args.command, str(e))


if __name__ == "__main__":
    sys.exit(main())
