//! Drone dynamics: the double integrator of eq. 2–6 and the input limits of eq. 12.
//!
//! x = (p, v) ∈ R⁶, `x(k+1) = A x(k) + B u(k)`, `A = [[I₃, Ts·I₃], [0, I₃]]`, `B = [[0], [Ts·I₃]]`
//! exactly as printed in the paper: the input changes the velocity, and the position moves with
//! the velocity held over the step. Within a step the position is therefore exactly linear in
//! time, which the continuous collision check relies on. Units: m, m/s, m/s², s.

use nalgebra::Vector3;

/// Projects u_xy onto the disc ‖u_xy‖₂ ≤ `max_acc` and clips u_z to ±`max_acc_z` (eq. 12).
/// Non-finite components are treated as 0 (they never reach here from the public API).
#[inline]
pub fn saturate(u: Vector3<f64>, max_acc: f64, max_acc_z: f64) -> Vector3<f64> {
    let f = |x: f64| if x.is_finite() { x } else { 0.0 };
    let (mut ux, mut uy, uz) = (f(u.x), f(u.y), f(u.z));
    let n = (ux * ux + uy * uy).sqrt();
    if n > max_acc {
        let s = if n > 0.0 { max_acc / n } else { 0.0 };
        ux *= s;
        uy *= s;
    }
    Vector3::new(ux, uy, uz.clamp(-max_acc_z, max_acc_z))
}

/// Maps a normalised action a ∈ [−1, 1]³ to an acceleration (SPEC §6): u_xy = a_xy·max_acc then
/// projected onto the disc, u_z = a_z·max_acc_z. Finite values outside [−1, 1] are clipped.
#[inline]
pub fn action_to_accel(a: [f32; 3], max_acc: f64, max_acc_z: f64) -> Vector3<f64> {
    let c = |x: f32| (x as f64).clamp(-1.0, 1.0);
    saturate(
        Vector3::new(c(a[0]) * max_acc, c(a[1]) * max_acc, c(a[2]) * max_acc_z),
        max_acc,
        max_acc_z,
    )
}

/// One step of eq. 2: p ← p + Ts·v, v ← v + Ts·u.
#[inline]
pub fn step(p: &mut Vector3<f64>, v: &mut Vector3<f64>, u: &Vector3<f64>, ts: f64) {
    *p += *v * ts;
    *v += *u * ts;
}

/// The state after `k` steps of constant input `u` from (p0, v0), in closed form:
/// v(k) = v0 + k·Ts·u,  p(k) = p0 + k·Ts·v0 + Ts²·u·k(k−1)/2.
pub fn closed_form(
    p0: Vector3<f64>,
    v0: Vector3<f64>,
    u: Vector3<f64>,
    k: usize,
    ts: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let kf = k as f64;
    (
        p0 + v0 * (kf * ts) + u * (ts * ts * kf * (kf - 1.0) / 2.0),
        v0 + u * (kf * ts),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_closed_form_for_constant_input() {
        let ts = 0.1;
        let p0 = Vector3::new(1.0, -2.0, 10.0);
        let v0 = Vector3::new(15.0, 0.5, -0.3);
        let u = Vector3::new(2.0, -1.0, 0.7);
        let (mut p, mut v) = (p0, v0);
        for k in 1..=160 {
            step(&mut p, &mut v, &u, ts);
            let (pc, vc) = closed_form(p0, v0, u, k, ts);
            assert!((p - pc).norm() < 1e-9 * (1.0 + pc.norm()), "k={k}");
            assert!((v - vc).norm() < 1e-12 * (1.0 + vc.norm()), "k={k}");
        }
    }

    #[test]
    fn matches_matrix_form() {
        // x(k+1) = A x + B u with the paper's A and B, built explicitly.
        let ts = 0.1;
        let mut a = nalgebra::SMatrix::<f64, 6, 6>::identity();
        let mut b = nalgebra::SMatrix::<f64, 6, 3>::zeros();
        for i in 0..3 {
            a[(i, i + 3)] = ts;
            b[(i + 3, i)] = ts;
        }
        let x0 = nalgebra::SVector::<f64, 6>::from_column_slice(&[1., 2., 3., 4., 5., 6.]);
        let u = Vector3::new(0.3, -0.2, 0.1);
        let x1 = a * x0 + b * u;
        let (mut p, mut v) = (
            x0.fixed_rows::<3>(0).into_owned(),
            x0.fixed_rows::<3>(3).into_owned(),
        );
        step(&mut p, &mut v, &u, ts);
        assert!((p - x1.fixed_rows::<3>(0)).norm() < 1e-15);
        assert!((v - x1.fixed_rows::<3>(3)).norm() < 1e-15);
    }

    #[test]
    fn saturation_projects_disc_and_clips_z() {
        let u = saturate(Vector3::new(30.0, 40.0, -9.0), 6.0, 3.0);
        assert!((u.xy().norm() - 6.0).abs() < 1e-12);
        assert!((u.x / u.y - 0.75).abs() < 1e-12, "direction kept");
        assert_eq!(u.z, -3.0);
        let inside = Vector3::new(1.0, -2.0, 0.5);
        assert_eq!(saturate(inside, 6.0, 3.0), inside);
        let nan = saturate(Vector3::new(f64::NAN, 1.0, f64::INFINITY), 6.0, 3.0);
        assert_eq!(nan, Vector3::new(0.0, 1.0, 0.0));
        // Normalised actions: corners of the box land on the disc.
        let a = action_to_accel([1.0, 1.0, 2.0], 6.0, 3.0);
        assert!((a.xy().norm() - 6.0).abs() < 1e-12);
        assert_eq!(a.z, 3.0);
    }
}
