//! Per-agent observations and the global state (SPEC §6), written into caller buffers.
//!
//! Every feature is `clip(value / scale, −1, 1)` as `f32`, so the spaces are `Box(−1, 1)`.
//! Relative quantities are in the world frame (x forward, y left, z up).
//!
//! Agent observation (D = 7 + W + 7·K + 10·O; K = `k_neighbors`, O = `max_obstacles`,
//! W = G for the subgroup one-hot, 2 for the grid position):
//!
//! | index            | meaning                                              | units | scale |
//! |------------------|------------------------------------------------------|-------|-------|
//! | 0..3             | own position − own nominal slot                      | m     | 10    |
//! | 3..6             | own velocity − cruise velocity v_c                   | m/s   | 10    |
//! | 6                | episode progress k / episode_steps                   | –     | 1     |
//! | 7..7+W           | subgroup: one-hot (front first; W = G, the default)  | –     | 1     |
//! |                  | or grid position: row, column in [−1, 1] (W = 2)     | –     | 1     |
//! | per neighbour n  | rel. position (3), rel. velocity (3), present (1)    | m, m/s| 20, 10|
//! | per obstacle o   | est. rel. position (3), est. velocity (3),           | m, m/s| R, 20 |
//! |                  | predicted rel. position at the horizon end (3),      | m     | R     |
//! |                  | visible (1)                                          | –     | 1     |
//!
//! With `conflict_features` (off by default; the layout above is then unchanged) every
//! obstacle slot has 4 more entries after `visible`: the time to closest approach t* of the
//! drone (at its current velocity) and the obstacle estimate (at its estimated velocity),
//! clamped to [0, 5 s] (scale 5 s), and the estimate's position relative to the drone at t*
//! (3, the predicted miss vector, scale 10 m) — so D = 7 + W + 7·K + 14·O.
//!
//! Neighbours are the K nearest live drones (ties by index), absent slots are zero with
//! present = 0. An obstacle is visible when its estimated horizontal distance is below
//! R = `obstacle_range_m`; invisible and absent slots are all zero. Which obstacle a slot
//! holds is `obstacle_slots` ([`ObstacleSlots`]): by default slot o is obstacle o of the
//! scenario (the v0 layout; O must cover every obstacle); with `nearest`, slot a is the a-th
//! nearest visible obstacle by squared estimated horizontal distance dx·dx + dy·dy, ties by
//! the smaller obstacle index (any number of obstacles; O bounds the slots). The subgroup
//! grid position (`subgroup_feature = grid_position`) is 2·row/(rows − 1) − 1 (row 0 = front)
//! and 2·col/(cols − 1) − 1 (column 0 = left, +y), 0 for a single row or column. Estimates
//! are the Kalman filter's, never the true state.
//!
//! On the quadrotor (`dynamics.model = quadrotor`) every observation has 9 more entries at
//! its end (D + 9): the first two columns of the attitude R (body x and body y axes in the
//! world frame, 6, scale 1 — the continuous 6-D rotation representation of Zhou et al.
//! 2019, which unlike a quaternion (q ≡ −q) or Euler angles (gimbal lock) has no jumps) and
//! the body rates ω (3, scale [`BODY_RATE_SCALE`]).
//!
//! Global state (S = 7·N + 13·O_s + 1, O_s = max(O, the scenario's obstacle count): every
//! obstacle, whatever `obstacle_slots`), origin at the swarm's nominal centre:
//! per drone: position (3, scale 100 m), velocity − v_c (3, 20 m/s), alive (1);
//! per obstacle slot: true position (3, 100 m), true velocity (3, 20 m/s), estimated position
//! (3, 100 m), estimated velocity (3, 20 m/s), present (1); then episode progress (1). On the
//! quadrotor 13·N more at the end: per drone R's first two columns (6), ω (3, scale
//! [`BODY_RATE_SCALE`]) and the rotor speeds η / η_max (4).

use nalgebra::Vector3;

use crate::config::{ObservationConfig, ObstacleSlots, SubgroupFeature};
use crate::world::quadrotor::Attitude;
use crate::world::spatial::UniformGrid;
use crate::world::World;

pub const OWN_POS_SCALE: f64 = 10.0;
pub const OWN_VEL_SCALE: f64 = 10.0;
pub const NEIGHBOR_POS_SCALE: f64 = 20.0;
pub const NEIGHBOR_VEL_SCALE: f64 = 10.0;
pub const OBSTACLE_VEL_SCALE: f64 = 20.0;
pub const STATE_POS_SCALE: f64 = 100.0;
pub const STATE_VEL_SCALE: f64 = 20.0;
/// Scale of the quadrotor's body rates in observations and the state, rad/s.
pub const BODY_RATE_SCALE: f64 = 10.0;
/// Look-ahead cap and scale of the time to closest approach, s.
pub const CONFLICT_TIME_CAP_S: f64 = 5.0;
/// Scale of the predicted miss vector, m.
pub const CONFLICT_MISS_SCALE: f64 = 10.0;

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

