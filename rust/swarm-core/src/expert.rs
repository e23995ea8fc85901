//! The hybrid PSO-MPC expert (SPEC §4): one implementation, used both as the closed-loop
//! controller of [`run_episode`] and as a policy ([`Expert::act`]) over a [`SwarmEnv`].
//!
//! Each control step, in this order: (1) the filters have been updated with this step's
//! measurement (by the world); (2) trigger check; (3) PSO if scheduled; (4) references;
//! (5) MPC per drone; (6) repulsion and return terms added, saturation; (7) the env applies
//! the input. The controller reads its own drones' states and the filters' estimates, never
//! the true obstacle states.
//!
//! Two variants (`variant`) and ablations (`ablation`) are selected by configuration:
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

use crate::dynamics::saturate;
use crate::env::{Status, SwarmEnv};
use crate::error::{ConfigError, EnvError};
use crate::metrics::ControllerReport;
use crate::mpc::{Mpc, MpcError, MpcParams, MpcSolver, MpcSolverKind, MpcStatus};
use crate::mpc_fast::FastMpcModel;
use crate::pso::{Pso, PsoError, PsoParams};
use crate::repulsion;
use crate::world::World;

/// Swarm size from which the drone–drone repulsion uses a spatial hash instead of all pairs.
const GRID_MIN_DRONES: usize = 48;

/// Which reading of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Paper,
    Adaptive,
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
    /// Drone–drone repulsion: k_rep, and the distance below which it acts, m.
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
    /// MPC backend: `"fast"` (default, exact structure-exploiting solver, [`crate::mpc_fast`])
    /// or `"clarabel"` (the interior-point reference). Both solve the same QP (eq. 10–12).
    pub mpc_solver: MpcSolverKind,
}

impl Default for ExpertConfig {
    /// The adaptive variant (ours, SPEC §4.3).
    fn default() -> Self {
        Self {
            variant: Variant::Adaptive,
            ablation: Ablation::None,
            trigger_distance_m: 22.0,
            pso: PsoParams::default(),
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
            k_rep: 8.0,
            repulsion_distance_m: 1.5,
            k_obs: 15.0,
            obstacle_margin_m: 2.0,
            q_pos: 10.0,
            q_vel: 1.0,
            r: 0.1,
            pd_kp: 1.0,
            pd_kd: 2.0,
            response_threshold_mps2: 0.5,
            mpc_solver: MpcSolverKind::Fast,
        }
    }
}

impl ExpertConfig {
    /// The paper variant (SPEC §4.2): eq. 7 with d_min = 2 m.
    pub fn paper() -> Self {
        Self {
            variant: Variant::Paper,
            d_min_m: 2.0,
            ..Self::default()
        }
    }

