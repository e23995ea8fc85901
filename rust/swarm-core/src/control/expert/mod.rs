//! The hybrid PSO-MPC expert (SPEC §4): one implementation, used both as the closed-loop
//! controller of [`run_episode`] and as a policy ([`Expert::act`]) over a [`SwarmEnv`].
//!
//! Each control step, in this order: (1) the filters have been updated with this step's
//! measurement (by the world); (2) trigger check; (3) PSO if scheduled; (4) references;
//! (5) MPC per drone; (6) repulsion and return terms added, saturation; on a quadrotor
//! scenario with `quadrotor_shield`, the [`SafetyShield`] over the commands (its look-ahead
//! modelling the flight controller's lag); (7) the env applies the input. The controller reads its own drones' states and the filters' estimates, never
//! the true obstacle states.
//!
//! What differs between the two variants (`variant`) is a `Planner`
//! (`PaperPlanner`, `AdaptivePlanner`, in `control/expert/planner.rs`): the dimension and bounds of
//! Δc, the PSO fitness, how the plan becomes references and where the return pulls to. The
//! controller below runs the steps once for both, through the `AnyPlanner` enum (static
//! dispatch). Variants and ablations (`ablation`) are selected by configuration:
//! * `paper` (§4.2): Δc_g ∈ R² per subgroup, PSO per obstacle (the one nearest the front
//!   subgroup has priority), eq. 7 fitness over the front subgroup only, the front climbs by
//!   H_clear while it is within d_trig, references ramp from the unshifted slot (eq. 8).
//! * `adaptive` (§4.3): Δc_g ∈ R³ for every subgroup (xy ±8 m, z ∈ [0, 6] m), penalty over
//!   every drone and every obstacle over N_p steps, references ramp from the currently
//!   commanded shift to the new one in N_h steps (so a held shift is fully realised).
//! * `no_prediction`: the filters' current estimates are used as if static in the fitness.
//! * `no_pso`: the MPC tracks the nominal slots; the climb rule and repulsion act.
//! * `repulsion_only`: a formation PD law plus repulsion; no MPC, no PSO.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::DynamicsModel;
use crate::control::mpc::{
    FastMpcModel, Mpc, MpcError, MpcParams, MpcSolver, MpcSolverKind, MpcStatus,
};
use crate::control::pso::{Pso, PsoError, PsoParams};
use crate::control::repulsion;
use crate::control::shield::{SafetyShield, ShieldConfig};
use crate::env::metrics::ControllerReport;
use crate::env::{Status, SwarmEnv};
use crate::error::{ConfigError, EnvError};
use crate::world::dynamics::saturate;
use crate::world::World;

mod batch;
pub mod bench;
mod planner;
mod turn;
pub use batch::BatchExpert;
use planner::{AnyPlanner, Dims, Search, Situation};
use turn::{TurnAnchor, TurnRate};

/// Swarm size from which the drone–drone repulsion uses a spatial hash instead of all pairs.
const GRID_MIN_DRONES: usize = 48;

/// Which reading of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Paper,
    Adaptive,
}

/// How the PSO searches the subgroup shifts Δc = (Δc_1, …, Δc_G).
///
/// The fitness (eq. 7 and its adaptive reading) is separable by subgroup: f(Δc) = Σ_g f_g(Δc_g)
/// with f_g = ‖Δc_g‖² (weighted) + W·Σ over subgroup g's penalty terms (every term involves one
/// drone, so one subgroup's shift). So min f = Σ_g min f_g, and the G-subgroup problem is G
/// independent DIM-dimensional ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PsoDecomposition {
    /// `joint` up to [`AUTO_JOINT_MAX_GROUPS`] subgroups (so the paper's 3 subgroups, and every
    /// preset but `large`, fly exactly as before), `per_group` above.
    Auto,
    /// One PSO over all DIM·G coordinates (the paper's reading; its 30 × 40 budget was set for
    /// 6–9 dimensions and does not grow with G).
    Joint,
    /// The trigger rule applied to each subgroup's own problem (exact without separation
    /// terms, where the fitness is a sum of one part per subgroup; with a positive
    /// `subgroup_separation_m` a subgroup's part sees the subgroups searched before it at their new shifts and the
    /// later ones at their held shifts: one Gauss–Seidel sweep, an approximation of the joint
    /// search). On a PSO step, subgroup g with
    /// f_g(0) = 0 (no penalty term, or none active at 0) takes Δc_g = 0, f_g's exact
    /// minimiser; otherwise, on an onset or when its held Δc_g is in conflict (f_g's penalty >
    /// 0), it gets its own PSO run (same settings, seeded with its held Δc_g and 0, subgroups
    /// in order on the one random stream); otherwise it keeps its held Δc_g. A step's PSO cost
    /// is then linear in the number of subgroups in conflict, not G × (DIM·G).
    PerGroup,
}

/// Largest number of subgroups [`PsoDecomposition::Auto`] searches jointly.
pub const AUTO_JOINT_MAX_GROUPS: usize = 3;

impl PsoDecomposition {
    /// Whether a swarm of `n_groups` subgroups is searched per subgroup.
    pub fn per_group(self, n_groups: usize) -> bool {
        match self {
            Self::Auto => n_groups > AUTO_JOINT_MAX_GROUPS,
            Self::Joint => false,
            Self::PerGroup => true,
        }
    }
}

/// Parts switched off (SPEC §4.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ablation {
    None,
    NoPrediction,
    NoPso,
    RepulsionOnly,
}

