"""Typed scenario configuration.

A scenario is data: these frozen dataclasses mirror the Rust core's ``ScenarioConfig`` field
for field (the Rust presets are the source of the defaults; ``tests/test_config.py`` checks
that the two agree). Values are type-checked on construction (``TypeError``/``ValueError``
naming the field); a :class:`ScenarioConfig` is validated as a whole by the Rust core, whose
errors name the offending field with a dotted path such as ``swarm.max_acc``.

Units are SI; frames: x forward (direction of flight), y left, z up.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_env import _core

Vec3 = tuple[float, float, float]
Range = tuple[float, float]
IntRange = tuple[int, int]

MOTION_MODELS = ("constant_velocity", "constant_turn", "random_accel")
OBSTACLE_SLOTS = ("scenario_order", "nearest")
SUBGROUP_FEATURES = ("one_hot", "grid_position")
DYNAMICS_MODELS = ("point_mass", "quadrotor")
ACTION_LEVELS = ("acceleration", "attitude_thrust", "body_rates_thrust", "motor_speeds")
QUADROTOR_PRESETS = ("px4_sih_quadx", "crazyflie")


def _num(name: str, value: Any, kind: type) -> Any:
    if isinstance(value, bool) or (not isinstance(value, (int, float)) and not hasattr(value, "__float__")):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}: {value!r}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{name} must be an integer, got {value!r}")
        try:
            iv = int(value)
        except (OverflowError, TypeError, ValueError) as e:
            raise ValueError(f"{name} must be an integer, got {value!r}") from e
        if not 0 <= iv < 2**63:
            # Every integer field is a count or a size.
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        return iv
    try:
        v = float(value)
    except (OverflowError, TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a finite number, got {value!r}") from e
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _seq(name: str, value: Any, n: int, kind: type) -> tuple[Any, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of {n} numbers, got {value!r}")
    if len(value) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(value)}: {value!r}")
    return tuple(_num(f"{name}[{i}]", v, kind) for i, v in enumerate(value))


_KINDS: dict[str, Callable[[str, Any], Any]] = {
    "int": lambda n, v: _num(n, v, int),
    "float": lambda n, v: _num(n, v, float),
    "Vec3": lambda n, v: _seq(n, v, 3, float),
    "Range": lambda n, v: _seq(n, v, 2, float),
    "IntRange": lambda n, v: _seq(n, v, 2, int),
    "tuple[float, float, float]": lambda n, v: _seq(n, v, 3, float),
    "bool": lambda n, v: _bool(n, v),
}


def _bool(name: str, value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be a bool, got {value!r}")


def _coerce(obj: Any, prefix: str) -> None:
    """Type-checks and normalises the numeric fields of a frozen dataclass in place."""
    for f in dataclasses.fields(obj):
        conv = _KINDS.get(str(f.type))
        if conv is not None:
            object.__setattr__(obj, f.name, conv(f"{prefix}{f.name}", getattr(obj, f.name)))


@dataclass(frozen=True)
class SwarmConfig:
    """G subgroups × M drones, their formation and actuator limits (eq. 12)."""

    n_groups: int = 3
    """G, number of subgroups (front first)."""
    drones_per_group: int = 4
    """M, drones per subgroup; 4 is the paper's diamond, others a regular polygon."""
    slot_spacing_m: float = 3.0
    """a, slot distance from the subgroup centre, m."""
    group_spacing_m: float = 10.0
    """Distance between consecutive subgroup centres (rows of subgroups) along −x, m."""
    columns: int = 1
    """Subgroups side by side in each row: a grid filled row by row from the front, column 0 on
    the left (+y). 1 (the paper) is a single file."""
    column_spacing_m: float = 10.0
    """Distance between neighbouring columns along y, m (unused with one column)."""
    front_center_m: Vec3 = (20.0, 0.0, 10.0)
    """Initial centre of the front subgroup (the middle of the front row with several columns), m."""
    cruise_velocity_mps: Vec3 = (15.0, 0.0, 0.0)
    """v_c, cruise velocity of the nominal centres, m/s."""
    max_acc: float = 6.0
    """Limit of ‖u_xy‖₂, m/s²."""
    max_acc_z: float = 3.0
    """Limit of ``|u_z|``, m/s²."""

    def __post_init__(self) -> None:
        _coerce(self, "swarm.")

    @property
    def n_drones(self) -> int:
        return self.n_groups * self.drones_per_group


