//! Sensing and estimation: what the swarm knows of the obstacles. Today one constant-velocity
//! Kalman filter per obstacle ([`kalman`]), updated by the world from the noisy, possibly
//! delayed or dropped measurements (SPEC §3); the controllers and the observations read its
//! estimates, never the true obstacle state.

pub mod kalman;