/// One obstacle's filter estimate as the observations use it: p̂ (m), v̂ (m/s) and the
/// horizon-end prediction p̂(k + N_h) = p̂ + N_h·Ts·v̂ (m), world frame. Computed once per step
/// by [`obstacle_views`]; [`ObstacleView::of`] is the same expression.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ObstacleView {
    pub est: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub pred: Vector3<f64>,
}

impl ObstacleView {
    #[inline]
    pub fn of(f: &crate::sensing::kalman::CvKalman, horizon: usize) -> Self {
        Self {
            est: f.position(),
            vel: f.velocity(),
            pred: f.predict_position(horizon),
        }
    }
}

/// Every filter's [`ObstacleView`], in scenario order, into `out`.
pub fn obstacle_views(w: &World, out: &mut Vec<ObstacleView>) {
    out.clear();
    out.extend(w.filters.iter().map(|f| ObstacleView::of(f, w.cfg.horizon)));
}

/// Writes drone `i`'s observation into `out` (length `obs_dim`) by comparing every pair (the
/// reference): the neighbours by a selection over all drones, the obstacles by testing every
/// filter. `scratch` holds at least N entries (no allocation).
pub fn write_agent_obs(
    w: &World,
    i: usize,
    progress: f64,
    scratch: &mut [(f64, usize)],
    out: &mut [f32],
) {
    let k = crate::world::spatial::knn_all_pairs(
        &w.pos,
        w.pos[i],
        i,
        w.cfg.observation.k_neighbors,
        |j| w.alive[j],
        scratch,
    );
    let at = write_own_and_neighbors(w, i, progress, &scratch[..k], out);
    let oc = &w.cfg.observation;
    let (p, v) = (w.pos[i], w.vel[i]);
    let view = |o: usize| ObstacleView::of(&w.filters[o], w.cfg.horizon);
    match oc.obstacle_slots {
        ObstacleSlots::ScenarioOrder => {
            for o in 0..w.filters.len().min(oc.max_obstacles) {
                let ob = view(o);
                if visible(oc, ob.est - p) {
                    write_obstacle_slot(oc, &ob, p, v, &mut out[at + oc.per_obstacle() * o..]);
                }
            }
        }
        ObstacleSlots::Nearest => {
            // Every visible obstacle as (squared horizontal distance, index), then a partial
            // selection sort of the first `max_obstacles` (the order of `knn_all_pairs`).
            let mut cand: Vec<(f64, usize)> = (0..w.filters.len())
                .filter_map(|o| {
                    let rel = view(o).est - p;
                    visible(oc, rel).then(|| (horizontal_sq(rel), o))
                })
                .collect();
            let m = cand.len();
            let k = oc.max_obstacles.min(m);
            for a in 0..k {
                let mut best = a;
                for b in (a + 1)..m {
                    if cand[b] < cand[best] {
                        best = b;
                    }
                }
                cand.swap(a, best);
            }
            let per = oc.per_obstacle();
            for (a, &(_, o)) in cand[..k].iter().enumerate() {
                write_obstacle_slot(oc, &view(o), p, v, &mut out[at + per * a..]);
            }
        }
    }
}

/// Writes drone `i`'s observation into `out` given its neighbours (the K nearest live drones
/// ≠ i as (squared distance, index), ascending by distance, ties by index), the step's
/// [`ObstacleView`]s and a spatial index over their estimates (`obstacle_grid`, built from
/// `views[o].est` with every obstacle included): the indexed equivalent of
/// [`write_agent_obs`], bit-identical. `top` holds at least `max_obstacles` entries.
#[allow(
    clippy::too_many_arguments,
    reason = "the per-step buffers of the indexed search, passed explicitly"
)]
pub fn write_agent_obs_indexed(
    w: &World,
    i: usize,
    progress: f64,
    neighbors: &[(f64, usize)],
    views: &[ObstacleView],
    obstacle_grid: &UniformGrid,
    top: &mut [(f64, usize)],
    out: &mut [f32],
) {
    let at = write_own_and_neighbors(w, i, progress, neighbors, out);
    let oc = &w.cfg.observation;
    let (p, v) = (w.pos[i], w.vel[i]);
    let per = oc.per_obstacle();
    // Visible means a horizontal distance < R: within the query square of half-side R.
    match oc.obstacle_slots {
        ObstacleSlots::ScenarioOrder => {
            obstacle_grid.for_each_near(p, oc.obstacle_range_m, |o, _| {
                if o < oc.max_obstacles && visible(oc, views[o].est - p) {
                    write_obstacle_slot(oc, &views[o], p, v, &mut out[at + per * o..]);
                }
            });
        }
        ObstacleSlots::Nearest => {
            let k = oc.max_obstacles;
            let mut count = 0usize;
            obstacle_grid.for_each_near(p, oc.obstacle_range_m, |o, _| {
                let rel = views[o].est - p;
                if !visible(oc, rel) {
                    return;
                }
                crate::world::spatial::insert_top_k(top, &mut count, k, (horizontal_sq(rel), o));
            });
            for (a, &(_, o)) in top[..count].iter().enumerate() {
                write_obstacle_slot(oc, &views[o], p, v, &mut out[at + per * a..]);
            }
        }
    }
}

