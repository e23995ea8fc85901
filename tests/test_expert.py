"""The PSO-MPC expert from Python: policy ≡ closed loop, safety, ablations, bad configs."""

import dataclasses
import json

import numpy as np
import pytest

import swarm_env
from swarm_env import ObstacleSpec, ScenarioConfig
from swarm_env.expert import (
    EXPERT_POLICIES,
    ExpertConfig,
    PsoConfig,
    PsoMpcExpert,
    evaluate_expert,
    run_expert_episode,
)

TIMING = {
    "control_step_us_median",
    "control_step_us_p95",
    "pso_us_median",
    "pso_us_p95",
    "mpc_solve_us_median",
    "mpc_solve_us_p95",
    "step_split_us_median",
    "step_split_us_p95",
}


def strip(m):
    return {k: v for k, v in m.items() if k not in TIMING}


@pytest.mark.parametrize("policy", ["pso-mpc", "pso-mpc-paper", "no-prediction"])
@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_policy_form_reproduces_the_closed_loop(policy, scenario):
    closed, trace = run_expert_episode(scenario, policy, seed=5, record=True)
    env = swarm_env.parallel_env(scenario)
    env.reset(seed=5)
    expert = PsoMpcExpert(env, policy)
    k = 0
    while env.agents:
        pos, _, _ = env.core.drone_states()
        np.testing.assert_array_equal(pos, trace["drones"][k])
        actions = expert.act()
        assert set(actions) == set(env.agents)
        for a in actions.values():
            assert a.dtype == np.float32 and a.shape == (3,) and env.action_space("drone_0").contains(a)
        _, _, _, _, infos = env.step(actions)
        k += 1
    assert strip(env.metrics()) == strip(closed)
    final = next(iter(infos.values()))["metrics"]
    assert final["pso_runs"] == closed["pso_runs"]


def test_paper_scenario_no_collision_and_back_in_formation():
    for policy in ("pso-mpc-paper", "pso-mpc"):
        m, _ = run_expert_episode("paper", policy, seed=0)
        assert m["collisions"] == 0, (policy, m)
        assert m["final_formation_rms_m"] < 0.5, (policy, m)
        assert m["min_obstacle_distance_continuous_m"] > 1.0
        assert m["pso_runs"] > 0 and m["mpc_fallbacks"] == 0


def perturbed_crossings(n, seed=2026):
    """The paper crossing with obstacle start offsets ±5 m (x, y) and speeds ±20 %."""
    rng = np.random.default_rng(seed)
    base = ScenarioConfig.paper()
    out = []
    for _ in range(n):
        obs = []
        for o in base.obstacles:
            p = np.array(o.position_m) + np.r_[rng.uniform(-5, 5, 2), 0.0]
            v = np.array(o.velocity_mps) * rng.uniform(0.8, 1.2)
            obs.append(ObstacleSpec(tuple(p), tuple(v)))
        out.append(dataclasses.replace(base, obstacles=tuple(obs)))
    return out


def test_adaptive_variant_survives_perturbed_crossings_where_the_paper_collides():
    configs = perturbed_crossings(20)
    rates = {}
    for policy in ("pso-mpc-paper", "pso-mpc"):
        hits = 0
        for i, cfg in enumerate(configs):
            (m,) = evaluate_expert(cfg, policy, [i])
            hits += m["collisions"] > 0
        rates[policy] = hits / len(configs)
    print(
        f"\ncollision rate over 20 perturbed crossings: paper {rates['pso-mpc-paper']:.2f}, adaptive {rates['pso-mpc']:.2f}"
    )
    assert rates["pso-mpc"] == 0.0
    assert rates["pso-mpc-paper"] > 0.2


def test_expert_drives_the_gym_and_aec_envs():
    import gymnasium as gym

    genv = gym.make("swarm_env/Swarm-v0")
    genv.reset(seed=0)
    expert = PsoMpcExpert(genv, "pso-mpc")
    while True:
        _, _, term, trunc, info = genv.step(expert.act_array().reshape(-1))
        if term or trunc:
            break
    assert not term and info["metrics"]["collisions"] == 0

    aec = swarm_env.env("paper")
    aec.reset(seed=0)
    expert = PsoMpcExpert(aec, "pso-mpc-paper")
    actions = expert.act()
    assert len(actions) == 12


