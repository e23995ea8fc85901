"""The quadrotor: its rigid-body dynamics against two references on the same rotor-speed sequences,
the same fixed-step RK4 and the same step: an implementation written here from the equations
(numpy, rotor moments as r_i × f_i rather than the core's mixer formulas), and RotorPy's
``Multirotor`` state derivative (``rotorpy`` on PyPI), driven by an RK4 of this file's own; and
the env on the ``quadrotor`` preset: spaces, presets, determinism, pickling, bad input."""

from __future__ import annotations

import dataclasses
import json
import math
import pickle

import numpy as np
import pytest
from _support import require

import swarm_env
from swarm_env import _core
from swarm_env.config import DynamicsConfig, QuadrotorParams, ScenarioConfig, make_config

DT = 1.0 / 200.0
STEPS = 400  # 2 s


def _rotor_layout(p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Rotor hub positions (body frame, m) and reaction-torque signs of the X layout."""
    d = p.arm_length_m / math.sqrt(2.0)
    pos = np.array([[d, d, 0.0], [d, -d, 0.0], [-d, -d, 0.0], [-d, d, 0.0]])
    return pos, np.array([1.0, -1.0, 1.0, -1.0])


def _quat_to_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _numpy_derivative(p: QuadrotorParams, s: np.ndarray, cmd: np.ndarray) -> np.ndarray:
    """ẋ for s = (p, v, q = (w, x, y, z), ω, η), written from the rigid-body equations."""
    rotors, signs = _rotor_layout(p)
    v, q, w, eta = s[3:6], s[6:10], s[10:13], s[13:17]
    r = _quat_to_rot(q)
    f = p.thrust_coefficient * eta**2
    thrust_b = np.array([0.0, 0.0, f.sum()])
    vb = r.T @ v
    drag_b = -(np.array(p.drag_linear) + np.linalg.norm(vb) * np.array(p.drag_quadratic)) * vb
    acc = r @ (thrust_b + drag_b) / p.mass_kg - np.array([0.0, 0.0, p.gravity_mps2])
    tau = sum(np.cross(rotors[i], [0.0, 0.0, f[i]]) for i in range(4))
    tau = tau + np.array([0.0, 0.0, p.torque_coefficient * (signs * eta**2).sum()])
    j = np.diag(p.inertia_kgm2)
    w_dot = np.linalg.solve(j, tau - np.cross(w, j @ w))
    qw, qx, qy, qz = q
    omega_mat = np.array(
        [[0, -w[0], -w[1], -w[2]], [w[0], 0, w[2], -w[1]], [w[1], -w[2], 0, w[0]], [w[2], w[1], -w[0], 0]]
    )
    q_dot = 0.5 * omega_mat @ np.array([qw, qx, qy, qz])
    eta_dot = (cmd - eta) / p.motor_time_constant_s
    return np.concatenate([v, acc, q_dot, w_dot, eta_dot])


def _rk4(deriv, s: np.ndarray, cmd: np.ndarray, h: float) -> np.ndarray:
    k1 = deriv(s, cmd)
    k2 = deriv(s + 0.5 * h * k1, cmd)
    k3 = deriv(s + 0.5 * h * k2, cmd)
    k4 = deriv(s + h * k3, cmd)
    out = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    out[6:10] /= np.linalg.norm(out[6:10])
    return out


def _sequence(p: QuadrotorParams, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A start state (tilted, spinning, moving) and a rotor-speed command sequence that rolls,
    pitches and yaws the drone about hover."""
    rng = np.random.default_rng(seed)
    hover = math.sqrt(p.mass_kg * p.gravity_mps2 / (4 * p.thrust_coefficient))
    q = np.array([1.0, 0.05, -0.03, 0.2])
    s0 = np.concatenate([[1.0, -2.0, 10.0], [3.0, 1.0, -0.5], q / np.linalg.norm(q), [0.3, -0.2, 0.5], [hover] * 4])
    t = np.arange(STEPS) * DT
    wiggle = np.stack([np.sin(2 * np.pi * (0.7 + i) * t + rng.uniform(0, 6)) for i in range(4)], axis=1)
    lo, hi = p.rotor_speed_limits_radps
    cmds = np.clip(hover * (1.0 + 0.08 * wiggle), lo, hi)
    return s0, cmds


PRESETS = ["px4_sih_quadx", "crazyflie"]


def _params(name: str, drag: bool) -> QuadrotorParams:
    p = QuadrotorParams.from_core(json.loads(_core.quadrotor_preset_json(name)))
    if not drag:
        p = dataclasses.replace(p, drag_linear=(0.0, 0.0, 0.0), drag_quadratic=(0.0, 0.0, 0.0))
    return p


def _core_rollout(p: QuadrotorParams, s0: np.ndarray, cmds: np.ndarray) -> np.ndarray:
    return np.asarray(_core.quadrotor_rollout(json.dumps(p.to_core()), DT, s0, cmds))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("drag", [False, True])
def test_matches_numpy_reference(name: str, drag: bool) -> None:
    p = _params(name, drag)
    s0, cmds = _sequence(p, 0)
    ours = _core_rollout(p, s0, cmds)
    s = s0.copy()
    ref = [s]
    for c in cmds:
        s = _rk4(lambda x, u: _numpy_derivative(p, x, u), s, c, DT)
        ref.append(s)
    ref_arr = np.array(ref)
    assert ours.shape == ref_arr.shape == (STEPS + 1, 17)
    pos_err = np.abs(ours[:, 0:3] - ref_arr[:, 0:3]).max()
    assert pos_err <= 1e-6, pos_err
    assert np.abs(ours[:, 6:10] - ref_arr[:, 6:10]).max() <= 1e-8
    # The sequence really moves the drone: attitude and yaw rate change by a clear margin.
    assert np.abs(ours[-1, 10:13] - s0[10:13]).max() > 0.1


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("drag", [False, True])
def test_matches_rotorpy(name: str, drag: bool) -> None:
    rotorpy = require("rotorpy.vehicles.multirotor")
    p = _params(name, drag)
    rotors, signs = _rotor_layout(p)
    params = {
        "mass": p.mass_kg,
        "Ixx": p.inertia_kgm2[0],
        "Iyy": p.inertia_kgm2[1],
        "Izz": p.inertia_kgm2[2],
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": rotors[i] for i in range(4)},
        "rotor_directions": signs,
        "rI": np.zeros(3),
        "c_Dx": p.drag_quadratic[0],
        "c_Dy": p.drag_quadratic[1],
        "c_Dz": p.drag_quadratic[2],
        "k_eta": p.thrust_coefficient,
        "k_m": p.torque_coefficient,
        "k_d": 0.0,
        "k_z": 0.0,
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": p.motor_time_constant_s,
        "rotor_speed_min": p.rotor_speed_limits_radps[0],
        "rotor_speed_max": p.rotor_speed_limits_radps[1],
        "motor_noise_std": 0.0,
        "k_w": 1.0,
        "k_v": 10.0,
        "kp_att": 1.0,
        "kd_att": 1.0,
    }
    assert p.drag_linear == (0.0, 0.0, 0.0), "RotorPy's frame drag is quadratic only"
    vehicle = rotorpy.Multirotor(params, aero=drag)
    vehicle.g = p.gravity_mps2
    vehicle.weight = np.array([0.0, 0.0, -p.mass_kg * p.gravity_mps2])

    def deriv(s: np.ndarray, u: np.ndarray) -> np.ndarray:
        # RotorPy's state: x, v, q = (x, y, z, w), ω, wind, η.
        rp = np.concatenate([s[0:6], s[7:10], s[6:7], s[10:13], np.zeros(3), s[13:17]])
        d = vehicle._s_dot_fn(0.0, rp, u)
        return np.concatenate([d[0:6], d[9:10], d[6:9], d[10:13], d[16:20]])

    s0, cmds = _sequence(p, 1)
    ours = _core_rollout(p, s0, cmds)
    s = s0.copy()
    ref = [s]
    for c in cmds:
        s = _rk4(deriv, s, c, DT)
        ref.append(s)
    pos_err = np.abs(ours[:, 0:3] - np.array(ref)[:, 0:3]).max()
    assert pos_err <= 1e-6, pos_err


LEVELS = ("acceleration", "attitude_thrust", "body_rates_thrust", "motor_speeds")


def _config(level: str) -> ScenarioConfig:
    return make_config("quadrotor", dynamics=DynamicsConfig(model="quadrotor", action=level))


def test_the_preset_and_its_ids() -> None:
    cfg = make_config("quadrotor")
    assert (
        cfg == ScenarioConfig.quadrotor() == ScenarioConfig.from_core(json.loads(_core.preset_config_json("quadrotor")))
    )
    assert cfg.dynamics.model == "quadrotor" and cfg.dynamics.quadrotor == QuadrotorParams.px4_sih_quadx()
    assert dataclasses.replace(cfg, dynamics=DynamicsConfig()) == make_config("random")
    for name in PRESETS:
        p = QuadrotorParams.preset(name)
        assert QuadrotorParams.from_core(p.to_core()) == p
    env = swarm_env.parallel_env("quadrotor")
    base = make_config("random")
    assert env.observation_space("drone_0").shape == (
        swarm_env.parallel_env("random").observation_space("drone_0").shape[0] + 9,
    )
    assert env.state_space.shape == (20 * base.n_drones + 13 * 3 + 1,)
    import gymnasium as gym

    genv = gym.make("swarm_env/SwarmQuadrotor-v0")
    assert genv.unwrapped.config == cfg
    assert genv.action_space.shape == (3 * cfg.n_drones,)


@pytest.mark.parametrize("level", LEVELS)
def test_spaces_per_action_level(level: str) -> None:
    env = swarm_env.parallel_env(_config(level))
    a_dim = 3 if level == "acceleration" else 4
    assert env.action_space("drone_0").shape == (a_dim,)
    obs, _ = env.reset(seed=0)
    assert obs["drone_0"].shape == env.observation_space("drone_0").shape
    # The attitude block at the end: unit columns of R, level-ish start (body z up).
    o = obs["drone_0"]
    b1, b2 = o[-9:-6], o[-6:-3]
    assert abs(np.linalg.norm(b1) - 1) < 1e-6 and abs(np.linalg.norm(b2) - 1) < 1e-6 and abs(b1 @ b2) < 1e-6
    with pytest.raises(ValueError, match=rf"shape \({a_dim},\)"):
        env.step({a: np.zeros(a_dim + 1, np.float32) for a in env.agents})


@pytest.mark.parametrize("level", LEVELS)
def test_full_episodes_are_deterministic_and_pickle_mid_episode(level: str) -> None:
    def run(env, steps, rng):
        out = []
        for _ in range(steps):
            if not env.agents:
                break
            acts = {a: rng.uniform(-0.3, 0.3, env.action_space(a).shape).astype(np.float32) for a in env.agents}
            out.append(env.step(acts)[0])
        return out

    env = swarm_env.parallel_env(_config(level))
    env.reset(seed=7)
    run(env, 10, np.random.default_rng(1))
    clone = pickle.loads(pickle.dumps(env))
    a = run(env, 40, np.random.default_rng(2))
    b = run(clone, 40, np.random.default_rng(2))
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)


