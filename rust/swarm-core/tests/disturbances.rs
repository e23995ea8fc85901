//! Disturbances (wind, measurement dropouts and delay), the `hard` generator and the
//! per-encounter metrics, against closed forms.

use nalgebra::Vector3;
use swarm_core::config::{ObstacleSpec, ObstaclesConfig, RandomObstaclesConfig, WindConfig};
use swarm_core::sensing::kalman::CvKalman;
use swarm_core::world::dynamics::closed_form;
use swarm_core::world::World;
use swarm_core::{ScenarioConfig, SwarmEnv};

fn no_obstacles() -> ScenarioConfig {
    ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles: vec![] },
        ..ScenarioConfig::paper()
    }
}

fn one_obstacle(v: [f64; 3]) -> ScenarioConfig {
    ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit {
            obstacles: vec![ObstacleSpec {
                position_m: [75.0, -19.0, 10.0],
                velocity_mps: v,
                motion: swarm_core::config::MotionModel::ConstantVelocity,
            }],
        },
        ..ScenarioConfig::paper()
    }
}

#[test]
fn constant_wind_drifts_the_swarm_by_the_closed_form() {
    let w = [0.3, -0.2, 0.1];
    let mut cfg = no_obstacles();
    cfg.wind.constant_mps2 = w;
    let mut env = SwarmEnv::new(cfg, 0).unwrap();
    env.reset(Some(0));
    let n = env.n_drones();
    let p0: Vec<_> = env.world.pos.clone();
    let v0 = env.world.formation.cruise;
    for k in 1..=100 {
        env.step(&vec![0.0; 3 * n]).unwrap();
        for (i, p0_i) in p0.iter().enumerate() {
            let (p, v) = closed_form(*p0_i, v0, Vector3::from(w), k, 0.1);
            assert!((env.world.pos[i] - p).norm() < 1e-9, "k={k} drone {i}");
            assert!((env.world.vel[i] - v).norm() < 1e-12);
            // The control input stays what was commanded: the wind is external.
            assert_eq!(env.world.applied[i], Vector3::zeros());
        }
    }
    // 10 s of 0.3 m/s² along x: ½·a·t² less the discretisation's ½·a·Ts·t = 14.85 m.
    let drift = env.world.pos[0].x - (p0[0].x + v0.x * 10.0);
    assert!(
        (drift - 0.3 * 0.1 * 0.1 * 100.0 * 99.0 / 2.0).abs() < 1e-9,
        "{drift}"
    );
}

#[test]
fn gust_is_an_ou_process_with_the_configured_stationary_variance() {
    let sigma = [0.5, 0.2, 0.1];
    let tau = 1.5;
    let mut cfg = no_obstacles();
    cfg.wind.gust_sigma_mps2 = sigma;
    cfg.wind.gust_time_constant_s = tau;
    let phi = (-0.1f64 / tau).exp();
    let (mut s2, mut lag) = ([0.0; 3], [0.0; 3]);
    let mut n = 0usize;
    let zero = vec![Vector3::zeros(); 12];
    // Many short episodes: g(0) is drawn from the stationary law, so every sample counts.
    for seed in 0..400u64 {
        let mut w = World::new(cfg.clone(), seed);
        let mut prev = w.disturbance.gust;
        for _ in 0..200 {
            let v_before = w.vel[0];
            let g = w.disturbance.gust;
            w.step(&zero);
            // The drone's velocity changes by exactly Ts·g over the step.
            assert!((w.vel[0] - v_before - g * 0.1).norm() < 1e-12);
            let now = w.disturbance.gust;
            for a in 0..3 {
                s2[a] += now[a] * now[a];
                lag[a] += now[a] * prev[a];
            }
            prev = now;
            n += 1;
        }
    }
    for a in 0..3 {
        let var = s2[a] / n as f64;
        let rho = lag[a] / s2[a];
        assert!(
            (var / (sigma[a] * sigma[a]) - 1.0).abs() < 0.05,
            "axis {a}: variance {var} vs {}",
            sigma[a] * sigma[a]
        );
        assert!(
            (rho - phi).abs() < 0.01,
            "axis {a}: lag-1 correlation {rho} vs φ = {phi}"
        );
    }
}