def test_forced_solver_failure_applies_zero_and_counts():
    env = swarm_env.parallel_env("paper", obstacles=())
    env.reset(seed=0)
    expert = PsoMpcExpert(env, "pso-mpc")
    expert._expert._force_mpc_failure(True)
    acts = expert.act()
    assert all(np.array_equal(a, np.zeros(3, np.float32)) for a in acts.values())
    env.step(acts)
    assert env.metrics()["mpc_fallbacks"] == 12


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: ExpertConfig(d_min_m=0.0), "expert.d_min_m"),
        (lambda: ExpertConfig(penalty_weight=float("nan")), "expert.penalty_weight"),
        (lambda: ExpertConfig(prediction_steps=0), "expert.prediction_steps"),
        (lambda: ExpertConfig(pso=PsoConfig(particles=0)), "expert.pso.particles"),
        (lambda: ExpertConfig(pso=PsoConfig(iterations=-1)), "expert.pso.iterations"),
        (lambda: ExpertConfig(q_pos=-1.0), "expert.q_pos"),
        (lambda: ExpertConfig(variant="clever"), "expert.variant"),
        (lambda: ExpertConfig(ablation="no_brain"), "expert.ablation"),
        (lambda: ExpertConfig(mpc_solver="osqp"), "expert.mpc_solver"),
        (lambda: ExpertConfig(trigger_time_s=-1.0), "expert.trigger_time_s"),
        (lambda: ExpertConfig(trigger_conflict_distance_m=0.0), "expert.trigger_conflict_distance_m"),
        (lambda: ExpertConfig(uncertainty_margin_sigmas=float("inf")), "expert.uncertainty_margin_sigmas"),
        (lambda: ExpertConfig(compensate_sensor_delay=1), "expert.compensate_sensor_delay"),
        (lambda: ExpertConfig(release_when_clear="no"), "expert.release_when_clear"),
        (lambda: ExpertConfig(replan_interval_steps=-3), "expert.replan_interval_steps"),
        (lambda: ExpertConfig(manoeuvre_margin_gain=20.0), "expert.manoeuvre_margin_gain"),
        (lambda: ExpertConfig(manoeuvre_margin_max_m=0.0), "expert.manoeuvre_margin_max_m"),
        (lambda: ExpertConfig(pso_decomposition="clusters"), "expert.pso_decomposition"),
        (lambda: ExpertConfig(quadrotor_shield="on"), "expert.quadrotor_shield"),
        (
            lambda: ExpertConfig(quadrotor_shield={"horizon_steps": 1}),
            "expert.quadrotor_shield: invalid configuration field `shield.horizon_steps`",
        ),
        (
            lambda: ExpertConfig(quadrotor_shield={"actuator_lag_s": -0.1}),
            "expert.quadrotor_shield: invalid configuration field `shield.actuator_lag_s`",
        ),
        (lambda: ExpertConfig(quadrotor_shield={"bogus": 1}), "expert.quadrotor_shield: ShieldConfig"),
        (lambda: swarm_env.expert.expert_config("telepathy"), "policy"),
    ],
)
def test_bad_expert_configs(make, field):
    with pytest.raises((ValueError, TypeError), match=field.replace(".", r"\.")):
        make()


def test_expert_rejects_a_non_swarm_env():
    with pytest.raises(TypeError, match="swarm_env"):
        PsoMpcExpert(object())


def test_expert_defaults_match_rust():
    from swarm_env import _core

    presets = (
        ("paper", ExpertConfig.paper()),
        ("adaptive", ExpertConfig.adaptive()),
        ("adaptive_legacy", ExpertConfig.adaptive_legacy()),  # ISSUE8_OFF mirrors the Rust one
    )
    for name, cfg in presets:
        assert json.loads(cfg.to_json()) == json.loads(_core.expert_preset_json(name))


