#!/usr/bin/env python3
"""Step responses of the quadrotor's flight controller, through the env itself: one drone at
hover, no obstacles or wind, a control step of one inner step (Ts = 5 ms, so the env samples
at the controller's 200 Hz), a constant action from t = 0 at each level. Writes the figure of
docs/quadrotor.md and prints rise time (10 → 90 %), overshoot and 5 % settling time.

Usage: python scripts/quadrotor_steps.py [--out docs/quadrotor_steps.png]"""

from __future__ import annotations

import argparse
import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import swarm_env
from swarm_env.config import DynamicsConfig, QuadrotorParams, ScenarioConfig, SwarmConfig

DT = 0.005
STEPS = 400


def _config(p: QuadrotorParams, level: str) -> ScenarioConfig:
    return ScenarioConfig(
        swarm=SwarmConfig(n_groups=1, drones_per_group=1, cruise_velocity_mps=(0.0, 0.0, 0.0)),
        obstacles=(),
        ts=DT,
        horizon=1,
        episode_steps=STEPS,
        dynamics=DynamicsConfig(model="quadrotor", action=level, quadrotor=dataclasses.replace(p, inner_rate_hz=200.0)),
    )


def _run(p: QuadrotorParams, level: str, action: np.ndarray) -> np.ndarray:
    """The global state after each step (the drone's block: position, velocity − v_c, alive;
    at the end R's first two columns, ω / 10, η / η_max)."""
    env = swarm_env.parallel_env(_config(p, level))
    env.reset(seed=0)
    out = []
    while env.agents:
        env.step({"drone_0": action.astype(np.float32)})
        out.append(env.state().astype(np.float64))
    return np.array(out)


def _response(y: np.ndarray, target: float) -> tuple[float, float, float]:
    t10 = np.argmax(y >= 0.1 * target) * DT
    t90 = np.argmax(y >= 0.9 * target) * DT
    out = np.nonzero(np.abs(y - target) > 0.05 * abs(target))[0]
    settle = (out[-1] + 1) * DT if len(out) else 0.0
    return t90 - t10, (y.max() - target) / target, settle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/quadrotor_steps.png")
    args = ap.parse_args()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), constrained_layout=True)
    t = np.arange(1, STEPS + 1) * DT
    for name in ("px4_sih_quadx", "crazyflie"):
        p = QuadrotorParams.preset(name)
        cfg = _config(p, "acceleration")
        # Acceleration level: a_x = 0.5 → 3 m/s²; the net acceleration dv_x/dt.
        s = _run(p, "acceleration", np.array([0.5, 0.0, 0.0]))
        vx = s[:, 3] * 20.0
        ax = np.diff(np.r_[0.0, vx]) / DT
        target = 0.5 * cfg.swarm.max_acc
        axes[0].plot(t, ax, label=name)
        print(
            f"{name} acceleration {target} m/s²: rise %.3f s, overshoot %.1f %%, settling %.3f s"
            % _fmt(_response(ax, target))
        )
        # Attitude level: roll 0.2 rad at the weight's thrust.
        tilt = np.deg2rad(p.max_tilt_deg)
        hover = 2.0 * p.mass_kg * p.gravity_mps2 / (4 * p.thrust_coefficient * p.rotor_speed_limits_radps[1] ** 2) - 1.0
        s = _run(p, "attitude_thrust", np.array([0.2 / tilt, 0.0, 0.0, hover]))
        b1, b2 = s[:, -13:-10], s[:, -10:-7]
        b3z = b1[:, 0] * b2[:, 1] - b1[:, 1] * b2[:, 0]
        roll = np.arctan2(b2[:, 2], b3z)
        axes[1].plot(t, roll, label=name)
        print(f"{name} roll 0.2 rad: rise %.3f s, overshoot %.1f %%, settling %.3f s" % _fmt(_response(roll, 0.2)))
        # Body-rate level: 1 rad/s about x.
        s = _run(p, "body_rates_thrust", np.array([1.0 / p.max_body_rate_radps[0], 0.0, 0.0, hover]))
        rate = s[:, -7] * 10.0
        axes[2].plot(t, rate, label=name)
        print(f"{name} roll rate 1 rad/s: rise %.3f s, overshoot %.1f %%, settling %.3f s" % _fmt(_response(rate, 1.0)))
    for a, title, unit, target in zip(
        axes,
        ("acceleration a_x = 3 m/s²", "attitude: roll 0.2 rad", "body rate: roll rate 1 rad/s"),
        ("m/s²", "rad", "rad/s"),
        (3.0, 0.2, 1.0),
    ):
        a.axhline(target, color="0.6", lw=0.8, ls="--")
        a.set(title=title, xlabel="t (s)", ylabel=unit)
        a.grid(alpha=0.3)
    axes[0].legend()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


def _fmt(r: tuple[float, float, float]) -> tuple[float, float, float]:
    return r[0], 100 * r[1], r[2]


if __name__ == "__main__":
    main()
