"""Tables of the benchmarks: throughput, scaling, soak, RLlib sampling and training."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any

from ._common import RESULTS, ROOT, colliding, load, wilson

sys.path.insert(0, str(ROOT / "baselines"))
from aggregate import FIGURES, cell

# The adaptive expert's configurations of `swarm-env bench` (column label, file under bench/).
CONFIGS = (
    ("the defaults", "idle"),
    ("superseded defaults v2", "idle_superseded_defaults_v2"),
    ("legacy adaptive expert", "idle_legacy_expert"),
)


def _sig(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures, with thousands separators (4,610; 415,000)."""
    if x == 0:
        return "0"
    return f"{round(x, digits - 1 - math.floor(math.log10(abs(x)))):,.0f}"


def _m(x: float, decimals: int = 1) -> str:
    return f"{x / 1e6:.{decimals}f} M"


def _rel(rel: str) -> str:
    return f"[`docs/results/{rel}`](docs/results/{rel})"


class _Idle:
    """The figures of one ``swarm-env bench --json`` file, by what the tables ask for."""

    def __init__(self, name: str) -> None:
        self.d = load(f"bench/{name}.json")

    def expert(self, policy: str, solver: str = "fast") -> dict[str, Any]:
        return next(e for e in self.d["expert"] if e["policy"] == policy and e["mpc_solver"] == solver)

    def solves(self, policy: str, backend: str = "fast") -> dict[str, Any]:
        return next(s for s in self.d["mpc_solves"] if s["policy"] == policy and s["backend"] == backend)

    def env(self, prefix: str) -> float:
        return float(next(e for e in self.d["env"] if e["env"].startswith(prefix))["agent_steps_per_s"])

    def parallel_env(self) -> float:
        return self.env("swarm_env parallel_env('paper')")

    def core(self) -> float:
        return self.env("swarm_env._core.CoreEnv")

    def mpe2(self) -> float:
        return self.env("mpe2")

    def batch(self, worlds: int, key: str) -> float:
        return float(next(b for b in self.d["batch"] if b["worlds"] == worlds)[key])

    def decisions(self, solver: str = "fast") -> float:
        return float(next(e for e in self.d["evaluate_expert"] if e["mpc_solver"] == solver)["decisions_per_s"])

    def demos(self, solver: str = "fast") -> float:
        return float(next(e for e in self.d["demonstrations"] if e["mpc_solver"] == solver)["demos_per_s"])

    def cvxpy_ratio(self) -> float:
        """The numpy + cvxpy MPC's 12-drone step over the Rust expert's whole control step (median)."""
        return (
            float(self.d["cvxpy_mpc"]["control_step_us"]) / self.expert(self.d["cvxpy_mpc"]["policy"])["step_us_median"]
        )


