//! Formation geometry (SPEC §1): G subgroups of M drones around nominal centres that move at
//! the cruise velocity v_c. Drone i = g·M + j sits in slot j of subgroup g (g = 0 is the front).
//!
//! Slot offsets: M = 4 gives the paper's diamond (+a,0,0), (0,+a,0), (−a,0,0), (0,−a,0); in
//! general a regular M-gon of circumradius a in the horizontal plane, first vertex on +x
//! (M = 1: the centre itself). Centres: c_g(0) = front_center − g·group_spacing·x̂,
//! c_g(k) = c_g(0) + k·Ts·v_c.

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
    pub fn new(cfg: &SwarmConfig) -> Self {
        let (g_n, m) = (cfg.n_groups, cfg.drones_per_group);
        let a = cfg.slot_spacing_m;
        let base: Vec<Vector3<f64>> = (0..m)
            .map(|j| {
                if m == 1 {
                    return Vector3::zeros();
                }
                let th = 2.0 * std::f64::consts::PI * j as f64 / m as f64;
                // Exact zeros for the diamond's axis-aligned vertices.
                let (s, c) = th.sin_cos();
                let snap = |x: f64| if x.abs() < 1e-12 { 0.0 } else { x };
                Vector3::new(snap(a * c), snap(a * s), 0.0)
            })
            .collect();
        let front = Vector3::from(cfg.front_center_m);
        Self {
            n_groups: g_n,
            per_group: m,
            offsets: (0..g_n).flat_map(|_| base.iter().copied()).collect(),
            centers0: (0..g_n)
                .map(|g| {
                    let c = cfg.columns.max(1);
                    if c == 1 {
                        return front - Vector3::new(g as f64 * cfg.group_spacing_m, 0.0, 0.0);
                    }
                    // Row r = g / C behind the front, column g mod C from the left (+y).
                    let (r, col) = (g / c, g % c);
                    let y = (0.5 * (c - 1) as f64 - col as f64) * cfg.column_spacing_m;
                    front + Vector3::new(-(r as f64) * cfg.group_spacing_m, y, 0.0)
                })
                .collect(),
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

    /// Smallest distance between two slots (an "impossible formation" has it ≤ collision distance).
    pub fn min_slot_distance(&self) -> f64 {
        let n = self.n_drones();
        let mut best = f64::INFINITY;
        for i in 0..n {
            for j in (i + 1)..n {
                best = best.min((self.slot(i, 0.0) - self.slot(j, 0.0)).norm());
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_diamond_and_cruise() {
        let f = Formation::new(&SwarmConfig::default());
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
        assert!((f.min_slot_distance() - 4.0).abs() < 1e-12);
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
