//! Moving obstacles and their motion models, and the `random` scenario generator (SPEC §6).
//!
//! Positions in m, velocities in m/s, world frame. Between steps the true path of a
//! constant-velocity obstacle is a straight segment; for the manoeuvring models the collision
//! check uses the chord between consecutive step positions (the error is O(ω·v·Ts²/8), below
//! 2 cm for the default turn rates).

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{MotionModel, ObstacleSpec, ObstaclesConfig, RandomObstaclesConfig};
use crate::rng::{normal, uniform};
use crate::world::formation::Formation;

/// The true state of one obstacle.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Obstacle {
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub motion: MotionModel,
}

impl Obstacle {
    pub fn from_spec(s: &ObstacleSpec) -> Self {
        Self {
            pos: Vector3::from(s.position_m),
            vel: Vector3::from(s.velocity_mps),
            motion: s.motion,
        }
    }

    /// Advances one step of `ts` seconds. Only `RandomAccel` draws from `rng` (two normals per
    /// step, always, so the stream position does not depend on the state).
    pub fn step(&mut self, ts: f64, rng: &mut ChaCha8Rng) {
        match self.motion {
            MotionModel::ConstantVelocity => self.pos += self.vel * ts,
            MotionModel::ConstantTurn { turn_rate_rad_s: w } => {
                let (vx, vy) = (self.vel.x, self.vel.y);
                let th = w * ts;
                if th.abs() < 1e-9 {
                    self.pos += self.vel * ts;
                } else {
                    let (s, c) = th.sin_cos();
                    // Exact integration of a horizontal constant-rate turn.
                    self.pos.x += (vx * s - vy * (1.0 - c)) / w;
                    self.pos.y += (vx * (1.0 - c) + vy * s) / w;
                    self.pos.z += self.vel.z * ts;
                    self.vel.x = vx * c - vy * s;
                    self.vel.y = vx * s + vy * c;
                }
            }
            MotionModel::RandomAccel {
                accel_sigma_mps2: sig,
            } => {
                let a = Vector3::new(sig * normal(rng), sig * normal(rng), 0.0);
                self.pos += self.vel * ts + a * (0.5 * ts * ts);
                self.vel += a * ts;
            }
        }
    }
}

/// Builds the obstacles of a new episode into `out` (reusing its allocation).
pub fn spawn(
    cfg: &ObstaclesConfig,
    formation: &Formation,
    ts: f64,
    rng: &mut ChaCha8Rng,
    out: &mut Vec<Obstacle>,
) {
    out.clear();
    match cfg {
        ObstaclesConfig::Explicit { obstacles } => {
            out.extend(obstacles.iter().map(Obstacle::from_spec))
        }
        ObstaclesConfig::Random(g) => {
            use rand::RngExt;
            let n = rng.random_range(g.count[0]..=g.count[1]);
            let mut anchor: Option<Crossing> = None;
            for _ in 0..n {
                // Draws nothing extra when convergence is off (the `random` preset's streams).
                let converge = g.converge_probability > 0.0
                    && anchor.is_some()
                    && rng.random_bool(g.converge_probability);
                let mut tries = 0;
                let (o, c) = loop {
                    let oc = match (converge, anchor) {
                        (true, Some(a)) => draw_converging(g, formation, &a, rng),
                        _ => draw_crossing(g, formation, ts, rng),
                    };
                    tries += 1;
                    if tries >= MAX_REDRAWS
                        || starts_clear(&oc.0, formation, g.min_start_distance_m)
                    {
                        break oc;
                    }
                };
                anchor = Some(c);
                out.push(o);
            }
        }
    }
}

/// One obstacle crossing the swarm's nominal path: it passes the crossing point (on the nominal
/// track of the formation, `offset` metres behind the front centre, at the moment
/// `crossing_time`) with the drawn speed and angle. The start is found by running its own
/// motion model backwards-in-closed-form for CV, and by the straight-line start for the
/// manoeuvring models (which then miss the point by their manoeuvre: that is the point).
fn draw_crossing(
    g: &RandomObstaclesConfig,
    f: &Formation,
    _ts: f64,
    rng: &mut ChaCha8Rng,
) -> (Obstacle, Crossing) {
    let t_c = uniform(rng, g.crossing_time_s);
    let offset = uniform(rng, g.crossing_offset_m);
    let lateral = uniform(rng, g.lateral_offset_m);
    let p = draw_pass(g, rng);

    let front = f.front_center(t_c);
    let cross = Vector3::new(front.x - offset, front.y + lateral, front.z + p.dz);
    let c = Crossing {
        point: cross,
        time_s: t_c,
    };
    (aim(p.motion, p.vel, &c), c)
}

/// How an obstacle passes its crossing point: velocity there (m/s, horizontal), altitude
/// offset from the swarm (m) and motion model.
struct Pass {
    vel: Vector3<f64>,
    dz: f64,
    motion: MotionModel,
}

