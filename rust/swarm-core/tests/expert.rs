//! The hybrid PSO-MPC expert in closed loop: schedule, return, safety, fallback, config.

use swarm_core::config::{MotionModel, ObstacleSpec, ObstaclesConfig};
use swarm_core::control::expert::{Ablation, Expert, ExpertConfig, Phase};
use swarm_core::env::Status;
use swarm_core::{ScenarioConfig, SwarmEnv};

mod common;
use common::episode;

fn with_obstacles(obs: Vec<ObstacleSpec>) -> ScenarioConfig {
    ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles: obs },
        ..ScenarioConfig::paper()
    }
}

fn cv(p: [f64; 3], v: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec {
        position_m: p,
        velocity_mps: v,
        motion: MotionModel::ConstantVelocity,
    }
}

#[test]
fn paper_scenario_both_variants_avoid_and_return_to_formation() {
    for ex in [
        ExpertConfig::paper(),
        ExpertConfig::adaptive(),
        ExpertConfig::adaptive_legacy(),
    ] {
        let (env, tr) = episode(ScenarioConfig::paper(), ex.clone(), 0);
        let m = env.metrics();
        let c = m.controller.clone().unwrap();
        assert_eq!(m.collisions, 0, "{:?}: {m:?}", ex.variant);
        assert_eq!(m.survivors, 12);
        assert!(m.min_obstacle_distance_continuous_m > 1.0);
        assert!(
            m.final_formation_rms_m < 0.5,
            "{:?}: final RMS {}",
            ex.variant,
            m.final_formation_rms_m
        );
        assert!(c.pso_runs > 0 && c.pso_runs < 80, "{}", c.pso_runs);
        assert_eq!(c.mpc_fallbacks, 0);
        assert!(
            !c.avoidance_periods_s.is_empty() && !c.avoidance_unfinished,
            "{:?}: {c:?}",
            ex.variant
        );
        // Δc is back to exactly 0 at the end, and the return happened.
        let last = tr.shift.len() - 3 * tr.n_groups;
        assert!(
            tr.shift[last..].iter().all(|&x| x == 0.0),
            "{:?}",
            &tr.shift[last..]
        );
        // With re-planning the shift has shrunk to 0 before the conflict is over: the return
        // then starts and ends in the same step (no Returning phase is recorded).
        assert!(tr.phase.contains(&(Phase::Returning as u8)) || ex.replan_interval_steps > 0);
        assert_eq!(*tr.phase.last().unwrap(), Phase::Cruise as u8);
        // Timing figures are there.
        assert!(
            c.control_step_us_median > 0.0 && c.mpc_solve_us_median > 0.0 && c.pso_us_median > 0.0
        );
    }
}

#[test]
fn paper_variant_climbs_at_once_on_the_trigger() {
    let (env, _) = episode(ScenarioConfig::paper(), ExpertConfig::paper(), 0);
    let c = env.metrics().controller.unwrap();
    assert_eq!(c.response_delay_s, Some(0.0));
}

#[test]
fn pso_runs_exactly_when_the_schedule_says() {
    // SPEC §4.1: on an obstacle's onset in the trigger zone, and on later in-zone steps where
    // the held plan's penalty is positive; never outside the zone; at most once per step.
    // (The d_trig schedule: the adaptive variant's time-to-conflict trigger and re-planning
    // are tested in expert_robust.rs.)
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive_legacy()] {
        let mut env = SwarmEnv::new(ScenarioConfig::paper(), 3).unwrap();
        env.reset(Some(3));
        let mut expert = Expert::new(ex.clone(), &env).unwrap();
        let mut was_in = [false; 2];
        let mut runs = 0;
        let mut actions = vec![0.0f32; 36];
        while env.status() == Status::Running {
            // The test's own trigger check, from the env state.
            let w = &env.world;
            let mut onset = false;
            let mut any = false;
            for (j, f) in w.filters.iter().enumerate() {
                let inside =
                    (0..12).any(|i| w.alive[i] && (w.pos[i] - f.position()).xy().norm() < 22.0);
                onset |= inside && !was_in[j];
                any |= inside;
                was_in[j] = inside;
            }
            actions.copy_from_slice(expert.act(&mut env).unwrap());
            let info = &expert.info;
            assert_eq!(info.onset, onset);
            if onset {
                assert!(info.pso_ran, "PSO must run on an onset");
            }
            if !any {
                assert!(!info.pso_ran, "PSO outside the trigger zone");
            }
            if info.pso_ran && !onset {
                assert!(
                    info.penalty_before > 0.0,
                    "PSO without a conflict of the held plan"
                );
            }
            if any && !info.pso_ran && info.phase == Phase::Avoiding as u8 {
                assert_eq!(
                    info.penalty_before, 0.0,
                    "conflict of the held plan left unresolved"
                );
            }
            runs += info.pso_ran as usize;
            env.step(&actions).unwrap();
        }
        assert_eq!(env.metrics().controller.unwrap().pso_runs, runs);
    }
}

