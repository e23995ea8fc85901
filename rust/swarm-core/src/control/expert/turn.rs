//! Turn-aware obstacle prediction of the adaptive variant (`ExpertConfig::turn_prediction`):
//! the constant-velocity Kalman filter (eq. 4–6) keeps estimating position and
//! velocity, and the planner extrapolates the estimate along a horizontal constant-rate turn
//! at ω̂, the averaged heading rate of the filter's velocity estimate. A constant-turn
//! obstacle at 15 m/s and 0.25 rad/s drifts ½·ω·v·t² ≈ 4 m from the constant-velocity
//! prediction within 1.5 s; along the arc the prediction follows it.
//!
//! Units: m, s, rad; world frame; ω > 0 turns counter-clockwise seen from +z (the sign of
//! [`crate::world::obstacles::MotionModel::ConstantTurn`]).

use nalgebra::Vector3;

/// Largest turn rate the estimator reports, rad/s (a heading rate above this is noise of a
/// slow estimate, not a manoeuvre the generator makes: its turns are ≤ 0.25 rad/s).
pub const MAX_TURN_RATE_RAD_S: f64 = 1.0;
/// Horizontal speed of the estimate below which its heading is not used (ω̂ decays to 0), m/s.
pub const MIN_TURN_SPEED_MPS: f64 = 1.0;
/// Time constant of the heading-rate average, s (the manoeuvre margin's â uses the same).
pub const TURN_RATE_TIME_CONSTANT_S: f64 = 0.5;

/// Displacement over `tau` (s) of a point whose horizontal velocity `v` (m/s) turns at the
/// constant rate `omega` (rad/s); vertical motion at constant velocity. Exactly the
/// obstacles' constant-turn integration; ω → 0 gives v·τ (series below |ωτ| = 1e-4).
#[inline]
pub fn turn_displacement(v: Vector3<f64>, omega: f64, tau: f64) -> Vector3<f64> {
    let th = omega * tau;
    // a = sin(θ)/ω, b = (1 − cos θ)/ω.
    let (a, b) = if th.abs() < 1e-4 {
        let t2 = th * th;
        (tau * (1.0 - t2 / 6.0), tau * th * 0.5 * (1.0 - t2 / 12.0))
    } else {
        let (s, c) = th.sin_cos();
        (s / omega, (1.0 - c) / omega)
    };
    Vector3::new(a * v.x - b * v.y, b * v.x + a * v.y, tau * v.z)
}