/// Draws a [`Pass`] (angle, side, speed, altitude offset, motion model, turn rate: this order
/// is part of every seeded episode).
fn draw_pass(g: &RandomObstaclesConfig, rng: &mut ChaCha8Rng) -> Pass {
    use rand::RngExt;
    let angle = uniform(rng, g.crossing_angle_deg).to_radians();
    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let speed = uniform(rng, g.speed_mps);
    let dz = uniform(rng, g.altitude_offset_m);
    let w_total: f64 = g.motion_weights.iter().sum();
    let pick = uniform(rng, [0.0, w_total]);
    let turn = uniform(rng, g.turn_rate_rad_s) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    Pass {
        // side = +1: coming from the right (−y) moving left (+y).
        vel: Vector3::new(speed * angle.cos(), side * speed * angle.sin(), 0.0),
        dz,
        motion: pick_motion(g, pick, turn),
    }
}

/// Draws per obstacle before a start closer than `min_start_distance_m` is accepted anyway.
pub const MAX_REDRAWS: usize = 50;

/// True when `o` starts at least `min_d` from every nominal slot (always for `min_d` ≤ 0,
/// which makes no further draws: the `random` preset's episodes are unchanged).
fn starts_clear(o: &Obstacle, f: &Formation, min_d: f64) -> bool {
    min_d <= 0.0 || (0..f.n_drones()).all(|i| (o.pos - f.slot(i, 0.0)).norm() >= min_d)
}

/// Where and when an obstacle crosses the swarm's nominal path (m, world frame; s).
#[derive(Clone, Copy, Debug)]
struct Crossing {
    point: Vector3<f64>,
    time_s: f64,
}

/// The motion model for a uniform `pick` in [0, Σ weights).
fn pick_motion(g: &RandomObstaclesConfig, pick: f64, turn: f64) -> MotionModel {
    if pick < g.motion_weights[0] {
        MotionModel::ConstantVelocity
    } else if pick < g.motion_weights[0] + g.motion_weights[1] {
        MotionModel::ConstantTurn {
            turn_rate_rad_s: turn,
        }
    } else {
        MotionModel::RandomAccel {
            accel_sigma_mps2: g.accel_sigma_mps2,
        }
    }
}

/// The obstacle with `motion` that passes `c.point` at `c.time_s` with velocity `vel` there
/// (exactly for constant velocity and constant turn; random acceleration starts on the
/// straight line and misses by its manoeuvre).
fn aim(motion: MotionModel, vel: Vector3<f64>, c: &Crossing) -> Obstacle {
    let (cross, t_c) = (c.point, c.time_s);
    let (pos, vel) = match motion {
        MotionModel::ConstantTurn { turn_rate_rad_s: w } if w.abs() > 1e-9 => {
            // Rewind the exact turn by t_c so that the crossing point is hit exactly.
            let th = -w * t_c;
            let (s, c) = th.sin_cos();
            let v0 = Vector3::new(vel.x * c - vel.y * s, vel.x * s + vel.y * c, 0.0);
            // Displacement over t_c starting from v0 (exact turn integral).
            let (s2, c2) = (w * t_c).sin_cos();
            let dx = (v0.x * s2 - v0.y * (1.0 - c2)) / w;
            let dy = (v0.x * (1.0 - c2) + v0.y * s2) / w;
            (cross - Vector3::new(dx, dy, 0.0), v0)
        }
        _ => (cross - vel * t_c, vel),
    };
    Obstacle { pos, vel, motion }
}

