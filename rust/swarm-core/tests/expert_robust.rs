//! The robustness mechanisms of the adaptive expert, by behaviour: the time-to-conflict trigger
//! fires at the step computed in closed form, the delay compensation undoes a known sensor
//! delay, the early release and the re-planning shorten the excursion, and with every field
//! off (or in the paper variant) nothing changes by a single bit.

use swarm_core::config::{MotionModel, ObstacleSpec, ObstaclesConfig};
use swarm_core::control::expert::{conflict_within, Expert, ExpertConfig, Phase, Trace};
use swarm_core::{ScenarioConfig, SwarmEnv};

mod common;
use common::episode;

/// One constant-velocity obstacle, no sensor noise (the filter then knows the velocity after
/// its second measurement, to rounding).
fn crossing(p: [f64; 3], v: [f64; 3], delay: usize) -> ScenarioConfig {
    let mut c = ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit {
            obstacles: vec![ObstacleSpec {
                position_m: p,
                velocity_mps: v,
                motion: MotionModel::ConstantVelocity,
            }],
        },
        ..ScenarioConfig::paper()
    };
    c.sensor.noise_sigma_m = 0.0;
    c.sensor.delay_steps = delay;
    c
}

fn first_trigger(env: &SwarmEnv) -> usize {
    env.report
        .first_trigger_k
        .expect("the obstacle must trigger")
}

/// The first step k ≥ 2 at which a drone still on its slot (every drone flies its slot
/// exactly before the first trigger: no noise, no disturbance, MPC at rest) and the true
/// obstacle are predicted to come within `dist` within `horizon` s.
fn closed_form_trigger(cfg: &ScenarioConfig, horizon: f64, dist: f64) -> usize {
    let env = SwarmEnv::new(cfg.clone(), 0).unwrap();
    let w = &env.world;
    let o = &cfg.obstacles;
    let ObstaclesConfig::Explicit { obstacles } = o else {
        unreachable!()
    };
    let p0 = nalgebra::Vector3::from(obstacles[0].position_m);
    let v = nalgebra::Vector3::from(obstacles[0].velocity_mps);
    let vrel = v - w.formation.cruise;
    (2..cfg.episode_steps)
        .find(|&k| {
            let t = k as f64 * cfg.ts;
            (0..w.n_drones())
                .any(|i| conflict_within(p0 + v * t - w.formation.slot(i, t), vrel, horizon, dist))
        })
        .unwrap()
}

#[test]
fn conflict_within_is_the_closed_form_closest_approach() {
    use nalgebra::Vector3;
    // Head-on at 25 m/s from 50 m with a 3 m offset: closest approach 3 m at t = 2 s.
    let rel = Vector3::new(50.0, 3.0, 0.0);
    let vrel = Vector3::new(-25.0, 0.0, 0.0);
    assert!(conflict_within(rel, vrel, 2.0, 3.01));
    assert!(!conflict_within(rel, vrel, 2.0, 2.99));
    // Within 1.9 s it only gets to 2.5 m + 3 m offset.
    assert!(!conflict_within(rel, vrel, 1.9, 3.9));
    assert!(conflict_within(rel, vrel, 1.9, 3.92));
    // Receding: the closest approach is now.
    assert!(!conflict_within(-rel, vrel, 10.0, 50.0));
    assert!(conflict_within(
        Vector3::zeros(),
        Vector3::zeros(),
        0.0,
        0.1
    ));
}

#[test]
fn time_to_conflict_trigger_fires_at_the_computed_step() {
    // A fast head-on crosser (10 m/s against the swarm's 15: 25 m/s closing) at the front
    // subgroup's altitude, coming from 150 m ahead of the front centre.
    let cfg = crossing([170.0, 0.3, 10.0], [-10.0, 0.0, 0.0], 0);
    for (t_trig, dconf) in [(2.0, 5.0), (3.0, 5.0), (2.5, 8.0)] {
        let ex = ExpertConfig {
            trigger_time_s: t_trig,
            trigger_conflict_distance_m: dconf,
            ..ExpertConfig::adaptive_legacy()
        };
        let (env, _) = episode(cfg.clone(), ex, 0);
        let want = closed_form_trigger(&cfg, t_trig, dconf);
        assert_eq!(first_trigger(&env), want, "T = {t_trig} s, D = {dconf} m");
        // Earlier than the 22 m disc: 25 m/s × T ≫ 22 m.
        assert!(want as f64 * 0.1 < (150.0 - 22.0 - 3.0) / 25.0);
    }
    // Off: the fixed 22 m horizontal disc (front drone at +3 m of the centre:
    // 170 − 10 t − (23 + 15 t) < 22 ⇔ t > 5.0 s).
    let (env, _) = episode(cfg.clone(), ExpertConfig::adaptive_legacy(), 0);
    let k = first_trigger(&env);
    assert!((50..=51).contains(&k), "d_trig onset at step {k}");
}

