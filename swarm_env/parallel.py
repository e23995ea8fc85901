"""The PettingZoo ``ParallelEnv`` face of the Rust core."""

from __future__ import annotations

import secrets
from itertools import compress
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarm_env import _core
from swarm_env._render import RENDER_MODES, RenderMixin
from swarm_env.config import ScenarioConfig, make_config

CAUSES = ("none", "obstacle_collision", "drone_collision", "out_of_bounds", "ground")

Obs = npt.NDArray[np.float32]
"""One agent's observation, (D,) float32."""
Infos = dict[str, dict[str, Any]]
"""Per-agent info dicts."""
ParallelStep = tuple[dict[str, Obs], dict[str, float], dict[str, bool], dict[str, bool], Infos]
"""What :meth:`SwarmParallelEnv.step` returns: observations, rewards, terminations,
truncations, infos, each keyed by agent."""


class SwarmParallelEnv(RenderMixin, ParallelEnv[str, npt.NDArray[Any], Any]):
    """A swarm of UAVs keeping formation while moving obstacles cross its path.

    ## Description
    N = G·M drones (paper: 3 subgroups × 4 in diamonds, 12 drones) cruise along +x at
    v_c = 15 m/s, each assigned a slot in its subgroup's formation. Obstacles cross the
    swarm's path (paper: two, constant velocity; ``scenario="random"``: 1–3 drawn per episode,
    some manoeuvring; ``scenario="hard"``: 1–5 up to 15 m/s, converging, with wind and sensor
    dropouts and delay). Every step each obstacle's position is measured with Gaussian noise and
    tracked by a constant-velocity Kalman filter; agents observe the filters' estimates and
    predictions, never the true obstacle states. Dynamics are the double integrator of
    Sineglazov & Taranov (eq. 2–6): p ← p + Ts·v, v ← v + Ts·u, with Ts = 0.1 s — or, with
    ``DynamicsConfig(model="quadrotor")`` (``scenario="quadrotor"``), a rigid-body quadrotor with
    motors and an onboard flight controller, integrated by RK4 at 200 Hz (docs: *Quadrotor
    dynamics*). Simulation, sensing, observations and rewards run in Rust (``swarm_env._core``).

    Agents: ``drone_0 … drone_{N-1}``; drone i belongs to subgroup i // M (0 = front).

    ## Action Space
    ``Box(-1, 1, (A,), float32)`` per agent, by ``DynamicsConfig.action``:

    | level                    | A | meaning                                                       |
    |--------------------------|---|---------------------------------------------------------------|
    | ``acceleration`` (default) | 3 | u_xy = a_xy·max_acc projected onto the disc ‖u_xy‖ ≤ max_acc (6 m/s²), u_z = a_z·max_acc_z (3 m/s²); on the quadrotor tracked by its flight controller |
    | ``attitude_thrust``      | 4 | quadrotor: roll, pitch ±max_tilt, yaw ±π (rad), thrust (a₃+1)/2·T_max |
    | ``body_rates_thrust``    | 4 | quadrotor: body rates ±max_body_rate (rad/s), thrust (a₃+1)/2·T_max |
    | ``motor_speeds``         | 4 | quadrotor: rotor speeds η_min + (a_i+1)/2·(η_max − η_min)    |

    Finite values outside [-1, 1] are clipped; NaN/inf raise ``ValueError``.

    ## Observation Space
    ``Box(-1, 1, (D,), float32)`` per agent, D = 7 + W + 7·K + 10·O (paper: 68 with W = G = 3
    subgroups, K = 4 neighbours and O = 3 obstacle slots; ``large``: 87 for any swarm size,
    with W = 2 and O = 5). Each feature is ``clip(value / scale, -1, 1)``; world frame
    (x forward, y left, z up):

    | index            | meaning                                                  | units | scale |
    |------------------|----------------------------------------------------------|-------|-------|
    | 0–2              | own position − own nominal slot                          | m     | 10    |
    | 3–5              | own velocity − cruise velocity                           | m/s   | 10    |
    | 6                | episode progress k / episode_steps                       | –     | 1     |
    | 7 … 7+W−1        | subgroup: one-hot (front first; W = G, the default) or   | –     | 1     |
    |                  | grid position: row, column in [−1, 1] (W = 2)            | –     | 1     |
    | per neighbour (7)| relative position (3), relative velocity (3), present (1)| m, m/s| 20, 10|
    | per obstacle (10)| estimated relative position (3), estimated velocity (3), | m, m/s| R, 20 |
    |                  | predicted relative position at the horizon end (3),      | m     | R     |
    |                  | visible (1)                                              | –     | 1     |

    Neighbours are the K nearest live drones (absent ones zero, present = 0). An obstacle is
    visible within R = ``obstacle_range_m`` (60 m) horizontal distance of the drone's
    position; invisible/absent slots are zero. ``ObservationConfig.obstacle_slots`` says which
    obstacle a slot holds: ``"scenario_order"`` (the default, v0) — slot o is obstacle o of the
    scenario, so O covers every obstacle — or ``"nearest"`` (the ``large`` preset) — slot a is
    the a-th nearest visible obstacle by squared estimated horizontal distance dx² + dy², ties
    by the smaller obstacle index, for any number of obstacles. ``subgroup_feature``:
    ``"one_hot"`` (the default, v0) or ``"grid_position"`` (the ``large`` preset): the
    subgroup's row from the front, 2·row/(rows − 1) − 1, and column from the left (+y),
    2·col/(cols − 1) − 1 (0 with a single row or column).

    With ``ObservationConfig(conflict_features=True)`` (off by default) every obstacle slot has
    4 more entries after ``visible``: the time to closest approach of the drone (at its
    velocity) and the estimate (at its estimated velocity), clamped to [0, 5 s] (scale 5 s),
    and the estimate's position relative to the drone then (3, scale 10 m): D = 7 + W + 7·K + 14·O.

    On the quadrotor every observation has 9 more entries at its end: the first two columns
    of the drone's attitude R (body x and y axes in the world frame, 6, scale 1) and its body
    rates (3, rad/s, scale 10) — D = 77 for ``scenario="quadrotor"``.

    ``state()`` (``state_space``: ``Box(-1, 1, (7N + 13·O_s + 1,))``; O_s = max(O, the most
    obstacles the scenario can have)) holds, relative to the swarm's nominal centre: every
    drone's position (/100 m), velocity − v_c (/20 m/s), alive flag; every obstacle's (in
    scenario order) true position and velocity, estimated position and velocity, present flag;
    and the episode progress; on the quadrotor 13·N more at the end (per drone R's first two
    columns, body rates /10 rad/s, rotor speeds / η_max).

    ## Rewards
    Per agent and step (weights in :class:`~swarm_env.config.RewardConfig`):
    −0.05·‖p − slot‖ − 1·Σ_obs max(0, 3 m − d)² − 1·Σ_j max(0, 1.5 m − d_ij)² − 0.01·‖a‖²,
    and −100 on the step the drone crashes. d is the true 3-D distance.

    ## Starting State
    Every drone in its nominal slot with velocity v_c (a quadrotor trimmed for that cruise:
    thrust axis against weight and drag, yaw 0, no body rates); obstacles at their start
    (paper) or as drawn (random); the filters initialised from a first noisy measurement
    (velocity unknown).

    ## Episode End
    A drone is **terminated** (and leaves ``agents`` in that step) when it touches an obstacle
    (continuous closest approach within the step below r = 1 m), another drone (< 0.5 m; both
    terminate), goes below ``min_altitude_m`` or farther than ``max_slot_deviation_m`` (30 m)
    from its slot; ``infos[agent]["cause"]`` says which. At ``episode_steps`` (160 = 16 s)
    **every** remaining agent is truncated. The final step's infos carry the episode metrics
    under ``"metrics"``. Stepping after the end (or before ``reset``) raises ``RuntimeError``.

    ## Arguments
    ``SwarmParallelEnv(scenario="paper", render_mode=None, *, seed=None, render_size=(800, 400), **overrides)``

    * ``scenario``: ``"paper"``, ``"random"``, ``"hard"``, ``"quadrotor"``, ``"field"`` or a
      :class:`~swarm_env.config.ScenarioConfig`.
    * ``render_mode``: ``None``, ``"rgb_array"`` (H×W×3 uint8: top view left, side view right)
      or ``"human"`` (the same frames in a matplotlib window).
    * ``seed``: seed used if the first ``reset()`` has none (default: random).
    * ``overrides``: top-level :class:`ScenarioConfig` fields, e.g. ``episode_steps=100``,
      ``sensor=SensorConfig(0.0)``; ``max_cycles`` is an alias of ``episode_steps``.
      Invalid values raise ``ValueError`` naming the field.

    Actions for agents that already left the episode are ignored; a missing action for a live
    agent or an unknown agent name raises ``ValueError``.

    ## Version History
    The ids (``swarm_env/Swarm-v0``, ``swarm_env/SwarmRandom-v0``, ``swarm_env/SwarmHard-v0``
    — added after 0.1.0, with the disturbance options that are off by default elsewhere —,
    ``swarm_env/SwarmQuadrotor-v0`` — added after 0.1.0: ``random`` on the rigid-body
    quadrotor —, ``swarm_env/SwarmField-v1`` — the quadrotor with range–bearing sensing,
    clutter and the multi-target tracker —, module ``swarm_v0``) carry a version, each its
    own, that is bumped (``-v1``, ``-v2``; the module's with the paper scenario's id) by any
    change of the default observation
    (content, layout, scaling), the reward, or the dynamics (motion, sensing, filtering,
    collision and termination rules, the presets' scenarios), so that results reported
    against an id stay comparable; ``tests/test_versioning.py`` holds a fingerprint of v0
    episodes that fails on such a change. Options that are off by default (such as
    ``ObservationConfig(conflict_features=True)``) and new APIs do not bump the id.

    * **v0** (swarm-env 0.1.0): the paper scenario (SPEC §1) and the ``random`` preset;
      double-integrator dynamics with the eq. 12 limits; noisy sensing and constant-velocity
      Kalman filters; the per-agent observation above (D = 7 + G + 7·K + 10·O, 68 for the
      paper scenario); the reward above with −100 on a crash; termination on obstacle
      contact (continuous check, r = 1 m), drone contact (0.5 m), the ground or a 30 m slot
      deviation; truncation of every agent at 160 steps.
    * **SwarmField-v1** (after 0.1.0; ``SwarmField-v0`` is no longer registered): the
      ``field`` tracker starts a track by two-point differencing (``TrackerConfig.initiation``
      now defaults to ``"two_point"``; v0 started one from every measurement in no gate),
      updates its filters in the standard form P − K S Kᵀ (v0: the Joseph form), an all-round
      sensor's clutter azimuth no longer depends on the heading, a clutter point's elevation
      cosine comes from its drawn sine, and GOSPA at p = 2 (a metric) sums squared distances.
      Same spaces and reward; other tracks, so other observations. ``TrackerConfig(initiation="single_point")``
      gives v0's initiation, not its episodes bit for bit.
    """

    # An instance attribute of ParallelEnv (each instance sets its own, render_fps = 1 / Ts);
    # this class value is what registries read before construction.
    metadata: dict[str, Any] = {  # noqa: RUF012
        "name": "swarm_v0",
        "render_modes": RENDER_MODES,
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | ScenarioConfig = "paper",
        render_mode: str | None = None,
        *,
        seed: int | None = None,
        render_size: tuple[int, int] = (800, 400),
        **overrides: Any,
    ) -> None:
        self._init_render(render_mode, render_size)
        self.config: ScenarioConfig = make_config(scenario, **overrides)
        self._core = _core.CoreEnv(self.config.to_json(), _initial_seed(seed))
        # One frame per control step: real time at 1 / Ts frames per second.
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.ts}
        n = self._core.n_drones
        self.possible_agents = [f"drone_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        d = self._core.obs_dim
        # Typed as PettingZoo declares them (dict[agent, Space]); every value is a Box.
        self.observation_spaces = {a: spaces.Box(-1.0, 1.0, (d,), np.float32) for a in self.possible_agents}
        a_dim = self._core.action_dim
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (a_dim,), np.float32) for a in self.possible_agents}
        self.state_space = spaces.Box(-1.0, 1.0, (self._core.state_dim,), np.float32)
        self._actions = np.zeros((n, a_dim), np.float32)

    # -- spaces -----------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return cast(spaces.Box, self.observation_spaces[agent])

    def action_space(self, agent: str) -> spaces.Box:
        return cast(spaces.Box, self.action_spaces[agent])

    # -- episode ----------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, Obs], Infos]:
        """Starts an episode: ``(observations, infos)`` keyed by agent. ``seed`` reseeds every
        stream of the world and the agents' spaces; without it the episode continues the
        sequence. ``options`` is accepted and unused."""
        if seed is not None:
            seed = _check_seed(seed)
            for i, a in enumerate(self.possible_agents):
                self.action_spaces[a].seed(seed + i)
                self.observation_spaces[a].seed(seed + i)
        obs = self._core.reset(seed)
        self.agents = self.possible_agents[:]
        if self.render_mode == "human":
            self.render()
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> ParallelStep:
        """Applies one action per live agent: ``(observations, rewards, terminations,
        truncations, infos)`` keyed by the agents that acted (see the class docstring)."""
        if not self._core.started:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        buf = self._actions
        buf.fill(0.0)
        live = self.agents
        if not self._fast_actions(actions, live, buf):
            self._parse_actions(actions, live, buf)
        obs, rew, term, trunc, acting, causes = self._core.step(buf)
        names = self.possible_agents
        # C-level passes over the rows (zip / compress), no per-agent lookups.
        if all(acting):
            agents = names
        else:
            agents = list(compress(names, acting))
            obs = obs[np.asarray(acting, bool)]
            rew = list(compress(rew, acting))
            term = list(compress(term, acting))
            trunc = list(compress(trunc, acting))
        observations = dict(zip(agents, obs))
        rewards = dict(zip(agents, rew))
        terminations = dict(zip(agents, term))
        truncations = dict(zip(agents, trunc))
        infos: Infos = {a: {} for a in agents}
        if any(causes):
            # Only drones that acted have a cause.
            for i, c in enumerate(causes):
                if c:
                    infos[names[i]]["cause"] = CAUSES[c]
        self.agents = [a for a, t, u in zip(agents, term, trunc) if not (t or u)]
        if not self.agents:
            m = self._core.metrics()
            for a in agents:
                infos[a]["metrics"] = dict(m)
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _fast_actions(self, actions: dict[str, Any], live: list[str], buf: np.ndarray) -> bool:
        """The common case in one numpy call: exactly the live agents, each an (A,) numeric
        action. False when anything is off (then :meth:`_parse_actions` names the problem)."""
        if len(actions) != len(live):
            return False
        try:
            rows = np.asarray([actions[a] for a in live], dtype=np.float32)
        except (KeyError, TypeError, ValueError):
            return False
        if rows.shape != (len(live), buf.shape[1]):
            return False
        if len(live) == len(buf):
            buf[:] = rows
        else:
            index = self._index
            buf[[index[a] for a in live]] = rows
        return True

    def _parse_actions(self, actions: dict[str, Any], live: list[str], buf: np.ndarray) -> None:
        """Agent by agent, with an error naming the offending agent."""
        index = self._index
        live_set = set(live)
        for agent, a in actions.items():
            i = index.get(agent) if isinstance(agent, str) else None
            if i is None:
                raise ValueError(f"unknown agent {agent!r}; agents are drone_0 … drone_{len(index) - 1}")
            if agent not in live_set:
                continue  # documented: actions of agents that left the episode are ignored
            try:
                row = np.asarray(a, dtype=np.float32)
            except (TypeError, ValueError) as e:
                raise ValueError(f"action of {agent} is not a numeric array: {a!r}") from e
            if row.shape != buf.shape[1:]:
                raise ValueError(f"action of {agent} must have shape {buf.shape[1:]}, got {row.shape}")
            buf[i] = row
        missing = [a for a in live if a not in actions]
        if missing:
            raise ValueError(f"missing actions for live agents {missing}")

    def state(self) -> npt.NDArray[np.float32]:
        return self._core.state()

    def metrics(self) -> dict[str, float]:
        """The episode's metrics so far (SPEC §5; final once the episode ended)."""
        return self._core.metrics()

    @property
    def core(self) -> _core.CoreEnv:
        """The Rust core (advanced use: the expert, batch tools)."""
        return self._core


def _initial_seed(seed: Any) -> int:
    """The core's construction seed: the given one, or a random one (Gymnasium's convention
    for an env whose first reset has no seed)."""
    return secrets.randbits(63) if seed is None else _check_seed(seed)


def _check_seed(seed: Any, count: int = 1, name: str = "seed") -> int:
    """``seed`` as an int such that ``seed … seed + count − 1`` are all valid core seeds
    (``[0, 2**64)``); TypeError / ValueError otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(seed).__name__}")
    value = int(seed)
    if not 0 <= value <= 2**64 - count:
        hi = "2**64" if count == 1 else f"2**64 - {count - 1}"
        raise ValueError(f"{name} must be in [0, {hi}), got {value}")
    return value
