//! Sensing and estimation: what the swarm knows of the obstacles (SPEC §3). With `position`
//! sensing, one constant-velocity Kalman filter per obstacle ([`kalman`]) takes its noisy,
//! possibly delayed or dropped, labelled measurements. With `range_bearing` sensing every
//! drone scans its field of view ([`sensor`]) and the multi-target [`tracker`] fuses the
//! unlabelled scans into tracks ([`assign`]: the association's optimal assignment). The
//! controllers and the observations read the estimates, never the true obstacle state;
//! [`gospa`] scores the tracks against the truth.

pub mod assign;
pub mod gospa;
pub mod kalman;
pub mod sensor;
pub mod tracker;