def test_the_quadrotor_shield_is_a_shield_config_and_only_the_adaptive_variant_has_one():
    from swarm_env.shield import ShieldConfig

    assert ExpertConfig.paper().quadrotor_shield is None
    assert ExpertConfig.adaptive_legacy().quadrotor_shield is None
    sh = ExpertConfig().quadrotor_shield
    assert isinstance(sh, ShieldConfig) and sh.actuator_lag_s > 0
    # A dict is taken as ShieldConfig fields; None switches the stage off.
    cfg = ExpertConfig(quadrotor_shield={"horizon_steps": 12, "actuator_lag_s": 0.1})
    assert cfg.quadrotor_shield == ShieldConfig(horizon_steps=12, actuator_lag_s=0.1)
    assert json.loads(ExpertConfig(quadrotor_shield=None).to_json())["quadrotor_shield"] is None
    # Nothing changes on the point mass (the quadrotor's case is in the Rust tests,
    # rust/swarm-core/tests/expert_quadrotor.rs).
    _, tr_on = run_expert_episode("random", "pso-mpc", seed=3, record=True)
    _, tr_off = run_expert_episode("random", ExpertConfig(quadrotor_shield=None), seed=3, record=True)
    np.testing.assert_array_equal(tr_on["drones"], tr_off["drones"])
    np.testing.assert_array_equal(tr_on["accel"], tr_off["accel"])


def test_adaptive_legacy_is_the_expert_before_issue_8():
    """Every issue-8 field at its off value: the same episode as the Rust legacy preset, and
    the new defaults fly the paper scenario with the issue's targets (0 collisions, ≥ 1.5 m
    continuous, formation RMS ≤ 1.6 m)."""
    legacy = ExpertConfig.adaptive_legacy()
    assert legacy.trigger_time_s == 0 and not legacy.compensate_sensor_delay and legacy.replan_interval_steps == 0
    m_old, _ = run_expert_episode("paper", legacy, seed=0)
    m_new, _ = run_expert_episode("paper", "pso-mpc", seed=0)
    assert m_old["formation_rms_m"] > 2.0  # the ≈ 6 m excursion of issue 8 item 5
    assert m_new["collisions"] == 0
    assert m_new["min_obstacle_distance_continuous_m"] >= 1.5
    assert m_new["formation_rms_m"] <= 1.6


def test_every_named_policy_runs():
    for policy in EXPERT_POLICIES:
        m, _ = run_expert_episode("paper", policy, seed=1)
        assert m["steps"] > 0
    assert swarm_env.expert.expert_config("pso-mpc-legacy") == ExpertConfig.adaptive_legacy()
    assert swarm_env.expert.expert_config("pso-mpc-legacy") != ExpertConfig()


def test_both_mpc_backends_fly_the_paper_scenario_alike():
    """The fast backend (default) and the Clarabel reference solve the same QP: on the paper
    scenario both avoid without fallbacks, the closest approaches agree to 1 cm and the fast
    backend's control step is far below Clarabel's."""
    assert ExpertConfig().mpc_solver == "fast"
    res = {}
    for solver in ("fast", "clarabel"):
        cfg = swarm_env.expert.expert_config("pso-mpc", mpc_solver=solver)
        assert json.loads(cfg.to_json())["mpc_solver"] == solver
        m, _ = run_expert_episode("paper", cfg, seed=0)
        assert m["collisions"] == 0 and m["mpc_fallbacks"] == 0
        res[solver] = m
    f, c = res["fast"], res["clarabel"]
    assert abs(f["min_obstacle_distance_continuous_m"] - c["min_obstacle_distance_continuous_m"]) < 0.01
    assert f["mpc_solve_us_median"] < c["mpc_solve_us_median"]


def test_bench_mpc_backends_reports_both_and_validates():
    from swarm_env import _core
    from swarm_env.config import ScenarioConfig

    sc = ScenarioConfig.paper().to_json()
    ex = ExpertConfig(mpc_solver="clarabel").to_json()
    rows = json.loads(_core.bench_mpc_backends(sc, ex, [0], 1))
    assert [r["backend"] for r in rows] == ["fast", "clarabel"]
    assert rows[0]["solves"] == rows[1]["solves"] == 12 * 160
    assert rows[0]["failed"] == rows[1]["failed"] == 0
    assert 0.5 < rows[0]["unconstrained_share"] < 1.0 and rows[1]["unconstrained_share"] == 0.0
    with pytest.raises(ValueError, match="repeats"):
        _core.bench_mpc_backends(sc, ex, [0], 0)
    with pytest.raises(ValueError, match="seeds"):
        _core.bench_mpc_backends(sc, ex, [], 1)
    with pytest.raises(ValueError, match="cvx"):
        _core.bench_mpc_backends(sc, ex.replace('"clarabel"', '"cvx"'), [0], 1)
