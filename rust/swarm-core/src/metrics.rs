//! Per-episode metrics that need no controller (SPEC §5). Accumulated step by step in O(1)
//! memory per step; the expert adds its own (PSO runs, timing) on top.

use serde::{Deserialize, Serialize};

/// The figures of one episode. Distances in m, times in s.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct EpisodeMetrics {
    /// Steps simulated.
    pub steps: usize,
    /// Min over steps, live drones and obstacles of the 3-D distance to the true obstacle
    /// position, sampled at the control steps (∞ → reported as `null` when no obstacle).
    pub min_obstacle_distance_m: f64,
    /// The same, as the exact closest approach between steps.
    pub min_obstacle_distance_continuous_m: f64,
    /// Min over steps of the distance between two live drones (sampled).
    pub min_interdrone_distance_m: f64,
    /// Drones that touched an obstacle (continuous distance < r).
    pub obstacle_collisions: usize,
    /// Drones that touched another drone (continuous distance < drone_collision_distance_m).
    pub drone_collisions: usize,
    /// Drones that left bounds (too far from their slot, or below min altitude).
    pub out_of_bounds: usize,
    /// obstacle_collisions + drone_collisions.
    pub collisions: usize,
    /// RMS over steps and live drones of the distance to the nominal slot.
    pub formation_rms_m: f64,
    /// RMS over the live drones at the last step.
    pub final_formation_rms_m: f64,
    /// Max over steps and live drones of |z − z_slot|.
    pub max_altitude_excursion_m: f64,
    /// RMS error of the filters' horizon-end predictions against the truth N_h steps later.
    pub kf_prediction_rmse_m: f64,
    /// Drones alive at the end.
    pub survivors: usize,
}

/// Running sums behind [`EpisodeMetrics`].
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct MetricsAccumulator {
    pub m: EpisodeMetrics,
    form_sq: f64,
    form_n: usize,
    kf_sq: f64,
    kf_n: usize,
}

impl MetricsAccumulator {
    pub fn new() -> Self {
        Self {
            m: EpisodeMetrics {
                min_obstacle_distance_m: f64::INFINITY,
                min_obstacle_distance_continuous_m: f64::INFINITY,
                min_interdrone_distance_m: f64::INFINITY,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    #[inline]
    pub fn obstacle_distance(&mut self, sampled: f64, continuous: f64) {
        self.m.min_obstacle_distance_m = self.m.min_obstacle_distance_m.min(sampled);
        self.m.min_obstacle_distance_continuous_m = self.m.min_obstacle_distance_continuous_m.min(continuous);
    }

    #[inline]
    pub fn interdrone_distance(&mut self, d: f64) {
        self.m.min_interdrone_distance_m = self.m.min_interdrone_distance_m.min(d);
    }

    #[inline]
    pub fn formation_error(&mut self, err: f64, dz: f64) {
        self.form_sq += err * err;
        self.form_n += 1;
        self.m.max_altitude_excursion_m = self.m.max_altitude_excursion_m.max(dz.abs());
    }

    #[inline]
    pub fn prediction_error(&mut self, err: f64) {
        self.kf_sq += err * err;
        self.kf_n += 1;
    }

    /// The figures so far.
    pub fn snapshot(&self) -> EpisodeMetrics {
        let mut m = self.m.clone();
        m.collisions = m.obstacle_collisions + m.drone_collisions;
        m.formation_rms_m = rms(self.form_sq, self.form_n);
        m.kf_prediction_rmse_m = rms(self.kf_sq, self.kf_n);
        m
    }
}

fn rms(s: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}
