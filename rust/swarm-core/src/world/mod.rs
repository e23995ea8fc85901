//! The world: true drone and obstacle states, sensing and estimation, advanced one step at a
//! time. It knows physics and estimation only; what agents observe and how they are scored
//! is the env's (the `env` stage: observations, rewards, terminations).
//!
//! The world and physics stage: [`formation`] (the nominal slots), [`dynamics`] (the drones'
//! double integrator), [`quadrotor`] (the rigid-body model with motors and flight controller,
//! [`lanes`] its arithmetic over several drones at once), [`obstacles`] (motion models), [`collision`] (continuous closest
//! approach) and [`spatial`] (the grid behind every pairwise computation); the [`World`] here
//! owns their state and the obstacle filters of [`crate::sensing`].

pub mod collision;
pub mod dynamics;
pub mod formation;
pub mod lanes;
pub mod obstacles;
pub mod quadrotor;
pub mod spatial;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{DynamicsModel, ScenarioConfig};
use crate::rng::{normal, EpisodeRngs};
use crate::sensing::kalman::CvKalman;
use crate::sensing::sensor::{self, Detection};
use crate::sensing::tracker::{ScanOrigin, TrackedSensor, Tracker};
use formation::Formation;
use obstacles::Obstacle;
use quadrotor::{Attitude, InnerCommand, QuadModel};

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
    /// The acceleration applied in the last step, m/s²: on the point mass the saturated
    /// command; on the quadrotor the mean acceleration it achieved, wind excluded
    /// ((v(k+1) − v(k))/Ts − w).
    pub applied: Vec<Vector3<f64>>,
    /// The quadrotor's attitude, body rates and rotor speeds per drone (empty on the point
    /// mass, and in states saved before the quadrotor existed).
    #[serde(default)]
    pub attitude: Vec<Attitude>,
    pub obstacles: Vec<Obstacle>,
    pub prev_obstacle_pos: Vec<Vector3<f64>>,
    /// The latest noisy measurement of each obstacle's position, m (`position` sensing;
    /// empty with `range_bearing`, whose measurements are in `scan`).
    pub measurements: Vec<Vector3<f64>>,
    /// The estimates the controllers and observations read: one constant-velocity Kalman
    /// filter per obstacle (`position` sensing), or the confirmed tracks' filters in order of
    /// creation (`range_bearing`; their ids in `track_ids`).
    pub filters: Vec<CvKalman>,
    /// The id of each of `filters` (`range_bearing`; empty with `position`, where filter j
    /// is obstacle j).
    #[serde(default)]
    pub track_ids: Vec<u64>,
    /// Per entry of `filters` (`range_bearing`): did a measurement update it this step?
    #[serde(default)]
    pub track_hit: Vec<bool>,
    /// The multi-target tracker's full state, tentative tracks included (`range_bearing`).
    #[serde(default)]
    pub tracker: Tracker,
    /// Every drone's detections of this step, drone by drone (`range_bearing`).
    #[serde(default)]
    pub scan: Vec<Detection>,
    pub rngs: EpisodeRngs,
    /// Disturbances (wind, dropouts, delay; empty/zero when off). Absent in states saved
    /// before they existed (such states had none).
    #[serde(default)]
    pub disturbance: Disturbances,
}

/// The state of the disturbances of [`crate::config::WindConfig`] and the sensor's dropouts
/// and delay ([`crate::config::SensorConfig`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Disturbances {
    /// c + c_ep, the episode's constant wind acceleration, m/s².
    pub wind_constant: Vector3<f64>,
    /// g(k), the gust acceleration now, m/s².
    pub gust: Vector3<f64>,
    /// Per obstacle (`position` sensing) or per drone's scan (`range_bearing`): was this
    /// step's measurement lost (the filter only predicted)?
    pub dropped: Vec<bool>,
    /// Ring of true obstacle positions for the delay: slot (k mod (d+1))·O + j holds
    /// obstacle j at step k (empty when d = 0).
    pub history: Vec<Vector3<f64>>,
}

impl Disturbances {
    /// The wind acceleration acting on every drone during the next step, m/s².
    #[inline]
    pub fn wind(&self) -> Vector3<f64> {
        self.wind_constant + self.gust
    }

