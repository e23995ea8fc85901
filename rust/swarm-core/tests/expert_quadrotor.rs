//! The expert's quadrotor settings (`quadrotor_lag_s`, `quadrotor_r`, `quadrotor_shield`):
//! nothing on the point mass, the plain MPC when off, and closed-loop episodes on the
//! `quadrotor` preset.

mod common;

use common::{assert_same_trace, bits, episode};
use swarm_core::control::expert::ExpertConfig;
use swarm_core::control::shield::ShieldConfig;
use swarm_core::{ScenarioConfig, SwarmEnv};

#[test]
fn the_quadrotor_settings_leave_the_point_mass_bit_identical() {
    let other = ExpertConfig {
        quadrotor_lag_s: 0.3,
        quadrotor_r: 5.0,
        quadrotor_shield: None,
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
    assert!(ExpertConfig::paper().quadrotor_shield.is_none());
    assert!(ExpertConfig::adaptive_legacy().quadrotor_shield.is_none());
    let sh = ExpertConfig::adaptive().quadrotor_shield.unwrap();
    assert!(
        sh.actuator_lag_s > 0.0,
        "the default shield models the flight controller's lag"
    );
}

#[test]
fn the_shield_stage_keeps_a_quadrotor_survey_contact_away() {
    // Tuning seed 2,124,048 of the quadrotor preset (docs/results/quadrotor/
    // survey_2110000_20000.json): without the shield stage drone 0 touches obstacle 0 while
    // the plan swings from a climb to the other side with the obstacle 9 m away; with it the
    // drone keeps clear. A regression test of the stage, not a rate.
    let off = ExpertConfig {
        quadrotor_shield: None,
        ..ExpertConfig::adaptive()
    };
    let (env, _) = episode(ScenarioConfig::quadrotor(), off, 2_124_048);
    assert!(
        env.metrics().obstacle_collisions > 0,
        "the contact without the shield"
    );
    let (env, _) = episode(
        ScenarioConfig::quadrotor(),
        ExpertConfig::adaptive(),
        2_124_048,
    );
    let m = env.metrics();
    assert_eq!(m.obstacle_collisions + m.drone_collisions, 0);
    assert!(
        m.min_obstacle_distance_continuous_m > 1.5,
        "{}",
        m.min_obstacle_distance_continuous_m
    );
}

#[test]
fn the_trace_holds_the_commands_the_shield_stage_sent() {
    // On seed 2,124,048 the stage changes the commands (it turns the contact above into a
    // miss). The trace's accelerations, replayed open loop on a fresh env, must fly the
    // recorded episode bit for bit: they are what the env was sent, not the proposals.
    let seed = 2_124_048;
    let cfg = ScenarioConfig::quadrotor();
    let (_, tr) = episode(cfg.clone(), ExpertConfig::adaptive(), seed);
    // (The stage acts on this seed: without it the same expert flies other commands.)
    let off = ExpertConfig {
        quadrotor_shield: None,
        ..ExpertConfig::adaptive()
    };
    let (_, plain) = episode(cfg.clone(), off, seed);
    assert_ne!(
        bits(&plain.drones),
        bits(&tr.drones),
        "the stage changed nothing"
    );
    let mut env = SwarmEnv::new(cfg.clone(), seed).unwrap();
    env.reset(Some(seed));
    let n = env.n_drones();
    let (ma, mz) = (cfg.swarm.max_acc, cfg.swarm.max_acc_z);
    for k in 0..tr.steps {
        let pos: Vec<f64> = env
            .world
            .pos
            .iter()
            .flat_map(|p| p.iter().copied())
            .collect();
        assert_eq!(
            bits(&pos),
            bits(&tr.drones[3 * n * k..3 * n * (k + 1)]),
            "step {k}"
        );
        let a: Vec<f32> = (0..3 * n)
            .map(|j| (tr.accel[3 * n * k + j] / if j % 3 == 2 { mz } else { ma }) as f32)
            .collect();
        env.step(&a).unwrap();
    }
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
fn the_escape_search_passes_an_obstacle_the_proposals_side_cannot() {
    // Tuning seed 2,422,494 (docs/results/quadrotor/survey_2400000_100000.json): with the
    // default stage drone 3 climbs at its limit into obstacle 1, whose escape is below, and the
    // shield's QP stays infeasible on the climbing side; with `escape_search` it passes.
    let (env, _) = episode(
        ScenarioConfig::quadrotor(),
        ExpertConfig::adaptive(),
        2_422_494,
    );
    assert!(
        env.metrics().obstacle_collisions > 0,
        "the contact of the survey"
    );
    let mut escape = ExpertConfig::adaptive();
    escape.quadrotor_shield.as_mut().unwrap().escape_search = true;
    let (env, _) = episode(ScenarioConfig::quadrotor(), escape, 2_422_494);
    let m = env.metrics();
    assert_eq!(m.obstacle_collisions + m.drone_collisions, 0);
    assert!(!ShieldConfig::default().escape_search, "off by default");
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
        (
            ExpertConfig {
                quadrotor_shield: Some(ShieldConfig {
                    horizon_steps: 1,
                    ..ShieldConfig::default()
                }),
                ..ExpertConfig::adaptive()
            },
            "expert.quadrotor_shield.horizon_steps",
        ),
        (
            ExpertConfig {
                quadrotor_shield: Some(ShieldConfig {
                    actuator_lag_s: f64::INFINITY,
                    ..ShieldConfig::default()
                }),
                ..ExpertConfig::adaptive()
            },
            "expert.quadrotor_shield.actuator_lag_s",
        ),
    ] {
        assert_eq!(cfg.validate().unwrap_err().field, field);
    }
}