/// `v` with its horizontal part rotated by `angle` (rad, counter-clockwise seen from +z): the
/// velocity of a constant turn `angle/ω` seconds on.
#[inline]
pub fn rotate_xy(v: Vector3<f64>, angle: f64) -> Vector3<f64> {
    if angle == 0.0 {
        return v;
    }
    let (s, c) = angle.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// Largest distance of a constant-turn path (horizontal speed `speed_xy`, rate `omega`) over
/// a time span `dt` from the chord joining its end points, m: the sagitta R·(1 − cos(θ/2)),
/// R = v/|ω|, θ = |ω|·dt, for θ ≤ π; 2R (the circle's diameter) beyond. The vertical part is
/// linear in time and adds nothing. 0 for ω = 0.
#[inline]
pub fn arc_chord_deviation(speed_xy: f64, omega: f64, dt: f64) -> f64 {
    let w = omega.abs();
    if w == 0.0 || speed_xy == 0.0 || dt <= 0.0 {
        return 0.0;
    }
    let th = w * dt;
    let r = speed_xy / w;
    if th <= std::f64::consts::PI {
        // 2·sin²(θ/4) = 1 − cos(θ/2), without the cancellation at small θ.
        2.0 * r * (th * 0.25).sin().powi(2)
    } else {
        2.0 * r
    }
}

/// Length of a piece of the turning conflict test, s.
const CONFLICT_PIECE_S: f64 = 0.5;

/// [`super::conflict_within`] for an obstacle on a constant turn: `rel` the obstacle's
/// position relative to the drone now, `v` its velocity and `omega` its turn rate, the drone
/// moving at `vc`; true when they come closer than `dist` (3-D) within `horizon` s. The turn
/// is cut into pieces of at most 0.5 s, each tested as a straight relative motion between
/// its end points with `dist` grown by the arc's deviation from that chord, so no conflict
/// of the arc is missed (a near miss just outside `dist` may count).
pub fn conflict_within_turning(
    rel: Vector3<f64>,
    v: Vector3<f64>,
    omega: f64,
    vc: Vector3<f64>,
    horizon: f64,
    dist: f64,
) -> bool {
    let pieces = (horizon / CONFLICT_PIECE_S).ceil().max(1.0);
    let dt = horizon / pieces;
    let slack = arc_chord_deviation(v.xy().norm(), omega, dt);
    // Every point of the relative path (and of its chords, the ball being convex) is within
    // (‖v‖ + ‖v_c‖)·horizon of `rel`: farther than that plus the grown distance, no piece
    // can conflict (with a margin far above rounding). Most drone–obstacle pairs of a large
    // swarm end here.
    let reach = ((v.norm() + vc.norm()) * horizon + dist + slack) * (1.0 + 1e-9) + 1e-9;
    if rel.norm_squared() > reach * reach {
        return false;
    }
    let at = |t: f64| rel + turn_displacement(v, omega, t) - vc * t;
    let mut a = at(0.0);
    for m in 1..=pieces as usize {
        let b = at(m as f64 * dt);
        if super::conflict_within(a, (b - a) / dt, dt, dist + slack) {
            return true;
        }
        a = b;
    }
    false
}

/// The heading-rate estimate ω̂ of one obstacle: an exponential average (time constant
/// [`TURN_RATE_TIME_CONSTANT_S`]) of the per-step rotation of the filter's horizontal velocity
/// estimate, clamped to ±[`MAX_TURN_RATE_RAD_S`]; 0 until two estimates were seen, and
/// decaying to 0 while the estimate is slower than [`MIN_TURN_SPEED_MPS`].
#[derive(Clone, Copy, Debug, Default)]
pub struct TurnRate {
    prev: Option<Vector3<f64>>,
    omega: f64,
}

impl TurnRate {
    /// Feeds the velocity estimate `v` (m/s) of a measurement `steps` ≥ 1 control periods
    /// `ts` (s) after the one fed before (1: every step; more when the measurements between
    /// were lost and not fed, `coast_through_dropouts`): the heading change is spread over
    /// that time and the average weighs it by it.
    pub fn update_after(&mut self, v: Vector3<f64>, ts: f64, steps: usize) {
        let dt = ts * steps as f64;
        if let Some(p) = self.prev {
            let cross = p.x * v.y - p.y * v.x;
            let dot = p.x * v.x + p.y * v.y;
            let slow = p.xy().norm() < MIN_TURN_SPEED_MPS || v.xy().norm() < MIN_TURN_SPEED_MPS;
            let inst = if slow { 0.0 } else { cross.atan2(dot) / dt };
            let alpha = (dt / TURN_RATE_TIME_CONSTANT_S).min(1.0);
            self.omega = (self.omega + (inst - self.omega) * alpha)
                .clamp(-MAX_TURN_RATE_RAD_S, MAX_TURN_RATE_RAD_S);
        }
        self.prev = Some(v);
    }

    /// ω̂, rad/s.
    #[inline]
    pub fn omega(&self) -> f64 {
        self.omega
    }
}

/// Where the turn prediction of one obstacle starts: the filter's estimate (position, m;
/// velocity, m/s) after its latest measurement, and `lag`, the control steps since. The
/// prediction l steps ahead is `pos + turn_displacement(vel, ω̂, (l + delay + lag)·Ts)`.
/// `lag` is 0 (the estimate of this step) unless `coast_through_dropouts` holds the anchor
/// while an obstacle's measurements are lost: the filter then only predicts, along a straight
/// line, while the prediction from the anchor keeps following the turn.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TurnAnchor {
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub lag: usize,
}

impl TurnAnchor {
    /// The anchor at this step's estimate (lag 0).
    #[inline]
    pub fn at(pos: Vector3<f64>, vel: Vector3<f64>) -> Self {
        Self { pos, vel, lag: 0 }
    }

    /// Predicted position `steps` control periods of `ts` (s) after the estimate of this
    /// step, along the turn at `omega` (rad/s), m.
    #[inline]
    pub fn predict(&self, omega: f64, steps: usize, ts: f64) -> Vector3<f64> {
        self.pos + turn_displacement(self.vel, omega, (steps + self.lag) as f64 * ts)
    }

