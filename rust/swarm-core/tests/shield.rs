//! Closed-loop and interface tests of the safety shield.

use nalgebra::Vector3;
use swarm_core::config::{MotionModel, ObstacleSpec, ObstaclesConfig};
use swarm_core::control::shield::{BatchShield, SafetyShield, ShieldConfig};
use swarm_core::env::batch::BatchEnv;
use swarm_core::env::Status;
use swarm_core::sensing::kalman::CvKalman;
use swarm_core::{ScenarioConfig, SwarmEnv};

/// The paper swarm with explicit obstacles.
fn scenario(obstacles: Vec<ObstacleSpec>) -> ScenarioConfig {
    ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles },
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

/// Runs one episode with zero proposals, shielded or not; returns (metrics, shield stats,
/// every filtered action of every step).
fn zero_episode(
    cfg: &ScenarioConfig,
    shield: Option<&mut SafetyShield>,
) -> (swarm_core::env::metrics::EpisodeMetrics, Vec<f32>) {
    let mut env = SwarmEnv::new(cfg.clone(), 7).unwrap();
    env.reset(Some(7));
    let zero = vec![0.0f32; 3 * env.n_drones()];
    let mut all = Vec::new();
    let mut shield = shield;
    while env.status() == Status::Running {
        let a = match shield.as_deref_mut() {
            Some(s) => s.filter(&env, &zero).unwrap().to_vec(),
            None => zero.clone(),
        };
        all.extend_from_slice(&a);
        env.step(&a).unwrap();
    }
    (env.metrics(), all)
}

/// Head-on obstacles and crossings through drones' straight-line paths.
fn constructed_crossings() -> Vec<ScenarioConfig> {
    let env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
    let p0 = env.world.pos[0];
    let p5 = env.world.pos[5];
    vec![
        // A static obstacle dead ahead of drone 0 (and of the drones flying in its line).
        scenario(vec![cv([p0.x + 60.0, p0.y, p0.z], [0.0, 0.0, 0.0])]),
        // An obstacle flying head-on at drone 0 at 5 m/s.
        scenario(vec![cv([p0.x + 90.0, p0.y, p0.z], [-5.0, 0.0, 0.0])]),
        // A crossing at 6 m/s timed to hit drone 5 at t = 4 s (y reached at x_5(4 s)).
        scenario(vec![cv([p5.x + 60.0, p5.y - 24.0, p5.z], [0.0, 6.0, 0.0])]),
        // Two at once, from both sides, slightly above and below.
        scenario(vec![
            cv([p0.x + 75.0, p0.y + 30.0, p0.z + 0.3], [0.0, -6.0, 0.0]),
            cv([p5.x + 45.0, p5.y - 15.0, p5.z - 0.3], [0.0, 5.0, 0.0]),
        ]),
    ]
}

#[test]
fn zero_proposal_with_shield_avoids_contacts_the_unshielded_loop_has() {
    for (k, cfg) in constructed_crossings().iter().enumerate() {
        let (m0, _) = zero_episode(cfg, None);
        assert!(
            m0.collisions > 0,
            "case {k}: the unshielded loop must collide"
        );
        let mut s = SafetyShield::new(ShieldConfig::default()).unwrap();
        let (m1, acts) = zero_episode(cfg, Some(&mut s));
        assert_eq!(m1.collisions, 0, "case {k}: shielded contacts {m1:?}");
        assert!(m1.min_obstacle_distance_continuous_m > cfg.safety_radius_m);
        let st = s.stats();
        assert!(st.interventions > 0 && st.solves > 0, "case {k}: {st:?}");
        // Every action the shield returns respects eq. 12 exactly (normalised units).
        for a in acts.chunks(3) {
            let (x, y, z) = (a[0] as f64, a[1] as f64, a[2] as f64);
            assert!((x * x + y * y).sqrt() <= 1.0, "{a:?}");
            assert!(z.abs() <= 1.0, "{a:?}");
        }
    }
}