#[test]
fn delay_compensation_undoes_a_known_sensor_delay() {
    // With a 3-step delay, a 10 m/s obstacle's estimate lags 3 m: the trigger fires late.
    // Told the delay, the expert's trigger fires at the step of the delay-free sensor.
    let ex_on = ExpertConfig {
        trigger_time_s: 2.0,
        compensate_sensor_delay: true,
        ..ExpertConfig::adaptive_legacy()
    };
    let ex_off = ExpertConfig {
        compensate_sensor_delay: false,
        ..ex_on.clone()
    };
    let k_ref = first_trigger(
        &episode(
            crossing([170.0, 0.3, 10.0], [-10.0, 0.0, 0.0], 0),
            ex_off.clone(),
            0,
        )
        .0,
    );
    let delayed = crossing([170.0, 0.3, 10.0], [-10.0, 0.0, 0.0], 3);
    let k_off = first_trigger(&episode(delayed.clone(), ex_off, 0).0);
    let k_on = first_trigger(&episode(delayed.clone(), ex_on.clone(), 0).0);
    assert_eq!(k_on, k_ref, "compensated onset");
    assert!(k_off > k_ref, "uncompensated onset {k_off} vs {k_ref}");
    // And it keeps the crossing collision-free.
    let (env, _) = episode(delayed, ex_on, 0);
    assert_eq!(env.metrics().collisions, 0);
}

#[test]
fn release_and_replanning_shorten_the_excursion_on_the_paper_scenario() {
    let legacy = ExpertConfig::adaptive_legacy();
    let (env0, tr0) = episode(ScenarioConfig::paper(), legacy.clone(), 0);
    let first_return = |tr: &Trace| tr.phase.iter().position(|&p| p == Phase::Returning as u8);
    let (env1, tr1) = episode(
        ScenarioConfig::paper(),
        ExpertConfig {
            release_when_clear: true,
            ..legacy.clone()
        },
        0,
    );
    assert!(
        first_return(&tr1).unwrap() < first_return(&tr0).unwrap(),
        "release: return at {:?} vs {:?}",
        first_return(&tr1),
        first_return(&tr0)
    );
    let (env2, _) = episode(
        ScenarioConfig::paper(),
        ExpertConfig {
            replan_interval_steps: 5,
            ..legacy.clone()
        },
        0,
    );
    let (m0, m1, m2) = (env0.metrics(), env1.metrics(), env2.metrics());
    for m in [&m0, &m1, &m2] {
        assert_eq!(m.collisions, 0);
    }
    assert!(m1.formation_rms_m < m0.formation_rms_m);
    assert!(m2.formation_rms_m < m0.formation_rms_m);
    assert!(m2.controller.as_ref().unwrap().pso_runs > m0.controller.as_ref().unwrap().pso_runs);
}

/// Every bit of a trace.
fn bits(tr: &Trace) -> Vec<u64> {
    let mut v: Vec<u64> = [
        &tr.drones,
        &tr.accel,
        &tr.shift,
        &tr.estimates,
        &tr.min_obstacle_distance,
    ]
    .iter()
    .flat_map(|a| a.iter().map(|x| x.to_bits()))
    .collect();
    v.extend(tr.phase.iter().map(|&p| p as u64));
    v.extend(tr.pso_ran.iter().map(|&p| p as u64));
    v
}

#[test]
fn the_paper_variant_ignores_the_adaptive_fields() {
    let on = ExpertConfig {
        trigger_time_s: 3.0,
        uncertainty_margin_sigmas: 2.0,
        compensate_sensor_delay: true,
        release_when_clear: true,
        replan_interval_steps: 3,
        ..ExpertConfig::paper()
    };
    let off = ExpertConfig {
        trigger_time_s: 0.0,
        uncertainty_margin_sigmas: 0.0,
        compensate_sensor_delay: false,
        release_when_clear: false,
        replan_interval_steps: 0,
        ..ExpertConfig::paper()
    };
    for (sc, seed) in [
        (ScenarioConfig::hard(), 1_000_001u64),
        (ScenarioConfig::random(), 3),
    ] {
        let a = episode(sc.clone(), on.clone(), seed).1;
        let b = episode(sc, off.clone(), seed).1;
        assert!(bits(&a) == bits(&b), "seed {seed}");
    }
}

