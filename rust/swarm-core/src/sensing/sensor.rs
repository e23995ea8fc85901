//! The per-drone range–bearing sensor ([`crate::config::RangeBearingConfig`]): one scan of
//! the obstacles in a drone's field of view with missed detections and Poisson clutter, and
//! the conversion of each measurement to a world position with its linearised covariance
//! (the converted measurement the tracker's Kalman filters take).
//!
//! Spherical coordinates of a vector d in the sensor frame (world axes, centred on the drone):
//! r = ‖d‖, azimuth α = atan2(d_y, d_x), elevation ε = asin(d_z / r); the inverse is
//! d = r·(cos ε cos α, cos ε sin α, sin ε).

use nalgebra::{Matrix3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson};
use serde::{Deserialize, Serialize};

use crate::config::RangeBearingConfig;
use crate::rng::normal;
use crate::sensing::kalman::MIN_MEASUREMENT_VAR;

/// One measurement of a scan, converted to the world frame.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Detection {
    /// The measured position, world frame, m.
    pub z: Vector3<f64>,
    /// Its covariance (the range–bearing errors through the conversion's Jacobian at the
    /// measured point, plus [`MIN_MEASUREMENT_VAR`]·I), m².
    pub cov: Matrix3<f64>,
    /// The raw measurement (range m, azimuth rad, elevation rad) relative to the drone.
    pub rbe: [f64; 3],
    /// The drone that made it.
    pub drone: u32,
    /// The obstacle it came from, or `None` for clutter. Ground truth for the metrics and
    /// the tests: the tracker never reads it.
    pub source: Option<u32>,
}

/// (r, α, ε) of the vector `d`, m and rad.
#[inline]
pub fn spherical(d: &Vector3<f64>) -> [f64; 3] {
    let r = d.norm();
    let el = if r > 0.0 {
        (d.z / r).clamp(-1.0, 1.0).asin()
    } else {
        0.0
    };
    [r, d.y.atan2(d.x), el]
}

/// The vector of spherical coordinates `rbe` = (r, α, ε).
#[inline]
pub fn cartesian(rbe: &[f64; 3]) -> Vector3<f64> {
    cartesian_from(rbe[0], Trig::of(rbe))
}

/// The sines and cosines of a direction (α, ε).
#[derive(Clone, Copy)]
struct Trig {
    sa: f64,
    ca: f64,
    se: f64,
    ce: f64,
}

impl Trig {
    #[inline]
    fn of(rbe: &[f64; 3]) -> Self {
        let (se, ce) = rbe[2].sin_cos();
        let (sa, ca) = rbe[1].sin_cos();
        Self { sa, ca, se, ce }
    }
}

#[inline]
fn cartesian_from(r: f64, t: Trig) -> Vector3<f64> {
    Vector3::new(r * t.ce * t.ca, r * t.ce * t.sa, r * t.se)
}

/// The linearised covariance of [`cartesian`]`(rbe)` for independent errors of standard
/// deviations `sigmas` = (σ_r m, σ_α rad, σ_ε rad): J·diag(σ²)·Jᵀ with J = ∂d/∂(r, α, ε).
pub fn converted_covariance(rbe: &[f64; 3], sigmas: &[f64; 3]) -> Matrix3<f64> {
    converted_covariance_from(rbe[0], Trig::of(rbe), sigmas)
}

/// J = ∂d/∂(r, α, ε) at range `r` and direction `t`.
fn jacobian(r: f64, t: Trig) -> Matrix3<f64> {
    let Trig { sa, ca, se, ce } = t;
    Matrix3::new(
        ce * ca,
        -r * ce * sa,
        -r * se * ca,
        ce * sa,
        r * ce * ca,
        -r * se * sa,
        se,
        0.0,
        r * ce,
    )
}

/// (σ_r², σ_α², σ_ε²).
fn variances(sigmas: &[f64; 3]) -> [f64; 3] {
    sigmas.map(|s| s * s)
}