@dataclass(frozen=True)
class ObstacleSpec:
    """One explicitly placed obstacle.

    ``motion`` is ``"constant_velocity"`` (the paper), ``"constant_turn"`` (horizontal turn at
    ``turn_rate_rad_s``, positive counter-clockwise) or ``"random_accel"`` (piecewise-constant
    horizontal acceleration with σ = ``accel_sigma_mps2`` per axis per step).
    """

    position_m: Vec3
    """Start position, m."""
    velocity_mps: Vec3
    """Start velocity, m/s."""
    motion: str = "constant_velocity"
    """Motion model (above)."""
    turn_rate_rad_s: float = 0.0
    """Turn rate of ``constant_turn``, rad/s (positive counter-clockwise)."""
    accel_sigma_mps2: float = 0.0
    """σ of ``random_accel``, m/s² per axis per step."""

    def __post_init__(self) -> None:
        _coerce(self, "obstacle.")
        if self.motion not in MOTION_MODELS:
            raise ValueError(f"obstacle.motion must be one of {MOTION_MODELS}, got {self.motion!r}")

    def to_core(self) -> dict[str, Any]:
        motion: dict[str, Any] = {"model": self.motion}
        if self.motion == "constant_turn":
            motion["turn_rate_rad_s"] = self.turn_rate_rad_s
        elif self.motion == "random_accel":
            motion["accel_sigma_mps2"] = self.accel_sigma_mps2
        return {"position_m": list(self.position_m), "velocity_mps": list(self.velocity_mps), "motion": motion}

    @classmethod
    def from_core(cls, d: dict[str, Any]) -> ObstacleSpec:
        m = dict(d.get("motion", {"model": "constant_velocity"}))
        return cls(tuple(d["position_m"]), tuple(d["velocity_mps"]), m.pop("model"), **m)


@dataclass(frozen=True)
class RandomObstacles:
    """The ``random`` generator: each episode draws ``count`` obstacles crossing the swarm's
    nominal path (SPEC §6). Ranges are ``(low, high)``, drawn uniformly from the seeded
    scenario stream."""

    count: IntRange = (1, 3)
    """Inclusive range of the number of obstacles."""
    crossing_time_s: Range = (3.0, 12.0)
    """When the obstacle crosses the nominal path, s."""
    crossing_offset_m: Range = (-4.0, 24.0)
    """Crossing point, metres behind (−x) the front subgroup's nominal centre."""
    lateral_offset_m: Range = (-1.5, 1.5)
    """Lateral (y) offset of the crossing point, m."""
    crossing_angle_deg: Range = (45.0, 135.0)
    """Angle between the obstacle's velocity and +x (side drawn at random), degrees."""
    speed_mps: Range = (3.0, 10.0)
    """Obstacle speed, m/s."""
    altitude_offset_m: Range = (-1.0, 1.0)
    """Obstacle altitude relative to the swarm's cruise altitude, m."""
    motion_weights: tuple[float, float, float] = (0.6, 0.2, 0.2)
    """Relative weights of constant velocity, constant turn, random acceleration."""
    turn_rate_rad_s: Range = (0.05, 0.2)
    """Magnitude range of the turn rate (sign drawn at random), rad/s."""
    accel_sigma_mps2: float = 0.5
    """σ per axis of the random-acceleration model's acceleration, m/s²."""
    converge_probability: float = 0.0
    """Probability that an obstacle after the first converges on the previous one: it crosses
    at the previous crossing point (± ``converge_point_jitter_m`` in x and y, moved with the
    formation) and time (± ``converge_time_jitter_s``) with its own angle, side, speed and
    motion model, so several obstacles reach the same part of the formation at once. 0 (the
    ``random`` preset) draws nothing extra: its episodes are unchanged."""
    converge_time_jitter_s: float = 0.5
    """Half-width of the uniform jitter of a converging crossing's time, s."""
    converge_point_jitter_m: float = 2.0
    """Half-width of the uniform jitter of a converging crossing's point (x and y), m."""
    min_start_distance_m: float = 0.0
    """An obstacle drawn closer than this to any nominal slot at t = 0 is drawn again (up to
    50 times), m; 0 = off (no extra draws). A constant-turn obstacle rewound over a long
    crossing time can otherwise start curled up next to the swarm."""

    def __post_init__(self) -> None:
        _coerce(self, "obstacles.")

    @classmethod
    def hard(cls) -> RandomObstacles:
        """The ``hard`` generator: 1–5 obstacles at 3–15 m/s crossing at 30–150° anywhere
        along the formation, the three motion models in equal shares (turn rates 0.05–0.25
        rad/s, random acceleration σ = 0.8 m/s²), converging with probability 0.3, no obstacle
        starting within 25 m of a drone."""
        return cls(
            count=(1, 5),
            crossing_angle_deg=(30.0, 150.0),
            speed_mps=(3.0, 15.0),
            motion_weights=(1.0, 1.0, 1.0),
            turn_rate_rad_s=(0.05, 0.25),
            accel_sigma_mps2=0.8,
            converge_probability=0.3,
            min_start_distance_m=25.0,
        )

    def to_core(self) -> dict[str, Any]:
        d = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        d["kind"] = "random"
        return d


