//! What the swarm senses of the obstacles and how it tracks them (data only; the sensor
//! models are `sensing::sensor`, the tracker `sensing::tracker`).

use serde::{Deserialize, Serialize};

use super::{
    at_most, at_most_f, finite, non_negative, pos_int, positive, unit_interval, MAX_DELAY_STEPS,
};
use crate::error::ConfigError;

/// Obstacle sensing (SPEC §1, §3), with optional dropouts and measurement delay of the
/// tracker's input (disturbances; off by default).
///
/// `model` says what a measurement is:
/// - `position` (the default, SPEC §3): each obstacle's true position plus Gaussian noise
///   σ = `noise_sigma_m` per axis, labelled with the obstacle it belongs to; one
///   constant-velocity Kalman filter per obstacle takes it.
/// - `range_bearing`: every live drone scans the obstacles in its field of view
///   ([`RangeBearingConfig`]), with missed detections and clutter; measurements carry no
///   identity, and the multi-target tracker of [`TrackerConfig`] associates them.
///
/// Dropouts are a two-state Markov chain, one uniform draw per step from the episode's own
/// `Tracker` stream (no draws when off) for each obstacle (`position`) or each drone's scan
/// (`range_bearing`: the whole scan is lost): after a received measurement the next one is
/// lost with `dropout_probability`; a dropout continues with probability
/// 1 − 1/`dropout_mean_steps`, so bursts are geometric with mean `dropout_mean_steps` steps
/// and the long-run lost fraction is p·L / (1 + p·L). A lost measurement means the filter
/// only predicts that step. The first measurement (at reset) is always received.
///
/// Delay: the measurement delivered at step k is of the obstacle's true position at step
/// k − `delay_steps` (plus noise); the filter takes it as current (it does not know the
/// delay), so on a constant-velocity target its estimate lags by `delay_steps`·Ts·v. Before
/// the episode (k − d < 0) the history is the straight-line extrapolation p(0) + (k − d)·Ts·v(0).
/// With `range_bearing` the sensing drone is where it is now and the obstacle where it was
/// d steps ago (the geometry of the field of view and the noise are those of now).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// What a measurement is (`position` by default).
    pub model: SensorModel,
    /// σ of the additive Gaussian noise on each measured obstacle coordinate, m (0 allowed;
    /// `position` only).
    pub noise_sigma_m: f64,
    /// Probability that a dropout starts at a step after a received measurement, in [0, 1].
    pub dropout_probability: f64,
    /// Mean length of a dropout burst, steps (≥ 1; 1 = isolated single-step losses).
    pub dropout_mean_steps: f64,
    /// d, age of every delivered measurement, steps (0 = current).
    pub delay_steps: usize,
    /// The per-drone sensor (read when `model` is `range_bearing`).
    pub range_bearing: RangeBearingConfig,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            model: SensorModel::Position,
            noise_sigma_m: 0.1,
            dropout_probability: 0.0,
            dropout_mean_steps: 1.0,
            delay_steps: 0,
            range_bearing: RangeBearingConfig::default(),
        }
    }
}

/// What a measurement is ([`SensorConfig`]).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SensorModel {
    /// Each obstacle's position plus noise, labelled (SPEC §3).
    Position,
    /// Per-drone range, azimuth and elevation with a field of view, misses and clutter;
    /// unlabelled.
    RangeBearing,
}

impl SensorConfig {
    /// True when measurements can be lost.
    pub fn dropouts_on(&self) -> bool {
        self.dropout_probability > 0.0
    }

    /// True when the multi-target tracker runs (`range_bearing`).
    pub fn tracks(&self) -> bool {
        self.model == SensorModel::RangeBearing
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        non_negative("sensor.noise_sigma_m", self.noise_sigma_m)?;
        unit_interval("sensor.dropout_probability", self.dropout_probability)?;
        finite("sensor.dropout_mean_steps", self.dropout_mean_steps)?;
        if self.dropout_mean_steps < 1.0 {
            return Err(ConfigError::new(
                "sensor.dropout_mean_steps",
                format!("must be ≥ 1 step, got {}", self.dropout_mean_steps),
            ));
        }
        at_most("sensor.delay_steps", self.delay_steps, MAX_DELAY_STEPS)?;
        self.range_bearing.validate()
    }
}

