//! Scenario configuration: the data that says who is where, what moves how, and how the
//! episode is scored. The physics never branches on "which scenario": it reads this.
//!
//! Every struct is `serde`-(de)serialisable; the Python package builds these from typed
//! dataclasses and passes them as JSON. [`ScenarioConfig::validate`] is the single place
//! where configurations are checked; its errors name the offending field with a dotted path.
//!
//! Frames: x forward (direction of flight), y left, z up; SI units throughout.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

mod dynamics;
mod sensing;
pub use dynamics::{
    ActionLevel, DynamicsConfig, DynamicsModel, QuadrotorParams, MAX_SUBSTEPS, MIN_INNER_RATE_HZ,
};
pub use sensing::{
    Confirmation, Initiation, RangeBearingConfig, SensorConfig, SensorModel, TrackerConfig,
    MAX_MERGE_DISTANCE_M, SCORE_MIN_CLUTTER_RATE,
};

/// The swarm: G subgroups × M drones, their formation and their actuator limits (eq. 12).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SwarmConfig {
    /// G, number of subgroups (front first).
    pub n_groups: usize,
    /// M, drones per subgroup. M = 4 is the paper's diamond; other M use a regular polygon.
    pub drones_per_group: usize,
    /// a, slot distance from the subgroup centre, m.
    pub slot_spacing_m: f64,
    /// Distance between consecutive subgroup centres (rows of subgroups) along −x, m.
    pub group_spacing_m: f64,
    /// Subgroups side by side in each row (a grid of subgroups, filled row by row from the
    /// front, column 0 on the left, +y); 1 (the default, the paper) is a single file.
    pub columns: usize,
    /// Distance between neighbouring columns along y, m (unused with one column).
    pub column_spacing_m: f64,
    /// Initial centre of the front subgroup (of the front row, with several columns), m
    /// (world frame).
    pub front_center_m: [f64; 3],
    /// v_c, cruise velocity of every nominal centre, m/s.
    pub cruise_velocity_mps: [f64; 3],
    /// max_acc, limit of the horizontal acceleration norm ‖u_xy‖₂, m/s² (eq. 12).
    pub max_acc: f64,
    /// u_z,max, limit of |u_z|, m/s² (eq. 12).
    pub max_acc_z: f64,
}

impl Default for SwarmConfig {
    fn default() -> Self {
        Self {
            n_groups: 3,
            drones_per_group: 4,
            slot_spacing_m: 3.0,
            group_spacing_m: 10.0,
            columns: 1,
            column_spacing_m: 10.0,
            front_center_m: [20.0, 0.0, 10.0],
            cruise_velocity_mps: [15.0, 0.0, 0.0],
            max_acc: 6.0,
            max_acc_z: 3.0,
        }
    }
}

impl SwarmConfig {
    /// N = G · M.
    /// Saturates instead of overflowing (an unvalidated config may hold any sizes;
    /// [`ScenarioConfig::validate`] rejects products above [`MAX_DRONES`]).
    pub fn n_drones(&self) -> usize {
        self.n_groups.saturating_mul(self.drones_per_group)
    }

    // The nominal formation geometry (SPEC §1) is a pure function of this configuration;
    // `world::formation::Formation` holds it and moves it at v_c.

    /// Offset of each drone's slot from its subgroup centre, m, for drone i = g·M + j (slot j
    /// of subgroup g): M = 4 gives the paper's diamond (+a,0,0), (0,+a,0), (−a,0,0), (0,−a,0);
    /// in general a regular M-gon of circumradius a = `slot_spacing_m` in the horizontal
    /// plane, first vertex on +x (M = 1: the centre itself). N entries.
    pub fn slot_offsets(&self) -> Vec<Vector3<f64>> {
        let (g_n, m) = (self.n_groups, self.drones_per_group);
        let a = self.slot_spacing_m;
        let base: Vec<Vector3<f64>> = (0..m)
            .map(|j| {
                if m == 1 {
                    return Vector3::zeros();
                }
                let th = 2.0 * std::f64::consts::PI * j as f64 / m as f64;
                // Exact zeros for the diamond's axis-aligned vertices.
                let (s, c) = th.sin_cos();
                let snap = |x: f64| if x.abs() < 1e-12 { 0.0 } else { x };
                Vector3::new(snap(a * c), snap(a * s), 0.0)
            })
            .collect();
        (0..g_n).flat_map(|_| base.iter().copied()).collect()
    }

    /// Initial centre c_g(0) of each subgroup, m: c_g(0) = front_center − g·group_spacing·x̂
    /// with one column; with C columns, row r = g / C behind the front and column g mod C
    /// from the left (+y), the columns `column_spacing_m` apart and centred on the front
    /// centre's y. G entries.
    pub fn initial_centers(&self) -> Vec<Vector3<f64>> {
        let front = Vector3::from(self.front_center_m);
        (0..self.n_groups)
            .map(|g| {
                let c = self.columns.max(1);
                if c == 1 {
                    return front - Vector3::new(g as f64 * self.group_spacing_m, 0.0, 0.0);
                }
                // Row r = g / C behind the front, column g mod C from the left (+y).
                let (r, col) = (g / c, g % c);
                let y = (0.5 * (c - 1) as f64 - col as f64) * self.column_spacing_m;
                front + Vector3::new(-(r as f64) * self.group_spacing_m, y, 0.0)
            })
            .collect()
    }

    /// Smallest distance between two nominal slots, m (an "impossible formation" has it ≤
    /// the collision distance). The slots' distances do not change in time (every centre
    /// moves at v_c), so this is the one at t = 0.
    pub fn min_slot_distance(&self) -> f64 {
        let (offsets, centers) = (self.slot_offsets(), self.initial_centers());
        let m = self.drones_per_group;
        let slot = |i: usize| centers[i / m] + offsets[i];
        let n = offsets.len();
        let mut best = f64::INFINITY;
        for i in 0..n {
            for j in (i + 1)..n {
                best = best.min((slot(i) - slot(j)).norm());
            }
        }
        best
    }
}