/// Parameters of the expert. Units: m, s, m/s².
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExpertConfig {
    pub variant: Variant,
    pub ablation: Ablation,
    /// d_trig: horizontal distance of any drone to an obstacle estimate that triggers, m.
    pub trigger_distance_m: f64,
    pub pso: PsoParams,
    /// How the PSO searches Δc: `"auto"` (default: `"joint"` up to 3 subgroups, `"per_group"`
    /// above), `"joint"` or `"per_group"` ([`PsoDecomposition`]).
    pub pso_decomposition: PsoDecomposition,
    /// Bound of each horizontal shift component |Δc_x|, |Δc_y|, m.
    pub shift_bound_xy_m: f64,
    /// Bounds of the vertical shift Δc_z (adaptive), m.
    pub shift_bounds_z_m: [f64; 2],
    /// Weight of Δc_z² relative to the horizontal terms in the adaptive fitness.
    pub vertical_cost_weight: f64,
    /// d_min of eq. 7, m.
    pub d_min_m: f64,
    /// W, penalty weight of eq. 7.
    pub penalty_weight: f64,
    /// H_clear, the paper variant's climb of the front subgroup, m.
    pub climb_height_m: f64,
    /// N_p, the adaptive variant's prediction horizon of the fitness, steps.
    pub prediction_steps: usize,
    /// Steps without any obstacle in the trigger zone before the return (eq. 13) starts.
    pub return_threshold_steps: usize,
    /// β of eq. 13.
    pub return_gain: f64,
    /// Adaptive: largest speed at which the return ramps the commanded shift back to 0, m/s
    /// (the ramp then lasts max(N_h, ‖Δc‖/rate) steps, so the MPC's short horizon does not
    /// overshoot a large climb on the way down).
    pub return_shift_rate_mps: f64,
    /// The return ends when every drone is within this distance of its nominal slot, m.
    pub return_tolerance_m: f64,
    /// Drone–drone repulsion: k_rep, and the distance below which it acts, m (SPEC §4.1:
    /// 8 and 1.5 m, the paper variant's and `adaptive_legacy`'s values; the adaptive
    /// variant's defaults are 30 and 3 m — subgroups dodging at different rates on different
    /// axes can pass through each other's space, which the fitness's separation terms see
    /// only in the references). With
    /// `clamp_repulsion_to_spacing` it acts below at most 0.9 × the formation's smallest
    /// nominal drone spacing.
    pub k_rep: f64,
    pub repulsion_distance_m: f64,
    /// Drone–obstacle repulsion: k_obs, and the margin beyond the safety radius, m.
    pub k_obs: f64,
    pub obstacle_margin_m: f64,
    /// MPC weights: Q = diag(q_pos·I, q_vel·I), R = r·I.
    pub q_pos: f64,
    pub q_vel: f64,
    pub r: f64,
    /// Formation PD gains of `repulsion_only`: u = kp·(slot − p) + kd·(v_c − v).
    pub pd_kp: f64,
    pub pd_kd: f64,
    /// Commanded u_z above which the front subgroup counts as responding, m/s².
    pub response_threshold_mps2: f64,
    /// MPC backend: `"fast"` (default, exact structure-exploiting solver, [`crate::control::mpc::fast`])
    /// or `"clarabel"` (the interior-point reference). Both solve the same QP (eq. 10–12).
    pub mpc_solver: MpcSolverKind,
    // -- Adaptive variant only; the paper variant ignores these fields. Each has an "off"
    // value that reproduces the expert without that mechanism, bit for bit
    // ([`ExpertConfig::adaptive_legacy`] turns them all off).
    /// Time-to-conflict trigger, s (0 = off: the trigger zone is d_trig alone). An obstacle
    /// estimate also counts as in the zone when, extrapolated at constant velocity relative to
    /// a live drone moving at the cruise velocity, its closest approach lies within this time
    /// and comes closer than `trigger_conflict_distance_m` (3-D).
    pub trigger_time_s: f64,
    /// Miss distance below which a predicted closest approach is a conflict, m (used by the
    /// time-to-conflict trigger and by `release_when_clear`).
    pub trigger_conflict_distance_m: f64,
    /// k of the uncertainty margin: the fitness keeps d_min + k·σ_j(l) from obstacle j at
    /// prediction step l, σ_j(l) the square root of the largest eigenvalue of the filter's
    /// l-step position-prediction covariance, m (0 = off: d_min for every term).
    pub uncertainty_margin_sigmas: f64,
    /// Predict from the estimate moved forward by the sensor's measurement delay
    /// (`sensor.delay_steps` of the scenario, which the tracker is told): the filter's
    /// estimate describes the obstacle `delay_steps` steps ago. Used by the trigger, the
    /// fitness and the obstacle repulsion (false = off: the estimate is taken as current).
    pub compensate_sensor_delay: bool,
    /// An obstacle within d_trig that is moving away from every drone it is near (range
    /// increasing) and farther than `trigger_conflict_distance_m` from each no longer holds
    /// the avoidance period, so the return starts once the conflict is past rather than once
    /// the obstacle has left the d_trig disc (false = off).
    pub release_when_clear: bool,
    /// While avoiding with a held non-zero plan whose penalty is 0, re-run the PSO every this
    /// many steps (seeded with the held plan, so the fitness never gets worse) to shrink the
    /// shift to the smallest that keeps the margin (0 = off: PSO only on onset or conflict).
    pub replan_interval_steps: usize,
    /// c of the manoeuvre margin: the fitness keeps a further min(c·½·â_j·t_l², cap) from
    /// obstacle j at prediction time t_l = l·Ts, â_j the magnitude of an exponential average
    /// (time constant 0.5 s) of the change of the filter's velocity estimate per second, m/s²
    /// — the constant-velocity prediction's drift from a turning or accelerating obstacle
    /// (0 = off).
    pub manoeuvre_margin_gain: f64,
    /// The cap of the manoeuvre margin, m.
    pub manoeuvre_margin_max_m: f64,
    /// Turn-aware prediction: the trigger, the fitness and the delay compensation extrapolate
    /// each estimate along a horizontal constant-rate turn at ω̂_j, the averaged (0.5 s)
    /// heading rate of the filter's velocity estimate, instead of a straight line
    /// (`control/expert/turn.rs`; false = off: constant velocity, eq. 4).
    pub turn_prediction: bool,
    /// N_s of the fitness's tracking model, steps (0 = off: the legacy model, the reference
    /// ramping linearly to the candidate in N_h steps and the tracking error decaying
    /// linearly). With N_s > 0 each drone's predicted path is the cubic Hermite from its
    /// current position and velocity relative to its slot to rest at the candidate shift
    /// N_s steps ahead: a shift takes time to start and a drone moving one way must brake
    /// before it can dodge the other way.
    pub settle_steps: usize,
    /// d_sep of the fitness's subgroup-separation terms, m (0 = off): every pair of drones
    /// of two subgroups keeps its references ≥ d_sep apart while both subgroups ramp to the
    /// candidate shifts, so a plan cannot move a subgroup into its neighbour's space.
    pub subgroup_separation_m: f64,
    /// Dropout-aware tracking: while an obstacle's measurements are lost (the scenario's
    /// `sensor` dropouts; the tracker knows when a detection is missing), its manoeuvre
    /// estimates â_j and ω̂_j are held at their values of the last measurement instead of
    /// decaying to 0 with the filter's frozen velocity, and with `turn_prediction` its
    /// prediction continues the turn from the estimate at that measurement instead of from
    /// the filter's straight-line prediction (`control/expert/turn.rs`, `TurnAnchor`; false = off).
    pub coast_through_dropouts: bool,
    /// κ of the plan-consistency cost (0 = off): when the held plan has come into conflict
    /// (not on an onset, not in a re-plan) and the PSO searches again, a candidate also
    /// costs κ·Σ_g ‖Δc_g − held_g‖² (weighted like the shift cost), so the plan leaves the
    /// held dodge for another (the other side, a climb) only when that is better by more
    /// than the cost of changing course — the fitness's settling model alone makes any
    /// reversal look as cheap as going on.
    pub plan_consistency_weight: f64,
    /// The drone–drone repulsion acts below min(`repulsion_distance_m`, 0.9 × the formation's
    /// smallest nominal drone spacing), so a formation is never pushed apart by its own
    /// spacing (a polygon of 8 drones at 3 m has 2.3 m sides; false = off:
    /// `repulsion_distance_m` as given, the paper variant's and `adaptive_legacy`'s).
    pub clamp_repulsion_to_spacing: bool,
    /// On a quadrotor scenario (`dynamics.model = quadrotor`, which tracks the commanded
    /// accelerations with its flight controller's lag): each drone's MPC starts from its
    /// state predicted this far ahead with the acceleration it achieved in the last step,
    /// relative to the references (which move on at v_c meanwhile): p + (v − v_c)·τ + a·τ²/2
    /// and v + a·τ (a Smith predictor for the inner loop), s; 0 = off.
    /// Unused on the point mass.
    pub quadrotor_lag_s: f64,
    /// On a quadrotor scenario: the MPC's effort weight R in place of `r` (smoother commands,
    /// which the attitude loop can follow). Unused on the point mass.
    pub quadrotor_r: f64,
    /// On a quadrotor scenario: a [`SafetyShield`] as the controller's last stage (after
    /// saturation), so each drone's command keeps its predicted distance to every obstacle
    /// estimate and neighbour above the shield's margins over its look-ahead — with the
    /// shield's `actuator_lag_s` modelling the flight controller's lag (`null` = off; a JSON
    /// object takes [`ShieldConfig`]'s own defaults for the fields it leaves out, not this
    /// stage's). Unused on the point mass.
    pub quadrotor_shield: Option<ShieldConfig>,
}

impl Default for ExpertConfig {
    /// The adaptive variant (ours, SPEC §4.3).
    fn default() -> Self {
        Self {
            variant: Variant::Adaptive,
            ablation: Ablation::None,
            trigger_distance_m: 22.0,
            pso: PsoParams::default(),
            pso_decomposition: PsoDecomposition::Auto,
            shift_bound_xy_m: 8.0,
            shift_bounds_z_m: [0.0, 6.0],
            vertical_cost_weight: 1.0,
            // d_min of the adaptive fitness: 0.5 m above the paper's 2 m, a margin for the MPC's
            // tracking lag and the filter's prediction error (with 2 m, 2 of 100 perturbed
            // crossings still touched the 1 m safety radius; with 2.5 m none did).
            d_min_m: 2.5,
            penalty_weight: 1000.0,
            climb_height_m: 4.0,
            prediction_steps: 25,
            return_threshold_steps: 15,
            return_gain: 0.5,
            return_shift_rate_mps: 3.0,
            return_tolerance_m: 0.5,
            // 30 and 3 m (SPEC §4.1's 8 and 1.5 m for paper and legacy).
            k_rep: 30.0,
            repulsion_distance_m: 3.0,
            k_obs: 15.0,
            obstacle_margin_m: 2.0,
            q_pos: 10.0,
            q_vel: 1.0,
            r: 0.1,
            pd_kp: 1.0,
            pd_kd: 2.0,
            response_threshold_mps2: 0.5,
            mpc_solver: MpcSolverKind::Fast,
            // Chosen on the tuning seeds 2,000,000–2,000,999 of `random` and `hard` (never on
            // the evaluation seeds 1,000,000–1,000,999); see docs/results/expert/README.md.
            trigger_time_s: 3.0,
            trigger_conflict_distance_m: 5.0,
            uncertainty_margin_sigmas: 0.5,
            compensate_sensor_delay: true,
            release_when_clear: false,
            replan_interval_steps: 5,
            manoeuvre_margin_gain: 2.0,
            manoeuvre_margin_max_m: 2.0,
            // Chosen on 6,000 + 6,000 tuning episodes (docs/results/expert/README.md): colliding
            // episodes 2 + 11 of 3,000 + 3,000 without them, 0 + 2 of 6,000 + 6,000 with both.
            settle_steps: 20,
            subgroup_separation_m: 2.5,
            // Chosen on 12,000 + 12,000 further tuning episodes (seeds 2,006,000+): 0 + 23
            // colliding without them (nearly all of them constant-turn crossers, most during
            // a dropout), 0 + 7 with both.
            turn_prediction: true,
            coast_through_dropouts: true,
            // With the repulsion above: 0 + 5 → 0 + 1 (and with the repulsion alone
            // 0 + 7 → 0 + 5, its drone–drone contacts gone) on the same seeds.
            plan_consistency_weight: 1.0,
            clamp_repulsion_to_spacing: true,
            // Chosen on the quadrotor preset's tuning seeds 2,100,000–2,101,999 and checked on
            // 2,102,000–2,103,999: 9 + 13 colliding episodes with neither, 3 with the effort
            // weight alone (first set), 0 + 0 with both.
            quadrotor_lag_s: 0.15,
            quadrotor_r: 1.0,
            // The flight controller's lag, the Smith predictor's τ above (the two are meant to
            // match), and a 1.5 s look-ahead; on 100,000 quadrotor tuning episodes (seeds
            // 2,400,000+) 22 colliding without the stage, 5 with it
            // (docs/results/quadrotor/README.md).
            quadrotor_shield: Some(ShieldConfig {
                horizon_steps: 15,
                actuator_lag_s: 0.15,
                ..ShieldConfig::default()
            }),
        }
    }
}