    /// Advances dropout chain `j` with the uniform `u`: is this step's measurement lost?
    fn step_dropout(&mut self, se: &crate::config::SensorConfig, j: usize, u: f64) -> bool {
        let lost = if self.dropped[j] {
            u >= 1.0 / se.dropout_mean_steps
        } else {
            u < se.dropout_probability
        };
        self.dropped[j] = lost;
        lost
    }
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
            attitude: Vec::new(),
            obstacles: Vec::with_capacity(cfg.max_obstacle_count()),
            prev_obstacle_pos: Vec::with_capacity(cfg.max_obstacle_count()),
            measurements: Vec::with_capacity(cfg.max_obstacle_count()),
            filters: Vec::with_capacity(cfg.max_obstacle_count()),
            track_ids: Vec::new(),
            track_hit: Vec::new(),
            tracker: Tracker::default(),
            scan: Vec::new(),
            rngs: EpisodeRngs::new(episode_seed),
            disturbance: Disturbances::default(),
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
        self.attitude.clear();
        if let Some(model) = self.quadrotor_model() {
            // Every drone starts trimmed for cruise at v_c.
            let trim = model.trim(&self.formation.cruise);
            self.attitude.resize(self.n_drones(), trim);
        }
        obstacles::spawn(
            &self.cfg.obstacles,
            &self.formation,
            self.cfg.ts,
            &mut self.rngs.scenario,
            &mut self.obstacles,
        );
        let m = self.obstacles.len();
        self.reset_disturbances();
        self.prev_obstacle_pos.clear();
        self.prev_obstacle_pos
            .extend(self.obstacles.iter().map(|o| o.pos));
        self.measurements.clear();
        self.filters.clear();
        if self.cfg.sensor.tracks() {
            self.tracker.clear();
            if self.cfg.sensor.dropouts_on() {
                // The first scan (of every drone) is always received.
                self.disturbance.dropped.resize(self.n_drones(), false);
            }
            self.sense_and_track(false);
            return;
        }
        for j in 0..m {
            let z = self.measure(j);
            self.measurements.push(z);
            // The first measurement (the detection) is always received.
            if self.cfg.sensor.dropouts_on() {
                self.disturbance.dropped.push(false);
            }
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

    /// `range_bearing` sensing, one step: every live drone's scan (unless its scan is lost
    /// to a dropout; none at reset) through the tracker, then the confirmed tracks published
    /// as `filters`.
    fn sense_and_track(&mut self, dropouts: bool) {
        let m = self.obstacles.len();
        let targets: Vec<Vector3<f64>> = (0..m).map(|j| self.sensed_position(j)).collect();
        self.scan.clear();
        let (cfg, filt, ts, k) = (&self.cfg.tracker, &self.cfg.filter, self.cfg.ts, self.k);
        let scanner = sensor::Scanner::new(&self.cfg.sensor.range_bearing);
        let tracked = TrackedSensor::new(&self.cfg.sensor.range_bearing);
        let all_round = self.cfg.sensor.range_bearing.all_round();
        for i in 0..self.n_drones() {
            if !self.alive[i] {
                continue;
            }
            if dropouts {
                let u: f64 = crate::rng::uniform(&mut self.rngs.tracker, [0.0, 1.0]);
                if self.disturbance.step_dropout(&self.cfg.sensor, i, u) {
                    continue;
                }
            }
            let from = self.scan.len();
            // All round, the sector does not depend on the heading.
            let yaw = if all_round { 0.0 } else { self.heading(i) };
            scanner.scan(
                i as u32,
                &self.pos[i],
                yaw,
                &targets,
                &mut self.rngs.sensor,
                &mut self.scan,
            );
            let origin = ScanOrigin {
                sensor: tracked,
                pos: self.pos[i],
                yaw,
            };
            self.tracker
                .process_scan(cfg, filt, ts, k, &origin, &self.scan[from..]);
        }
        self.tracker.end_step(cfg, k);
        self.filters.clear();
        self.track_ids.clear();
        self.track_hit.clear();
        for t in self.tracker.confirmed() {
            self.filters.push(t.filter.clone());
            self.track_ids.push(t.id);
            self.track_hit.push(t.hit_now);
        }
    }

    /// Drone `i`'s heading (the azimuth of its sensor's view), rad: the direction of its
    /// horizontal velocity on the point mass (the cruise direction when hovering), body x
    /// on the quadrotor.
    pub fn heading(&self, i: usize) -> f64 {
        if let Some(a) = self.attitude.get(i) {
            let [w, x, y, z] = a.q;
            // R's first column, its x and y entries.
            return (2.0 * (x * y + w * z)).atan2(1.0 - 2.0 * (y * y + z * z));
        }
        let v = self.vel[i];
        if v.xy().norm_squared() > 1e-12 {
            v.y.atan2(v.x)
        } else {
            let c = self.formation.cruise;
            c.y.atan2(c.x)
        }
    }

    /// True when estimate j's measurement of this step was lost (`position` sensing with
    /// dropouts) or no measurement updated track j (`range_bearing`): the filter only
    /// predicted.
    #[inline]
    pub fn estimate_lost(&self, j: usize) -> bool {
        if self.cfg.sensor.tracks() {
            !self.track_hit.get(j).copied().unwrap_or(true)
        } else {
            self.disturbance.dropped.get(j).copied().unwrap_or(false)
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

    /// A noisy measurement of obstacle `j` at its position `delay_steps` ago (always draws
    /// three normals: stream position depends neither on σ, nor on the delay, nor on
    /// dropouts).
    fn measure(&mut self, j: usize) -> Vector3<f64> {
        let s = self.cfg.sensor.noise_sigma_m;
        let r = &mut self.rngs.sensor;
        let n = Vector3::new(normal(r), normal(r), normal(r));
        self.sensed_position(j) + n * s
    }

    /// The true position the sensor sees for obstacle `j` now: the current one, or with a
    /// delay d the one at step k − d (read from the history ring).
    #[inline]
    fn sensed_position(&self, j: usize) -> Vector3<f64> {
        let d = self.cfg.sensor.delay_steps;
        if d == 0 {
            return self.obstacles[j].pos;
        }
        let m = self.obstacles.len();
        let slot = ((self.k + 1) % (d + 1)) * m + j; // (k − d) mod (d + 1)
        self.disturbance.history[slot]
    }

    /// Draws the episode's wind constant and initial gust, sizes the dropout flags and fills
    /// the delay history with the straight-line past p(0) + t·Ts·v(0), t = −d … 0. Draws only
    /// from the wind stream, and only when wind is on.
    fn reset_disturbances(&mut self) {
        let wc = &self.cfg.wind;
        let dist = &mut self.disturbance;
        dist.wind_constant = Vector3::from(wc.constant_mps2);
        dist.gust = Vector3::zeros();
        if wc.on() {
            let r = &mut self.rngs.wind;
            let [lo, hi] = wc.random_horizontal_mps2;
            if hi > 0.0 {
                let mag = crate::rng::uniform(r, [lo, hi]);
                let heading = crate::rng::uniform(r, [0.0, 2.0 * std::f64::consts::PI]);
                dist.wind_constant += Vector3::new(mag * heading.cos(), mag * heading.sin(), 0.0);
            }
            if wc.gust_on() {
                let s = wc.gust_sigma_mps2;
                dist.gust = Vector3::new(s[0] * normal(r), s[1] * normal(r), s[2] * normal(r));
            }
        }
        dist.dropped.clear();
        dist.history.clear();
        let d = self.cfg.sensor.delay_steps;
        if d > 0 {
            let m = self.obstacles.len();
            let ts = self.cfg.ts;
            dist.history.resize((d + 1) * m, Vector3::zeros());
            for back in 0..=d {
                // Step t = −back sits in slot (−back mod (d+1)).
                let slot = (d + 1 - back) % (d + 1);
                for (j, o) in self.obstacles.iter().enumerate() {
                    dist.history[slot * m + j] = o.pos - o.vel * (back as f64 * ts);
                }
            }
        }
    }

    /// Advances the gust one step (exact OU transition, three normals from the wind stream).
    fn step_gust(&mut self) {
        let wc = &self.cfg.wind;
        if !wc.gust_on() {
            return;
        }
        let phi = (-self.cfg.ts / wc.gust_time_constant_s).exp();
        let c = (1.0 - phi * phi).max(0.0).sqrt();
        let r = &mut self.rngs.wind;
        let g = &mut self.disturbance.gust;
        for a in 0..3 {
            let xi = normal(r);
            g[a] = phi * g[a] + wc.gust_sigma_mps2[a] * c * xi;
        }
    }

    /// One uniform per obstacle from the tracker stream: is this step's measurement lost?
    fn draw_dropout(&mut self, j: usize) -> bool {
        let u: f64 = crate::rng::uniform(&mut self.rngs.tracker, [0.0, 1.0]);
        self.disturbance.step_dropout(&self.cfg.sensor, j, u)
    }

    /// The quadrotor model of this scenario (`None` on the point mass).
    pub fn quadrotor_model(&self) -> Option<QuadModel> {
        (self.cfg.dynamics.model == DynamicsModel::Quadrotor)
            .then(|| QuadModel::new(&self.cfg.dynamics.quadrotor, self.cfg.ts))
    }

    /// Advances one step with the accelerations `accel` (m/s², one per drone; saturated here
    /// whoever produced them, eq. 12), plus the wind's acceleration when wind is on (not
    /// saturated: an external force). On the quadrotor the saturated accelerations are what
    /// its flight controller tracks. Crashed drones do not move.
    pub fn step(&mut self, accel: &[Vector3<f64>]) {
        let (ma, mz) = (self.cfg.swarm.max_acc, self.cfg.swarm.max_acc_z);
        match self.quadrotor_model() {
            None => self.step_point_mass(accel),
            Some(model) => self.step_quadrotor(&model, |_, i| {
                InnerCommand::Acceleration(dynamics::saturate(accel[i], ma, mz))
            }),
        }
        self.step_surroundings();
    }

    /// Advances one step with normalised actions at the scenario's action level
    /// ([`crate::config::ActionLevel`], `A` = its `dim()` entries per drone, drone-major) on
    /// the quadrotor. Crashed drones do not move.
    pub fn step_actions(&mut self, actions: &[f32]) {
        let model = self
            .quadrotor_model()
            .expect("actions other than accelerations need the quadrotor (validated)");
        let level = self.cfg.dynamics.action;
        let a = level.dim();
        self.step_quadrotor(&model, |m, i| {
            m.command_for(level, &actions[a * i..a * (i + 1)])
        });
        self.step_surroundings();
    }

    /// The double integrator (eq. 2) for every live drone.
    fn step_point_mass(&mut self, accel: &[Vector3<f64>]) {
        let ts = self.cfg.ts;
        let (ma, mz) = (self.cfg.swarm.max_acc, self.cfg.swarm.max_acc_z);
        let wind = self.cfg.wind.on().then(|| self.disturbance.wind());
        #[allow(
            clippy::needless_range_loop,
            reason = "structure of arrays: i runs through six per-drone arrays at once"
        )]
        for i in 0..self.n_drones() {
            self.prev_pos[i] = self.pos[i];
            if self.alive[i] {
                let u = dynamics::saturate(accel[i], ma, mz);
                self.applied[i] = u;
                match wind {
                    None => dynamics::step(&mut self.pos[i], &mut self.vel[i], &u, ts),
                    Some(w) => dynamics::step(&mut self.pos[i], &mut self.vel[i], &(u + w), ts),
                }
            } else {
                self.applied[i] = Vector3::zeros();
            }
        }
    }

    /// The quadrotor for every live drone, with the flight controller tracking
    /// `command(model, i)` for drone `i`.
    fn step_quadrotor(
        &mut self,
        model: &QuadModel,
        command: impl Fn(&QuadModel, usize) -> InnerCommand,
    ) {
        let ts = self.cfg.ts;
        let wind = if self.cfg.wind.on() {
            self.disturbance.wind()
        } else {
            Vector3::zeros()
        };
        // `applied` holds v(k) until the step is done.
        self.applied.copy_from_slice(&self.vel);
        self.prev_pos.copy_from_slice(&self.pos);
        model.step_all(
            &self.alive,
            &mut self.pos,
            &mut self.vel,
            &mut self.attitude,
            |i| command(model, i),
            wind,
            ts,
        );
        for i in 0..self.n_drones() {
            self.applied[i] = if self.alive[i] {
                (self.vel[i] - self.applied[i]) / ts - wind
            } else {
                Vector3::zeros()
            };
        }
    }

    /// The obstacles, the gust, the delay ring and the measurements: one step.
    fn step_surroundings(&mut self) {
        let ts = self.cfg.ts;
        for j in 0..self.obstacles.len() {
            self.prev_obstacle_pos[j] = self.obstacles[j].pos;
            self.obstacles[j].step(ts, &mut self.rngs.motion);
        }
        self.step_gust();
        let m = self.obstacles.len();
        let d = self.cfg.sensor.delay_steps;
        if d > 0 {
            let slot = ((self.k + 1) % (d + 1)) * m;
            for j in 0..m {
                self.disturbance.history[slot + j] = self.obstacles[j].pos;
            }
        }
        self.k += 1;
        let dropouts = self.cfg.sensor.dropouts_on();
        if self.cfg.sensor.tracks() {
            self.tracker.begin_step();
            self.sense_and_track(dropouts);
            return;
        }
        for j in 0..m {
            let z = self.measure(j);
            if dropouts && self.draw_dropout(j) {
                // Lost: the filter predicts only; the last delivered measurement stays.
                self.filters[j].predict();
                continue;
            }
            self.measurements[j] = z;
            self.filters[j].step(z);
        }
    }
}