def defaults_table() -> list[str]:
    b = _Idle("idle")
    a, p = "pso-mpc", "pso-mpc-paper"
    fa, fp, ca, cp = b.solves(a), b.solves(p), b.solves(a, "clarabel"), b.solves(p, "clarabel")
    ea, ep, eca, ecp = b.expert(a), b.expert(p), b.expert(a, "clarabel"), b.expert(p, "clarabel")
    cv = b.d["cvxpy_mpc"]
    rows = [
        (
            "fast MPC per solve, mean, adaptive / paper variant (µs)",
            f"**{fa['mean_us']:.1f} / {fp['mean_us']:.1f}** (Clarabel {ca['mean_us']:.0f} / {cp['mean_us']:.0f})",
            "≤ 5",
        ),
        (
            "… median / p95, adaptive; paper variant (µs)",
            f"{fa['median_us']:.1f} / {fa['p95_us']:.1f}; {fp['median_us']:.1f} / {fp['p95_us']:.1f} "
            f"(Clarabel {ca['median_us']:.0f} / {ca['p95_us']:.0f}; {cp['median_us']:.0f} / {cp['p95_us']:.0f})",
            "–",
        ),
        (
            "… solves ended by the unconstrained closed form",
            f"{100 * fa['unconstrained_share']:.0f} % / {100 * fp['unconstrained_share']:.0f} %",
            "–",
        ),
        (
            "whole control step, median, adaptive / paper (µs)",
            f"**{ea['step_us_median']:.0f} / {ep['step_us_median']:.0f}** "
            f"(Clarabel {eca['step_us_median']:.0f} / {ecp['step_us_median']:.0f})",
            "≤ 100",
        ),
        (
            "… p95, adaptive / paper (µs)",
            f"{ea['step_us_p95']:.0f} / {ep['step_us_p95']:.0f} "
            f"(Clarabel {eca['step_us_p95']:,.0f} / {ecp['step_us_p95']:,.0f})",
            "–",
        ),
        (
            f"the same MPC in numpy + cvxpy (Clarabel through cvxpy, {cv['solves']} recorded adaptive problems)",
            f"{cv['median_us']:,.0f} µs per solve (median), {cv['control_step_us'] / 1000:.1f} ms per 12-drone step: "
            f"**≈ {_sig(b.cvxpy_ratio(), 2)}×** the Rust expert's whole step",
            "≥ 150×",
        ),
        (
            "PSO per run, median, adaptive / paper (µs)",
            f"**{ea['pso_us_per_run_median']:.0f} / {ep['pso_us_per_run_median']:.0f}**",
            "≤ 150 (adaptive)",
        ),
        (
            f"`evaluate_expert`, {b.d['evaluate_expert'][0]['episodes']} random episodes (drone-decisions/s)",
            f"**{b.decisions():,.0f}** (Clarabel {b.decisions('clarabel'):,.0f})",
            "≥ 100,000",
        ),
        (
            f"batched expert, {b.d['demonstrations'][0]['worlds']} worlds (demonstrations/s)",
            f"{b.demos():,.0f} (Clarabel {b.demos('clarabel'):,.0f})",
            "–",
        ),
        (
            "ParallelEnv (random actions) / raw core, agent-steps/s",
            f"{_sig(b.parallel_env())} / {_m(b.core())} (mpe2 `simple_spread_v4` N = 12: {_sig(b.mpe2())}; "
            f"ours {b.d['ratio_vs_mpe2_agent_steps']:.0f}×)",
            "–",
        ),
        (
            "batch `step_into`, E = 1 / 16 / 256 (agent-steps/s)",
            " / ".join(_m(b.batch(w, "engine_agent_steps_per_s")) for w in (1, 16, 256)),
            "–",
        ),
        (
            "SB3 `SwarmVecEnv.step` (fresh arrays + infos), E = 1 / 16 / 256 (agent-steps/s)",
            " / ".join(_m(b.batch(w, "vecenv_agent_steps_per_s")) for w in (1, 16, 256)),
            "–",
        ),
        (
            f"`rgb_array` render, {b.d['render']['what'].split()[-1].replace('x', '×')}",
            f"{b.d['render']['frames_per_s']:,.0f} frames/s",
            "–",
        ),
    ]
    lines = ["| figure (paper scenario, 12 drones unless noted) | measured | target |", "|---|---|---|"]
    lines += [f"| {f} | {m} | {t} |" for f, m, t in rows]
    lines += ["", f"*Rendered from {_rel('bench/idle.json')}.*"]
    return lines