fn converted_covariance_from(r: f64, t: Trig, sigmas: &[f64; 3]) -> Matrix3<f64> {
    let j = jacobian(r, t);
    let var = variances(sigmas);
    // J·diag(σ²) is J's columns scaled; then (J D)·Jᵀ summed over the columns in order, as the
    // dense product sums them (bit for bit the reference below, tested).
    let jd = Matrix3::from_fn(|i, k| j[(i, k)] * var[k]);
    let c = Matrix3::from_fn(|i, l| {
        jd[(i, 0)] * j[(l, 0)] + jd[(i, 1)] * j[(l, 1)] + jd[(i, 2)] * j[(l, 2)]
    });
    (c + c.transpose()) * 0.5 + Matrix3::identity() * MIN_MEASUREMENT_VAR
}

/// [`converted_covariance`] by dense products J·diag(σ²)·Jᵀ: the reference.
pub fn converted_covariance_dense(rbe: &[f64; 3], sigmas: &[f64; 3]) -> Matrix3<f64> {
    let j = jacobian(rbe[0], Trig::of(rbe));
    let d = Matrix3::from_diagonal(&Vector3::from(variances(sigmas)));
    let c = j * d * j.transpose();
    (c + c.transpose()) * 0.5 + Matrix3::identity() * MIN_MEASUREMENT_VAR
}

/// The angle `a` wrapped into (−π, π].
#[inline]
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// True when the relative vector (spherical `rbe`) lies in the field of view of a sensor
/// heading `yaw` (rad).
#[inline]
pub fn in_view(cfg: &RangeBearingConfig, rbe: &[f64; 3], yaw: f64) -> bool {
    rbe[0] <= cfg.max_range_m
        && (cfg.all_round() || wrap(rbe[1] - yaw).abs() <= cfg.half_azimuth_rad())
        && rbe[2].abs() <= cfg.half_elevation_rad()
}

/// One scan of drone `drone` at `pos` heading `yaw` (rad) over the obstacles at `targets`
/// (true positions the sensor sees, in obstacle order), appended to `out`:
/// [`Scanner::scan`] for one scan (many scans: build the [`Scanner`] once).
pub fn scan(
    cfg: &RangeBearingConfig,
    drone: u32,
    pos: &Vector3<f64>,
    yaw: f64,
    targets: &[Vector3<f64>],
    rng: &mut ChaCha8Rng,
    out: &mut Vec<Detection>,
) {
    Scanner::new(cfg).scan(drone, pos, yaw, targets, rng, out);
}

/// The sensor of a [`RangeBearingConfig`] with what every scan shares worked out once: the
/// error deviations, the clutter count's distribution and the sector's half-angles.
pub struct Scanner<'a> {
    cfg: &'a RangeBearingConfig,
    sig: [f64; 3],
    /// The clutter count per scan (None: no clutter).
    clutter: Option<Poisson<f64>>,
    half_azimuth: f64,
    /// sin of the half elevation (at most π/2): the clutter's sin ε is uniform in ±this.
    sin_half_elevation: f64,
}

impl<'a> Scanner<'a> {
    pub fn new(cfg: &'a RangeBearingConfig) -> Self {
        Self {
            cfg,
            sig: cfg.sigmas(),
            clutter: (cfg.clutter_rate > 0.0)
                .then(|| Poisson::new(cfg.clutter_rate).ok())
                .flatten(),
            half_azimuth: cfg.half_azimuth_rad(),
            sin_half_elevation: cfg
                .half_elevation_rad()
                .min(std::f64::consts::FRAC_PI_2)
                .sin(),
        }
    }

