//! The multi-agent environment: a [`World`] plus observations, rewards, terminations and
//! metrics (SPEC §6). All per-step work writes into buffers allocated at construction.
//!
//! Step order: validate actions → map to accelerations (eq. 12 saturation) → advance the world
//! (drones, obstacles, measurement, Kalman update) → continuous collision checks → rewards →
//! terminations (crashed drones leave the episode) → truncation at the time limit →
//! observations.
//!
//! The env stage: [`observation`] (the agent observations and the global state),
//! [`metrics`] (per-episode figures), [`batch`] (E worlds stepped in one call, with
//! auto-reset); rewards and terminations are computed here. It reads the world and the
//! filters' estimates, never a controller.

pub mod batch;
pub mod metrics;
pub mod observation;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{ActionLevel, ScenarioConfig, MAX_OBSTACLES};
use crate::error::{ConfigError, EnvError};
use crate::rng::EpisodeSeeder;
use crate::world::collision::segment_min_distance;
use crate::world::dynamics::action_to_accel;
use crate::world::spatial::{slack, PairSearch, UniformGrid};
use crate::world::World;
use metrics::{ControllerReport, EpisodeMetrics, MetricsAccumulator, TrackingAcc, GOSPA_CUTOFF_M};
use observation::{
    obstacle_views, write_agent_obs, write_agent_obs_indexed, write_attitude, write_state,
    ObstacleView,
};

