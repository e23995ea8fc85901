"""The observation layout, the reward formula, the dynamics and the ``state()`` layout, each
checked by value against an independent numpy computation from the env's public read-outs
(``core.drone_states()``, ``core.obstacle_states()``, the config). These tests fail if a
feature moves, changes scale or sign, or a reward term is dropped or mis-weighted."""

import dataclasses

import numpy as np
import pytest

import swarm_env
from swarm_env import ScenarioConfig, SwarmConfig


def clip(x):
    return np.clip(x, -1.0, 1.0)


# The most obstacles visible to one drone in any expected_obs call (checked by the
# large-nearest case: more than its slots, so the selection is exercised).
CROWDING = {"most_visible": 0}


def expected_obs(cfg, core, alive, k):
    pos, vel, slots = core.drone_states()
    _, est, est_vel, pred = core.obstacle_states()
    n, g, m = cfg.n_drones, cfg.swarm.n_groups, cfg.swarm.drones_per_group
    kk, o_max, rng = cfg.observation.k_neighbors, cfg.observation.max_obstacles, cfg.observation.obstacle_range_m
    vc = np.array(cfg.swarm.cruise_velocity_mps)
    ob = cfg.observation
    width = g if ob.subgroup_feature == "one_hot" else 2
    out = np.zeros((n, 7 + width + 7 * kk + 10 * o_max))
    cols = min(cfg.swarm.columns, g)
    rows = -(-g // cfg.swarm.columns)
    for i in range(n):
        row = out[i]
        row[0:3] = clip((pos[i] - slots[i]) / 10)
        row[3:6] = clip((vel[i] - vc) / 10)
        row[6] = k / cfg.episode_steps
        if ob.subgroup_feature == "one_hot":
            row[7 + i // m] = 1
        else:
            r, c = divmod(i // m, cfg.swarm.columns)
            row[7] = 2 * r / (rows - 1) - 1 if rows > 1 else 0.0
            row[8] = 2 * c / (cols - 1) - 1 if cols > 1 else 0.0
        at = 7 + width
        others = [j for j in range(n) if j != i and alive[j]]
        others.sort(key=lambda j: (float(np.sum((pos[j] - pos[i]) ** 2)), j))
        for a, j in enumerate(others[:kk]):
            b = at + 7 * a
            row[b : b + 3] = clip((pos[j] - pos[i]) / 20)
            row[b + 3 : b + 6] = clip((vel[j] - vel[i]) / 10)
            row[b + 6] = 1
        at += 7 * kk
        # Slot per obstacle: its own (scenario order) or its rank among the visible ones by
        # (dx·dx + dy·dy, index) (nearest).
        rels = [est[o] - pos[i] for o in range(len(est))]
        visible = [o for o in range(len(est)) if not np.hypot(rels[o][0], rels[o][1]) >= rng]
        CROWDING["most_visible"] = max(CROWDING["most_visible"], len(visible))
        if ob.obstacle_slots == "nearest":
            visible.sort(key=lambda o: (float(rels[o][0] * rels[o][0] + rels[o][1] * rels[o][1]), o))
            placed = list(enumerate(visible[:o_max]))
        else:
            placed = [(o, o) for o in visible]
        for s, o in placed:
            rel = rels[o]
            b = at + 10 * s
            row[b : b + 3] = clip(rel / rng)
            row[b + 3 : b + 6] = clip(est_vel[o] / 20)
            row[b + 6 : b + 9] = clip((pred[o] - pos[i]) / rng)
            row[b + 9] = 1
    return out


def expected_rewards(cfg, pos, slots, obstacles, acting, actions, terminated):
    rw = cfg.reward
    r = np.zeros(cfg.n_drones)
    terms = {"proximity": 0.0, "separation": 0.0}
    for i in np.flatnonzero(acting):
        d_obs = np.linalg.norm(obstacles - pos[i], axis=1)
        prox = np.sum(np.maximum(0.0, cfg.safety_radius_m + rw.obstacle_margin_m - d_obs) ** 2)
        others = [j for j in np.flatnonzero(acting) if j != i]
        d_ij = np.linalg.norm(pos[others] - pos[i], axis=1)
        sep = np.sum(np.maximum(0.0, rw.separation_distance_m - d_ij) ** 2)
        a = np.clip(actions[i].astype(np.float64), -1, 1)
        r[i] = (
            -rw.formation * np.linalg.norm(pos[i] - slots[i])
            - rw.proximity * prox
            - rw.separation * sep
            - rw.effort * float(a @ a)
            - rw.collision * terminated[i]
        )
        terms["proximity"] += prox
        terms["separation"] += sep
    return r, terms


def saturate(u, max_acc, max_acc_z):
    n = np.hypot(u[0], u[1])
    if n > max_acc:
        u = u.copy()
        u[:2] *= max_acc / n
    return np.array([u[0], u[1], np.clip(u[2], -max_acc_z, max_acc_z)])


# Slots 1.41 m apart (slot spacing 1 m): the separation penalty is active from the start;
# the paper's obstacles reach the front subgroup, so proximity and crashes happen too.
CLOSE = ScenarioConfig(swarm=SwarmConfig(slot_spacing_m=1.0), episode_steps=60)


# The large family's observation options on a close 3 × 3 grid of diamonds crossed by many
# obstacles (more than its 2 slots), visible within 30 m.
GRID = ScenarioConfig.large(9)
GRID = dataclasses.replace(
    GRID,
    swarm=dataclasses.replace(GRID.swarm, slot_spacing_m=1.0),
    obstacles=dataclasses.replace(GRID.obstacles, count=(6, 9), crossing_time_s=(0.5, 3.0)),
    observation=dataclasses.replace(GRID.observation, max_obstacles=2, obstacle_range_m=30.0),
    episode_steps=60,
)


@pytest.mark.parametrize(
    "cfg", [CLOSE, ScenarioConfig.random(), GRID], ids=["close-formation", "random", "large-nearest"]
)
def test_observations_rewards_and_dynamics_match_an_independent_computation(cfg):
    env = swarm_env.parallel_env(cfg)
    obs, _ = env.reset(seed=4)
    CROWDING["most_visible"] = 0
    core = env.core
    n = cfg.n_drones
    alive = np.ones(n, bool)
    got = np.stack([obs[a] for a in env.possible_agents])
    np.testing.assert_allclose(got, expected_obs(cfg, core, alive, 0), atol=2e-7)
    rng = np.random.default_rng(0)
    totals = {"proximity": 0.0, "separation": 0.0, "crashes": 0}
    k = 0
    while env.agents:
        pos0, vel0, _ = core.drone_states()
        acting = alive.copy()
        actions = rng.uniform(-1.4, 1.4, (n, 3)).astype(np.float32)  # some outside [-1, 1]: clipped
        obs, rew, term, _trunc, _infos = env.step(
            {a: actions[i] for i, a in enumerate(env.possible_agents) if alive[i]}
        )
        k += 1
        pos, vel, slots = core.drone_states()
        true_obs, *_ = core.obstacle_states()
        # Dynamics (eq. 2) with the eq. 12 limits, for drones that acted.
        sw = cfg.swarm
        for i in np.flatnonzero(acting):
            u = saturate(
                np.clip(actions[i].astype(np.float64), -1, 1) * [sw.max_acc, sw.max_acc, sw.max_acc_z],
                sw.max_acc,
                sw.max_acc_z,
            )
            np.testing.assert_allclose(pos[i], pos0[i] + cfg.ts * vel0[i], rtol=0, atol=1e-9)
            np.testing.assert_allclose(vel[i], vel0[i] + cfg.ts * u, rtol=0, atol=1e-9)
        terminated = np.array([term.get(a, False) for a in env.possible_agents], float)
        want, terms = expected_rewards(cfg, pos, slots, true_obs, acting, actions, terminated)
        for i, a in enumerate(env.possible_agents):
            if acting[i]:
                assert rew[a] == pytest.approx(want[i], rel=1e-9, abs=1e-9), (k, a)
            else:
                assert a not in rew
        totals["proximity"] += terms["proximity"]
        totals["separation"] += terms["separation"]
        totals["crashes"] += int(terminated.sum())
        alive &= ~terminated.astype(bool)
        assert list(alive) == core.alive()
        # Neighbours are the drones alive after the step; a drone that crashed in it still
        # gets its (final) observation row.
        exp = expected_obs(cfg, core, alive, k)
        for i, a in enumerate(env.possible_agents):
            if a in obs:
                np.testing.assert_allclose(obs[a], exp[i], atol=2e-7, err_msg=f"step {k}, {a}")
    if cfg is GRID:
        assert CROWDING["most_visible"] > cfg.observation.max_obstacles, CROWDING
    if cfg is CLOSE:
        # Every reward term was exercised (otherwise the check above proves little).
        assert totals["separation"] > 0 and totals["proximity"] > 0 and totals["crashes"] > 0, totals


def test_neighbour_features_skip_crashed_drones():
    cfg = ScenarioConfig.paper()
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=0)
    while env.agents and len(env.agents) == 12:
        _obs, *_ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert 0 < len(env.agents) < 12, "zero actions in the paper scenario crash some drones"
    alive = np.array(env.core.alive())
    exp = expected_obs(cfg, env.core, alive, env.core.step_index)
    env.step({a: np.zeros(3, np.float32) for a in env.agents})
    alive = np.array(env.core.alive())
    exp = expected_obs(cfg, env.core, alive, env.core.step_index)
    got = env.core.observations()
    for i in np.flatnonzero(alive):
        np.testing.assert_allclose(got[i], exp[i], atol=2e-7)
    for i in np.flatnonzero(~alive):
        assert not got[i].any(), "rows of drones that crashed earlier are zero"


def test_state_layout_matches_an_independent_computation():
    cfg = ScenarioConfig.paper()
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=2)
    for _ in range(25):
        env.step({a: np.full(3, 0.2, np.float32) for a in env.agents})
    core = env.core
    pos, vel, _ = core.drone_states()
    true_pos, est, est_vel, _ = core.obstacle_states()
    sw = cfg.swarm
    t = core.step_index * cfg.ts
    centres0 = [np.array(sw.front_center_m) - [g * sw.group_spacing_m, 0, 0] for g in range(sw.n_groups)]
    c = np.mean(centres0, axis=0) + np.array(sw.cruise_velocity_mps) * t
    vc = np.array(sw.cruise_velocity_mps)
    alive = np.array(core.alive(), float)
    want = []
    for i in range(cfg.n_drones):
        want += [*clip((pos[i] - c) / 100), *clip((vel[i] - vc) / 20), alive[i]]
    true_vel = [np.array(o.velocity_mps) for o in cfg.obstacles]  # constant-velocity obstacles
    for o in range(cfg.observation.max_obstacles):
        if o < len(true_pos):
            want += [*clip((true_pos[o] - c) / 100), *clip(true_vel[o] / 20)]
            want += [*clip((est[o] - c) / 100), *clip(est_vel[o] / 20), 1.0]
        else:
            want += [0.0] * 13
    want.append(core.step_index / cfg.episode_steps)
    state = env.state()
    assert state.shape == env.state_space.shape == (7 * 12 + 13 * 3 + 1,) and state.dtype == np.float32
    np.testing.assert_allclose(state, np.array(want), atol=2e-7)