impl ExpertConfig {
    /// The paper variant (SPEC §4.2): eq. 7 with d_min = 2 m, SPEC §4.1's drone–drone repulsion
    /// (k_rep 8, 1.5 m, unclamped).
    pub fn paper() -> Self {
        Self {
            variant: Variant::Paper,
            d_min_m: 2.0,
            k_rep: 8.0,
            repulsion_distance_m: 1.5,
            clamp_repulsion_to_spacing: false,
            quadrotor_lag_s: 0.0,
            quadrotor_r: 0.1,
            quadrotor_shield: None,
            ..Self::default()
        }
    }

    /// The adaptive variant (SPEC §4.3), the default.
    pub fn adaptive() -> Self {
        Self::default()
    }

    /// The legacy adaptive variant (policy `pso-mpc-legacy`): [`ExpertConfig::adaptive`] with
    /// each of its robustness mechanisms off — fixed-distance trigger, constant d_min, no delay
    /// compensation, return after the obstacle leaves d_trig, PSO only on onset or conflict,
    /// straight-line prediction with the legacy tracking model and no separation or
    /// plan-consistency terms, SPEC §4.1's unclamped drone–drone repulsion, the plain MPC on
    /// the quadrotor.
    pub fn adaptive_legacy() -> Self {
        Self {
            trigger_time_s: 0.0,
            uncertainty_margin_sigmas: 0.0,
            compensate_sensor_delay: false,
            release_when_clear: false,
            replan_interval_steps: 0,
            manoeuvre_margin_gain: 0.0,
            turn_prediction: false,
            settle_steps: 0,
            subgroup_separation_m: 0.0,
            coast_through_dropouts: false,
            plan_consistency_weight: 0.0,
            k_rep: 8.0,
            repulsion_distance_m: 1.5,
            clamp_repulsion_to_spacing: false,
            quadrotor_lag_s: 0.0,
            quadrotor_r: 0.1,
            quadrotor_shield: None,
            ..Self::default()
        }
    }

    /// The distance the drone–drone repulsion acts below in `env`'s formation, m
    /// (`clamp_repulsion_to_spacing`).
    pub fn repulsion_distance(&self, env: &SwarmEnv) -> f64 {
        if self.clamp_repulsion_to_spacing {
            self.repulsion_distance_m
                .min(0.9 * env.config().swarm.min_slot_distance())
        } else {
            self.repulsion_distance_m
        }
    }

    /// Parses and validates a JSON config (missing fields take their defaults). A value of
    /// the wrong type or an unknown name (e.g. `"mpc_solver": "osqp"`) is an error naming
    /// the field, `expert.<field>` (`expert.pso.<field>` inside `pso`).
    pub fn from_json(json: &str) -> Result<Self, ConfigError> {
        let c: Self = serde_json::from_str(json).map_err(|e| parse_error(json, &e))?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("ExpertConfig serialises")
    }

    /// The per-drone MPC's parameters (eq. 10–12) for scenario `sc` (R = `quadrotor_r` on a
    /// quadrotor scenario).
    pub fn mpc_params(&self, sc: &crate::config::ScenarioConfig) -> MpcParams {
        MpcParams {
            ts: sc.ts,
            horizon: sc.horizon,
            q_pos: self.q_pos,
            q_vel: self.q_vel,
            r: if sc.dynamics.model == DynamicsModel::Quadrotor {
                self.quadrotor_r
            } else {
                self.r
            },
            max_acc: sc.swarm.max_acc,
            max_acc_z: sc.swarm.max_acc_z,
        }
    }

    /// Checks every field; errors name it as `expert.<field>`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |f: &str, why: String| Err(ConfigError::new(format!("expert.{f}"), why));
        for (f, v) in [
            ("trigger_distance_m", self.trigger_distance_m),
            ("shift_bound_xy_m", self.shift_bound_xy_m),
            ("d_min_m", self.d_min_m),
            ("penalty_weight", self.penalty_weight),
            ("return_tolerance_m", self.return_tolerance_m),
            ("return_shift_rate_mps", self.return_shift_rate_mps),
            ("repulsion_distance_m", self.repulsion_distance_m),
            ("q_pos", self.q_pos),
            ("r", self.r),
            ("quadrotor_r", self.quadrotor_r),
            (
                "trigger_conflict_distance_m",
                self.trigger_conflict_distance_m,
            ),
            ("manoeuvre_margin_max_m", self.manoeuvre_margin_max_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("must be finite and > 0, got {v}"));
            }
        }
        for (f, v) in [
            ("vertical_cost_weight", self.vertical_cost_weight),
            ("climb_height_m", self.climb_height_m),
            ("return_gain", self.return_gain),
            ("k_rep", self.k_rep),
            ("k_obs", self.k_obs),
            ("obstacle_margin_m", self.obstacle_margin_m),
            ("q_vel", self.q_vel),
            ("pd_kp", self.pd_kp),
            ("pd_kd", self.pd_kd),
            ("response_threshold_mps2", self.response_threshold_mps2),
            ("trigger_time_s", self.trigger_time_s),
            ("uncertainty_margin_sigmas", self.uncertainty_margin_sigmas),
            ("manoeuvre_margin_gain", self.manoeuvre_margin_gain),
            ("subgroup_separation_m", self.subgroup_separation_m),
            ("plan_consistency_weight", self.plan_consistency_weight),
            ("quadrotor_lag_s", self.quadrotor_lag_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("must be finite and ≥ 0, got {v}"));
            }
        }
        let [lo, hi] = self.shift_bounds_z_m;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return bad(
                "shift_bounds_z_m",
                format!(
                    "must be finite with low ≤ high, got {:?}",
                    self.shift_bounds_z_m
                ),
            );
        }
        if self.prediction_steps == 0 || self.prediction_steps > 1000 {
            return bad(
                "prediction_steps",
                format!("must be in 1..=1000, got {}", self.prediction_steps),
            );
        }
        for (f, v, max, unit) in [
            ("trigger_time_s", self.trigger_time_s, 60.0, " s"),
            (
                "uncertainty_margin_sigmas",
                self.uncertainty_margin_sigmas,
                10.0,
                "",
            ),
            (
                "manoeuvre_margin_gain",
                self.manoeuvre_margin_gain,
                10.0,
                "",
            ),
            (
                "subgroup_separation_m",
                self.subgroup_separation_m,
                100.0,
                " m",
            ),
            (
                "plan_consistency_weight",
                self.plan_consistency_weight,
                1000.0,
                "",
            ),
        ] {
            if v > max {
                return bad(f, format!("must be ≤ {max}{unit}, got {v}"));
            }
        }
        for (f, v) in [
            ("settle_steps", self.settle_steps),
            ("replan_interval_steps", self.replan_interval_steps),
        ] {
            if v > 1000 {
                return bad(f, format!("must be in 0..=1000, got {v}"));
            }
        }
        if self.return_threshold_steps == 0 {
            return bad("return_threshold_steps", "must be ≥ 1".into());
        }
        self.pso.validate().map_err(|e| pso_err(&e))?;
        if let Some(sh) = &self.quadrotor_shield {
            sh.validate().map_err(|e| ConfigError {
                field: format!("expert.quadrotor_{}", e.field),
                reason: e.reason,
            })?;
        }
        Ok(())
    }
}

/// The field a JSON config fails on: each top-level entry is put on its own into the default
/// config and parsed; the first that fails is named (`pso` is searched one level down).
fn parse_error(json: &str, e: &serde_json::Error) -> ConfigError {
    use serde_json::{Map, Value};
    fn first_bad<T: serde::de::DeserializeOwned + Serialize + Default>(
        map: &Map<String, Value>,
    ) -> Option<(String, String)> {
        let Ok(Value::Object(defaults)) = serde_json::to_value(T::default()) else {
            return None;
        };
        map.iter().find_map(|(k, v)| {
            let mut one = defaults.clone();
            one.insert(k.clone(), v.clone());
            serde_json::from_value::<T>(Value::Object(one))
                .err()
                .map(|e| (k.clone(), e.to_string()))
        })
    }
    if let Ok(Value::Object(map)) = serde_json::from_str::<Value>(json) {
        if let Some((k, why)) = first_bad::<ExpertConfig>(&map) {
            if let (true, Some(Value::Object(sub))) = (k == "pso", map.get("pso")) {
                if let Some((k2, why2)) = first_bad::<PsoParams>(sub) {
                    return ConfigError::new(
                        format!("expert.pso.{k2}"),
                        format!("cannot parse: {why2}"),
                    );
                }
            }
            if let Some(Value::Object(sub)) = map.get(&k).filter(|_| k == "quadrotor_shield") {
                if let Some((k2, why2)) = first_bad::<ShieldConfig>(sub) {
                    return ConfigError::new(
                        format!("expert.quadrotor_shield.{k2}"),
                        format!("cannot parse: {why2}"),
                    );
                }
            }
            return ConfigError::new(format!("expert.{k}"), format!("cannot parse: {why}"));
        }
    }
    ConfigError::new("expert", format!("cannot parse: {e}"))
}