#[test]
fn disturbances_draw_from_their_own_streams() {
    // Wind, dropouts and delay change neither the obstacle paths nor the sensor noise draws.
    let base = ScenarioConfig::random();
    let mut dist = base.clone();
    dist.wind = WindConfig {
        constant_mps2: [0.1, 0.0, 0.0],
        random_horizontal_mps2: [0.0, 0.5],
        gust_sigma_mps2: [0.3, 0.3, 0.1],
        gust_time_constant_s: 2.0,
    };
    dist.sensor.dropout_probability = 0.2;
    dist.sensor.dropout_mean_steps = 2.0;
    for seed in 0..20 {
        let mut a = World::new(base.clone(), seed);
        let mut b = World::new(dist.clone(), seed);
        assert_eq!(a.obstacles, b.obstacles);
        let zero = vec![Vector3::zeros(); 12];
        for _ in 0..80 {
            a.step(&zero);
            b.step(&zero);
            assert_eq!(a.obstacles, b.obstacles);
            for (j, lost) in b.disturbance.dropped.iter().enumerate() {
                if !lost {
                    assert_eq!(a.measurements[j], b.measurements[j]);
                }
            }
        }
        assert_ne!(a.pos, b.pos, "the wind moved the drones");
    }
    // Off by default: the default configuration keeps no disturbance state.
    let w = World::new(ScenarioConfig::random(), 3);
    assert!(w.disturbance.dropped.is_empty() && w.disturbance.history.is_empty());
    assert_eq!(w.disturbance.wind(), Vector3::zeros());
}

#[test]
fn a_dropout_lets_the_filter_only_predict_and_its_covariance_grow() {
    let mut cfg = one_obstacle([0.0, 6.0, 0.0]);
    cfg.sensor.dropout_probability = 1.0;
    cfg.sensor.dropout_mean_steps = 1e9;
    let mut w = World::new(cfg.clone(), 4);
    // The reference: the same initial filter, predicting only.
    let mut reference = w.filters[0].clone();
    let zero = vec![Vector3::zeros(); 12];
    let mut prev_var = w.filters[0].covariance()[(1, 1)];
    let z0 = w.measurements[0];
    for _ in 0..30 {
        w.step(&zero);
        reference.predict();
        assert!(w.disturbance.dropped[0]);
        assert_eq!(&w.filters[0], &reference);
        let var = w.filters[0].covariance()[(1, 1)];
        assert!(var > prev_var, "position variance must grow while lost");
        prev_var = var;
        assert_eq!(w.measurements[0], z0, "no new measurement is delivered");
    }

    // Bursts: the long-run lost fraction is p·L/(1 + p·L) and bursts last L on average.
    let (p, l) = (0.1, 3.0);
    cfg.sensor.dropout_probability = p;
    cfg.sensor.dropout_mean_steps = l;
    let (mut lost, mut total, mut bursts) = (0usize, 0usize, 0usize);
    for seed in 0..200 {
        let mut w = World::new(cfg.clone(), seed);
        let mut was = false;
        for _ in 0..150 {
            w.step(&zero);
            let d = w.disturbance.dropped[0];
            lost += d as usize;
            bursts += (d && !was) as usize;
            was = d;
            total += 1;
        }
    }
    let frac = lost as f64 / total as f64;
    let expect = p * l / (1.0 + p * l);
    assert!(
        (frac - expect).abs() < 0.02,
        "lost fraction {frac} vs {expect}"
    );
    let mean_len = lost as f64 / bursts as f64;
    assert!((mean_len - l).abs() < 0.25, "mean burst {mean_len} vs {l}");
}

#[test]
fn a_delay_makes_the_estimate_lag_by_d_ts_v() {
    let v = [0.0, 6.0, 0.0];
    for d in [0usize, 1, 3, 7] {
        let mut cfg = one_obstacle(v);
        cfg.sensor.noise_sigma_m = 0.0;
        cfg.filter.process_noise = 0.01;
        cfg.sensor.delay_steps = d;
        let mut w = World::new(cfg, 0);
        let zero = vec![Vector3::zeros(); 12];
        // The first measurement is the straight-line past p(0) − d·Ts·v.
        let p0 = Vector3::new(75.0, -19.0, 10.0);
        assert!((w.measurements[0] - (p0 - Vector3::from(v) * (d as f64 * 0.1))).norm() < 1e-12);
        for k in 1..=80usize {
            w.step(&zero);
            let truth_then = p0 + Vector3::from(v) * ((k as f64 - d as f64) * 0.1);
            assert!(
                (w.measurements[0] - truth_then).norm() < 1e-9,
                "d={d} k={k}"
            );
        }
        let lag = w.obstacles[0].pos - w.filters[0].position();
        assert!(
            (lag.y - d as f64 * 0.1 * 6.0).abs() < 0.01,
            "d={d}: lag {lag:?}, expected {}",
            d as f64 * 0.6
        );
        assert!((w.filters[0].velocity() - Vector3::from(v)).norm() < 0.01);
    }
}

