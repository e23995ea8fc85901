//! Formation geometry (SPEC §1): G subgroups of M drones around nominal centres that move at
//! the cruise velocity v_c. Drone i = g·M + j sits in slot j of subgroup g (g = 0 is the front).
//!
//! The nominal geometry is a pure function of the swarm's configuration: the slot offsets
//! ([`SwarmConfig::slot_offsets`]: the paper's diamond for M = 4, a regular M-gon in general),
//! the initial centres c_g(0) ([`SwarmConfig::initial_centers`]) and the smallest slot
//! distance ([`SwarmConfig::min_slot_distance`]). A [`Formation`] holds them and moves the
//! centres: c_g(k) = c_g(0) + k·Ts·v_c.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::SwarmConfig;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Formation {
    /// Number of subgroups G.
    pub n_groups: usize,
    /// Drones per subgroup M.
    pub per_group: usize,
    /// Offset of each drone's slot from its subgroup centre, m.
    pub offsets: Vec<Vector3<f64>>,
    /// Initial centre of each subgroup, m.
    pub centers0: Vec<Vector3<f64>>,
    /// Subgroups per row (1: a single file, the paper).
    #[serde(default = "one")]
    pub columns: usize,
    /// Cruise velocity v_c, m/s.
    pub cruise: Vector3<f64>,
}

fn one() -> usize {
    1
}

impl Formation {
    /// The formation of `cfg` (its geometry is the configuration's: see the module docs).
    pub fn new(cfg: &SwarmConfig) -> Self {
        Self {
            n_groups: cfg.n_groups,
            per_group: cfg.drones_per_group,
            offsets: cfg.slot_offsets(),
            centers0: cfg.initial_centers(),
            columns: cfg.columns.max(1),
            cruise: Vector3::from(cfg.cruise_velocity_mps),
        }
    }

    /// N = G·M.
    #[inline]
    pub fn n_drones(&self) -> usize {
        self.offsets.len()
    }

    /// Subgroup of drone `i`.
    #[inline]
    pub fn group_of(&self, i: usize) -> usize {
        i / self.per_group
    }

    /// Nominal centre of subgroup `g` at time `t` (s).
    #[inline]
    pub fn center(&self, g: usize, t: f64) -> Vector3<f64> {
        self.centers0[g] + self.cruise * t
    }

    /// Nominal slot of drone `i` at time `t` (s).
    #[inline]
    pub fn slot(&self, i: usize, t: f64) -> Vector3<f64> {
        self.center(self.group_of(i), t) + self.offsets[i]
    }

    /// Number of rows of subgroups.
    pub fn rows(&self) -> usize {
        self.n_groups.div_ceil(self.columns.max(1))
    }

    /// Nominal centre of the front row at time `t` (s): the front subgroup's centre with one
    /// column, the middle of the front row with several (front_center_m + v_c·t).
    pub fn front_center(&self, t: f64) -> Vector3<f64> {
        let c = self.columns.max(1).min(self.n_groups);
        if c == 1 {
            return self.center(0, t);
        }
        let s: Vector3<f64> = self.centers0[..c].iter().sum();
        s / c as f64 + self.cruise * t
    }

    /// Mean of the subgroup centres at time `t` (the camera / state-frame origin).
    pub fn swarm_center(&self, t: f64) -> Vector3<f64> {
        let s: Vector3<f64> = self.centers0.iter().sum();
        s / self.n_groups as f64 + self.cruise * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_diamond_and_cruise() {
        let cfg = SwarmConfig::default();
        let f = Formation::new(&cfg);
        assert_eq!(f.n_drones(), 12);
        let a = 3.0;
        let expect = [[a, 0.0], [0.0, a], [-a, 0.0], [0.0, -a]];
        for (j, e) in expect.iter().enumerate() {
            assert_eq!(f.offsets[j], Vector3::new(e[0], e[1], 0.0));
            assert_eq!(f.offsets[8 + j], Vector3::new(e[0], e[1], 0.0));
        }
        assert_eq!(f.center(0, 0.0), Vector3::new(20.0, 0.0, 10.0));
        assert_eq!(f.center(1, 0.0), Vector3::new(10.0, 0.0, 10.0));
        assert_eq!(f.center(2, 0.0), Vector3::new(0.0, 0.0, 10.0));
        assert!((f.center(2, 16.0) - Vector3::new(240.0, 0.0, 10.0)).norm() < 1e-12);
        assert_eq!(f.group_of(5), 1);
        // Rear slot of one diamond to the front slot of the next: 10 − 2·3 = 4 m (< 3√2).
        assert!((cfg.min_slot_distance() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn grid_of_subgroups() {
        let cfg = SwarmConfig {
            n_groups: 7,
            columns: 3,
            column_spacing_m: 12.0,
            ..Default::default()
        };
        let f = Formation::new(&cfg);
        assert_eq!(f.rows(), 3);
        // Front row: left (+y), middle, right; then the next row, 10 m behind.
        assert_eq!(f.center(0, 0.0), Vector3::new(20.0, 12.0, 10.0));
        assert_eq!(f.center(1, 0.0), Vector3::new(20.0, 0.0, 10.0));
        assert_eq!(f.center(2, 0.0), Vector3::new(20.0, -12.0, 10.0));
        assert_eq!(f.center(4, 0.0), Vector3::new(10.0, 0.0, 10.0));
        assert_eq!(f.center(6, 0.0), Vector3::new(0.0, 12.0, 10.0));
        assert!((f.front_center(2.0) - Vector3::new(50.0, 0.0, 10.0)).norm() < 1e-12);
        let line = Formation::new(&SwarmConfig::default());
        assert_eq!(
            (line.rows(), line.front_center(1.0)),
            (3, line.center(0, 1.0))
        );
    }

    #[test]
    fn regular_polygon_for_other_sizes() {
        let cfg = SwarmConfig {
            n_groups: 2,
            drones_per_group: 6,
            ..Default::default()
        };
        let f = Formation::new(&cfg);
        for i in 0..6 {
            assert!((f.offsets[i].norm() - 3.0).abs() < 1e-12);
        }
        // Regular hexagon: neighbouring vertices are a apart.
        assert!(((f.offsets[0] - f.offsets[1]).norm() - 3.0).abs() < 1e-12);
        let one = Formation::new(&SwarmConfig {
            drones_per_group: 1,
            ..Default::default()
        });
        assert_eq!(one.offsets[0], Vector3::zeros());
    }
}
