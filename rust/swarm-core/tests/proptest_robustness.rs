//! Property-based tests of the core's guarantee that no input panics or aborts: every
//! configuration, action buffer, seed and serialised state either works or is rejected with
//! an error (which the Python bindings turn into `ValueError`).
//!
//! Each property runs `PROPTEST_CASES` cases (default 1,000 here; `scripts/test.sh` keeps
//! the default). The test build has overflow checks on, so an arithmetic overflow is a
//! failure too.

use proptest::prelude::*;
use swarm_core::config::{
    MotionModel, ObstacleSpec, ObstaclesConfig, RandomObstaclesConfig, ScenarioConfig,
};
use swarm_core::env::batch::BatchEnv;
use swarm_core::SwarmEnv;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// Sizes: mostly small and valid, sometimes at or past the bounds, sometimes absurd.
fn size() -> impl Strategy<Value = usize> {
    prop_oneof![
        8 => 0usize..6,
        1 => 6usize..200,
        1 => prop_oneof![
            Just(4096usize),
            Just(4097usize),
            Just(1 << 20),
            Just(1 << 32),
            Just(1 << 34),
            Just(usize::MAX),
            Just(usize::MAX / 2 + 1),
        ],
    ]
}

/// Floats: mostly ordinary, sometimes 0, negative, huge or not finite.
fn real(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => lo..hi,
        1 => prop_oneof![
            Just(0.0),
            Just(-1.0),
            Just(1e300),
            Just(-1e300),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::MIN_POSITIVE),
        ],
    ]
}

fn vec3(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 3]> {
    [real(lo, hi), real(lo, hi), real(lo, hi)]
}

fn motion() -> impl Strategy<Value = MotionModel> {
    prop_oneof![
        Just(MotionModel::ConstantVelocity),
        real(-0.5, 0.5).prop_map(|w| MotionModel::ConstantTurn { turn_rate_rad_s: w }),
        real(0.0, 2.0).prop_map(|s| MotionModel::RandomAccel {
            accel_sigma_mps2: s
        }),
    ]
}

fn obstacles() -> impl Strategy<Value = ObstaclesConfig> {
    let explicit = prop::collection::vec(
        (vec3(-200.0, 200.0), vec3(-20.0, 20.0), motion()).prop_map(|(p, v, m)| ObstacleSpec {
            position_m: p,
            velocity_mps: v,
            motion: m,
        }),
        0..5,
    )
    .prop_map(|obstacles| ObstaclesConfig::Explicit { obstacles });
    let random = (size(), size(), real(0.0, 10.0), real(1.0, 10.0)).prop_map(|(a, b, t, v)| {
        ObstaclesConfig::Random(RandomObstaclesConfig {
            count: [a.min(b), a.max(b)],
            crossing_time_s: [t, t + 2.0],
            speed_mps: [v, v + 1.0],
            converge_probability: (t / 10.0 - 0.5).max(0.0),
            ..RandomObstaclesConfig::default()
        })
    });
    prop_oneof![explicit, random]
}

prop_compose! {
    fn scenario()(
        groups in size(), per_group in size(), spacing in real(0.5, 6.0),
        ts in real(0.01, 0.5), horizon in size(), steps in size(),
        k in size(), max_obs in size(), obstacles in obstacles(),
        front in vec3(-50.0, 50.0), cruise in vec3(-20.0, 20.0),
        noise in real(0.0, 1.0), range in real(1.0, 100.0),
        gust in real(0.0, 2.0), drop in real(0.0, 1.0), delay in 0usize..6,
    ) -> ScenarioConfig {
        let mut c = ScenarioConfig::paper();
        c.swarm.n_groups = groups;
        c.swarm.drones_per_group = per_group;
        c.swarm.slot_spacing_m = spacing;
        c.swarm.front_center_m = front;
        c.swarm.cruise_velocity_mps = cruise;
        c.ts = ts;
        c.horizon = horizon;
        c.episode_steps = steps;
        c.observation.k_neighbors = k;
        c.observation.max_obstacles = max_obs;
        c.observation.obstacle_range_m = range;
        c.sensor.noise_sigma_m = noise;
        c.obstacles = obstacles;
        // Disturbances (wind, dropouts, delay) in every combination, off about a third of
        // the time each.
        c.wind.gust_sigma_mps2 = [gust, gust * 0.5, 0.0];
        c.wind.constant_mps2 = [gust - 1.0, 0.0, 0.0];
        c.wind.random_horizontal_mps2 = [0.0, gust * 0.3];
        c.sensor.dropout_probability = (drop * 1.5 - 0.5).max(0.0);
        c.sensor.dropout_mean_steps = 1.0 + 4.0 * drop;
        c.sensor.delay_steps = delay.saturating_sub(2);
        c
    }
}