/// How an obstacle moves between steps.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum MotionModel {
    /// Straight line at constant velocity (the paper).
    ConstantVelocity,
    /// Horizontal constant turn rate ω (rad/s, positive = counter-clockwise seen from above),
    /// constant speed and altitude rate; integrated exactly.
    ConstantTurn { turn_rate_rad_s: f64 },
    /// Piecewise-constant random horizontal acceleration, N(0, σ²) per axis per step, m/s².
    RandomAccel { accel_sigma_mps2: f64 },
}

/// One explicitly placed obstacle.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Position at step 0, m.
    pub position_m: [f64; 3],
    /// Velocity at step 0, m/s.
    pub velocity_mps: [f64; 3],
    /// Motion model.
    #[serde(default = "default_motion")]
    pub motion: MotionModel,
}

fn default_motion() -> MotionModel {
    MotionModel::ConstantVelocity
}

/// The `random` scenario generator (SPEC §6): every episode draws `count` obstacles that
/// cross the swarm's nominal path. Each range is `[low, high]`, drawn uniformly.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RandomObstaclesConfig {
    /// Inclusive range of the number of obstacles.
    pub count: [usize; 2],
    /// Time at which the obstacle crosses the nominal path, s.
    pub crossing_time_s: [f64; 2],
    /// Crossing point along the formation, measured backwards (−x) from the front subgroup's
    /// nominal centre, m. 0 = the front centre; `(G−1)·group_spacing` = the rear centre.
    pub crossing_offset_m: [f64; 2],
    /// Lateral (y) offset of the crossing point from the nominal path, m.
    pub lateral_offset_m: [f64; 2],
    /// Angle between the obstacle's horizontal velocity and +x, degrees (side drawn at random).
    pub crossing_angle_deg: [f64; 2],
    /// Speed, m/s.
    pub speed_mps: [f64; 2],
    /// Altitude of the crossing relative to the swarm's altitude, m.
    pub altitude_offset_m: [f64; 2],
    /// Relative weights of [constant velocity, constant turn, random acceleration].
    pub motion_weights: [f64; 3],
    /// Magnitude range of ω for constant-turn obstacles (sign drawn at random), rad/s.
    pub turn_rate_rad_s: [f64; 2],
    /// σ of random-acceleration obstacles, m/s².
    pub accel_sigma_mps2: f64,
    /// Probability that an obstacle after the first converges on the previous one: it
    /// crosses the nominal path at the previous obstacle's crossing point and time (each
    /// shifted by the jitters below) with its own angle, side, speed and motion model, so two
    /// or more obstacles reach the same part of the formation at once. 0 = independent
    /// crossings (the `random` preset; no extra draws, so its episodes are unchanged).
    pub converge_probability: f64,
    /// Half-width of the uniform jitter of a converging obstacle's crossing time, s.
    pub converge_time_jitter_s: f64,
    /// Half-width of the uniform jitter of a converging obstacle's crossing point along x
    /// and y, m.
    pub converge_point_jitter_m: f64,
    /// An obstacle drawn closer than this to any nominal slot at t = 0 is drawn again (up to
    /// [`crate::world::obstacles::MAX_REDRAWS`] times), m. A constant-turn obstacle rewound over a
    /// long crossing time can otherwise start curled up next to the swarm (8.5 m from a drone
    /// in one of 400 `hard` episodes before this option), with no approach to detect.
    /// 0 = off (the `random` preset; no extra draws).
    pub min_start_distance_m: f64,
}

impl Default for RandomObstaclesConfig {
    fn default() -> Self {
        Self {
            count: [1, 3],
            crossing_time_s: [3.0, 12.0],
            crossing_offset_m: [-4.0, 24.0],
            lateral_offset_m: [-1.5, 1.5],
            crossing_angle_deg: [45.0, 135.0],
            speed_mps: [3.0, 10.0],
            altitude_offset_m: [-1.0, 1.0],
            motion_weights: [0.6, 0.2, 0.2],
            turn_rate_rad_s: [0.05, 0.2],
            accel_sigma_mps2: 0.5,
            converge_probability: 0.0,
            converge_time_jitter_s: 0.5,
            converge_point_jitter_m: 2.0,
            min_start_distance_m: 0.0,
        }
    }
}

impl RandomObstaclesConfig {
    /// The generator of the `hard` preset: 1–5 obstacles at 3–15 m/s crossing at 30–150°
    /// anywhere along the formation (front, middle and rear subgroups: offsets −4…24 m), all
    /// three motion models in equal shares (turn rates 0.05–0.25 rad/s, random acceleration
    /// σ = 0.8 m/s²), and each obstacle after the first converging on the previous one with
    /// probability 0.3 (same crossing point ± 2 m and time ± 0.5 s); no obstacle starts
    /// within 25 m of a drone (beyond the 22 m trigger zone: every encounter is an approach).
    pub fn hard() -> Self {
        Self {
            count: [1, 5],
            crossing_time_s: [3.0, 12.0],
            crossing_offset_m: [-4.0, 24.0],
            lateral_offset_m: [-1.5, 1.5],
            crossing_angle_deg: [30.0, 150.0],
            speed_mps: [3.0, 15.0],
            altitude_offset_m: [-1.0, 1.0],
            motion_weights: [1.0, 1.0, 1.0],
            turn_rate_rad_s: [0.05, 0.25],
            accel_sigma_mps2: 0.8,
            converge_probability: 0.3,
            converge_time_jitter_s: 0.5,
            converge_point_jitter_m: 2.0,
            min_start_distance_m: 25.0,
        }
    }
}

impl RandomObstaclesConfig {
    /// The default generator stretched over a swarm of any G × M layout: the crossing point
    /// spans the formation's depth ± 4 m and its width ± 1.5 m, and the obstacle count grows
    /// with the linear extent, `[⌈f⌉, ⌈3f⌉]` for f = √(G/3) (capped at [`MAX_OBSTACLES`]).
    /// For the paper's swarm (G = 3, one column) it is the default exactly.
    pub fn scaled_to(swarm: &SwarmConfig) -> Self {
        let d = Self::default();
        let cols = swarm.columns.max(1);
        let rows = swarm.n_groups.div_ceil(cols).max(1);
        let depth = (rows - 1) as f64 * swarm.group_spacing_m;
        let half_width =
            0.5 * (cols.min(swarm.n_groups.max(1)) - 1) as f64 * swarm.column_spacing_m;
        let f = (swarm.n_groups.max(1) as f64 / 3.0).sqrt();
        let hi = ((3.0 * f).ceil() as usize).clamp(1, MAX_OBSTACLES);
        Self {
            count: [(f.ceil() as usize).clamp(1, hi), hi],
            crossing_offset_m: [d.crossing_offset_m[0], depth - d.crossing_offset_m[0]],
            lateral_offset_m: [
                d.lateral_offset_m[0] - half_width,
                d.lateral_offset_m[1] + half_width,
            ],
            ..d
        }
    }
}

