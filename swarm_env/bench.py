"""Throughput benchmarks (``swarm-env bench``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import swarm_env


def _timeit(fn: Callable[[], int | tuple[int, int]], min_seconds: float) -> tuple[float, int, int]:
    """Runs ``fn`` until ``min_seconds`` pass, after one warm-up call. ``fn`` returns the env
    steps it did, or (env steps, agent steps); returns (seconds, env steps, agent steps)."""
    fn()  # warm-up
    t0 = time.perf_counter()
    steps = agents = 0
    while True:
        r = fn()
        s, a = r if isinstance(r, tuple) else (r, r)
        steps += s
        agents += a
        dt = time.perf_counter() - t0
        if dt >= min_seconds:
            return dt, steps, agents


def _rate_windows(fn: Callable[[], int], seconds: float, windows: int) -> tuple[float, float, float]:
    """Steps per second of ``fn`` (which returns the steps it did) in ``windows`` consecutive
    :func:`_timeit` windows of ``seconds / windows`` each: (median, min, max) over the windows,
    so one burst of another process's load moves the range, not the figure."""
    rates = [steps / dt for dt, steps, _ in (_timeit(fn, seconds / windows) for _ in range(windows))]
    return float(np.median(rates)), min(rates), max(rates)


def bench_parallel_env(scenario: str, seconds: float) -> dict[str, Any]:
    """ParallelEnv with uniformly random actions (pre-drawn with numpy, as for the reference)."""
    env = swarm_env.parallel_env(scenario)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = len(env.possible_agents)

    def chunk() -> tuple[int, int]:
        agent_steps = 0
        for _ in range(200):
            if not env.agents:
                env.reset()
            acts = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
            agent_steps += len(env.agents)
            env.step({a: acts[i] for i, a in enumerate(env.agents)})
        return 200, agent_steps

    dt, steps, agent_steps = _timeit(chunk, seconds)
    return {
        "env": f"swarm_env parallel_env({scenario!r})",
        "agents": n,
        "env_steps_per_s": steps / dt,
        "agent_steps_per_s": agent_steps / dt,
    }


def bench_core(seconds: float) -> dict[str, Any]:
    """The Rust core alone (one (N, 3) array in, arrays/lists out): the floor of the Python API."""
    from swarm_env import _core
    from swarm_env.config import ScenarioConfig

    core = _core.CoreEnv(ScenarioConfig.paper().to_json(), 0)
    core.reset(0)
    n = core.n_drones
    acts = np.random.default_rng(0).uniform(-1, 1, (200, n, 3)).astype(np.float32)

    def chunk() -> int:
        for k in range(200):
            if core.done:
                core.reset(None)
            core.step(acts[k])
        return 200

    dt, steps, _ = _timeit(chunk, seconds)
    return {
        "env": "swarm_env._core.CoreEnv (paper)",
        "agents": n,
        "env_steps_per_s": steps / dt,
        "agent_steps_per_s": steps * n / dt,
    }


def bench_render(seconds: float, size: tuple[int, int] = (800, 400)) -> dict[str, Any]:
    env = swarm_env.parallel_env("paper", render_mode="rgb_array", render_size=size)
    env.reset(seed=0)
    for _ in range(60):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})

    def chunk() -> int:
        for _ in range(50):
            env.render()
        return 50

    dt, frames, _ = _timeit(chunk, seconds)
    return {"what": f"render rgb_array {size[0]}x{size[1]}", "frames_per_s": frames / dt}


