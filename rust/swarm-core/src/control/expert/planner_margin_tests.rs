//! The adaptive fitness's uncertainty and manoeuvre margins, by behaviour: a static obstacle
//! estimate 2.7 m above the path of drone 0 (the others pass ≥ 3 m away) is outside
//! d_min = 2.5 m, so without a margin the held (zero) plan has no penalty; with
//! k·σ the penalty is positive and grows with the filter's covariance.

use nalgebra::Vector3;

use super::*;
use crate::config::{ObstaclesConfig, ScenarioConfig};
use crate::sensing::kalman::CvKalman;

fn penalty(ex: &ExpertConfig, init_vel_std: f64, accel: f64, dz: f64) -> f64 {
    let sc = ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles: vec![] },
        ..ScenarioConfig::paper()
    };
    let mut w = World::new(sc.clone(), 0);
    // Drone 0 reaches x + 15 m in 1 s (l = 10); the estimate waits there, dz above it.
    let p = w.pos[0] + Vector3::new(15.0, 0.0, dz);
    w.filters = vec![CvKalman::new(p, sc.ts, 0.5, 0.05, init_vel_std)];
    let d = Dims::of(&sc);
    let (planner, mut s) = AnyPlanner::new(ex, d, 1);
    let acc = [Vector3::new(0.0, accel, 0.0)];
    let sit = Situation {
        cfg: ex,
        w: &w,
        k: 0,
        climb: 0.0,
        in_zone: &[true],
        delay: 0,
        accel: &acc,
        turn: &[0.0],
        anchor: &super::model_tests::anchors(&w),
    };
    if !planner.build_terms(&sit, &mut s) {
        return 0.0;
    }
    planner.plan_penalty(ex, &mut s)
}

#[test]
fn the_margin_grows_with_the_prediction_covariance() {
    let off = ExpertConfig::adaptive_legacy();
    let on = ExpertConfig {
        uncertainty_margin_sigmas: 1.0,
        ..off.clone()
    };
    assert_eq!(penalty(&off, 0.1, 0.0, 2.7), 0.0);
    assert!(
        penalty(&off, 0.1, 0.0, 2.3) > 0.0,
        "inside d_min it penalises"
    );
    let tight = penalty(&on, 0.1, 0.0, 2.7);
    let loose = penalty(&on, 1.0, 0.0, 2.7);
    assert!(tight > 0.0, "k·σ > 0.2 m at l = 10: {tight}");
    assert!(
        loose > tight,
        "larger covariance, larger margin: {loose} vs {tight}"
    );
    // Far beyond d_min + k·σ_max over N_p (σ(2.5 s) < 2 m with v_std = 0.1): exactly 0.
    assert_eq!(penalty(&on, 0.1, 0.0, 6.0), 0.0);
}

#[test]
fn the_manoeuvre_margin_grows_with_the_estimated_acceleration() {
    let off = ExpertConfig::adaptive_legacy();
    let on = ExpertConfig {
        manoeuvre_margin_gain: 1.0,
        manoeuvre_margin_max_m: 2.0,
        ..off.clone()
    };
    assert_eq!(
        penalty(&on, 0.1, 0.0, 2.7),
        0.0,
        "no acceleration, no margin"
    );
    // ½·a·t² at t = 1 s: 0.25 m for a = 0.5 m/s² (> 0.2 m: penalised), 1.5 m for a = 3.
    let small = penalty(&on, 0.1, 0.5, 2.7);
    let large = penalty(&on, 0.1, 3.0, 2.7);
    assert!(small > 0.0 && large > small, "{small} {large}");
    // The cap: beyond d_min + cap no term at any acceleration.
    assert_eq!(penalty(&on, 0.1, 100.0, 4.6), 0.0);
}

#[test]
fn the_closed_form_largest_eigenvalue_matches_nalgebra() {
    let mut x = 0.37_f64;
    let mut next = || {
        x = (x * 9301.0 + 49297.0) % 233280.0;
        x / 233280.0 - 0.5
    };
    for _ in 0..200 {
        let b = nalgebra::Matrix3::from_fn(|_, _| next());
        let a = b * b.transpose();
        let want = a.symmetric_eigenvalues().max();
        let got = sym3_max_eigenvalue(&a);
        assert!((got - want).abs() <= 1e-9 * (1.0 + want), "{got} vs {want}");
    }
    let d = nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, 4.0, 2.0));
    assert_eq!(sym3_max_eigenvalue(&d), 4.0);
}
