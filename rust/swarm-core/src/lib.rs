//! # swarm-core
//!
//! The pure-Rust core of swarm-env: a swarm of UAVs (double integrators, eq. 2–6 of
//! Sineglazov & Taranov, or rigid-body quadrotors with motors and a flight controller) flying
//! in formation through moving obstacles that are sensed with
//! noise and tracked by constant-velocity Kalman filters.
//!
//! The modules follow the pipeline, one stage each (the seam follows PettingZoo MPE / VMAS):
//! - [`world`]: physics — formation, drone dynamics (point mass, quadrotor), obstacles,
//!   collisions, the spatial grid;
//! - [`sensing`]: estimation — the obstacle measurements' Kalman filters;
//! - [`control`]: the controllers — MPC, PSO, repulsion, the PSO-MPC expert, the safety shield;
//! - [`env`](mod@env): the environment — observations, rewards, terminations, metrics, the batch;
//! - [`config`]: the scenario as data, read by every stage; [`render`]: frames of an episode.
//!
//! [`rng`] and [`error`] serve them all. Frames: x forward, y left, z up; SI units.

pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod render;
pub mod rng;
pub mod sensing;
pub mod world;

pub use config::ScenarioConfig;
pub use env::SwarmEnv;
pub use error::{ConfigError, EnvError};
