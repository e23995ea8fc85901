//! A batch of E independent worlds stepped in one call, with auto-reset inside Rust — the
//! engine behind the trainer-facing vector envs (SPEC §6).
//!
//! Rows are drones: row r = e·N + i is drone i of world e. Each world keeps its outputs in
//! buffers allocated once (observations N × D f32, rewards f32, terminated / truncated
//! flags, and, when its episode ended in the step, the final observations and figures
//! before the auto-reset); `write_*` gathers them into caller buffers.
//!
//! Episode end, by [`EndRule`]:
//!
//! * [`EndRule::FirstCrash`] (the default; the SB3 and RLlib vector envs): when any drone of
//!   a world crashes, the episode ends for **every** row of that world — the crashed rows are
//!   `terminated`, the others `truncated` (their own state is not terminal: a learner should
//!   bootstrap them) — so no row ever feeds a learner a transition of a drone that is gone.
//! * [`EndRule::AllDone`] (the native TorchRL env; the ParallelEnv's rule): a crashed drone is
//!   `terminated` in its crash step and then stays out of the world — zero observation, zero
//!   reward, its actions ignored — while the others fly on; the episode ends when every drone
//!   has crashed or at the time limit. A learner masks the gone drones' rows.
//!
//! At the time limit every live row is `truncated`. A world that ended is reset with the next
//! seed of its own sequence (Gymnasium's `reset()` without a seed), so world e of a batch
//! seeded with s_e produces exactly the episodes of a single env seeded with s_e that is reset
//! whenever its episode ends by the rule.

use rayon::prelude::*;

use crate::config::ScenarioConfig;
use crate::env::metrics::EpisodeMetrics;
use crate::env::{Cause, Status, SwarmEnv};
use crate::error::{ConfigError, EnvError};

/// When a world's episode ends (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EndRule {
    /// At the first crash of any drone, or at the time limit.
    #[default]
    FirstCrash,
    /// When every drone has crashed, or at the time limit; crashed drones sit out until then.
    AllDone,
}

/// Figures of a finished episode of one world.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeEnd {
    /// Sum over the episode of the mean reward over the world's drones.
    pub mean_return: f64,
    pub length: usize,
    /// Drones lost (obstacle or drone contact, out of bounds).
    pub crashed: usize,
    /// Drones in obstacle or drone–drone contacts.
    pub collisions: usize,
}

/// One world and its output buffers (its current observations are the env's own).
struct Slot {
    env: SwarmEnv,
    /// The observations of the step that ended the last episode (swapped out of the env
    /// before its reset: no copy).
    final_obs: Vec<f32>,
    /// Global state (S) at the end of the episode that ended in the last step.
    final_state: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    ended: bool,
    end: EpisodeEnd,
    /// Metrics and per-drone causes of the last step of the episode that ended.
    final_metrics: EpisodeMetrics,
    final_causes: Vec<Cause>,
    ret: f64,
}

impl Slot {
    fn new(env: SwarmEnv) -> Self {
        let (n, d) = (env.n_drones(), env.obs_dim());
        Self {
            final_obs: vec![0.0; n * d],
            final_state: vec![0.0; env.state_dim()],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            ended: false,
            end: EpisodeEnd::default(),
            final_metrics: EpisodeMetrics::default(),
            final_causes: vec![Cause::None; n],
            ret: 0.0,
            env,
        }
    }

    fn reset(&mut self, seed: Option<u64>) {
        self.env.reset(seed);
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.ended = false;
        self.ret = 0.0;
    }

