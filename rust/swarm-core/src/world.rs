//! The world: true drone and obstacle states, sensing and estimation, advanced one step at a
//! time. It knows physics and estimation only; what agents observe and how they are scored
//! lives in `observation.rs`, `reward.rs` and `env.rs`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::ScenarioConfig;
use crate::dynamics;
use crate::formation::Formation;
use crate::kalman::CvKalman;
use crate::obstacles::{self, Obstacle};
use crate::rng::{normal, EpisodeRngs};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct World {
    pub cfg: ScenarioConfig,
    pub formation: Formation,
    /// Control step index k (time k·Ts).
    pub k: usize,
    /// Drone positions p_i (m) and velocities v_i (m/s).
    pub pos: Vec<Vector3<f64>>,
    pub vel: Vec<Vector3<f64>>,
    /// Positions at the start of the last step (for the continuous collision check).
    pub prev_pos: Vec<Vector3<f64>>,
    /// False once a drone has crashed; crashed drones are frozen where they crashed.
    pub alive: Vec<bool>,
    /// The acceleration applied in the last step (after saturation), m/s².
    pub applied: Vec<Vector3<f64>>,
    pub obstacles: Vec<Obstacle>,
    pub prev_obstacle_pos: Vec<Vector3<f64>>,
    /// The latest noisy measurement of each obstacle's position, m.
    pub measurements: Vec<Vector3<f64>>,
    /// One constant-velocity Kalman filter per obstacle.
    pub filters: Vec<CvKalman>,
    pub rngs: EpisodeRngs,
}

impl World {
    /// A world at the start of an episode drawn with `episode_seed`. `cfg` must be validated.
    pub fn new(cfg: ScenarioConfig, episode_seed: u64) -> Self {
        let formation = Formation::new(&cfg.swarm);
        let n = formation.n_drones();
        let mut w = Self {
            formation,
            k: 0,
            pos: vec![Vector3::zeros(); n],
            vel: vec![Vector3::zeros(); n],
            prev_pos: vec![Vector3::zeros(); n],
            alive: vec![true; n],
            applied: vec![Vector3::zeros(); n],
            obstacles: Vec::with_capacity(cfg.max_obstacle_count()),
            prev_obstacle_pos: Vec::with_capacity(cfg.max_obstacle_count()),
            measurements: Vec::with_capacity(cfg.max_obstacle_count()),
            filters: Vec::with_capacity(cfg.max_obstacle_count()),
            rngs: EpisodeRngs::new(episode_seed),
            cfg,
        };
        w.reset(episode_seed);
        w
    }

    /// Restarts the episode: drones in their slots at v_c, obstacles spawned, first measurement
    /// taken and filters initialised from it.
    pub fn reset(&mut self, episode_seed: u64) {
        self.rngs = EpisodeRngs::new(episode_seed);
        self.k = 0;
        for i in 0..self.n_drones() {
            self.pos[i] = self.formation.slot(i, 0.0);
            self.vel[i] = self.formation.cruise;
            self.prev_pos[i] = self.pos[i];
            self.alive[i] = true;
            self.applied[i] = Vector3::zeros();
        }
        obstacles::spawn(
            &self.cfg.obstacles,
            &self.formation,
            self.cfg.ts,
            &mut self.rngs.scenario,
            &mut self.obstacles,
        );
        let m = self.obstacles.len();
        self.prev_obstacle_pos.clear();
        self.prev_obstacle_pos
            .extend(self.obstacles.iter().map(|o| o.pos));
        self.measurements.clear();
        self.filters.clear();
        for j in 0..m {
            let z = self.measure(j);
            self.measurements.push(z);
            let f = &self.cfg.filter;
            self.filters.push(CvKalman::new(
                z,
                self.cfg.ts,
                f.process_noise,
                self.cfg.sensor.noise_sigma_m,
                f.initial_velocity_std_mps,
            ));
        }
    }

    #[inline]
    pub fn n_drones(&self) -> usize {
        self.pos.len()
    }

    /// Current time k·Ts, s.
    #[inline]
    pub fn time(&self) -> f64 {
        self.k as f64 * self.cfg.ts
    }

    /// Nominal slot of drone `i` now.
    #[inline]
    pub fn slot(&self, i: usize) -> Vector3<f64> {
        self.formation.slot(i, self.time())
    }

    /// A noisy measurement of obstacle `j` (always draws three normals: stream position does
    /// not depend on σ).
    fn measure(&mut self, j: usize) -> Vector3<f64> {
        let s = self.cfg.sensor.noise_sigma_m;
        let r = &mut self.rngs.sensor;
        let n = Vector3::new(normal(r), normal(r), normal(r));
        self.obstacles[j].pos + n * s
    }

    /// Advances one step with the accelerations `accel` (m/s², one per drone; saturated here
    /// whoever produced them, eq. 12). Crashed drones do not move.
    pub fn step(&mut self, accel: &[Vector3<f64>]) {
        let ts = self.cfg.ts;
        let (ma, mz) = (self.cfg.swarm.max_acc, self.cfg.swarm.max_acc_z);
        #[allow(
            clippy::needless_range_loop,
            reason = "structure of arrays: i runs through six per-drone arrays at once"
        )]
        for i in 0..self.n_drones() {
            self.prev_pos[i] = self.pos[i];
            if self.alive[i] {
                let u = dynamics::saturate(accel[i], ma, mz);
                self.applied[i] = u;
                dynamics::step(&mut self.pos[i], &mut self.vel[i], &u, ts);
            } else {
                self.applied[i] = Vector3::zeros();
            }
        }
        for j in 0..self.obstacles.len() {
            self.prev_obstacle_pos[j] = self.obstacles[j].pos;
            self.obstacles[j].step(ts, &mut self.rngs.motion);
        }
        self.k += 1;
        for j in 0..self.obstacles.len() {
            let z = self.measure(j);
            self.measurements[j] = z;
            self.filters[j].step(z);
        }
    }
}