def test_the_point_mass_takes_accelerations_only_and_bad_parameters_name_their_field() -> None:
    with pytest.raises(ValueError, match=r"dynamics\.action"):
        make_config("random", dynamics=DynamicsConfig(action="motor_speeds"))
    with pytest.raises(ValueError, match=r"dynamics\.model"):
        DynamicsConfig(model="helicopter")
    with pytest.raises(ValueError, match=r"dynamics\.action"):
        DynamicsConfig(action="thrust")
    bad = {
        "mass_kg": -1.0,
        "inner_rate_hz": 50.0,
        "max_tilt_deg": 95.0,
        "rotor_speed_limits_radps": (0.0, 500.0),
        "motor_time_constant_s": 0.0,
    }
    for name, value in bad.items():
        q = dataclasses.replace(QuadrotorParams(), **{name: value})
        with pytest.raises(ValueError, match=rf"dynamics\.quadrotor\.{name}"):
            make_config("quadrotor", dynamics=DynamicsConfig(model="quadrotor", quadrotor=q))
    with pytest.raises(ValueError, match=r"dynamics\.quadrotor\.mass_kg"):
        QuadrotorParams(mass_kg=float("nan"))
    with pytest.raises(TypeError, match=r"dynamics\.quadrotor"):
        DynamicsConfig(model="quadrotor", quadrotor="px4")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="quadrotor preset"):
        QuadrotorParams.preset("mavic")
    env = swarm_env.parallel_env(_config("motor_speeds"))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step({a: np.full(4, np.nan, np.float32) for a in env.agents})