/// A converging obstacle (the `hard` generator): it crosses at the anchor's point and time,
/// each jittered uniformly by ± `converge_point_jitter_m` (x, y) and ±
/// `converge_time_jitter_s` (the time shifts the point with the formation, so the obstacle
/// still meets the same part of it), with its own angle, side, speed, altitude offset and
/// motion model drawn as for an independent crossing. The crossing time is kept ≥ the
/// generator's lower bound so the obstacle never starts inside the formation.
fn draw_converging(
    g: &RandomObstaclesConfig,
    f: &Formation,
    anchor: &Crossing,
    rng: &mut ChaCha8Rng,
) -> (Obstacle, Crossing) {
    let jt = g.converge_time_jitter_s;
    let jp = g.converge_point_jitter_m;
    let dt = uniform(rng, [-jt, jt]);
    let t_c = (anchor.time_s + dt).max(g.crossing_time_s[0]);
    let dx = uniform(rng, [-jp, jp]);
    let dy = uniform(rng, [-jp, jp]);
    let p = draw_pass(g, rng);
    // The point moves with the formation over the time shift, so the part of the formation
    // met is the same; the altitude offset is drawn afresh (relative to the swarm's).
    let front = f.center(0, t_c);
    let moved = front - f.center(0, anchor.time_s);
    let mut point = anchor.point + moved + Vector3::new(dx, dy, 0.0);
    point.z = front.z + p.dz;
    let c = Crossing { point, time_s: t_c };
    (aim(p.motion, p.vel, &c), c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ScenarioConfig, SwarmConfig};
    use crate::rng::{stream_rng, Stream};

    #[test]
    fn constant_velocity_is_a_straight_line() {
        let mut o = Obstacle {
            pos: Vector3::new(75.0, -19.0, 10.0),
            vel: Vector3::new(0.0, 6.0, 0.0),
            motion: MotionModel::ConstantVelocity,
        };
        let mut r = stream_rng(0, Stream::Motion);
        for _ in 0..50 {
            o.step(0.1, &mut r);
        }
        assert!((o.pos - Vector3::new(75.0, 11.0, 10.0)).norm() < 1e-9);
    }

    #[test]
    fn constant_turn_keeps_speed_and_closes_the_circle() {
        let w = 0.5;
        let mut o = Obstacle {
            pos: Vector3::new(0.0, 0.0, 5.0),
            vel: Vector3::new(4.0, 0.0, 0.0),
            motion: MotionModel::ConstantTurn { turn_rate_rad_s: w },
        };
        let mut r = stream_rng(0, Stream::Motion);
        let ts = 2.0 * std::f64::consts::PI / w / 100.0;
        let mut max_y: f64 = 0.0;
        for _ in 0..100 {
            o.step(ts, &mut r);
            assert!((o.vel.norm() - 4.0).abs() < 1e-9);
            max_y = max_y.max(o.pos.y);
        }
        // Full circle of radius v/ω = 8 m: back at the start, diameter 16 m.
        assert!(o.pos.xy().norm() < 1e-6, "{:?}", o.pos);
        assert!((max_y - 16.0).abs() < 0.01, "{max_y}");
    }

    #[test]
    fn random_accel_has_the_configured_spread() {
        let sig = 0.5;
        let ts = 0.1;
        let n = 4000;
        let mut r = stream_rng(9, Stream::Motion);
        let mut s2 = 0.0;
        for _ in 0..n {
            let mut o = Obstacle {
                pos: Vector3::zeros(),
                vel: Vector3::zeros(),
                motion: MotionModel::RandomAccel {
                    accel_sigma_mps2: sig,
                },
            };
            for _ in 0..10 {
                o.step(ts, &mut r);
            }
            s2 += o.vel.x * o.vel.x;
        }
        // Var(v_x after k steps) = k·(σ·Ts)².
        let var = s2 / n as f64;
        let expect = 10.0 * (sig * ts) * (sig * ts);
        assert!((var / expect - 1.0).abs() < 0.1, "{var} vs {expect}");
    }

    #[test]
    fn random_obstacles_cross_the_nominal_path() {
        let cfg = ScenarioConfig::random();
        let f = Formation::new(&SwarmConfig::default());
        let crate::config::ObstaclesConfig::Random(g) = &cfg.obstacles else {
            unreachable!()
        };
        let g = RandomObstaclesConfig {
            motion_weights: [1.0, 0.0, 0.0],
            ..g.clone()
        };
        let mut r = stream_rng(5, Stream::Scenario);
        let mut out = Vec::new();
        for _ in 0..200 {
            spawn(
                &ObstaclesConfig::Random(g.clone()),
                &f,
                0.1,
                &mut r,
                &mut out,
            );
            assert!((1..=3).contains(&out.len()));
            for o in &out {
                // Closest approach of the obstacle's line to the front-centre track's line
                // segment [front - 4, front + 24] must be within the lateral/altitude offsets.
                let mut best = f64::INFINITY;
                for k in 0..=160 {
                    let t = k as f64 * 0.1;
                    let p = o.pos + o.vel * t;
                    for off in [-4.0, 0.0, 10.0, 20.0, 24.0] {
                        let c = f.center(0, t) - Vector3::new(off, 0.0, 0.0);
                        best = best.min((p - c).norm());
                    }
                }
                assert!(best < 8.0, "obstacle never came near the swarm: {best}");
            }
        }
    }

    #[test]
    fn constant_turn_rewind_hits_the_crossing_point() {
        let f = Formation::new(&SwarmConfig::default());
        let g = RandomObstaclesConfig {
            motion_weights: [0.0, 1.0, 0.0],
            count: [1, 1],
            lateral_offset_m: [0.0, 0.0],
            altitude_offset_m: [0.0, 0.0],
            crossing_offset_m: [0.0, 0.0],
            crossing_time_s: [5.0, 5.0],
            ..Default::default()
        };
        let mut r = stream_rng(1, Stream::Scenario);
        let mut out = Vec::new();
        spawn(&ObstaclesConfig::Random(g), &f, 0.1, &mut r, &mut out);
        let mut o = out[0].clone();
        let mut m = stream_rng(1, Stream::Motion);
        for _ in 0..50 {
            o.step(0.1, &mut m);
        }
        assert!(
            (o.pos - f.center(0, 5.0)).norm() < 1e-6,
            "{:?}",
            o.pos - f.center(0, 5.0)
        );
    }
}