fn pso_err(e: &PsoError) -> ConfigError {
    match e {
        PsoError::InvalidParam { field, reason } => {
            ConfigError::new(format!("expert.pso.{field}"), reason.clone())
        }
        other => ConfigError::new("expert.pso", other.to_string()),
    }
}

fn mpc_err(e: &MpcError) -> ConfigError {
    match e {
        MpcError::InvalidParam { field, reason } => {
            let f = match *field {
                "ts" => "ts".to_string(),
                "horizon" => "horizon".to_string(),
                "max_acc" => "swarm.max_acc".to_string(),
                "max_acc_z" => "swarm.max_acc_z".to_string(),
                other => format!("expert.{other}"),
            };
            ConfigError::new(f, reason.clone())
        }
        other => ConfigError::new("expert", other.to_string()),
    }
}

/// True when two points with relative position `rel` (m) and relative velocity `vrel`
/// (m/s), extrapolated at constant velocity, come closer than `dist` (m, 3-D) within the next
/// `horizon` s: the closest approach over t ∈ [0, horizon] is at
/// t* = clamp(−rel·vrel / ‖vrel‖², 0, horizon).
pub fn conflict_within(rel: Vector3<f64>, vrel: Vector3<f64>, horizon: f64, dist: f64) -> bool {
    let v2 = vrel.norm_squared();
    let t = if v2 > 0.0 {
        (-rel.dot(&vrel) / v2).clamp(0.0, horizon)
    } else {
        0.0
    };
    (rel + vrel * t).norm_squared() < dist * dist
}

/// Where the avoidance state machine is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Phase {
    /// No threat: tracking the nominal formation.
    Cruise = 0,
    /// An obstacle is (or was recently) in the trigger zone.
    Avoiding = 1,
    /// Returning to formation (eq. 13).
    Returning = 2,
}

/// What the expert did in its last control step (for traces and figures).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepInfo {
    pub pso_ran: bool,
    /// An obstacle newly entered the trigger zone this step.
    pub onset: bool,
    /// Penalty term of the held plan with the latest prediction (before PSO; NaN when not
    /// evaluated), and of the plan after this step's PSO run (NaN when PSO did not run).
    pub penalty_before: f64,
    pub penalty_after: f64,
    pub phase: u8,
    /// Per subgroup, the reference shift at the end of the MPC horizon, m (G × 3).
    pub shift: Vec<[f64; 3]>,
}

/// The controller's figures of one control step: what [`Expert::decide`] returns instead of
/// writing into the env. [`StepReport::record_into`] folds it into the env's per-episode
/// [`ControllerReport`] (what [`Expert::act`] does). Times are wall-clock µs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Control step k.
    pub k: usize,
    /// An obstacle estimate newly entered the trigger zone (starts an avoidance period).
    pub onset: bool,
    /// The return to formation completed (ends the avoidance period).
    pub returned: bool,
    /// A live front-subgroup drone commands u_z above the response threshold.
    pub front_response: bool,
    /// Duration of this step's PSO run (`None`: PSO did not run).
    pub pso_us: Option<f64>,
    /// Duration of each MPC solve of this step, in drone order (capacity N, reused).
    pub mpc_us: Vec<f64>,
    /// Solves that failed and fell back to u = 0.
    pub mpc_fallbacks: usize,
    /// The whole control step, and its split [PSO, MPC total, rest].
    pub step_us: f64,
    pub split_us: [f64; 3],
    /// PSO runs of this step: 1 when the joint PSO ran; with the per-subgroup search, the
    /// subgroups searched (0 when every subgroup took Δc_g = 0 or kept its plan).
    pub pso_searches: usize,
}

impl StepReport {
    /// Adds this step to an episode's report (Ts in s, for the avoidance periods).
    pub fn record_into(&self, rep: &mut ControllerReport, ts: f64) {
        let k = self.k;
        rep.active = true;
        if self.onset {
            rep.first_trigger_k.get_or_insert(k);
            rep.period_start_k.get_or_insert(k);
        }
        if self.returned {
            if let Some(s) = rep.period_start_k.take() {
                rep.periods_s.push((k - s) as f64 * ts);
            }
        }
        if let Some(us) = self.pso_us {
            rep.pso_us.push(us);
            rep.pso_runs += 1;
        }
        rep.mpc_us.extend_from_slice(&self.mpc_us);
        rep.mpc_fallbacks += self.mpc_fallbacks;
        if rep.first_trigger_k.is_some() && rep.response_k.is_none() && self.front_response {
            rep.response_k = Some(k);
        }
        rep.step_us.push(self.step_us);
        rep.step_split_us.push(self.split_us);
    }
}

/// One recorded MPC problem (test and benchmark hook, [`Expert::record_mpc_instances`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MpcInstance {
    /// Drone index (each drone has its own solver, so warm starts follow this drone).
    pub drone: usize,
    /// Control step.
    pub k: usize,
    /// State `[p (m), v (m/s)]`, world frame.
    pub x0: [f64; 6],
    /// Reference for steps `1..=N`.
    pub x_ref: Vec<[f64; 6]>,
}

/// What the trigger check of one step found.
struct Trigger {
    /// An estimate newly entered the trigger zone.
    onset: bool,
    /// Some estimate is in the zone.
    any_zone: bool,
    /// A live front-subgroup drone is within d_trig of an estimate.
    front_threat: bool,
}

/// The controller. Build once per env configuration; it follows episodes by itself (it
/// resets its state when it sees step 0).
pub struct Expert {
    cfg: ExpertConfig,
    n: usize,
    n_groups: usize,
    per_group: usize,
    horizon: usize,
    ts: f64,
    max_acc: f64,
    max_acc_z: f64,
    mpcs: Vec<Mpc>,
    pso: Pso,
    /// The variant's planning layer (Δc, fitness, references; `control/expert/planner.rs`).
    planner: AnyPlanner,
    /// The PSO's problem of the current step and its scratch.
    search: Search,
    // -- avoidance state (reset per episode) --
    phase: Phase,
    in_zone: Vec<bool>,
    quiet_steps: usize,
    /// Step of the last PSO run this episode (for `replan_interval_steps`).
    last_pso_k: Option<usize>,
    /// Per obstacle: the filter's velocity estimate at the last step fed (every step, or the
    /// last measurement while coasting), m/s, and the averaged change of it, m/s²
    /// (`manoeuvre_margin_gain`; None before the first).
    prev_vel: Vec<Option<Vector3<f64>>>,
    accel_est: Vec<Vector3<f64>>,
    /// Per obstacle: the heading-rate estimator and its ω̂, rad/s (`turn_prediction`; zeros
    /// when off).
    turn_est: Vec<TurnRate>,
    turn: Vec<f64>,
    /// Per obstacle: where its turn prediction starts (this step's estimate, or with
    /// `coast_through_dropouts` the one of its last measurement), and the lost measurements
    /// since the last one fed to â, ω̂ and the anchor (None before the first; 0 unless
    /// coasting).
    anchor: Vec<TurnAnchor>,
    gap: Vec<Option<usize>>,
    /// The track ids the per-obstacle state above is aligned with (`range_bearing`
    /// sensing: entry j is `world.track_ids[j]`; empty with `position` sensing).
    track_ids: Vec<u64>,
    /// The obstacle count of the scenario the expert was built for.
    obstacle_capacity: usize,
    last_k: Option<usize>,
    last_seed: u64,
    // -- scratch (no per-step allocation) --
    actions: Vec<f32>,
    accel: Vec<Vector3<f64>>,
    xref: Vec<[f64; 6]>,
    /// Spatial hash of the drones for the repulsion of large swarms.
    grid: repulsion::NeighbourGrid,
    /// The distance the drone–drone repulsion acts below, m
    /// ([`ExpertConfig::repulsion_distance`]).
    repulsion_distance: f64,
    /// τ of [`ExpertConfig::quadrotor_lag_s`] on a quadrotor scenario, else 0, s.
    actuation_lag: f64,
    /// The last stage of [`ExpertConfig::quadrotor_shield`] on a quadrotor scenario.
    shield: Option<SafetyShield>,
    /// The formation `repulsion_distance` was computed for.
    spacing_of: crate::config::SwarmConfig,
    pub info: StepInfo,
    /// Figures of the last control step.
    step: StepReport,
    /// Recorded MPC instances (only when [`Expert::record_mpc_instances`] is on).
    recorded: Option<Vec<MpcInstance>>,
    /// The MPC's planned positions of the last control step (only when
    /// [`Expert::record_plans`] is on; N × (N_h + 1) × 3, m) and the input sequence scratch.
    plans: Option<Vec<f64>>,
    plan_u: Vec<f64>,
}

impl Expert {
    /// An expert for environments with the scenario of `env` (same N, G, Ts, N_h, limits).
    pub fn new(cfg: ExpertConfig, env: &SwarmEnv) -> Result<Self, ConfigError> {
        Self::new_sharing(cfg, env, None)
    }