@dataclass(frozen=True)
class RangeBearingConfig:
    """One drone's range–bearing sensor, read when ``sensor.model == "range_bearing"``.

    Docs: *Field sensing*.

    Frame: centred on the drone with the world's axes (a level-stabilised sensor whose azimuth
    zero follows the heading: the velocity direction on the point mass, body x on the
    quadrotor). An obstacle is in view when its centre is within ``max_range_m``, within
    ±``fov_deg``/2 of the heading in azimuth and ±``fov_elevation_deg``/2 of the horizontal in
    elevation; it is detected with probability ``p_detect`` and measured as (range, azimuth,
    elevation) with independent Gaussian errors. Clutter: a Poisson number (mean
    ``clutter_rate``) of false measurements per drone and scan, uniform in the sensed sector.
    Measurements carry no obstacle identity.

    Defaults: a scanning-lidar class sensor (Livox Mid-360: 360° × 59°, 40 m at 10 % and 70 m at
    80 % reflectivity, 2 cm and 0.15° precision) degraded to the centre of a small drone's
    return cloud: 60 m, σ 0.1 m and 0.5°, 90 % detections, one false return per drone and scan.
    """

    max_range_m: float = 60.0
    """Largest range at which an obstacle is sensed, m."""
    fov_deg: float = 360.0
    """Full azimuth width of the field of view about the heading, deg, in (0, 360]."""
    fov_elevation_deg: float = 60.0
    """Full elevation width about the horizontal, deg, in (0, 180]."""
    range_sigma_m: float = 0.1
    """σ of the range error, m."""
    azimuth_sigma_deg: float = 0.5
    """σ of the azimuth error, deg."""
    elevation_sigma_deg: float = 0.5
    """σ of the elevation error, deg."""
    p_detect: float = 0.9
    """Probability of detecting an obstacle in view, per scan, in [0, 1]."""
    clutter_rate: float = 1.0
    """Mean number of clutter measurements per drone and scan (Poisson), ≥ 0."""

    def __post_init__(self) -> None:
        _coerce(self, "sensor.range_bearing.")


SENSOR_MODELS = ("position", "range_bearing")


@dataclass(frozen=True)
class SensorConfig:
    """Obstacle sensing, and optional dropouts and delay of the measurements (off by default).

    ``model``: ``"position"`` (the default, SPEC §3) measures each obstacle's true position plus
    Gaussian noise (σ = ``noise_sigma_m`` per axis), labelled with its obstacle, for one Kalman
    filter per obstacle; ``"range_bearing"`` has every live drone scan its field of view
    (:class:`RangeBearingConfig`) with misses and clutter, unlabelled, fused by the multi-target
    tracker (:class:`TrackerConfig`) whose confirmed tracks are all that observations, the
    expert and the shield see.

    Dropouts: a two-state Markov chain per obstacle (``position``) or per drone's scan
    (``range_bearing``: the whole scan is lost) drawn from the episode's own ``Tracker`` stream
    (nothing is drawn when off, so other streams are unchanged). After a received measurement
    the next one is lost with ``dropout_probability``; a dropout goes on with probability
    1 − 1/``dropout_mean_steps`` (geometric bursts of that mean length; lost fraction
    p·L/(1 + p·L)). A lost step: the filter only predicts. The first measurement is always
    received.

    Delay: the measurement of step k is of the true position at step k − ``delay_steps`` (plus
    noise), taken by the filter as current, so a constant-velocity target's estimate lags by
    ``delay_steps``·Ts·v. Before the episode the path is extrapolated straight back. With
    ``range_bearing`` the drone senses from where it is now.
    """

    model: str = "position"
    """``"position"`` or ``"range_bearing"``."""
    noise_sigma_m: float = 0.1
    """σ per axis, m (0 allowed; ``position`` only)."""
    dropout_probability: float = 0.0
    """Probability that a dropout starts after a received measurement, in [0, 1]."""
    dropout_mean_steps: float = 1.0
    """Mean dropout burst length, steps (≥ 1)."""
    delay_steps: int = 0
    """d, age of every delivered measurement, steps (0 = current)."""
    range_bearing: RangeBearingConfig = field(default_factory=RangeBearingConfig)
    """The per-drone sensor (read when ``model == "range_bearing"``)."""

    def __post_init__(self) -> None:
        if self.model not in SENSOR_MODELS:
            raise ValueError(f"sensor.model must be one of {SENSOR_MODELS}, got {self.model!r}")
        rb = self.range_bearing
        if isinstance(rb, dict):
            object.__setattr__(self, "range_bearing", RangeBearingConfig(**rb))
        elif not isinstance(rb, RangeBearingConfig):
            raise TypeError(f"sensor.range_bearing must be a RangeBearingConfig, got {rb!r}")
        _coerce(self, "sensor.")

    def to_core(self) -> dict[str, Any]:
        d = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        d["range_bearing"] = {
            f.name: getattr(self.range_bearing, f.name) for f in dataclasses.fields(RangeBearingConfig)
        }
        return d


TRACK_INITIATIONS = ("single_point", "two_point")
TRACK_CONFIRMATIONS = ("m_of_n", "score")