/// Where obstacles come from.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstaclesConfig {
    /// A fixed list (the paper scenario is one).
    Explicit { obstacles: Vec<ObstacleSpec> },
    /// Drawn per episode from the scenario RNG stream.
    Random(RandomObstaclesConfig),
}

/// Wind acting on every drone: an external acceleration added to the saturated control input
/// (it is not limited by eq. 12), world frame, m/s². Off by default.
///
/// a_wind(k) = c + c_ep + g(k): `constant_mps2` c; a horizontal constant c_ep drawn once per
/// episode with magnitude uniform in `random_horizontal_mps2` and a uniform heading; and a
/// gust g, an Ornstein–Uhlenbeck process per axis with stationary standard deviation
/// `gust_sigma_mps2` and correlation time τ = `gust_time_constant_s`, sampled exactly:
/// g(k+1) = φ·g(k) + σ·√(1 − φ²)·ξ, φ = exp(−Ts/τ), ξ ~ N(0, 1), g(0) ~ N(0, σ²). The same
/// gust acts on the whole swarm (a spatially coherent gust; the formation spans ≈ 30 m).
/// Drawn from the episode's own `Wind` stream, so enabling wind shifts no other stream.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// c, constant acceleration, m/s².
    pub constant_mps2: [f64; 3],
    /// [low, high] of the per-episode horizontal constant's magnitude, m/s² ([0, 0] = none).
    pub random_horizontal_mps2: [f64; 2],
    /// σ per axis (x, y, z) of the stationary gust, m/s² (0 = no gust on that axis).
    pub gust_sigma_mps2: [f64; 3],
    /// τ, correlation time of the gust, s.
    pub gust_time_constant_s: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            constant_mps2: [0.0; 3],
            random_horizontal_mps2: [0.0, 0.0],
            gust_sigma_mps2: [0.0; 3],
            gust_time_constant_s: 2.0,
        }
    }
}

impl WindConfig {
    /// True when the gust process runs (draws from the wind stream every step).
    pub fn gust_on(&self) -> bool {
        self.gust_sigma_mps2.iter().any(|&s| s > 0.0)
    }
    /// True when any wind acts.
    pub fn on(&self) -> bool {
        self.gust_on()
            || self.constant_mps2.iter().any(|&c| c != 0.0)
            || self.random_horizontal_mps2[1] > 0.0
    }
}

/// The constant-velocity Kalman filter run per obstacle (SPEC §3).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Spectral density q of the white-noise acceleration process model, m²/s³.
    pub process_noise: f64,
    /// Standard deviation of the initial velocity estimate (velocity unknown), m/s.
    pub initial_velocity_std_mps: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            process_noise: 0.5,
            initial_velocity_std_mps: 10.0,
        }
    }
}

/// Per-agent reward weights (SPEC §6). Each step, for drone i:
/// r = −formation·‖p − slot‖ − proximity·Σ_obs max(0, r_safe + margin − d)²
///     − separation·Σ_j max(0, d_sep − d_ij)² − effort·‖a‖² − collision·𝟙(crashed).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Weight per metre of distance from the nominal slot.
    pub formation: f64,
    /// Weight of the squared intrusion into the obstacle safety margin (true distance).
    pub proximity: f64,
    /// Extra margin beyond the safety radius where the proximity penalty starts, m.
    pub obstacle_margin_m: f64,
    /// Weight of the squared intrusion below `separation_distance_m` to another drone.
    pub separation: f64,
    /// Inter-drone distance below which the separation penalty starts, m.
    pub separation_distance_m: f64,
    /// Weight of ‖a‖² of the normalised action a ∈ [−1, 1]³.
    pub effort: f64,
    /// Penalty on the step a drone crashes (collision or leaving bounds).
    pub collision: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            formation: 0.05,
            proximity: 1.0,
            obstacle_margin_m: 2.0,
            separation: 1.0,
            separation_distance_m: 1.5,
            effort: 0.01,
            collision: 100.0,
        }
    }
}

/// What each agent observes (SPEC §6; the layout is documented in `env/observation.rs`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationConfig {
    /// K, nearest live neighbours observed (padded with a mask).
    pub k_neighbors: usize,
    /// Obstacle slots in the observation (padded with a mask); must cover every obstacle.
    pub max_obstacles: usize,
    /// Horizontal range within which an obstacle's estimate is visible to a drone, m.
    pub obstacle_range_m: f64,
    /// Adds per obstacle slot the time to closest approach and the predicted miss vector
    /// (see `env/observation.rs`); off by default (the v0 layout).
    pub conflict_features: bool,
    /// Which obstacle each slot holds: scenario order (the v0 layout, the default) or the
    /// nearest visible ones (O(1) per drone for scenarios with many obstacles).
    pub obstacle_slots: ObstacleSlots,
    /// How a drone's subgroup is encoded: one-hot over the G subgroups (the v0 layout, the
    /// default) or its row and column in the formation grid (2 entries for any G).
    pub subgroup_feature: SubgroupFeature,
}

/// Which obstacle each of the `max_obstacles` observation slots holds (layout in
/// `env/observation.rs`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleSlots {
    /// Slot o holds obstacle o of the scenario (zero while it is not visible); the slots must
    /// cover every obstacle the scenario can have. The v0 layout.
    #[default]
    ScenarioOrder,
    /// Slot a holds the a-th nearest visible obstacle: the visible obstacles (estimated
    /// horizontal distance ‖(p̂_o − p_i)_xy‖ < `obstacle_range_m`) sorted by that distance
    /// (squared, exactly as computed: `dx·dx + dy·dy`), ties broken by the smaller obstacle
    /// index, the first `max_obstacles` of them; unused slots are zero. Any number of
    /// obstacles; found through a grid over the estimates (O(1) per drone for bounded
    /// obstacle density).
    Nearest,
}