def configurations_table() -> list[str]:
    a, p = "pso-mpc", "pso-mpc-paper"
    rows: list[tuple[str, Callable[[_Idle], str]]] = [
        ("adaptive PSO per run, median (µs)", lambda b: f"{b.expert(a)['pso_us_per_run_median']:.0f}"),
        (
            "adaptive control step, median / p95 (µs)",
            lambda b: f"{b.expert(a)['step_us_median']:.0f} / {b.expert(a)['step_us_p95']:.0f}",
        ),
        (
            "fast MPC per solve, mean, adaptive / paper (µs)",
            lambda b: f"{b.solves(a)['mean_us']:.1f} / {b.solves(p)['mean_us']:.1f}",
        ),
        (
            "… Clarabel, mean, adaptive / paper (µs)",
            lambda b: f"{b.solves(a, 'clarabel')['mean_us']:.0f} / {b.solves(p, 'clarabel')['mean_us']:.0f}",
        ),
        (
            "… solves ended by the closed form, adaptive / paper",
            lambda b: (
                f"{100 * b.solves(a)['unconstrained_share']:.0f} % / {100 * b.solves(p)['unconstrained_share']:.0f} %"
            ),
        ),
        (
            "numpy + cvxpy per solve (median) / per 12-drone step (× the Rust expert's step)",
            lambda b: (
                f"{b.d['cvxpy_mpc']['median_us']:,.0f} µs / {b.d['cvxpy_mpc']['control_step_us'] / 1000:.1f} ms "
                f"(≈ {_sig(b.cvxpy_ratio(), 2)}×)"
            ),
        ),
        (
            "`evaluate_expert`, 16 random episodes (drone-decisions/s)",
            lambda b: f"{b.decisions():,.0f} (Clarabel {b.decisions('clarabel'):,.0f})",
        ),
        (
            "batched expert, 16 worlds (demonstrations/s)",
            lambda b: f"{b.demos():,.0f} (Clarabel {b.demos('clarabel'):,.0f})",
        ),
        (
            "ParallelEnv / raw core, agent-steps/s (mpe2 `simple_spread_v4` N = 12)",
            lambda b: (
                f"{_sig(b.parallel_env())} / {_m(b.core())} (mpe2: {_sig(b.mpe2())}; "
                f"ours {b.d['ratio_vs_mpe2_agent_steps']:.0f}×)"
            ),
        ),
        (
            "batch `step_into` / SB3 `SwarmVecEnv`, E = 256 (agent-steps/s)",
            lambda b: (
                f"{_m(b.batch(256, 'engine_agent_steps_per_s'))} / {_m(b.batch(256, 'vecenv_agent_steps_per_s'))}"
            ),
        ),
    ]
    benches = [_Idle(name) for _, name in CONFIGS]
    lines = [
        "| figure (paper scenario, 12 drones unless noted) | " + " | ".join(label for label, _ in CONFIGS) + " |",
        "|---|" + "---|" * len(CONFIGS),
    ]
    lines += [f"| {label} | " + " | ".join(fn(b) for b in benches) + " |" for label, fn in rows]
    files = ", ".join(_rel(f"bench/{name}.json") for _, name in CONFIGS)
    lines += ["", f"*Rendered from {files}.*"]
    return lines


def _us(x: float) -> str:
    return f"{x:.3f}" if x < 10 else f"{x:.2f}"