def bench_mpe2(seconds: float, n_agents: int = 12) -> dict[str, Any] | None:
    """mpe2's simple_spread_v4 with N agents, random discrete actions: the reference figure."""
    try:
        from mpe2 import simple_spread_v4
    except ImportError:
        return None
    env = simple_spread_v4.parallel_env(N=n_agents, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def chunk() -> tuple[int, int]:
        agent_steps = 0
        for _ in range(50):
            if not env.agents:
                env.reset()
            a = rng.integers(0, 5, n_agents)
            agent_steps += len(env.agents)
            env.step({ag: int(a[i]) for i, ag in enumerate(env.agents)})
        return 50, agent_steps

    dt, steps, agent_steps = _timeit(chunk, seconds)
    return {
        "env": f"mpe2 simple_spread_v4 (N={n_agents})",
        "agents": n_agents,
        "env_steps_per_s": steps / dt,
        "agent_steps_per_s": agent_steps / dt,
    }


def bench_batch(
    num_worlds: int, seconds: float, scenario: str = "random", label: str | None = None, windows: int = 3
) -> dict[str, Any]:
    """The Rust batch with random actions: ``step_into`` preallocated buffers (the engine; the
    median over ``windows`` windows of ``seconds / windows``, with their range) and the SB3
    ``SwarmVecEnv`` on top of it (fresh arrays, infos) when SB3 is installed.
    ``label`` names a variant of the preset (``random+range_bearing``: the preset with the
    field sensing and tracker of the ``field`` preset; ``random+range_bearing_single_point``: the
    same with single-point track initiation; no vector-env row then)."""
    if isinstance(windows, bool) or not isinstance(windows, int) or windows < 1:
        raise ValueError(f"windows must be an int ≥ 1, got {windows!r}")
    import dataclasses

    from swarm_env import _core
    from swarm_env.config import make_config

    cfg = make_config(scenario)
    variants = (f"{scenario}+range_bearing", f"{scenario}+range_bearing_single_point")
    if label in variants:
        cfg = dataclasses.replace(cfg, sensor=make_config("field").sensor)
        if label == variants[1]:
            cfg = dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, initiation="single_point"))
    elif label is not None:
        raise ValueError(f"label must be None or one of {variants}, got {label!r}")
    batch = _core.BatchEnv(cfg.to_json(), list(range(num_worlds)))
    rows, d = batch.rows, batch.obs_dim
    acts = np.random.default_rng(0).uniform(-1, 1, (8, rows, batch.action_dim)).astype(np.float32)
    obs = np.zeros((rows, d), np.float32)
    rew = np.zeros(rows, np.float32)
    term = np.zeros(rows, bool)
    trunc = np.zeros(rows, bool)
    k = [0]

    def chunk() -> int:
        for _ in range(8):
            batch.step_into(acts[k[0] % 8], obs, rew, term, trunc)
            k[0] += 1
        return 8

    median, lo, hi = _rate_windows(chunk, seconds, windows)
    out = {
        "scenario": label or scenario,
        "worlds": num_worlds,
        "rows": rows,
        "engine_agent_steps_per_s": median * rows,
        "engine_agent_steps_per_s_range": [lo * rows, hi * rows],
    }
    if label is not None:
        return out
    try:
        from swarm_env.vector import SwarmVecEnv
    except ImportError:
        return out
    venv = SwarmVecEnv(num_worlds, scenario=scenario)
    venv.reset()

    def chunk_vec() -> int:
        for i in range(8):
            venv.step(acts[i])
        return 8

    dt, steps, _ = _timeit(chunk_vec, seconds)
    out["vecenv_agent_steps_per_s"] = steps * rows / dt
    return out


def bench_demonstrations(
    num_worlds: int, seconds: float, policy: str = "pso-mpc", mpc_solver: str = "fast"
) -> dict[str, Any]:
    """Demonstrations/s: (observation, expert action) pairs per second from the batched expert."""
    from swarm_env import _core
    from swarm_env.config import make_config
    from swarm_env.expert import expert_config

    batch = _core.BatchEnv(make_config("random").to_json(), list(range(num_worlds)))
    ex = _core.BatchExpert(expert_config(policy, mpc_solver=mpc_solver).to_json(), batch)

    def chunk() -> int:
        for _ in range(4):
            _ = batch.observations()
            batch.step(ex.act(batch))
        return 4

    dt, steps, _ = _timeit(chunk, seconds)
    return {"policy": policy, "mpc_solver": mpc_solver, "worlds": num_worlds, "demos_per_s": steps * batch.rows / dt}