/// How the observation encodes the drone's subgroup.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubgroupFeature {
    /// G entries, 1 at the drone's subgroup (front first). The v0 layout.
    #[default]
    OneHot,
    /// 2 entries: the subgroup's row from the front, 2·row/(rows − 1) − 1, and column from the
    /// left (+y), 2·col/(cols − 1) − 1 (each 0 when there is a single row or column), both in
    /// [−1, 1], with rows = ⌈G / columns⌉ and cols = min(columns, G).
    GridPosition,
}

impl SubgroupFeature {
    /// Entries of the subgroup feature for `n_groups` subgroups.
    pub fn width(self, n_groups: usize) -> usize {
        match self {
            Self::OneHot => n_groups,
            Self::GridPosition => 2,
        }
    }
}

// The observation layout's sizes are this configuration's contract; the layout itself (which
// feature sits where) is written by `env::observation`.
impl ObservationConfig {
    /// Entries per obstacle slot: 10, or 14 with `conflict_features`.
    pub fn per_obstacle(&self) -> usize {
        if self.conflict_features {
            14
        } else {
            10
        }
    }

    /// D, the length of one agent's observation for `n_groups` subgroups:
    /// 7 + W + 7·K + P·O with W the subgroup feature's width ([`SubgroupFeature::width`]),
    /// K = `k_neighbors`, P = [`ObservationConfig::per_obstacle`], O = `max_obstacles`.
    pub fn obs_dim(&self, n_groups: usize) -> usize {
        7 + self.subgroup_feature.width(n_groups)
            + 7 * self.k_neighbors
            + self.per_obstacle() * self.max_obstacles
    }
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            k_neighbors: 4,
            max_obstacles: 3,
            obstacle_range_m: 60.0,
            conflict_features: false,
            obstacle_slots: ObstacleSlots::ScenarioOrder,
            subgroup_feature: SubgroupFeature::OneHot,
        }
    }
}

