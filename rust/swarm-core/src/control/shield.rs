//! A safety shield around any policy: each step it minimally changes the proposed normalised
//! actions of every live drone so that the predicted separation from the obstacle *estimates*
//! (and from neighbouring drones) stays above a margin over a short look-ahead.
//!
//! # Formulation (one small convex QP per drone that needs it)
//!
//! Decision: the drone's normalised action a ∈ R³ (the env's action space; world frame x
//! forward, y left, z up), the acceleration being u = S·a with S = diag(max_acc, max_acc,
//! max_acc_z) m/s² (SPEC §6). The shield works in the normalised space, so its objective
//! ‖a − a_prop‖² weighs a change of u_z by 1/max_acc_z² and of u_xy by 1/max_acc²: "minimal
//! change" is measured exactly as the env scales actions (a z-change costs 4× more per m/s² with
//! the paper's limits). a_prop is the proposal as the env would apply it (clipped to [−1, 1],
//! xy projected onto the unit disc).
//!
//! Prediction: a is held over the look-ahead l = 1..H (H = `horizon_steps`). With the env's
//! exact discrete dynamics (eq. 2–6, `dynamics::closed_form`: p ← p + Ts·v, v ← v + Ts·u)
//! p(l; a) = p + l·Ts·v + c_l·S·a, c_l = Ts²·l(l−1)/2 — affine in a. p(1) does not depend on
//! a (the position one step ahead is already fixed by the current velocity), so constraints
//! start at l = 2. With a flight controller's lag τ = `actuator_lag_s` (> 0: the quadrotor) the
//! acceleration moves from the last achieved one a_prev to the held command as
//! a_k = u + (a_prev − u)·β^(k+1), β = e^(−Ts/τ); p(l; a) stays affine in a, with c_l less the
//! share of a_prev (`Scene::set_coefficients`). The drone's own state is its true one. Obstacles follow the Kalman filters'
//! constant-velocity predictions p̂_j(l) = p̂_j + l·Ts·v̂_j (`world.filters`: exactly what the
//! expert and the observations see, never the true obstacle states). Live neighbours within
//! `neighbor_range_m` follow constant velocity (their current true state, as the observation
//! gives it). Crashed drones are ignored (they no longer interact).
//!
//! Barrier: the ball constraint ‖r(l; a)‖ ≥ d_l (r = drone − target) is non-convex; it is
//! replaced by a half-space n·r(l; a) ≥ d_l with a unit n, which implies the ball (‖r‖ ≥ n·r
//! for every unit n): conservative. The choice of n matters. The plain linearisation at the
//! proposal, n = r_prop/‖r_prop‖, fails head-on: before the crossing it points back along the
//! relative velocity (asking the drone to brake, which at 15 m/s it cannot do within a second)
//! and after the crossing forwards, so the steps contradict each other. Within one second the
//! drone can move the *miss vector* (the component of r perpendicular to the relative velocity
//! w) by metres but hardly the timing, so n is the normal of the sphere at the point that keeps
//! the longitudinal coordinate L = r·ŵ and moves the perpendicular part onto the sphere:
//! n = (L·ŵ + √(d² − L²)·m̂)/d with m̂ = r⊥/‖r⊥‖ (if ‖r⊥‖ ≈ 0, dead centre, the horizontal
//! perpendicular ẑ × ŵ). For |L| ≥ d it is the plain n = r/‖r‖. With this n a proposal outside
//! the ball satisfies the half-space (n·r ≥ d ⇔ the ball, on the proposal's side), so the
//! shield runs exactly when the proposal's predicted trajectory enters some ball, and passes
//! the proposal through otherwise.
//!
//! Margins: d_l = `obstacle_margin_m` + κ·σ_j(l) for obstacles, with σ_j(l)² the largest
//! diagonal entry of the filter's l-step position-prediction covariance
//! (`CvKalman::predict_position_cov`; the filter is isotropic, so this is its eigenvalue) and
//! κ = `covariance_sigmas`; `drone_margin_m` for neighbours. All distances are 3-D centre to
//! centre, in metres, as the env's contact checks (r = 1 m for obstacles, 0.5 m between
//! drones).
//!
//! Activation: the solver runs only if some (target, l ≥ 2) of the proposal is closer than
//! d_l; it then gets every pair with ‖r_prop(l)‖ < d_l + `activation_band_m`, the closest
//! `max_constraints` of them. After a solve the solution's trajectory is checked against every
//! pair; pairs it brings inside a ball that were not constrained are added (linearised at the
//! solution) and the QP is solved again, at most `max_rounds` times.
//!
//! QP: minimise ‖a − a_prop‖² + ρ·Σ s_k subject to n_k·r_k(a) ≥ d_k − s_k, s_k ≥ 0,
//! ‖a_xy‖ ≤ 1 (second-order cone: eq. 12's ‖u_xy‖ ≤ max_acc), |a_z| ≤ 1 (box: |u_z| ≤
//! max_acc_z). ρ = `slack_penalty` (per metre) is an exact penalty: whenever the hard problem is
//! feasible (and its multipliers are below ρ) the slacks are zero; otherwise the solution is the
//! action with the least total violation, and the drone is flagged `infeasible` (violation >
//! 1 mm). Solved with Clarabel (a fresh solver per QP: the problem's size changes from step to
//! step, and 4–70 variables solve in tens of µs). The solution is projected exactly onto the
//! limits (it is within Clarabel's tolerance of them) before the f32 conversion.
//!
//! Outputs: the filtered actions, and per drone `intervened` (some component changed by more
//! than 1e-6 from the proposal; otherwise the proposal is returned bit-unchanged) and
//! `infeasible`. Rows of crashed drones are returned unchanged. Counts accumulate in
//! [`ShieldStats`]. Everything is deterministic (no randomness, fixed iteration orders).
//!
//! The held-input look-ahead is not a proof of safety over the whole episode (the next step
//! re-plans, obstacles manoeuvre, filters err); it is a one-second "can I still get out of the
//! way with a constant command" test.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::batch::BatchEnv;
use crate::env::{Status, SwarmEnv};
use crate::error::{ConfigError, EnvError};
use crate::world::dynamics::action_to_accel;

/// One world's share of a batched filter: its index, its shield, its output actions and its
/// intervention / infeasibility flags.
type WorldJob<'a> = (
    usize,
    (
        (&'a mut SafetyShield, &'a mut [f32]),
        (&'a mut [bool], &'a mut [bool]),
    ),
);

/// A change of any action component by more than this counts as an intervention.
pub const INTERVENTION_TOL: f64 = 1e-6;
/// A constraint violated by more than this at the solution (m) flags the drone infeasible.
pub const INFEASIBLE_TOL_M: f64 = 1e-3;