    /// One scan of drone `drone` at `pos` heading `yaw` (rad) over the obstacles at
    /// `targets` (true positions the sensor sees, in obstacle order), appended to `out`.
    ///
    /// Draws, in order: per obstacle in view one uniform (detection) and, when detected,
    /// three normals (r, α, ε errors); then the Poisson clutter count and three uniforms per
    /// clutter point. A range below 0 after noise is reflected (|r|).
    pub fn scan(
        &self,
        drone: u32,
        pos: &Vector3<f64>,
        yaw: f64,
        targets: &[Vector3<f64>],
        rng: &mut ChaCha8Rng,
        out: &mut Vec<Detection>,
    ) {
        let (cfg, sig) = (self.cfg, &self.sig);
        for (j, t) in targets.iter().enumerate() {
            let d = t - pos;
            // Out of range: no angles needed (the same test as in_view's first).
            if d.norm() > cfg.max_range_m {
                continue;
            }
            let rbe = spherical(&d);
            if !in_view(cfg, &rbe, yaw) {
                continue;
            }
            let u: f64 = rng.random();
            if u >= cfg.p_detect {
                continue;
            }
            let m = [
                (rbe[0] + sig[0] * normal(rng)).abs(),
                rbe[1] + sig[1] * normal(rng),
                rbe[2] + sig[2] * normal(rng),
            ];
            out.push(detection(m, sig, pos, drone, Some(j as u32)));
        }
        if let Some(p) = &self.clutter {
            let n = p.sample(rng) as usize;
            let (ha, s) = (self.half_azimuth, self.sin_half_elevation);
            for _ in 0..n {
                // Uniform in the sector: r³, azimuth and sin(elevation) uniform.
                let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
                let sin_el = (2.0 * u3 - 1.0) * s;
                let m = [
                    cfg.max_range_m * u1.cbrt(),
                    wrap(yaw + (2.0 * u2 - 1.0) * ha),
                    sin_el.asin(),
                ];
                // The elevation's sine is the one drawn (its cosine ≥ 0, |ε| ≤ π/2).
                let (sa, ca) = m[1].sin_cos();
                let t = Trig {
                    sa,
                    ca,
                    se: sin_el,
                    ce: (1.0 - sin_el * sin_el).sqrt(),
                };
                out.push(detection_from(m, t, sig, pos, drone, None));
            }
        }
    }
}

fn detection(
    rbe: [f64; 3],
    sig: &[f64; 3],
    pos: &Vector3<f64>,
    drone: u32,
    source: Option<u32>,
) -> Detection {
    detection_from(rbe, Trig::of(&rbe), sig, pos, drone, source)
}