def bench_expert(
    policy: str, episodes: int = 5, mpc_solver: str = "fast", dynamics: str = "point_mass"
) -> dict[str, Any]:
    """The expert's time per control step on the 12-drone paper scenario (closed loop, one
    thread, seeds ``0 .. episodes - 1`` after an untimed warm-up episode; ``dynamics``
    ``"quadrotor"`` flies it on the quadrotor), split into PSO,
    MPC and the rest: medians over episodes of each episode's median and p95.
    ``pso_us_per_run_median`` is the median over episodes of each episode's median PSO run;
    ``target/release/examples/expert_profile paper <variant> 5`` prints the same figure as
    ``median_of_episode_medians`` next to the median over all runs pooled."""
    from swarm_env.config import DynamicsConfig, make_config
    from swarm_env.expert import expert_config, run_expert_episode

    cfg = expert_config(policy, mpc_solver=mpc_solver)
    scenario = make_config("paper", dynamics=DynamicsConfig(model=dynamics))
    run_expert_episode(scenario, cfg, seed=0)  # warm-up
    ms = [run_expert_episode(scenario, cfg, seed=s)[0] for s in range(episodes)]

    def med(key: str) -> float:
        return float(np.median([m[key] for m in ms]))

    split_med = np.median([m["step_split_us_median"] for m in ms], axis=0)
    split_p95 = np.median([m["step_split_us_p95"] for m in ms], axis=0)
    return {
        "policy": policy,
        "mpc_solver": mpc_solver,
        "dynamics": dynamics,
        "episodes": episodes,
        "step_us_median": med("control_step_us_median"),
        "step_us_p95": med("control_step_us_p95"),
        "pso_us_per_run_median": med("pso_us_median"),
        "mpc_us_per_solve_median": med("mpc_solve_us_median"),
        "split_us_median": dict(zip(("pso", "mpc", "rest"), map(float, split_med))),
        "split_us_p95": dict(zip(("pso", "mpc", "rest"), map(float, split_p95))),
    }


def bench_mpc_solves(policy: str, seeds: tuple[int, ...] = (0, 1), repeats: int = 3) -> list[dict[str, Any]]:
    """Both MPC backends timed per solve on the same recorded MPC problems (the paper
    scenario's closed-loop episodes with ``policy``): mean / median / p95 µs, the share of
    solves the fast backend ends with the unconstrained closed form."""
    import json

    from swarm_env import _core
    from swarm_env.config import ScenarioConfig
    from swarm_env.expert import expert_config

    cfg = expert_config(policy, mpc_solver="clarabel")
    rows: list[dict[str, Any]] = json.loads(
        _core.bench_mpc_backends(ScenarioConfig.paper().to_json(), cfg.to_json(), list(seeds), repeats)
    )
    for r in rows:
        r["policy"] = policy
    return rows