    /// [`Expert::new`] sharing the fast MPC backend's model `model` (from
    /// [`Expert::fast_model`] of another expert) when it fits this scenario and config: a
    /// batch or an evaluation then holds one model, not one per world.
    pub fn new_sharing(
        cfg: ExpertConfig,
        env: &SwarmEnv,
        model: Option<&Arc<FastMpcModel>>,
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let sc = env.config();
        if sc.action_dim() != 3 {
            return Err(ConfigError::new(
                "dynamics.action",
                format!(
                    "the expert commands accelerations: it needs dynamics.action = \"acceleration\", got {:?}",
                    sc.dynamics.action
                ),
            ));
        }
        let n = sc.n_drones();
        let g = sc.swarm.n_groups;
        let params = cfg.mpc_params(sc);
        let mpcs = if cfg.ablation == Ablation::RepulsionOnly {
            Vec::new()
        } else {
            Mpc::build_sharing(cfg.mpc_solver, &params, n, model).map_err(|e| mpc_err(&e))?
        };
        let n_obs = sc.max_obstacle_count();
        let (planner, search) = AnyPlanner::new(&cfg, Dims::of(sc), n_obs);
        // Per subgroup: one DIM-dimensional optimiser reused for every subgroup's run.
        let per_group = cfg.pso_decomposition.per_group(g);
        let pso_dim = planner.dim() * if per_group { 1 } else { g };
        let pso = Pso::new(pso_dim, &cfg.pso).map_err(|e| pso_err(&e))?;
        Ok(Self {
            n,
            n_groups: g,
            per_group: sc.swarm.drones_per_group,
            horizon: sc.horizon,
            ts: sc.ts,
            max_acc: sc.swarm.max_acc,
            max_acc_z: sc.swarm.max_acc_z,
            mpcs,
            pso,
            planner,
            search,
            phase: Phase::Cruise,
            in_zone: vec![false; n_obs],
            quiet_steps: 0,
            last_pso_k: None,
            prev_vel: vec![None; n_obs],
            accel_est: vec![Vector3::zeros(); n_obs],
            turn_est: vec![TurnRate::default(); n_obs],
            turn: vec![0.0; n_obs],
            anchor: vec![TurnAnchor::default(); n_obs],
            gap: vec![None; n_obs],
            track_ids: Vec::new(),
            obstacle_capacity: n_obs,
            last_k: None,
            last_seed: 0,
            actions: vec![0.0; 3 * n],
            accel: vec![Vector3::zeros(); n],
            xref: vec![[0.0; 6]; sc.horizon],
            grid: repulsion::NeighbourGrid::with_capacity(n),
            repulsion_distance: cfg.repulsion_distance(env),
            actuation_lag: if sc.dynamics.model == DynamicsModel::Quadrotor {
                cfg.quadrotor_lag_s
            } else {
                0.0
            },
            shield: match &cfg.quadrotor_shield {
                Some(sh) if sc.dynamics.model == DynamicsModel::Quadrotor => {
                    Some(SafetyShield::new(sh.clone())?)
                }
                _ => None,
            },
            spacing_of: sc.swarm.clone(),
            info: StepInfo {
                pso_ran: false,
                onset: false,
                penalty_before: f64::NAN,
                penalty_after: f64::NAN,
                phase: 0,
                shift: vec![[0.0; 3]; g],
            },
            recorded: None,
            plans: None,
            plan_u: Vec::new(),
            step: StepReport {
                mpc_us: Vec::with_capacity(n),
                ..StepReport::default()
            },
            cfg,
        })
    }

    pub fn config(&self) -> &ExpertConfig {
        &self.cfg
    }

    /// Steps the adaptive variant moves an estimate forward to describe the obstacle now:
    /// the scenario's sensor delay with `compensate_sensor_delay`, else 0.
    fn delay_steps(&self, w: &World) -> usize {
        if self.cfg.variant == Variant::Adaptive && self.cfg.compensate_sensor_delay {
            w.cfg.sensor.delay_steps
        } else {
            0
        }
    }

    /// Obstacle j's position now as the controller believes it: the estimate, moved
    /// forward by the known delay (`delay_steps`) at its velocity, or along its turn at ω̂_j
    /// with `turn_prediction` from its anchor (this step's estimate, or the last measured one
    /// `lag` steps back while coasting through a dropout), m.
    #[inline]
    fn obstacle_now(&self, w: &World, j: usize) -> Vector3<f64> {
        let f = &w.filters[j];
        let om = self.turn[j];
        let a = &self.anchor[j];
        match self.delay_steps(w) {
            0 if om == 0.0 || a.lag == 0 => f.position(),
            d if om == 0.0 => f.predict_position(d),
            d => a.predict(om, d, self.ts),
        }
    }

    /// The fast MPC backend's shared model (`None` for Clarabel and `repulsion_only`).
    pub fn fast_model(&self) -> Option<&Arc<FastMpcModel>> {
        match self.mpcs.first() {
            Some(Mpc::Fast(m)) => Some(m.model()),
            _ => None,
        }
    }

    fn compatible(&self, env: &SwarmEnv) -> bool {
        let sc = env.config();
        sc.n_drones() == self.n
            && sc.swarm.n_groups == self.n_groups
            && sc.horizon == self.horizon
            && sc.ts == self.ts
            && sc.swarm.max_acc == self.max_acc
            && sc.swarm.max_acc_z == self.max_acc_z
            && sc.max_obstacle_count() <= self.obstacle_capacity
    }

    fn reset_state(&mut self) {
        self.phase = Phase::Cruise;
        self.in_zone.fill(false);
        self.quiet_steps = 0;
        self.last_pso_k = None;
        self.prev_vel.fill(None);
        self.accel_est.fill(Vector3::zeros());
        self.turn_est.fill(TurnRate::default());
        self.turn.fill(0.0);
        self.anchor.fill(TurnAnchor::default());
        self.gap.fill(None);
        self.track_ids.clear();
        self.planner.reset();
        // A new episode must not depend on the previous one through warm starts.
        for m in &mut self.mpcs {
            m.reset_warm_start();
        }
    }

    /// Test/benchmark hook: while on, every MPC problem the controller solves is appended to
    /// a list (allocates); [`Expert::take_mpc_instances`] hands it out.
    #[doc(hidden)]
    pub fn record_mpc_instances(&mut self, on: bool) {
        match (on, self.recorded.is_some()) {
            (true, false) => self.recorded = Some(Vec::new()),
            (false, true) => self.recorded = None,
            _ => {}
        }
    }