    /// Steps the world (actions validated by the caller) and auto-resets it on episode end.
    fn step(&mut self, actions: &[f32], rule: EndRule) {
        let env = &mut self.env;
        let _ = env.step(actions); // running (auto-reset) and validated: cannot fail
        let n = self.rewards.len();
        let mut crashed = false;
        for i in 0..n {
            self.rewards[i] = env.rewards()[i] as f32;
            self.terminated[i] = env.terminated()[i];
            self.truncated[i] = env.truncated()[i];
            crashed |= self.terminated[i];
        }
        self.ret += env.rewards().iter().sum::<f64>() / n as f64;
        self.ended = (crashed && rule == EndRule::FirstCrash) || env.status() == Status::Done;
        if self.ended {
            if crashed && rule == EndRule::FirstCrash {
                for i in 0..n {
                    self.truncated[i] = !self.terminated[i];
                }
            }
            env.swap_observations(&mut self.final_obs);
            env.write_state(&mut self.final_state);
            let m = env.metrics();
            self.end = EpisodeEnd {
                mean_return: self.ret,
                length: m.steps,
                crashed: m.obstacle_collisions + m.drone_collisions + m.out_of_bounds,
                collisions: m.collisions,
            };
            self.final_metrics = m;
            self.final_causes.copy_from_slice(env.causes());
            self.ret = 0.0;
            env.reset(None);
        }
    }
}

/// Largest number of observation values (worlds × N × D) in one batch: 2²⁶ f32 = 256 MiB.
pub const MAX_BATCH_OBS_VALUES: usize = 1 << 26;

pub struct BatchEnv {
    slots: Vec<Slot>,
    n: usize,
    obs_dim: usize,
    parallel: bool,
    rule: EndRule,
}

impl BatchEnv {
    /// `seeds.len()` worlds of `cfg`; world e is seeded with `seeds[e]` and reset.
    pub fn new(cfg: &ScenarioConfig, seeds: &[u64]) -> Result<Self, ConfigError> {
        if seeds.is_empty() {
            return Err(ConfigError::new("num_worlds", "must be ≥ 1".into()));
        }
        cfg.validate()?;
        // Each world holds two N × D observation buffers; the caller's gathered arrays hold
        // the same again: bound the total so a large batch is an error, not an abort.
        let d = cfg.obs_dim();
        let values = seeds
            .len()
            .checked_mul(cfg.n_drones())
            .and_then(|r| r.checked_mul(d));
        if values.is_none_or(|v| v > MAX_BATCH_OBS_VALUES) {
            return Err(ConfigError::new(
                "num_worlds",
                format!(
                    "{} worlds × {} drones × {d} features exceed the supported maximum of \
                     {MAX_BATCH_OBS_VALUES} observation values in one batch",
                    seeds.len(),
                    cfg.n_drones()
                ),
            ));
        }
        let slots = seeds
            .iter()
            .map(|&s| {
                let mut e = SwarmEnv::new(cfg.clone(), s)?;
                e.reset(Some(s));
                Ok(Slot::new(e))
            })
            .collect::<Result<Vec<_>, ConfigError>>()?;
        let (n, obs_dim) = (slots[0].env.n_drones(), slots[0].env.obs_dim());
        // On the 2-vCPU machines measured here rayon only pays from ~64 worlds of 12 drones
        // on: parallel from 2 worlds once the batch holds ≥ 768 drones (a 1,200-drone world
        // is ~1 ms of work per step, far above rayon's overhead).
        let rows = seeds.len() * cfg.n_drones();
        Ok(Self {
            parallel: seeds.len() >= 2 && rows >= 768,
            rule: EndRule::default(),
            slots,
            n,
            obs_dim,
        })
    }

    pub fn num_worlds(&self) -> usize {
        self.slots.len()
    }
    pub fn n_drones(&self) -> usize {
        self.n
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Rows = worlds × drones.
    pub fn rows(&self) -> usize {
        self.slots.len() * self.n
    }
    /// Runs the worlds on rayon's pool when true (the default for ≥ 64 worlds).
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
    }
    /// Sets when episodes end (takes effect from the next step).
    pub fn set_end_rule(&mut self, rule: EndRule) {
        self.rule = rule;
    }
    pub fn end_rule(&self) -> EndRule {
        self.rule
    }
    pub fn world(&self, e: usize) -> &SwarmEnv {
        &self.slots[e].env
    }
    /// The worlds' envs in order, mutably, for a controller acting on every world (the
    /// expert records its figures into an env's report and draws from its random stream:
    /// `control::expert::BatchExpert`). Step and reset the worlds through the batch.
    pub fn worlds_mut(&mut self) -> impl ExactSizeIterator<Item = &mut SwarmEnv> {
        self.slots.iter_mut().map(|s| &mut s.env)
    }
    /// [`BatchEnv::worlds_mut`] as a parallel iterator (rayon).
    pub fn par_worlds_mut(&mut self) -> impl IndexedParallelIterator<Item = &mut SwarmEnv> {
        self.slots.par_iter_mut().map(|s| &mut s.env)
    }