@dataclass(frozen=True)
class TrackerConfig:
    """The multi-target tracker run with ``range_bearing`` sensing (docs: *Field sensing*).

    One constant-velocity Kalman filter per track (:class:`FilterConfig`'s process noise and
    initial velocity σ) fed with converted measurements (each range–bearing measurement as a
    world position with its linearised covariance); per drone's scan, gating on the squared
    Mahalanobis distance of the innovation and global-nearest-neighbour association by an
    optimal assignment (Kuhn–Munkres), confirmed tracks first; a tentative track from two
    measurements of consecutive steps in no gate (``initiation``); M-of-N confirmation (or a
    track score, ``confirmation``);
    deletion of a confirmed track after
    ``max_coast_steps`` steps without a hit and of a tentative one that can no longer reach M
    (under ``"score"``: whose score falls to ``score_delete``).

    Defaults: the 99 % gate of a 3-D innovation (χ²₃ = 11.34), 3 hits in 4 steps, 1 s (10 steps)
    of coasting.
    """

    gate_chi2: float = 11.34
    """Gate on the squared Mahalanobis distance of an innovation (3 degrees of freedom)."""
    confirm_hits: int = 3
    """M: hits within the last N steps that confirm a track."""
    confirm_window: int = 4
    """N: the window of the M-of-N confirmation, steps (≤ 32)."""
    max_coast_steps: int = 10
    """A confirmed track with no hit for this many consecutive steps is deleted."""
    merge_chi2: float = 2.0
    """Two tracks whose states (position and velocity) are closer than this squared
    Mahalanobis distance (6 degrees of freedom) are one: the younger is deleted."""
    max_tracks: int = 128
    """The most tracks kept at once (tentative and confirmed)."""
    initiation: str = "two_point"
    """How a measurement in no track's gate starts a track: ``"two_point"``, the default
    (two-point differencing: held one step as a candidate, a track only when a measurement of
    the next step lies within the velocity gate ``max_speed_mps``·Ts + √(gate_chi2·(tr R +
    tr R_c)); it starts with the pair's velocity and two hits, and clutter seldom forms a
    pair) or ``"single_point"`` (a tentative track at once, velocity unknown: the tracker of
    ``SwarmField-v0``)."""
    max_speed_mps: float = 30.0
    """With ``"two_point"``: the fastest target the velocity gate admits, m/s."""
    merge_distance_m: float = 0.0
    """Two tracks whose estimated positions (world frame) are closer than this, m (≤ 10), are
    one target whatever their covariances and velocities: a tentative one is deleted before a
    confirmed one, and of two of a kind the younger. 0, the default, turns the test off. For
    large swarms (measured at 120 and 1,200 drones), where the measurements a target's many
    observers put outside its gate start second tracks that grow too confident to merge by
    ``merge_chi2``: 1 m removes nearly all (docs/field.md, "Large swarms"). Two obstacles
    passing closer than it lose one of their tracks until they separate."""
    confirmation: str = "m_of_n"
    """How a tentative track is confirmed and deleted: ``"m_of_n"``, the default
    (``confirm_hits`` of the last ``confirm_window`` steps with a hit; it counts steps, not
    observers, so where hundreds of drones' views overlap their clutter confirms tracks), or
    ``"score"``: a sequential track score (log-likelihood ratio of target against clutter),
    to which every drone whose view holds the track's estimated position adds, per scan,
    ln P_D − ln λ − ½ ln|2πS| − ½ νᵀS⁻¹ν for a hit and ln(1 − P_D) for a miss (λ: one scan's
    clutter density, ``clutter_rate`` — at least 0.01 — over the sensed volume). Deleted at
    ``score_delete`` or after ``max_coast_steps`` steps without a hit; confirmed once the score
    has reached ``score_confirm`` and the M-of-N hits are there too (docs/field.md, "Large
    swarms")."""
    score_confirm: float = 9.2
    """With ``"score"``: the score (nats) that confirms a track (> 0; ln((1 − β)/α) for α = 10⁻⁴,
    β = 0.01)."""
    score_delete: float = -4.6
    """With ``"score"``: the score (nats) at which a tentative track is deleted (< 0;
    ln(β/(1 − α)))."""

    def __post_init__(self) -> None:
        _coerce(self, "tracker.")
        if self.initiation not in TRACK_INITIATIONS:
            raise ValueError(f"tracker.initiation must be one of {TRACK_INITIATIONS}, got {self.initiation!r}")
        if self.confirmation not in TRACK_CONFIRMATIONS:
            raise ValueError(f"tracker.confirmation must be one of {TRACK_CONFIRMATIONS}, got {self.confirmation!r}")