#[test]
fn zero_values_of_the_fields_are_the_legacy_adaptive_expert() {
    // The "off" values are the behaviour before the fields existed (the trace fixtures pin
    // `adaptive_legacy` to the recorded bits); each field alone changes the hard episode.
    let legacy = ExpertConfig::adaptive_legacy();
    let base = bits(&episode(ScenarioConfig::hard(), legacy.clone(), 1_000_035).1);
    let variants = [
        ExpertConfig {
            trigger_time_s: 3.0,
            ..legacy.clone()
        },
        ExpertConfig {
            uncertainty_margin_sigmas: 1.0,
            ..legacy.clone()
        },
        ExpertConfig {
            compensate_sensor_delay: true,
            ..legacy.clone()
        },
        ExpertConfig {
            release_when_clear: true,
            ..legacy.clone()
        },
        ExpertConfig {
            replan_interval_steps: 3,
            ..legacy.clone()
        },
    ];
    for ex in variants {
        let b = bits(&episode(ScenarioConfig::hard(), ex.clone(), 1_000_035).1);
        assert!(b != base, "{ex:?} changed nothing");
    }
}

#[test]
fn bad_values_name_the_field() {
    for (json, field) in [
        (r#"{"trigger_time_s": -1}"#, "expert.trigger_time_s"),
        (r#"{"trigger_time_s": 1e9}"#, "expert.trigger_time_s"),
        (
            r#"{"trigger_conflict_distance_m": 0}"#,
            "expert.trigger_conflict_distance_m",
        ),
        (
            r#"{"uncertainty_margin_sigmas": -0.5}"#,
            "expert.uncertainty_margin_sigmas",
        ),
        (
            r#"{"uncertainty_margin_sigmas": 11}"#,
            "expert.uncertainty_margin_sigmas",
        ),
        (
            r#"{"compensate_sensor_delay": 1}"#,
            "expert.compensate_sensor_delay",
        ),
        (
            r#"{"release_when_clear": "yes"}"#,
            "expert.release_when_clear",
        ),
        (
            r#"{"replan_interval_steps": -2}"#,
            "expert.replan_interval_steps",
        ),
        (
            r#"{"replan_interval_steps": 100000}"#,
            "expert.replan_interval_steps",
        ),
    ] {
        let e = ExpertConfig::from_json(json).unwrap_err();
        assert_eq!(e.field, field, "{json}: {e}");
    }
}

/// The adaptive variant's drone–drone repulsion (3 m by default) acts below
/// at most 0.9 × the formation's smallest nominal spacing (`clamp_repulsion_to_spacing`): an
/// octagon subgroup (sides 2·3·sin(π/8) ≈ 2.3 m) cruises in formation instead of being pushed
/// apart by its own spacing; unclamped, 30·(3 − 2.3) ≈ 21 m/s² pushes every neighbour pair.
#[test]
fn repulsion_does_not_push_a_tight_formation_apart() {
    let mut sc = ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles: vec![] },
        ..ScenarioConfig::paper()
    };
    sc.swarm.drones_per_group = 8;
    sc.validate().unwrap();
    let worst = |ex: ExpertConfig| {
        let mut env = SwarmEnv::new(sc.clone(), 0).unwrap();
        env.reset(Some(0));
        let t0 = env.world.time();
        let side = (env.world.formation.slot(0, t0) - env.world.formation.slot(1, t0)).norm();
        assert!(
            side < 2.5 && ex.repulsion_distance_m > side,
            "side {side} m"
        );
        let mut expert = Expert::new(ex, &env).unwrap();
        let mut actions = vec![0.0f32; 3 * env.n_drones()];
        let mut worst: f64 = 0.0;
        for _ in 0..60 {
            actions.copy_from_slice(expert.act(&mut env).unwrap());
            env.step(&actions).unwrap();
            let t = env.world.time();
            for i in 0..env.n_drones() {
                worst = worst.max((env.world.pos[i] - env.world.formation.slot(i, t)).norm());
            }
        }
        worst
    };
    let on = worst(ExpertConfig::adaptive());
    assert!(on < 0.05, "a drone left its slot by {on} m");
    let off = worst(ExpertConfig {
        clamp_repulsion_to_spacing: false,
        ..ExpertConfig::adaptive()
    });
    assert!(
        off > 0.5,
        "unclamped, the formation should be pushed apart: {off} m"
    );
}
