//! Continuous (between-steps) closest approach.
//!
//! Within one step both a drone (eq. 2: the position moves with the held velocity) and a
//! constant-velocity obstacle move on straight segments, so their relative position is
//! d(s) = d0 + s·(d1 − d0), s ∈ [0, 1], and the closest approach has a closed form.

use nalgebra::Vector3;

/// Minimum of ‖d0 + s·(d1 − d0)‖ over s ∈ [0, 1], and the minimising s.
#[inline]
pub fn closest_approach(d0: Vector3<f64>, d1: Vector3<f64>) -> (f64, f64) {
    let w = d1 - d0;
    let ww = w.norm_squared();
    let s = if ww > 0.0 {
        (-d0.dot(&w) / ww).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((d0 + w * s).norm(), s)
}

/// Closest approach of two points moving linearly from `a0`→`a1` and `b0`→`b1` over one step.
#[inline]
pub fn segment_min_distance(
    a0: Vector3<f64>,
    a1: Vector3<f64>,
    b0: Vector3<f64>,
    b1: Vector3<f64>,
) -> f64 {
    closest_approach(a0 - b0, a1 - b1).0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, uniform, Stream};

    #[test]
    fn matches_brute_force_subsampling() {
        let mut r = stream_rng(42, Stream::Scenario);
        for _ in 0..2000 {
            let mut v = || {
                Vector3::new(
                    uniform(&mut r, [-5.0, 5.0]),
                    uniform(&mut r, [-5.0, 5.0]),
                    uniform(&mut r, [-1.0, 1.0]),
                )
            };
            let (a0, a1, b0, b1) = (v(), v(), v(), v());
            let exact = segment_min_distance(a0, a1, b0, b1);
            let n = 20_000;
            let brute = (0..=n)
                .map(|k| {
                    let s = k as f64 / n as f64;
                    ((a0 + (a1 - a0) * s) - (b0 + (b1 - b0) * s)).norm()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(exact <= brute + 1e-12, "exact must never exceed a sample");
            assert!(brute - exact < 2e-3, "{brute} vs {exact}");
        }
    }

    #[test]
    fn head_on_pass_is_caught_between_samples() {
        // A drone at 15 m/s and an obstacle at 6 m/s crossing: the endpoints are 1.05 m and
        // 1.05 m apart but the segments meet in the middle.
        let a0 = Vector3::new(-0.75, 0.0, 10.0);
        let a1 = Vector3::new(0.75, 0.0, 10.0);
        let b0 = Vector3::new(0.0, -0.3, 10.0);
        let b1 = Vector3::new(0.0, 0.3, 10.0);
        assert!((a0 - b0).norm() > 0.8 && (a1 - b1).norm() > 0.8);
        assert!(segment_min_distance(a0, a1, b0, b1) < 1e-12);
    }
}