/// A complete scenario.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioConfig {
    pub swarm: SwarmConfig,
    pub obstacles: ObstaclesConfig,
    pub sensor: SensorConfig,
    pub filter: FilterConfig,
    /// The multi-target tracker (read when `sensor.model` is `range_bearing`).
    pub tracker: TrackerConfig,
    pub reward: RewardConfig,
    pub observation: ObservationConfig,
    /// Wind on the drones (off by default).
    pub wind: WindConfig,
    /// How the drones move and what an action commands (the point mass by default).
    pub dynamics: DynamicsConfig,
    /// Radius of the per-encounter "conflict zone", m: an obstacle's encounter runs from the
    /// first step any live drone is within this horizontal distance of the obstacle's
    /// estimate to the last step one is (the expert's trigger zone with its default
    /// d_trig = 22 m; see [`crate::env::metrics::EpisodeMetrics::encounter_time_s`]).
    pub encounter_radius_m: f64,
    /// Ts, sampling period, s.
    pub ts: f64,
    /// N_h, prediction horizon in steps (filter predictions, observation, metrics, MPC).
    pub horizon: usize,
    /// Episode length in steps; every live agent is truncated when it is reached.
    pub episode_steps: usize,
    /// r, obstacle safety radius: closer than this (continuous closest approach) is a collision, m.
    pub safety_radius_m: f64,
    /// Two drones closer than this (continuous closest approach) have collided, m.
    pub drone_collision_distance_m: f64,
    /// A drone farther than this from its nominal slot has left bounds (terminated), m.
    pub max_slot_deviation_m: f64,
    /// A drone below this altitude has hit the ground (terminated), m.
    pub min_altitude_m: f64,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl ScenarioConfig {
    /// The paper scenario of SPEC §1: 12 drones, two constant-velocity obstacles.
    pub fn paper() -> Self {
        Self {
            swarm: SwarmConfig::default(),
            obstacles: ObstaclesConfig::Explicit {
                obstacles: vec![
                    ObstacleSpec {
                        position_m: [75.0, -19.0, 10.0],
                        velocity_mps: [0.0, 6.0, 0.0],
                        motion: MotionModel::ConstantVelocity,
                    },
                    ObstacleSpec {
                        position_m: [150.0, 40.0, 10.5],
                        velocity_mps: [0.0, -5.0, 0.0],
                        motion: MotionModel::ConstantVelocity,
                    },
                ],
            },
            sensor: SensorConfig::default(),
            filter: FilterConfig::default(),
            tracker: TrackerConfig::default(),
            reward: RewardConfig::default(),
            observation: ObservationConfig::default(),
            wind: WindConfig::default(),
            dynamics: DynamicsConfig::default(),
            encounter_radius_m: 22.0,
            ts: 0.1,
            horizon: 10,
            episode_steps: 160,
            safety_radius_m: 1.0,
            drone_collision_distance_m: 0.5,
            max_slot_deviation_m: 30.0,
            min_altitude_m: 0.0,
        }
    }

    /// The `random` scenario of SPEC §6: the paper's swarm, 1–3 crossing obstacles per episode.
    pub fn random() -> Self {
        Self {
            obstacles: ObstaclesConfig::Random(RandomObstaclesConfig::default()),
            ..Self::paper()
        }
    }

    /// The `quadrotor` preset: [`Self::random`] flown by rigid-body quadrotors
    /// ([`QuadrotorParams::px4_sih_quadx`], 1 kg) at the `acceleration` action level.
    pub fn quadrotor() -> Self {
        Self {
            dynamics: DynamicsConfig {
                model: DynamicsModel::Quadrotor,
                ..DynamicsConfig::default()
            },
            ..Self::random()
        }
    }

    /// The `hard` preset: the paper's swarm, the [`RandomObstaclesConfig::hard`] generator
    /// (1–5 obstacles up to 15 m/s, 30–150°, converging crossings; 5 observation slots) and
    /// moderate disturbances: wind (a per-episode horizontal constant of 0–0.5 m/s² plus a
    /// gust of σ = 0.3 m/s² horizontal, 0.15 m/s² vertical, τ = 2 s), measurement dropouts
    /// (p = 0.05 per step, bursts of 3 steps on average: ≈ 13 % of the measurements lost) and
    /// a one-step (0.1 s) measurement delay.
    pub fn hard() -> Self {
        let mut c = Self {
            obstacles: ObstaclesConfig::Random(RandomObstaclesConfig::hard()),
            ..Self::paper()
        };
        c.observation.max_obstacles = 5;
        c.sensor.dropout_probability = 0.05;
        c.sensor.dropout_mean_steps = 3.0;
        c.sensor.delay_steps = 1;
        c.wind = WindConfig {
            constant_mps2: [0.0; 3],
            random_horizontal_mps2: [0.0, 0.5],
            gust_sigma_mps2: [0.3, 0.3, 0.15],
            gust_time_constant_s: 2.0,
        };
        c
    }

    /// The `field` preset: the `quadrotor` preset (rigid-body quadrotors, the `random`
    /// obstacles) sensed as in the field — every drone's range–bearing sensor
    /// ([`RangeBearingConfig::default`]: 60 m, 360° × 60°, σ 0.1 m / 0.5°, 90 % detections,
    /// one false return per drone and scan) fused by the multi-target tracker
    /// ([`TrackerConfig::default`]) — with the `hard` preset's wind, whole-scan dropouts
    /// (p = 0.05, bursts of 3 steps) and a one-step delay; 5 observation slots filled with the
    /// nearest tracks.
    pub fn field() -> Self {
        let h = Self::hard();
        let mut c = Self::quadrotor();
        c.sensor = SensorConfig {
            model: SensorModel::RangeBearing,
            ..h.sensor
        };
        c.wind = h.wind;
        c.observation.max_obstacles = 5;
        c.observation.obstacle_slots = ObstacleSlots::Nearest;
        c
    }

    /// A preset by name: `"paper"`, `"random"`, `"quadrotor"`, `"hard"`, `"field"` or `"large"` (300 diamonds; other
    /// sizes: [`large_with`](Self::large_with)).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "random" => Some(Self::random()),
            "quadrotor" => Some(Self::quadrotor()),
            "hard" => Some(Self::hard()),
            "field" => Some(Self::field()),
            "large" => Some(Self::large()),
            _ => None,
        }
    }

    /// The `large` scenario: 1,200 drones, 300 diamonds in a grid of 15 columns × 20 rows
    /// (10 m apart both ways), 10–30 random crossing obstacles scaled with the grid's extent,
    /// an observation of constant size D = 87 ([`large_with`](Self::large_with)`(300)`).
    pub fn large() -> Self {
        Self::large_with(300)
    }

    /// A grid of `n_groups` paper diamonds (a = 3 m) with ⌊√(0.75·G)⌋ columns (10 m apart,
    /// rows 10 m apart, the last row possibly short) and random obstacles scaled with its
    /// extent ([`RandomObstaclesConfig::scaled_to`]). The observation has the same size for
    /// every G (D = 7 + 2 + 7·4 + 10·5 = 87): the subgroup as its grid position
    /// ([`SubgroupFeature::GridPosition`]) and the [`LARGE_OBSTACLE_SLOTS`] nearest visible
    /// obstacles ([`ObstacleSlots::Nearest`]). No obstacle starts within
    /// [`LARGE_MIN_START_DISTANCE_M`] of a drone (redrawn as in the `hard` preset). `large_with(3)`
    /// has the `random` scenario's swarm and obstacle distributions (its observation differs in
    /// the two choices above, and a start within 25 m of a drone is redrawn).
    pub fn large_with(n_groups: usize) -> Self {
        let mut c = Self::random();
        c.swarm.n_groups = n_groups;
        c.swarm.columns = ((0.75 * n_groups as f64).sqrt().floor() as usize).max(1);
        let mut r = RandomObstaclesConfig::scaled_to(&c.swarm);
        // Crossing points lie inside the grid, so a start drawn back along the path is often
        // among the drones (34 drones of 20 × 1,200 crashed in the first step without this).
        r.min_start_distance_m = LARGE_MIN_START_DISTANCE_M;
        c.observation.max_obstacles = LARGE_OBSTACLE_SLOTS;
        c.observation.obstacle_slots = ObstacleSlots::Nearest;
        c.observation.subgroup_feature = SubgroupFeature::GridPosition;
        c.obstacles = ObstaclesConfig::Random(r);
        c
    }

    /// N, number of drones.
    pub fn n_drones(&self) -> usize {
        self.swarm.n_drones()
    }

    /// Upper bound on the number of obstacles any episode of this scenario can have.
    pub fn max_obstacle_count(&self) -> usize {
        match &self.obstacles {
            ObstaclesConfig::Explicit { obstacles } => obstacles.len(),
            ObstaclesConfig::Random(r) => r.count[1],
        }
    }

    /// Obstacle slots of the global state: every obstacle the scenario can have (at least
    /// `max_obstacles`, so the v0 state is unchanged).
    pub fn state_obstacle_slots(&self) -> usize {
        self.observation
            .max_obstacles
            .max(self.max_obstacle_count())
    }

    /// S, the length of the global state: 7·N + 13·O_s + 1 with O_s =
    /// [`ScenarioConfig::state_obstacle_slots`], plus 13·N on the quadrotor (layout in
    /// `env::observation`).
    pub fn state_dim(&self) -> usize {
        (7 + self.dynamics.state_extra_per_drone()) * self.n_drones()
            + 13 * self.state_obstacle_slots()
            + 1
    }

    /// D, the length of one agent's observation: [`ObservationConfig::obs_dim`] plus 9 on
    /// the quadrotor (attitude and body rates).
    pub fn obs_dim(&self) -> usize {
        self.observation.obs_dim(self.swarm.n_groups) + self.dynamics.obs_extra()
    }

    /// A, the length of one drone's action.
    pub fn action_dim(&self) -> usize {
        self.dynamics.action_dim()
    }

    /// Parses JSON (unknown fields are rejected) and validates.
    pub fn from_json(json: &str) -> Result<Self, ConfigError> {
        let cfg: Self = serde_json::from_str(json)
            .map_err(|e| ConfigError::new("config", format!("cannot parse: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Serialises to JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("ScenarioConfig serialises")
    }

    /// Checks every field; the error names the first offending one (dotted path).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.swarm;
        pos_int("swarm.n_groups", s.n_groups)?;
        pos_int("swarm.drones_per_group", s.drones_per_group)?;
        match s.n_groups.checked_mul(s.drones_per_group) {
            Some(n) if n <= MAX_DRONES => {}
            n => {
                return Err(ConfigError::new(
                    "swarm.n_groups",
                    format!(
                        "G·M = {} × {} = {} drones exceeds the supported maximum {MAX_DRONES}",
                        s.n_groups,
                        s.drones_per_group,
                        n.map_or("overflow".to_string(), |n| n.to_string()),
                    ),
                ));
            }
        }
        positive("swarm.slot_spacing_m", s.slot_spacing_m)?;
        positive("swarm.group_spacing_m", s.group_spacing_m)?;
        pos_int("swarm.columns", s.columns)?;
        positive("swarm.column_spacing_m", s.column_spacing_m)?;
        finite3("swarm.front_center_m", &s.front_center_m)?;
        finite3("swarm.cruise_velocity_mps", &s.cruise_velocity_mps)?;
        non_negative("swarm.max_acc", s.max_acc)?;
        non_negative("swarm.max_acc_z", s.max_acc_z)?;

        positive("ts", self.ts)?;
        pos_int("horizon", self.horizon)?;
        at_most("horizon", self.horizon, MAX_HORIZON)?;
        pos_int("episode_steps", self.episode_steps)?;
        at_most("episode_steps", self.episode_steps, MAX_EPISODE_STEPS)?;
        positive("safety_radius_m", self.safety_radius_m)?;
        positive(
            "drone_collision_distance_m",
            self.drone_collision_distance_m,
        )?;
        positive("max_slot_deviation_m", self.max_slot_deviation_m)?;
        finite("min_altitude_m", self.min_altitude_m)?;
        if s.front_center_m[2] <= self.min_altitude_m {
            return Err(ConfigError::new(
                "swarm.front_center_m",
                "the swarm must start above min_altitude_m".to_string(),
            ));
        }

        self.sensor.validate()?;
        self.tracker.validate()?;
        let wd = &self.wind;
        finite3("wind.constant_mps2", &wd.constant_mps2)?;
        for (c, v) in wd.constant_mps2.iter().enumerate() {
            at_most_f(&format!("wind.constant_mps2[{c}]"), v.abs(), MAX_WIND_MPS2)?;
        }
        range("wind.random_horizontal_mps2", wd.random_horizontal_mps2)?;
        non_negative("wind.random_horizontal_mps2", wd.random_horizontal_mps2[0])?;
        at_most_f(
            "wind.random_horizontal_mps2",
            wd.random_horizontal_mps2[1],
            MAX_WIND_MPS2,
        )?;
        for (c, v) in wd.gust_sigma_mps2.iter().enumerate() {
            let f = format!("wind.gust_sigma_mps2[{c}]");
            non_negative(&f, *v)?;
            at_most_f(&f, *v, MAX_WIND_MPS2)?;
        }
        positive("wind.gust_time_constant_s", wd.gust_time_constant_s)?;
        positive("encounter_radius_m", self.encounter_radius_m)?;
        non_negative("filter.process_noise", self.filter.process_noise)?;
        positive(
            "filter.initial_velocity_std_mps",
            self.filter.initial_velocity_std_mps,
        )?;

        let r = &self.reward;
        for (name, v) in [
            ("reward.formation", r.formation),
            ("reward.proximity", r.proximity),
            ("reward.obstacle_margin_m", r.obstacle_margin_m),
            ("reward.separation", r.separation),
            ("reward.separation_distance_m", r.separation_distance_m),
            ("reward.effort", r.effort),
            ("reward.collision", r.collision),
        ] {
            non_negative(name, v)?;
        }

        let o = &self.observation;
        if o.k_neighbors > MAX_DRONES {
            return Err(ConfigError::new(
                "observation.k_neighbors",
                format!("must be ≤ {MAX_DRONES}"),
            ));
        }
        pos_int("observation.max_obstacles", o.max_obstacles)?;
        if o.max_obstacles > MAX_OBSTACLES {
            return Err(ConfigError::new(
                "observation.max_obstacles",
                format!("must be ≤ {MAX_OBSTACLES}"),
            ));
        }
        positive("observation.obstacle_range_m", o.obstacle_range_m)?;
        // The observation buffer holds N × D f32 (twice in a batch world): bound its size.
        self.dynamics.validate(self.ts)?;
        let d = self.obs_dim();
        let values = s.n_drones().saturating_mul(d);
        if values > MAX_OBS_VALUES {
            return Err(ConfigError::new(
                "observation.k_neighbors",
                format!(
                    "N × D = {} drones × {d} features = {values} observation values exceed the \
                     supported maximum {MAX_OBS_VALUES} (fewer drones or neighbours)",
                    s.n_drones()
                ),
            ));
        }

        match &self.obstacles {
            ObstaclesConfig::Explicit { obstacles } => {
                for (j, ob) in obstacles.iter().enumerate() {
                    finite3(
                        &format!("obstacles.obstacles[{j}].position_m"),
                        &ob.position_m,
                    )?;
                    finite3(
                        &format!("obstacles.obstacles[{j}].velocity_mps"),
                        &ob.velocity_mps,
                    )?;
                    validate_motion(&format!("obstacles.obstacles[{j}].motion"), &ob.motion)?;
                }
            }
            ObstaclesConfig::Random(g) => {
                if g.count[0] > g.count[1] {
                    return Err(ConfigError::new("obstacles.count", "low > high".into()));
                }
                for (name, rg) in [
                    ("obstacles.crossing_time_s", g.crossing_time_s),
                    ("obstacles.crossing_offset_m", g.crossing_offset_m),
                    ("obstacles.lateral_offset_m", g.lateral_offset_m),
                    ("obstacles.crossing_angle_deg", g.crossing_angle_deg),
                    ("obstacles.speed_mps", g.speed_mps),
                    ("obstacles.altitude_offset_m", g.altitude_offset_m),
                    ("obstacles.turn_rate_rad_s", g.turn_rate_rad_s),
                ] {
                    range(name, rg)?;
                }
                non_negative("obstacles.crossing_time_s", g.crossing_time_s[0])?;
                positive("obstacles.speed_mps", g.speed_mps[0])?;
                non_negative("obstacles.turn_rate_rad_s", g.turn_rate_rad_s[0])?;
                if g.crossing_angle_deg[0] <= 0.0 || g.crossing_angle_deg[1] >= 180.0 {
                    return Err(ConfigError::new(
                        "obstacles.crossing_angle_deg",
                        "must lie strictly inside (0, 180) so the obstacle crosses the path".into(),
                    ));
                }
                for (i, w) in g.motion_weights.iter().enumerate() {
                    non_negative(&format!("obstacles.motion_weights[{i}]"), *w)?;
                }
                if g.motion_weights.iter().sum::<f64>() <= 0.0 {
                    return Err(ConfigError::new(
                        "obstacles.motion_weights",
                        "must not all be zero".into(),
                    ));
                }
                non_negative("obstacles.accel_sigma_mps2", g.accel_sigma_mps2)?;
                unit_interval("obstacles.converge_probability", g.converge_probability)?;
                non_negative("obstacles.converge_time_jitter_s", g.converge_time_jitter_s)?;
                non_negative(
                    "obstacles.converge_point_jitter_m",
                    g.converge_point_jitter_m,
                )?;
                non_negative("obstacles.min_start_distance_m", g.min_start_distance_m)?;
            }
        }
        if o.obstacle_slots == ObstacleSlots::ScenarioOrder
            && self.max_obstacle_count() > o.max_obstacles
        {
            return Err(ConfigError::new(
                "observation.max_obstacles",
                format!(
                    "{} obstacle slots cannot hold the scenario's {} obstacles",
                    o.max_obstacles,
                    self.max_obstacle_count()
                ),
            ));
        }

        // Impossible formations: slots closer than the collision distance.
        let min_d = s.min_slot_distance();
        if min_d <= self.drone_collision_distance_m {
            return Err(ConfigError::new(
                "swarm.slot_spacing_m",
                format!(
                    "the formation puts two slots {min_d:.3} m apart, not more than \
                     drone_collision_distance_m = {}: it would start in collision \
                     (increase slot_spacing_m or group_spacing_m)",
                    self.drone_collision_distance_m
                ),
            ));
        }
        Ok(())
    }
}

// Every size that allocates is bounded, so no configuration can make an allocation fail
// (which aborts the process instead of raising an error).

/// No obstacle of the `large` presets starts closer than this to a drone, m (the `hard`
/// preset's rule: beyond the 22 m trigger zone, so every encounter is an approach).
pub const LARGE_MIN_START_DISTANCE_M: f64 = 25.0;

/// Obstacle slots of the `large` presets (the 5 of `hard`): the nearest visible obstacles.
pub const LARGE_OBSTACLE_SLOTS: usize = 5;

/// Largest supported swarm.
pub const MAX_DRONES: usize = 4096;
/// Largest supported number of obstacle slots.
pub const MAX_OBSTACLES: usize = 64;
/// Largest prediction horizon N_h, steps (the paper uses 10; the MPC's problem grows as N_h²).
pub const MAX_HORIZON: usize = 100;
/// Longest episode, steps (10⁶ steps = 27.8 h at Ts = 0.1 s; a recorded trace grows with it).
pub const MAX_EPISODE_STEPS: usize = 1_000_000;
/// Longest measurement delay, steps.
pub const MAX_DELAY_STEPS: usize = 1000;
/// Largest wind acceleration component (constant, per-episode magnitude, gust σ), m/s².
pub const MAX_WIND_MPS2: f64 = 100.0;
/// Largest observation buffer of one world, N × D values (2²⁴ f32 = 64 MiB).
pub const MAX_OBS_VALUES: usize = 1 << 24;

fn validate_motion(field: &str, m: &MotionModel) -> Result<(), ConfigError> {
    match *m {
        MotionModel::ConstantVelocity => Ok(()),
        MotionModel::ConstantTurn { turn_rate_rad_s } => {
            finite(&format!("{field}.turn_rate_rad_s"), turn_rate_rad_s)
        }
        MotionModel::RandomAccel { accel_sigma_mps2 } => {
            non_negative(&format!("{field}.accel_sigma_mps2"), accel_sigma_mps2)
        }
    }
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be finite, got {v}")))
    }
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("must be finite, got {v:?}"),
        ))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be > 0, got {v}")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be ≥ 0, got {v}")))
    }
}