/// [`detection`] with the direction's sines and cosines `t` of `rbe` given.
fn detection_from(
    rbe: [f64; 3],
    t: Trig,
    sig: &[f64; 3],
    pos: &Vector3<f64>,
    drone: u32,
    source: Option<u32>,
) -> Detection {
    Detection {
        z: pos + cartesian_from(rbe[0], t),
        cov: converted_covariance_from(rbe[0], t, sig),
        rbe,
        drone,
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    #[test]
    fn spherical_round_trip() {
        for d in [
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(-3.0, 4.0, 12.0),
            Vector3::new(0.5, -7.0, -2.0),
        ] {
            assert!((cartesian(&spherical(&d)) - d).norm() < 1e-12);
        }
        assert_eq!(wrap(3.0 * std::f64::consts::PI), std::f64::consts::PI);
        assert!((wrap(-0.25) + 0.25).abs() < 1e-15);
    }

    #[test]
    fn converted_covariance_is_the_dense_products_bit_for_bit() {
        use crate::rng::uniform;
        let mut g = stream_rng(12, Stream::Sensor);
        for case in 0..50_000 {
            let rbe = [
                uniform(&mut g, [0.0, 80.0]),
                uniform(&mut g, [-4.0, 4.0]),
                uniform(&mut g, [-1.6, 1.6]),
            ];
            let mut sig = [
                uniform(&mut g, [0.0, 1.0]),
                uniform(&mut g, [0.0, 0.05]),
                uniform(&mut g, [0.0, 0.05]),
            ];
            if case % 10 == 0 {
                sig[case % 3] = 0.0;
            }
            let (a, b) = (
                converted_covariance(&rbe, &sig),
                converted_covariance_dense(&rbe, &sig),
            );
            let bits = |m: &Matrix3<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "case {case}: {rbe:?} {sig:?}");
        }
    }

    #[test]
    fn noise_matches_its_closed_form_covariance() {
        // A fixed target 43 m away: the raw errors are N(0, diag(σ²)) (χ² test of the
        // normalised squared errors), and the converted positions scatter with the
        // linearised covariance J·diag(σ²)·Jᵀ (sample covariance and NEES).
        let cfg = RangeBearingConfig {
            p_detect: 1.0,
            clutter_rate: 0.0,
            range_sigma_m: 0.3,
            azimuth_sigma_deg: 1.0,
            elevation_sigma_deg: 0.7,
            ..Default::default()
        };
        let sig = cfg.sigmas();
        let p = Vector3::new(5.0, -2.0, 10.0);
        let t = p + Vector3::new(40.0, 15.0, 3.0);
        let truth = spherical(&(t - p));
        let closed = converted_covariance(&truth, &sig);
        let mut r = stream_rng(5, Stream::Sensor);
        let n = 20_000;
        let (mut chi2, mut nees) = (0.0, 0.0);
        let mut cov = Matrix3::zeros();
        let mut out = Vec::new();
        for _ in 0..n {
            out.clear();
            scan(&cfg, 0, &p, 0.0, &[t], &mut r, &mut out);
            let d = &out[0];
            for a in 0..3 {
                chi2 += ((d.rbe[a] - truth[a]) / sig[a]).powi(2);
            }
            let e = d.z - t;
            cov += e * e.transpose();
            nees += e.dot(&closed.cholesky().unwrap().solve(&e));
        }
        // χ²(3n): mean 3n, sd √(6n); a 4-sd band.
        let z = (chi2 - 3.0 * n as f64) / (6.0 * n as f64).sqrt();
        assert!(z.abs() < 4.0, "χ² z-score {z}");
        cov /= n as f64;
        let rel = (cov - closed).norm() / closed.norm();
        assert!(rel < 0.05, "sample vs closed-form covariance: {rel}");
        let mean_nees = nees / n as f64;
        assert!((mean_nees - 3.0).abs() < 0.1, "NEES {mean_nees}");
    }

    #[test]
    fn field_of_view_and_range() {
        let cfg = RangeBearingConfig {
            fov_deg: 90.0,
            fov_elevation_deg: 40.0,
            p_detect: 1.0,
            clutter_rate: 0.0,
            ..Default::default()
        };
        let mut r = stream_rng(1, Stream::Sensor);
        let p = Vector3::new(0.0, 0.0, 10.0);
        let targets = [
            Vector3::new(30.0, 5.0, 10.0),  // ahead: seen
            Vector3::new(-30.0, 0.0, 10.0), // behind: not seen
            Vector3::new(20.0, 30.0, 10.0), // 56° off the heading: not seen
            Vector3::new(70.0, 0.0, 10.0),  // beyond 60 m: not seen
            Vector3::new(20.0, 0.0, 30.0),  // 45° up: not seen
        ];
        for _ in 0..200 {
            let mut out = Vec::new();
            scan(&cfg, 0, &p, 0.0, &targets, &mut r, &mut out);
            assert_eq!(out.len(), 1);
            assert_eq!(out[0].source, Some(0));
        }
        // Heading π: the one behind is the one seen.
        let mut out = Vec::new();
        scan(
            &cfg,
            0,
            &p,
            std::f64::consts::PI,
            &targets,
            &mut r,
            &mut out,
        );
        assert_eq!(out.iter().map(|d| d.source).collect::<Vec<_>>(), [Some(1)]);
    }

    #[test]
    fn clutter_is_poisson_and_inside_the_sector() {
        let cfg = RangeBearingConfig {
            fov_deg: 120.0,
            fov_elevation_deg: 30.0,
            clutter_rate: 2.5,
            ..Default::default()
        };
        let mut r = stream_rng(2, Stream::Sensor);
        let p = Vector3::new(1.0, 2.0, 10.0);
        let yaw = 0.7;
        let scans = 4000;
        let (mut n, mut n2, mut near_half) = (0.0, 0.0, 0usize);
        let mut total = 0usize;
        for _ in 0..scans {
            let mut out = Vec::new();
            scan(&cfg, 3, &p, yaw, &[], &mut r, &mut out);
            let k = out.len() as f64;
            n += k;
            n2 += k * k;
            for d in &out {
                assert!(d.source.is_none() && d.drone == 3);
                let rbe = spherical(&(d.z - p));
                assert!(in_view(&cfg, &rbe, yaw), "{rbe:?}");
                total += 1;
                // Uniform in volume: P(r < R/2^(1/3)) = 1/2.
                if rbe[0] < cfg.max_range_m / 2f64.cbrt() {
                    near_half += 1;
                }
            }
        }
        let mean = n / scans as f64;
        let var = n2 / scans as f64 - mean * mean;
        assert!((mean - 2.5).abs() < 0.1, "mean {mean}");
        assert!((var - 2.5).abs() < 0.25, "variance {var}");
        let frac = near_half as f64 / total as f64;
        assert!((frac - 0.5).abs() < 0.02, "{frac}");
    }
}
