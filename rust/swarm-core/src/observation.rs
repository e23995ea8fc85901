//! Per-agent observations and the global state (SPEC §6), written into caller buffers.
//!
//! Every feature is `clip(value / scale, −1, 1)` as `f32`, so the spaces are `Box(−1, 1)`.
//! Relative quantities are in the world frame (x forward, y left, z up).
//!
//! Agent observation (D = 7 + G + 7·K + 10·O; K = `k_neighbors`, O = `max_obstacles`):
//!
//! | index            | meaning                                              | units | scale |
//! |------------------|------------------------------------------------------|-------|-------|
//! | 0..3             | own position − own nominal slot                      | m     | 10    |
//! | 3..6             | own velocity − cruise velocity v_c                   | m/s   | 10    |
//! | 6                | episode progress k / episode_steps                   | –     | 1     |
//! | 7..7+G           | subgroup one-hot (front first)                       | –     | 1     |
//! | per neighbour n  | rel. position (3), rel. velocity (3), present (1)    | m, m/s| 20, 10|
//! | per obstacle o   | est. rel. position (3), est. velocity (3),           | m, m/s| R, 20 |
//! |                  | predicted rel. position at the horizon end (3),      | m     | R     |
//! |                  | visible (1)                                          | –     | 1     |
//!
//! With `conflict_features` (off by default; the layout above is then unchanged) every
//! obstacle slot has 4 more entries after `visible`: the time to closest approach t* of the
//! drone (at its current velocity) and the obstacle estimate (at its estimated velocity),
//! clamped to [0, 5 s] (scale 5 s), and the estimate's position relative to the drone at t*
//! (3, the predicted miss vector, scale 10 m) — so D = 7 + G + 7·K + 14·O.
//!
//! Neighbours are the K nearest live drones (ties by index), absent slots are zero with
//! present = 0. Obstacle slots follow the scenario's obstacle order; an obstacle is visible
//! when its estimated horizontal distance is below R = `obstacle_range_m`; invisible and
//! absent slots are all zero. Estimates are the Kalman filter's, never the true state.
//!
//! Global state (S = 7·N + 13·O + 1), origin at the swarm's nominal centre:
//! per drone: position (3, scale 100 m), velocity − v_c (3, 20 m/s), alive (1);
//! per obstacle slot: true position (3, 100 m), true velocity (3, 20 m/s), estimated position
//! (3, 100 m), estimated velocity (3, 20 m/s), present (1); then episode progress (1).

use nalgebra::Vector3;

use crate::world::World;

pub const OWN_POS_SCALE: f64 = 10.0;
pub const OWN_VEL_SCALE: f64 = 10.0;
pub const NEIGHBOR_POS_SCALE: f64 = 20.0;
pub const NEIGHBOR_VEL_SCALE: f64 = 10.0;
pub const OBSTACLE_VEL_SCALE: f64 = 20.0;
pub const STATE_POS_SCALE: f64 = 100.0;
pub const STATE_VEL_SCALE: f64 = 20.0;
/// Look-ahead cap and scale of the time to closest approach, s.
pub const CONFLICT_TIME_CAP_S: f64 = 5.0;
/// Scale of the predicted miss vector, m.
pub const CONFLICT_MISS_SCALE: f64 = 10.0;

/// Entries per obstacle slot.
pub fn per_obstacle(conflict_features: bool) -> usize {
    if conflict_features {
        14
    } else {
        10
    }
}

/// Length of one agent's observation.
pub fn obs_dim(n_groups: usize, k: usize, max_obstacles: usize, conflict_features: bool) -> usize {
    7 + n_groups + 7 * k + per_obstacle(conflict_features) * max_obstacles
}

/// Time to closest approach (clamped to [0, cap]) and the relative position then, for a
/// relative position `rel` and relative velocity `w` (constant-velocity motion of both).
pub fn closest_approach(rel: Vector3<f64>, w: Vector3<f64>, cap: f64) -> (f64, Vector3<f64>) {
    let w2 = w.norm_squared();
    let t = if w2 > 1e-12 {
        (-rel.dot(&w) / w2).clamp(0.0, cap)
    } else {
        0.0
    };
    (t, rel + t * w)
}

/// Length of the global state.
pub fn state_dim(n_drones: usize, max_obstacles: usize) -> usize {
    7 * n_drones + 13 * max_obstacles + 1
}

#[inline]
fn put(out: &mut [f32], at: &mut usize, v: f64, scale: f64) {
    out[*at] = (v / scale).clamp(-1.0, 1.0) as f32;
    *at += 1;
}

#[inline]
fn put3(out: &mut [f32], at: &mut usize, v: Vector3<f64>, scale: f64) {
    for c in 0..3 {
        put(out, at, v[c], scale);
    }
}