/// Parameters of the [`SafetyShield`]. Distances are 3-D, centre to centre, in metres.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ShieldConfig {
    /// H, look-ahead in control steps over which the action is held (10 = 1 s at Ts = 0.1 s).
    pub horizon_steps: usize,
    /// d_safe for obstacles: predicted distance to every obstacle estimate kept ≥ this, m
    /// (the contact radius is the scenario's `safety_radius_m`, 1 m).
    pub obstacle_margin_m: f64,
    /// Predicted distance to every live neighbour kept ≥ this, m (contact: 0.5 m).
    pub drone_margin_m: f64,
    /// Pairs whose proposed predicted distance is within this of the margin enter the QP, m.
    pub activation_band_m: f64,
    /// κ: the obstacle margin grows by κ·σ(l), σ(l) the filter's l-step position std, m.
    pub covariance_sigmas: f64,
    /// Keep the separation from other drones too.
    pub neighbors: bool,
    /// Only neighbours currently closer than this are considered, m.
    pub neighbor_range_m: f64,
    /// Cap on the barrier constraints of one QP (the closest pairs are kept).
    pub max_constraints: usize,
    /// ρ, cost per metre of constraint violation (slack), in units of ‖Δa‖².
    pub slack_penalty: f64,
    /// QP solves per drone and step at most (each further solve adds the pairs the last one violates).
    pub max_rounds: usize,
    /// τ of a first-order lag between the command and the acceleration the drone achieves, s
    /// (0 = none: the point mass, which applies a command at once). With τ > 0 the prediction
    /// starts from the acceleration achieved in the last step (`World::applied`) and moves to
    /// the held command as a_k = u + (a_prev − u)·β^(k+1), β = exp(−Ts/τ): a quadrotor's
    /// flight controller must first turn its thrust axis (≈ 0.15 s, docs: *Quadrotor dynamics*).
    pub actuator_lag_s: f64,
    /// When no action keeps every barrier on the proposal's side (the QP stays infeasible),
    /// also solve with each obstacle's barrier turned to pass it on each side in turn (±x, ±y,
    /// ±z, across the relative velocity) and keep the action whose predicted path enters the
    /// balls least (false = off: the proposal's side only).
    pub escape_search: bool,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            horizon_steps: 10,
            obstacle_margin_m: 2.5,
            drone_margin_m: 1.0,
            activation_band_m: 1.0,
            covariance_sigmas: 1.0,
            neighbors: true,
            neighbor_range_m: 10.0,
            max_constraints: 64,
            slack_penalty: 1000.0,
            max_rounds: 3,
            actuator_lag_s: 0.0,
            escape_search: false,
        }
    }
}

impl ShieldConfig {
    pub fn from_json(json: &str) -> Result<Self, ConfigError> {
        let c: Self = serde_json::from_str(json)
            .map_err(|e| ConfigError::new("shield", format!("cannot parse: {e}")))?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("ShieldConfig serialises")
    }

    /// Checks every field; errors name it as `shield.<field>`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |f: &str, why: String| Err(ConfigError::new(format!("shield.{f}"), why));
        if !(2..=200).contains(&self.horizon_steps) {
            return bad(
                "horizon_steps",
                format!("must be in 2..=200, got {}", self.horizon_steps),
            );
        }
        for (f, v) in [
            ("obstacle_margin_m", self.obstacle_margin_m),
            ("drone_margin_m", self.drone_margin_m),
            ("neighbor_range_m", self.neighbor_range_m),
            ("slack_penalty", self.slack_penalty),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("must be finite and > 0, got {v}"));
            }
        }
        for (f, v) in [
            ("activation_band_m", self.activation_band_m),
            ("covariance_sigmas", self.covariance_sigmas),
            ("actuator_lag_s", self.actuator_lag_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("must be finite and ≥ 0, got {v}"));
            }
        }
        if !(1..=1000).contains(&self.max_constraints) {
            return bad(
                "max_constraints",
                format!("must be in 1..=1000, got {}", self.max_constraints),
            );
        }
        if !(1..=20).contains(&self.max_rounds) {
            return bad(
                "max_rounds",
                format!("must be in 1..=20, got {}", self.max_rounds),
            );
        }
        Ok(())
    }
}

/// Counters of a shield since construction (or [`SafetyShield::reset_stats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShieldStats {
    /// Live drone-steps filtered.
    pub decisions: u64,
    /// Of which the action was changed.
    pub interventions: u64,
    /// Of which a constraint stayed violated (the least-violating action was returned).
    pub infeasible: u64,
    /// QPs solved (a drone-step may need several rounds).
    pub solves: u64,
    /// Solves Clarabel did not finish (`Solved`/`AlmostSolved`); the proposal was kept.
    pub solver_failures: u64,
    /// Barrier constraints over all QPs.
    pub constraints: u64,
}

impl ShieldStats {
    fn add(&mut self, o: &ShieldStats) {
        self.decisions += o.decisions;
        self.interventions += o.interventions;
        self.infeasible += o.infeasible;
        self.solves += o.solves;
        self.solver_failures += o.solver_failures;
        self.constraints += o.constraints;
    }
}

/// Clarabel settings of the shield's QPs: Clarabel's defaults (tolerances 1e-8, iterative
/// refinement on), quiet, with the direct solver fixed to QDLDL.
fn clarabel_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        direct_solve_method: "qdldl".to_string(),
        ..DefaultSettings::default()
    }
}

/// What a pair's target is: obstacle filter j or live neighbour q.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Target {
    Obstacle(usize),
    Drone(usize),
}

/// One barrier constraint g·a ≥ h − s (g ∈ R³ in normalised-action units, h in m).
#[derive(Clone, Copy, Debug)]
struct Barrier {
    g: [f64; 3],
    h: f64,
    target: usize,
    l: usize,
}

/// Per-step view of one world shared by its drones' QPs.
#[derive(Default)]
struct Scene {
    ts: f64,
    h: usize,
    scale: Vector3<f64>,
    /// Obstacle predictions p̂_j(l), j-major, l = 0..=H.
    obs_pos: Vec<Vector3<f64>>,
    obs_vel: Vec<Vector3<f64>>,
    /// Obstacle margins d_j(l), same layout.
    obs_margin: Vec<f64>,
    n_obs: usize,
    /// The held command's share of the predicted position and velocity after l steps,
    /// l = 0..=H: c_l = Ts²·l(l−1)/2 and l·Ts without a lag, less the last achieved
    /// acceleration's share `prev_pos[l]`, `prev_vel[l]` with one (`actuator_lag_s`).
    cmd_pos: Vec<f64>,
    cmd_vel: Vec<f64>,
    prev_pos: Vec<f64>,
    prev_vel: Vec<f64>,
    /// Whether the prediction has a lag (the `prev_*` shares are non-zero).
    lagged: bool,
}