def cvxpy_mpc_problem(params: dict[str, Any]) -> tuple[Any, Any, Any, Any]:
    """The per-drone MPC of eq. 10–12 written straightforwardly in cvxpy (the
    "numpy + cvxpy" reference): states and inputs as variables, the dynamics of eq. 11 as
    equality constraints, ``‖(u_x, u_y)‖₂ ≤ max_acc`` as a second-order cone and
    ``|u_z| ≤ max_acc_z`` per step (eq. 12), ``Q = diag(q_pos·I₃, q_vel·I₃)``, ``R = r·I₃``. ``x0`` and ``x_ref`` are
    parameters, so the problem is compiled once (DPP) and each solve only swaps data.
    Returns (problem, x0 parameter (6,), x_ref parameter (N, 6), U variable (N, 3))."""
    import cvxpy as cp

    n, ts = int(params["horizon"]), float(params["ts"])
    a = np.block([[np.eye(3), ts * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    b = np.vstack([np.zeros((3, 3)), ts * np.eye(3)])  # B as printed in the paper (eq. 11)
    x0, x_ref = cp.Parameter(6), cp.Parameter((n, 6))
    x, u = cp.Variable((n + 1, 6)), cp.Variable((n, 3))
    w = np.sqrt(np.r_[np.full(3, params["q_pos"]), np.full(3, params["q_vel"])])
    cost = cp.sum_squares((x[1:] - x_ref) @ np.diag(w)) + params["r"] * cp.sum_squares(u)
    cons = [x[0] == x0, x[1:].T == a @ x[:-1].T + b @ u.T]
    cons += [cp.norm(u[:, :2], 2, axis=1) <= params["max_acc"], cp.abs(u[:, 2]) <= params["max_acc_z"]]
    return cp.Problem(cp.Minimize(cost), cons), x0, x_ref, u


def mpc_objective(params: dict[str, Any], x0: np.ndarray, x_ref: np.ndarray, u: np.ndarray) -> float:
    """``J(U)`` of eq. 10 for one drone (numpy): ``Σ_l ‖x(l) − x_ref(l)‖²_Q + Σ_l ‖u(l)‖²_R``."""
    ts, q = float(params["ts"]), np.r_[np.full(3, params["q_pos"]), np.full(3, params["q_vel"])]
    x, j = np.asarray(x0, float).copy(), 0.0
    for k in range(int(params["horizon"])):
        x = np.r_[x[:3] + ts * x[3:], x[3:] + ts * u[k]]
        j += float(q @ (x - x_ref[k]) ** 2) + float(params["r"] * u[k] @ u[k])
    return j


def bench_cvxpy_mpc(policy: str = "pso-mpc", seeds: tuple[int, ...] = (0,), limit: int = 400) -> dict[str, Any] | None:
    """The recorded paper-scenario MPC problems (the first ``limit``) solved by
    :func:`cvxpy_mpc_problem` with Clarabel through cvxpy: µs per solve (median, mean), a
    12-solve control step, and the largest relative objective gap
    ``|J_fast − J_cvxpy| / |J_cvxpy|`` (≈ 0: the same QP). ``None`` without cvxpy (``pip install swarm-env[bench]``)."""
    try:
        import cvxpy as cp
    except ImportError:
        return None
    from swarm_env import _core
    from swarm_env.config import ScenarioConfig
    from swarm_env.expert import expert_config

    rec = _core.record_mpc_problems(
        ScenarioConfig.paper().to_json(), expert_config(policy).to_json(), [int(s) for s in seeds]
    )
    params = rec["params"]
    prob, x0, x_ref, u = cvxpy_mpc_problem(params)
    x0.value, x_ref.value = rec["x0"][0], rec["x_ref"][0]
    prob.solve(solver=cp.CLARABEL)  # untimed: the first call compiles the problem
    times, gaps = [], []
    for i in range(min(limit, len(rec["x0"]))):
        x0.value, x_ref.value = rec["x0"][i], rec["x_ref"][i]
        t0 = time.perf_counter()
        prob.solve(solver=cp.CLARABEL)
        times.append(time.perf_counter() - t0)
        if prob.status != cp.OPTIMAL:
            raise RuntimeError(f"cvxpy/Clarabel did not solve recorded MPC problem {i}: {prob.status}")
        ours = mpc_objective(params, rec["x0"][i], rec["x_ref"][i], rec["u_fast"][i])
        theirs = mpc_objective(params, rec["x0"][i], rec["x_ref"][i], np.asarray(u.value))
        gaps.append(abs(ours - theirs) / max(abs(theirs), 1e-9))
    t = np.asarray(times) * 1e6
    return {
        "policy": policy,
        "solves": len(t),
        "median_us": float(np.median(t)),
        "mean_us": float(np.mean(t)),
        "control_step_us": 12 * float(np.median(t)),
        "max_rel_objective_gap": float(np.max(gaps)),
    }


def bench_evaluate(mpc_solver: str, episodes: int = 16, policy: str = "pso-mpc") -> dict[str, Any]:
    """``evaluate_expert`` over random-scenario episodes (Rust, parallel over episodes on all
    cores): drone-decisions/s = Σ steps × N / wall time."""
    from swarm_env.config import make_config
    from swarm_env.expert import evaluate_expert, expert_config

    cfg = expert_config(policy, mpc_solver=mpc_solver)
    sc = make_config("random")
    evaluate_expert(sc, cfg, [1000])  # warm-up
    t0 = time.perf_counter()
    ms = evaluate_expert(sc, cfg, list(range(episodes)))
    dt = time.perf_counter() - t0
    decisions = sum(m["steps"] for m in ms) * sc.swarm.n_drones
    return {"policy": policy, "mpc_solver": mpc_solver, "episodes": episodes, "decisions_per_s": decisions / dt}


def _torchrl_steps_per_s(env: Any, seconds: float) -> float:
    """Env-steps/s of a TorchRL env stepped as a collector does: random actions, then
    ``step_and_maybe_reset`` (partial resets of the worlds that ended), after 10 warm-up steps."""
    td = env.reset()
    for _ in range(10):
        _, td = env.step_and_maybe_reset(env.rand_action(td))
    steps, t0 = 0, time.perf_counter()
    while (dt := time.perf_counter() - t0) < seconds or steps < 10:
        _, td = env.step_and_maybe_reset(env.rand_action(td))
        steps += 1
    return steps / dt


def bench_torchrl(num_worlds: int = 256, seconds: float = 2.0, n_agents: int = 12) -> list[dict[str, Any]] | None:
    """The native TorchRL env (``random``, 12 drones per world) and, when ``vmas`` is installed,
    TorchRL's ``VmasEnv`` on VMAS's ``navigation`` with as many agents, side by side on the
    CPU; ``None`` without torchrl (the ``marl`` extra)."""
    try:
        import torch

        from swarm_env.integrations.torchrl import SwarmTorchEnv
    except ImportError:
        return None
    rows = []
    # The simulation runs on rayon's threads; torch's own intra-op threads would spin beside
    # them (one is enough for the random actions and the tensordict bookkeeping).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = SwarmTorchEnv("random", num_worlds=num_worlds, seed=0)
        rate = _torchrl_steps_per_s(env, seconds)
    finally:
        torch.set_num_threads(threads)
    rows.append(
        {
            "env": "swarm_env SwarmTorchEnv (random)",
            "torch_threads": 1,
            "worlds": num_worlds,
            "agents": env.n_drones,
            "env_steps_per_s": rate,
            "agent_steps_per_s": rate * num_worlds * env.n_drones,
        }
    )
    try:
        from torchrl.envs.libs.vmas import VmasEnv
    except ImportError:
        return rows
    try:
        venv = VmasEnv("navigation", num_envs=num_worlds, n_agents=n_agents, continuous_actions=True, device="cpu")
    except Exception:  # pragma: no cover - vmas missing or incompatible
        return rows
    vrate = _torchrl_steps_per_s(venv, seconds)
    rows.append(
        {
            "env": "torchrl VmasEnv (navigation)",
            "torch_threads": torch.get_num_threads(),
            "worlds": num_worlds,
            "agents": n_agents,
            "env_steps_per_s": vrate,
            "agent_steps_per_s": vrate * num_worlds * n_agents,
        }
    )
    return rows


def bench_field_cost(worlds: int, rounds: int = 15, seconds: float = 1.0) -> dict[str, Any]:
    """The cost of field sensing as a ratio, robust to a shared machine's drift: ``rounds``
    rounds of the ``random`` batch's engine rate (:func:`bench_batch`, one window of
    ``seconds``) with position fixes, ``random+range_bearing`` and
    ``random+range_bearing_single_point`` in turn; per round the ratio of the position fixes'
    rate to each variant's (the variant's time per agent-step in units of ``random``'s), and
    per variant the median, quartiles and range of those ratios. (With SB3 installed the
    position fixes' leg also times the SB3 ``SwarmVecEnv``, one more window; only engine rates
    enter the ratios.)"""
    import statistics

    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 2:
        raise ValueError(f"rounds must be an int ≥ 2, got {rounds!r}")
    labels = (None, "random+range_bearing", "random+range_bearing_single_point")
    rates: dict[str | None, list[float]] = {label: [] for label in labels}
    for _ in range(rounds):
        for label in labels:
            row = bench_batch(worlds, seconds, "random", label=label, windows=1)
            rates[label].append(row["engine_agent_steps_per_s"])
    out: dict[str, Any] = {"worlds": worlds, "rounds": rounds, "random_median": statistics.median(rates[None])}
    for label in labels[1:]:
        r = [a / b for a, b in zip(rates[None], rates[label], strict=True)]
        q = statistics.quantiles(r, n=4)
        out[str(label)] = {"median": statistics.median(r), "quartiles": [q[0], q[2]], "range": [min(r), max(r)]}
    return out


SOLVERS = ("fast", "clarabel")


def run(seconds: float = 3.0) -> dict[str, Any]:
    rows = [bench_parallel_env("paper", seconds), bench_parallel_env("random", seconds), bench_core(seconds)]
    ref = bench_mpe2(seconds)
    if ref is not None:
        rows.append(ref)
    render = bench_render(seconds)
    experts = [bench_expert(p, mpc_solver=s) for p in ("pso-mpc-paper", "pso-mpc") for s in SOLVERS]
    experts.append(bench_expert("pso-mpc", dynamics="quadrotor"))
    solves = [r for p in ("pso-mpc-paper", "pso-mpc") for r in bench_mpc_solves(p, repeats=1 if seconds < 1 else 3)]
    batches = [bench_batch(e, seconds) for e in (1, 16, 256)] + [bench_batch(256, seconds, "quadrotor")]
    # Field sensing's cost: one world (12 drones) with and without the sensors and the tracker.
    batches += [bench_batch(1, seconds, "random", label=f"random+range_bearing{v}") for v in ("", "_single_point")]
    batches += [
        bench_batch(1, seconds, "quadrotor"),
        bench_batch(1, seconds, "field"),
        bench_batch(256, seconds, "field"),
    ]
    demos = [bench_demonstrations(16, seconds, mpc_solver=s) for s in SOLVERS]
    evals = [bench_evaluate(s, episodes=4 if seconds < 1 else 16) for s in SOLVERS]
    cvx = bench_cvxpy_mpc(limit=50 if seconds < 1 else 400)
    trl = bench_torchrl(256, seconds)
    out: dict[str, Any] = {
        "env": rows,
        "render": render,
        "expert": experts,
        "mpc_solves": solves,
        "batch": batches,
        "demonstrations": demos,
        "evaluate_expert": evals,
        "cvxpy_mpc": cvx,
        "torchrl": trl,
    }
    if ref is not None:
        out["ratio_vs_mpe2_agent_steps"] = rows[0]["agent_steps_per_s"] / ref["agent_steps_per_s"]
    return out


def print_report(res: dict[str, Any]) -> None:
    print(f"{'environment':<42} {'agents':>6} {'env-steps/s':>12} {'agent-steps/s':>14}")
    for r in res["env"]:
        print(f"{r['env']:<42} {r['agents']:>6} {r['env_steps_per_s']:>12,.0f} {r['agent_steps_per_s']:>14,.0f}")
    if "ratio_vs_mpe2_agent_steps" in res:
        print(
            f"\nParallelEnv (paper) vs mpe2 simple_spread_v4 N=12: {res['ratio_vs_mpe2_agent_steps']:.1f}x agent-steps/s"
        )
    else:
        print("\n(mpe2 not installed: `pip install swarm-env[bench]` adds the simple_spread_v4 reference)")
    r = res["render"]
    print(f"{r['what']}: {r['frames_per_s']:,.0f} frames/s")
    print("\nPSO-MPC expert, paper scenario (12 drones), µs per control step (median / p95):")
    print(
        f"  {'policy':<15} {'MPC':<9} {'dynamics':<10} {'step':>15} {'PSO':>13} {'MPC (12 solves)':>17} {'rest':>11}"
        "   per PSO run  per MPC solve"
    )
    for e in res.get("expert", []):
        m, p = e["split_us_median"], e["split_us_p95"]
        print(
            f"  {e['policy']:<15} {e['mpc_solver']:<9} {e.get('dynamics', 'point_mass'):<10} "
            f"{e['step_us_median']:>7.0f} / {e['step_us_p95']:<5.0f} "
            f"{m['pso']:>5.0f} / {p['pso']:<5.0f} {m['mpc']:>7.0f} / {p['mpc']:<7.0f} {m['rest']:>4.0f} / {p['rest']:<4.0f}"
            f"   {e['pso_us_per_run_median']:>9.0f}  {e['mpc_us_per_solve_median']:>11.1f}"
        )
    if res.get("mpc_solves"):
        print("\nMPC per solve, both backends on the same recorded paper-scenario problems, µs:")
        print(
            f"  {'policy':<15} {'backend':<9} {'solves':>7} {'mean':>8} {'median':>8} {'p95':>8} {'unconstrained':>14}"
        )
        for r in res["mpc_solves"]:
            print(
                f"  {r['policy']:<15} {r['backend']:<9} {r['solves']:>7} {r['mean_us']:>8.1f} {r['median_us']:>8.1f}"
                f" {r['p95_us']:>8.1f} {r['unconstrained_share']:>13.0%}"
            )
    print("\nBatched worlds (random actions), agent-steps/s (engine: median [range] of 3 windows):")
    print(f"  {'scenario':<21} {'worlds':>6} {'rows':>6} {'engine (step_into)':>34} {'SB3 SwarmVecEnv':>17}")
    for b in res.get("batch", []):
        v = b.get("vecenv_agent_steps_per_s")
        lo, hi = b.get("engine_agent_steps_per_s_range", [None, None])
        eng = f"{b['engine_agent_steps_per_s']:,.0f}" + ("" if lo is None else f" [{lo / 1e6:.2f}–{hi / 1e6:.2f} M]")
        print(
            f"  {b.get('scenario', 'random'):<21} {b['worlds']:>6} {b['rows']:>6} {eng:>34}"
            f" {'–' if v is None else f'{v:,.0f}':>17}"
        )
    if res.get("torchrl"):
        print("\nTorchRL envs, random actions through step_and_maybe_reset (CPU), agent-steps/s:")
        for r in res["torchrl"]:
            print(
                f"  {r['env']:<36} {r['worlds']:>4} worlds × {r['agents']:>2} agents {r['agent_steps_per_s']:>14,.0f}"
            )
        if len(res["torchrl"]) == 2:
            print(f"  ratio: {res['torchrl'][0]['agent_steps_per_s'] / res['torchrl'][1]['agent_steps_per_s']:.1f}x")
    elif "torchrl" in res:
        print("\n(torchrl not installed: `pip install swarm-env[marl]` adds the native TorchRL env and VmasEnv)")
    for d in res.get("demonstrations", []):
        print(
            f"\nBatched expert ({d['policy']}, MPC {d['mpc_solver']}, {d['worlds']} worlds): "
            f"{d['demos_per_s']:,.0f} demonstrations/s (observation, action pairs)",
            end="",
        )
    print()
    for e in res.get("evaluate_expert", []):
        print(
            f"evaluate_expert ({e['policy']}, MPC {e['mpc_solver']}, {e['episodes']} random episodes, all cores): "
            f"{e['decisions_per_s']:,.0f} drone-decisions/s"
        )
    c = res.get("cvxpy_mpc")
    if c:
        fast = next(
            (e for e in res.get("expert", []) if e["policy"] == c["policy"] and e["mpc_solver"] == "fast"), None
        )
        ratio = (
            "" if fast is None else f"; the Rust expert's whole control step (median): {fast['step_us_median']:.0f} µs"
        )
        print(
            f"\nnumpy + cvxpy reference MPC (Clarabel via cvxpy, {c['solves']} recorded {c['policy']} problems): "
            f"{c['median_us']:,.0f} µs per solve (median), {c['control_step_us']:,.0f} µs for a 12-drone step"
            f"{ratio}; objective gap to the fast backend ≤ {c['max_rel_objective_gap']:.1e} (relative)"
        )
    elif "cvxpy_mpc" in res:
        print("\n(cvxpy not installed: `pip install swarm-env[bench]` adds the numpy + cvxpy MPC reference)")


def _per_drone_us(seconds: float, n: int, step: Callable[[], int]) -> float:
    """µs per drone-step of ``step`` (which does some env steps and returns how many),
    timed for ``seconds`` after one warm-up call."""
    dt, steps, _ = _timeit(step, seconds)
    return dt / (steps * n) * 1e6


def bench_scaling(
    sizes: tuple[int, ...] = (12, 120, 1200),
    seconds: float = 1.0,
    expert: str = "pso-mpc",
    dynamics: str = "point_mass",
) -> list[dict[str, Any]]:
    """Per-drone step cost vs swarm size N on the ``large`` family of scenarios
    (``ScenarioConfig.large(N // 4)``: a grid of N/4 diamonds with obstacles scaled with its
    extent and a constant-size observation; N = 12 has the ``random`` scenario's swarm and
    obstacles), random actions: the Rust core with the
    spatial grid and with the all-pairs reference, the PettingZoo ParallelEnv, the batch
    engine (``BatchEnv.step_into``, ≈ 2,400 rows) and the batched expert (one world,
    observation + expert action + env step per control step, from the episode start).
    ``dynamics="quadrotor"`` flies the same scenarios on the quadrotor (acceleration level)."""
    for n in sizes:
        if n % 4 or not 4 <= n <= 4096:
            raise ValueError(f"--drones: every size must be a multiple of 4 in [4, 4096] (diamonds), got {n}")
    return [_scaling_row(n, seconds, expert, dynamics) for n in sizes]


def _scaling_row(n: int, seconds: float, expert: str, dynamics: str = "point_mass") -> dict[str, Any]:
    import dataclasses

    from swarm_env import _core
    from swarm_env.config import DynamicsConfig, ScenarioConfig
    from swarm_env.expert import expert_config

    cfg = dataclasses.replace(ScenarioConfig.large(n // 4), dynamics=DynamicsConfig(model=dynamics))
    js = cfg.to_json()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (8, n, 3)).astype(np.float32)
    row: dict[str, Any] = {"drones": n, "dynamics": dynamics, "obstacles_max": cfg.observation.max_obstacles}

    for search in ("grid", "all_pairs"):
        core = _core.CoreEnv(js, 0)
        core.set_pair_search(search)
        core.reset(0)
        k = [0]

        def core_chunk(core: _core.CoreEnv = core, k: list[int] = k) -> int:
            for _ in range(8):
                if core.done:
                    core.reset(None)
                core.step(acts[k[0] % 8])
                k[0] += 1
            return 8

        budget = seconds if search == "grid" or n <= 120 else min(seconds, 0.5)
        row[f"core_{search}_us"] = _per_drone_us(budget, n, core_chunk)

    env = swarm_env.parallel_env(cfg)
    env.reset(seed=0)
    index = {ag: i for i, ag in enumerate(env.possible_agents)}

    def par_chunk() -> int:
        for t in range(4):
            if not env.agents:
                env.reset()
            a = acts[t]
            env.step({ag: a[index[ag]] for ag in env.agents})
        return 4

    row["parallel_env_us"] = _per_drone_us(seconds, n, par_chunk)

    worlds = max(1, 2400 // n)
    batch = _core.BatchEnv(js, list(range(worlds)))
    r, d = batch.rows, batch.obs_dim
    bacts = rng.uniform(-1, 1, (4, r, 3)).astype(np.float32)
    obs = np.zeros((r, d), np.float32)
    rew = np.zeros(r, np.float32)
    term = np.zeros(r, bool)
    trunc = np.zeros(r, bool)

    def batch_chunk() -> int:
        for t in range(4):
            batch.step_into(bacts[t], obs, rew, term, trunc)
        return 4

    row["batch_worlds"] = worlds
    row["batch_us"] = _per_drone_us(seconds, r, batch_chunk)

    eb = _core.BatchEnv(js, [0])
    ex = _core.BatchExpert(expert_config(expert).to_json(), eb)
    t0 = time.perf_counter()
    steps = 0
    while steps < 3 or time.perf_counter() - t0 < seconds:
        _ = eb.observations()
        eb.step(ex.act(eb))
        steps += 1
        if steps >= 160:
            break
    row["expert"] = expert
    row["expert_steps"] = steps
    row["expert_us"] = (time.perf_counter() - t0) / (steps * n) * 1e6
    return row


SCALING_COLUMNS = (
    ("core_grid_us", "core (grid)"),
    ("core_all_pairs_us", "core (all pairs, reference)"),
    ("parallel_env_us", "ParallelEnv"),
    ("batch_us", "batch (step_into)"),
    ("expert_us", "expert + env"),
)


def print_scaling(rows: list[dict[str, Any]]) -> None:
    dyn = rows[0].get("dynamics", "point_mass") if rows else "point_mass"
    print(
        f"Per-drone step cost vs swarm size (large family: grid of diamonds, random actions, {dyn}), µs per drone-step:"
    )
    head = "".join(f"{label:>30}" for _, label in SCALING_COLUMNS)
    print(f"  {'N':>6}{head}")
    for r in rows:
        print(f"  {r['drones']:>6}" + "".join(f"{r[key]:>30.3f}" for key, _ in SCALING_COLUMNS))
    if len(rows) >= 2:
        a, b = rows[-2], rows[-1]
        print(
            f"  core (grid) per-drone cost at N = {b['drones']} / N = {a['drones']}: "
            f"{b['core_grid_us'] / a['core_grid_us']:.2f}×; all pairs: "
            f"{b['core_all_pairs_us'] / a['core_all_pairs_us']:.2f}×"
        )
    for r in rows:
        print(
            f"  N = {r['drones']}: core {1e6 / r['core_grid_us']:,.0f} agent-steps/s single-threaded "
            f"(all pairs {1e6 / r['core_all_pairs_us']:,.0f}); batch of {r['batch_worlds']} worlds "
            f"{1e6 / r['batch_us']:,.0f}; expert over {r['expert_steps']} control steps"
        )


def plot_scaling(rows: list[dict[str, Any]], path: str) -> str:
    """Per-drone cost vs N, log–log, one line per layer."""
    from swarm_env.plots import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ns = [r["drones"] for r in rows]
    for (key, label), style in zip(SCALING_COLUMNS, ("o-", "x--", "s-", "^-", "d-")):
        ax.plot(ns, [r[key] for r in rows], style, label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(ns, [str(n) for n in ns])
    ax.set_xlabel("drones N (grid of N/4 diamonds)")
    ax.set_ylabel("µs per drone-step")
    ax.set_title("Per-drone step cost vs swarm size (flat = linear total cost)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
