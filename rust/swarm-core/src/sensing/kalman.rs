//! Constant-velocity Kalman filter for one obstacle (SPEC §3).
//!
//! State (p, v) ∈ R⁶ in the world frame (m, m/s); transition A of eq. 4 with period Ts;
//! white-noise-acceleration process noise of spectral density q (m²/s³):
//! Q = q·[[Ts³/3·I, Ts²/2·I], [Ts²/2·I, Ts·I]]; measurement z = p + noise, R = σ²·I.
//! Initialised from the first measurement with position variance R and velocity variance
//! `initial_velocity_std²` (velocity unknown). The covariance update uses the Joseph form,
//! which stays symmetric positive semi-definite in floating point.
//! All matrices are fixed-size (stack): no heap allocation per step.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
type M36 = SMatrix<f64, 3, 6>;
type M63 = SMatrix<f64, 6, 3>;

/// Smallest measurement variance the filter uses (σ = 0 is allowed for the sensor; the filter
/// keeps R ≥ 1e-8 m² so its innovation covariance stays invertible).
pub const MIN_MEASUREMENT_VAR: f64 = 1e-8;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CvKalman {
    x: V6,
    p: M6,
    ts: f64,
    q: f64,
    r: f64,
}

impl CvKalman {
    /// A filter initialised from the first measurement `z` (m).
    pub fn new(
        z: Vector3<f64>,
        ts: f64,
        process_noise: f64,
        meas_sigma: f64,
        init_vel_std: f64,
    ) -> Self {
        let r = (meas_sigma * meas_sigma).max(MIN_MEASUREMENT_VAR);
        let mut x = V6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&z);
        let mut p = M6::zeros();
        for i in 0..3 {
            p[(i, i)] = r;
            p[(i + 3, i + 3)] = init_vel_std * init_vel_std;
        }
        Self {
            x,
            p,
            ts,
            q: process_noise,
            r,
        }
    }

    /// A filter initialised from a measurement `z` (m) of covariance `r_cov` (m²): position
    /// covariance `r_cov`, velocity variance `init_vel_std²` per axis (the converted
    /// measurements of the range–bearing sensor).
    pub fn with_covariance(
        z: Vector3<f64>,
        r_cov: &Matrix3<f64>,
        ts: f64,
        process_noise: f64,
        init_vel_std: f64,
    ) -> Self {
        let mut kf = Self::new(z, ts, process_noise, 0.0, init_vel_std);
        kf.p.fixed_view_mut::<3, 3>(0, 0).copy_from(r_cov);
        kf.r = (r_cov.trace() / 3.0).max(MIN_MEASUREMENT_VAR);
        kf
    }

    /// A filter initialised by two-point differencing from a measurement `z0` (covariance
    /// `r0`) and a later one `z1` (covariance `r1`) `dt` seconds apart (> 0): position z1,
    /// velocity (z1 − z0)/dt, covariance [[R1, R1/dt], [R1/dt, (R0 + R1)/dt²]] (the two
    /// measurement errors independent), m, m/s, m².
    pub fn from_two_points(
        z0: &Vector3<f64>,
        r0: &Matrix3<f64>,
        z1: &Vector3<f64>,
        r1: &Matrix3<f64>,
        dt: f64,
        ts: f64,
        process_noise: f64,
    ) -> Self {
        let mut x = V6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(z1);
        x.fixed_rows_mut::<3>(3).copy_from(&((z1 - z0) / dt));
        let mut p = M6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(r1);
        p.fixed_view_mut::<3, 3>(0, 3).copy_from(&(r1 / dt));
        p.fixed_view_mut::<3, 3>(3, 0).copy_from(&(r1 / dt));
        p.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&((r0 + r1) / (dt * dt)));
        Self {
            x,
            p,
            ts,
            q: process_noise,
            r: (r1.trace() / 3.0).max(MIN_MEASUREMENT_VAR),
        }
    }

    /// Squared Mahalanobis distance of the innovation of a measurement `z` with covariance
    /// `r_cov`: νᵀ S⁻¹ ν, S = P_pp + R (None when S is singular).
    pub fn mahalanobis_sq(&self, z: &Vector3<f64>, r_cov: &Matrix3<f64>) -> Option<f64> {
        let s: Matrix3<f64> = self.p.fixed_view::<3, 3>(0, 0) + r_cov;
        let nu = z - self.x.fixed_rows::<3>(0);
        // nalgebra inverts a 3 × 3 in closed form (cofactors): cheaper than a factorisation.
        let si = s.try_inverse()?;
        Some(nu.dot(&(si * nu)))
    }

    /// Measurement update with a position measurement `z` (m) of covariance `r_cov` (m²),
    /// Joseph form. H = [I 0] is used by its structure: the products skip its zero blocks and
    /// sum the remaining terms in the order of the dense products, so the result is bit for
    /// bit [`Self::update_with_covariance_dense`]'s (tested).
    pub fn update_with_covariance(&mut self, z: &Vector3<f64>, r_cov: &Matrix3<f64>) {
        let s = self.p.fixed_view::<3, 3>(0, 0) + r_cov;
        let Some(s_inv) = s.try_inverse() else { return };
        let k: M63 = self.p.fixed_view::<6, 3>(0, 0) * s_inv;
        let innov = z - self.x.fixed_rows::<3>(0);
        self.x += k * innov;
        // I − K H: its first three columns; the last three are the identity's.
        let mut g = M63::zeros();
        for c in 0..3 {
            for r in 0..6 {
                g[(r, c)] = if r == c { 1.0 } else { 0.0 } - k[(r, c)];
            }
        }
        let p = &self.p;
        // T = (I − K H) P.
        let mut t = M6::zeros();
        for j in 0..6 {
            for i in 0..6 {
                let mut v = g[(i, 0)] * p[(0, j)] + g[(i, 1)] * p[(1, j)] + g[(i, 2)] * p[(2, j)];
                if i >= 3 {
                    v += p[(i, j)];
                }
                t[(i, j)] = v;
            }
        }
        // T (I − K H)ᵀ + K R Kᵀ.
        let krk = k * r_cov * k.transpose();
        let mut out = M6::zeros();
        for j in 0..6 {
            for i in 0..6 {
                let mut v = t[(i, 0)] * g[(j, 0)] + t[(i, 1)] * g[(j, 1)] + t[(i, 2)] * g[(j, 2)];
                if j >= 3 {
                    v += t[(i, j)];
                }
                out[(i, j)] = v + krk[(i, j)];
            }
        }
        self.p = (out + out.transpose()) * 0.5;
    }

    /// Measurement update with a position measurement `z` (m) of covariance `r_cov` (m²) in
    /// the standard form P ← P − K S Kᵀ = P − K (H P) (Stone Soup's `KalmanUpdater`), the
    /// tracker's: each entry of the upper triangle computed once and mirrored, so P stays
    /// exactly symmetric, at about a third of [`Self::update_with_covariance`]'s (Joseph
    /// form's) arithmetic. Equal to it in exact arithmetic (tested to rounding).
    pub fn update_standard(&mut self, z: &Vector3<f64>, r_cov: &Matrix3<f64>) {
        let s = self.p.fixed_view::<3, 3>(0, 0) + r_cov;
        let Some(s_inv) = s.try_inverse() else { return };
        // P Hᵀ: P's first three columns (and, P symmetric, H P's rows transposed).
        let ph: M63 = self.p.fixed_view::<6, 3>(0, 0).into_owned();
        let k: M63 = ph * s_inv;
        let innov = z - self.x.fixed_rows::<3>(0);
        self.x += k * innov;
        for j in 0..6 {
            for i in 0..=j {
                let v = self.p[(i, j)]
                    - (k[(i, 0)] * ph[(j, 0)] + k[(i, 1)] * ph[(j, 1)] + k[(i, 2)] * ph[(j, 2)]);
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
        }
    }

    /// [`Self::update_with_covariance`] by dense 6 × 6 products: the reference.
    pub fn update_with_covariance_dense(&mut self, z: &Vector3<f64>, r_cov: &Matrix3<f64>) {
        let mut h = M36::zeros();
        for i in 0..3 {
            h[(i, i)] = 1.0;
        }
        let s = h * self.p * h.transpose() + r_cov;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p * h.transpose() * s_inv;
        let innov = z - self.x.fixed_rows::<3>(0);
        self.x += k * innov;
        let ikh = M6::identity() - k * h;
        self.p = ikh * self.p * ikh.transpose() + k * r_cov * k.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// Squared Mahalanobis distance between the states of two filters, (x_a − x_b)ᵀ
    /// (P_a + P_b)⁻¹ (x_a − x_b) over position and velocity (None when singular).
    pub fn state_distance_sq(&self, other: &Self) -> Option<f64> {
        let d = self.x - other.x;
        let ch = (self.p + other.p).cholesky()?;
        Some(d.dot(&ch.solve(&d)))
    }

    /// [`Self::state_distance_sq`] over the positions only (3 degrees of freedom).
    pub fn position_distance_sq(&self, other: &Self) -> Option<f64> {
        let d = self.position() - other.position();
        let s = self.p.fixed_view::<3, 3>(0, 0) + other.p.fixed_view::<3, 3>(0, 0);
        Some(d.dot(&s.cholesky()?.solve(&d)))
    }

    fn transition(dt: f64) -> M6 {
        let mut a = M6::identity();
        for i in 0..3 {
            a[(i, i + 3)] = dt;
        }
        a
    }

    fn process_cov(&self, dt: f64) -> M6 {
        let mut qm = M6::zeros();
        let (a, b, c) = (dt * dt * dt / 3.0, dt * dt / 2.0, dt);
        for i in 0..3 {
            qm[(i, i)] = self.q * a;
            qm[(i, i + 3)] = self.q * b;
            qm[(i + 3, i)] = self.q * b;
            qm[(i + 3, i + 3)] = self.q * c;
        }
        qm
    }

    /// Time update over one period Ts: x ← A x, P ← A P Aᵀ + Q (eq. 4). A's structure
    /// [[I, Ts·I], [0, I]] is used: each entry sums the nonzero terms of the dense products
    /// in their order, so the result is bit for bit [`Self::predict_dense`]'s (tested).
    pub fn predict(&mut self) {
        let dt = self.ts;
        for i in 0..3 {
            self.x[i] += dt * self.x[i + 3];
        }
        // T = A P, then P' = T Aᵀ + Q.
        let p = &self.p;
        let mut t = *p;
        for j in 0..6 {
            for i in 0..3 {
                t[(i, j)] = p[(i, j)] + dt * p[(i + 3, j)];
            }
        }
        let mut out = t;
        for j in 0..3 {
            for i in 0..6 {
                out[(i, j)] = t[(i, j)] + dt * t[(i, j + 3)];
            }
        }
        self.p = out + self.process_cov(dt);
    }

    /// [`Self::predict`] by dense 6 × 6 products: the reference.
    pub fn predict_dense(&mut self) {
        let a = Self::transition(self.ts);
        self.x = a * self.x;
        self.p = a * self.p * a.transpose() + self.process_cov(self.ts);
    }

    /// Measurement update with a position measurement `z` (m) of covariance R = σ²·I.
    pub fn update(&mut self, z: Vector3<f64>) {
        self.update_with_covariance(&z, &(Matrix3::identity() * self.r));
    }

    /// predict() then update(z): one filter step.
    pub fn step(&mut self, z: Vector3<f64>) {
        self.predict();
        self.update(z);
    }

    /// Estimated position p̂, m.
    #[inline]
    pub fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    /// Estimated velocity v̂, m/s.
    #[inline]
    pub fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// True when the state, covariance and parameters are finite and the covariance has a
    /// non-negative diagonal (checked on a restored state).
    pub fn is_valid(&self) -> bool {
        self.x.iter().all(|v| v.is_finite())
            && self.p.iter().all(|v| v.is_finite())
            && (0..6).all(|i| self.p[(i, i)] >= 0.0)
            && self.ts.is_finite()
            && self.ts > 0.0
            && self.q.is_finite()
            && self.q >= 0.0
            && self.r.is_finite()
            && self.r >= MIN_MEASUREMENT_VAR
    }

    /// Full covariance of (p, v).
    pub fn covariance(&self) -> &M6 {
        &self.p
    }

    /// Prediction l steps ahead: p̂(l) = p̂ + l·Ts·v̂, m.
    #[inline]
    pub fn predict_position(&self, l: usize) -> Vector3<f64> {
        self.position() + self.velocity() * (l as f64 * self.ts)
    }

    /// Covariance of the l-step position prediction (propagated estimate plus process noise), m².
    pub fn predict_position_cov(&self, l: usize) -> Matrix3<f64> {
        let dt = l as f64 * self.ts;
        let a = Self::transition(dt);
        let pl = a * self.p * a.transpose() + self.process_cov(dt);
        pl.fixed_view::<3, 3>(0, 0).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{normal, stream_rng, Stream};

    fn run_cv(
        sigma: f64,
        q: f64,
        seed: u64,
        steps: usize,
    ) -> (CvKalman, Vector3<f64>, Vector3<f64>) {
        let mut r = stream_rng(seed, Stream::Sensor);
        let ts = 0.1;
        let v = Vector3::new(0.0, 6.0, -0.5);
        let mut p = Vector3::new(75.0, -19.0, 10.0);
        let noise = |r: &mut _| Vector3::new(normal(r), normal(r), normal(r)) * sigma;
        let mut kf = CvKalman::new(p + noise(&mut r), ts, q, sigma, 10.0);
        for _ in 0..steps {
            p += v * ts;
            kf.step(p + noise(&mut r));
        }
        (kf, p, v)
    }

    fn rms_errors(sigma: f64, q: f64, steps: usize) -> (f64, f64) {
        let n = 100;
        let (mut ve, mut pe) = (0.0, 0.0);
        for seed in 0..n {
            let (kf, p, v) = run_cv(sigma, q, seed, steps);
            ve += (kf.velocity() - v).norm_squared();
            pe += (kf.position() - p).norm_squared();
        }
        ((pe / n as f64).sqrt(), (ve / n as f64).sqrt())
    }

    /// A random measurement covariance L Lᵀ + 0.01·I (L's entries drawn from `n`), m².
    fn random_cov(n: &mut impl FnMut() -> f64) -> Matrix3<f64> {
        let l = Matrix3::from_fn(|_, _| n());
        l * l.transpose() + Matrix3::identity() * 0.01
    }

    /// The structured predict and update against the dense products: equal bit for bit
    /// (up to the sign of zeros) over random states, covariances and measurements.
    #[test]
    fn structured_products_equal_the_dense_ones() {
        let mut g = stream_rng(17, Stream::Sensor);
        let mut n = || normal(&mut g);
        for case in 0..500 {
            let ts = 0.05 + 0.1 * n().abs();
            let r_cov = random_cov(&mut n);
            let z0 = Vector3::new(n(), n(), n()) * 30.0;
            let mut a = CvKalman::with_covariance(z0, &r_cov, ts, 0.5 + n().abs(), 3.0);
            let mut b = a.clone();
            for _ in 0..(case % 7) {
                let z = Vector3::new(n(), n(), n()) * 30.0;
                a.predict();
                b.predict_dense();
                assert_eq!(a, b, "predict, case {case}");
                a.update_with_covariance(&z, &r_cov);
                b.update_with_covariance_dense(&z, &r_cov);
                assert_eq!(a, b, "update, case {case}");
            }
        }
    }

    /// The standard-form update against the Joseph form over random states, covariances and
    /// measurement sequences: the same state and covariance to rounding (each entry within
    /// 1e-9 of √(P_ii P_jj), its natural scale, plus 1e-14 of the prior's largest entry: the
    /// standard form's cancellation when R ≪ P), exactly symmetric, positive definite — also
    /// for measurements far more precise than the prior (R = 1e-4 of the usual, and
    /// R = 1e-8 m²·I, the floor, against a prior of 100 m² per axis).
    #[test]
    fn standard_form_update_equals_the_joseph_form() {
        let mut g = stream_rng(23, Stream::Sensor);
        let mut n = || normal(&mut g);
        for case in 0..600 {
            let ts = 0.05 + 0.1 * n().abs();
            let r_cov = {
                let r = random_cov(&mut n);
                match case % 3 {
                    0 => r,
                    1 => r * 1e-4,
                    _ => Matrix3::identity() * MIN_MEASUREMENT_VAR,
                }
            };
            let prior = if case % 3 == 2 {
                Matrix3::identity() * 100.0
            } else {
                r_cov * 100.0
            };
            let z0 = Vector3::new(n(), n(), n()) * 30.0;
            let mut a = CvKalman::with_covariance(z0, &prior, ts, 0.5 + n().abs(), 3.0);
            let mut b = a.clone();
            for step in 0..(1 + case % 9) {
                let z = z0 + Vector3::new(n(), n(), n());
                a.predict();
                b.predict();
                let prior_scale = b.p.amax();
                a.update_standard(&z, &r_cov);
                b.update_with_covariance(&z, &r_cov);
                for i in 0..6 {
                    for j in 0..6 {
                        let scale = (b.p[(i, i)] * b.p[(j, j)]).sqrt();
                        let d = (a.p[(i, j)] - b.p[(i, j)]).abs();
                        assert!(
                            d <= 1e-9 * scale + 1e-14 * prior_scale,
                            "P[{i},{j}], case {case} step {step}: {d:e} of {scale:e}"
                        );
                    }
                    let sd = b.p[(i, i)].sqrt().max(1e-12);
                    assert!(
                        (a.x[i] - b.x[i]).abs() <= 1e-9 * (sd + b.x[i].abs()),
                        "x[{i}], case {case} step {step}"
                    );
                }
                assert_eq!(a.p, a.p.transpose(), "symmetric, case {case}");
                assert!(a.p.cholesky().is_some(), "positive definite, case {case}");
            }
        }
    }

    #[test]
    fn converges_on_noisy_constant_velocity_tracks() {
        // σ = 0.1 m per axis (raw 3-D measurement error ≈ 0.17 m RMS); the velocity is never
        // measured and starts at 0 with a 6 m/s true speed.
        let (p5, v5) = rms_errors(0.1, 0.5, 50);
        assert!(v5 < 0.4, "velocity RMS after 5 s: {v5}");
        assert!(
            p5 < 0.14,
            "position RMS {p5} must beat the raw measurement (0.17)"
        );
        // With a small process noise (a filter tuned for straight tracks) it converges tightly.
        let (p, v) = rms_errors(0.1, 0.01, 100);
        assert!(v < 0.08, "velocity RMS {v}");
        assert!(p < 0.08, "position RMS {p}");
        let (_, v_one) = rms_errors(0.1, 0.5, 1);
        assert!(v_one > 0.5, "one step cannot know the velocity: {v_one}");
    }

    #[test]
    fn covariance_is_consistent_with_the_errors() {
        // With no process noise on a true constant-velocity track the filter is the exact
        // Bayesian estimator: its reported variance must match the empirical error.
        let n = 400;
        let mut err2 = 0.0;
        let mut var = 0.0;
        for seed in 0..n {
            let (kf, _, v) = run_cv(0.3, 0.0, 1000 + seed, 40);
            err2 += (kf.velocity().y - v.y).powi(2);
            var += kf.covariance()[(4, 4)];
        }
        let ratio = err2 / var;
        assert!(
            (0.8..1.25).contains(&ratio),
            "empirical/filter variance = {ratio}"
        );
    }

    #[test]
    fn zero_noise_is_exact_and_prediction_extrapolates() {
        let (kf, p, v) = run_cv(0.0, 0.5, 0, 30);
        assert!((kf.position() - p).norm() < 1e-3);
        assert!((kf.velocity() - v).norm() < 1e-2);
        let pred = kf.predict_position(10);
        assert!((pred - (p + v * 1.0)).norm() < 0.02);
        let c1 = kf.predict_position_cov(1);
        let c10 = kf.predict_position_cov(10);
        assert!(
            c10[(0, 0)] > c1[(0, 0)],
            "uncertainty grows with the horizon"
        );
    }

    #[test]
    fn sane_on_a_manoeuvring_track() {
        // A constant-turn target (ω = 0.2 rad/s, 8 m/s): the CV filter lags but stays bounded.
        use crate::config::MotionModel;
        use crate::world::obstacles::Obstacle;
        let mut o = Obstacle {
            pos: Vector3::new(0.0, 0.0, 10.0),
            vel: Vector3::new(8.0, 0.0, 0.0),
            motion: MotionModel::ConstantTurn {
                turn_rate_rad_s: 0.2,
            },
        };
        let mut m = stream_rng(0, Stream::Motion);
        let mut r = stream_rng(0, Stream::Sensor);
        let noise = |r: &mut _| Vector3::new(normal(r), normal(r), normal(r)) * 0.1;
        let mut kf = CvKalman::new(o.pos + noise(&mut r), 0.1, 0.5, 0.1, 10.0);
        let mut worst_pos: f64 = 0.0;
        let mut worst_vel: f64 = 0.0;
        for k in 0..300 {
            o.step(0.1, &mut m);
            kf.step(o.pos + noise(&mut r));
            if k > 30 {
                worst_pos = worst_pos.max((kf.position() - o.pos).norm());
                worst_vel = worst_vel.max((kf.velocity() - o.vel).norm());
            }
            assert!(kf.position().iter().all(|x| x.is_finite()));
        }
        assert!(worst_pos < 0.5, "position error {worst_pos}");
        // Centripetal acceleration 1.6 m/s²: a CV filter lags by a bounded amount.
        assert!(worst_vel < 1.5, "velocity error {worst_vel}");
    }

    #[test]
    fn two_point_initialisation_has_the_covariance_of_its_errors() {
        // x = (z1, (z1 − z0)/dt) from two measurements with independent errors of
        // covariances R0 ≠ R1 (full matrices): the sample covariance of the state error over
        // many draws matches P (each block, cross terms included) and the NEES is 6.
        let r0 = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.3, -0.05, 0.0, -0.05, 0.2);
        let r1 = Matrix3::new(0.2, -0.04, 0.02, -0.04, 0.4, 0.0, 0.02, 0.0, 0.1);
        let (l0, l1) = (r0.cholesky().unwrap().l(), r1.cholesky().unwrap().l());
        let dt = 0.1;
        let (p0, v) = (Vector3::new(3.0, -1.0, 9.0), Vector3::new(4.0, 2.0, -1.0));
        let p1 = p0 + v * dt;
        let mut r = stream_rng(9, Stream::Sensor);
        let mut n3 = || Vector3::new(normal(&mut r), normal(&mut r), normal(&mut r));
        let n = 40_000;
        let mut cov = M6::zeros();
        let mut nees = 0.0;
        let mut p_ref = None;
        for _ in 0..n {
            let (z0, z1) = (p0 + l0 * n3(), p1 + l1 * n3());
            let kf = CvKalman::from_two_points(&z0, &r0, &z1, &r1, dt, dt, 0.5);
            let mut e = V6::zeros();
            e.fixed_rows_mut::<3>(0).copy_from(&(kf.position() - p1));
            e.fixed_rows_mut::<3>(3).copy_from(&(kf.velocity() - v));
            cov += e * e.transpose();
            nees += e.dot(&kf.p.cholesky().unwrap().solve(&e));
            p_ref = Some(kf.p);
        }
        let p = p_ref.unwrap();
        cov /= n as f64;
        for (rows, cols) in [(0, 0), (0, 3), (3, 3)] {
            let (a, b) = (
                cov.fixed_view::<3, 3>(rows, cols),
                p.fixed_view::<3, 3>(rows, cols),
            );
            let rel = (a - b).norm() / b.norm();
            assert!(rel < 0.03, "block ({rows}, {cols}): {rel}");
        }
        let mean = nees / n as f64;
        assert!((mean - 6.0).abs() < 0.1, "NEES {mean}");
    }
}