fn unit_interval(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("must be in [0, 1], got {v}"),
        ))
    }
}

fn at_most_f(field: &str, v: f64, max: f64) -> Result<(), ConfigError> {
    if v <= max {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be ≤ {max}, got {v}")))
    }
}

fn pos_int(field: &str, v: usize) -> Result<(), ConfigError> {
    if v > 0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be ≥ 1".into()))
    }
}

fn at_most(field: &str, v: usize, max: usize) -> Result<(), ConfigError> {
    if v <= max {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be ≤ {max}, got {v}")))
    }
}

fn range(field: &str, r: [f64; 2]) -> Result<(), ConfigError> {
    finite(field, r[0])?;
    finite(field, r[1])?;
    if r[0] <= r[1] {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("low {} > high {}", r[0], r[1]),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_roundtrip() {
        for cfg in [
            ScenarioConfig::paper(),
            ScenarioConfig::random(),
            ScenarioConfig::hard(),
            ScenarioConfig::quadrotor(),
            ScenarioConfig::large(),
        ] {
            cfg.validate().unwrap();
            let back = ScenarioConfig::from_json(&cfg.to_json()).unwrap();
            assert_eq!(back, cfg);
        }
    }

    #[test]
    fn errors_name_the_field() {
        let mut c = ScenarioConfig::paper();
        c.ts = 0.0;
        assert_eq!(c.validate().unwrap_err().field, "ts");
        let mut c = ScenarioConfig::paper();
        c.swarm.max_acc = -1.0;
        assert_eq!(c.validate().unwrap_err().field, "swarm.max_acc");
        let mut c = ScenarioConfig::paper();
        c.sensor.noise_sigma_m = f64::NAN;
        assert_eq!(c.validate().unwrap_err().field, "sensor.noise_sigma_m");
        let mut c = ScenarioConfig::paper();
        c.swarm.slot_spacing_m = 0.2;
        assert_eq!(c.validate().unwrap_err().field, "swarm.slot_spacing_m");
        let mut c = ScenarioConfig::paper();
        c.horizon = 0;
        assert_eq!(c.validate().unwrap_err().field, "horizon");
        let mut c = ScenarioConfig::paper();
        c.observation.max_obstacles = 1;
        assert_eq!(c.validate().unwrap_err().field, "observation.max_obstacles");
        let mut c = ScenarioConfig::paper();
        if let ObstaclesConfig::Explicit { obstacles } = &mut c.obstacles {
            obstacles[1].velocity_mps[0] = f64::INFINITY;
        }
        assert_eq!(
            c.validate().unwrap_err().field,
            "obstacles.obstacles[1].velocity_mps"
        );
    }

    #[test]
    fn disturbance_fields_are_validated_by_name() {
        type Edit = Box<dyn Fn(&mut ScenarioConfig)>;
        let cases: Vec<(&str, Edit)> = vec![
            (
                "wind.gust_sigma_mps2[1]",
                Box::new(|c| c.wind.gust_sigma_mps2[1] = -0.1),
            ),
            (
                "wind.gust_sigma_mps2[2]",
                Box::new(|c| c.wind.gust_sigma_mps2[2] = f64::NAN),
            ),
            (
                "wind.gust_sigma_mps2[0]",
                Box::new(|c| c.wind.gust_sigma_mps2[0] = 1e9),
            ),
            (
                "wind.gust_time_constant_s",
                Box::new(|c| c.wind.gust_time_constant_s = 0.0),
            ),
            (
                "wind.constant_mps2",
                Box::new(|c| c.wind.constant_mps2[0] = f64::INFINITY),
            ),
            (
                "wind.constant_mps2[2]",
                Box::new(|c| c.wind.constant_mps2[2] = -1e3),
            ),
            (
                "wind.random_horizontal_mps2",
                Box::new(|c| c.wind.random_horizontal_mps2 = [1.0, 0.5]),
            ),
            (
                "wind.random_horizontal_mps2",
                Box::new(|c| c.wind.random_horizontal_mps2 = [-1.0, 0.5]),
            ),
            (
                "sensor.dropout_probability",
                Box::new(|c| c.sensor.dropout_probability = 1.5),
            ),
            (
                "sensor.dropout_probability",
                Box::new(|c| c.sensor.dropout_probability = f64::NAN),
            ),
            (
                "sensor.dropout_mean_steps",
                Box::new(|c| c.sensor.dropout_mean_steps = 0.5),
            ),
            (
                "sensor.delay_steps",
                Box::new(|c| c.sensor.delay_steps = MAX_DELAY_STEPS + 1),
            ),
            (
                "encounter_radius_m",
                Box::new(|c| c.encounter_radius_m = 0.0),
            ),
        ];
        for (field, set) in cases {
            let mut c = ScenarioConfig::hard();
            set(&mut c);
            assert_eq!(c.validate().unwrap_err().field, field);
        }
        let mut c = ScenarioConfig::hard();
        if let ObstaclesConfig::Random(g) = &mut c.obstacles {
            g.converge_probability = -0.1;
        }
        assert_eq!(
            c.validate().unwrap_err().field,
            "obstacles.converge_probability"
        );
        // The hard preset needs its five observation slots.
        let mut c = ScenarioConfig::hard();
        c.observation.max_obstacles = 3;
        assert_eq!(c.validate().unwrap_err().field, "observation.max_obstacles");
    }

    #[test]
    fn defaults_leave_disturbances_off_and_old_json_parses() {
        for c in [ScenarioConfig::paper(), ScenarioConfig::random()] {
            assert!(!c.wind.on() && !c.sensor.dropouts_on() && c.sensor.delay_steps == 0);
        }
        let h = ScenarioConfig::hard();
        assert!(h.wind.on() && h.wind.gust_on() && h.sensor.dropouts_on());
        // A config written before these fields existed still parses, to the same defaults.
        let old = r#"{"sensor": {"noise_sigma_m": 0.1}}"#;
        assert_eq!(
            ScenarioConfig::from_json(old).unwrap(),
            ScenarioConfig::paper()
        );
    }

    #[test]
    fn large_is_a_grid_of_diamonds_with_scaled_obstacles() {
        let c = ScenarioConfig::large();
        assert_eq!(c.n_drones(), 1200);
        assert_eq!((c.swarm.columns, c.swarm.drones_per_group), (15, 4));
        let ObstaclesConfig::Random(r) = &c.obstacles else {
            panic!("random obstacles")
        };
        // 20 rows 10 m apart, 15 columns 10 m apart.
        assert_eq!(r.crossing_offset_m, [-4.0, 194.0]);
        assert_eq!(r.lateral_offset_m, [-71.5, 71.5]);
        assert_eq!(r.count, [10, 30]);
        // A constant-size observation: the 5 nearest obstacles, the subgroup's grid position.
        assert_eq!(c.observation.max_obstacles, LARGE_OBSTACLE_SLOTS);
        assert_eq!(c.observation.obstacle_slots, ObstacleSlots::Nearest);
        assert_eq!(
            c.observation.subgroup_feature,
            SubgroupFeature::GridPosition
        );
        for g in [3, 30, 300, 1000] {
            let c = ScenarioConfig::large_with(g);
            assert_eq!(c.observation.obs_dim(g), 87);
            assert_eq!(c.state_obstacle_slots(), c.max_obstacle_count().max(5));
            c.validate().unwrap();
        }
        assert_eq!(c.state_obstacle_slots(), 30);
        // The paper's swarm gets the default generator: `large_with(3)` is `random` but for
        // the observation and the start-distance rule.
        let mut l3 = ScenarioConfig::large_with(3);
        l3.observation = ObservationConfig::default();
        let ObstaclesConfig::Random(r3) = &mut l3.obstacles else {
            panic!("random obstacles")
        };
        assert_eq!(r3.min_start_distance_m, LARGE_MIN_START_DISTANCE_M);
        r3.min_start_distance_m = 0.0;
        assert_eq!(l3, ScenarioConfig::random());
        assert_eq!(ScenarioConfig::large_with(30).swarm.columns, 4);
        let mut c = ScenarioConfig::paper();
        c.swarm.columns = 0;
        assert_eq!(c.validate().unwrap_err().field, "swarm.columns");
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let err = ScenarioConfig::from_json(r#"{"tss": 0.1}"#).unwrap_err();
        assert!(err.reason.contains("tss"), "{err}");
    }
}