    /// Resets every world: `Some(seeds)` reseeds world e with `seeds[e]`, `None` continues
    /// each world's seed sequence.
    pub fn reset(&mut self, seeds: Option<&[u64]>) -> Result<(), ConfigError> {
        if let Some(s) = seeds {
            if s.len() != self.slots.len() {
                return Err(ConfigError::new(
                    "seeds",
                    format!("expected {} seeds, got {}", self.slots.len(), s.len()),
                ));
            }
        }
        for (e, slot) in self.slots.iter_mut().enumerate() {
            slot.reset(seeds.map(|s| s[e]));
        }
        Ok(())
    }

    /// Resets the listed worlds, each with the next seed of its own sequence (as an episode
    /// end does); the others are untouched. An index out of range changes nothing.
    pub fn reset_worlds(&mut self, worlds: &[usize]) -> Result<(), ConfigError> {
        if let Some(&e) = worlds.iter().find(|&&e| e >= self.slots.len()) {
            return Err(ConfigError::new(
                "worlds",
                format!("world index {e} out of range (0..{})", self.slots.len()),
            ));
        }
        for &e in worlds {
            self.slots[e].reset(None);
        }
        Ok(())
    }

    /// A, the length of one drone's action.
    pub fn action_dim(&self) -> usize {
        self.slots[0].env.action_dim()
    }

