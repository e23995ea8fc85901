//! Control: what the drones are told to do. The hybrid PSO-MPC expert ([`expert`], SPEC §4)
//! built from its parts — the per-drone MPC ([`mpc`]), the particle swarm optimiser that
//! shifts the subgroups ([`pso`]) and the local repulsion terms ([`repulsion`]) — and the
//! safety shield around any policy ([`shield`]). Controllers act on an env (`crate::env`):
//! they read its world and filter estimates and write normalised actions.

pub mod expert;
pub mod mpc;
pub mod pso;
pub mod repulsion;
pub mod shield;