impl Scene {
    /// The coefficients of [`Scene::cmd_pos`] … for step `ts`, look-ahead `h` and lag `tau`
    /// (the env's discrete update p ← p + Ts·v, v ← v + Ts·a_k, eq. 2–6, with a_k as in
    /// [`ShieldConfig::actuator_lag_s`]).
    fn set_coefficients(&mut self, ts: f64, h: usize, tau: f64) {
        self.cmd_pos.clear();
        self.cmd_vel.clear();
        self.prev_pos.clear();
        self.prev_vel.clear();
        self.lagged = tau > 0.0;
        let beta = if self.lagged { (-ts / tau).exp() } else { 0.0 };
        // vel_prev(l) = Ts·Σ_{k<l} β^(k+1); pos_prev(l) = Ts·Σ_{m<l} vel_prev(m).
        let (mut pv, mut pp, mut bk) = (0.0, 0.0, beta);
        for l in 0..=h {
            let lf = l as f64;
            let c = ts * ts * lf * (lf - 1.0) / 2.0;
            self.cmd_pos.push(c - pp);
            self.cmd_vel.push(lf * ts - pv);
            self.prev_pos.push(pp);
            self.prev_vel.push(pv);
            pp += ts * pv;
            pv += ts * bk;
            bk *= beta;
        }
    }
}

/// The shield for one [`SwarmEnv`] at a time (buffers are sized on first use and reused).
pub struct SafetyShield {
    cfg: ShieldConfig,
    settings: DefaultSettings<f64>,
    scene: Scene,
    targets: Vec<Target>,
    /// (gap to the margin, target index, l) of the candidate pairs.
    candidates: Vec<(f64, usize, usize)>,
    barriers: Vec<Barrier>,
    // Clarabel problem data, rebuilt per QP in these buffers.
    p_mat: CscMatrix<f64>,
    a_mat: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    actions: Vec<f32>,
    intervened: Vec<bool>,
    infeasible: Vec<bool>,
    stats: ShieldStats,
}

impl std::fmt::Debug for SafetyShield {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SafetyShield")
            .field("cfg", &self.cfg)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// The result of a single drone's decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DroneDecision {
    /// The normalised action to apply.
    pub action: [f32; 3],
    pub intervened: bool,
    pub infeasible: bool,
}

impl SafetyShield {
    /// Validates `cfg`.
    pub fn new(cfg: ShieldConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let cap = cfg.max_constraints;
        Ok(Self {
            settings: clarabel_settings(),
            scene: Scene {
                ts: 0.1,
                h: cfg.horizon_steps,
                ..Scene::default()
            },
            targets: Vec::new(),
            candidates: Vec::new(),
            barriers: Vec::with_capacity(cap),
            p_mat: CscMatrix::new(0, 0, vec![0], Vec::new(), Vec::new()),
            a_mat: CscMatrix::new(0, 0, vec![0], Vec::new(), Vec::new()),
            q: Vec::with_capacity(3 + cap),
            b: Vec::with_capacity(2 * cap + 5),
            actions: Vec::new(),
            intervened: Vec::new(),
            infeasible: Vec::new(),
            stats: ShieldStats::default(),
            cfg,
        })
    }