def scaling_table() -> list[str]:
    rows = load("bench/scaling.json")["scaling"]
    steps = max(r["expert_steps"] for r in rows)
    lines = [
        "| N | core, grid | core, all pairs | ParallelEnv | batch `step_into` | expert + env |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        fewer = f" ({r['expert_steps']} steps)" if r["expert_steps"] != steps else ""
        lines.append(
            f"| {r['drones']:,} | {_us(r['core_grid_us'])} | {_us(r['core_all_pairs_us'])} | {_us(r['parallel_env_us'])} "
            f"| {_us(r['batch_us'])} ({r['batch_worlds']} worlds) | {r['expert_us']:.2f}{fewer} |"
        )
    lines += ["", f"*µs per drone-step; the expert over {steps} control steps unless noted. Rendered from "]
    lines[-1] += f"{_rel('bench/scaling.json')}.*"
    return lines


def scaling_expert_table() -> list[str]:
    files = [(label, "scaling" + name.removeprefix("idle")) for label, name in CONFIGS]
    runs = {rel: {r["drones"]: r for r in load(f"bench/{rel}.json")["scaling"]} for _, rel in files}
    lines = [
        "| N | " + " | ".join(f"expert + env, {label} (µs)" for label, _ in files) + " |",
        "|---|" + "---|" * len(files),
    ]
    for n in runs[files[0][1]]:
        cells = []
        for i, (_, rel) in enumerate(files):
            us = runs[rel][n]["expert_us"]
            step = f"{us * n / 1000:.2f} ms" if n == 120 else ""
            if step and i == 0:
                step += " per control step"
            cells.append(f"{us:.2f}" + (f" ({step})" if step else ""))
        lines.append(f"| {n:,} | " + " | ".join(cells) + " |")
    lines += ["", "*Rendered from " + ", ".join(_rel(f"bench/{rel}.json") for _, rel in files) + ".*"]
    return lines


SOAK_RUNS = {
    "CoreEnv.step": "`CoreEnv.step`, random actions, `random` preset",
    "ParallelEnv.step": "`ParallelEnv.step` (dicts, fresh arrays)",
    "expert act + step": "adaptive expert `act` + `step` (fast MPC backend)",
}


def soak_table() -> list[str]:
    lines = ["| run | steps | RSS after warm-up | RSS at the end | growth |", "|---|---|---|---|---|"]
    for line in (RESULTS / "bench" / "soak.txt").read_text().splitlines():
        for name, label in SOAK_RUNS.items():
            if line.startswith(name + " "):
                steps, before, after, growth = line[len(name) :].split()[:4]
                lines.append(f"| {label} | {steps} | {before} MB | {after} MB | {growth} MB |")
    lines += ["", f"*Rendered from {_rel('bench/soak.txt')}.*"]
    return lines


def rllib_sampling_table() -> list[str]:
    d = load("bench/rllib.json")
    ref = d["swarmvecenv_policy"]
    rows = (
        ("`SwarmVecEnv`, random actions (the Rust batch alone)", "swarmvecenv_random", "{:.1f}×"),
        ("`SwarmVecEnv` + the shared policy's forward pass (torch, sampling its Gaussian)", "swarmvecenv_policy", None),
        ("**RLlib `SwarmBatchEnvRunner`** (Rust batch)", "rllib_batch_runner", "{:.2f}×"),
        (
            "RLlib `MultiAgentEnvRunner` + `ParallelPettingZooEnv` (`SwarmRllibParallelEnv`)",
            "rllib_pettingzoo_runner",
            "{:.2f}×",
        ),
    )
    lines = [
        f"| sampler (one env runner, {d['rows']} rows) | agent-steps/s | vs `SwarmVecEnv` + policy |",
        "|---|---|---|",
    ]
    for label, key, fmt in rows:
        rate, ratio = f"{d[key]:,.0f}", "1" if fmt is None else fmt.format(d[key] / ref)
        if label.startswith("**"):
            rate, ratio = f"**{rate}**", f"**{ratio}**"
        lines.append(f"| {label} | {rate} | {ratio} |")
    lines += ["", f"*Rendered from {_rel('bench/rllib.json')}.*"]
    return lines


# The RLlib runs against the SB3 baseline: (label, folder per training seed, its 1,000-episode
# held-out summary, training record); `{}` is the training seed.
HELD_OUT = "random_1000ep_seed1000000.json"
TRAINING_ROWS = (
    (
        "**RLlib PPO**, `--adapter batch`, 1 env runner × 16 worlds",
        "rllib_3m_s{}",
        f"eval_rllib_3m_s{{}}_{HELD_OUT}",
        "rllib_train.json",
    ),
    # Only seed 0's half-way checkpoint is kept (models/rllib_s0): the runs' own 100 episodes.
    (
        "RLlib PPO, the same runs at half-way (on the first 100 of the held-out scenarios)",
        "rllib_s{}",
        "eval_rllib.json",
        "rllib_train.json",
    ),
    ("SB3 PPO baseline (`train_ppo.py`, same worlds)", "ppo_s{}", f"eval_ppo_s{{}}_{HELD_OUT}", "ppo_train.json"),
)
TRAINING_SEEDS = (0, 1, 2)


def _budget(trains: list[dict[str, Any]], bold: bool) -> str:
    """Agent-steps per seed (and PPO iterations, counting those before a resume)."""
    steps = {int(t["timesteps"]) for t in trains}
    iters = {
        int(t["iterations"]) + int((t.get("resumed_from") or {}).get("iterations", 0))
        for t in trains
        if "iterations" in t
    }
    assert len(steps) == 1 and len(iters) <= 1, (steps, iters)
    n = steps.pop()
    if not iters:
        return f"{n / 1e6:.1f} M agent-steps"
    total = iters.pop()
    m = f"**{n / 1e6:.2f} M**" if bold else f"{n / 1e6:.2f} M"
    per = f" × {n // total:,}" if "resumed_from" in trains[0] else ""
    return f"{m} agent-steps ({total} iterations{per})"


def rllib_training_table() -> list[str]:
    from swarm_env.protocol import mean_ci

    keys = ("collision_rate", "formation_rms_m", "min_obstacle_distance_continuous_m", "mean_agent_return")
    names = {k: n for k, n, _ in FIGURES}
    fmts = {k: f for k, _, f in FIGURES}
    lines = [
        "| policy | budget per seed | wall time per seed (loaded 2-core machine) "
        "| held-out collision rate (per seed; pooled colliding episodes: Wilson 95 %) | "
        + " | ".join(names[k] for k in keys[1:])
        + " |",
        "|---|---|---|---|" + "---|" * (len(keys) - 1),
    ]
    for label, folder, summary, train in TRAINING_ROWS:
        dirs = [f"learned/{folder.format(s)}" for s in TRAINING_SEEDS]
        evals = [load(f"{d}/{summary.format(s)}") for d, s in zip(dirs, TRAINING_SEEDS)]
        trains = [load(f"{d}/{train}") for d in dirs]
        assert len({tuple(e["seeds"]) for e in evals}) == 1, label
        minutes = [float(t.get("train_seconds_total", t["train_seconds"])) / 60 for t in trains]
        bold = label.startswith("**")

        def fig(k: str, evals: list[dict[str, Any]] = evals) -> str:
            return cell(mean_ci([e[k]["mean"] if isinstance(e[k], dict) else e[k] for e in evals]), fmts[k])

        rate = fig("collision_rate")
        per_seed = " / ".join(f"{e['collision_rate']:.3f}" for e in evals)
        hit = sum(colliding(e) for e in evals)
        n = sum(int(e["episodes"]) for e in evals)
        lo_w, hi_w = wilson(hit, n)
        lines.append(
            f"| {label} | {_budget(trains, bold)} | {min(minutes):.0f}–{max(minutes):.0f} min "
            f"| {f'**{rate}**' if bold else rate} ({per_seed}; {hit:,} / {n:,}: [{lo_w:.3f}, {hi_w:.3f}]) | "
            + " | ".join(fig(k) for k in keys[1:])
            + " |"
        )
    first = load(f"learned/{TRAINING_ROWS[0][1].format(0)}/{TRAINING_ROWS[0][2].format(0)}")
    lo, hi = first["seeds"]
    lines += [
        "",
        f"*{len(TRAINING_SEEDS)} training seeds, each evaluated on the held-out scenarios {lo:,}–{hi:,}; mean over "
        "the seeds ± the 95 % t-interval half-width. Rendered from the summaries and training records in "
        + "[`docs/results/learned/`](docs/results/learned/) ("
        + ", ".join(f"`{folder.format('*')}/`" for _, folder, _, _ in TRAINING_ROWS)
        + ").*",
    ]
    return lines


def torchrl_table() -> list[str]:
    """The native TorchRL env beside TorchRL's VmasEnv: median and range of the repeats."""
    import statistics

    rel = "bench/torchrl.json"
    d = load(rel)
    runs = d["repeats"]
    lines = [
        "| env (256 worlds × 12 agents, CPU, random actions through `step_and_maybe_reset`) "
        "| torch threads | agent-steps/s, median [range of 3] |",
        "|---|---|---|",
    ]
    medians = []
    for i in range(len(runs[0])):
        vals = [r[i]["agent_steps_per_s"] for r in runs]
        medians.append(statistics.median(vals))
        row = runs[0][i]
        lines.append(
            f"| {row['env']} | {row.get('torch_threads', '–')} | {medians[-1]:,.0f} [{min(vals):,.0f}, {max(vals):,.0f}] |"
        )
    if len(medians) == 2:
        lines.append(f"| ratio (medians) | | {medians[0] / medians[1]:.0f}× |")
    lines += ["", f"*Rendered from [`docs/results/{rel}`](docs/results/{rel}).*"]
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {
    "bench-defaults": defaults_table,
    "bench-configurations": configurations_table,
    "bench-scaling": scaling_table,
    "bench-scaling-expert": scaling_expert_table,
    "bench-soak": soak_table,
    "rllib-sampling": rllib_sampling_table,
    "rllib-training": rllib_training_table,
    "bench-torchrl": torchrl_table,
}