/// Writes drone `i`'s observation into `out` (length `obs_dim`), finding the neighbours by
/// comparing every pair (the reference). `scratch` holds at least N entries (reused for the
/// neighbour search: no allocation).
pub fn write_agent_obs(
    w: &World,
    i: usize,
    progress: f64,
    scratch: &mut [(f64, usize)],
    out: &mut [f32],
) {
    let k = crate::spatial::knn_all_pairs(
        &w.pos,
        w.pos[i],
        i,
        w.cfg.observation.k_neighbors,
        |j| w.alive[j],
        scratch,
    );
    write_agent_obs_with(w, i, progress, &scratch[..k], out);
}

/// Writes drone `i`'s observation into `out` given its neighbours: the K nearest live
/// drones ≠ i as (squared distance, index), ascending by distance, ties by index.
pub fn write_agent_obs_with(
    w: &World,
    i: usize,
    progress: f64,
    neighbors: &[(f64, usize)],
    out: &mut [f32],
) {
    let cfg = &w.cfg;
    let oc = &cfg.observation;
    out.fill(0.0);
    let mut at = 0;
    let p = w.pos[i];
    let v = w.vel[i];
    put3(out, &mut at, p - w.slot(i), OWN_POS_SCALE);
    put3(out, &mut at, v - w.formation.cruise, OWN_VEL_SCALE);
    put(out, &mut at, progress, 1.0);
    out[at + w.formation.group_of(i)] = 1.0;
    at += w.formation.n_groups;

    for (a, &(_, j)) in neighbors.iter().enumerate().take(oc.k_neighbors) {
        let base = at + 7 * a;
        let mut q = base;
        put3(out, &mut q, w.pos[j] - p, NEIGHBOR_POS_SCALE);
        put3(out, &mut q, w.vel[j] - v, NEIGHBOR_VEL_SCALE);
        out[q] = 1.0;
    }
    at += 7 * oc.k_neighbors;

    let range = oc.obstacle_range_m;
    let per = per_obstacle(oc.conflict_features);
    for (o, f) in w.filters.iter().enumerate().take(oc.max_obstacles) {
        let est = f.position();
        let rel = est - p;
        if rel.xy().norm() >= range {
            continue;
        }
        let mut q = at + per * o;
        put3(out, &mut q, rel, range);
        put3(out, &mut q, f.velocity(), OBSTACLE_VEL_SCALE);
        put3(out, &mut q, f.predict_position(cfg.horizon) - p, range);
        out[q] = 1.0;
        q += 1;
        if oc.conflict_features {
            let (t, miss) = closest_approach(rel, f.velocity() - v, CONFLICT_TIME_CAP_S);
            put(out, &mut q, t, CONFLICT_TIME_CAP_S);
            put3(out, &mut q, miss, CONFLICT_MISS_SCALE);
        }
    }
}

/// Writes the global state into `out` (length `state_dim`).
pub fn write_state(w: &World, progress: f64, out: &mut [f32]) {
    out.fill(0.0);
    let c = w.formation.swarm_center(w.time());
    let vc = w.formation.cruise;
    let mut at = 0;
    for i in 0..w.n_drones() {
        put3(out, &mut at, w.pos[i] - c, STATE_POS_SCALE);
        put3(out, &mut at, w.vel[i] - vc, STATE_VEL_SCALE);
        put(out, &mut at, if w.alive[i] { 1.0 } else { 0.0 }, 1.0);
    }
    for o in 0..w.cfg.observation.max_obstacles {
        if let (Some(ob), Some(f)) = (w.obstacles.get(o), w.filters.get(o)) {
            put3(out, &mut at, ob.pos - c, STATE_POS_SCALE);
            put3(out, &mut at, ob.vel, STATE_VEL_SCALE);
            put3(out, &mut at, f.position() - c, STATE_POS_SCALE);
            put3(out, &mut at, f.velocity(), STATE_VEL_SCALE);
            put(out, &mut at, 1.0, 1.0);
        } else {
            at += 13;
        }
    }
    put(out, &mut at, progress, 1.0);
}

#[cfg(test)]
mod conflict_tests {
    use super::*;

    #[test]
    fn closest_approach_of_a_crossing() {
        // Obstacle 10 m ahead and 4 m to the left, closing at 5 m/s along x: closest at t = 2 s,
        // 4 m to the left.
        let (t, miss) = closest_approach(
            Vector3::new(10.0, 4.0, 0.0),
            Vector3::new(-5.0, 0.0, 0.0),
            5.0,
        );
        assert!((t - 2.0).abs() < 1e-12 && (miss - Vector3::new(0.0, 4.0, 0.0)).norm() < 1e-12);
        // Receding: closest now. Too far ahead: capped.
        let (t, miss) = closest_approach(
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            5.0,
        );
        assert_eq!((t, miss), (0.0, Vector3::new(10.0, 0.0, 0.0)));
        let (t, miss) = closest_approach(
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
            5.0,
        );
        assert_eq!((t, miss), (5.0, Vector3::new(95.0, 0.0, 0.0)));
        // No relative motion.
        assert_eq!(
            closest_approach(Vector3::new(1.0, 2.0, 3.0), Vector3::zeros(), 5.0).0,
            0.0
        );
    }
}
