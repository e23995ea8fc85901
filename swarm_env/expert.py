"""The hybrid PSO-MPC expert of Sineglazov & Taranov as a policy over swarm-env.

The controller is implemented once, in Rust (``rust/swarm-core/src/control/expert/mod.rs``); this module
is its typed configuration and its Python face:

* :class:`PsoMpcExpert` — a policy: ``expert.act()`` returns every live drone's action in the
  env's action space for the env's current state, so ``env.step(expert.act())`` flies the
  expert (for recording demonstrations, mixing with learned policies, ...).
* :func:`run_expert_episode` — the whole closed-loop episode in one Rust call (GIL released),
  optionally with a per-step trace for figures.
* :func:`evaluate_expert` — many seeded episodes in Rust, in parallel.

Policies by name (:data:`EXPERT_POLICIES`): ``pso-mpc`` (adaptive variant, ours),
``pso-mpc-legacy`` (the adaptive variant with its robustness mechanisms off,
:meth:`ExpertConfig.adaptive_legacy`), ``pso-mpc-paper`` (the paper as literally as it
reads), and the ablations ``no-prediction``,
``no-pso`` and ``repulsion`` (SPEC §4.4).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Literal, overload

import numpy as np

from swarm_env import _core
from swarm_env.config import ScenarioConfig, _coerce, make_config
from swarm_env.shield import ShieldConfig

VARIANTS = ("paper", "adaptive")
ABLATIONS = ("none", "no_prediction", "no_pso", "repulsion_only")
MPC_SOLVERS = ("fast", "clarabel")
PSO_DECOMPOSITIONS = ("auto", "joint", "per_group")


@dataclass(frozen=True)
class PsoConfig:
    """PSO settings (SPEC §4.1)."""

    particles: int = 30
    """Swarm size (particle 0 starts at the held Δc, particle 1 at Δc = 0)."""
    iterations: int = 40
    """Iterations per run."""
    inertia: float = 0.7
    """Inertia weight w of the velocity update."""
    c1: float = 1.5
    """Cognitive coefficient (pull to the particle's best)."""
    c2: float = 1.5
    """Social coefficient (pull to the swarm's best)."""
    v_clamp: float = 2.0
    """Velocity clamp per coordinate per iteration, m."""

    def __post_init__(self) -> None:
        _coerce(self, "expert.pso.")


@dataclass(frozen=True)
class ExpertConfig:
    """Parameters of the expert (SPEC §4). Validated by the Rust core on construction;
    errors name the field (``expert.<field>``). Units: m, s, m/s²."""

    variant: str = "adaptive"
    """``"paper"`` (§4.2) or ``"adaptive"`` (§4.3, ours)."""
    ablation: str = "none"
    """``"none"``, ``"no_prediction"``, ``"no_pso"`` or ``"repulsion_only"`` (§4.4)."""
    trigger_distance_m: float = 22.0
    """d_trig: horizontal distance of any drone to an obstacle estimate that triggers, m."""
    pso: PsoConfig = field(default_factory=PsoConfig)
    """The PSO's settings."""
    pso_decomposition: str = "auto"
    """How the PSO searches the subgroup shifts. Without separation terms the fitness is a sum
    of one independent part per subgroup (with ``subgroup_separation_m`` > 0 a subgroup's part
    sees the subgroups searched before it at their new shifts, the later ones at their held
    shifts: one Gauss–Seidel sweep), so ``"per_group"`` runs one PSO per subgroup in conflict (a subgroup whose
    part is 0 at no shift takes no shift, its exact optimum; one whose held shift is
    conflict-free keeps it unless an obstacle newly entered the zone): linear in the number of
    subgroups in conflict. ``"joint"`` is one PSO over every subgroup's shift (the paper's).
    ``"auto"``: joint up to 3 subgroups (every preset but ``large`` flies exactly as before),
    per subgroup above."""
    shift_bound_xy_m: float = 8.0
    """b: every horizontal shift component stays within [−b, b], m."""
    shift_bounds_z_m: tuple[float, float] = (0.0, 6.0)
    """Bounds of the adaptive variant's vertical shift, m."""
    vertical_cost_weight: float = 1.0
    """Weight of Δc_z² relative to the horizontal terms in the adaptive fitness."""
    d_min_m: float = 2.5
    """d_min of the fitness: 2 m in the paper variant, 2.5 m in the adaptive one."""
    penalty_weight: float = 1000.0
    """W, the penalty weight of eq. 7."""
    climb_height_m: float = 4.0
    """H_clear of the paper's climb rule."""
    prediction_steps: int = 25
    """N_p of the adaptive fitness, steps."""
    return_threshold_steps: int = 15
    """Steps without any obstacle in the trigger zone before the return (eq. 13) starts."""
    return_gain: float = 0.5
    """β of eq. 13."""
    return_shift_rate_mps: float = 3.0
    """Adaptive: top speed of the return ramp of the commanded shift back to 0, m/s."""
    return_tolerance_m: float = 0.5
    """The return ends when every drone is within this distance of its nominal slot, m."""
    k_rep: float = 30.0
    """Drone–drone repulsion gain, m/s² per m of intrusion (SPEC §4.1's 8 for the paper variant
    and ``adaptive_legacy``; 30 for the adaptive variant)."""
    repulsion_distance_m: float = 3.0
    """Drone–drone distance below which the repulsion acts, m (1.5 m for the paper variant and
    ``adaptive_legacy``, 3 m for the adaptive variant; see ``clamp_repulsion_to_spacing``)."""
    k_obs: float = 15.0
    """Drone–obstacle (estimate) repulsion gain, m/s² per m of intrusion."""
    obstacle_margin_m: float = 2.0
    """The obstacle repulsion acts within the safety radius plus this margin, m."""
    q_pos: float = 10.0
    """MPC state weight of the position error: Q = diag(q_pos·I₃, q_vel·I₃)."""
    q_vel: float = 1.0
    """MPC state weight of the velocity error."""
    r: float = 0.1
    """MPC input weight: R = r·I₃."""
    pd_kp: float = 1.0
    """Formation PD gain of ``repulsion_only``: u = kp·(slot − p) + kd·(v_c − v)."""
    pd_kd: float = 2.0
    """Formation PD damping of ``repulsion_only``."""
    response_threshold_mps2: float = 0.5
    """Commanded u_z above which the front subgroup counts as responding (``response_delay_s``), m/s²."""
    mpc_solver: str = "fast"
    """MPC backend: ``"fast"`` (exact, structure-exploiting: closed form when the limits are
    inactive, else a projected dual Newton method; ≈ 2 µs per solve) or ``"clarabel"`` (the
    interior-point reference, ≈ 60–100 µs). Same QP, same solutions to ≈ 1e-6 (see README)."""
    # -- Adaptive variant only; the paper variant ignores these. Each has an "off" value giving
    # the expert without that mechanism, bit for bit (ExpertConfig.adaptive_legacy()).
    trigger_time_s: float = 3.0
    """Time-to-conflict trigger, s (0 = off: d_trig alone). An estimate also counts as in the
    zone when, extrapolated at constant velocity relative to a drone moving at the cruise
    velocity, its closest approach lies within this time and closer than
    ``trigger_conflict_distance_m``."""
    trigger_conflict_distance_m: float = 5.0
    """Miss distance below which a predicted closest approach is a conflict, m."""
    uncertainty_margin_sigmas: float = 0.5
    """k of the uncertainty margin: the fitness keeps d_min + k·σ_j(l) from obstacle j at
    prediction step l, σ_j(l) = √(largest eigenvalue of the l-step prediction covariance) (0 = off)."""
    compensate_sensor_delay: bool = True
    """Move each estimate forward by the scenario's ``sensor.delay_steps`` (the tracker is told
    the delay) in the trigger, the fitness and the obstacle repulsion (False = off)."""
    release_when_clear: bool = False
    """An obstacle within d_trig that is receding from every drone and farther than
    ``trigger_conflict_distance_m`` no longer holds the avoidance period: the return starts once
    the conflict is past (False = off)."""
    replan_interval_steps: int = 5
    """While avoiding with a non-zero, conflict-free held plan, re-run the PSO every this many
    steps to shrink the shift (0 = off)."""
    manoeuvre_margin_gain: float = 2.0
    """c of the manoeuvre margin: a further min(c·½·â_j·t², cap) from obstacle j at prediction time
    t, â_j the magnitude of the averaged (0.5 s) change of its velocity estimate, m/s² — the
    drift of the constant-velocity prediction from a turning obstacle (0 = off)."""
    manoeuvre_margin_max_m: float = 2.0
    """The cap of the manoeuvre margin, m."""
    turn_prediction: bool = True
    """Turn-aware prediction: the trigger, the fitness and the delay compensation extrapolate
    each estimate along a horizontal constant-rate turn at ω̂, the averaged (0.5 s) heading rate
    of the filter's velocity estimate, instead of a straight line (False = off)."""
    settle_steps: int = 20
    """N_s of the fitness's tracking model, steps (0 = off: the reference ramps linearly to the
    candidate shift in N_h steps and the tracking error decays linearly). With N_s > 0 each
    drone's predicted path is the cubic Hermite from its position and velocity relative to its
    slot to rest at the candidate shift N_s steps ahead: a shift takes time to start, and a drone
    moving one way must brake before it dodges the other way."""
    subgroup_separation_m: float = 2.5
    """d_sep of the fitness's subgroup-separation terms, m (0 = off): every pair of drones of two
    subgroups keeps its references ≥ d_sep apart while both subgroups ramp to the candidate
    shifts, so a plan cannot move a subgroup into its neighbour's space."""
    coast_through_dropouts: bool = True
    """Dropout-aware tracking: while an obstacle's measurements are lost (the scenario's sensor
    dropouts; the tracker knows when a detection is missing), its manoeuvre estimates (â and ω̂)
    are held at their values of the last measurement instead of decaying with the filter's
    frozen velocity, and with ``turn_prediction`` its prediction continues the turn from the
    estimate at that measurement instead of the filter's straight line (False = off)."""
    plan_consistency_weight: float = 1.0
    """κ of the plan-consistency cost (0 = off): when the held plan has come into conflict and
    the PSO searches again, a candidate also costs κ·Σ_g ‖Δc_g − held_g‖² (weighted like the
    shift cost), so the plan changes course only when that is better by more than its cost
    (not on an onset or a re-plan)."""
    clamp_repulsion_to_spacing: bool = True
    """The drone–drone repulsion acts below min(``repulsion_distance_m``, 0.9 × the formation's
    smallest nominal drone spacing), so a formation is never pushed apart by its own spacing
    (False = off: ``repulsion_distance_m`` as given, the paper variant's and
    ``adaptive_legacy``'s)."""
    quadrotor_lag_s: float = 0.15
    """On a quadrotor scenario (``DynamicsConfig(model="quadrotor")``, whose flight controller
    tracks the commanded accelerations with a lag): each drone's MPC starts from its state
    predicted this far ahead with the acceleration it achieved in the last step (a Smith
    predictor for the inner loop), s; 0 = off. Unused on the point mass."""
    quadrotor_r: float = 1.0
    """On a quadrotor scenario: the MPC's effort weight R in place of ``r`` (smoother commands,
    which the attitude loop can follow). Unused on the point mass."""
    quadrotor_shield: ShieldConfig | None = field(
        default_factory=lambda: ShieldConfig(horizon_steps=15, actuator_lag_s=0.15)
    )
    """On a quadrotor scenario: a :class:`~swarm_env.shield.SafetyShield` as the controller's last
    stage, so each drone's command keeps its predicted distance to every obstacle estimate and
    neighbour above the shield's margins over its look-ahead, the flight controller's lag
    modelled by the shield's ``actuator_lag_s`` (a dict is taken as ``ShieldConfig`` fields, the
    ones it leaves out at ``ShieldConfig``'s own defaults — a 1 s look-ahead and no lag — not at
    this stage's; None = off). Unused on the point mass."""

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"expert.variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.ablation not in ABLATIONS:
            raise ValueError(f"expert.ablation must be one of {ABLATIONS}, got {self.ablation!r}")
        if self.mpc_solver not in MPC_SOLVERS:
            raise ValueError(f"expert.mpc_solver must be one of {MPC_SOLVERS}, got {self.mpc_solver!r}")
        if self.pso_decomposition not in PSO_DECOMPOSITIONS:
            raise ValueError(
                f"expert.pso_decomposition must be one of {PSO_DECOMPOSITIONS}, got {self.pso_decomposition!r}"
            )
        if not isinstance(self.pso, PsoConfig):
            raise TypeError(f"expert.pso must be a PsoConfig, got {self.pso!r}")
        if isinstance(self.quadrotor_shield, dict):
            try:
                stage = ShieldConfig(**self.quadrotor_shield)
            except (TypeError, ValueError) as e:
                raise type(e)(f"expert.quadrotor_shield: {e}") from e
            object.__setattr__(self, "quadrotor_shield", stage)
        if not (self.quadrotor_shield is None or isinstance(self.quadrotor_shield, ShieldConfig)):
            raise TypeError(
                f"expert.quadrotor_shield must be a ShieldConfig, a dict or None, got {self.quadrotor_shield!r}"
            )
        _coerce(self, "expert.")
        object.__setattr__(self, "shift_bounds_z_m", _pair("expert.shift_bounds_z_m", self.shift_bounds_z_m))
        _core.validate_expert_config(self.to_json())

    @classmethod
    def paper(cls, **overrides: Any) -> ExpertConfig:
        """The paper variant: eq. 7 with d_min = 2 m, SPEC §4.1's repulsion (k_rep 8, 1.5 m, unclamped)."""
        return cls(**{**PAPER_FIELDS, **overrides})

    @classmethod
    def adaptive(cls, **overrides: Any) -> ExpertConfig:
        return cls(**overrides)

    @classmethod
    def adaptive_legacy(cls, **overrides: Any) -> ExpertConfig:
        """The legacy adaptive variant: the robustness mechanisms each off (the policy
        ``pso-mpc-legacy``)."""
        return cls(**{**ISSUE8_OFF, **overrides})

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        d["shift_bounds_z_m"] = list(d["shift_bounds_z_m"])
        return json.dumps(d)


PAPER_FIELDS: dict[str, Any] = {
    "variant": "paper",
    "d_min_m": 2.0,
    "k_rep": 8.0,
    "repulsion_distance_m": 1.5,
    "clamp_repulsion_to_spacing": False,
    "quadrotor_lag_s": 0.0,
    "quadrotor_r": 0.1,
    "quadrotor_shield": None,
}
"""The paper variant's fields that differ from the defaults (:meth:`ExpertConfig.paper`)."""

ISSUE8_OFF: dict[str, Any] = {
    "trigger_time_s": 0.0,
    "uncertainty_margin_sigmas": 0.0,
    "compensate_sensor_delay": False,
    "release_when_clear": False,
    "replan_interval_steps": 0,
    "manoeuvre_margin_gain": 0.0,
    "turn_prediction": False,
    "settle_steps": 0,
    "subgroup_separation_m": 0.0,
    "coast_through_dropouts": False,
    "plan_consistency_weight": 0.0,
    "k_rep": 8.0,
    "repulsion_distance_m": 1.5,
    "clamp_repulsion_to_spacing": False,
    "quadrotor_lag_s": 0.0,
    "quadrotor_r": 0.1,
    "quadrotor_shield": None,
}
"""The "off" values of the adaptive variant's robustness fields: :meth:`ExpertConfig.adaptive_legacy`."""


def _pair(name: str, v: Any) -> tuple[float, float]:
    from swarm_env.config import _seq

    return _seq(name, v, 2, float)


EXPERT_POLICIES: dict[str, dict[str, Any]] = {
    "pso-mpc": {"variant": "adaptive"},
    "pso-mpc-legacy": {"variant": "adaptive", **ISSUE8_OFF},
    "pso-mpc-paper": dict(PAPER_FIELDS),
    "no-prediction": {"variant": "adaptive", "ablation": "no_prediction"},
    "no-pso": {"variant": "adaptive", "ablation": "no_pso"},
    "repulsion": {"variant": "adaptive", "ablation": "repulsion_only"},
}
"""Named expert policies → :class:`ExpertConfig` fields."""


def expert_config(policy: str | ExpertConfig = "pso-mpc", **overrides: Any) -> ExpertConfig:
    """An :class:`ExpertConfig` from a policy name (:data:`EXPERT_POLICIES`) or a config."""
    if isinstance(policy, ExpertConfig):
        return dataclasses.replace(policy, **overrides) if overrides else policy
    if policy not in EXPERT_POLICIES:
        raise ValueError(f"unknown expert policy {policy!r}; expected one of {sorted(EXPERT_POLICIES)}")
    return ExpertConfig(**{**EXPERT_POLICIES[policy], **overrides})


def _core_env(env: Any) -> _core.CoreEnv:
    base = getattr(env, "unwrapped", env)
    core = getattr(base, "core", None)
    if isinstance(core, _core.CoreEnv):
        return core
    # parallel_to_aec wrappers keep the ParallelEnv as .env
    inner = getattr(base, "env", None)
    if inner is not None and inner is not env:
        return _core_env(inner)
    raise TypeError(f"expected a swarm_env environment (ParallelEnv, AEC or Gymnasium), got {type(env).__name__}")


class PsoMpcExpert:
    """The hybrid PSO-MPC expert as a policy over a swarm_env environment.

    ``act()`` reads the env's current state (its own drones and the Kalman filters'
    estimates — never the true obstacle states) and returns, for every live agent, its action
    in the env's action space (``float32``, shape ``(3,)``, in [-1, 1]). Call it once per env
    step: ``env.step(expert.act())`` reproduces :func:`run_expert_episode` exactly. The expert
    notices a new episode by itself. After the episode, ``env.metrics()`` (and the final
    step's ``infos[...]["metrics"]``) include the controller figures (PSO runs, MPC
    fallbacks, avoidance periods, response delay, timing).

    Works with the ParallelEnv, the AEC env and the Gymnasium env (use :meth:`act_array` for
    the latter: the flat ``(3N,)`` action).
    """

    def __init__(self, env: Any, policy: str | ExpertConfig = "pso-mpc", **overrides: Any) -> None:
        self.config = expert_config(policy, **overrides)
        self._env = env
        self._core = _core_env(env)
        self._expert = _core.Expert(self.config.to_json(), self._core)
        self._names = [f"drone_{i}" for i in range(self._core.n_drones)]

    def act_array(self) -> np.ndarray:
        """All drones' actions, shape (N, 3) float32 (crashed drones: zeros)."""
        return self._expert.act(self._core)

    def act(self, observations: Any = None) -> dict[str, np.ndarray]:
        """Actions of the live agents (the argument is accepted and ignored: the expert uses
        the env's state, like a controller with its own sensors)."""
        a = self.act_array()
        alive = self._core.alive()
        return {name: a[i] for i, name in enumerate(self._names) if alive[i]}

    __call__ = act

    def metrics(self) -> dict[str, Any]:
        """The env's episode metrics, with the controller's figures."""
        return self._core.metrics()


@overload
def run_expert_episode(
    scenario: str | ScenarioConfig = ...,
    policy: str | ExpertConfig = ...,
    seed: int = ...,
    *,
    record: Literal[True],
    **overrides: Any,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]: ...
@overload
def run_expert_episode(
    scenario: str | ScenarioConfig = ...,
    policy: str | ExpertConfig = ...,
    seed: int = ...,
    record: Literal[False] = ...,
    **overrides: Any,
) -> tuple[dict[str, Any], None]: ...
@overload
def run_expert_episode(
    scenario: str | ScenarioConfig = ...,
    policy: str | ExpertConfig = ...,
    seed: int = ...,
    record: bool = ...,
    **overrides: Any,
) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]: ...
def run_expert_episode(
    scenario: str | ScenarioConfig = "paper",
    policy: str | ExpertConfig = "pso-mpc",
    seed: int = 0,
    record: bool = False,
    **overrides: Any,
) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """One closed-loop episode in Rust. Returns ``(metrics, trace)``; ``trace`` (with
    ``record=True``) holds per-step arrays: ``t`` (T,), ``drones`` (T, N, 3), ``alive``
    (T, N), ``obstacles`` and ``estimates`` (T, M, 3), ``shift`` (T, G, 3: each subgroup's
    commanded offset at the horizon end), ``accel`` (T, N, 3), ``phase`` (T,: 0 cruise,
    1 avoiding, 2 returning), ``pso_ran`` (T,), ``min_obstacle_distance`` (T,), and for replays
    (:mod:`swarm_env.replay`) ``slots`` (T, N, 3: the nominal slots), ``estimate_cov`` (T, M, 3,
    3: each estimate's position covariance, m²), ``predictions`` (T, M, P + 1, 3: each estimate's
    path as the planner predicts it, P its prediction steps), ``plans`` (T, N, N_h + 1, 3: each
    drone's MPC plan x(0) … x(N_h); NaN for a crashed drone, a failed solve or no MPC),
    ``onset`` (T,: an estimate entered the trigger zone) and ``causes`` (T, N: each drone's cause
    code in the step after the record, as ``CoreEnv.step``'s). Record k is the state at step k,
    before the expert's action; positions in m, world frame (x forward, y left, z up)."""
    cfg = make_config(scenario, **overrides)
    core = _core.CoreEnv(cfg.to_json(), seed)
    core.reset(seed)
    ex = _core.Expert(expert_config(policy).to_json(), core)
    trace = ex.run_episode(core, record)
    return core.metrics(), trace


def evaluate_expert(
    scenario: str | ScenarioConfig,
    policy: str | ExpertConfig,
    seeds: list[int],
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Metrics of one closed-loop episode per seed (Rust, parallel over episodes)."""
    cfg = make_config(scenario, **overrides)
    return _core.evaluate_expert(cfg.to_json(), expert_config(policy).to_json(), [int(s) for s in seeds])
