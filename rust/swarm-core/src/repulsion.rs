//! Local repulsion terms of the expert (SPEC §4.1), added to the MPC input before saturation.
//! Positions in m, accelerations in m/s², world frame; distances are 3-D.

use nalgebra::Vector3;

/// k·(d₀ − d)·unit(p − q) for d < d₀, else 0 (a linear spring pushing p away from q).
/// Coincident points push along +y (any fixed direction; keeps the term finite).
#[inline]
pub fn push(p: Vector3<f64>, q: Vector3<f64>, d0: f64, k: f64) -> Vector3<f64> {
    let r = p - q;
    let d = r.norm();
    if d >= d0 {
        return Vector3::zeros();
    }
    let dir = if d > 1e-9 { r / d } else { Vector3::y() };
    dir * (k * (d0 - d))
}

/// Drone–drone repulsion on drone `i` from every other live drone within `d0` (k_rep, 1.5 m).
pub fn from_drones(
    i: usize,
    pos: &[Vector3<f64>],
    alive: &[bool],
    d0: f64,
    k: f64,
) -> Vector3<f64> {
    let mut u = Vector3::zeros();
    for j in 0..pos.len() {
        if j != i && alive[j] {
            u += push(pos[i], pos[j], d0, k);
        }
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_inside_zero_outside() {
        let p = Vector3::new(1.0, 0.0, 0.0);
        let q = Vector3::zeros();
        assert_eq!(push(p, q, 3.0, 15.0), Vector3::new(30.0, 0.0, 0.0));
        assert_eq!(push(p, q, 1.0, 15.0), Vector3::zeros());
        assert!(push(q, q, 1.0, 2.0).iter().all(|x| x.is_finite()));
        let pos = [
            Vector3::zeros(),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ];
        // Symmetric neighbours cancel; a dead one does not push.
        assert_eq!(
            from_drones(0, &pos, &[true, true, true], 1.5, 8.0),
            Vector3::zeros()
        );
        assert_eq!(
            from_drones(0, &pos, &[true, true, false], 1.5, 8.0),
            Vector3::new(-4.0, 0.0, 0.0)
        );
    }
}