    pub fn config(&self) -> &ShieldConfig {
        &self.cfg
    }
    pub fn stats(&self) -> ShieldStats {
        self.stats
    }
    pub fn reset_stats(&mut self) {
        self.stats = ShieldStats::default();
    }
    /// The filtered actions of the last [`filter`](Self::filter) (N × 3, drone-major).
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }
    /// Per drone: was the action changed in the last filter?
    pub fn intervened(&self) -> &[bool] {
        &self.intervened
    }
    /// Per drone: did a constraint stay violated in the last filter?
    pub fn infeasible(&self) -> &[bool] {
        &self.infeasible
    }

    /// Filters `proposed` (N × 3 normalised actions, drone-major, for the env's current state)
    /// into [`actions`](Self::actions). The env must be running; entries of live drones must be
    /// finite (as for [`SwarmEnv::step`]).
    pub fn filter(&mut self, env: &SwarmEnv, proposed: &[f32]) -> Result<&[f32], EnvError> {
        if env.status() != Status::Running {
            return Err(EnvError::NeedsReset(
                "the shield needs a running episode: call reset() first",
            ));
        }
        if env.action_dim() != 3 {
            return Err(EnvError::Incompatible(
                "the shield filters acceleration actions: dynamics.action must be \"acceleration\"",
            ));
        }
        let n = env.n_drones();
        if proposed.len() != 3 * n {
            return Err(EnvError::ActionShape {
                expected: 3 * n,
                per_drone: 3,
                got: proposed.len(),
            });
        }
        let alive = env.alive();
        for i in 0..n {
            if alive[i] {
                for c in 0..3 {
                    let v = proposed[3 * i + c];
                    if !v.is_finite() {
                        return Err(EnvError::NonFiniteAction { drone: i, value: v });
                    }
                }
            }
        }
        self.actions.clear();
        self.actions.extend_from_slice(proposed);
        self.intervened.clear();
        self.intervened.resize(n, false);
        self.infeasible.clear();
        self.infeasible.resize(n, false);
        self.prepare_scene(env);
        for i in 0..n {
            if !alive[i] {
                continue;
            }
            let a = [proposed[3 * i], proposed[3 * i + 1], proposed[3 * i + 2]];
            let d = self.decide_drone(env, i, a);
            self.actions[3 * i..3 * i + 3].copy_from_slice(&d.action);
            self.intervened[i] = d.intervened;
            self.infeasible[i] = d.infeasible;
        }
        Ok(&self.actions)
    }

    /// Obstacle predictions and margins of the env's current step.
    fn prepare_scene(&mut self, env: &SwarmEnv) {
        let w = &env.world;
        let cfg = &w.cfg;
        let h = self.cfg.horizon_steps;
        let s = &mut self.scene;
        s.ts = cfg.ts;
        s.h = h;
        s.scale = Vector3::new(cfg.swarm.max_acc, cfg.swarm.max_acc, cfg.swarm.max_acc_z);
        s.n_obs = w.filters.len();
        s.set_coefficients(cfg.ts, h, self.cfg.actuator_lag_s);
        s.obs_pos.clear();
        s.obs_vel.clear();
        s.obs_margin.clear();
        let kappa = self.cfg.covariance_sigmas;
        for f in &w.filters {
            s.obs_vel.push(f.velocity());
            for l in 0..=h {
                s.obs_pos.push(f.predict_position(l));
                let sigma = if kappa > 0.0 {
                    let c = f.predict_position_cov(l);
                    c[(0, 0)].max(c[(1, 1)]).max(c[(2, 2)]).max(0.0).sqrt()
                } else {
                    0.0
                };
                s.obs_margin
                    .push(self.cfg.obstacle_margin_m + kappa * sigma);
            }
        }
    }

    /// Target position, velocity and margin at look-ahead step l.
    #[inline]
    fn target_at(&self, env: &SwarmEnv, t: Target, l: usize) -> (Vector3<f64>, Vector3<f64>, f64) {
        let s = &self.scene;
        match t {
            Target::Obstacle(j) => {
                let k = j * (s.h + 1) + l;
                (s.obs_pos[k], s.obs_vel[j], s.obs_margin[k])
            }
            Target::Drone(q) => {
                let w = &env.world;
                (
                    w.pos[q] + w.vel[q] * (l as f64 * s.ts),
                    w.vel[q],
                    self.cfg.drone_margin_m,
                )
            }
        }
    }

    /// Drone i's predicted position and velocity after l steps of normalised action `a`.
    #[inline]
    fn own_at(
        &self,
        env: &SwarmEnv,
        i: usize,
        a: &Vector3<f64>,
        l: usize,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let s = &self.scene;
        let u = a.component_mul(&s.scale);
        let (p, v) = self.free_at(env, i, l);
        (p + u * s.cmd_pos[l], v + u * s.cmd_vel[l])
    }

    /// Drone i's predicted position and velocity after l steps without the held command's
    /// share: its current motion, and with a lag the last achieved acceleration's share.
    #[inline]
    fn free_at(&self, env: &SwarmEnv, i: usize, l: usize) -> (Vector3<f64>, Vector3<f64>) {
        let s = &self.scene;
        let w = &env.world;
        let p = w.pos[i] + w.vel[i] * (l as f64 * s.ts);
        if s.lagged {
            let a = w.applied[i];
            (p + a * s.prev_pos[l], w.vel[i] + a * s.prev_vel[l])
        } else {
            (p, w.vel[i])
        }
    }

    /// Decides drone i's action for the proposal `a_in` (finite).
    fn decide_drone(&mut self, env: &SwarmEnv, i: usize, a_in: [f32; 3]) -> DroneDecision {
        self.stats.decisions += 1;
        let pass = DroneDecision {
            action: a_in,
            intervened: false,
            infeasible: false,
        };
        let s = &self.scene;
        // The proposal as the env applies it, in normalised units.
        let u = action_to_accel(a_in, s.scale.x, s.scale.z);
        let a_prop = Vector3::new(
            if s.scale.x > 0.0 {
                u.x / s.scale.x
            } else {
                0.0
            },
            if s.scale.y > 0.0 {
                u.y / s.scale.y
            } else {
                0.0
            },
            if s.scale.z > 0.0 {
                u.z / s.scale.z
            } else {
                0.0
            },
        );
        // Targets of this drone.
        self.targets.clear();
        for j in 0..s.n_obs {
            self.targets.push(Target::Obstacle(j));
        }
        if self.cfg.neighbors {
            let w = &env.world;
            let r2 = self.cfg.neighbor_range_m * self.cfg.neighbor_range_m;
            for q in 0..w.n_drones() {
                if q != i && w.alive[q] && (w.pos[q] - w.pos[i]).norm_squared() < r2 {
                    self.targets.push(Target::Drone(q));
                }
            }
        }
        // Candidate pairs along the proposal.
        self.candidates.clear();
        let mut need = false;
        let band = self.cfg.activation_band_m;
        for (ti, &t) in self.targets.iter().enumerate() {
            for l in 2..=s.h {
                let (po, _, d) = self.target_at(env, t, l);
                let (p, _) = self.own_at(env, i, &a_prop, l);
                let gap = (p - po).norm() - d;
                if gap < 0.0 {
                    need = true;
                }
                if gap < band {
                    self.candidates.push((gap, ti, l));
                }
            }
        }
        if !need {
            return pass;
        }
        self.candidates
            .sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
        self.candidates.truncate(self.cfg.max_constraints);
        let Some(mut a) = self.solve_rounds(env, i, &a_prop, None) else {
            return DroneDecision {
                action: a_in,
                intervened: false,
                infeasible: true,
            };
        };
        let mut violation = self.barrier_violation(&a);
        if violation > INFEASIBLE_TOL_M && self.cfg.escape_search {
            // No action keeps the proposal's side: try an escape to each side and keep the
            // action with the least predicted intrusion into the balls.
            let mut best = (self.intrusion(env, i, &a), a, violation);
            for side in ESCAPE_SIDES {
                let Some(b) = self.solve_rounds(env, i, &a_prop, Some(Vector3::from(side))) else {
                    continue;
                };
                let cand = (self.intrusion(env, i, &b), b, self.barrier_violation(&b));
                if cand.0 < best.0 - 1e-9 {
                    best = cand;
                }
            }
            (_, a, violation) = best;
        }
        let out = to_action(a);
        let changed = (0..3).any(|c| ((out[c] as f64) - (a_in[c] as f64)).abs() > INTERVENTION_TOL);
        let infeasible = violation > INFEASIBLE_TOL_M;
        if changed {
            self.stats.interventions += 1;
        }
        if infeasible {
            self.stats.infeasible += 1;
        }
        DroneDecision {
            action: if changed { out } else { a_in },
            intervened: changed,
            infeasible,
        }
    }

    /// The QP over the candidate pairs (barriers on the proposal's side, or with their
    /// miss direction turned towards `side`), re-solved with the pairs each solution brings
    /// inside a ball, at most `max_rounds` times; the last solution, or None if no solve
    /// finished. The barriers of the last solve stay in `self.barriers`.
    fn solve_rounds(
        &mut self,
        env: &SwarmEnv,
        i: usize,
        a_prop: &Vector3<f64>,
        side: Option<Vector3<f64>>,
    ) -> Option<Vector3<f64>> {
        self.barriers.clear();
        for k in 0..self.candidates.len() {
            let (_, ti, l) = self.candidates[k];
            let b = self.linearise(env, i, ti, l, a_prop, side);
            self.barriers.push(b);
        }
        let mut a = None;
        for _round in 0..self.cfg.max_rounds {
            match self.solve_qp(a_prop) {
                Some(sol) => a = Some(sol),
                None => {
                    self.stats.solver_failures += 1;
                    break;
                }
            }
            // Pairs the solution brings inside a ball that are not constrained yet.
            if self.barriers.len() >= self.cfg.max_constraints {
                break;
            }
            let sol = a.expect("set above");
            let mut added = false;
            for ti in 0..self.targets.len() {
                for l in 2..=self.scene.h {
                    if self.barriers.iter().any(|b| b.target == ti && b.l == l) {
                        continue;
                    }
                    let (po, _, d) = self.target_at(env, self.targets[ti], l);
                    let (p, _) = self.own_at(env, i, &sol, l);
                    if (p - po).norm() < d - 1e-4 && self.barriers.len() < self.cfg.max_constraints
                    {
                        let b = self.linearise(env, i, ti, l, &sol, side);
                        self.barriers.push(b);
                        added = true;
                    }
                }
            }
            if !added {
                break;
            }
        }
        a
    }

    /// The largest violation of the current barriers at normalised action `a`, m.
    fn barrier_violation(&self, a: &Vector3<f64>) -> f64 {
        self.barriers
            .iter()
            .map(|b| b.h - (b.g[0] * a.x + b.g[1] * a.y + b.g[2] * a.z))
            .fold(0.0f64, f64::max)
    }

    /// How far drone i's predicted path under `a` enters the balls: Σ over targets and
    /// l = 2..=H of max(0, d_l − ‖r(l; a)‖), m.
    fn intrusion(&self, env: &SwarmEnv, i: usize, a: &Vector3<f64>) -> f64 {
        let mut sum = 0.0;
        for &t in &self.targets {
            for l in 2..=self.scene.h {
                let (po, _, d) = self.target_at(env, t, l);
                let (p, _) = self.own_at(env, i, a, l);
                sum += (d - (p - po).norm()).max(0.0);
            }
        }
        sum
    }

    /// The half-space of pair (target ti, step l) linearised at normalised action `a_lin`
    /// (see the module docs for the choice of the normal).
    fn linearise(
        &self,
        env: &SwarmEnv,
        i: usize,
        ti: usize,
        l: usize,
        a_lin: &Vector3<f64>,
        side: Option<Vector3<f64>>,
    ) -> Barrier {
        let s = &self.scene;
        let t = self.targets[ti];
        let (po, vo, d) = self.target_at(env, t, l);
        let (p, v) = self.own_at(env, i, a_lin, l);
        let r = p - po;
        let w = v - vo;
        let n = match (side, t) {
            (Some(side), Target::Obstacle(_)) => barrier_normal_towards(r, w, d, side),
            _ => barrier_normal(r, w, d),
        };
        // r(l; a) = r_free + c_l·S·a  ⇒  n·r = n·r_free + c_l·(S n)·a ≥ d.
        let c = s.cmd_pos[l];
        let r_free = self.free_at(env, i, l).0 - po;
        Barrier {
            g: [
                c * s.scale.x * n.x,
                c * s.scale.y * n.y,
                c * s.scale.z * n.z,
            ],
            h: d - n.dot(&r_free),
            target: ti,
            l,
        }
    }

    /// Solves the QP over the current barriers; the normalised action, projected exactly onto
    /// the limits, or None if Clarabel did not finish.
    fn solve_qp(&mut self, a_prop: &Vector3<f64>) -> Option<Vector3<f64>> {
        let m = self.barriers.len();
        let nv = 3 + m;
        self.stats.solves += 1;
        self.stats.constraints += m as u64;
        // P: 2·I on a (upper triangle), nothing on the slacks.
        let p = &mut self.p_mat;
        p.m = nv;
        p.n = nv;
        p.colptr.clear();
        p.rowval.clear();
        p.nzval.clear();
        p.colptr.push(0);
        for c in 0..nv {
            if c < 3 {
                p.rowval.push(c);
                p.nzval.push(2.0);
            }
            p.colptr.push(p.rowval.len());
        }
        self.q.clear();
        self.q
            .extend_from_slice(&[-2.0 * a_prop.x, -2.0 * a_prop.y, -2.0 * a_prop.z]);
        self.q
            .extend(std::iter::repeat_n(self.cfg.slack_penalty, m));
        // Rows: [0, m) barriers, [m, 2m) slacks ≥ 0, 2m and 2m+1 the z box (nonnegative cone
        // of size 2m+2), then the SOC (1, a_x, a_y) in rows 2m+2..2m+5.
        let rows = 2 * m + 5;
        let a = &mut self.a_mat;
        a.m = rows;
        a.n = nv;
        a.colptr.clear();
        a.rowval.clear();
        a.nzval.clear();
        a.colptr.push(0);
        for c in 0..3 {
            for (k, b) in self.barriers.iter().enumerate() {
                a.rowval.push(k);
                a.nzval.push(-b.g[c]);
            }
            match c {
                0 => {
                    a.rowval.push(2 * m + 3);
                    a.nzval.push(-1.0);
                }
                1 => {
                    a.rowval.push(2 * m + 4);
                    a.nzval.push(-1.0);
                }
                _ => {
                    a.rowval.push(2 * m);
                    a.nzval.push(1.0);
                    a.rowval.push(2 * m + 1);
                    a.nzval.push(-1.0);
                }
            }
            a.colptr.push(a.rowval.len());
        }
        for k in 0..m {
            a.rowval.push(k);
            a.nzval.push(-1.0);
            a.rowval.push(m + k);
            a.nzval.push(-1.0);
            a.colptr.push(a.rowval.len());
        }
        self.b.clear();
        self.b.extend(self.barriers.iter().map(|b| -b.h));
        self.b.extend(std::iter::repeat_n(0.0, m));
        self.b.extend_from_slice(&[1.0, 1.0, 1.0, 0.0, 0.0]);
        let cones = [
            SupportedConeT::NonnegativeConeT(2 * m + 2),
            SupportedConeT::SecondOrderConeT(3),
        ];
        let mut solver = DefaultSolver::new(
            &self.p_mat,
            &self.q,
            &self.a_mat,
            &self.b,
            &cones,
            self.settings.clone(),
        )
        .ok()?;
        solver.solve();
        let st = solver.solution.status;
        let x = &solver.solution.x;
        if !matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved)
            || !x[..3].iter().all(|v| v.is_finite())
        {
            return None;
        }
        Some(project_limits(Vector3::new(x[0], x[1], x[2])))
    }
}