def test_the_expert_and_the_shield_need_acceleration_actions() -> None:
    from swarm_env.expert import PsoMpcExpert
    from swarm_env.shield import SafetyShield

    env = swarm_env.parallel_env(_config("body_rates_thrust"))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"dynamics\.action"):
        PsoMpcExpert(env)
    with pytest.raises(ValueError, match="acceleration"):
        SafetyShield().wrap(env)


def test_the_expert_flies_the_quadrotor_preset() -> None:
    from swarm_env.evaluate import evaluate

    rows = evaluate("pso-mpc", "quadrotor", episodes=3, seed=2_100_000, progress=False)
    assert [r["collisions"] for r in rows] == [0, 0, 0]
    assert all(r["survivors"] == 12 for r in rows)


def test_rollout_rejects_bad_input() -> None:
    p = json.dumps(QuadrotorParams().to_core())
    s0 = np.r_[0, 0, 10, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 700, 700, 700, 700].astype(float)
    with pytest.raises(ValueError, match="17 finite"):
        _core.quadrotor_rollout(p, DT, s0[:5], np.zeros((2, 4)))
    with pytest.raises(ValueError, match="unit"):
        _core.quadrotor_rollout(p, DT, np.r_[s0[:6], 2.0, s0[7:]], np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"\(K, 4\)"):
        _core.quadrotor_rollout(p, DT, s0, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="dt"):
        _core.quadrotor_rollout(p, -1.0, s0, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="mass_kg"):
        _core.quadrotor_rollout(json.dumps({**QuadrotorParams().to_core(), "mass_kg": 0.0}), DT, s0, np.zeros((2, 4)))