#[test]
fn shield_is_deterministic() {
    let cfg = &constructed_crossings()[3];
    let mut s1 = SafetyShield::new(ShieldConfig::default()).unwrap();
    let mut s2 = SafetyShield::new(ShieldConfig::default()).unwrap();
    let (m1, a1) = zero_episode(cfg, Some(&mut s1));
    let (m2, a2) = zero_episode(cfg, Some(&mut s2));
    assert_eq!(a1, a2);
    assert_eq!(m1, m2);
    assert_eq!(s1.stats(), s2.stats());
}

#[test]
fn decisions_use_the_filter_estimates_not_the_truth() {
    // A step where the shield intervenes on the static head-on obstacle.
    let cfg = &constructed_crossings()[0];
    let mut env = SwarmEnv::new(cfg.clone(), 1).unwrap();
    env.reset(Some(1));
    let zero = vec![0.0f32; 36];
    let mut s = SafetyShield::new(ShieldConfig::default()).unwrap();
    while !s.filter(&env, &zero).unwrap().iter().any(|&x| x != 0.0) {
        env.step(&zero).unwrap();
    }
    let base = s.filter(&env, &zero).unwrap().to_vec();
    // Moving the true obstacle changes nothing.
    let mut moved = env.clone();
    moved.world.obstacles[0].pos += Vector3::new(0.0, 5.0, 3.0);
    assert_eq!(s.filter(&moved, &zero).unwrap(), &base[..]);
    // Moving the estimate (a filter re-initialised 5 m to the side, zero velocity: same as
    // the truth's) changes the decision.
    let mut est = env.clone();
    let f = &cfg.filter;
    est.world.filters[0] = CvKalman::new(
        env.world.filters[0].position() + Vector3::new(0.0, 5.0, 0.0),
        cfg.ts,
        f.process_noise,
        0.0,
        0.0,
    );
    assert_ne!(s.filter(&est, &zero).unwrap(), &base[..]);
}

#[test]
fn batch_shield_equals_one_shield_per_world() {
    let cfg = ScenarioConfig::random();
    let seeds = [0u64, 1, 2, 5, 8];
    let mut b = BatchEnv::new(&cfg, &seeds).unwrap();
    let mut bs = BatchShield::new(&ShieldConfig::default(), &b).unwrap();
    let mut singles: Vec<SwarmEnv> = seeds
        .iter()
        .map(|&s| {
            let mut e = SwarmEnv::new(cfg.clone(), s).unwrap();
            e.reset(Some(s));
            e
        })
        .collect();
    let mut ss: Vec<SafetyShield> = seeds
        .iter()
        .map(|_| SafetyShield::new(ShieldConfig::default()).unwrap())
        .collect();
    let zero = vec![0.0f32; 3 * b.rows()];
    'outer: for par in [false, true] {
        bs.set_parallel(par);
        for _ in 0..70 {
            let out = bs.filter(&b, &zero).unwrap().to_vec();
            for (e, (env, s)) in singles.iter_mut().zip(ss.iter_mut()).enumerate() {
                let a = s.filter(env, &zero[..36]).unwrap().to_vec();
                assert_eq!(&out[e * 36..(e + 1) * 36], &a[..]);
                assert_eq!(&bs.intervened()[e * 12..(e + 1) * 12], s.intervened());
                env.step(&a).unwrap();
            }
            b.step(&out).unwrap();
            if (0..seeds.len()).any(|e| b.ended(e))
                || singles.iter().any(|e| e.status() != Status::Running)
            {
                break 'outer;
            }
        }
    }
    let total: u64 = ss.iter().map(|s| s.stats().decisions).sum();
    assert_eq!(bs.stats().decisions, total);
    assert!(total >= 12 * 5 * 120, "the worlds ran: {total}");
    assert!(
        bs.stats().interventions > 0,
        "the test must exercise interventions"
    );
    assert!(bs.filter(&b, &zero[..10]).is_err());
}