/// The unit normal of the barrier for relative position `r` (drone − target, m), relative
/// velocity `w` (m/s) and margin `d` (m): see the module docs.
fn barrier_normal(r: Vector3<f64>, w: Vector3<f64>, d: f64) -> Vector3<f64> {
    let rn = r.norm();
    let wn = w.norm();
    if wn < 1e-6 {
        return if rn > 1e-9 { r / rn } else { Vector3::z() };
    }
    let wh = w / wn;
    let long = r.dot(&wh);
    if long.abs() >= d {
        return r / rn;
    }
    let perp = r - wh * long;
    let pn = perp.norm();
    let m = if pn > 1e-6 * d {
        perp / pn
    } else {
        let h = Vector3::z().cross(&wh);
        if h.norm() > 1e-6 {
            h.normalize()
        } else {
            Vector3::y()
        }
    };
    ((wh * long + m * (d * d - long * long).sqrt()) / d).normalize()
}

/// The sides [`ShieldConfig::escape_search`] tries (world frame: ±x, ±y, ±z).
const ESCAPE_SIDES: [[f64; 3]; 6] = [
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
];

/// [`barrier_normal`] with the miss direction m̂ taken from `side` (its part across the
/// relative velocity) instead of from `r`: the half-space of passing the target on that side.
/// Where `side` is (nearly) along the relative velocity, or |L| ≥ d, the plain normal.
fn barrier_normal_towards(
    r: Vector3<f64>,
    w: Vector3<f64>,
    d: f64,
    side: Vector3<f64>,
) -> Vector3<f64> {
    let wn = w.norm();
    if wn < 1e-6 {
        return side.normalize();
    }
    let wh = w / wn;
    let long = r.dot(&wh);
    let across = side - wh * side.dot(&wh);
    if long.abs() >= d || across.norm() < 0.3 {
        return barrier_normal(r, w, d);
    }
    let m = across.normalize();
    ((wh * long + m * (d * d - long * long).sqrt()) / d).normalize()
}