    /// The MPC problems recorded so far (emptying the list).
    #[doc(hidden)]
    pub fn take_mpc_instances(&mut self) -> Vec<MpcInstance> {
        self.recorded
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// While on, every control step keeps each drone's MPC plan: the positions
    /// x(0), …, x(N_h) of the solved input sequence through the MPC's model (eq. 11), m, world
    /// frame, NaN for a crashed drone, a failed solve or `repulsion_only` (no MPC). The
    /// actions are the same bit for bit (the solve is the same; it also hands out the whole
    /// sequence); off by default, as it costs a copy and a rollout per solve.
    pub fn record_plans(&mut self, on: bool) {
        match (on, self.plans.is_some()) {
            (true, false) => {
                self.plans = Some(vec![f64::NAN; self.n * (self.horizon + 1) * 3]);
                self.plan_u = vec![0.0; 3 * self.horizon];
            }
            (false, true) => self.plans = None,
            _ => {}
        }
    }

    /// The MPC plans of the last control step (N × (N_h + 1) × 3, drone-major, m), while
    /// [`Expert::record_plans`] is on.
    pub fn plans(&self) -> Option<&[f64]> {
        self.plans.as_deref()
    }

    /// Obstacle estimate j's position l steps ahead as the planner extrapolates it in this
    /// step (the paper variant: constant velocity, eq. 7; adaptive: with the sensor-delay
    /// compensation and the turn-aware prediction when on), m; `no_prediction`: static.
    /// Valid between [`Expert::act`] and the env's step.
    pub fn predicted_obstacle_position(&self, env: &SwarmEnv, j: usize, l: usize) -> Vector3<f64> {
        let w = &env.world;
        let f = &w.filters[j];
        match self.cfg.variant {
            Variant::Paper => planner::predict(&self.cfg, f, l),
            Variant::Adaptive => planner::predict_turning(
                &self.cfg,
                f,
                &self.anchor[j],
                l,
                self.delay_steps(w),
                self.turn[j],
                self.ts,
            ),
        }
    }

    /// Steps ahead the planner predicts the obstacles (N_h for the paper variant, N_p for
    /// the adaptive one).
    pub fn prediction_steps(&self) -> usize {
        self.planner.fitness_steps(&self.cfg, self.horizon)
    }

    /// The MPC backend in use.
    pub fn mpc_solver(&self) -> MpcSolverKind {
        self.cfg.mpc_solver
    }

    /// Forces every MPC solve to fail (for testing the u = 0 fallback for real).
    #[doc(hidden)]
    pub fn force_mpc_failure_for_test(&mut self, on: bool) {
        for m in &mut self.mpcs {
            m.force_failure_for_test(on);
        }
    }

    /// The normalised actions (N × 3, drone-major, in the env's action space) for the env's
    /// current state; rows of crashed drones are 0. Calling it twice at the same step returns
    /// the same actions without advancing the controller. Records the step's figures in the
    /// env's controller report ([`StepReport::record_into`]).
    pub fn act(&mut self, env: &mut SwarmEnv) -> Result<&[f32], EnvError> {
        if self.decide_inner(env)? {
            self.step.record_into(&mut env.report, self.ts);
        }
        Ok(&self.actions)
    }

    /// [`Expert::act`] without touching the env's report: the actions and this step's
    /// figures, for a caller that keeps its own records. (The env is borrowed mutably only
    /// for the expert's random stream, `world.rngs.expert`, which the PSO draws from.) A
    /// repeated call at the same step returns the cached actions and `None`.
    pub fn decide(
        &mut self,
        env: &mut SwarmEnv,
    ) -> Result<(&[f32], Option<&StepReport>), EnvError> {
        let fresh = self.decide_inner(env)?;
        Ok((&self.actions, fresh.then_some(&self.step)))
    }

    /// One control step into `actions` and `step`; false when the step was already done.
    fn decide_inner(&mut self, env: &mut SwarmEnv) -> Result<bool, EnvError> {
        if env.status() != Status::Running {
            return Err(EnvError::NeedsReset(
                "the expert needs a running episode: call reset() first",
            ));
        }
        if !self.compatible(env) {
            return Err(EnvError::Incompatible(
                "the expert was built for a different scenario (N, G, Ts, horizon, limits)",
            ));
        }
        let k = env.world.k;
        let seed = env.episode_seed();
        if self.last_k == Some(k) && self.last_seed == seed {
            return Ok(false);
        }
        if k == 0 || self.last_k.is_none_or(|lk| lk + 1 != k) || self.last_seed != seed {
            self.reset_state();
            // (The env may differ from the one the expert was built for in its spacing.)
            if env.config().swarm != self.spacing_of {
                self.spacing_of = env.config().swarm.clone();
                self.repulsion_distance = self.cfg.repulsion_distance(env);
            }
        }
        self.last_k = Some(k);
        self.last_seed = seed;
        let t0 = Instant::now();
        self.step.k = k;
        self.step.mpc_us.clear();
        let (pso_us, mpc_us) = self.control(env);
        // Normalised actions (the env maps them back to exactly these accelerations up to
        // f32 rounding; the closed loop goes through the same path).
        for i in 0..self.n {
            let u = self.accel[i];
            let sx = |v: f64, m: f64| if m > 0.0 { (v / m) as f32 } else { 0.0 };
            self.actions[3 * i] = sx(u.x, self.max_acc);
            self.actions[3 * i + 1] = sx(u.y, self.max_acc);
            self.actions[3 * i + 2] = sx(u.z, self.max_acc_z);
        }
        if let Some(sh) = self.shield.as_mut() {
            let out = sh.filter(env, &self.actions)?;
            self.actions.copy_from_slice(out);
            // The commands sent are the stage's: `accel` (and so the trace) holds them as the
            // env maps them back. (The step report's `front_response` stays the proposals':
            // it reports the expert's own decision.)
            for (i, u) in self.accel.iter_mut().enumerate() {
                let a = [0, 1, 2].map(|j| self.actions[3 * i + j]);
                *u = crate::world::dynamics::action_to_accel(a, self.max_acc, self.max_acc_z);
            }
        }
        let total = t0.elapsed().as_secs_f64() * 1e6;
        self.step.step_us = total;
        self.step.split_us = [pso_us, mpc_us, (total - pso_us - mpc_us).max(0.0)];
        Ok(true)
    }

    /// (2) Trigger check: horizontal distance of any live drone to each estimate (d_trig);
    /// then the phase machine: an onset starts (or continues) avoiding, `return_threshold_steps`
    /// quiet steps start the return (eq. 13, Δc back to 0 as the planner does it), every live
    /// drone within `return_tolerance_m` of its slot ends it.
    fn trigger(&mut self, w: &World, k: usize) -> Trigger {
        let n_obs = w.filters.len();
        let dtrig = self.cfg.trigger_distance_m;
        let adaptive = self.cfg.variant == Variant::Adaptive;
        let ttc = if adaptive {
            self.cfg.trigger_time_s
        } else {
            0.0
        };
        let release = adaptive && self.cfg.release_when_clear;
        let dconf = self.cfg.trigger_conflict_distance_m;
        let vc = w.formation.cruise;
        let delay = self.delay_steps(w);
        let mut onset = false;
        let mut any_zone = false;
        let mut front_threat = false;
        for j in 0..n_obs {
            let f = &w.filters[j];
            let est = self.obstacle_now(w, j);
            let om = self.turn[j];
            let mut inside = false;
            for i in 0..self.n {
                if !w.alive[i] {
                    continue;
                }
                let mut hit = (w.pos[i] - est).xy().norm() < dtrig;
                if release || ttc > 0.0 {
                    // Relative to the drone moving at the cruise velocity.
                    let rel = est - w.pos[i];
                    let vrel = f.velocity() - vc;
                    if hit && release && rel.dot(&vrel) > 0.0 && rel.norm() > dconf {
                        hit = false;
                    }
                    if !hit && ttc > 0.0 {
                        hit = if om == 0.0 {
                            conflict_within(rel, vrel, ttc, dconf)
                        } else {
                            // The velocity now: the anchor's, turned on by the delay and
                            // the anchor's lag.
                            let v = self.anchor[j].velocity(om, delay, self.ts);
                            turn::conflict_within_turning(rel, v, om, vc, ttc, dconf)
                        };
                    }
                }
                if hit {
                    inside = true;
                    if i < self.per_group {
                        front_threat = true;
                    }
                }
            }
            if inside && !self.in_zone[j] {
                onset = true;
            }
            self.in_zone[j] = inside;
            any_zone |= inside;
        }
        self.quiet_steps = if any_zone { 0 } else { self.quiet_steps + 1 };
        self.step.onset = onset;
        self.step.returned = false;
        if onset {
            self.phase = Phase::Avoiding;
        }
        if self.phase == Phase::Avoiding && self.quiet_steps >= self.cfg.return_threshold_steps {
            self.phase = Phase::Returning;
            // Δc back to 0 (how: the planner's).
            self.planner.start_return(&self.cfg, k);
        }
        if self.phase == Phase::Returning {
            let t = w.time();
            let home = (0..self.n).all(|i| {
                !w.alive[i]
                    || (w.pos[i] - w.formation.slot(i, t)).norm() <= self.cfg.return_tolerance_m
            });
            if home {
                self.phase = Phase::Cruise;
                self.step.returned = true;
            }
        }

        Trigger {
            onset,
            any_zone,
            front_threat,
        }
    }

    /// Aligns the per-obstacle state with the world's confirmed tracks (`range_bearing`
    /// sensing): a track keeps its state under its id, a new one starts afresh, a deleted
    /// one's is dropped. Allocates only when the track set changed.
    fn rekey(&mut self, w: &World) {
        if !w.cfg.sensor.tracks() || self.track_ids == w.track_ids {
            return;
        }
        let old: Vec<Option<usize>> = w
            .track_ids
            .iter()
            .map(|id| self.track_ids.iter().position(|o| o == id))
            .collect();
        fn pick<T: Clone>(v: &[T], old: &[Option<usize>], fresh: T) -> Vec<T> {
            old.iter()
                .map(|o| o.map_or_else(|| fresh.clone(), |i| v[i].clone()))
                .collect()
        }
        self.in_zone = pick(&self.in_zone, &old, false);
        self.prev_vel = pick(&self.prev_vel, &old, None);
        self.accel_est = pick(&self.accel_est, &old, Vector3::zeros());
        self.turn_est = pick(&self.turn_est, &old, TurnRate::default());
        self.turn = pick(&self.turn, &old, 0.0);
        self.anchor = pick(&self.anchor, &old, TurnAnchor::default());
        self.gap = pick(&self.gap, &old, None);
        self.track_ids.clone_from(&w.track_ids);
    }

    /// One control step (SPEC §4); returns the time spent in PSO and in the MPC solves, µs.
    fn control(&mut self, env: &mut SwarmEnv) -> (f64, f64) {
        self.rekey(&env.world);
        let w = &env.world;
        let k = w.k;
        let mode = self.cfg.ablation;

        // Which estimates carry a measurement of this step: all, unless
        // `coast_through_dropouts` (then a lost one is not fed to â and ω̂, and its anchor
        // ages by a step).
        let adaptive = self.cfg.variant == Variant::Adaptive;
        let coast = adaptive && self.cfg.coast_through_dropouts;
        for (j, f) in w.filters.iter().enumerate() {
            let lost = coast && w.estimate_lost(j);
            if let (true, Some(g)) = (lost, self.gap[j].as_mut()) {
                *g += 1;
                self.anchor[j].lag += 1;
            } else {
                self.anchor[j] = TurnAnchor::at(f.position(), f.velocity());
            }
        }
        // Manoeuvre estimate: â ← â + α·(Δv̂/Δt − â), α = Δt/0.5 s, Δt = Ts (or the time
        // since the last measurement fed, when coasting).
        if adaptive && self.cfg.manoeuvre_margin_gain > 0.0 {
            for (j, f) in w.filters.iter().enumerate() {
                if self.anchor[j].lag > 0 {
                    continue;
                }
                let dt = self.ts * (self.gap[j].unwrap_or(0) + 1) as f64;
                let alpha = (dt / 0.5).min(1.0);
                let v = f.velocity();
                if let Some(pv) = self.prev_vel[j] {
                    let a = (v - pv) / dt;
                    let prev = self.accel_est[j];
                    self.accel_est[j] = prev + (a - prev) * alpha;
                }
                self.prev_vel[j] = Some(v);
            }
        }
        if adaptive && self.cfg.turn_prediction {
            for (j, f) in w.filters.iter().enumerate() {
                if self.anchor[j].lag > 0 {
                    continue;
                }
                let steps = self.gap[j].unwrap_or(0) + 1;
                self.turn_est[j].update_after(f.velocity(), self.ts, steps);
                self.turn[j] = self.turn_est[j].omega();
            }
        }
        for (j, g) in self.gap.iter_mut().enumerate() {
            if self.anchor[j].lag == 0 {
                *g = Some(0);
            }
        }

        // (2) Trigger check and the phase machine.
        let Trigger {
            onset,
            any_zone,
            front_threat,
        } = self.trigger(w, k);

        // The paper's climb rule (also kept by `no_pso`): the front subgroup's reference
        // altitude is z0 + H_clear while a front drone is within d_trig of an obstacle.
        let climb = if front_threat && (self.planner.climbs() || mode == Ablation::NoPso) {
            self.cfg.climb_height_m
        } else {
            0.0
        };

        // (3) PSO (§4.2 / §4.3), at most once per step, on onset or when the held plan is in
        // conflict: the planner builds the fitness (eq. 7 or its adaptive reading), the held
        // plan's penalty decides, the PSO's result becomes the plan.
        let pso_enabled = !matches!(mode, Ablation::NoPso | Ablation::RepulsionOnly);
        self.search.terms.clear();
        self.info.pso_ran = false;
        self.info.onset = onset;
        self.info.penalty_before = f64::NAN;
        self.info.penalty_after = f64::NAN;
        let mut pso_us = 0.0;
        self.step.pso_us = None;
        self.step.pso_searches = 0;
        let mut mpc_us = 0.0;
        if pso_enabled && any_zone && self.phase == Phase::Avoiding {
            let sit = Situation {
                cfg: &self.cfg,
                w,
                k,
                climb,
                in_zone: &self.in_zone,
                delay: self.delay_steps(w),
                accel: &self.accel_est,
                turn: &self.turn,
                anchor: &self.anchor,
            };
            let has_terms = self.planner.build_terms(&sit, &mut self.search);
            let held = if has_terms {
                self.planner.plan_penalty(&self.cfg, &mut self.search)
            } else {
                0.0
            };
            self.info.penalty_before = held;
            // Adaptive `replan_interval_steps`: a conflict-free, non-zero held plan is
            // re-optimised every so many steps (the PSO's seed is the held plan, so it can
            // only get cheaper), to shrink the shift once the threat allows.
            let every = self.cfg.replan_interval_steps;
            let replan = every > 0
                && self.cfg.variant == Variant::Adaptive
                && held == 0.0
                && self.planner.plan().iter().any(|&x| x != 0.0)
                && self.last_pso_k.is_none_or(|lk| k >= lk + every);
            if onset || held > 0.0 || replan {
                // A held plan in conflict is re-searched with the consistency cost: another
                // basin must beat it by more than the cost of changing course.
                self.search.consistency =
                    if self.cfg.variant == Variant::Adaptive && held > 0.0 && !onset && !replan {
                        self.cfg.plan_consistency_weight
                    } else {
                        0.0
                    };
                let t0 = Instant::now();
                let per_group = self.cfg.pso_decomposition.per_group(self.n_groups);
                self.step.pso_searches = self.planner.run_pso(
                    &self.cfg,
                    &mut self.pso,
                    &mut self.search,
                    &mut env.world.rngs.expert,
                    k,
                    // A re-plan searches every subgroup (its held shifts are conflict-free).
                    per_group.then_some(onset || replan),
                    replan && !onset,
                );
                self.last_pso_k = Some(k);
                pso_us = t0.elapsed().as_secs_f64() * 1e6;
                self.info.pso_ran = true;
                self.step.pso_us = Some(pso_us);
                self.info.penalty_after = self.planner.plan_penalty(&self.cfg, &mut self.search);
            }
        }
        let w = &env.world;

        // (4) References from the plan (eq. 8 / ramp), (5) MPC per drone (eq. 10–12),
        // (6) repulsion, return (eq. 13) and saturation (eq. 12 limits).
        let returning = self.phase == Phase::Returning;
        let t = w.time();
        let vc = w.formation.cruise;
        let h = self.horizon;
        for g in 0..self.n_groups {
            self.info.shift[g] = self.ref_shift(g, k, h, climb);
        }
        self.info.phase = self.phase as u8;
        let r_obs = w.cfg.safety_radius_m + self.cfg.obstacle_margin_m;
        let mut fallbacks = 0;
        // Drone–drone repulsion: all pairs for small swarms, a spatial hash (same sums, bit for
        // bit) from GRID_MIN_DRONES on, where all pairs would make the step O(N²).
        let use_grid = self.n >= GRID_MIN_DRONES;
        if use_grid {
            self.grid.rebuild(&w.pos, &w.alive, self.repulsion_distance);
        }
        if let Some(plans) = self.plans.as_mut() {
            plans.fill(f64::NAN);
        }
        for i in 0..self.n {
            if !w.alive[i] {
                self.accel[i] = Vector3::zeros();
                continue;
            }
            let g = w.formation.group_of(i);
            let p = w.pos[i];
            let v = w.vel[i];
            let slot_now = w.formation.slot(i, t);
            let mut u = if mode == Ablation::RepulsionOnly {
                (slot_now - p) * self.cfg.pd_kp + (vc - v) * self.cfg.pd_kd
            } else {
                for l in 1..=h {
                    let s = self.ref_shift(g, k, l, climb);
                    let pr = w.formation.slot(i, t + l as f64 * self.ts) + Vector3::from(s);
                    self.xref[l - 1] = [pr.x, pr.y, pr.z, vc.x, vc.y, vc.z];
                }
                let x0 = if self.actuation_lag > 0.0 {
                    // The state when this command starts to act (quadrotor_lag_s), on the
                    // references' timeline: the slots move on by v_c·τ meanwhile.
                    let (tau, a) = (self.actuation_lag, w.applied[i]);
                    let pl = p + (v - vc) * tau + a * (0.5 * tau * tau);
                    let vl = v + a * tau;
                    [pl.x, pl.y, pl.z, vl.x, vl.y, vl.z]
                } else {
                    [p.x, p.y, p.z, v.x, v.y, v.z]
                };
                if let Some(rec) = self.recorded.as_mut() {
                    rec.push(MpcInstance {
                        drone: i,
                        k,
                        x0,
                        x_ref: self.xref.clone(),
                    });
                }
                let t1 = Instant::now();
                let sol = if self.plans.is_some() {
                    self.mpcs[i].solve_full(&x0, &self.xref, &mut self.plan_u)
                } else {
                    self.mpcs[i].solve(&x0, &self.xref)
                };
                let dt = t1.elapsed().as_secs_f64() * 1e6;
                mpc_us += dt;
                self.step.mpc_us.push(dt);
                if let (Some(plans), MpcStatus::Solved) = (self.plans.as_mut(), sol.status) {
                    let stride = 3 * (h + 1);
                    rollout(
                        &x0,
                        &self.plan_u,
                        self.ts,
                        &mut plans[i * stride..(i + 1) * stride],
                    );
                }
                if sol.status == MpcStatus::Solved {
                    Vector3::from(sol.u0)
                } else {
                    fallbacks += 1;
                    Vector3::zeros()
                }
            };
            u += if use_grid {
                self.grid
                    .from_drones(i, &w.pos, self.repulsion_distance, self.cfg.k_rep)
            } else {
                repulsion::from_drones(i, &w.pos, &w.alive, self.repulsion_distance, self.cfg.k_rep)
            };
            for j in 0..w.filters.len() {
                u += repulsion::push(p, self.obstacle_now(w, j), r_obs, self.cfg.k_obs);
            }
            if returning {
                // eq. 13: u_rigid = β·(target − p), the target the slot or, by the planner,
                // offset from it (adaptive: the ramped reference, not to fight the ramp).
                let target = match self.planner.return_offset(g, k) {
                    Some(s) if pso_enabled => slot_now + Vector3::from(s),
                    _ => slot_now,
                };
                u += (target - p) * self.cfg.return_gain;
            }
            self.accel[i] = saturate(u, self.max_acc, self.max_acc_z);
        }
        self.step.mpc_fallbacks = fallbacks;
        let thr = self.cfg.response_threshold_mps2;
        self.step.front_response =
            (0..self.per_group).any(|i| env.world.alive[i] && self.accel[i].z > thr);
        (pso_us, mpc_us)
    }

    /// Reference offset of subgroup g from its nominal slot at l steps ahead of step k, m:
    /// the planner's (eq. 8 or the adaptive ramp); without PSO only the climb of the front
    /// subgroup.
    fn ref_shift(&self, g: usize, k: usize, l: usize, climb: f64) -> [f64; 3] {
        match self.cfg.ablation {
            Ablation::NoPso | Ablation::RepulsionOnly => {
                [0.0, 0.0, if g == 0 { climb } else { 0.0 }]
            }
            _ => self.planner.ref_shift(g, k, l, climb),
        }
    }

    /// Obstacle j's position now as the last control step believed it (the estimate moved by
    /// the known delay, along its turn, from its anchor while coasting), m; test hook, valid
    /// between [`Expert::act`] and the env's step.
    #[doc(hidden)]
    pub fn believed_obstacle_position(&self, env: &SwarmEnv, j: usize) -> Vector3<f64> {
        self.obstacle_now(&env.world, j)
    }

    /// Number of penalty terms of the fitness built in the last control step (0 when none was
    /// built; test/benchmark hook).
    #[doc(hidden)]
    pub fn fitness_terms(&self) -> usize {
        self.search.terms.len()
    }

    /// Test hook: use the reference fitness (every term within the sphere bound, one loop over
    /// all terms) instead of the culled, subgroup-blocked one. Both give bit-identical fitness
    /// values, PSO runs and trajectories (tested); the reference is kept to prove it.
    #[doc(hidden)]
    pub fn use_reference_fitness(&mut self, on: bool) {
        self.search.reference = on;
    }
}

/// The positions x(0), …, x(N) of the MPC's model (eq. 11: p(l+1) = p(l) + Ts·v(l),
/// v(l+1) = v(l) + Ts·u(l)) from `x0` under the inputs `u` (interleaved, 3N, m/s²), into
/// `out` (3(N + 1)), m.
fn rollout(x0: &[f64; 6], u: &[f64], ts: f64, out: &mut [f64]) {
    let mut p = Vector3::new(x0[0], x0[1], x0[2]);
    let mut v = Vector3::new(x0[3], x0[4], x0[5]);
    out[..3].copy_from_slice(p.as_slice());
    for (l, ul) in u.chunks_exact(3).enumerate() {
        p += v * ts;
        v += Vector3::new(ul[0], ul[1], ul[2]) * ts;
        out[3 * (l + 1)..3 * (l + 2)].copy_from_slice(p.as_slice());
    }
}

/// Per-step record of a closed-loop episode (for figures and replays). Arrays are flat,
/// step-major; positions in m, world frame (x forward, y left, z up). Record k is the state
/// at step k, when the expert decided (before the env's step k → k + 1).
#[derive(Clone, Debug, Default)]
pub struct Trace {
    pub steps: usize,
    pub n_drones: usize,
    pub n_obstacles: usize,
    pub n_groups: usize,
    /// Time of each record, s.
    pub t: Vec<f64>,
    /// Drone positions, steps × N × 3.
    pub drones: Vec<f64>,
    pub alive: Vec<bool>,
    /// True obstacle positions and filter estimates, steps × M × 3.
    pub obstacles: Vec<f64>,
    pub estimates: Vec<f64>,
    /// Commanded shift per subgroup at the end of the horizon, steps × G × 3.
    pub shift: Vec<f64>,
    /// Applied accelerations, steps × N × 3.
    pub accel: Vec<f64>,
    pub phase: Vec<u8>,
    pub pso_ran: Vec<bool>,
    /// Min over live drones and obstacles of the true 3-D distance at this step, m.
    pub min_obstacle_distance: Vec<f64>,
    /// Each drone's nominal formation slot, steps × N × 3.
    pub slots: Vec<f64>,
    /// The position block of the covariance of each estimate (the rows of `estimates`),
    /// steps × M × 3 × 3, m² (NaN: no estimate).
    pub estimate_cov: Vec<f64>,
    /// Points per predicted path: the planner's prediction steps + 1.
    pub prediction_len: usize,
    /// Each estimate's path as the planner predicts it, l = 0, …, prediction steps ahead
    /// ([`Expert::predicted_obstacle_position`]), steps × M × `prediction_len` × 3 (NaN: no
    /// estimate).
    pub predictions: Vec<f64>,
    /// Points per MPC plan: N_h + 1.
    pub plan_len: usize,
    /// Each drone's MPC plan x(0), …, x(N_h) ([`Expert::record_plans`]), steps × N ×
    /// `plan_len` × 3 (NaN: crashed drone, failed solve or no MPC).
    pub plans: Vec<f64>,
    /// An obstacle estimate newly entered the trigger zone at this step.
    pub onset: Vec<bool>,
    /// Each drone's cause code of the env's step from this record to the next (0 none,
    /// 1 obstacle collision, 2 drone collision, 3 out of bounds, 4 ground), steps × N.
    pub causes: Vec<u8>,
}

impl Trace {
    fn record(&mut self, env: &SwarmEnv, ex: &Expert) {
        let w = &env.world;
        self.steps += 1;
        self.n_drones = w.n_drones();
        self.n_obstacles = w.obstacles.len();
        self.n_groups = ex.n_groups;
        self.t.push(w.time());
        for i in 0..w.n_drones() {
            self.drones.extend_from_slice(w.pos[i].as_slice());
            self.alive.push(w.alive[i]);
            self.accel.extend_from_slice(ex.accel[i].as_slice());
            self.slots.extend_from_slice(w.slot(i).as_slice());
        }
        let np = ex.prediction_steps();
        self.prediction_len = np + 1;
        self.plan_len = ex.horizon + 1;
        match ex.plans() {
            Some(p) => self.plans.extend_from_slice(p),
            None => self.plans.extend(std::iter::repeat_n(
                f64::NAN,
                w.n_drones() * self.plan_len * 3,
            )),
        }
        self.onset.push(ex.info.onset);
        let mut dmin = f64::INFINITY;
        for (j, o) in w.obstacles.iter().enumerate() {
            self.obstacles.extend_from_slice(o.pos.as_slice());
            // The obstacle's filter, or with tracks the nearest confirmed track (NaN: none).
            let row = if w.cfg.sensor.tracks() {
                w.filters
                    .iter()
                    .enumerate()
                    .min_by(|(_, a), (_, b)| {
                        (a.position() - o.pos)
                            .norm()
                            .total_cmp(&(b.position() - o.pos).norm())
                    })
                    .map(|(r, _)| r)
            } else {
                Some(j)
            };
            match row {
                Some(r) => {
                    let f = &w.filters[r];
                    self.estimates.extend_from_slice(f.position().as_slice());
                    let c = f.covariance();
                    for a in 0..3 {
                        for b in 0..3 {
                            self.estimate_cov.push(c[(a, b)]);
                        }
                    }
                    for l in 0..=np {
                        let p = ex.predicted_obstacle_position(env, r, l);
                        self.predictions.extend_from_slice(p.as_slice());
                    }
                }
                None => {
                    self.estimates.extend_from_slice(&[f64::NAN; 3]);
                    self.estimate_cov.extend_from_slice(&[f64::NAN; 9]);
                    self.predictions
                        .extend(std::iter::repeat_n(f64::NAN, 3 * (np + 1)));
                }
            }
            for i in 0..w.n_drones() {
                if w.alive[i] {
                    dmin = dmin.min((w.pos[i] - o.pos).norm());
                }
            }
        }
        self.min_obstacle_distance.push(dmin);
        for s in &ex.info.shift {
            self.shift.extend_from_slice(s);
        }
        self.phase.push(ex.info.phase);
        self.pso_ran.push(ex.info.pso_ran);
    }
}

/// Runs the episode under way in `env` (reset it first) to its end with the expert in the
/// loop; the metrics are then `env.metrics()`. With `trace`, records every step.
pub fn run_episode(
    env: &mut SwarmEnv,
    expert: &mut Expert,
    mut trace: Option<&mut Trace>,
) -> Result<(), EnvError> {
    let mut actions = vec![0.0f32; 3 * env.n_drones()];
    let kept = expert.plans.is_some();
    expert.record_plans(kept || trace.is_some());
    let mut run = || -> Result<(), EnvError> {
        while env.status() == Status::Running {
            actions.copy_from_slice(expert.act(env)?);
            if let Some(tr) = trace.as_deref_mut() {
                tr.record(env, expert);
            }
            env.step(&actions)?;
            if let Some(tr) = trace.as_deref_mut() {
                tr.causes.extend(env.causes().iter().map(|&c| c as u8));
            }
        }
        Ok(())
    };
    let out = run();
    expert.record_plans(kept);
    out
}

/// Runs one expert episode per seed (in parallel over episodes with rayon) and returns each
/// episode's metrics, in seed order. Each episode: `SwarmEnv::new(scenario, seed)`,
/// `reset(Some(seed))`, expert in the loop to the end. Timing figures are wall-clock and
/// include contention between the parallel episodes.
pub fn evaluate_seeds(
    scenario: &crate::config::ScenarioConfig,
    expert: &ExpertConfig,
    seeds: &[u64],
) -> Result<Vec<crate::env::metrics::EpisodeMetrics>, ConfigError> {
    use rayon::prelude::*;
    scenario.validate()?;
    expert.validate()?;
    // One fast-MPC model for every episode (same scenario, same weights).
    let model = match (expert.mpc_solver, expert.ablation) {
        (MpcSolverKind::Fast, a) if a != Ablation::RepulsionOnly => {
            Some(FastMpcModel::new(&expert.mpc_params(scenario)).map_err(|e| mpc_err(&e))?)
        }
        _ => None,
    };
    seeds
        .par_iter()
        .map(|&seed| {
            let mut env = SwarmEnv::new(scenario.clone(), seed)?;
            env.reset(Some(seed));
            let mut ex = Expert::new_sharing(expert.clone(), &env, model.as_ref())?;
            run_episode(&mut env, &mut ex, None)
                .map_err(|e| ConfigError::new("expert", e.to_string()))?;
            Ok(env.metrics())
        })
        .collect()
}
