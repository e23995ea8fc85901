"""The offline avoidability check of ``scripts/hard_study.py`` (used by the expert studies and
``scripts/field_eval.py``): the single-drone LP ``avoidable_from`` on hand-built encounters whose
answer is known in closed form, the wind it subtracts (``_recover_wind``) and the continuous
distance of two linearly moving points (``_segment_distance``)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from _support import require

import swarm_env

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import hard_study

CFG = swarm_env.ScenarioConfig.random()
TS = CFG.ts
STEPS = 60


def _cruise_trace(obstacle: np.ndarray) -> dict[str, np.ndarray]:
    """Drone 0 flying its nominal slot (the cruise, no correction) past one obstacle whose
    positions per step are ``obstacle`` (STEPS + 1, 3)."""
    env = swarm_env.parallel_env(CFG)
    env.reset(seed=0)
    slot0 = np.asarray(env.core.drone_states()[2][0], dtype=float)
    v = np.asarray(CFG.swarm.cruise_velocity_mps, dtype=float)
    t = np.arange(STEPS + 1)[:, None] * TS
    drones = (slot0[None, :] + v[None, :] * t)[:, None, :]
    return {"drones": drones, "obstacles": obstacle[:, None, :]}


def _head_on(k_hit: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """A stationary obstacle on the drone's path, reached at step ``k_hit``."""
    tr0 = _cruise_trace(np.zeros((STEPS + 1, 3)))
    o = tr0["drones"][k_hit, 0]
    tr = _cruise_trace(np.repeat(o[None, :], STEPS + 1, axis=0))
    return tr, np.zeros((STEPS + 1, 3))


def test_avoidable_with_time_to_swerve():
    """2 s before the drone would hit the obstacle there is room to climb or swerve: the LP
    finds a plan, within the limits, that clears the obstacle continuously."""
    require("scipy")
    k_hit = 30
    tr, wind = _head_on(k_hit)
    plan = hard_study.avoidable_from(tr, CFG, 0, k_hit - 20, k_hit + 15, wind)
    assert plan is not None
    assert plan["plan_min_distance_m"] >= CFG.safety_radius_m
    assert plan["max_u_xy"] <= CFG.swarm.max_acc + 1e-6
    assert plan["max_u_z"] <= CFG.swarm.max_acc_z + 1e-6


def test_no_escape_found_is_not_a_proof():
    """1 s before the hit a full lateral swerve (5.88 m/s², inside the 16-gon) passes 2.9 m
    aside and never comes within r — the encounter is avoidable — but the LP keeps the obstacle
    behind one fixed plane over every step it is within 12 m of the recorded path (from 0.8 s
    before the hit), which no plan reaches in time: it reports no escape. "No escape found" is
    therefore not a proof of unavoidability (the module's docstring says so)."""
    require("scipy")
    k_hit = 30
    tr, wind = _head_on(k_hit)
    t = np.linspace(0.0, 2.0, 4001)
    a = CFG.swarm.max_acc * math.cos(math.pi / 16)
    swerve = np.stack([15.0 * (t - 1.0), 0.5 * a * t**2], axis=1)  # relative to the obstacle
    assert np.min(np.linalg.norm(swerve, axis=1)) > CFG.safety_radius_m
    assert hard_study.avoidable_from(tr, CFG, 0, k_hit - 10, k_hit + 15, wind) is None


def test_unavoidable_when_too_late():
    """0.4 s before the hit, any plan stays within ½·√(6² + 3²)·0.4² = 0.54 m of the free path,
    which passes through the obstacle's centre then: no escape exists, and the LP finds none."""
    require("scipy")
    k_hit = 30
    tr, wind = _head_on(k_hit)
    reach = 0.5 * math.hypot(CFG.swarm.max_acc, CFG.swarm.max_acc_z) * (4 * TS) ** 2
    assert reach < CFG.safety_radius_m  # the closed form's premise
    assert hard_study.avoidable_from(tr, CFG, 0, k_hit - 4, k_hit + 15, wind) is None


def test_a_distant_obstacle_needs_no_manoeuvre():
    require("scipy")
    tr0 = _cruise_trace(np.zeros((STEPS + 1, 3)))
    far = tr0["drones"][:, 0] + np.array([0.0, 40.0, 0.0])
    tr = _cruise_trace(far)
    plan = hard_study.avoidable_from(tr, CFG, 0, 0, 40, np.zeros((STEPS + 1, 3)))
    assert plan is not None
    assert plan["plan_min_distance_m"] >= CFG.safety_radius_m


def test_recover_wind_inverts_the_point_mass_model():
    """p(k+1) = p(k) + Ts·v(k), v(k+1) = v(k) + Ts·(u(k) + w(k)) for two drones with their own
    commands under one wind: the recovered wind is w."""
    rng = np.random.default_rng(3)
    t_n, n = 40, 2
    u = rng.normal(size=(t_n, n, 3))
    w = rng.normal(size=(t_n, 3))
    p = np.zeros((t_n, n, 3))
    v = rng.normal(size=(n, 3))
    for k in range(t_n - 1):
        p[k + 1] = p[k] + TS * v
        v = v + TS * (u[k] + w[k])
    tr = {"drones": p, "accel": u, "alive": np.ones((t_n, n), dtype=bool)}
    got = hard_study._recover_wind(tr, TS)
    np.testing.assert_allclose(got[: t_n - 2], w[: t_n - 2], atol=1e-9)


def test_segment_distance_against_sampling():
    rng = np.random.default_rng(5)
    for _ in range(200):
        a0, a1, b0, b1 = rng.normal(size=(4, 3)) * 5
        s = np.linspace(0.0, 1.0, 20001)[:, None]
        sampled = np.min(np.linalg.norm((a0 + s * (a1 - a0)) - (b0 + s * (b1 - b0)), axis=1))
        got = hard_study._segment_distance(a0, a1, b0, b1)
        assert got <= sampled + 1e-12
        assert got == pytest.approx(sampled, abs=1e-6)