#[test]
fn kalman_predict_only_matches_the_closed_form_covariance() {
    // P(k) = A^k P0 A^kᵀ + Q(k·Ts) for a white-noise-acceleration model (Q is additive in time).
    let kf0 = CvKalman::new(Vector3::zeros(), 0.1, 0.5, 0.1, 10.0);
    let mut kf = kf0.clone();
    for _ in 0..25 {
        kf.predict();
    }
    let direct = kf0.predict_position_cov(25);
    let got = kf.covariance().fixed_view::<3, 3>(0, 0).into_owned();
    assert!(
        (got - direct).norm() < 1e-9 * direct.norm(),
        "{got} vs {direct}"
    );
}

fn hard_gen() -> RandomObstaclesConfig {
    let ObstaclesConfig::Random(g) = ScenarioConfig::hard().obstacles else {
        unreachable!()
    };
    g
}

#[test]
fn hard_generator_covers_its_ranges() {
    let cfg = ScenarioConfig::hard();
    let (mut counts, mut models) = ([0usize; 6], [0usize; 3]);
    let mut vmax: f64 = 0.0;
    for seed in 0..400 {
        let w = World::new(cfg.clone(), seed);
        counts[w.obstacles.len()] += 1;
        for o in &w.obstacles {
            let speed = o.vel.norm();
            vmax = vmax.max(speed);
            assert!(speed <= 15.0 + 1e-9, "speed {speed}");
            let m = match o.motion {
                swarm_core::config::MotionModel::ConstantVelocity => 0,
                swarm_core::config::MotionModel::ConstantTurn { .. } => 1,
                swarm_core::config::MotionModel::RandomAccel { .. } => 2,
            };
            models[m] += 1;
            // Nothing starts within 25 m of the swarm's nominal slots.
            for i in 0..w.n_drones() {
                let d = (o.pos - w.slot(i)).norm();
                assert!(d >= 25.0, "seed {seed}: {o:?} starts {d} m from drone {i}");
            }
        }
    }
    assert_eq!(counts[0], 0);
    assert!(counts[1..].iter().all(|&c| c > 40), "{counts:?}");
    assert!(models.iter().all(|&c| c > 200), "{models:?}");
    assert!(vmax > 14.0, "{vmax}");
}

#[test]
fn converging_obstacles_meet_at_the_anchor_crossing() {
    // No jitter, no lateral/altitude offsets, constant velocity: the second obstacle passes
    // through the first one's crossing point at the same instant.
    let g = RandomObstaclesConfig {
        count: [2, 2],
        motion_weights: [1.0, 0.0, 0.0],
        lateral_offset_m: [0.0, 0.0],
        altitude_offset_m: [0.0, 0.0],
        converge_probability: 1.0,
        converge_time_jitter_s: 0.0,
        converge_point_jitter_m: 0.0,
        ..hard_gen()
    };
    let cfg = ScenarioConfig {
        obstacles: ObstaclesConfig::Random(g.clone()),
        ..ScenarioConfig::hard()
    };
    for seed in 0..50 {
        let w = World::new(cfg.clone(), seed);
        let (a, b) = (&w.obstacles[0], &w.obstacles[1]);
        // Closest approach of two straight lines in time.
        let (dp, dv) = (b.pos - a.pos, b.vel - a.vel);
        let t = if dv.norm_squared() > 0.0 {
            -dp.dot(&dv) / dv.norm_squared()
        } else {
            0.0
        };
        let miss = (dp + dv * t).norm();
        assert!(miss < 1e-9, "seed {seed}: miss {miss} at t = {t}");
        assert!(
            (3.0..=12.0).contains(&t),
            "they meet at the crossing time: {t}"
        );
    }
    // With jitter they still meet within the jitter's reach.
    let cfg = ScenarioConfig {
        obstacles: ObstaclesConfig::Random(RandomObstaclesConfig {
            converge_time_jitter_s: 0.5,
            converge_point_jitter_m: 2.0,
            ..g
        }),
        ..ScenarioConfig::hard()
    };
    let mut close = 0;
    for seed in 0..50 {
        let w = World::new(cfg.clone(), seed);
        let (a, b) = (&w.obstacles[0], &w.obstacles[1]);
        let best = (0..=160)
            .map(|k| {
                let t = k as f64 * 0.1;
                ((b.pos + b.vel * t) - (a.pos + a.vel * t)).norm()
            })
            .fold(f64::INFINITY, f64::min);
        close += (best < 2.0 * 2.0f64.sqrt() + 15.0 * 0.5 + 1.0) as usize;
    }
    assert_eq!(close, 50);
}