/// One drone's range–bearing sensor (`sensor.model = range_bearing`).
///
/// Frame: centred on the drone, axes parallel to the world's (a level-stabilised, gimballed
/// sensor whose azimuth zero follows the drone's heading: the velocity direction on the point
/// mass, body x on the quadrotor). A scan sees an obstacle when its centre is within
/// `max_range_m`, within ±`fov_deg`/2 of the heading in azimuth and within
/// ±`fov_elevation_deg`/2 of the horizontal in elevation; each seen obstacle is detected with
/// probability `p_detect` and measured as (range, azimuth, elevation) with independent
/// Gaussian errors of σ `range_sigma_m`, `azimuth_sigma_deg`, `elevation_sigma_deg`. Clutter:
/// a Poisson number (mean `clutter_rate`) of false measurements per drone and scan, uniform
/// in the sensed volume (the spherical sector above). A measurement carries neither the
/// obstacle it came from nor whether it is clutter.
///
/// Defaults: a scanning lidar class sensor (Livox Mid-360: 360° × 59° field of view, 40 m at
/// 10 % and 70 m at 80 % reflectivity, 2 cm range and 0.15° angular precision), degraded to
/// what the centre of a small drone's return cloud gives: 60 m, σ 0.1 m and 0.5°, 90 %
/// detections, one false return per drone and scan.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RangeBearingConfig {
    /// Largest range at which an obstacle is sensed, m.
    pub max_range_m: f64,
    /// Full azimuth width of the field of view about the heading, degrees (360 = all round).
    pub fov_deg: f64,
    /// Full elevation width of the field of view about the horizontal, degrees (180 = all).
    pub fov_elevation_deg: f64,
    /// σ of the range error, m.
    pub range_sigma_m: f64,
    /// σ of the azimuth error, degrees.
    pub azimuth_sigma_deg: f64,
    /// σ of the elevation error, degrees.
    pub elevation_sigma_deg: f64,
    /// Probability that an obstacle in the field of view is detected in a scan, in [0, 1].
    pub p_detect: f64,
    /// Mean number of clutter measurements per drone and scan (Poisson), ≥ 0.
    pub clutter_rate: f64,
}

impl Default for RangeBearingConfig {
    fn default() -> Self {
        Self {
            max_range_m: 60.0,
            fov_deg: 360.0,
            fov_elevation_deg: 60.0,
            range_sigma_m: 0.1,
            azimuth_sigma_deg: 0.5,
            elevation_sigma_deg: 0.5,
            p_detect: 0.9,
            clutter_rate: 1.0,
        }
    }
}

/// Largest clutter rate accepted, per drone and scan.
pub const MAX_CLUTTER_RATE: f64 = 100.0;

impl RangeBearingConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let f = |n: &str| format!("sensor.range_bearing.{n}");
        positive(&f("max_range_m"), self.max_range_m)?;
        positive(&f("fov_deg"), self.fov_deg)?;
        if self.fov_deg > 360.0 {
            return Err(ConfigError::new(
                f("fov_deg"),
                format!("must be in (0, 360], got {}", self.fov_deg),
            ));
        }
        positive(&f("fov_elevation_deg"), self.fov_elevation_deg)?;
        if self.fov_elevation_deg > 180.0 {
            return Err(ConfigError::new(
                f("fov_elevation_deg"),
                format!("must be in (0, 180], got {}", self.fov_elevation_deg),
            ));
        }
        non_negative(&f("range_sigma_m"), self.range_sigma_m)?;
        non_negative(&f("azimuth_sigma_deg"), self.azimuth_sigma_deg)?;
        non_negative(&f("elevation_sigma_deg"), self.elevation_sigma_deg)?;
        unit_interval(&f("p_detect"), self.p_detect)?;
        non_negative(&f("clutter_rate"), self.clutter_rate)?;
        if self.clutter_rate > MAX_CLUTTER_RATE {
            return Err(ConfigError::new(
                f("clutter_rate"),
                format!("must be ≤ {MAX_CLUTTER_RATE}, got {}", self.clutter_rate),
            ));
        }
        Ok(())
    }

    /// True when the field of view is all round in azimuth (the heading then plays no part).
    pub fn all_round(&self) -> bool {
        self.fov_deg >= 360.0
    }

    /// Half the azimuth width, rad.
    pub fn half_azimuth_rad(&self) -> f64 {
        0.5 * self.fov_deg.to_radians()
    }

    /// Half the elevation width, rad.
    pub fn half_elevation_rad(&self) -> f64 {
        0.5 * self.fov_elevation_deg.to_radians()
    }

    /// The measurement covariance diag(σ_r², σ_az², σ_el²) in (m², rad², rad²).
    pub fn sigmas(&self) -> [f64; 3] {
        [
            self.range_sigma_m,
            self.azimuth_sigma_deg.to_radians(),
            self.elevation_sigma_deg.to_radians(),
        ]
    }
}