/// Projects a normalised action onto ‖a_xy‖ ≤ 1, |a_z| ≤ 1 (eq. 12 in normalised units).
fn project_limits(a: Vector3<f64>) -> Vector3<f64> {
    let n = (a.x * a.x + a.y * a.y).sqrt();
    let s = if n > 1.0 { 1.0 / n } else { 1.0 };
    Vector3::new(a.x * s, a.y * s, a.z.clamp(-1.0, 1.0))
}

/// f32 action that satisfies the limits exactly (also after the f32 rounding).
fn to_action(a: Vector3<f64>) -> [f32; 3] {
    let mut x = a.x as f32;
    let mut y = a.y as f32;
    let mut shrink = 1.0f32;
    while ((x as f64).powi(2) + (y as f64).powi(2)).sqrt() > 1.0 {
        shrink -= 1e-7;
        x = (a.x as f32) * shrink;
        y = (a.y as f32) * shrink;
    }
    [x, y, (a.z as f32).clamp(-1.0, 1.0)]
}

/// One [`SafetyShield`] per world of a [`BatchEnv`] (in parallel over worlds).
pub struct BatchShield {
    shields: Vec<SafetyShield>,
    actions: Vec<f32>,
    intervened: Vec<bool>,
    infeasible: Vec<bool>,
    parallel: bool,
}

impl BatchShield {
    pub fn new(cfg: &ShieldConfig, batch: &BatchEnv) -> Result<Self, ConfigError> {
        let shields = (0..batch.num_worlds())
            .map(|_| SafetyShield::new(cfg.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let rows = batch.rows();
        Ok(Self {
            parallel: batch.num_worlds() >= 4,
            shields,
            actions: vec![0.0; 3 * rows],
            intervened: vec![false; rows],
            infeasible: vec![false; rows],
        })
    }

    pub fn config(&self) -> &ShieldConfig {
        self.shields[0].config()
    }
    /// Runs the worlds on rayon's pool when true (the default for ≥ 4 worlds).
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
    }
    /// The counters summed over worlds.
    pub fn stats(&self) -> ShieldStats {
        let mut s = ShieldStats::default();
        for sh in &self.shields {
            s.add(&sh.stats());
        }
        s
    }
    pub fn reset_stats(&mut self) {
        self.shields.iter_mut().for_each(|s| s.reset_stats());
    }
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }
    pub fn intervened(&self) -> &[bool] {
        &self.intervened
    }
    pub fn infeasible(&self) -> &[bool] {
        &self.infeasible
    }