#[test]
fn conflict_free_zone_entry_returns_exactly_zero_shift() {
    // An obstacle that enters the trigger zone but passes 15 m beside the swarm: PSO runs on
    // the onset and must return exactly Δc = 0 (particle 1), so the swarm keeps its slots.
    let cfg = with_obstacles(vec![cv([120.0, 15.0, 10.0], [-2.0, 0.0, 0.0])]);
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive()] {
        let (env, tr) = episode(cfg.clone(), ex.clone(), 0);
        let c = env.metrics().controller.unwrap();
        assert!(c.pso_runs >= 1);
        if ex.variant == swarm_core::control::expert::Variant::Paper {
            // Δc is horizontal; the paper's climb rule still lifts the front subgroup.
            assert!(tr.shift.chunks(3).all(|s| s[0] == 0.0 && s[1] == 0.0));
        } else {
            assert!(tr.shift.iter().all(|&x| x == 0.0));
            assert!(
                env.metrics().formation_rms_m < 1e-6,
                "{}",
                env.metrics().formation_rms_m
            );
        }
    }
}

#[test]
fn head_on_pso_finds_a_clearing_shift() {
    // An obstacle flying straight at the front subgroup along −x at cruise altitude.
    let cfg = with_obstacles(vec![cv([150.0, 0.0, 10.0], [-8.0, 0.0, 0.0])]);
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive()] {
        let mut env = SwarmEnv::new(cfg.clone(), 0).unwrap();
        env.reset(Some(0));
        let mut expert = Expert::new(ex.clone(), &env).unwrap();
        let mut checked = false;
        let mut actions = vec![0.0f32; 36];
        while env.status() == Status::Running {
            actions.copy_from_slice(expert.act(&mut env).unwrap());
            if expert.info.onset {
                assert!(expert.info.pso_ran);
                // The plan returned by PSO clears d_min over the horizon.
                assert_eq!(expert.info.penalty_after, 0.0, "{:?}", ex.variant);
                checked = true;
            }
            env.step(&actions).unwrap();
        }
        assert!(checked);
        // The paper variant clears the front subgroup only (eq. 7), so a head-on obstacle
        // that keeps flying hits the middle/rear subgroups; the adaptive variant avoids it.
        let m = env.metrics();
        match ex.variant {
            swarm_core::control::expert::Variant::Adaptive => assert_eq!(m.collisions, 0, "{m:?}"),
            swarm_core::control::expert::Variant::Paper => {
                let dead_front = (0..4).filter(|&i| !env.alive()[i]).count();
                assert_eq!(dead_front, 0, "the front subgroup is protected by eq. 7");
            }
        }
    }
}

#[test]
fn same_seed_same_episode() {
    let strip = |env: &SwarmEnv| {
        let mut m = env.metrics();
        if let Some(c) = m.controller.as_mut() {
            c.clear_timing();
        }
        m
    };
    let (a, ta) = episode(ScenarioConfig::random(), ExpertConfig::adaptive(), 4);
    let (b, tb) = episode(ScenarioConfig::random(), ExpertConfig::adaptive(), 4);
    assert_eq!(strip(&a), strip(&b));
    assert_eq!(ta.drones, tb.drones);
    assert_eq!(ta.shift, tb.shift);
}

#[test]
fn forced_solver_failure_applies_zero_and_is_counted() {
    let cfg = with_obstacles(vec![]);
    let mut env = SwarmEnv::new(cfg, 0).unwrap();
    env.reset(Some(0));
    let mut expert = Expert::new(ExpertConfig::adaptive(), &env).unwrap();
    expert.force_mpc_failure_for_test(true);
    let a = expert.act(&mut env).unwrap().to_vec();
    // In formation with no obstacle and no repulsion, u = 0 exactly.
    assert!(a.iter().all(|&x| x == 0.0), "{a:?}");
    env.step(&a).unwrap();
    assert_eq!(env.metrics().controller.unwrap().mpc_fallbacks, 12);
}

#[test]
fn ablations_run_and_repulsion_only_needs_no_mpc() {
    for ab in [
        Ablation::NoPrediction,
        Ablation::NoPso,
        Ablation::RepulsionOnly,
    ] {
        let ex = ExpertConfig {
            ablation: ab,
            ..ExpertConfig::adaptive()
        };
        let (env, _) = episode(ScenarioConfig::paper(), ex, 0);
        let c = env.metrics().controller.unwrap();
        match ab {
            Ablation::NoPso | Ablation::RepulsionOnly => assert_eq!(c.pso_runs, 0),
            _ => assert!(c.pso_runs > 0),
        }
        if ab == Ablation::RepulsionOnly {
            assert_eq!(c.mpc_solve_us_median, 0.0);
        }
    }
}

