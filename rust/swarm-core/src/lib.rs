//! # swarm-core
//!
//! The pure-Rust core of swarm-env: a swarm of UAVs (double integrators, eq. 2–6 of
//! Sineglazov & Taranov) flying in formation through moving obstacles that are sensed with
//! noise and tracked by constant-velocity Kalman filters.
//!
//! The seam follows PettingZoo MPE / VMAS: [`world`] knows physics and estimation,
//! [`config`] is the scenario as data, and [`env`] turns a world into observations, rewards
//! and terminations. Frames: x forward, y left, z up; SI units.

pub mod batch;
pub mod collision;
pub mod config;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod expert;
pub mod expert_bench;
pub mod formation;
pub mod kalman;
pub mod metrics;
pub mod mpc;
pub mod mpc_fast;
pub mod observation;
pub mod obstacles;
pub mod pso;
pub mod render;
pub mod repulsion;
pub mod rng;
pub mod shield;
pub mod spatial;
pub mod world;

pub use config::ScenarioConfig;
pub use env::SwarmEnv;
pub use error::{ConfigError, EnvError};