    /// The predicted velocity `steps` control periods after this step's estimate, m/s.
    #[inline]
    pub fn velocity(&self, omega: f64, steps: usize, ts: f64) -> Vector3<f64> {
        rotate_xy(self.vel, omega * (steps + self.lag) as f64 * ts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotionModel;
    use crate::rng::{stream_rng, Stream};
    use crate::world::obstacles::Obstacle;

    fn turning(w: f64) -> Obstacle {
        Obstacle {
            pos: Vector3::new(1.0, -2.0, 10.0),
            vel: Vector3::new(12.0, 5.0, 0.3),
            motion: MotionModel::ConstantTurn { turn_rate_rad_s: w },
        }
    }

    /// The prediction is the obstacles' own constant-turn integration (closed form).
    #[test]
    fn displacement_matches_the_obstacle_integration() {
        let mut rng = stream_rng(1, Stream::Motion);
        for w in [0.25, -0.25, 0.05, 1e-5, 0.0] {
            let mut o = turning(w);
            let (p0, v0) = (o.pos, o.vel);
            for k in 1..=40 {
                o.step(0.1, &mut rng);
                let pred = p0 + turn_displacement(v0, w, k as f64 * 0.1);
                // 1e-7: the stepwise integration's own rounding (its (1 − cos θ)/ω at small ω).
                assert!(
                    (pred - o.pos).norm() < 1e-7,
                    "ω {w}, step {k}: {pred} vs {}",
                    o.pos
                );
            }
        }
    }

    /// No point of the arc is farther from its chord than the bound, and the bound is tight
    /// (the arc's midpoint) for θ ≤ π.
    #[test]
    fn arc_chord_deviation_bounds_the_arc() {
        let v = Vector3::new(14.0, 3.0, 0.0);
        let speed = v.xy().norm();
        for (w, dt) in [
            (0.25, 2.4),
            (-0.25, 0.5),
            (0.9, 3.0),
            (1.0, 5.0),
            (0.01, 2.0),
        ] {
            let end = turn_displacement(v, w, dt);
            let bound = arc_chord_deviation(speed, w, dt);
            let mut worst: f64 = 0.0;
            for i in 0..=200 {
                let p = turn_displacement(v, w, dt * i as f64 / 200.0);
                let s = (p.dot(&end) / end.norm_squared()).clamp(0.0, 1.0);
                worst = worst.max((p - end * s).norm());
            }
            assert!(
                worst <= bound * (1.0 + 1e-9) + 1e-12,
                "ω {w} dt {dt}: {worst} > {bound}"
            );
            if (w * dt).abs() <= std::f64::consts::PI {
                assert!(
                    worst >= 0.99 * bound,
                    "ω {w} dt {dt}: bound {bound} loose ({worst})"
                );
            }
        }
        assert_eq!(arc_chord_deviation(speed, 0.0, 2.0), 0.0);
    }

    /// The piecewise test finds every conflict of the sampled arc (no false negative), and
    /// reduces to the straight test's answer far from the boundary.
    #[test]
    fn turning_conflict_test_is_conservative() {
        let vc = Vector3::new(10.0, 0.0, 0.0);
        let mut rng = stream_rng(7, Stream::Motion);
        use rand::RngExt;
        let mut found = 0;
        for _ in 0..4000 {
            let rel = Vector3::new(
                rng.random_range(-60.0..60.0),
                rng.random_range(-60.0..60.0),
                rng.random_range(-3.0..3.0),
            );
            let v = Vector3::new(
                rng.random_range(-15.0..15.0),
                rng.random_range(-15.0..15.0),
                0.0,
            );
            // Up to the estimator's clamp, and far pairs the reach bound ends early for.
            let w = rng.random_range(-MAX_TURN_RATE_RAD_S..MAX_TURN_RATE_RAD_S);
            let rel = rel
                * if rng.random_range(0..4) == 0 {
                    1.6
                } else {
                    1.0
                };
            let dense = (0..=3000).any(|i| {
                let t = 3.0 * i as f64 / 3000.0;
                (rel + turn_displacement(v, w, t) - vc * t).norm() < 5.0
            });
            let test = conflict_within_turning(rel, v, w, vc, 3.0, 5.0);
            if dense {
                found += 1;
                assert!(test, "missed: rel {rel} v {v} ω {w}");
            }
        }
        assert!(found > 50, "too few conflicts drawn ({found})");
        // ω = 0: the straight closest approach.
        let (rel, v) = (Vector3::new(30.0, 0.5, 0.0), Vector3::new(0.0, 0.0, 0.0));
        assert!(conflict_within_turning(rel, v, 0.0, vc, 3.0, 1.0));
        assert!(!conflict_within_turning(rel, v, 0.0, vc, 2.5, 1.0));
    }

    /// A turn continued from a point `d` on (position moved along the arc, velocity rotated
    /// by ω·d) is the same arc: what the trigger does after the delay compensation.
    #[test]
    fn a_turn_continued_after_a_delay_is_the_same_arc() {
        let v = Vector3::new(13.0, -4.0, 0.2);
        for w in [0.25, -0.2] {
            let d = 0.1;
            let p_d = turn_displacement(v, w, d);
            let v_d = rotate_xy(v, w * d);
            for k in 0..30 {
                let t = k as f64 * 0.1;
                let a = p_d + turn_displacement(v_d, w, t);
                let b = turn_displacement(v, w, d + t);
                assert!((a - b).norm() < 1e-9, "ω {w} t {t}: {a} vs {b}");
            }
        }
    }

    /// The estimator converges to the turn rate of a rotating velocity, is 0 for a straight
    /// one, and ignores a slow estimate.
    #[test]
    fn turn_rate_converges_and_is_clamped() {
        for w in [0.25, -0.18, 0.0] {
            let mut t = TurnRate::default();
            let v0 = Vector3::new(13.0, -4.0, 0.0);
            for k in 0..60 {
                let th = w * k as f64 * 0.1;
                let (s, c) = th.sin_cos();
                t.update_after(
                    Vector3::new(v0.x * c - v0.y * s, v0.x * s + v0.y * c, 0.0),
                    0.1,
                    1,
                );
            }
            assert!((t.omega() - w).abs() < 1e-6, "ω {w}: {}", t.omega());
        }
        let mut t = TurnRate::default();
        for k in 0..60 {
            let th = 3.0 * k as f64 * 0.1;
            t.update_after(Vector3::new(10.0 * th.cos(), 10.0 * th.sin(), 0.0), 0.1, 1);
        }
        assert_eq!(t.omega(), MAX_TURN_RATE_RAD_S);
        let mut t = TurnRate::default();
        for k in 0..60 {
            let th = 0.5 * k as f64 * 0.1;
            t.update_after(Vector3::new(0.5 * th.cos(), 0.5 * th.sin(), 0.0), 0.1, 1);
        }
        assert_eq!(t.omega(), 0.0);
    }

    /// Measurements fed with gaps (every third of them lost) give the same ω̂ as every
    /// measurement of a constant turn: the heading change is spread over the elapsed time.
    #[test]
    fn turn_rate_over_gaps_matches_the_turn() {
        let w = 0.22;
        let mut t = TurnRate::default();
        let v0 = Vector3::new(11.0, 3.0, 0.5);
        let mut last = 0;
        for k in (0..90).filter(|k| k % 3 != 1) {
            let v = rotate_xy(v0, w * k as f64 * 0.1);
            t.update_after(v, 0.1, (k - last).max(1));
            last = k;
        }
        assert!((t.omega() - w).abs() < 1e-9, "ω̂ {}", t.omega());
    }

    /// The anchor's prediction after `lag` lost steps is the constant-turn integration from
    /// the anchored state, and its velocity the turned one.
    #[test]
    fn anchor_continues_the_turn_through_a_gap() {
        let mut rng = stream_rng(3, Stream::Motion);
        let w = -0.2;
        let mut o = turning(w);
        let mut a = TurnAnchor::at(o.pos, o.vel);
        for lag in 1..=12 {
            o.step(0.1, &mut rng);
            a.lag = lag;
            // Now (0 steps ahead) and 3 steps ahead of now.
            assert!((a.predict(w, 0, 0.1) - o.pos).norm() < 1e-7, "lag {lag}");
            assert!((a.velocity(w, 0, 0.1) - o.vel).norm() < 1e-9, "lag {lag}");
            let mut ahead = o.clone();
            for _ in 0..3 {
                ahead.step(0.1, &mut rng);
            }
            assert!(
                (a.predict(w, 3, 0.1) - ahead.pos).norm() < 1e-7,
                "lag {lag}"
            );
        }
        // Lag 0 is this step's estimate, 0 steps ahead exactly.
        let b = TurnAnchor::at(o.pos, o.vel);
        assert_eq!(b.predict(w, 0, 0.1), o.pos);
    }
}
