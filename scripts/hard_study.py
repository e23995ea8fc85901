"""Evaluation study of the experts: 1,000 held-out episodes each of ``random`` and
``hard``, every adaptive-expert collision traced, classified and checked for avoidability.

    nice -n 10 python scripts/hard_study.py evaluate --episodes 1000   # summaries + CSVs
    nice -n 10 python scripts/hard_study.py collisions                 # traces + analysis
    python scripts/hard_study.py table                                 # README table
    python scripts/hard_study.py evaluate --seed 3000000 --out docs/results/expert/check_3000000  # a second set
    python scripts/hard_study.py tune --overrides '{"trigger_time_s": 3}'  # tuning seeds 2,000,000+
    python scripts/hard_study.py tune --on defaults --overrides '{"shift_bound_xy_m": 2}' --episodes 3000

``collisions`` needs scipy (``pip install -e '.[analysis]'``).

Outputs in ``docs/results/expert/design/``: ``{scenario}_{policy}.json`` (summary with 95 %
intervals), ``{scenario}_{policy}.csv`` (per episode), ``collisions.json`` (one record per
adaptive-expert collision: cause, warning time, avoidability) and ``traces/*.json`` (the
per-episode trace of each of them around the collision).

Avoidability is decided offline against the TRUE obstacle paths of the
recorded episode, for each drone that collided, alone. The other drones and the inter-drone
constraint are ignored (a relaxation), but each nearby obstacle is kept behind one fixed
plane over the steps it is near (a restriction): a plan found is a real single-drone escape
("avoidable"), while "no escape found" is not a proof that none exists (an escape that
swerves late around the obstacle is not searched; tests/test_avoidability.py has such a case). The question is a linear program once a
separating direction is chosen per nearby obstacle: with n fixed, n·(p_k − o_k) ≥ r at every
step is linear in the accelerations u_k (p_k is linear in them, eq. 2), and since both the
drone's and the obstacle's positions are linear in time within a step, the constraint at
the step ends implies it along the whole step (continuous, like the env's collision check).
Limits: ‖u_xy‖ ≤ max_acc through the inscribed 16-gon (conservative) and |u_z| ≤ max_acc_z
(eq. 12); the recorded wind (recovered from the trace's second differences) is added; the
drone must stay within the bounds (slot deviation, altitude). Separating directions tried
per obstacle: up, down, and 8 horizontal directions, in every combination over the
obstacles that come within 15 m of the drone; a feasible LP is re-checked by simulating the
plan against all obstacles with the continuous distance. An episode is *avoidable* when a
plan exists from the obstacle's trigger onset (the drone's recorded state then), and
*avoidable only with foresight* when one exists only from the start of the episode.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from swarm_env.evaluate import evaluate, write_results
from swarm_env.expert import run_expert_episode
from swarm_env.protocol import EVAL_SEED_BASE, TUNE_SEED_BASE, mean_ci, wilson

OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "expert" / "design"
SCENARIOS = ("random", "hard")
POLICIES = ("pso-mpc", "pso-mpc-paper")


def summarize_study(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    k = sum(1 for r in rows if r["collisions"] > 0)
    lo, hi = wilson(k, n)

    def ci(key: str) -> dict[str, float]:
        return mean_ci([r[key] for r in rows if r.get(key) is not None])

    enc_t = [t for r in rows for t in r.get("encounter_time_s", []) if t is not None]
    enc_r = [x for r in rows for x in r.get("encounter_pso_runs", []) if x is not None]
    enc_d = [d for r in rows for d in r.get("obstacle_min_distance_continuous_m", []) if math.isfinite(d)]
    return {
        "episodes": n,
        "seeds": [rows[0]["seed"], rows[-1]["seed"]],
        "collision_episodes": k,
        "collision_rate": k / n,
        "collision_rate_wilson95": [lo, hi],
        "colliding_seeds": [r["seed"] for r in rows if r["collisions"] > 0],
        "obstacle_collisions": sum(r["obstacle_collisions"] for r in rows),
        "drone_collisions": sum(r["drone_collisions"] for r in rows),
        "min_obstacle_distance_continuous_m": ci("min_obstacle_distance_continuous_m"),
        "formation_rms_m": ci("formation_rms_m"),
        "final_formation_rms_m": ci("final_formation_rms_m"),
        "pso_runs": ci("pso_runs"),
        "per_encounter": {
            "encounters": len(enc_t),
            "encounter_time_s": mean_ci(enc_t),
            "pso_runs": mean_ci(enc_r),
            "min_distance_continuous_m": mean_ci(enc_d),
        },
    }


def cmd_evaluate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for scenario in args.scenarios:
        for policy in args.policies:
            rows = evaluate(policy, scenario, episodes=args.episodes, seed=args.seed, progress=False)
            s = summarize_study(rows)
            s["command"] = " ".join(sys.argv)
            s["scenario"], s["policy"] = scenario, policy
            write_results(rows, s, out, f"{scenario}_{policy}")
            print(
                f"{scenario:>6} {policy:<14} collisions {s['collision_episodes']}/{s['episodes']} "
                f"[{s['collision_rate_wilson95'][0]:.4f}, {s['collision_rate_wilson95'][1]:.4f}]  "
                f"dmin {s['min_obstacle_distance_continuous_m']['mean']:.3f}  "
                f"rms {s['formation_rms_m']['mean']:.3f}",
                flush=True,
            )
    return 0


# --- collision analysis ----------------------------------------------------------------


def _trace(scenario: str, policy: str, seed: int) -> tuple[dict, dict]:
    m, tr = run_expert_episode(scenario, policy, seed=seed, record=True)
    assert tr is not None
    return m, tr


def _obstacle_info(tr: dict, ts: float) -> dict[str, Any]:
    """Each obstacle's initial speed and motion model, read off its true path: zero second
    differences = constant velocity; constant speed otherwise = constant turn; else random
    acceleration."""
    o = tr["obstacles"]
    v = np.diff(o, axis=0) / ts  # (T-1, M, 3)
    acc = np.diff(v, axis=0) / ts
    speeds = np.linalg.norm(v, axis=2)
    models = []
    for j in range(o.shape[1]):
        if np.max(np.abs(acc[:, j])) < 1e-6:
            models.append("constant_velocity")
        elif np.ptp(speeds[:, j]) < 1e-6:
            models.append("constant_turn")
        else:
            models.append("random_accel")
    return {"speeds_mps": [float(x) for x in speeds[0]], "motion": models}


def _segment_distance(a0, a1, b0, b1) -> float:
    """Closest approach of two points moving linearly over the same interval."""
    d0 = a0 - b0
    dd = (a1 - a0) - (b1 - b0)
    den = float(dd @ dd)
    s = 0.0 if den <= 0 else min(1.0, max(0.0, -float(d0 @ dd) / den))
    return float(np.linalg.norm(d0 + s * dd))


def classify(m: dict, tr: dict, cfg: swarm_env.ScenarioConfig) -> list[dict[str, Any]]:
    """One record per drone–obstacle contact: who, when, how much warning, and the
    circumstances (speed, simultaneous threats, dropouts are read from the env replay)."""
    ts = cfg.ts
    drones, obst, alive = tr["drones"], tr["obstacles"], tr["alive"]
    est = tr["estimates"]
    t_n = len(tr["t"])
    out = []
    for i in range(drones.shape[1]):
        dead = np.where(~alive[:, i])[0]
        if len(dead) == 0:
            continue
        kd = int(dead[0])  # first record where the drone is no longer alive
        k = kd - 1  # the step during which it crashed
        if k < 0 or k + 1 >= t_n + 1:
            continue
        a0 = drones[k, i]
        a1 = drones[min(kd, t_n - 1), i]
        ds = [_segment_distance(a0, a1, obst[k, j], obst[min(kd, t_n - 1), j]) for j in range(obst.shape[1])]
        j = int(np.argmin(ds))
        if ds[j] >= cfg.safety_radius_m + 1e-6:
            continue  # a drone–drone collision or out of bounds
        start = m["encounter_start_s"][j]
        warn = None if start is None else k * ts - start
        # Obstacles in the conflict zone (any live drone within the radius of the estimate) at the crash.
        in_zone = [
            jj
            for jj in range(obst.shape[1])
            if any(
                alive[k, q] and np.linalg.norm((drones[k, q] - est[k, jj])[:2]) < cfg.encounter_radius_m
                for q in range(drones.shape[1])
            )
        ]
        v_obs = (obst[min(k + 1, t_n - 1), j] - obst[k, j]) / ts
        v_dr = (a1 - a0) / ts
        est_err = float(np.linalg.norm(est[k, j] - obst[k, j]))
        out.append(
            {
                "drone": i,
                "group": i // cfg.swarm.drones_per_group,
                "obstacle": j,
                "crash_step": k,
                "crash_time_s": k * ts,
                "min_distance_m": ds[j],
                "warning_s": warn,
                "obstacle_speed_mps": float(np.linalg.norm(v_obs)),
                "closing_speed_mps": float(np.linalg.norm(v_obs - v_dr)),
                "estimate_error_m": est_err,
                "obstacles_in_zone": in_zone,
            }
        )
    return out


def _recover_wind(tr: dict, ts: float) -> np.ndarray:
    """w(k) = (p(k+2) − 2p(k+1) + p(k)) / Ts² − u(k), averaged over the live drones."""
    p, u, alive = tr["drones"], tr["accel"], tr["alive"]
    t_n = len(p)
    w = np.zeros((t_n, 3))
    for k in range(t_n - 2):
        live = alive[k + 2]
        if not live.any():
            continue
        acc = (p[k + 2, live] - 2 * p[k + 1, live] + p[k, live]) / ts**2 - u[k, live]
        w[k] = acc.mean(axis=0)
    return w


def _slots(cfg: swarm_env.ScenarioConfig, i: int, t_n: int) -> np.ndarray:
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=0)
    d0 = env.core.drone_states()[2][i]  # nominal slot at t = 0
    v = np.array(cfg.swarm.cruise_velocity_mps)
    return d0[None, :] + v[None, :] * (np.arange(t_n)[:, None] * cfg.ts)


def avoidable_from(
    tr: dict, cfg: swarm_env.ScenarioConfig, i: int, k0: int, k_end: int, wind: np.ndarray
) -> dict[str, Any] | None:
    """Searches a single-drone plan from the recorded state at step k0 over [k0, k_end] that keeps
    every obstacle beyond the safety radius (continuously) within the eq. 12 limits. Returns
    the plan's summary, or None when no separating-direction combination is feasible."""
    from scipy.optimize import linprog

    ts, r = cfg.ts, cfg.safety_radius_m + 1e-3
    amax, azmax = cfg.swarm.max_acc, cfg.swarm.max_acc_z
    p, obst = tr["drones"], tr["obstacles"]
    t_n = len(p)
    k_end = min(k_end, t_n - 1)
    p0 = p[k0, i].astype(float)
    v0 = (p[k0 + 1, i] - p[k0, i]) / ts
    h = k_end - k0  # steps of input u_{k0} … u_{k_end−1}
    if h <= 0:
        return None
    nv = 3 * h
    # p_{k0+s} = p0 + s·Ts·v0 + Ts²·Σ_{l<s} (s−1−l)(u_l + w_l): rows as a matrix over u.
    coef = np.zeros((h + 1, h))
    for s in range(1, h + 1):
        coef[s, :s] = ts * ts * (s - 1 - np.arange(s))
    wseg = wind[k0 : k0 + h]
    free = np.array([p0 + s * ts * v0 for s in range(h + 1)]) + coef @ wseg
    slots = _slots(cfg, i, t_n)
    near = [
        j
        for j in range(obst.shape[1])
        if np.min(np.linalg.norm(obst[k0 : k_end + 1, j] - p[k0 : k_end + 1, i], axis=1)) < 15.0
    ]
    dirs = [np.array([0, 0, 1.0]), np.array([0, 0, -1.0])] + [
        np.array([math.cos(a), math.sin(a), 0.0]) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)
    ]
    # Limits: 16-gon in xy, box in z.
    poly = [(math.cos(a), math.sin(a)) for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)]
    c16 = amax * math.cos(math.pi / 16)
    a_rows, b_rows = [], []
    for s in range(h):
        for cx, cy in poly:
            row = np.zeros(nv)
            row[3 * s], row[3 * s + 1] = cx, cy
            a_rows.append(row)
            b_rows.append(c16)
    bounds = [(None, None), (None, None), (-azmax, azmax)] * h
    # Bounds: slot deviation per axis within dev/√3 (so the norm is within dev), altitude.
    dev = cfg.max_slot_deviation_m / math.sqrt(3) - 0.5
    for s in range(1, h + 1):
        for ax in range(3):
            row = np.zeros(nv)
            row[ax::3] = coef[s]
            base = free[s, ax] - slots[k0 + s, ax]
            a_rows.append(row)
            b_rows.append(dev - base)
            a_rows.append(-row)
            b_rows.append(dev + base)
        row = np.zeros(nv)
        row[2::3] = -coef[s]
        a_rows.append(row)
        b_rows.append(free[s, 2] - (cfg.min_altitude_m + 0.2))
    a_base, b_base = np.array(a_rows), np.array(b_rows)
    # Steps where each near obstacle matters (within 12 m of the recorded path).
    active = {j: [s for s in range(h + 1) if np.linalg.norm(obst[k0 + s, j] - p[k0 + s, i]) < 12.0] for j in near}
    for combo in itertools.product(range(len(dirs)), repeat=len(near)):
        rows, rhs = [], []
        for j, d_idx in zip(near, combo):
            n = dirs[d_idx]
            for s in active[j]:
                # n·(p_s − o_s) ≥ r  ⇔  −n·(coef_s u) ≤ n·(free_s − o_s) − r
                row = np.zeros(nv)
                for ax in range(3):
                    row[ax::3] = -n[ax] * coef[s]
                rows.append(row)
                rhs.append(float(n @ (free[s] - obst[k0 + s, j])) - r)
        a_ub = np.vstack([a_base, *rows]) if rows else a_base
        b_ub = np.concatenate([b_base, rhs]) if rows else b_base
        res = linprog(np.zeros(nv), A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            continue
        u = res.x.reshape(h, 3)
        plan = free + coef @ u
        # Re-check against every obstacle, continuously.
        dmin = min(
            _segment_distance(plan[s], plan[s + 1], obst[k0 + s, j], obst[k0 + s + 1, j])
            for s in range(h)
            for j in range(obst.shape[1])
        )
        if dmin >= cfg.safety_radius_m:
            return {
                "from_step": k0,
                "to_step": k_end,
                "directions": {int(j): [float(x) for x in dirs[d]] for j, d in zip(near, combo)},
                "plan_min_distance_m": dmin,
                "max_u_xy": float(np.max(np.linalg.norm(u[:, :2], axis=1))),
                "max_u_z": float(np.max(np.abs(u[:, 2]))),
            }
    return None


def cmd_collisions(args: argparse.Namespace) -> int:
    out = Path(args.out)
    (out / "traces").mkdir(parents=True, exist_ok=True)
    records = []
    for scenario in args.scenarios:
        summary = json.loads((out / f"{scenario}_{args.policy}.json").read_text())
        cfg = swarm_env.make_config(scenario)
        for seed in summary["colliding_seeds"]:
            m, tr = _trace(scenario, args.policy, seed)
            contacts = classify(m, tr, cfg)
            wind = _recover_wind(tr, cfg.ts)
            info = _obstacle_info(tr, cfg.ts)
            for c in contacts:
                k = c["crash_step"]
                onset = m["encounter_start_s"][c["obstacle"]]
                k_on = 0 if onset is None else round(onset / cfg.ts)
                k_end = k + 20
                c["avoidable_from_trigger"] = avoidable_from(tr, cfg, c["drone"], k_on, k_end, wind)
                c["avoidable_from_start"] = (
                    c["avoidable_from_trigger"] if k_on == 0 else avoidable_from(tr, cfg, c["drone"], 0, k_end, wind)
                )
                c["verdict"] = (
                    "avoidable"
                    if c["avoidable_from_trigger"]
                    else "avoidable with foresight only"
                    if c["avoidable_from_start"]
                    else "no escape found (not a proof: see the module doc)"
                )
                c["obstacle_motion"] = info["motion"][c["obstacle"]]
                c["cause"] = _cause(c, info, cfg)
                c.update(scenario=scenario, seed=seed, policy=args.policy)
                records.append(c)
                print(
                    json.dumps(
                        {k2: c[k2] for k2 in ("scenario", "seed", "drone", "obstacle", "warning_s", "cause", "verdict")}
                    ),
                    flush=True,
                )
            # The trace around the collisions (± 3 s), small enough to commit.
            ks = [c["crash_step"] for c in contacts] or [len(tr["t"]) - 1]
            lo, hi = max(0, min(ks) - 30), min(len(tr["t"]), max(ks) + 10)
            small = {
                "scenario": scenario,
                "seed": seed,
                "policy": args.policy,
                "steps": [lo, hi],
                "t": tr["t"][lo:hi].round(2).tolist(),
                "obstacles_true": tr["obstacles"][lo:hi].round(3).tolist(),
                "obstacles_estimate": tr["estimates"][lo:hi].round(3).tolist(),
                "colliding_drones": {
                    str(c["drone"]): tr["drones"][lo:hi, c["drone"]].round(3).tolist() for c in contacts
                },
                "phase": tr["phase"][lo:hi].tolist(),
                "pso_ran": tr["pso_ran"][lo:hi].astype(int).tolist(),
                "speeds_mps": info["speeds_mps"],
                "motion": info["motion"],
                "encounter_start_s": m["encounter_start_s"],
                "contacts": contacts,
            }
            (out / "traces" / f"{scenario}_{seed}.json").write_text(json.dumps(small, default=_json_default))
    counts: dict[str, int] = {}
    for c in records:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    (out / "collisions.json").write_text(
        json.dumps(
            {"command": " ".join(sys.argv), "counts": counts, "contacts": records}, indent=1, default=_json_default
        )
    )
    print(counts)
    return 0


def contacts_with_escapes(m: dict, tr: dict, cfg: swarm_env.ScenarioConfig) -> list[dict[str, Any]]:
    """``classify``'s records of one recorded episode, each with the obstacle's motion model, a
    first cause and the avoidability LP's plan from the encounter's onset to 2 s after the
    contact (``avoidable_from_trigger``; None when no escape was found)."""
    wind = _recover_wind(tr, cfg.ts)
    info = _obstacle_info(tr, cfg.ts)
    contacts = classify(m, tr, cfg)
    for c in contacts:
        onset = m["encounter_start_s"][c["obstacle"]]
        k_on = 0 if onset is None else round(onset / cfg.ts)
        c["avoidable_from_trigger"] = avoidable_from(tr, cfg, c["drone"], k_on, c["crash_step"] + 20, wind)
        c["obstacle_motion"] = info["motion"][c["obstacle"]]
        c["cause"] = _cause(c, info, cfg)
    return contacts


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return None


def _cause(c: dict, info: dict, cfg: swarm_env.ScenarioConfig) -> str:
    """A first classification from the circumstances (read the trace to confirm)."""
    causes = []
    if len(c["obstacles_in_zone"]) >= 2:
        causes.append("convergence (several obstacles in the zone)")
    if c["warning_s"] is not None and c["warning_s"] < 1.5:
        causes.append(f"late trigger ({c['warning_s']:.1f} s of warning)")
    if c["closing_speed_mps"] > 18:
        causes.append(f"fast closing ({c['closing_speed_mps']:.0f} m/s)")
    if c["estimate_error_m"] > 0.8:
        causes.append(f"estimate off by {c['estimate_error_m']:.1f} m (dropout/delay/manoeuvre)")
    return "; ".join(causes) or "other (see trace)"


def cmd_table(args: argparse.Namespace) -> int:
    lines = [
        "| scenario | policy | episodes | collision rate [95 % Wilson] | min distance, continuous (m) [95 % CI] | formation RMS (m) [95 % CI] | encounter time (s) | PSO runs per encounter |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in SCENARIOS:
        for policy in POLICIES:
            f = Path(args.out) / f"{scenario}_{policy}.json"
            if not f.exists():
                continue
            s = json.loads(f.read_text())
            w = s["collision_rate_wilson95"]
            d, rms = s["min_obstacle_distance_continuous_m"], s["formation_rms_m"]
            pe = s["per_encounter"]
            lines.append(
                f"| `{scenario}` | `{policy}` | {s['episodes']} | {s['collision_rate']:.3f} [{w[0]:.3f}, {w[1]:.3f}] "
                f"| {d['mean']:.2f} [{d['lo']:.2f}, {d['hi']:.2f}] | {rms['mean']:.2f} [{rms['lo']:.2f}, {rms['hi']:.2f}] "
                f"| {pe['encounter_time_s']['mean']:.2f} | {pe['pso_runs']['mean']:.1f} |"
            )
    print("\n".join(lines))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Colliding episodes, mean formation RMS and min distance of the adaptive expert
    (``adaptive_legacy()``, or the defaults with ``--on defaults``, plus ``--overrides``,
    JSON of ExpertConfig fields) on the tuning seeds, and the paper scenario."""
    from swarm_env.expert import ExpertConfig, evaluate_expert

    # On top of the legacy adaptive expert (each robustness field off; --on legacy, the
    # default, which the defaults' tuning used), or of the defaults (--on defaults).
    base = ExpertConfig.adaptive_legacy if args.on == "legacy" else ExpertConfig.adaptive
    cfg = base(**json.loads(args.overrides))
    out: dict[str, Any] = {"on": args.on, "overrides": json.loads(args.overrides)}
    seeds = list(range(args.seed, args.seed + args.episodes))
    for scenario in args.scenarios:
        rows = evaluate_expert(scenario, cfg, seeds)
        out[scenario] = {
            "collision_episodes": sum(1 for r in rows if r["collisions"] > 0),
            "drone_drone_episodes": sum(1 for r in rows if r["drone_collisions"] > 0),
            "colliding_seeds": [s for s, r in zip(seeds, rows, strict=True) if r["collisions"] > 0],
            "formation_rms_m": float(np.mean([r["formation_rms_m"] for r in rows])),
            "min_distance_continuous_m": float(np.mean([r["min_obstacle_distance_continuous_m"] for r in rows])),
        }
    m, _ = run_expert_episode("paper", cfg, seed=0)
    out["paper"] = {k: m[k] for k in ("collisions", "min_obstacle_distance_continuous_m", "formation_rms_m")}
    print(json.dumps(out), flush=True)
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("evaluate")
    e.add_argument("--episodes", type=int, default=1000)
    e.add_argument("--seed", type=int, default=EVAL_SEED_BASE)
    e.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    e.add_argument("--policies", nargs="+", default=list(POLICIES))
    e.set_defaults(func=cmd_evaluate)
    c = sub.add_parser("collisions")
    c.add_argument("--policy", default="pso-mpc")
    c.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    c.set_defaults(func=cmd_collisions)
    u = sub.add_parser("tune", help="the adaptive expert with overrides on the tuning seeds")
    u.add_argument("--overrides", default="{}", help='JSON of ExpertConfig fields, e.g. {"trigger_time_s": 2.5}')
    u.add_argument(
        "--on",
        choices=["legacy", "defaults"],
        default="legacy",
        help="the overrides go on top of adaptive_legacy() (as for the defaults' tuning) or of the defaults",
    )
    u.add_argument("--episodes", type=int, default=1000)
    u.add_argument("--seed", type=int, default=TUNE_SEED_BASE)
    u.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    u.set_defaults(func=cmd_tune)
    t = sub.add_parser("table")
    t.set_defaults(func=cmd_table)
    for sp in (e, c, t):
        sp.add_argument("--out", default=str(OUT), help="directory of the summaries, traces and analysis")
    args = p.parse_args()
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