    /// The adaptive variant (SPEC §4.3), the default.
    pub fn adaptive() -> Self {
        Self::default()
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

    /// The per-drone MPC's parameters (eq. 10–12) for scenario `sc`.
    pub fn mpc_params(&self, sc: &crate::ScenarioConfig) -> MpcParams {
        MpcParams {
            ts: sc.ts,
            horizon: sc.horizon,
            q_pos: self.q_pos,
            q_vel: self.q_vel,
            r: self.r,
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
        if self.return_threshold_steps == 0 {
            return bad("return_threshold_steps", "must be ≥ 1".into());
        }
        self.pso.validate().map_err(|e| pso_err(&e))?;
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

/// The fitness's penalty terms `max(d_min − ‖d0 + r·(Δc_g − base_g)‖, 0)²`, structure of
/// arrays (one contiguous array per field, in insertion order, so the fitness sums them in
/// exactly the order of the original array-of-structs code: bit-identical values).
#[derive(Clone, Debug, Default)]
struct Terms {
    d0x: Vec<f64>,
    d0y: Vec<f64>,
    d0z: Vec<f64>,
    r: Vec<f64>,
    g: Vec<usize>,
    /// Terms are pushed in drone order, and drones are numbered subgroup by subgroup, so the
    /// terms of subgroup g are the contiguous range `group_start[g]..group_start[g + 1]`
    /// (filled by [`Terms::finish`]; G + 1 entries).
    group_start: Vec<usize>,
    /// Blocks of at most [`CHUNK`] consecutive terms of one subgroup (`chunk_end[c]` is the
    /// end of block c, its start the previous block's end) and, per block, a box in the space
    /// of δ = Δc_g − base_g outside of which every term of the block is 0: term j is non-zero
    /// only if ‖d0_j + r_j·δ‖ < d_min, i.e. δ in the ball of centre −d0_j/r_j and radius
    /// d_min/r_j; the box bounds these balls (radius with a 1e-6 relative margin).
    chunk_end: Vec<usize>,
    chunk_lo: Vec<[f64; 3]>,
    chunk_hi: Vec<[f64; 3]>,
    /// Per subgroup, its first block (G + 1 entries).
    group_chunk: Vec<usize>,
}

/// Terms per block of the blocked fitness.
const CHUNK: usize = 8;

impl Terms {
    fn with_capacity(n: usize, groups: usize) -> Self {
        Self {
            d0x: Vec::with_capacity(n),
            d0y: Vec::with_capacity(n),
            d0z: Vec::with_capacity(n),
            r: Vec::with_capacity(n),
            g: Vec::with_capacity(n),
            group_start: vec![0; groups + 1],
            chunk_end: Vec::with_capacity(n / CHUNK + groups + 1),
            chunk_lo: Vec::with_capacity(n / CHUNK + groups + 1),
            chunk_hi: Vec::with_capacity(n / CHUNK + groups + 1),
            group_chunk: vec![0; groups + 1],
        }
    }
    /// Fills `group_start` (the terms' subgroups are non-decreasing, see the field) and the
    /// blocks with their boxes for `d_min` (`dpg` = 2: δ_z is always 0, no z bound).
    fn finish(&mut self, dmin: f64, dpg: usize) {
        let groups = self.group_start.len() - 1;
        self.chunk_end.clear();
        self.chunk_lo.clear();
        self.chunk_hi.clear();
        let rho0 = dmin * (1.0 + 1e-6);
        let mut j = 0;
        for g in 0..groups {
            self.group_start[g] = j;
            self.group_chunk[g] = self.chunk_end.len();
            let start = j;
            while j < self.g.len() && self.g[j] == g {
                j += 1;
            }
            let mut c0 = start;
            while c0 < j {
                let c1 = (c0 + CHUNK).min(j);
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for t in c0..c1 {
                    // r ≥ 1/N_h > 0 for every term.
                    let r = self.r[t];
                    let rho = rho0 / r + 1e-9;
                    for (c, d0) in [self.d0x[t], self.d0y[t], self.d0z[t]]
                        .into_iter()
                        .enumerate()
                    {
                        let centre = -d0 / r;
                        lo[c] = lo[c].min(centre - rho);
                        hi[c] = hi[c].max(centre + rho);
                    }
                }
                if dpg == 2 {
                    lo[2] = f64::NEG_INFINITY;
                    hi[2] = f64::INFINITY;
                }
                self.chunk_end.push(c1);
                self.chunk_lo.push(lo);
                self.chunk_hi.push(hi);
                c0 = c1;
            }
        }
        self.group_start[groups] = j;
        self.group_chunk[groups] = self.chunk_end.len();
        debug_assert_eq!(j, self.g.len(), "terms out of subgroup order");
    }
    fn clear(&mut self) {
        self.d0x.clear();
        self.d0y.clear();
        self.d0z.clear();
        self.r.clear();
        self.g.clear();
    }
    fn push(&mut self, d0: Vector3<f64>, r: f64, g: usize) {
        self.d0x.push(d0.x);
        self.d0y.push(d0.y);
        self.d0z.push(d0.z);
        self.r.push(r);
        self.g.push(g);
    }
    fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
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
    /// PSO dimensions per subgroup (2 for paper, 3 for adaptive).
    dpg: usize,
    mpcs: Vec<Mpc>,
    pso: Pso,
    // -- avoidance state (reset per episode) --
    phase: Phase,
    in_zone: Vec<bool>,
    quiet_steps: usize,
    /// Paper: the held Δc. Adaptive: the target of the current ramp.
    target: Vec<f64>,
    /// Adaptive: shift at the start of the current ramp, and its step.
    ramp_from: Vec<f64>,
    ramp_k0: usize,
    /// Adaptive: length of the current ramp, steps (N_h, or longer for the return).
    ramp_len: usize,
    last_k: Option<usize>,
    last_seed: u64,
    // -- scratch (no per-step allocation) --
    actions: Vec<f32>,
    accel: Vec<Vector3<f64>>,
    xref: Vec<[f64; 6]>,
    terms: Terms,
    /// Spatial hash of the drones for the repulsion of large swarms.
    grid: repulsion::NeighbourGrid,
    /// Scratch of `build_terms`: obstacle estimates that may come within reach of a drone.
    near: Vec<usize>,
    /// Test hook: evaluate the fitness with the reference code (no culling beyond the
    /// sphere test, array-of-terms loop) instead of the culled, subgroup-blocked one.
    reference_fitness: bool,
    /// Scratch of the fitness: Δc_g − base_g per coordinate.
    delta: Vec<f64>,
    base: Vec<f64>,
    zero: Vec<f64>,
    best: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    pub info: StepInfo,
    /// Figures of the last control step.
    step: StepReport,
    /// Recorded MPC instances (only when [`Expert::record_mpc_instances`] is on).
    recorded: Option<Vec<MpcInstance>>,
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
        let n = sc.n_drones();
        let g = sc.swarm.n_groups;
        let params = cfg.mpc_params(sc);
        let mpcs = if cfg.ablation == Ablation::RepulsionOnly {
            Vec::new()
        } else {
            Mpc::build_sharing(cfg.mpc_solver, &params, n, model).map_err(|e| mpc_err(&e))?
        };
        let dpg = if cfg.variant == Variant::Paper { 2 } else { 3 };
        let dim = dpg * g;
        let pso = Pso::new(dim, &cfg.pso).map_err(|e| pso_err(&e))?;
        let mut lower = vec![-cfg.shift_bound_xy_m; dim];
        let mut upper = vec![cfg.shift_bound_xy_m; dim];
        if dpg == 3 {
            for gi in 0..g {
                lower[3 * gi + 2] = cfg.shift_bounds_z_m[0];
                upper[3 * gi + 2] = cfg.shift_bounds_z_m[1];
            }
        }
        let n_obs = sc.max_obstacle_count();
        let np = if dpg == 3 {
            cfg.prediction_steps
        } else {
            sc.horizon
        };
        Ok(Self {
            n,
            n_groups: g,
            per_group: sc.swarm.drones_per_group,
            horizon: sc.horizon,
            ts: sc.ts,
            max_acc: sc.swarm.max_acc,
            max_acc_z: sc.swarm.max_acc_z,
            dpg,
            mpcs,
            pso,
            phase: Phase::Cruise,
            in_zone: vec![false; n_obs],
            quiet_steps: 0,
            target: vec![0.0; dim],
            ramp_from: vec![0.0; dim],
            ramp_k0: 0,
            ramp_len: sc.horizon,
            last_k: None,
            last_seed: 0,
            actions: vec![0.0; 3 * n],
            accel: vec![Vector3::zeros(); n],
            xref: vec![[0.0; 6]; sc.horizon],
            terms: Terms::with_capacity(n * np * n_obs.max(1), g),
            near: Vec::with_capacity(n_obs),
            grid: repulsion::NeighbourGrid::with_capacity(n),
            reference_fitness: false,
            delta: vec![0.0; dim],
            base: vec![0.0; dim],
            zero: vec![0.0; dim],
            best: vec![0.0; dim],
            lower,
            upper,
            info: StepInfo {
                pso_ran: false,
                onset: false,
                penalty_before: f64::NAN,
                penalty_after: f64::NAN,
                phase: 0,
                shift: vec![[0.0; 3]; g],
            },
            recorded: None,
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
            && sc.max_obstacle_count() <= self.in_zone.len()
    }

    fn reset_state(&mut self) {
        self.phase = Phase::Cruise;
        self.in_zone.fill(false);
        self.quiet_steps = 0;
        self.target.fill(0.0);
        self.ramp_from.fill(0.0);
        self.ramp_k0 = 0;
        self.ramp_len = self.horizon;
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
        let total = t0.elapsed().as_secs_f64() * 1e6;
        self.step.step_us = total;
        self.step.split_us = [pso_us, mpc_us, (total - pso_us - mpc_us).max(0.0)];
        Ok(true)
    }

    /// Adaptive: starts a ramp at step `k` from the shift commanded now to `new_target`,
    /// lasting N_h steps, or with `rate` (m/s) at least ‖Δ‖/rate (the longest subgroup's).
    fn start_ramp(&mut self, k: usize, new_target: Option<&[f64]>, rate: Option<f64>) {
        for i in 0..self.target.len() {
            // ramp() of index i reads only index i of ramp_from/target.
            let now = self.ramp(i / 3, i % 3, k);
            self.ramp_from[i] = now;
            self.target[i] = new_target.map_or(0.0, |t| t[i]);
        }
        let mut longest: f64 = 0.0;
        for g in 0..self.n_groups {
            let d2: f64 = (0..3)
                .map(|c| (self.target[3 * g + c] - self.ramp_from[3 * g + c]).powi(2))
                .sum();
            longest = longest.max(d2.sqrt());
        }
        self.ramp_k0 = k;
        self.ramp_len = match rate {
            Some(r) => self.horizon.max((longest / (r * self.ts)).ceil() as usize),
            None => self.horizon,
        };
    }

    /// The shift of subgroup `g` commanded at step `k` (adaptive ramp), component `c`.
    #[inline]
    fn ramp(&self, g: usize, c: usize, k: usize) -> f64 {
        let i = 3 * g + c;
        let frac = ((k - self.ramp_k0) as f64 / self.ramp_len as f64).min(1.0);
        self.ramp_from[i] + frac * (self.target[i] - self.ramp_from[i])
    }

    /// One control step; returns the time spent in PSO and in the MPC solves, µs.
    fn control(&mut self, env: &mut SwarmEnv) -> (f64, f64) {
        let w = &env.world;
        let k = w.k;
        let mode = self.cfg.ablation;
        let n_obs = w.filters.len();
        let dtrig = self.cfg.trigger_distance_m;

        // (2) Trigger check: horizontal distance of any live drone to each estimate.
        let mut onset = false;
        let mut any_zone = false;
        let mut front_threat = false;
        for j in 0..n_obs {
            let est = w.filters[j].position();
            let mut inside = false;
            for i in 0..self.n {
                if w.alive[i] && (w.pos[i] - est).xy().norm() < dtrig {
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
            // Δc back to 0 (adaptive: ramped from where it is, rate-limited).
            if self.dpg == 3 {
                self.start_ramp(k, None, Some(self.cfg.return_shift_rate_mps));
            } else {
                self.target.fill(0.0);
            }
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

        // The paper's climb rule (also kept by `no_pso`): the front subgroup's reference
        // altitude is z0 + H_clear while a front drone is within d_trig of an obstacle.
        let climb =
            if front_threat && (self.cfg.variant == Variant::Paper || mode == Ablation::NoPso) {
                self.cfg.climb_height_m
            } else {
                0.0
            };

        // (3) PSO, at most once per step, on onset or when the held plan is in conflict.
        let pso_enabled = !matches!(mode, Ablation::NoPso | Ablation::RepulsionOnly);
        self.terms.clear();
        self.info.pso_ran = false;
        self.info.onset = onset;
        self.info.penalty_before = f64::NAN;
        self.info.penalty_after = f64::NAN;
        let mut pso_us = 0.0;
        self.step.pso_us = None;
        let mut mpc_us = 0.0;
        if pso_enabled && any_zone && self.phase == Phase::Avoiding {
            let has_terms = self.build_terms(w, k, climb);
            let held = if has_terms {
                self.target_penalty()
            } else {
                0.0
            };
            self.info.penalty_before = held;
            if onset || held > 0.0 {
                let t0 = Instant::now();
                self.run_pso(&mut env.world.rngs.expert, k);
                pso_us = t0.elapsed().as_secs_f64() * 1e6;
                self.info.pso_ran = true;
                self.step.pso_us = Some(pso_us);
                self.info.penalty_after = self.target_penalty();
            }
        }
        let w = &env.world;

        // (4)–(6) References, MPC, repulsion, return, saturation.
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
            self.grid
                .rebuild(&w.pos, &w.alive, self.cfg.repulsion_distance_m);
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
                let x0 = [p.x, p.y, p.z, v.x, v.y, v.z];
                if let Some(rec) = self.recorded.as_mut() {
                    rec.push(MpcInstance {
                        drone: i,
                        k,
                        x0,
                        x_ref: self.xref.clone(),
                    });
                }
                let t1 = Instant::now();
                let sol = self.mpcs[i].solve(&x0, &self.xref);
                let dt = t1.elapsed().as_secs_f64() * 1e6;
                mpc_us += dt;
                self.step.mpc_us.push(dt);
                if sol.status == MpcStatus::Solved {
                    Vector3::from(sol.u0)
                } else {
                    fallbacks += 1;
                    Vector3::zeros()
                }
            };
            u += if use_grid {
                self.grid
                    .from_drones(i, &w.pos, self.cfg.repulsion_distance_m, self.cfg.k_rep)
            } else {
                repulsion::from_drones(
                    i,
                    &w.pos,
                    &w.alive,
                    self.cfg.repulsion_distance_m,
                    self.cfg.k_rep,
                )
            };
            for f in &w.filters {
                u += repulsion::push(p, f.position(), r_obs, self.cfg.k_obs);
            }
            if returning {
                // eq. 13: u_rigid = β·(slot − p). The adaptive variant pulls towards the
                // ramped reference (slot + s(k)) so it does not fight the ramp.
                let target = if self.dpg == 3
                    && mode != Ablation::NoPso
                    && mode != Ablation::RepulsionOnly
                {
                    slot_now + Vector3::from(self.ref_shift(g, k, 0, climb))
                } else {
                    slot_now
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

    /// Reference offset of subgroup g from its nominal slot at l steps ahead of step k, m.
    fn ref_shift(&self, g: usize, k: usize, l: usize, climb: f64) -> [f64; 3] {
        let dz = if g == 0 { climb } else { 0.0 };
        match (self.cfg.ablation, self.dpg) {
            (Ablation::NoPso | Ablation::RepulsionOnly, _) => [0.0, 0.0, dz],
            (_, 2) => {
                // Paper (eq. 8): linear interpolation from the unshifted slot, l/N_h of Δc.
                let f = l as f64 / self.horizon as f64;
                [f * self.target[2 * g], f * self.target[2 * g + 1], dz]
            }
            _ => [
                self.ramp(g, 0, k + l),
                self.ramp(g, 1, k + l),
                self.ramp(g, 2, k + l),
            ],
        }
    }

    /// Predicted position of obstacle estimate `f` l steps ahead (static for `no_prediction`).
    #[inline]
    fn predict(&self, f: &crate::kalman::CvKalman, l: usize) -> Vector3<f64> {
        if self.cfg.ablation == Ablation::NoPrediction {
            f.position()
        } else {
            f.predict_position(l)
        }
    }

    /// Precomputes the fitness's penalty terms for the current state (pruning pairs that no
    /// admissible shift can bring within d_min). Returns false when there is nothing to
    /// penalise at all.
    #[inline(never)]
    fn build_terms(&mut self, w: &World, k: usize, climb: f64) -> bool {
        self.terms.clear();
        let dmin = self.cfg.d_min_m;
        let b = self.cfg.shift_bound_xy_m;
        let zmax = self.cfg.shift_bounds_z_m[0]
            .abs()
            .max(self.cfg.shift_bounds_z_m[1].abs());
        if self.dpg == 2 {
            // Paper, eq. 7: front subgroup only, against the priority obstacle: of those in the
            // zone, the one nearest the front subgroup.
            self.base.fill(0.0);
            let m = self.per_group;
            let mut fc = Vector3::zeros();
            let mut cnt = 0.0;
            for i in 0..m {
                if w.alive[i] {
                    fc += w.pos[i];
                    cnt += 1.0;
                }
            }
            if cnt == 0.0 {
                return false;
            }
            fc /= cnt;
            let mut best: Option<(f64, usize)> = None;
            for (j, f) in w.filters.iter().enumerate() {
                if self.in_zone[j] {
                    let d = (f.position() - fc).xy().norm();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, j));
                    }
                }
            }
            let Some((_, j)) = best else { return false };
            let f = &w.filters[j];
            let z_ref = w.formation.slot(0, w.time()).z + climb;
            let smax = b * std::f64::consts::SQRT_2;
            let nh = self.horizon;
            for i in 0..m {
                if !w.alive[i] {
                    continue;
                }
                let (p, v) = (w.pos[i], w.vel[i]);
                for l in 1..=nh {
                    let r = l as f64 / nh as f64;
                    let lt = l as f64 * self.ts;
                    let pt = Vector3::new(p.x + lt * v.x, p.y + lt * v.y, p.z + r * (z_ref - p.z));
                    let d0 = pt - self.predict(f, l);
                    if d0.norm() < dmin + r * smax
                        && (self.reference_fitness || !self.always_zero(d0, r, 0))
                    {
                        self.terms.push(d0, r, 0);
                    }
                }
            }
            self.terms.finish(self.cfg.d_min_m, self.dpg);
        } else {
            // Adaptive: every live drone against every obstacle over N_p steps, the reference
            // ramping from the commanded shift s(k) to the candidate within N_h steps.
            for g in 0..self.n_groups {
                for c in 0..3 {
                    self.base[3 * g + c] = self.ramp(g, c, k);
                }
            }
            let t = w.time();
            let np = self.cfg.prediction_steps;
            let nh = self.horizon as f64;
            for i in 0..self.n {
                if !w.alive[i] {
                    continue;
                }
                let g = w.formation.group_of(i);
                let s = Vector3::new(self.base[3 * g], self.base[3 * g + 1], self.base[3 * g + 2]);
                let smax = {
                    let dx = b + s.x.abs();
                    let dy = b + s.y.abs();
                    let dz = zmax + s.z.abs();
                    (dx * dx + dy * dy + dz * dz).sqrt()
                };
                let err = w.pos[i] - w.formation.slot(i, t) - s;
                let pt_at = |l: usize| {
                    let decay = (1.0 - l as f64 / nh).max(0.0);
                    w.formation.slot(i, t + l as f64 * self.ts) + s + err * decay
                };
                // Obstacle estimates that can contribute a term for this drone. d0(l) = pt(l) −
                // prediction(l) is piecewise linear in l (slots move at the cruise velocity,
                // the prediction is constant-velocity, the tracking error decays linearly to 0
                // at l = N_h), so its distance from the origin over l ∈ [1, N_p] is bounded
                // below by the distance of two segments. An estimate farther than the largest
                // sphere radius d_min + smax (plus a margin far above rounding) adds no term.
                self.near.clear();
                if self.reference_fitness {
                    self.near.extend(0..w.filters.len());
                } else {
                    let lk = (self.horizon).clamp(1, np);
                    let (p1, pk, pn) = (pt_at(1), pt_at(lk), pt_at(np));
                    let reach = (dmin + smax) * (1.0 + 1e-6) + 1e-6;
                    for (j, f) in w.filters.iter().enumerate() {
                        let a = p1 - self.predict(f, 1);
                        let bk = pk - self.predict(f, lk);
                        let c = pn - self.predict(f, np);
                        if segment_dist2(a, bk).min(segment_dist2(bk, c)) < reach * reach {
                            self.near.push(j);
                        }
                    }
                }
                if self.near.is_empty() {
                    continue;
                }
                for l in 1..=np {
                    let r = (l as f64 / nh).min(1.0);
                    let pt = pt_at(l);
                    for &j in &self.near {
                        let d0 = pt - self.predict(&w.filters[j], l);
                        if d0.norm() < dmin + r * smax
                            && (self.reference_fitness || !self.always_zero(d0, r, g))
                        {
                            self.terms.push(d0, r, g);
                        }
                    }
                }
            }
        }
        self.terms.finish(self.cfg.d_min_m, self.dpg);
        !self.terms.is_empty()
    }

    /// True when the term (d0, r, g) is 0 for every admissible shift: the box
    /// {d0 + r·(Δc_g − base_g) : Δc_g ∈ [lower, upper]} stays farther than d_min (with a margin
    /// of 1e-6 relative, far above the rounding of the fitness's own arithmetic) from the
    /// origin. Such a term never adds to the sum, so dropping it changes no bit of the fitness.
    #[inline]
    fn always_zero(&self, d0: Vector3<f64>, r: f64, g: usize) -> bool {
        let dpg = self.dpg;
        let mut q2 = 0.0;
        for c in 0..3 {
            let (lo, hi) = if c < dpg {
                let o = dpg * g + c;
                (self.lower[o] - self.base[o], self.upper[o] - self.base[o])
            } else {
                (0.0, 0.0)
            };
            let (a, b) = (d0[c] + r * lo, d0[c] + r * hi);
            let q = if a > 0.0 {
                a
            } else if b < 0.0 {
                -b
            } else {
                0.0
            };
            q2 += q * q;
        }
        let far = self.cfg.d_min_m * (1.0 + 1e-6);
        q2 > far * far
    }

    /// Number of penalty terms of the fitness built in the last control step (0 when none was
    /// built; test/benchmark hook).
    #[doc(hidden)]
    pub fn fitness_terms(&self) -> usize {
        self.terms.r.len()
    }

    /// Test hook: use the reference fitness (every term within the sphere bound, one loop over
    /// all terms) instead of the culled, subgroup-blocked one. Both give bit-identical fitness
    /// values, PSO runs and trajectories (tested); the reference is kept to prove it.
    #[doc(hidden)]
    pub fn use_reference_fitness(&mut self, on: bool) {
        self.reference_fitness = on;
    }

    /// W·Σ max(d_min − ‖d0 + r·(Δc_g − base_g)‖, 0)² over the precomputed terms, for the
    /// held plan `target`.
    fn target_penalty(&mut self) -> f64 {
        let f = Fitness {
            terms: &self.terms,
            base: &self.base,
            dpg: self.dpg,
            dmin: self.cfg.d_min_m,
            w: self.cfg.penalty_weight,
            wz: self.cfg.vertical_cost_weight,
            reference: self.reference_fitness,
        };
        f.penalty(&self.target, &mut self.delta, 0.0, f64::INFINITY)
    }

    #[inline(never)]
    fn run_pso(&mut self, rng: &mut rand_chacha::ChaCha8Rng, k: usize) {
        let dpg = self.dpg;
        let f = Fitness {
            terms: &self.terms,
            base: &self.base,
            dpg,
            dmin: self.cfg.d_min_m,
            w: self.cfg.penalty_weight,
            wz: self.cfg.vertical_cost_weight,
            reference: self.reference_fitness,
        };
        let delta = &mut self.delta;
        let fitness = |x: &[f64], bound: f64| -> f64 { f.value(x, delta, bound) };
        let seeds: [&[f64]; 2] = [&self.target, &self.zero];
        match self
            .pso
            .minimize_bounded(fitness, &self.lower, &self.upper, &seeds, rng)
        {
            Ok(r) => self.best.copy_from_slice(r.best_position),
            Err(_) => return, // dimensions are fixed at construction: cannot happen
        }
        let best = std::mem::take(&mut self.best);
        if dpg == 3 {
            self.start_ramp(k, Some(&best), None);
        } else {
            self.target.copy_from_slice(&best);
        }
        self.best = best;
    }
}

/// Squared distance from the origin to the segment [a, b].
#[inline]
fn segment_dist2(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 0.0 {
        (-a.dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t).norm_squared()
}

/// The PSO fitness: Σ_g (Δc_x² + Δc_y² [+ w_z·Δc_z²]) + W·Σ_terms max(d_min − ‖…‖, 0)²
/// (eq. 7 and its adaptive reading).
struct Fitness<'a> {
    terms: &'a Terms,
    base: &'a [f64],
    dpg: usize,
    dmin: f64,
    w: f64,
    wz: f64,
    /// Evaluate with [`Fitness::penalty_reference`] (the pre-blocking code) instead of
    /// [`Fitness::penalty_blocked`].
    reference: bool,
}

impl Fitness<'_> {
    /// The fitness of `x`, exact when it is below `bound`; otherwise possibly a partial sum
    /// that is already ≥ `bound` (every term is ≥ 0 and IEEE addition and multiplication are
    /// monotone, so the full sum is ≥ the partial one: the PSO's `value < personal best` test
    /// gets the same answer). Allocates nothing (`delta` is scratch of length `dim`).
    #[inline]
    fn value(&self, x: &[f64], delta: &mut [f64], bound: f64) -> f64 {
        let dpg = self.dpg;
        let mut c = 0.0;
        for g in 0..x.len() / dpg {
            c += x[dpg * g] * x[dpg * g] + x[dpg * g + 1] * x[dpg * g + 1];
            if dpg == 3 {
                c += self.wz * x[3 * g + 2] * x[3 * g + 2];
            }
        }
        if c >= bound {
            return c;
        }
        c + self.penalty(x, delta, c, bound)
    }

    /// `W·Σ` of the penalty terms; stops early once `c + W·partial ≥ bound`.
    #[inline]
    fn penalty(&self, x: &[f64], delta: &mut [f64], c: f64, bound: f64) -> f64 {
        if self.reference {
            self.penalty_reference(x, delta, c, bound)
        } else {
            self.penalty_blocked(x, c, bound)
        }
    }

    /// [`Fitness::penalty_reference`] one subgroup at a time: the subgroup's terms are
    /// contiguous, so its shift Δc_g − base_g is loaded once and the inner loop reads four
    /// contiguous arrays. The terms are summed in the same order with the same operations, so
    /// the value is bit-identical.
    #[inline]
    fn penalty_blocked(&self, x: &[f64], c: f64, bound: f64) -> f64 {
        let dpg = self.dpg;
        let dmin = self.dmin;
        let far2 = dmin * dmin * (1.0 + 1e-9);
        let t = self.terms;
        let mut pen = 0.0;
        for g in 0..t.group_start.len() - 1 {
            let (c_first, c_end) = (t.group_chunk[g], t.group_chunk[g + 1]);
            if c_first == c_end {
                continue;
            }
            let o = dpg * g;
            let sx = x[o] - self.base[o];
            let sy = x[o + 1] - self.base[o + 1];
            let sz = if dpg == 3 {
                x[o + 2] - self.base[o + 2]
            } else {
                0.0
            };
            for ci in c_first..c_end {
                let (lo, hi) = (&t.chunk_lo[ci], &t.chunk_hi[ci]);
                // δ outside the block's box: every term of the block is 0.
                if sx < lo[0] || sx > hi[0] || sy < lo[1] || sy > hi[1] || sz < lo[2] || sz > hi[2]
                {
                    continue;
                }
                let first = if ci == c_first {
                    t.group_start[g]
                } else {
                    t.chunk_end[ci - 1]
                };
                for j in first..t.chunk_end[ci] {
                    let r = t.r[j];
                    let dx = t.d0x[j] + r * sx;
                    let dy = t.d0y[j] + r * sy;
                    let dz = t.d0z[j] + r * sz;
                    // Same evaluation order as nalgebra's Vector3::norm: (x² + y²) + z².
                    let n2 = dx * dx + dy * dy + dz * dz;
                    if n2 > far2 {
                        continue;
                    }
                    let e = dmin - n2.sqrt();
                    if e > 0.0 {
                        pen += e * e;
                    }
                }
                if c + self.w * pen >= bound {
                    return self.w * pen;
                }
            }
        }
        self.w * pen
    }

    /// The reference penalty (the code before subgroup blocking, kept to test against).
    #[inline]
    fn penalty_reference(&self, x: &[f64], delta: &mut [f64], c: f64, bound: f64) -> f64 {
        let dpg = self.dpg;
        for (d, (xi, bi)) in delta.iter_mut().zip(x.iter().zip(self.base)) {
            *d = xi - bi;
        }
        let dmin = self.dmin;
        // ‖·‖² above this ⇒ ‖·‖ > d_min for certain (margin ≫ rounding): the term is 0 and
        // the square root can be skipped without changing any bit of the sum.
        let far2 = dmin * dmin * (1.0 + 1e-9);
        let t = self.terms;
        let n = t.r.len();
        let mut pen = 0.0;
        let mut i = 0;
        while i < n {
            let end = (i + 16).min(n);
            for j in i..end {
                let o = dpg * t.g[j];
                let r = t.r[j];
                let sz = if dpg == 3 { delta[o + 2] } else { 0.0 };
                let dx = t.d0x[j] + r * delta[o];
                let dy = t.d0y[j] + r * delta[o + 1];
                let dz = t.d0z[j] + r * sz;
                // Same evaluation order as nalgebra's Vector3::norm: (x² + y²) + z².
                let n2 = dx * dx + dy * dy + dz * dz;
                if n2 > far2 {
                    continue;
                }
                let e = dmin - n2.sqrt();
                if e > 0.0 {
                    pen += e * e;
                }
            }
            i = end;
            if end < n && c + self.w * pen >= bound {
                return self.w * pen;
            }
        }
        self.w * pen
    }
}

/// Per-step record of a closed-loop episode (for figures). Arrays are flat, step-major.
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
        }
        let mut dmin = f64::INFINITY;
        for (o, f) in w.obstacles.iter().zip(&w.filters) {
            self.obstacles.extend_from_slice(o.pos.as_slice());
            self.estimates.extend_from_slice(f.position().as_slice());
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
    while env.status() == Status::Running {
        actions.copy_from_slice(expert.act(env)?);
        if let Some(tr) = trace.as_deref_mut() {
            tr.record(env, expert);
        }
        env.step(&actions)?;
    }
    Ok(())
}

/// Runs one expert episode per seed (in parallel over episodes with rayon) and returns each
/// episode's metrics, in seed order. Each episode: `SwarmEnv::new(scenario, seed)`,
/// `reset(Some(seed))`, expert in the loop to the end. Timing figures are wall-clock and
/// include contention between the parallel episodes.
pub fn evaluate_seeds(
    scenario: &crate::ScenarioConfig,
    expert: &ExpertConfig,
    seeds: &[u64],
) -> Result<Vec<crate::metrics::EpisodeMetrics>, ConfigError> {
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
