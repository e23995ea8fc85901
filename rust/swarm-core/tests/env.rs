//! Whole-episode behaviour of the environment core.

use swarm_core::config::{ObstaclesConfig, ScenarioConfig};
use swarm_core::env::{Cause, Status, SwarmEnv};

fn zero_rollout(cfg: ScenarioConfig, seed: u64) -> SwarmEnv {
    let mut env = SwarmEnv::new(cfg, seed).unwrap();
    env.reset(Some(seed));
    let a = vec![0.0f32; 3 * env.n_drones()];
    while env.status() == Status::Running {
        env.step(&a).unwrap();
    }
    env
}

#[test]
fn coasting_swarm_stays_in_formation_and_meets_the_obstacles() {
    // Zero action: every drone cruises at v_c exactly in its slot; the paper's obstacles are
    // placed to cross the front subgroup's path, so without avoidance a front drone is hit.
    let env = zero_rollout(ScenarioConfig::paper(), 0);
    let m = env.metrics();
    assert!(m.obstacle_collisions >= 1, "{m:?}");
    assert!(m.min_obstacle_distance_continuous_m < 1.0);
    assert!(m.min_obstacle_distance_continuous_m <= m.min_obstacle_distance_m);
    assert!(m.formation_rms_m < 1e-9, "{}", m.formation_rms_m);
    assert!(
        m.kf_prediction_rmse_m > 0.0 && m.kf_prediction_rmse_m < 1.0,
        "{}",
        m.kf_prediction_rmse_m
    );
    assert_eq!(
        m.survivors + m.obstacle_collisions + m.drone_collisions + m.out_of_bounds,
        12
    );
    // The front subgroup is the one that is hit.
    let dead: Vec<usize> = (0..12).filter(|&i| !env.alive()[i]).collect();
    assert!(dead.iter().all(|&i| i < 4), "{dead:?}");
}

#[test]
fn without_obstacles_nothing_happens_and_the_episode_truncates() {
    let mut cfg = ScenarioConfig::paper();
    cfg.obstacles = ObstaclesConfig::Explicit { obstacles: vec![] };
    let mut env = SwarmEnv::new(cfg, 1).unwrap();
    env.reset(None);
    let a = vec![0.0f32; 36];
    for k in 1..=160 {
        env.step(&a).unwrap();
        let done = env.status() == Status::Done;
        assert_eq!(done, k == 160);
        assert!(env.terminated().iter().all(|t| !t));
        assert_eq!(env.truncated().iter().all(|&t| t), k == 160);
    }
    assert!(
        env.step(&a).is_err(),
        "stepping a finished episode is an error"
    );
    let m = env.metrics();
    assert_eq!(m.survivors, 12);
    assert_eq!(m.steps, 160);
    assert!(m.min_obstacle_distance_m.is_infinite());
}

#[test]
fn same_seed_same_episode_and_state_roundtrip_continues_identically() {
    let cfg = ScenarioConfig::random();
    let run = |seed: u64, split: Option<usize>| {
        let mut env = SwarmEnv::new(cfg.clone(), 99).unwrap();
        env.reset(Some(seed));
        let mut trace = Vec::new();
        let mut k = 0;
        while env.status() == Status::Running {
            if Some(k) == split {
                env = SwarmEnv::from_state_bytes(&env.to_state_bytes()).unwrap();
            }
            // Deterministic, non-trivial actions that make drones crash now and then.
            let a: Vec<f32> = (0..36)
                .map(|j| (((k * 37 + j * 11) % 17) as f32 / 8.0) - 1.0)
                .collect();
            env.step(&a).unwrap();
            trace.push((
                env.observations().to_vec(),
                env.rewards().to_vec(),
                env.terminated().to_vec(),
            ));
            k += 1;
        }
        (trace, env.metrics())
    };
    let (a, ma) = run(5, None);
    let (b, mb) = run(5, Some(40));
    assert_eq!(a, b);
    assert_eq!(ma, mb);
    let (c, _) = run(6, None);
    assert_ne!(a, c);
}

#[test]
fn state_roundtrips_before_reset_and_without_obstacles() {
    // Infinite minimum distances (nothing measured yet) must survive the round trip.
    let mut cfg = ScenarioConfig::paper();
    cfg.obstacles = ObstaclesConfig::Explicit { obstacles: vec![] };
    for mut env in [
        SwarmEnv::new(cfg.clone(), 1).unwrap(),
        SwarmEnv::new(ScenarioConfig::random(), 2).unwrap(),
    ] {
        let back = SwarmEnv::from_state_bytes(&env.to_state_bytes()).unwrap();
        assert_eq!(back.to_state_bytes(), env.to_state_bytes());
        env.reset(None);
        env.step(&[0.0; 36]).unwrap();
        let back = SwarmEnv::from_state_bytes(&env.to_state_bytes()).unwrap();
        assert_eq!(back.metrics(), env.metrics());
    }
}

#[test]
fn reset_without_seed_continues_the_sequence() {
    let cfg = ScenarioConfig::random();
    let mut e1 = SwarmEnv::new(cfg.clone(), 3).unwrap();
    e1.reset(Some(3));
    let first = e1.episode_seed();
    e1.reset(None);
    let second = e1.episode_seed();
    assert_ne!(first, second);
    let mut e2 = SwarmEnv::new(cfg, 3).unwrap();
    e2.reset(None); // never seeded: uses the constructor's seed
    assert_eq!(e2.episode_seed(), first);
    e2.reset(None);
    assert_eq!(e2.episode_seed(), second);
}

#[test]
fn bad_actions_are_errors_and_do_not_change_the_state() {
    let mut env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
    let a = vec![0.0f32; 36];
    assert!(env.step(&a).is_err(), "step before reset");
    env.reset(Some(0));
    let before = env.to_state_bytes();
    assert!(env.step(&a[..35]).is_err());
    let mut bad = a.clone();
    bad[3 * 7 + 1] = f32::NAN;
    let err = env.step(&bad).unwrap_err();
    assert!(err.to_string().contains("drone_7"), "{err}");
    assert_eq!(env.to_state_bytes(), before);
    // Large finite values are clipped, not errors.
    env.step(&[1e30f32; 36]).unwrap();
}

#[test]
fn drone_collisions_terminate_both_drones() {
    // Push drone 1 (left slot of the front diamond) towards drone 3 (right slot).
    let mut env = SwarmEnv::new(
        ScenarioConfig {
            obstacles: ObstaclesConfig::Explicit { obstacles: vec![] },
            ..ScenarioConfig::paper()
        },
        0,
    )
    .unwrap();
    env.reset(Some(0));
    let mut hit = false;
    for _ in 0..40 {
        let mut a = vec![0.0f32; 36];
        a[3 + 1] = -1.0;
        a[3 * 3 + 1] = 1.0;
        env.step(&a).unwrap();
        if env.terminated()[1] {
            assert!(env.terminated()[3]);
            assert_eq!(env.causes()[1], Cause::DroneCollision);
            hit = true;
            break;
        }
    }
    assert!(hit);
    assert_eq!(env.metrics().drone_collisions, 2);
}