/// Is an obstacle estimate at `rel` (relative to the drone, m) visible: horizontal distance
/// below `obstacle_range_m`.
#[inline]
fn visible(oc: &ObservationConfig, rel: Vector3<f64>) -> bool {
    // Not `>= R`, exactly as the v0 code skipped a slot (NaN, which a validated state never
    // holds, would count as visible).
    let d = rel.xy().norm();
    d < oc.obstacle_range_m || d.is_nan()
}

/// The ranking key of [`ObstacleSlots::Nearest`]: dx·dx + dy·dy, m².
#[inline]
fn horizontal_sq(rel: Vector3<f64>) -> f64 {
    rel.x * rel.x + rel.y * rel.y
}

/// Zeroes `out` and writes the own-state, subgroup and neighbour entries; returns the index of
/// the first obstacle slot.
fn write_own_and_neighbors(
    w: &World,
    i: usize,
    progress: f64,
    neighbors: &[(f64, usize)],
    out: &mut [f32],
) -> usize {
    let oc = &w.cfg.observation;
    out.fill(0.0);
    let mut at = 0;
    let p = w.pos[i];
    let v = w.vel[i];
    put3(out, &mut at, p - w.slot(i), OWN_POS_SCALE);
    put3(out, &mut at, v - w.formation.cruise, OWN_VEL_SCALE);
    put(out, &mut at, progress, 1.0);
    let f = &w.formation;
    let g = f.group_of(i);
    match oc.subgroup_feature {
        SubgroupFeature::OneHot => {
            out[at + g] = 1.0;
            at += f.n_groups;
        }
        SubgroupFeature::GridPosition => {
            let (row, col) = (g / f.columns, g % f.columns);
            let (rows, cols) = (f.rows(), f.columns.min(f.n_groups));
            let frac = |x: usize, n: usize| {
                if n > 1 {
                    2.0 * x as f64 / (n - 1) as f64 - 1.0
                } else {
                    0.0
                }
            };
            put(out, &mut at, frac(row, rows), 1.0);
            put(out, &mut at, frac(col, cols), 1.0);
        }
    }

    for (a, &(_, j)) in neighbors.iter().enumerate().take(oc.k_neighbors) {
        let mut q = at + 7 * a;
        put3(out, &mut q, w.pos[j] - p, NEIGHBOR_POS_SCALE);
        put3(out, &mut q, w.vel[j] - v, NEIGHBOR_VEL_SCALE);
        out[q] = 1.0;
    }
    at + 7 * oc.k_neighbors
}

/// Writes one visible obstacle's slot at the start of `out` for a drone at `p` moving at `v`.
#[inline]
fn write_obstacle_slot(
    oc: &ObservationConfig,
    ob: &ObstacleView,
    p: Vector3<f64>,
    v: Vector3<f64>,
    out: &mut [f32],
) {
    let range = oc.obstacle_range_m;
    let rel = ob.est - p;
    let mut q = 0;
    put3(out, &mut q, rel, range);
    put3(out, &mut q, ob.vel, OBSTACLE_VEL_SCALE);
    put3(out, &mut q, ob.pred - p, range);
    out[q] = 1.0;
    q += 1;
    if oc.conflict_features {
        let (t, miss) = closest_approach(rel, ob.vel - v, CONFLICT_TIME_CAP_S);
        put(out, &mut q, t, CONFLICT_TIME_CAP_S);
        put3(out, &mut q, miss, CONFLICT_MISS_SCALE);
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
    for o in 0..w.cfg.state_obstacle_slots() {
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
    if !w.attitude.is_empty() {
        let eta_max = w.cfg.dynamics.quadrotor.rotor_speed_limits_radps[1];
        for a in &w.attitude {
            at += write_attitude(a, &mut out[at..]);
            for &e in &a.rotor_speeds {
                put(out, &mut at, e, eta_max);
            }
        }
    }
}

/// Writes a quadrotor's attitude block at the start of `out`: R's first two columns (6) and
/// ω / [`BODY_RATE_SCALE`] (3). Returns 9.
pub fn write_attitude(a: &Attitude, out: &mut [f32]) -> usize {
    let r = a.rotation();
    let mut at = 0;
    put3(out, &mut at, r.column(0).into_owned(), 1.0);
    put3(out, &mut at, r.column(1).into_owned(), 1.0);
    put3(out, &mut at, a.omega, BODY_RATE_SCALE);
    at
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