#[test]
fn bad_expert_configs_name_the_field() {
    let env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
    let cases: Vec<(ExpertConfig, &str)> = vec![
        (
            ExpertConfig {
                d_min_m: 0.0,
                ..Default::default()
            },
            "expert.d_min_m",
        ),
        (
            ExpertConfig {
                q_pos: f64::NAN,
                ..Default::default()
            },
            "expert.q_pos",
        ),
        (
            ExpertConfig {
                r: -1.0,
                ..Default::default()
            },
            "expert.r",
        ),
        (
            ExpertConfig {
                prediction_steps: 0,
                ..Default::default()
            },
            "expert.prediction_steps",
        ),
        (
            ExpertConfig {
                pso: swarm_core::control::pso::PsoParams {
                    particles: 0,
                    ..Default::default()
                },
                ..Default::default()
            },
            "expert.pso.particles",
        ),
        (
            ExpertConfig {
                shift_bounds_z_m: [3.0, 1.0],
                ..Default::default()
            },
            "expert.shift_bounds_z_m",
        ),
    ];
    for (c, field) in cases {
        let e = Expert::new(c, &env).err().expect("must be rejected");
        assert_eq!(e.field, field);
    }
    let mut zero_acc = ScenarioConfig::paper();
    zero_acc.swarm.max_acc = 0.0;
    let env0 = SwarmEnv::new(zero_acc, 0).unwrap();
    assert_eq!(
        Expert::new(ExpertConfig::adaptive(), &env0)
            .err()
            .unwrap()
            .field,
        "swarm.max_acc"
    );
}

#[test]
fn unparsable_expert_json_names_the_field() {
    for (json, field) in [
        (r#"{"mpc_solver": "osqp"}"#, "expert.mpc_solver"),
        (r#"{"mpc_solver": 3}"#, "expert.mpc_solver"),
        (r#"{"variant": "papr", "d_min_m": 2.0}"#, "expert.variant"),
        (r#"{"d_min_m": "two"}"#, "expert.d_min_m"),
        (r#"{"not_a_field": 1}"#, "expert.not_a_field"),
        (r#"{"pso": {"particles": -3}}"#, "expert.pso.particles"),
        (r#"{"pso": 5}"#, "expert.pso"),
        ("[1, 2]", "expert"),
        ("{", "expert"),
    ] {
        let e = ExpertConfig::from_json(json).expect_err(json);
        assert_eq!(e.field, field, "{json}: {e:?}");
    }
    // Valid JSON still parses (missing fields take their defaults).
    let ok = ExpertConfig::from_json(r#"{"mpc_solver": "clarabel"}"#).unwrap();
    assert_eq!(
        ok.mpc_solver,
        swarm_core::control::mpc::MpcSolverKind::Clarabel
    );
}

#[test]
fn experts_share_one_fast_mpc_model_when_it_fits() {
    use std::sync::Arc;
    let env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
    let a = Expert::new(ExpertConfig::adaptive(), &env).unwrap();
    let m = a.fast_model().expect("fast backend has a model").clone();
    // 12 drones of `a` plus the clone above.
    assert_eq!(Arc::strong_count(&m), 13);
    let b = Expert::new_sharing(ExpertConfig::paper(), &env, Some(&m)).unwrap();
    assert!(Arc::ptr_eq(b.fast_model().unwrap(), &m));
    assert_eq!(Arc::strong_count(&m), 25);
    // Different MPC weights: the model does not fit, a new one is built.
    let other = ExpertConfig {
        r: 0.2,
        ..ExpertConfig::adaptive()
    };
    let c = Expert::new_sharing(other, &env, Some(&m)).unwrap();
    assert!(!Arc::ptr_eq(c.fast_model().unwrap(), &m));
    // Clarabel has none.
    let cl = ExpertConfig {
        mpc_solver: swarm_core::control::mpc::MpcSolverKind::Clarabel,
        ..ExpertConfig::adaptive()
    };
    assert!(Expert::new_sharing(cl, &env, Some(&m))
        .unwrap()
        .fast_model()
        .is_none());
}

/// The paper planner's fitness with no front drone alive: a PSO run at a later onset has no
/// term (not the previous run's blocks over an empty term list, which indexed out of bounds).
#[test]
fn paper_pso_after_losing_the_front_subgroup_has_no_stale_terms() {
    // Two obstacles head-on, the second one entering the trigger zone well after the first.
    let cfg = with_obstacles(vec![
        cv([150.0, 0.0, 10.0], [-8.0, 0.0, 0.0]),
        cv([260.0, 5.0, 10.0], [-8.0, 0.0, 0.0]),
    ]);
    let mut env = SwarmEnv::new(cfg, 0).unwrap();
    env.reset(Some(0));
    let mut ex = Expert::new(ExpertConfig::paper(), &env).unwrap();
    let m = env.config().swarm.drones_per_group;
    let (mut killed, mut runs_after) = (false, 0);
    while env.status() == Status::Running {
        let acts = ex.act(&mut env).unwrap().to_vec();
        if killed && ex.info.pso_ran {
            runs_after += 1;
            assert_eq!(ex.fitness_terms(), 0);
            assert_eq!(ex.info.penalty_after, 0.0);
        }
        if !killed && ex.info.pso_ran && ex.fitness_terms() > 0 {
            // The front subgroup is lost right after a PSO run that built terms.
            env.world.alive[..m].fill(false);
            killed = true;
        }
        env.step(&acts).unwrap();
    }
    assert!(
        killed && runs_after > 0,
        "no PSO run after the front subgroup was lost"
    );
}