@dataclass(frozen=True)
class WindConfig:
    """Wind on every drone: an external acceleration added to the saturated control (not
    limited by eq. 12), world frame, m/s². Off by default.

    a_wind(k) = ``constant_mps2`` + c_ep + g(k), where c_ep is a horizontal constant drawn per
    episode (magnitude uniform in ``random_horizontal_mps2``, uniform heading) and g an
    Ornstein–Uhlenbeck gust per axis with stationary σ = ``gust_sigma_mps2`` and correlation
    time τ = ``gust_time_constant_s``, sampled exactly: g(k+1) = φ·g(k) + σ·√(1 − φ²)·ξ,
    φ = exp(−Ts/τ), g(0) ~ N(0, σ²). One gust for the whole swarm. Drawn from the episode's
    own ``Wind`` stream: with wind off every episode is bit-identical to one without it.
    """

    constant_mps2: Vec3 = (0.0, 0.0, 0.0)
    """Constant acceleration, m/s²."""
    random_horizontal_mps2: Range = (0.0, 0.0)
    """(low, high) of the per-episode horizontal constant's magnitude, m/s²."""
    gust_sigma_mps2: Vec3 = (0.0, 0.0, 0.0)
    """Stationary σ of the gust per axis (x, y, z), m/s²."""
    gust_time_constant_s: float = 2.0
    """τ, the gust's correlation time, s."""

    def __post_init__(self) -> None:
        _coerce(self, "wind.")


@dataclass(frozen=True)
class FilterConfig:
    """The constant-velocity Kalman filter run per obstacle."""

    process_noise: float = 0.5
    """Spectral density q of the white-noise-acceleration model, m²/s³."""
    initial_velocity_std_mps: float = 10.0
    """σ of the initial velocity estimate (velocity unknown at the first measurement), m/s."""

    def __post_init__(self) -> None:
        _coerce(self, "filter.")


@dataclass(frozen=True)
class RewardConfig:
    """Per-agent reward weights.

    Each step, for drone i (d: true 3-D distances, r_safe: ``safety_radius_m``)::

        r = −formation·‖p − slot‖
            − proximity·Σ_obs max(0, r_safe + obstacle_margin − d)²
            − separation·Σ_j max(0, separation_distance − d_ij)²
            − effort·‖a‖²  −  collision·[crashed this step]
    """

    formation: float = 0.05
    """Weight of the distance to the own nominal slot, per m."""
    proximity: float = 1.0
    """Weight of the squared intrusion into an obstacle's margin, per m²."""
    obstacle_margin_m: float = 2.0
    """Margin beyond the safety radius where the proximity term starts, m."""
    separation: float = 1.0
    """Weight of the squared intrusion into another drone's separation distance, per m²."""
    separation_distance_m: float = 1.5
    """Drone–drone distance below which the separation term starts, m."""
    effort: float = 0.01
    """Weight of the squared normalised action ‖a‖²."""
    collision: float = 100.0
    """Penalty on the step the drone crashes (obstacle, drone, ground, out of bounds)."""

    def __post_init__(self) -> None:
        _coerce(self, "reward.")


@dataclass(frozen=True)
class ObservationConfig:
    """What each agent observes (layout in :class:`swarm_env.SwarmParallelEnv`)."""

    k_neighbors: int = 4
    """K nearest live neighbours (padded with a mask)."""
    max_obstacles: int = 3
    """Obstacle slots (padded with a mask); must cover every obstacle of the scenario."""
    obstacle_range_m: float = 60.0
    """Horizontal range within which an obstacle estimate is visible, m."""
    conflict_features: bool = False
    """Adds 4 entries per obstacle slot: time to closest approach (scale 5 s) and the predicted
    miss vector then (scale 10 m). Off by default (the v0 layout)."""
    obstacle_slots: str = "scenario_order"
    """Which obstacle each slot holds: ``"scenario_order"`` (slot o = obstacle o; the slots must
    cover every obstacle; the v0 layout) or ``"nearest"`` (slot a = the a-th nearest visible
    obstacle by squared estimated horizontal distance, ties by the smaller obstacle index; any
    number of obstacles)."""
    subgroup_feature: str = "one_hot"
    """``"one_hot"`` (G entries; the v0 layout) or ``"grid_position"`` (2 entries: the
    subgroup's row from the front and column from the left, each mapped to [-1, 1])."""

    def __post_init__(self) -> None:
        _coerce(self, "observation.")
        for name, allowed in (("obstacle_slots", OBSTACLE_SLOTS), ("subgroup_feature", SUBGROUP_FEATURES)):
            v = getattr(self, name)
            if not isinstance(v, str):
                raise TypeError(f"observation.{name} must be a str, got {type(v).__name__}: {v!r}")
            if v not in allowed:
                raise ValueError(f"observation.{name} must be one of {allowed}, got {v!r}")


Obstacles = tuple[ObstacleSpec, ...] | RandomObstacles