    /// Steps every world with `actions` (rows × A normalised, row-major; see
    /// [`SwarmEnv::step`]), auto-resetting the worlds whose episode ended. Everything is
    /// validated before any world moves, so a bad action changes nothing.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        let a_dim = self.action_dim();
        let n3 = a_dim * self.n;
        if actions.len() != n3 * self.slots.len() {
            return Err(EnvError::ActionShape {
                expected: n3 * self.slots.len(),
                per_drone: a_dim,
                got: actions.len(),
            });
        }
        if let Some(k) = actions.iter().position(|v| !v.is_finite()) {
            return Err(EnvError::NonFiniteAction {
                drone: k / a_dim,
                value: actions[k],
            });
        }
        let rule = self.rule;
        if self.parallel {
            self.slots
                .par_iter_mut()
                .zip(actions.par_chunks(n3))
                .for_each(|(s, a)| s.step(a, rule));
        } else {
            self.slots
                .iter_mut()
                .zip(actions.chunks(n3))
                .for_each(|(s, a)| s.step(a, rule));
        }
        Ok(())
    }

    /// Gathers every row's observation into `out` (rows × D).
    pub fn write_observations(&self, out: &mut [f32]) {
        let w = self.n * self.obs_dim;
        for (s, o) in self.slots.iter().zip(out.chunks_mut(w)) {
            o.copy_from_slice(s.env.observations());
        }
    }
    /// As [`BatchEnv::write_observations`], but a world whose episode ended in the last step
    /// writes that episode's final observations (the step's outcome) instead of its reset ones.
    pub fn write_step_observations(&self, out: &mut [f32]) {
        let w = self.n * self.obs_dim;
        for (s, o) in self.slots.iter().zip(out.chunks_mut(w)) {
            o.copy_from_slice(if s.ended {
                &s.final_obs
            } else {
                s.env.observations()
            });
        }
    }
    /// As [`BatchEnv::write_states`], with the final state for a world that ended in the last step.
    pub fn write_step_states(&self, out: &mut [f32]) {
        let d = self.state_dim();
        for (slot, o) in self.slots.iter().zip(out.chunks_mut(d)) {
            if slot.ended {
                o.copy_from_slice(&slot.final_state);
            } else {
                slot.env.write_state(o);
            }
        }
    }
    /// Length S of one world's global state (see [`SwarmEnv::write_state`]).
    pub fn state_dim(&self) -> usize {
        self.slots[0].env.state_dim()
    }

    /// Gathers every world's global state into `out` (worlds × S) — the centralised critic's
    /// input.
    pub fn write_states(&self, out: &mut [f32]) {
        let s = self.state_dim();
        for (slot, o) in self.slots.iter().zip(out.chunks_mut(s)) {
            slot.env.write_state(o);
        }
    }

    /// Gathers rewards, terminated and truncated flags of every row.
    pub fn write_step(&self, rewards: &mut [f32], terminated: &mut [bool], truncated: &mut [bool]) {
        let n = self.n;
        for (e, s) in self.slots.iter().enumerate() {
            rewards[e * n..(e + 1) * n].copy_from_slice(&s.rewards);
            terminated[e * n..(e + 1) * n].copy_from_slice(&s.terminated);
            truncated[e * n..(e + 1) * n].copy_from_slice(&s.truncated);
        }
    }
    /// Did world e's episode end in the last step (it has been reset since)?
    pub fn ended(&self, e: usize) -> bool {
        self.slots[e].ended
    }
    /// World e's final observations (N × D) and figures of the episode that ended.
    pub fn final_observations(&self, e: usize) -> &[f32] {
        &self.slots[e].final_obs
    }
    /// World e's global state (S) at the end of the episode that ended in the last step.
    pub fn final_state(&self, e: usize) -> &[f32] {
        &self.slots[e].final_state
    }
    pub fn episode_end(&self, e: usize) -> EpisodeEnd {
        self.slots[e].end
    }
    /// World e's metrics at the end of the episode that ended (as `SwarmEnv::metrics`).
    pub fn final_metrics(&self, e: usize) -> &EpisodeMetrics {
        &self.slots[e].final_metrics
    }
    /// Why each drone of world e left in the last step of the episode that ended.
    pub fn final_causes(&self, e: usize) -> &[Cause] {
        &self.slots[e].final_causes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_equals_singles_with_end_on_crash() {
        let cfg = ScenarioConfig::random();
        let seeds = [3u64, 11, 12];
        let mut b = BatchEnv::new(&cfg, &seeds).unwrap();
        let mut singles: Vec<SwarmEnv> = seeds
            .iter()
            .map(|&s| {
                let mut e = SwarmEnv::new(cfg.clone(), s).unwrap();
                e.reset(Some(s));
                e
            })
            .collect();
        let rows = b.rows();
        let d = b.obs_dim();
        let mut obs = vec![0.0; rows * d];
        let (mut rew, mut term, mut trunc) =
            (vec![0.0; rows], vec![false; rows], vec![false; rows]);
        let mut ends = 0;
        for k in 0..400 {
            let a: Vec<f32> = (0..3 * rows)
                .map(|j| (((k * 31 + j * 7) % 23) as f32 / 11.0) - 1.0)
                .collect();
            b.step(&a).unwrap();
            b.write_observations(&mut obs);
            b.write_step(&mut rew, &mut term, &mut trunc);
            for (e, s) in singles.iter_mut().enumerate() {
                s.step(&a[e * 36..(e + 1) * 36]).unwrap();
                let crashed = s.terminated().iter().any(|&t| t);
                let done = crashed || s.status() == Status::Done;
                assert_eq!(done, b.ended(e));
                for i in 0..12 {
                    assert_eq!(rew[e * 12 + i], s.rewards()[i] as f32);
                    assert_eq!(term[e * 12 + i], s.terminated()[i]);
                    if done {
                        assert!(
                            term[e * 12 + i] ^ trunc[e * 12 + i],
                            "every row of an ended world is done"
                        );
                    }
                }
                if done {
                    assert_eq!(b.final_observations(e), s.observations());
                    ends += 1;
                    s.reset(None);
                }
                assert_eq!(&obs[e * 12 * d..(e + 1) * 12 * d], s.observations());
            }
        }
        assert!(
            ends >= 3,
            "episodes must end (and auto-reset) in the test: {ends}"
        );
    }

    #[test]
    fn all_done_rule_equals_singles_that_fly_on_after_a_crash() {
        let cfg = ScenarioConfig::random();
        let seeds = [3u64, 11, 12];
        let mut b = BatchEnv::new(&cfg, &seeds).unwrap();
        b.set_end_rule(EndRule::AllDone);
        let mut singles: Vec<SwarmEnv> = seeds
            .iter()
            .map(|&s| {
                let mut e = SwarmEnv::new(cfg.clone(), s).unwrap();
                e.reset(Some(s));
                e
            })
            .collect();
        let rows = b.rows();
        let d = b.obs_dim();
        let (mut obs, mut step_obs) = (vec![0.0; rows * d], vec![0.0; rows * d]);
        let (mut rew, mut term, mut trunc) =
            (vec![0.0; rows], vec![false; rows], vec![false; rows]);
        let (mut ends, mut flew_on) = (0, 0);
        for k in 0..400 {
            let a: Vec<f32> = (0..3 * rows)
                .map(|j| (((k * 31 + j * 7) % 23) as f32 / 11.0) - 1.0)
                .collect();
            b.step(&a).unwrap();
            b.write_observations(&mut obs);
            b.write_step_observations(&mut step_obs);
            b.write_step(&mut rew, &mut term, &mut trunc);
            for (e, s) in singles.iter_mut().enumerate() {
                s.step(&a[e * 36..(e + 1) * 36]).unwrap();
                let done = s.status() == Status::Done;
                assert_eq!(done, b.ended(e));
                let gone = s.alive().iter().filter(|&&a| !a).count();
                if !done && gone > 0 {
                    flew_on += 1;
                }
                for i in 0..12 {
                    assert_eq!(rew[e * 12 + i], s.rewards()[i] as f32);
                    assert_eq!(term[e * 12 + i], s.terminated()[i]);
                    assert_eq!(trunc[e * 12 + i], s.truncated()[i]);
                }
                assert_eq!(&step_obs[e * 12 * d..(e + 1) * 12 * d], s.observations());
                if done {
                    assert_eq!(b.final_observations(e), s.observations());
                    ends += 1;
                    s.reset(None);
                }
                assert_eq!(&obs[e * 12 * d..(e + 1) * 12 * d], s.observations());
            }
        }
        assert!(ends >= 3, "episodes must end (and auto-reset): {ends}");
        assert!(flew_on > 0, "some world must fly on after a crash");
        // A reset of chosen worlds continues their sequences and leaves the others alone.
        let before: Vec<f32> = b.world(1).observations().to_vec();
        b.reset_worlds(&[0, 2]).unwrap();
        assert_eq!(b.world(1).observations(), &before[..]);
        singles[0].reset(None);
        assert_eq!(b.world(0).observations(), singles[0].observations());
        assert!(b.reset_worlds(&[3]).is_err());
    }

    #[test]
    fn bad_actions_change_nothing() {
        let mut b = BatchEnv::new(&ScenarioConfig::paper(), &[1, 2]).unwrap();
        let mut before = vec![0.0; b.rows() * b.obs_dim()];
        b.write_observations(&mut before);
        let mut a = vec![0.0f32; 3 * b.rows()];
        a[40] = f32::NAN;
        assert!(b.step(&a).is_err());
        assert!(b.step(&a[..10]).is_err());
        let mut after = vec![0.0; before.len()];
        b.write_observations(&mut after);
        assert_eq!(before, after);
        assert_eq!(b.world(0).world.k, 0);
    }
}