/// Why a drone left the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Cause {
    None = 0,
    ObstacleCollision = 1,
    DroneCollision = 2,
    OutOfBounds = 3,
    Ground = 4,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Status {
    /// Constructed but never reset.
    NeedsReset,
    Running,
    /// Every drone is terminated or truncated.
    Done,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SwarmEnv {
    pub world: World,
    seeder: EpisodeSeeder,
    episode_seed: u64,
    status: Status,
    obs_dim: usize,
    state_dim: usize,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    causes: Vec<Cause>,
    /// Drones alive at the start of the last step (they appear in that step's outputs).
    acting: Vec<bool>,
    accel: Vec<Vector3<f64>>,
    /// The last step's normalised actions at a level other than `acceleration` (N × A).
    #[serde(default)]
    actions: Vec<f32>,
    effort: Vec<f64>,
    scratch: Vec<(f64, usize)>,
    /// Ring of horizon-end predictions: slot (k mod (N_h+1))·O + o holds p̂(k+N_h) made at k.
    pred_ring: Vec<Vector3<f64>>,
    metrics: MetricsAccumulator,
    /// Figures written by a controller driving this episode (the expert); cleared at reset.
    pub report: ControllerReport,
    /// How pairs of nearby drones are found (the grid by default; all pairs is the reference).
    #[serde(default)]
    search: PairSearch,
    /// The spatial index and per-step buffers of the grid search (derived data: rebuilt from
    /// the positions every step, not serialised).
    #[serde(skip)]
    pairs: PairScratch,
}

/// Per-step buffers of the grid pair search, sized N (allocated once; after a restore, at the
/// first step).
#[derive(Clone, Debug, Default)]
struct PairScratch {
    grid: UniformGrid,
    /// Σ over obstacles of the proximity penalty terms, per drone.
    pen: Vec<f64>,
    /// Drone touched an obstacle in the last step (continuous check).
    hit: Vec<bool>,
    /// ‖(p_i − p_i,prev) − v_c·Ts‖: how far a drone's step deviates from the cruise step, m.
    dev: Vec<f64>,
    /// (j, separation term) of one drone's close neighbours.
    sep: Vec<(usize, f64)>,
    /// Mean distance to the K-th neighbour at the last observation, m: the next grid's
    /// minimum cell size, so that most neighbour searches end within 3 × 3 cells (speed
    /// only: results do not depend on the cell size).
    knn_hint: f64,
    /// The obstacles' filter estimates of the current step and a grid over them (all
    /// included), for the observations' obstacle slots.
    views: Vec<ObstacleView>,
    ob_pos: Vec<Vector3<f64>>,
    obstacle_grid: UniformGrid,
    every_obstacle: Vec<bool>,
    /// The nearest visible obstacles of one drone, (squared horizontal distance, index).
    top: Vec<(f64, usize)>,
}

impl PairScratch {
    fn with_capacity(n: usize) -> Self {
        Self {
            grid: UniformGrid::with_capacity(n),
            pen: vec![0.0; n],
            hit: vec![false; n],
            dev: vec![0.0; n],
            sep: Vec::with_capacity(n),
            knn_hint: 0.0,
            views: Vec::with_capacity(MAX_OBSTACLES),
            ob_pos: Vec::with_capacity(MAX_OBSTACLES),
            obstacle_grid: UniformGrid::with_capacity(MAX_OBSTACLES),
            every_obstacle: vec![true; MAX_OBSTACLES],
            top: vec![(0.0, 0); MAX_OBSTACLES],
        }
    }
}

/// Derived data: two environments are equal when their simulation state is.
impl PartialEq for PairScratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl SwarmEnv {
    /// Validates `cfg` and builds an environment whose episode seeds derive from `seed`.
    /// Call [`reset`](Self::reset) before stepping.
    pub fn new(cfg: ScenarioConfig, seed: u64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let n = cfg.n_drones();
        let od = cfg.obs_dim();
        let sd = cfg.state_dim();
        let ring = (cfg.horizon + 1) * cfg.max_obstacle_count();
        let mut seeder = EpisodeSeeder::new(seed);
        let episode_seed = seeder.next_seed();
        Ok(Self {
            world: World::new(cfg, episode_seed),
            seeder,
            episode_seed,
            status: Status::NeedsReset,
            obs_dim: od,
            state_dim: sd,
            obs: vec![0.0; n * od],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            causes: vec![Cause::None; n],
            acting: vec![true; n],
            accel: vec![Vector3::zeros(); n],
            actions: Vec::new(),
            effort: vec![0.0; n],
            scratch: vec![(0.0, 0); n],
            pred_ring: vec![Vector3::zeros(); ring],
            metrics: MetricsAccumulator::new(),
            report: ControllerReport::default(),
            search: PairSearch::default(),
            pairs: PairScratch::with_capacity(n),
        })
    }

    /// How pairs of nearby drones are found. Both give bit-identical episodes; the grid is
    /// O(N) per step, all pairs O(N²) (kept as the reference).
    pub fn pair_search(&self) -> PairSearch {
        self.search
    }
    pub fn set_pair_search(&mut self, search: PairSearch) {
        self.search = search;
    }

    pub fn config(&self) -> &ScenarioConfig {
        &self.world.cfg
    }
    pub fn n_drones(&self) -> usize {
        self.world.n_drones()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }
    pub fn status(&self) -> Status {
        self.status
    }
    /// The seed of the current episode (derived from the reset seed).
    pub fn episode_seed(&self) -> u64 {
        self.episode_seed
    }

    /// Starts a new episode. `Some(seed)` reseeds the episode sequence (Gymnasium's
    /// `reset(seed=...)`); `None` continues it.
    pub fn reset(&mut self, seed: Option<u64>) {
        if let Some(s) = seed {
            self.seeder.reseed(s);
        }
        // The constructor drew the first episode seed already; a reset without a seed right
        // after construction uses it, so `new(s)` + `reset(None)` ≡ `reset(Some(s))`.
        if seed.is_some() || self.status != Status::NeedsReset {
            self.episode_seed = self.seeder.next_seed();
        }
        self.world.reset(self.episode_seed);
        self.status = Status::Running;
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.causes.fill(Cause::None);
        self.acting.fill(true);
        self.metrics = MetricsAccumulator::with_obstacles(self.world.obstacles.len());
        self.report.clear();
        if self.search == PairSearch::Grid {
            self.build_grid(0.0);
        }
        self.record_step_metrics();
        self.write_observations();
    }

    /// Steps with normalised actions `actions` (A = [`Self::action_dim`] per drone,
    /// drone-major, in [−1, 1]; finite values outside are clipped; entries of crashed drones
    /// are ignored).
    pub fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        self.check_running()?;
        let n = self.n_drones();
        let a_dim = self.world.cfg.action_dim();
        if actions.len() != a_dim * n {
            return Err(EnvError::ActionShape {
                expected: a_dim * n,
                per_drone: a_dim,
                got: actions.len(),
            });
        }
        for i in 0..n {
            if !self.world.alive[i] {
                continue;
            }
            for c in 0..a_dim {
                let v = actions[a_dim * i + c];
                if !v.is_finite() {
                    return Err(EnvError::NonFiniteAction { drone: i, value: v });
                }
            }
        }
        if self.world.cfg.dynamics.action != ActionLevel::Acceleration {
            for i in 0..n {
                let a = &actions[a_dim * i..a_dim * (i + 1)];
                self.effort[i] = a.iter().map(|&x| (x as f64).clamp(-1.0, 1.0).powi(2)).sum();
            }
            self.actions.clear();
            self.actions.extend_from_slice(actions);
            self.advance();
            return Ok(());
        }
        let (ma, mz) = (self.world.cfg.swarm.max_acc, self.world.cfg.swarm.max_acc_z);
        for i in 0..n {
            let a = [actions[3 * i], actions[3 * i + 1], actions[3 * i + 2]];
            let ac = a.map(|x| (x as f64).clamp(-1.0, 1.0));
            self.effort[i] = ac.iter().map(|x| x * x).sum();
            self.accel[i] = if self.world.alive[i] {
                action_to_accel(a, ma, mz)
            } else {
                Vector3::zeros()
            };
        }
        self.advance();
        Ok(())
    }

    /// A, the length of one drone's action (3 for accelerations, 4 for the quadrotor's other
    /// levels).
    pub fn action_dim(&self) -> usize {
        self.world.cfg.action_dim()
    }

    fn check_running(&self) -> Result<(), EnvError> {
        match self.status {
            Status::Running => Ok(()),
            Status::NeedsReset => Err(EnvError::NeedsReset("step() called before reset()")),
            Status::Done => Err(EnvError::NeedsReset(
                "step() called after the episode ended (every agent is terminated or truncated); call reset()",
            )),
        }
    }

    fn advance(&mut self) {
        let n = self.n_drones();
        self.metrics
            .pso_runs_seen(self.world.k, self.report.pso_runs);
        self.acting.copy_from_slice(&self.world.alive);
        if self.world.cfg.dynamics.action == ActionLevel::Acceleration {
            self.world.step(&self.accel);
        } else {
            self.world.step_actions(&self.actions);
        }
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.causes.fill(Cause::None);
        self.rewards.fill(0.0);

        match self.search {
            PairSearch::AllPairs => self.pairwise_all_pairs(),
            PairSearch::Grid => self.pairwise_grid(),
        }

        // Terminations.
        let rw = &self.world.cfg.reward;
        for i in 0..n {
            if !self.acting[i] || self.causes[i] == Cause::None {
                continue;
            }
            self.terminated[i] = true;
            self.rewards[i] -= rw.collision;
            self.world.alive[i] = false;
            match self.causes[i] {
                Cause::ObstacleCollision => self.metrics.m.obstacle_collisions += 1,
                Cause::DroneCollision => self.metrics.m.drone_collisions += 1,
                _ => self.metrics.m.out_of_bounds += 1,
            }
        }
        self.metrics.m.mean_agent_return += self.rewards.iter().sum::<f64>() / n as f64;
        let any_alive = self.world.alive.iter().any(|&a| a);
        if self.world.k >= self.world.cfg.episode_steps {
            for i in 0..n {
                if self.world.alive[i] {
                    self.truncated[i] = true;
                }
            }
            self.status = Status::Done;
        } else if !any_alive {
            self.status = Status::Done;
        }
        self.record_step_metrics();
        self.write_observations();
    }

    /// Continuous collision checks, proximity and separation penalties, formation terms and
    /// bounds, comparing every drone with every obstacle and every other drone (the reference
    /// of [`pairwise_grid`](Self::pairwise_grid)).
    fn pairwise_all_pairs(&mut self) {
        let n = self.n_drones();
        let cfg = &self.world.cfg;
        let rw = &cfg.reward;
        let r_safe = cfg.safety_radius_m;
        let w = &self.world;
        for i in 0..n {
            if !self.acting[i] {
                continue;
            }
            let (a0, a1) = (w.prev_pos[i], w.pos[i]);
            let mut pen = 0.0;
            for (j, ob) in w.obstacles.iter().enumerate() {
                let d = (a1 - ob.pos).norm();
                let dc = segment_min_distance(a0, a1, w.prev_obstacle_pos[j], ob.pos);
                self.metrics.obstacle_distance(j, d, dc);
                if dc < r_safe && self.causes[i] == Cause::None {
                    self.causes[i] = Cause::ObstacleCollision;
                }
                pen += (r_safe + rw.obstacle_margin_m - d).max(0.0).powi(2);
            }
            self.rewards[i] -= rw.proximity * pen;
            let mut sep = 0.0;
            for j in 0..n {
                if j == i || !self.acting[j] {
                    continue;
                }
                let d = (a1 - w.pos[j]).norm();
                if j > i {
                    self.metrics.interdrone_distance(d);
                }
                sep += (rw.separation_distance_m - d).max(0.0).powi(2);
                if j > i {
                    let dc = segment_min_distance(a0, a1, w.prev_pos[j], w.pos[j]);
                    if dc < cfg.drone_collision_distance_m {
                        for q in [i, j] {
                            if self.causes[q] == Cause::None {
                                self.causes[q] = Cause::DroneCollision;
                            }
                        }
                    }
                }
            }
            self.rewards[i] -= rw.separation * sep;
            let err = (a1 - w.slot(i)).norm();
            self.rewards[i] -= rw.formation * err + rw.effort * self.effort[i];
            if self.causes[i] == Cause::None {
                if a1.z < cfg.min_altitude_m {
                    self.causes[i] = Cause::Ground;
                } else if err > cfg.max_slot_deviation_m {
                    self.causes[i] = Cause::OutOfBounds;
                }
            }
        }
    }

    /// Rebuilds the grid over the acting drones' current positions; returns the largest
    /// deviation of a step from the cruise step (see `PairScratch::dev`), m.
    fn build_grid(&mut self, maxdev: f64) -> f64 {
        let n = self.n_drones();
        let cfg = &self.world.cfg;
        if self.pairs.pen.len() != n {
            self.pairs = PairScratch::with_capacity(n);
        }
        let min_cell = cfg
            .reward
            .separation_distance_m
            .max(cfg.drone_collision_distance_m + 2.0 * maxdev)
            .max(self.pairs.knn_hint);
        self.pairs
            .grid
            .build(&self.world.pos, &self.acting, min_cell);
        maxdev
    }

    /// [`pairwise_all_pairs`](Self::pairwise_all_pairs) with the grid proposing the
    /// candidates: bit-identical results. Each query is a conservative superset of the pairs
    /// that can matter: a term is non-zero, a contact possible or a running minimum of the
    /// metrics lowered only within the query radius (motion within the step is bounded by the
    /// deviation from the cruise step, so a segment can come closer than its end point by at
    /// most the two deviations).
    fn pairwise_grid(&mut self) {
        let n = self.n_drones();
        if self.pairs.pen.len() != n {
            self.pairs = PairScratch::with_capacity(n);
        }
        let step0 = self.world.formation.cruise * self.world.cfg.ts;
        let mut maxdev: f64 = 0.0;
        for i in 0..n {
            self.pairs.pen[i] = 0.0;
            self.pairs.hit[i] = false;
            self.pairs.dev[i] = if self.acting[i] {
                let d = ((self.world.pos[i] - self.world.prev_pos[i]) - step0).norm();
                maxdev = maxdev.max(d);
                d
            } else {
                0.0
            };
        }
        self.build_grid(maxdev);
        let w = &self.world;
        let cfg = &w.cfg;
        let rw = &cfg.reward;
        let r_safe = cfg.safety_radius_m;
        let d_coll = cfg.drone_collision_distance_m;
        let d_sep = rw.separation_distance_m;
        let PairScratch {
            grid,
            pen,
            hit,
            dev,
            sep,
            ..
        } = &mut self.pairs;
        let metrics = &mut self.metrics;
        let causes = &mut self.causes;

        // Obstacles, in scenario order (so each drone's penalty sums in the reference order).
        for (o, ob) in w.obstacles.iter().enumerate() {
            let b0 = w.prev_obstacle_pos[o];
            let dev_o = maxdev + (step0 - (ob.pos - b0)).norm();
            let r = (r_safe + rw.obstacle_margin_m)
                .max(r_safe + dev_o)
                .max(metrics.m.min_obstacle_distance_m)
                // Per obstacle (≥ the all-obstacle minimum): its own minimum is a metric too.
                .max(metrics.obstacle_min_continuous(o) + dev_o);
            grid.for_each_near(ob.pos, r, |j, _| {
                let (a0, a1) = (w.prev_pos[j], w.pos[j]);
                let d = (a1 - ob.pos).norm();
                let dc = segment_min_distance(a0, a1, b0, ob.pos);
                metrics.obstacle_distance(o, d, dc);
                if dc < r_safe {
                    hit[j] = true;
                }
                pen[j] += (r_safe + rw.obstacle_margin_m - d).max(0.0).powi(2);
            });
        }

        let h = grid.cell_size();
        for i in 0..n {
            if !self.acting[i] {
                continue;
            }
            if hit[i] && causes[i] == Cause::None {
                causes[i] = Cause::ObstacleCollision;
            }
            let (a0, a1) = (w.prev_pos[i], w.pos[i]);
            self.rewards[i] -= rw.proximity * pen[i];
            let md = metrics.m.min_interdrone_distance_m;
            // The sampled minimum distance is found in the block when it is small, else by
            // the nearest neighbour.
            let metric_here = md <= 3.0 * h;
            let mut r = d_sep.max(d_coll + dev[i] + maxdev);
            if metric_here {
                r = r.max(md);
            }
            let s = slack(a1.x.abs().max(a1.y.abs()).max(1.0));
            sep.clear();
            grid.for_each_near(a1, r, |j, q| {
                if j == i {
                    return;
                }
                let d = (a1 - q).norm();
                if metric_here {
                    metrics.interdrone_distance(d);
                }
                if d < d_sep {
                    sep.push((j, (d_sep - d).max(0.0).powi(2)));
                }
                if j > i && d < d_coll + dev[i] + dev[j] + s {
                    let dc = segment_min_distance(a0, a1, w.prev_pos[j], w.pos[j]);
                    if dc < d_coll {
                        for q in [i, j] {
                            if causes[q] == Cause::None {
                                causes[q] = Cause::DroneCollision;
                            }
                        }
                    }
                }
            });
            if !metric_here {
                let mut nn = [(0.0, 0)];
                if grid.knn(a1, i, 1, |_| true, &mut nn) == 1 {
                    metrics.interdrone_distance((a1 - w.pos[nn[0].1]).norm());
                }
            }
            // The reference sums over j in index order (every other term is +0).
            for a in 1..sep.len() {
                let mut b = a;
                while b > 0 && sep[b - 1].0 > sep[b].0 {
                    sep.swap(b - 1, b);
                    b -= 1;
                }
            }
            let mut sum = 0.0;
            for &(_, t) in sep.iter() {
                sum += t;
            }
            self.rewards[i] -= rw.separation * sum;
            let err = (a1 - w.slot(i)).norm();
            self.rewards[i] -= rw.formation * err + rw.effort * self.effort[i];
            if causes[i] == Cause::None {
                if a1.z < cfg.min_altitude_m {
                    causes[i] = Cause::Ground;
                } else if err > cfg.max_slot_deviation_m {
                    causes[i] = Cause::OutOfBounds;
                }
            }
        }
    }

    /// Formation and prediction figures at the current step (also at reset, k = 0).
    fn record_step_metrics(&mut self) {
        let w = &self.world;
        let mut sq = 0.0;
        let mut live = 0;
        for i in 0..w.n_drones() {
            if w.alive[i] || self.terminated[i] {
                let e = w.pos[i] - w.slot(i);
                self.metrics.formation_error(e.norm(), e.z);
                sq += e.norm_squared();
                live += 1;
            }
        }
        self.metrics.m.final_formation_rms_m = if live > 0 {
            (sq / live as f64).sqrt()
        } else {
            0.0
        };
        self.metrics.m.survivors = w.alive.iter().filter(|&&a| a).count();
        // Which estimate is obstacle j's: filter j (`position`), or its GOSPA-matched
        // confirmed track (`range_bearing`; None: unmatched).
        let tracks = w.cfg.sensor.tracks();
        let mut assoc: Vec<Option<usize>> = Vec::new();
        if tracks {
            assoc = self.track_metrics();
        }
        let w = &self.world;
        let est_of = |j: usize| if tracks { assoc[j] } else { Some(j) };
        let r_zone = w.cfg.encounter_radius_m;
        for j in 0..w.obstacles.len() {
            let Some(fj) = est_of(j) else {
                self.metrics.conflict_zone(j, w.k, false);
                continue;
            };
            let est = w.filters[fj].position();
            let near = |i: usize| w.alive[i] && (w.pos[i] - est).xy().norm() < r_zone;
            let inside = match self.search {
                PairSearch::AllPairs => (0..w.n_drones()).any(near),
                // The grid holds every drone that acted (a superset of the live ones) at its
                // current position: the candidates within the zone's square.
                PairSearch::Grid => {
                    let mut inside = false;
                    self.pairs.grid.for_each_near(est, r_zone, |i, _| {
                        inside = inside || near(i);
                    });
                    inside
                }
            };
            self.metrics.conflict_zone(j, w.k, inside);
        }
        self.metrics.m.steps = w.k;
        // Horizon-end prediction vs truth (a NaN entry: no estimate of the obstacle then).
        let h = w.cfg.horizon;
        let n_o = w.obstacles.len();
        let ring_len = h + 1;
        if n_o > 0 {
            if w.k >= h {
                let slot = (w.k - h) % ring_len;
                for o in 0..n_o {
                    let e = (self.pred_ring[slot * n_o + o] - w.obstacles[o].pos).norm();
                    if !e.is_nan() {
                        self.metrics.prediction_error(e);
                    }
                }
            }
            let slot = w.k % ring_len;
            for o in 0..n_o {
                self.pred_ring[slot * n_o + o] = match est_of(o) {
                    Some(f) => w.filters[f].predict_position(h),
                    None => Vector3::repeat(f64::NAN),
                };
            }
        }
    }

    /// `range_bearing` sensing: this step's GOSPA matching of the obstacles in the
    /// surveillance region to the confirmed tracks, booked in the tracking figures; returns
    /// each obstacle's matched entry of `world.filters`.
    fn track_metrics(&mut self) -> Vec<Option<usize>> {
        let w = &self.world;
        let range = w.cfg.sensor.range_bearing.max_range_m;
        let region: Vec<usize> = (0..w.obstacles.len())
            .filter(|&j| {
                let p = w.obstacles[j].pos;
                (0..w.n_drones())
                    .any(|i| w.alive[i] && (w.pos[i] - p).norm_squared() <= range * range)
            })
            .collect();
        let truth: Vec<Vector3<f64>> = region.iter().map(|&j| w.obstacles[j].pos).collect();
        let est: Vec<Vector3<f64>> = w.filters.iter().map(|f| f.position()).collect();
        let g = crate::sensing::gospa::gospa(&truth, &est, GOSPA_CUTOFF_M, 2.0);
        let mut assoc = vec![None; w.obstacles.len()];
        for (r, &j) in region.iter().enumerate() {
            assoc[j] = g.assignment[r];
        }
        let matched: Vec<Option<u64>> = assoc.iter().map(|a| a.map(|f| w.track_ids[f])).collect();
        let detected = w.scan.iter().filter_map(|d| d.source.map(|s| s as usize));
        let n_o = w.obstacles.len();
        self.metrics
            .tracking
            .get_or_insert_with(|| TrackingAcc::new(n_o))
            .record(w.k, &g, &matched, detected);
        assoc
    }

    fn write_observations(&mut self) {
        let od = self.obs_dim;
        let progress = self.world.k as f64 / self.world.cfg.episode_steps as f64;
        let (mut kth_sum, mut kth_n) = (0.0, 0usize);
        if self.search == PairSearch::Grid {
            // (The drone grid is current: `reset` and `pairwise_grid` built it.)
            let p = &mut self.pairs;
            obstacle_views(&self.world, &mut p.views);
            let m = p.views.len();
            // More confirmed tracks than MAX_OBSTACLES are possible (clutter): grow, once.
            if p.every_obstacle.len() < m {
                p.every_obstacle.resize(m, true);
            }
            p.ob_pos.clear();
            p.ob_pos.extend(p.views.iter().map(|v| v.est));
            // Cells about as wide as the visibility range: a query covers 2 × 2 to 3 × 3.
            p.obstacle_grid.build(
                &p.ob_pos,
                &p.every_obstacle[..m],
                self.world.cfg.observation.obstacle_range_m,
            );
        }
        for i in 0..self.n_drones() {
            let out = &mut self.obs[i * od..(i + 1) * od];
            if !(self.world.alive[i] || self.terminated[i]) {
                out.fill(0.0);
                continue;
            }
            let w = &self.world;
            match self.search {
                PairSearch::AllPairs => write_agent_obs(w, i, progress, &mut self.scratch, out),
                PairSearch::Grid => {
                    let p = &mut self.pairs;
                    let k = p.grid.knn(
                        w.pos[i],
                        i,
                        w.cfg.observation.k_neighbors,
                        |j| w.alive[j],
                        &mut self.scratch,
                    );
                    if k > 0 && k == w.cfg.observation.k_neighbors {
                        kth_sum += self.scratch[k - 1].0.sqrt();
                        kth_n += 1;
                    }
                    write_agent_obs_indexed(
                        w,
                        i,
                        progress,
                        &self.scratch[..k],
                        &p.views,
                        &p.obstacle_grid,
                        &mut p.top,
                        out,
                    );
                }
            }
            if let Some(a) = w.attitude.get(i) {
                write_attitude(a, &mut out[od - 9..]);
            }
        }
        if kth_n > 0 {
            self.pairs.knn_hint = kth_sum / kth_n as f64;
        }
    }

    /// Observations of every drone (N × obs_dim, row-major). Rows of drones that crashed
    /// before the last step are zero.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }
    /// Exchanges the observation buffer with `buf` (of the same length, N × obs_dim), which
    /// then holds the current observations, without a copy. The env's buffer is left with
    /// `buf`'s old contents: only for a caller that resets next (every reset and step rewrites
    /// every row). Panics on a length mismatch.
    pub(crate) fn swap_observations(&mut self, buf: &mut Vec<f32>) {
        assert_eq!(
            buf.len(),
            self.obs.len(),
            "observation buffers differ in length"
        );
        std::mem::swap(&mut self.obs, buf);
    }

    /// Rewards of the last step (0 for drones that were not acting).
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    pub fn causes(&self) -> &[Cause] {
        &self.causes
    }
    /// Drones that acted in the last step (alive at its start); after reset: all.
    pub fn acting(&self) -> &[bool] {
        &self.acting
    }
    pub fn alive(&self) -> &[bool] {
        &self.world.alive
    }
    /// Writes the global state (length `state_dim`).
    pub fn write_state(&self, out: &mut [f32]) {
        let progress = self.world.k as f64 / self.world.cfg.episode_steps as f64;
        write_state(&self.world, progress, out);
    }
    /// The episode's metrics so far.
    pub fn metrics(&self) -> EpisodeMetrics {
        let mut m = self.metrics.snapshot(self.world.cfg.ts, self.report.active);
        if self.report.active {
            m.controller = Some(self.report.snapshot(self.world.k, self.world.cfg.ts));
        }
        m
    }

    /// Serialises the complete state (CBOR: binary, every f64 bit-exact, infinities
    /// included); restoring it continues bit-identically.
    pub fn to_state_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        ciborium::into_writer(self, &mut out).expect("env state serialises");
        out
    }
    /// Restores a state produced by [`to_state_bytes`](Self::to_state_bytes).
    pub fn from_state_bytes(b: &[u8]) -> Result<Self, ConfigError> {
        let env: Self = ciborium::from_reader(b)
            .map_err(|e| ConfigError::new("state", format!("cannot restore: {e}")))?;
        env.world.cfg.validate()?;
        env.check_restored()?;
        Ok(env)
    }

    /// Checks that a deserialised state is one this code could have produced for its
    /// configuration: every buffer has the length the configuration implies, counters are in
    /// range and the kinematic state is finite. Stepping, observing or rendering a state that
    /// passes cannot index out of bounds.
    fn check_restored(&self) -> Result<(), ConfigError> {
        let bad = |what: &str, reason: String| ConfigError::new(format!("state.{what}"), reason);
        let len = |what: &str, got: usize, want: usize| -> Result<(), ConfigError> {
            if got == want {
                Ok(())
            } else {
                Err(bad(
                    what,
                    format!("has {got} entries, the configuration implies {want}"),
                ))
            }
        };
        let cfg = &self.world.cfg;
        let w = &self.world;
        let n = cfg.n_drones();
        let o_max = cfg.max_obstacle_count();
        let od = cfg.obs_dim();
        if w.formation != crate::world::formation::Formation::new(&cfg.swarm) {
            return Err(bad(
                "world.formation",
                "does not match the swarm configuration".into(),
            ));
        }
        len("obs_dim", self.obs_dim, od)?;
        len("state_dim", self.state_dim, cfg.state_dim())?;
        for (what, got) in [
            ("world.pos", w.pos.len()),
            ("world.vel", w.vel.len()),
            ("world.prev_pos", w.prev_pos.len()),
            ("world.alive", w.alive.len()),
            ("world.applied", w.applied.len()),
            ("rewards", self.rewards.len()),
            ("terminated", self.terminated.len()),
            ("truncated", self.truncated.len()),
            ("causes", self.causes.len()),
            ("acting", self.acting.len()),
            ("accel", self.accel.len()),
            ("effort", self.effort.len()),
            ("scratch", self.scratch.len()),
        ] {
            len(what, got, n)?;
        }
        len("obs", self.obs.len(), n * od)?;
        let quad = cfg.dynamics.model == crate::config::DynamicsModel::Quadrotor;
        len("world.attitude", w.attitude.len(), if quad { n } else { 0 })?;
        let sane = |a: &crate::world::quadrotor::Attitude| {
            let qn: f64 = a.q.iter().map(|x| x * x).sum();
            a.q.iter()
                .chain(a.omega.iter())
                .chain(&a.rotor_speeds)
                .all(|x| x.is_finite())
                && (qn - 1.0).abs() < 1e-6
        };
        if !w.attitude.iter().all(sane) {
            return Err(bad(
                "world.attitude",
                "holds a non-finite or non-unit attitude".into(),
            ));
        }
        len("pred_ring", self.pred_ring.len(), (cfg.horizon + 1) * o_max)?;
        let m = w.obstacles.len();
        let m_min = match &cfg.obstacles {
            crate::config::ObstaclesConfig::Explicit { obstacles } => obstacles.len(),
            crate::config::ObstaclesConfig::Random(r) => r.count[0],
        };
        if m < m_min || m > o_max {
            return Err(bad(
                "world.obstacles",
                format!("has {m} obstacles, the configuration allows {m_min}..={o_max}"),
            ));
        }
        len("world.prev_obstacle_pos", w.prev_obstacle_pos.len(), m)?;
        let tracks = cfg.sensor.tracks();
        len(
            "world.measurements",
            w.measurements.len(),
            if tracks { 0 } else { m },
        )?;
        if tracks {
            let n_conf = w.tracker.confirmed().count();
            len("world.filters", w.filters.len(), n_conf)?;
            len("world.track_ids", w.track_ids.len(), n_conf)?;
            len("world.track_hit", w.track_hit.len(), n_conf)?;
            let same = w
                .tracker
                .confirmed()
                .zip(w.track_ids.iter().zip(&w.filters))
                .all(|(t, (id, f))| t.id == *id && t.filter == *f);
            if !same || !w.tracker.is_valid() {
                return Err(bad(
                    "world.tracker",
                    "holds tracks that are invalid or differ from world.filters".into(),
                ));
            }
            if w.scan.iter().any(|d| {
                !(d.z.iter().chain(d.cov.iter()).all(|x| x.is_finite())
                    && (d.drone as usize) < w.n_drones())
            }) {
                return Err(bad("world.scan", "holds an invalid detection".into()));
            }
        } else {
            len("world.filters", w.filters.len(), m)?;
            len("world.track_ids", w.track_ids.len(), 0)?;
        }
        let dist = &w.disturbance;
        let chains = if tracks { w.n_drones() } else { m };
        let dropped = if cfg.sensor.dropouts_on() { chains } else { 0 };
        len("world.disturbance.dropped", dist.dropped.len(), dropped)?;
        let d = cfg.sensor.delay_steps;
        let history = if d > 0 { (d + 1) * m } else { 0 };
        len("world.disturbance.history", dist.history.len(), history)?;
        if w.k > cfg.episode_steps {
            return Err(bad(
                "world.k",
                format!(
                    "step {} is beyond episode_steps = {}",
                    w.k, cfg.episode_steps
                ),
            ));
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        let kinematics = w
            .pos
            .iter()
            .chain(&w.vel)
            .chain(&w.prev_pos)
            .chain(&w.applied)
            .chain(&w.prev_obstacle_pos)
            .chain(&w.measurements)
            .chain(&self.accel)
            .chain(&dist.history)
            .chain([&dist.wind_constant, &dist.gust])
            .chain(w.obstacles.iter().flat_map(|o| [&o.pos, &o.vel]));
        if !kinematics.into_iter().all(finite) {
            return Err(bad(
                "world",
                "holds a non-finite position, velocity or acceleration".into(),
            ));
        }
        if !w.filters.iter().all(|f| f.is_valid()) {
            return Err(bad(
                "world.filters",
                "holds an invalid Kalman filter state".into(),
            ));
        }
        let r = &self.report;
        let k_ok = |v: Option<usize>| v.is_none_or(|v| v <= w.k);
        if !(k_ok(r.period_start_k) && k_ok(r.first_trigger_k) && k_ok(r.response_k))
            || matches!((r.first_trigger_k, r.response_k), (Some(a), Some(b)) if b < a)
        {
            return Err(bad(
                "report",
                "holds a controller event after the current step".into(),
            ));
        }
        Ok(())
    }
}