/// Action values: mostly in [−1.5, 1.5], sometimes NaN or infinite.
fn action_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        20 => -1.5f32..1.5,
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(-f32::INFINITY), Just(1e30f32)],
    ]
}

/// Steps `env` with `actions` (cycled over the needed length, or cut to a wrong length) and
/// exercises every read-out; none may panic.
fn drive(env: &mut SwarmEnv, actions: &[f32], steps: usize, wrong_len: bool) {
    let n3 = 3 * env.n_drones();
    let buf: Vec<f32> = if actions.is_empty() {
        vec![0.0; n3]
    } else {
        actions.iter().copied().cycle().take(n3).collect()
    };
    let mut state = vec![0.0f32; env.state_dim()];
    for _ in 0..steps {
        let r = if wrong_len {
            env.step(&buf[..n3.saturating_sub(1)])
        } else {
            env.step(&buf)
        };
        if wrong_len {
            assert!(r.is_err());
        }
        let _ = env.observations();
        env.write_state(&mut state);
        let _ = env.metrics();
        if r.is_err() {
            break;
        }
    }
    let (w, h) = (48, 24);
    let mut frame = vec![0u8; w * h * 3];
    let _ = env.render(w, h, &mut frame);
}

/// Arrays and integers of a CBOR tree (the nodes a restructuring mutation can hit).
fn count_nodes(v: &ciborium::Value) -> usize {
    use ciborium::Value;
    match v {
        Value::Array(items) => 1 + items.iter().map(count_nodes).sum::<usize>(),
        Value::Map(entries) => entries.iter().map(|(_, x)| count_nodes(x)).sum(),
        Value::Integer(_) => 1,
        _ => 0,
    }
}

/// Mutates the `n`-th node (depth first, the order of [`count_nodes`]): op 0 drops an
/// array's last entry, 1 duplicates its first, 2–3 empty it; an integer becomes `number`.
/// Returns true once done.
fn mutate_nth(v: &mut ciborium::Value, n: &mut usize, op: u8, number: i64) -> bool {
    use ciborium::Value;
    match v {
        Value::Array(items) => {
            if *n == 0 {
                match op {
                    0 => {
                        items.pop();
                    }
                    1 => {
                        if let Some(x) = items.first().cloned() {
                            items.push(x);
                        }
                    }
                    _ => items.clear(),
                }
                return true;
            }
            *n -= 1;
            items.iter_mut().any(|x| mutate_nth(x, n, op, number))
        }
        Value::Map(entries) => entries
            .iter_mut()
            .any(|(_, x)| mutate_nth(x, n, op, number)),
        Value::Integer(_) => {
            if *n == 0 {
                *v = Value::Integer(number.into());
                return true;
            }
            *n -= 1;
            false
        }
        _ => false,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// Any configuration is either rejected (validation error naming a field) or yields an
    /// env that resets and steps.
    #[test]
    fn any_config_is_rejected_or_runs(
        cfg in scenario(),
        seed in any::<u64>(),
        actions in prop::collection::vec(action_value(), 0..12),
        wrong_len in prop::bool::weighted(0.1),
    ) {
        match SwarmEnv::new(cfg.clone(), seed) {
            Err(e) => prop_assert!(!e.field.is_empty()),
            Ok(mut env) => {
                prop_assert!(env.step(&[]).is_err(), "step before reset must fail");
                env.reset(Some(seed));
                drive(&mut env, &actions, 5, wrong_len);
                env.reset(None);
                drive(&mut env, &actions, 2, false);
            }
        }
        // The JSON route (what Python uses) agrees with direct validation.
        prop_assert_eq!(
            ScenarioConfig::from_json(&cfg.to_json()).is_ok(),
            cfg.validate().is_ok()
        );
    }

    /// A batch of any size is rejected or runs.
    #[test]
    fn any_batch_is_rejected_or_runs(
        worlds in prop_oneof![8 => 0usize..4, 1 => Just(1usize << 20), 1 => Just(6000usize)],
        per_group in 1usize..5,
        actions in prop::collection::vec(action_value(), 1..12),
    ) {
        let mut cfg = ScenarioConfig::paper();
        cfg.swarm.drones_per_group = per_group;
        let seeds: Vec<u64> = (0..worlds as u64).collect();
        // Rejected before anything large is allocated.
        if let Ok(mut b) = BatchEnv::new(&cfg, &seeds) {
            let buf: Vec<f32> = actions.iter().copied().cycle().take(3 * b.rows()).collect();
            let ok = b.step(&buf).is_ok();
            prop_assert_eq!(ok, buf.iter().all(|v| v.is_finite()));
            prop_assert!(b.step(&buf[1..]).is_err());
            prop_assert!(b.reset(Some(&[1, 2, 3, 4, 5])).is_err() || worlds == 5);
        } else {
            prop_assert!(worlds == 0 || worlds >= 6000);
        }
    }

    /// Flipped bits, cut or appended bytes in a saved state: the restore fails with an error,
    /// or the restored env steps, observes and renders without panicking.
    #[test]
    fn corrupted_state_bytes_are_rejected_or_work(
        random_scenario in any::<bool>(),
        steps_before in 0usize..30,
        flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 0..4),
        cut in prop::option::weighted(0.2, any::<prop::sample::Index>()),
        extra in prop::collection::vec(any::<u8>(), 0..3),
        seed in any::<u64>(),
    ) {
        let cfg = if random_scenario { ScenarioConfig::random() } else { ScenarioConfig::paper() };
        let mut env = SwarmEnv::new(cfg, seed).unwrap();
        env.reset(Some(seed));
        let zero = vec![0.1f32; 3 * env.n_drones()];
        for _ in 0..steps_before {
            if env.step(&zero).is_err() {
                break;
            }
        }
        let mut bytes = env.to_state_bytes();
        for (at, bit) in &flips {
            let i = at.index(bytes.len());
            bytes[i] ^= 1 << bit;
        }
        if let Some(at) = cut {
            bytes.truncate(at.index(bytes.len()));
        }
        bytes.extend_from_slice(&extra);
        if let Ok(mut back) = SwarmEnv::from_state_bytes(&bytes) {
            drive(&mut back, &zero, 3, false);
            back.reset(None);
            drive(&mut back, &zero, 2, false);
        }
    }

    /// States whose buffers are structurally wrong (an array entry removed or duplicated
    /// anywhere in the state tree, a number replaced): rejected, or they work.
    #[test]
    fn restructured_states_are_rejected_or_work(
        pick in any::<prop::sample::Index>(),
        op in 0u8..4,
        number in prop_oneof![Just(-1i64), Just(0), Just(1), Just(1 << 40), Just(i64::MAX)],
        steps_before in 0usize..20,
    ) {
        use ciborium::Value;
        let mut env = SwarmEnv::new(ScenarioConfig::random(), 7).unwrap();
        env.reset(Some(7));
        let a = vec![-0.2f32; 3 * env.n_drones()];
        for _ in 0..steps_before {
            let _ = env.step(&a);
        }
        let mut v: Value = ciborium::from_reader(env.to_state_bytes().as_slice()).unwrap();
        let target = pick.index(count_nodes(&v));
        mutate_nth(&mut v, &mut { target }, op, number);
        let mut bytes = Vec::new();
        ciborium::into_writer(&v, &mut bytes).unwrap();
        if let Ok(mut back) = SwarmEnv::from_state_bytes(&bytes) {
            drive(&mut back, &a, 3, false);
            back.reset(None);
            drive(&mut back, &a, 2, false);
        }
    }
}