@dataclass(frozen=True)
class QuadrotorParams:
    """A rigid-body quadrotor in the X layout and the gains of its onboard flight controller
    (docs: *Quadrotor dynamics*). Body frame: x forward, y left, z up; rotor 1 front-left, 2
    front-right, 3 rear-right, 4 rear-left, rotors 1 and 3 with a +z reaction torque. The
    defaults are :meth:`px4_sih_quadx`; :meth:`crazyflie` is the other preset."""

    mass_kg: float = 1.0
    """m, kg."""
    inertia_kgm2: Vec3 = (0.025, 0.025, 0.030)
    """Diagonal of the inertia tensor (Jxx, Jyy, Jzz), body frame, kg·m²."""
    arm_length_m: float = 0.17 * math.sqrt(2.0)
    """Centre of mass to each rotor hub, m."""
    thrust_coefficient: float = 5e-6
    """k_η: rotor thrust k_η·η², N/(rad/s)²."""
    torque_coefficient: float = 1e-7
    """k_m: rotor reaction torque k_m·η² about body z, N·m/(rad/s)²."""
    motor_time_constant_s: float = 0.05
    """τ_m of the first-order motor lag η̇ = (η_cmd − η)/τ_m, s."""
    rotor_speed_limits_radps: Range = (0.0, 1000.0)
    """[η_min, η_max], rad/s."""
    drag_linear: Vec3 = (0.0, 0.0, 0.0)
    """Linear body drag −diag(c)·v_b, N/(m/s), body axes."""
    drag_quadratic: Vec3 = (0.01, 0.01, 0.01)
    """Quadratic body drag −‖v_b‖·diag(c)·v_b, N/(m/s)², body axes (RotorPy's c_D)."""
    gravity_mps2: float = 9.81
    """g, m/s²."""
    inner_rate_hz: float = 200.0
    """Rate of the RK4 integrator and the flight controller inside each control step (≥ 200), Hz."""
    attitude_p: Vec3 = (100.0, 100.0, 36.0)
    """k_R of the attitude loop τ = J·(−k_R ⊙ e_R − k_ω ⊙ ω) + ω × Jω, per body axis, 1/s²."""
    attitude_d: Vec3 = (20.0, 20.0, 12.0)
    """k_ω of the attitude loop, 1/s."""
    rate_p: Vec3 = (20.0, 20.0, 12.0)
    """Body-rate loop τ = J·k ⊙ (ω_cmd − ω) + ω × Jω (``body_rates_thrust``), 1/s."""
    max_tilt_deg: float = 50.0
    """Largest tilt the ``acceleration`` and ``attitude_thrust`` levels command, deg."""
    max_body_rate_radps: Vec3 = (6.0, 6.0, 3.0)
    """Body rates a ``body_rates_thrust`` action of ±1 commands (roll, pitch, yaw), rad/s."""

    def __post_init__(self) -> None:
        _coerce(self, "dynamics.quadrotor.")

    @classmethod
    def preset(cls, name: str) -> QuadrotorParams:
        """A parameter preset of the Rust core (``"px4_sih_quadx"``, ``"crazyflie"``; sources in
        the docs)."""
        if name not in QUADROTOR_PRESETS:
            raise ValueError(f"quadrotor preset must be one of {QUADROTOR_PRESETS}, got {name!r}")
        return cls.from_core(json.loads(_core.quadrotor_preset_json(name)))

    @classmethod
    def px4_sih_quadx(cls) -> QuadrotorParams:
        """1 kg, PX4's SIH quadx airframe (thrust-to-weight 2.04)."""
        return cls.preset("px4_sih_quadx")

    @classmethod
    def crazyflie(cls) -> QuadrotorParams:
        """A Crazyflie 2.x, 30 g (RotorPy's system-identified parameters)."""
        return cls.preset("crazyflie")

    @classmethod
    def from_core(cls, d: dict[str, Any]) -> QuadrotorParams:
        return cls(**d)

    def to_core(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class DynamicsConfig:
    """How the drones move and what an action commands.

    ``model``: ``"point_mass"`` (the paper's double integrator, eq. 2–6; the default) or
    ``"quadrotor"`` (a rigid body with motors and an onboard flight controller,
    :class:`QuadrotorParams`). ``action``: ``"acceleration"`` (3 entries, both models; on the
    quadrotor tracked by the onboard geometric controller, yaw held at 0),
    ``"attitude_thrust"``, ``"body_rates_thrust"`` or ``"motor_speeds"`` (4 entries each,
    quadrotor only). Every entry is normalised to [−1, 1]."""

    model: str = "point_mass"
    action: str = "acceleration"
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    """The quadrotor's parameters (read when ``model == "quadrotor"``)."""

    def __post_init__(self) -> None:
        if self.model not in DYNAMICS_MODELS:
            raise ValueError(f"dynamics.model must be one of {DYNAMICS_MODELS}, got {self.model!r}")
        if self.action not in ACTION_LEVELS:
            raise ValueError(f"dynamics.action must be one of {ACTION_LEVELS}, got {self.action!r}")
        q = self.quadrotor
        if isinstance(q, dict):
            object.__setattr__(self, "quadrotor", QuadrotorParams(**q))
        elif not isinstance(q, QuadrotorParams):
            raise TypeError(f"dynamics.quadrotor must be a QuadrotorParams, got {q!r}")

    @property
    def action_dim(self) -> int:
        """Entries of one drone's action."""
        return 3 if self.action == "acceleration" else 4

    def to_core(self) -> dict[str, Any]:
        return {"model": self.model, "action": self.action, "quadrotor": self.quadrotor.to_core()}


@dataclass(frozen=True)
class ScenarioConfig:
    """A complete scenario; validated by the Rust core on construction.

    Build one with :meth:`paper`, :meth:`random` or :func:`make_config`, and change fields
    with :func:`dataclasses.replace` (which re-validates).
    """

    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    obstacles: Obstacles = field(
        default_factory=lambda: (
            ObstacleSpec((75.0, -19.0, 10.0), (0.0, 6.0, 0.0)),
            ObstacleSpec((150.0, 40.0, 10.5), (0.0, -5.0, 0.0)),
        )
    )
    """Explicit obstacles (a sequence of :class:`ObstacleSpec`) or a :class:`RandomObstacles`."""
    sensor: SensorConfig = field(default_factory=SensorConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    """The multi-target tracker (read when ``sensor.model == "range_bearing"``)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    """Wind on the drones (off by default)."""
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    """How the drones move and what an action commands (the point mass by default)."""
    encounter_radius_m: float = 22.0
    """Radius of the per-encounter conflict zone, m: an obstacle's encounter runs from the first
    step a live drone is within this horizontal distance of its filter estimate to the step it
    is clear after the last such step (the expert's trigger test with its default 22 m;
    metrics ``encounter_time_s``, ``encounter_pso_runs``, ``obstacle_min_distance_continuous_m``)."""
    ts: float = 0.1
    """Ts, sampling period, s."""
    horizon: int = 10
    """N_h, prediction horizon, steps."""
    episode_steps: int = 160
    """Episode length, steps (every live agent is truncated then)."""
    safety_radius_m: float = 1.0
    """r: a drone closer than this to an obstacle's centre (continuous check) has collided, m."""
    drone_collision_distance_m: float = 0.5
    """Two drones closer than this have collided, m."""
    max_slot_deviation_m: float = 30.0
    """A drone farther than this from its nominal slot has left bounds, m."""
    min_altitude_m: float = 0.0
    """A drone below this altitude has hit the ground, m."""

    def __post_init__(self) -> None:
        for name, kind in [
            ("swarm", SwarmConfig),
            ("sensor", SensorConfig),
            ("filter", FilterConfig),
            ("tracker", TrackerConfig),
            ("reward", RewardConfig),
            ("observation", ObservationConfig),
            ("wind", WindConfig),
            ("dynamics", DynamicsConfig),
        ]:
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        obs = self.obstacles
        if not isinstance(obs, RandomObstacles):
            if isinstance(obs, (str, bytes)) or not hasattr(obs, "__iter__"):
                raise TypeError(f"obstacles must be a sequence of ObstacleSpec or a RandomObstacles, got {obs!r}")
            obs = tuple(obs)
            for i, o in enumerate(obs):
                if not isinstance(o, ObstacleSpec):
                    raise TypeError(f"obstacles[{i}] must be an ObstacleSpec, got {o!r}")
            object.__setattr__(self, "obstacles", obs)
        _coerce(self, "")
        _core.validate_config(self.to_json())

    @classmethod
    def paper(cls) -> ScenarioConfig:
        """The paper scenario (SPEC §1): 12 drones, two constant-velocity crossing obstacles."""
        return cls()

    @classmethod
    def random(cls) -> ScenarioConfig:
        """The paper's swarm with 1–3 random crossing obstacles per episode."""
        return cls(obstacles=RandomObstacles())

    @classmethod
    def hard(cls) -> ScenarioConfig:
        """The ``hard`` preset: the paper's swarm, :meth:`RandomObstacles.hard` (1–5 obstacles
        up to 15 m/s, 30–150°, converging crossings; 5 observation slots) and moderate
        disturbances: wind (per-episode horizontal constant 0–0.5 m/s², gust σ = 0.3 m/s²
        horizontal and 0.15 m/s² vertical, τ = 2 s), measurement dropouts (p = 0.05, bursts of
        3 steps on average, ≈ 13 % lost) and a one-step (0.1 s) measurement delay."""
        return cls(
            obstacles=RandomObstacles.hard(),
            sensor=SensorConfig(dropout_probability=0.05, dropout_mean_steps=3.0, delay_steps=1),
            observation=ObservationConfig(max_obstacles=5),
            wind=WindConfig(random_horizontal_mps2=(0.0, 0.5), gust_sigma_mps2=(0.3, 0.3, 0.15)),
        )

    @classmethod
    def quadrotor(cls) -> ScenarioConfig:
        """The ``quadrotor`` preset: :meth:`random` flown by rigid-body quadrotors
        (:meth:`QuadrotorParams.px4_sih_quadx`, 1 kg, with motors and an onboard geometric
        flight controller) at the ``acceleration`` action level: every policy of the point mass
        runs unchanged; the observation has 9 more entries (attitude and body rates)."""
        return cls(obstacles=RandomObstacles(), dynamics=DynamicsConfig(model="quadrotor"))

    @classmethod
    def field(cls) -> ScenarioConfig:
        """The ``field`` preset: :meth:`quadrotor` sensed as in the field — every drone's
        range–bearing sensor (:class:`RangeBearingConfig` defaults: 60 m, 360° × 60°, σ 0.1 m /
        0.5°, 90 % detections, one false return per drone and scan) fused by the multi-target
        tracker (:class:`TrackerConfig`) — with the :meth:`hard` preset's wind, whole-scan
        dropouts (p = 0.05, bursts of 3 steps) and one-step delay; 5 observation slots filled
        with the nearest tracks. Built by the Rust core (``_core.preset_config_json("field")``)."""
        return cls.from_core(json.loads(_core.preset_config_json("field")))

    @classmethod
    def large(cls, n_groups: int = 300) -> ScenarioConfig:
        """``n_groups`` paper diamonds in a grid (⌊√(0.75·G)⌋ columns and rows 10 m apart; the
        default 300 = 15 columns × 20 rows = 1,200 drones) with random crossing obstacles
        scaled with the grid's extent: the crossing point spans the grid's depth ± 4 m and
        width ± 1.5 m, ⌈f⌉–⌈3f⌉ obstacles for f = √(G/3) (10–30 for 1,200 drones). The
        observation has the same size D = 87 for every G: the 5 nearest visible obstacles
        (``obstacle_slots="nearest"``) and the subgroup's grid position
        (``subgroup_feature="grid_position"``). No obstacle starts within 25 m of a
        drone (``min_start_distance_m``, as in :meth:`hard`). ``large(3)`` is :meth:`random` but for
        these two observation options and that start rule. Built by the Rust core (``_core.preset_config_json("large",
        n_groups)``), the single source of the scaling."""
        if isinstance(n_groups, bool) or not isinstance(n_groups, int | np.integer):
            raise TypeError(f"n_groups must be an int, got {type(n_groups).__name__}")
        if not 1 <= int(n_groups) <= 1024:
            raise ValueError(f"n_groups must be in [1, 1024] diamonds (≤ 4096 drones), got {n_groups}")
        return cls.from_core(json.loads(_core.preset_config_json("large", int(n_groups))))

    @property
    def n_drones(self) -> int:
        return self.swarm.n_drones

    @property
    def action_dim(self) -> int:
        """Entries of one drone's action (3, or 4 at the quadrotor's other action levels)."""
        return self.dynamics.action_dim

    def to_core(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "obstacles":
                d[f.name] = (
                    v.to_core()
                    if isinstance(v, RandomObstacles)
                    else {"kind": "explicit", "obstacles": [o.to_core() for o in v]}
                )
            elif isinstance(v, DynamicsConfig | SensorConfig):
                d[f.name] = v.to_core()
            elif dataclasses.is_dataclass(v):
                d[f.name] = {g.name: _plain(getattr(v, g.name)) for g in dataclasses.fields(v)}
            else:
                d[f.name] = _plain(v)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_core())

    @classmethod
    def from_core(cls, d: dict[str, Any]) -> ScenarioConfig:
        """Builds a config from the Rust core's JSON layout (e.g. ``_core.preset_config_json``)."""
        subs = {
            "swarm": SwarmConfig,
            "sensor": SensorConfig,
            "filter": FilterConfig,
            "tracker": TrackerConfig,
            "reward": RewardConfig,
            "observation": ObservationConfig,
            "wind": WindConfig,
            "dynamics": DynamicsConfig,
        }
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k in subs:
                kw[k] = subs[k](**v)
            elif k == "obstacles":
                v = dict(v)
                kind = v.pop("kind")
                kw[k] = (
                    RandomObstacles(**v)
                    if kind == "random"
                    else tuple(ObstacleSpec.from_core(o) for o in v["obstacles"])
                )
            else:
                kw[k] = v
        return cls(**kw)


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


PRESETS = ("paper", "random", "hard", "quadrotor", "field", "large")


def make_config(scenario: str | ScenarioConfig = "paper", **overrides: Any) -> ScenarioConfig:
    """A validated :class:`ScenarioConfig` from a preset name or a config, with top-level
    fields replaced by ``overrides`` (e.g. ``episode_steps=100``,
    ``sensor=SensorConfig(noise_sigma_m=0.0)``). ``max_cycles`` is accepted as an alias of
    ``episode_steps`` (PettingZoo convention)."""
    if isinstance(scenario, ScenarioConfig):
        base = scenario
    elif scenario == "paper":
        base = ScenarioConfig.paper()
    elif scenario == "random":
        base = ScenarioConfig.random()
    elif scenario == "hard":
        base = ScenarioConfig.hard()
    elif scenario == "quadrotor":
        base = ScenarioConfig.quadrotor()
    elif scenario == "field":
        base = ScenarioConfig.field()
    elif scenario == "large":
        base = ScenarioConfig.large()
    else:
        raise ValueError(f"scenario must be one of {PRESETS} or a ScenarioConfig, got {scenario!r}")
    if "max_cycles" in overrides:
        overrides["episode_steps"] = overrides.pop("max_cycles")
    names = {f.name for f in dataclasses.fields(ScenarioConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TypeError(f"unknown configuration field(s) {unknown}; valid fields: {sorted(names)}")
    return dataclasses.replace(base, **overrides) if overrides else base