    /// Filters `proposed` (rows × 3, row e·N + i = drone i of world e). Everything is
    /// validated before any world is filtered.
    pub fn filter(&mut self, batch: &BatchEnv, proposed: &[f32]) -> Result<&[f32], EnvError> {
        if batch.num_worlds() != self.shields.len() {
            return Err(EnvError::Incompatible(
                "the batch shield was built for a batch with another number of worlds",
            ));
        }
        if batch.action_dim() != 3 {
            return Err(EnvError::Incompatible(
                "the shield filters acceleration actions: dynamics.action must be \"acceleration\"",
            ));
        }
        let n3 = 3 * batch.n_drones();
        if proposed.len() != n3 * self.shields.len() || self.actions.len() != proposed.len() {
            return Err(EnvError::ActionShape {
                expected: self.actions.len(),
                per_drone: 3,
                got: proposed.len(),
            });
        }
        if let Some(k) = proposed.iter().position(|v| !v.is_finite()) {
            return Err(EnvError::NonFiniteAction {
                drone: k / 3,
                value: proposed[k],
            });
        }
        let n = batch.n_drones();
        let run = |(e, ((sh, out), (iv, inf))): WorldJob<'_>| -> Result<(), EnvError> {
            let a = sh.filter(batch.world(e), &proposed[e * n3..(e + 1) * n3])?;
            out.copy_from_slice(a);
            iv.copy_from_slice(sh.intervened());
            inf.copy_from_slice(sh.infeasible());
            Ok(())
        };
        if self.parallel {
            self.shields
                .par_iter_mut()
                .zip(self.actions.par_chunks_mut(n3))
                .zip(
                    self.intervened
                        .par_chunks_mut(n)
                        .zip(self.infeasible.par_chunks_mut(n)),
                )
                .enumerate()
                .try_for_each(run)?;
        } else {
            self.shields
                .iter_mut()
                .zip(self.actions.chunks_mut(n3))
                .zip(
                    self.intervened
                        .chunks_mut(n)
                        .zip(self.infeasible.chunks_mut(n)),
                )
                .enumerate()
                .try_for_each(run)?;
        }
        Ok(&self.actions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ScenarioConfig;
    use crate::rng::{stream_rng, uniform, Stream};

    fn running_env(cfg: ScenarioConfig, seed: u64) -> SwarmEnv {
        let mut e = SwarmEnv::new(cfg, seed).unwrap();
        e.reset(Some(seed));
        e
    }

    #[test]
    fn config_validation_names_the_field() {
        assert_eq!(
            ShieldConfig::from_json(&ShieldConfig::default().to_json()).unwrap(),
            ShieldConfig::default()
        );
        for (json, field) in [
            (r#"{"horizon_steps": 1}"#, "shield.horizon_steps"),
            (r#"{"obstacle_margin_m": -1.0}"#, "shield.obstacle_margin_m"),
            (r#"{"drone_margin_m": 0.0}"#, "shield.drone_margin_m"),
            (r#"{"activation_band_m": -0.1}"#, "shield.activation_band_m"),
            (r#"{"covariance_sigmas": -2.0}"#, "shield.covariance_sigmas"),
            (r#"{"max_constraints": 0}"#, "shield.max_constraints"),
            (r#"{"slack_penalty": 0.0}"#, "shield.slack_penalty"),
            (r#"{"max_rounds": 0}"#, "shield.max_rounds"),
            (r#"{"neighbor_range_m": 0.0}"#, "shield.neighbor_range_m"),
            (r#"{"actuator_lag_s": -0.1}"#, "shield.actuator_lag_s"),
            (r#"{"bogus": 1}"#, "shield"),
        ] {
            let e = ShieldConfig::from_json(json).unwrap_err();
            assert_eq!(e.field, field, "{json}");
        }
    }

    #[test]
    fn barrier_normal_is_unit_and_tight_outside_the_ball() {
        let mut r = stream_rng(5, Stream::Scenario);
        for _ in 0..5000 {
            let mut v = |s: f64| {
                Vector3::new(
                    uniform(&mut r, [-s, s]),
                    uniform(&mut r, [-s, s]),
                    uniform(&mut r, [-s, s]),
                )
            };
            let (rel, w) = (v(4.0), v(20.0));
            let d = 2.5;
            let n = barrier_normal(rel, w, d);
            assert!((n.norm() - 1.0).abs() < 1e-12);
            // Outside the ball the point satisfies its own half-space (so a safe proposal
            // is never changed); inside it does not (the half-space implies the ball).
            if rel.norm() >= d {
                assert!(n.dot(&rel) >= d - 1e-9, "{rel:?} {w:?}");
            } else {
                assert!(n.dot(&rel) < d);
            }
        }
        // Dead-centre head-on: the horizontal perpendicular.
        let n = barrier_normal(
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(15.0, 0.0, 0.0),
            2.5,
        );
        assert!(n.z.abs() < 1e-12 && n.y.abs() > 0.9, "{n:?}");
    }

    /// Dykstra's alternating projections onto the half-spaces and the limit set: the exact
    /// Euclidean projection of `a0` onto their intersection (independent of Clarabel).
    fn dykstra(a0: Vector3<f64>, hs: &[([f64; 3], f64)]) -> Vector3<f64> {
        let k = hs.len() + 1;
        let mut x = a0;
        let mut incr = vec![Vector3::zeros(); k];
        for _ in 0..20000 {
            for s in 0..k {
                let y = x + incr[s];
                let p = if s < hs.len() {
                    let g: Vector3<f64> = Vector3::from(hs[s].0);
                    let viol = hs[s].1 - g.dot(&y);
                    if viol > 0.0 {
                        y + g * (viol / g.norm_squared())
                    } else {
                        y
                    }
                } else {
                    project_limits(y)
                };
                incr[s] = y - p;
                x = p;
            }
        }
        x
    }

    fn shield_with(barriers: &[([f64; 3], f64)]) -> SafetyShield {
        let mut s = SafetyShield::new(ShieldConfig::default()).unwrap();
        s.barriers = barriers
            .iter()
            .enumerate()
            .map(|(k, &(g, h))| Barrier {
                g,
                h,
                target: k,
                l: 2,
            })
            .collect();
        s
    }

    #[test]
    fn single_active_half_space_is_the_closed_form_projection() {
        // min ‖a − a_p‖² s.t. g·a ≥ h, with the limits inactive at the solution:
        // a* = a_p + (h − g·a_p)/‖g‖²·g.
        let a_p = Vector3::new(0.1, -0.2, 0.05);
        let g = [0.2, 0.9, -0.1];
        let h = 0.3;
        let gv: Vector3<f64> = Vector3::from(g);
        let expect = a_p + gv * ((h - gv.dot(&a_p)) / gv.norm_squared());
        assert!(expect.xy().norm() < 1.0 && expect.z.abs() < 1.0);
        let mut s = shield_with(&[(g, h)]);
        let got = s.solve_qp(&a_p).unwrap();
        assert!((got - expect).norm() < 1e-5, "{got:?} vs {expect:?}");
        // KKT: stationarity 2(a − a_p) = λ g with λ ≥ 0, and the constraint is active.
        let lam = 2.0 * (got - a_p).dot(&gv) / gv.norm_squared();
        assert!(lam > 0.0);
        assert!((2.0 * (got - a_p) - gv * lam).norm() < 1e-5);
        assert!((gv.dot(&got) - h).abs() < 1e-6);
    }

    #[test]
    fn random_feasible_instances_match_dykstra() {
        let mut r = stream_rng(9, Stream::Scenario);
        let mut checked = 0;
        for _ in 0..300 {
            let a_p = Vector3::new(
                uniform(&mut r, [-1.0, 1.0]),
                uniform(&mut r, [-1.0, 1.0]),
                uniform(&mut r, [-1.0, 1.0]),
            );
            let m = 1 + (uniform(&mut r, [0.0, 2.999]) as usize);
            let hs: Vec<([f64; 3], f64)> = (0..m)
                .map(|_| {
                    let g = [
                        uniform(&mut r, [-3.0, 3.0]),
                        uniform(&mut r, [-3.0, 3.0]),
                        uniform(&mut r, [-1.5, 1.5]),
                    ];
                    (g, uniform(&mut r, [-1.0, 1.5]))
                })
                .collect();
            let expect = dykstra(a_p, &hs);
            let feasible = hs
                .iter()
                .all(|(g, h)| Vector3::<f64>::from(*g).dot(&expect) >= h - 1e-7);
            if !feasible {
                continue;
            }
            let mut s = shield_with(&hs);
            let got = s.solve_qp(&a_p).unwrap();
            assert!(
                (got - expect).norm() < 1e-4,
                "{a_p:?} {hs:?}: {got:?} vs {expect:?}"
            );
            assert!(got.xy().norm() <= 1.0 && got.z.abs() <= 1.0);
            checked += 1;
        }
        assert!(checked > 100, "too few feasible instances: {checked}");
    }

    #[test]
    fn infeasible_instance_returns_least_violation() {
        // g·a ≥ 1 and −g·a ≥ 1 cannot both hold; the L1 penalty splits the violation
        // (total 2, any split with |a| within limits): the solution violates by 2 in total.
        let g = [1.0, 0.0, 0.0];
        let mut s = shield_with(&[(g, 1.0), ([-1.0, 0.0, 0.0], 1.0)]);
        let got = s.solve_qp(&Vector3::zeros()).unwrap();
        let v1 = 1.0 - got.x;
        let v2 = 1.0 + got.x;
        assert!((v1.max(0.0) + v2.max(0.0) - 2.0).abs() < 1e-5);
        // One unreachable constraint 2·a_y ≥ 5 from a_p = (0.3, 0, 0.2): minimise
        // (a_x − 0.3)² + a_y² − 2ρ·a_y on the unit disc. Stationarity with the disc multiplier
        // μ: a_x = 0.3/(1+μ), a_y = ρ/(1+μ), and a_x² + a_y² = 1.
        let mut s = shield_with(&[([0.0, 2.0, 0.0], 5.0)]);
        let got = s.solve_qp(&Vector3::new(0.3, 0.0, 0.2)).unwrap();
        let rho = ShieldConfig::default().slack_penalty;
        let k = (0.09f64 + rho * rho).sqrt();
        let expect = Vector3::new(0.3 / k, rho / k, 0.2);
        assert!((got - expect).norm() < 1e-5, "{got:?} vs {expect:?}");
    }

    #[test]
    fn far_obstacles_pass_every_proposal_through_unchanged() {
        let env = running_env(ScenarioConfig::random(), 3);
        let mut s = SafetyShield::new(ShieldConfig::default()).unwrap();
        let mut r = stream_rng(1, Stream::Scenario);
        for _ in 0..20 {
            // Including out-of-range values (the env clips them): returned bit-identical.
            let a: Vec<f32> = (0..36)
                .map(|_| uniform(&mut r, [-0.3, 0.3]) as f32)
                .collect();
            let mut a2 = a.clone();
            a2[0] = 7.5;
            for p in [a, a2] {
                let out = s.filter(&env, &p).unwrap().to_vec();
                assert_eq!(out, p);
                assert!(s.intervened().iter().all(|&x| !x));
            }
        }
        let st = s.stats();
        assert_eq!(st.decisions, 40 * 12);
        assert_eq!(st.solves, 0, "no solver runs when nothing is near");
        assert_eq!(st.interventions, 0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let mut env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
        let mut s = SafetyShield::new(ShieldConfig::default()).unwrap();
        assert!(matches!(
            s.filter(&env, &[0.0; 36]),
            Err(EnvError::NeedsReset(_))
        ));
        env.reset(Some(0));
        assert!(matches!(
            s.filter(&env, &[0.0; 35]),
            Err(EnvError::ActionShape { .. })
        ));
        let mut a = [0.0f32; 36];
        a[7] = f32::NAN;
        assert!(matches!(
            s.filter(&env, &a),
            Err(EnvError::NonFiniteAction { drone: 2, .. })
        ));
    }

    #[test]
    fn the_lag_free_prediction_is_the_closed_form_and_the_lagged_one_the_discrete_lag() {
        let mut sc = Scene::default();
        let ts = 0.1;
        sc.set_coefficients(ts, 20, 0.0);
        assert!(!sc.lagged);
        for l in 0..=20 {
            let lf = l as f64;
            assert_eq!(sc.cmd_pos[l], ts * ts * lf * (lf - 1.0) / 2.0);
            assert_eq!(sc.cmd_vel[l], lf * ts);
            assert_eq!((sc.prev_pos[l], sc.prev_vel[l]), (0.0, 0.0));
        }
        // With a lag: one scalar axis stepped as the env does (p += Ts·v, v += Ts·a_k) with
        // a_k = u + (a_prev − u)·β^(k+1); the prediction is p0 + l·Ts·v0 + prev·a_prev + cmd·u.
        for tau in [0.05, 0.15, 0.6] {
            sc.set_coefficients(ts, 20, tau);
            assert!(sc.lagged);
            let beta = (-ts / tau).exp();
            let (p0, v0, a_prev, u) = (3.0, -2.0, 4.0, -5.0);
            let (mut p, mut v) = (p0, v0);
            for l in 0..=20 {
                let pred = p0 + l as f64 * ts * v0 + sc.prev_pos[l] * a_prev + sc.cmd_pos[l] * u;
                let pred_v = v0 + sc.prev_vel[l] * a_prev + sc.cmd_vel[l] * u;
                assert!(
                    (pred - p).abs() < 1e-12 && (pred_v - v).abs() < 1e-12,
                    "tau {tau} l {l}"
                );
                let a = u + (a_prev - u) * beta.powi(l as i32 + 1);
                p += ts * v;
                v += ts * a;
            }
        }
        // A longer lag leaves less of the command in the same look-ahead.
        sc.set_coefficients(ts, 10, 0.1);
        let short = sc.cmd_pos[10];
        sc.set_coefficients(ts, 10, 0.5);
        assert!(sc.cmd_pos[10] < short && short < ts * ts * 45.0);
    }

    #[test]
    fn on_the_quadrotor_the_lagged_prediction_follows_a_reversal_better() {
        // Cruise, then swing the command to full lateral acceleration and hold it for 1 s:
        // the flight controller turns the thrust axis first, which only the lagged
        // prediction expects.
        let mut env = running_env(ScenarioConfig::quadrotor(), 3);
        let n = env.n_drones();
        let mut fwd = vec![0.0f32; 3 * n];
        for i in 0..n {
            fwd[3 * i + 1] = -1.0;
        }
        for _ in 0..5 {
            env.step(&fwd).unwrap();
        }
        let held = Vector3::new(0.0, 1.0, 0.0);
        let err = |tau: f64| {
            let mut sh = SafetyShield::new(ShieldConfig {
                actuator_lag_s: tau,
                ..ShieldConfig::default()
            })
            .unwrap();
            sh.prepare_scene(&env);
            let pred: Vec<Vector3<f64>> = (0..n).map(|i| sh.own_at(&env, i, &held, 10).0).collect();
            let mut e2 = env.clone();
            let mut act = vec![0.0f32; 3 * n];
            for i in 0..n {
                act[3 * i + 1] = 1.0;
            }
            for _ in 0..10 {
                e2.step(&act).unwrap();
            }
            (0..n)
                .map(|i| (pred[i] - e2.world.pos[i]).norm())
                .fold(0.0f64, f64::max)
        };
        let (free, lagged) = (err(0.0), err(0.15));
        // (A full reversal also meets the tilt limit, so the lag model stays optimistic.)
        assert!(
            lagged < 0.7 * free,
            "lagged {lagged} m vs lag-free {free} m"
        );
    }
}