#[test]
fn huge_sizes_are_errors_naming_the_field() {
    let mut c = ScenarioConfig::paper();
    c.horizon = 1 << 34;
    assert_eq!(c.validate().unwrap_err().field, "horizon");
    let mut c = ScenarioConfig::paper();
    c.episode_steps = usize::MAX;
    assert_eq!(c.validate().unwrap_err().field, "episode_steps");
    let mut c = ScenarioConfig::paper();
    c.swarm.n_groups = 1 << 33;
    c.swarm.drones_per_group = 1 << 33; // the product overflows u64
    assert_eq!(c.validate().unwrap_err().field, "swarm.n_groups");
    let mut c = ScenarioConfig::paper();
    c.swarm.n_groups = 1024;
    c.swarm.drones_per_group = 4;
    c.observation.k_neighbors = 4000;
    assert_eq!(c.validate().unwrap_err().field, "observation.k_neighbors");
    let seeds: Vec<u64> = (0..100_000).collect();
    let e = BatchEnv::new(&ScenarioConfig::paper(), &seeds)
        .err()
        .expect("a 100k-world batch exceeds the bound");
    assert_eq!(e.field, "num_worlds");
}

#[test]
fn a_restored_state_with_a_short_buffer_is_rejected_naming_it() {
    use ciborium::Value;
    let mut env = SwarmEnv::new(ScenarioConfig::paper(), 1).unwrap();
    env.reset(Some(1));
    let mut v: Value = ciborium::from_reader(env.to_state_bytes().as_slice()).unwrap();
    let Value::Map(top) = &mut v else {
        panic!("state is a map")
    };
    let (_, rewards) = top
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some("rewards"))
        .unwrap();
    let Value::Array(items) = rewards else {
        panic!("rewards is an array")
    };
    items.pop();
    let mut bytes = Vec::new();
    ciborium::into_writer(&v, &mut bytes).unwrap();
    let e = SwarmEnv::from_state_bytes(&bytes).unwrap_err();
    assert_eq!(e.field, "state.rewards", "{e}");
}