/// The multi-target tracker run with `range_bearing` sensing: one constant-velocity Kalman
/// filter per track (the [`super::FilterConfig`] process noise and initial velocity σ), fed
/// with converted measurements (each scan's range–bearing measurement turned into a world
/// position with its linearised covariance), global-nearest-neighbour association per scan
/// by an optimal assignment, two-point track initiation, M-of-N confirmation (or a track
/// score, [`Confirmation`]) and deletion after a run of misses.
///
/// Defaults: the 99 % gate of a 3-D innovation (χ²₃ = 11.34); confirmation on 3 hits in the
/// last 4 steps (a clutter-born track needs a clutter pair within the velocity gate and then
/// one more clutter point inside its gate; with single-point initiation two more within
/// 0.3 s); a confirmed track coasts 1 s (10 steps) without a hit before it is deleted — the
/// longest outage the default dropouts produce with probability ≥ 0.999.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Gate on the squared Mahalanobis distance of an innovation (3 degrees of freedom).
    pub gate_chi2: f64,
    /// M: hits needed within the last N steps to confirm a track.
    pub confirm_hits: usize,
    /// N: the window of the M-of-N confirmation, steps (≤ 32).
    pub confirm_window: usize,
    /// A confirmed track with no hit for this many consecutive steps is deleted.
    pub max_coast_steps: usize,
    /// Two tracks whose states (position and velocity) are closer than this squared
    /// Mahalanobis distance (6 degrees of freedom, summed covariances) are one target: the
    /// younger is deleted.
    pub merge_chi2: f64,
    /// The most tracks kept at once (tentative and confirmed); an unassigned measurement
    /// starts no track beyond it.
    pub max_tracks: usize,
    /// How a measurement in no track's gate starts a track.
    pub initiation: Initiation,
    /// With [`Initiation::TwoPoint`]: the fastest target the velocity gate admits, m/s
    /// (default 30: twice the fastest obstacle the presets' generators draw, 15 m/s).
    pub max_speed_mps: f64,
    /// Two tracks whose estimated positions (world frame) are closer than this, m, are one
    /// target whatever their covariances and velocities: of the two, a tentative one is
    /// deleted before a confirmed one, and of two of a kind the younger (larger id). 0 (the
    /// default) turns the test off. A target in view of many drones puts a fraction 1 − P_G
    /// of their measurements outside its gate every step (1 % at the default gate: ≈ 2 a
    /// step for 200 drones); paired, they start second tracks, and once each is updated by
    /// dozens of measurements a step the two are too confident for `merge_chi2` to join, so
    /// swarms of 120 and 1,200 drones carry duplicate tracks and ID switches; 1 m removes
    /// nearly all (docs/field.md, "Large swarms"). Two obstacles that pass closer than it
    /// lose one of their tracks: the obstacle left without one is tracked again, under a new
    /// id, once they separate.
    pub merge_distance_m: f64,
    /// How a tentative track is confirmed and deleted.
    pub confirmation: Confirmation,
    /// With [`Confirmation::Score`]: the score (nats) that confirms a tentative track (Wald's upper
    /// threshold ln((1 − β)/α); the default 9.2 is α = 10⁻⁴ false tracks confirmed, β = 1 %
    /// real ones lost).
    pub score_confirm: f64,
    /// With [`Confirmation::Score`]: the score (nats) at which a tentative track is deleted (Wald's
    /// lower threshold ln(β/(1 − α)); the default −4.6 is the same α and β).
    pub score_delete: f64,
}