#[test]
fn encounter_metrics_match_the_geometry() {
    // No noise and no controller: the estimate equals the truth, drones fly their slots, so
    // the conflict zone can be computed independently from the closed-form paths.
    let mut cfg = ScenarioConfig::paper();
    cfg.sensor.noise_sigma_m = 0.0;
    let mut env = SwarmEnv::new(cfg.clone(), 0).unwrap();
    env.reset(Some(0));
    let n = env.n_drones();
    while env.status() == swarm_core::env::Status::Running {
        env.step(&vec![0.0; 3 * n]).unwrap();
    }
    let m = env.metrics();
    let ObstaclesConfig::Explicit { obstacles } = &cfg.obstacles else {
        unreachable!()
    };
    assert_eq!(m.encounter_time_s.len(), 2);
    for (j, o) in obstacles.iter().enumerate() {
        let (p0, v) = (Vector3::from(o.position_m), Vector3::from(o.velocity_mps));
        let inside: Vec<usize> = (0..=160)
            .filter(|&k| {
                let t = k as f64 * 0.1;
                let ob = p0 + v * t;
                (0..n).any(|i| (env.world.formation.slot(i, t) - ob).xy().norm() < 22.0)
            })
            .collect();
        let (a, b) = (inside[0], *inside.last().unwrap());
        let t = m.encounter_time_s[j].unwrap();
        assert!(
            (t - (b + 1 - a) as f64 * 0.1).abs() < 1e-9,
            "obstacle {j}: {t} vs steps {a}..={b}"
        );
        assert!((m.encounter_start_s[j].unwrap() - a as f64 * 0.1).abs() < 1e-9);
        assert!(!m.encounter_unfinished[j]);
        assert_eq!(m.encounter_pso_runs[j], None, "no controller ran");
        // A crossing at 15 m/s relative speed through a 22 m zone lasts a few seconds.
        assert!((2.0..6.0).contains(&t), "{t}");
    }
    let per: f64 = m
        .obstacle_min_distance_continuous_m
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert_eq!(per, m.min_obstacle_distance_continuous_m);
}

#[test]
fn encounter_pso_runs_are_attributed_by_time() {
    use swarm_core::control::expert::{run_episode, Expert, ExpertConfig};
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive()] {
        let mut env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
        env.reset(Some(0));
        let mut expert = Expert::new(ex, &env).unwrap();
        run_episode(&mut env, &mut expert, None).unwrap();
        let m = env.metrics();
        let c = m.controller.as_ref().unwrap();
        let runs: Vec<usize> = m.encounter_pso_runs.iter().map(|r| r.unwrap()).collect();
        // Every encounter starts with a trigger onset, which runs the PSO.
        assert!(runs.iter().all(|&r| r >= 1), "{runs:?}");
        // No run is counted that did not happen (a run in two overlapping encounters counts
        // for both, so the sum is bounded by twice the total here).
        assert!(runs.iter().sum::<usize>() <= 2 * c.pso_runs);
        assert!(runs.iter().all(|&r| r <= c.pso_runs));
        let mean = m.mean_encounter_pso_runs.unwrap();
        assert!((mean - runs.iter().sum::<usize>() as f64 / 2.0).abs() < 1e-12);
    }
}
