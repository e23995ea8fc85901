//! The expert's quadrotor settings (`quadrotor_lag_s`, `quadrotor_r`): nothing on the point
//! mass, the plain MPC when off, and closed-loop episodes on the `quadrotor` preset.

mod common;

use common::{assert_same_trace, episode};
use swarm_core::control::expert::ExpertConfig;
use swarm_core::ScenarioConfig;

#[test]
fn the_quadrotor_settings_leave_the_point_mass_bit_identical() {
    let other = ExpertConfig {
        quadrotor_lag_s: 0.3,
        quadrotor_r: 5.0,
        ..ExpertConfig::adaptive()
    };
    for seed in [3, 11] {
        let (_, a) = episode(ScenarioConfig::random(), ExpertConfig::adaptive(), seed);
        let (_, b) = episode(ScenarioConfig::random(), other.clone(), seed);
        assert_same_trace(&a, &b, &format!("random seed {seed}"));
    }
}

#[test]
fn the_defaults_act_on_the_quadrotor_and_the_other_variants_keep_the_plain_mpc() {
    // Off (no lag, quadrotor_r = r) flies differently from the defaults on the quadrotor.
    let off = ExpertConfig {
        quadrotor_lag_s: 0.0,
        quadrotor_r: ExpertConfig::adaptive().r,
        ..ExpertConfig::adaptive()
    };
    let (_, a) = episode(ScenarioConfig::quadrotor(), off, 5);
    let (_, b) = episode(ScenarioConfig::quadrotor(), ExpertConfig::adaptive(), 5);
    assert_ne!(
        a.accel, b.accel,
        "the defaults change the quadrotor's commands"
    );
    assert_eq!(ExpertConfig::paper().quadrotor_lag_s, 0.0);
    assert_eq!(ExpertConfig::paper().quadrotor_r, ExpertConfig::paper().r);
    assert_eq!(ExpertConfig::adaptive_legacy().quadrotor_lag_s, 0.0);
}

#[test]
fn the_adaptive_expert_flies_the_quadrotor_preset_without_contact() {
    for seed in [1, 2, 3, 4] {
        let (env, _) = episode(ScenarioConfig::quadrotor(), ExpertConfig::adaptive(), seed);
        let m = env.metrics();
        assert_eq!(
            m.obstacle_collisions + m.drone_collisions + m.out_of_bounds,
            0,
            "seed {seed}"
        );
        assert!(m.min_obstacle_distance_continuous_m > 1.0, "seed {seed}");
    }
}

#[test]
fn bad_quadrotor_settings_name_their_field() {
    for (cfg, field) in [
        (
            ExpertConfig {
                quadrotor_lag_s: -0.1,
                ..ExpertConfig::adaptive()
            },
            "expert.quadrotor_lag_s",
        ),
        (
            ExpertConfig {
                quadrotor_r: 0.0,
                ..ExpertConfig::adaptive()
            },
            "expert.quadrotor_r",
        ),
        (
            ExpertConfig {
                quadrotor_r: f64::NAN,
                ..ExpertConfig::adaptive()
            },
            "expert.quadrotor_r",
        ),
    ] {
        assert_eq!(cfg.validate().unwrap_err().field, field);
    }
}