/// How the tracker confirms and deletes a tentative track ([`TrackerConfig::confirmation`]).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Confirmation {
    /// Confirmed once `confirm_hits` of the last `confirm_window` steps had a hit, deleted
    /// once it no longer can. Counts steps, not observers: where hundreds of drones overlap,
    /// their clutter in a tentative track's gate confirms it as readily as a target. The
    /// default.
    #[default]
    MOfN,
    /// A sequential track score, the log-likelihood ratio of target against clutter
    /// (Blackman & Popoli, *Design and Analysis of Modern Tracking Systems*, 1999, §6.2),
    /// summed over the scans of every drone whose field of view holds the track's estimated
    /// position: a hit adds ln P_D − ln λ − ½ ln|2πS| − ½ νᵀS⁻¹ν, a miss ln(1 − P_D), with
    /// P_D = `p_detect` and λ the clutter density of one scan (`clutter_rate`, at least
    /// [`SCORE_MIN_CLUTTER_RATE`], over the sensed volume). The track starts at score 0, is
    /// deleted once its score falls to `score_delete` (a sequential probability ratio test)
    /// or after `max_coast_steps` steps without a hit, and confirmed at the end of a step
    /// once its score has reached `score_confirm` and it has the M-of-N hits as well (so that
    /// a confirmed track's velocity rests on M steps of measurements); a confirmed track is
    /// deleted as under M-of-N. A clutter track
    /// in view of many drones collects a miss from nearly every one and dies in its first
    /// step, while a target collects hits from nearly every one.
    Score,
}

/// The least clutter rate (per drone and scan) [`Confirmation::Score`] assumes, so that a hit
/// without clutter (`clutter_rate` 0) adds a finite score.
pub const SCORE_MIN_CLUTTER_RATE: f64 = 0.01;

/// How the tracker starts a track ([`TrackerConfig::initiation`]).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Initiation {
    /// A tentative track from each measurement in no track's gate, at the measured position
    /// with the velocity unknown (σ = `filter.initial_velocity_std_mps` per axis).
    SinglePoint,
    /// Two-point differencing (Bar-Shalom, Willett & Tian, *Tracking and Data Fusion*, 2011,
    /// §3.2): a measurement in no track's gate is held as a candidate for one step; a
    /// measurement of the next step that lies in no track's gate and within the velocity gate
    /// of a candidate — ‖z − z_c‖ ≤ `max_speed_mps`·Ts + √(gate_chi2·(tr R + tr R_c)) —
    /// starts a tentative track with two hits, at z with the velocity (z − z_c)/Ts and the
    /// pair's covariance (position R; velocity (R + R_c)/Ts²; cross term R/Ts). Clutter,
    /// uniform over the sensed volume, seldom forms a pair, so far fewer tentative tracks
    /// are born and carried. The default.
    #[default]
    TwoPoint,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            gate_chi2: 11.34,
            confirm_hits: 3,
            confirm_window: 4,
            max_coast_steps: 10,
            merge_chi2: 2.0,
            max_tracks: 128,
            initiation: Initiation::TwoPoint,
            max_speed_mps: 30.0,
            merge_distance_m: 0.0,
            confirmation: Confirmation::MOfN,
            score_confirm: 9.2,
            score_delete: -4.6,
        }
    }
}

/// The longest M-of-N window (the hit history is a 32-bit mask).
pub const MAX_CONFIRM_WINDOW: usize = 32;
/// The largest `merge_distance_m`, m (the tracker looks for merges among tracks this close).
pub const MAX_MERGE_DISTANCE_M: f64 = 10.0;
/// The most tracks a tracker may keep.
pub const MAX_TRACKS: usize = 4096;

impl TrackerConfig {
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        positive("tracker.gate_chi2", self.gate_chi2)?;
        pos_int("tracker.confirm_window", self.confirm_window)?;
        at_most(
            "tracker.confirm_window",
            self.confirm_window,
            MAX_CONFIRM_WINDOW,
        )?;
        pos_int("tracker.confirm_hits", self.confirm_hits)?;
        at_most(
            "tracker.confirm_hits",
            self.confirm_hits,
            self.confirm_window,
        )?;
        pos_int("tracker.max_coast_steps", self.max_coast_steps)?;
        non_negative("tracker.merge_chi2", self.merge_chi2)?;
        pos_int("tracker.max_tracks", self.max_tracks)?;
        positive("tracker.max_speed_mps", self.max_speed_mps)?;
        non_negative("tracker.merge_distance_m", self.merge_distance_m)?;
        at_most_f(
            "tracker.merge_distance_m",
            self.merge_distance_m,
            MAX_MERGE_DISTANCE_M,
        )?;
        positive("tracker.score_confirm", self.score_confirm)?;
        if !(self.score_delete < 0.0 && self.score_delete.is_finite()) {
            return Err(ConfigError::new(
                "tracker.score_delete",
                format!("must be finite and negative, got {}", self.score_delete),
            ));
        }
        at_most("tracker.max_tracks", self.max_tracks, MAX_TRACKS)
    }
}