impl SwarmEnv {
    /// Renders the current world into `out` (H×W×3 RGB, row-major): top view (x–y) and side
    /// view (x–z) following the swarm's nominal centre, with drones by subgroup, true
    /// obstacles, filter estimates and their predicted tracks over the horizon.
    pub fn render(
        &self,
        width: usize,
        height: usize,
        out: &mut [u8],
    ) -> Result<(), crate::render::RenderError> {
        let w = &self.world;
        let h = w.cfg.horizon;
        let c = w.formation.swarm_center(w.time());
        let a = |v: &Vector3<f64>| -> [f64; 3] { [v.x, v.y, v.z] };
        let drones: Vec<[f64; 3]> = w.pos.iter().map(a).collect();
        let slots: Vec<[f64; 3]> = (0..w.n_drones()).map(|i| a(&w.slot(i))).collect();
        let groups: Vec<usize> = (0..w.n_drones()).map(|i| w.formation.group_of(i)).collect();
        let obstacles: Vec<[f64; 3]> = w.obstacles.iter().map(|o| a(&o.pos)).collect();
        let estimates: Vec<[f64; 3]> = w.filters.iter().map(|f| a(&f.position())).collect();
        let predicted: Vec<[f64; 3]> = w
            .filters
            .iter()
            .flat_map(|f| (1..=h).map(move |l| a(&f.predict_position(l))))
            .collect();
        let half_width =
            25.0 + 0.5 * (w.formation.rows() as f64 - 1.0) * w.cfg.swarm.group_spacing_m;
        let cols = w.formation.columns.min(w.formation.n_groups);
        let half_width =
            half_width.max(25.0 + 0.5 * (cols as f64 - 1.0) * w.cfg.swarm.column_spacing_m);
        let scene = crate::render::RenderScene {
            center: [c.x, c.y, c.z],
            half_width_m: half_width,
            z_range: [c.z - 10.0, c.z + 10.0],
            drones: &drones,
            groups: &groups,
            alive: &w.alive,
            slots: &slots,
            obstacles: &obstacles,
            estimates: &estimates,
            predicted: &predicted,
            horizon: h,
            safety_radius: w.cfg.safety_radius_m,
            safety_margin: w.cfg.reward.obstacle_margin_m,
            trigger_radius: None,
            progress: w.k as f64 / w.cfg.episode_steps as f64,
            time_s: w.time(),
        };
        crate::render::render(&scene, width, height, out)
    }
}
