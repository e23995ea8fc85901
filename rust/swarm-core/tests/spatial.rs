//! The spatial index behind the env's pairwise work (neighbours, separation, drone–drone and
//! drone–obstacle collisions, the distance metrics) against the all-pairs reference, and
//! whole-episode fingerprints recorded with the all-pairs code before the index existed.

use swarm_core::config::{ObstaclesConfig, ScenarioConfig};
use swarm_core::env::{Status, SwarmEnv};
use swarm_core::rng::{stream_rng, uniform, Stream};
use swarm_core::world::spatial::PairSearch;

/// FNV-1a, 64 bit: a hash that never changes between Rust releases.
struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
}

/// Every output of `episodes` episodes with uniformly random actions scaled by `gain`
/// (drawn from a fixed stream): observations, rewards, flags, causes, positions, state and
/// the metrics at each episode end.
fn fingerprint(env: &mut SwarmEnv, episodes: usize, gain: f64) -> u64 {
    let n = env.n_drones();
    let mut r = stream_rng(77, Stream::Expert);
    let mut h = Fnv::new();
    let mut state = vec![0.0f32; env.state_dim()];
    let mut a = vec![0.0f32; 3 * n];
    for e in 0..episodes {
        env.reset(if e == 0 { Some(3) } else { None });
        loop {
            for x in env.observations() {
                h.u64(x.to_bits() as u64);
            }
            env.write_state(&mut state);
            for x in &state {
                h.u64(x.to_bits() as u64);
            }
            if env.status() != Status::Running {
                break;
            }
            for v in a.iter_mut() {
                *v = (gain * uniform(&mut r, [-1.0, 1.0])) as f32;
            }
            env.step(&a).unwrap();
            for i in 0..n {
                h.u64(env.rewards()[i].to_bits());
                h.u64(env.terminated()[i] as u64 | (env.truncated()[i] as u64) << 1);
                h.u64(env.causes()[i] as u64);
                for c in 0..3 {
                    h.u64(env.world.pos[i][c].to_bits());
                }
            }
        }
        h.bytes(serde_json::to_string(&env.metrics()).unwrap().as_bytes());
    }
    h.0
}

/// A tight, crowded swarm: drones collide with each other and feel the separation penalty.
fn crowded() -> ScenarioConfig {
    let mut c = ScenarioConfig::random();
    c.swarm.n_groups = 6;
    c.swarm.drones_per_group = 8;
    c.swarm.slot_spacing_m = 1.4;
    c.swarm.group_spacing_m = 4.0;
    c.reward.separation_distance_m = 2.5;
    c.observation.k_neighbors = 9;
    c.observation.conflict_features = true;
    if let ObstaclesConfig::Random(r) = &mut c.obstacles {
        r.count = [3, 6];
        r.crossing_offset_m = [-2.0, 15.0];
    }
    c.observation.max_obstacles = 6;
    c
}

fn cases() -> Vec<(&'static str, ScenarioConfig, usize, f64)> {
    let mut wide = ScenarioConfig::random();
    wide.swarm.n_groups = 30;
    vec![
        ("paper", ScenarioConfig::paper(), 3, 1.0),
        ("paper-coast", ScenarioConfig::paper(), 1, 0.0),
        ("random", ScenarioConfig::random(), 6, 1.0),
        ("random-120", wide, 2, 1.0),
        ("crowded", crowded(), 6, 1.0),
    ]
}

/// Recorded with the all-pairs code at commit 68a55e1 (before the spatial index); re-recorded
/// when the per-encounter metrics joined the episode metrics (the `hard` merge): hashed without
/// the metrics, the episodes were unchanged (same fingerprints before and after that merge).
const FINGERPRINTS: [(&str, u64); 5] = [
    ("paper", 0x167b_5a3c_2849_cf96),
    ("paper-coast", 0xfce6_c611_3361_391a),
    ("random", 0x093f_5ba7_414f_1b7d),
    ("random-120", 0x13c5_39eb_6725_a4c6),
    ("crowded", 0xf3cb_4c17_0cd7_3cfd),
];

#[test]
fn episodes_are_bit_identical_to_the_all_pairs_code() {
    let mut bad = Vec::new();
    for ((name, cfg, eps, gain), (fname, want)) in cases().into_iter().zip(FINGERPRINTS) {
        assert_eq!(name, fname);
        for search in [PairSearch::AllPairs, PairSearch::Grid] {
            let mut env = SwarmEnv::new(cfg.clone(), 0).unwrap();
            env.set_pair_search(search);
            let got = fingerprint(&mut env, eps, gain);
            println!("{search:?} (\"{name}\", 0x{got:016x}),");
            if got != want {
                bad.push((name, search));
            }
        }
    }
    assert!(bad.is_empty(), "fingerprints changed: {bad:?}");
}

/// The crowded scenario really exercises the pairwise paths.
#[test]
fn the_crowded_case_has_contacts_and_separation_penalties() {
    let mut env = SwarmEnv::new(crowded(), 0).unwrap();
    let (mut drone, mut obstacle, mut sep) = (0, 0, false);
    let mut r = stream_rng(77, Stream::Expert);
    for e in 0..6 {
        env.reset(Some(e));
        let mut a = vec![0.0f32; 3 * env.n_drones()];
        while env.status() == Status::Running {
            for v in a.iter_mut() {
                *v = uniform(&mut r, [-1.0, 1.0]) as f32;
            }
            env.step(&a).unwrap();
            sep |= env.metrics().min_interdrone_distance_m < 2.5;
        }
        drone += env.metrics().drone_collisions;
        obstacle += env.metrics().obstacle_collisions;
    }
    assert!(drone > 0 && obstacle > 0 && sep, "{drone} {obstacle} {sep}");
}

/// Two envs, one per search, stepped in lockstep on large swarms: every output equal after
/// every step (observations, rewards, flags, causes, metrics).
fn lockstep(cfg: ScenarioConfig, steps: usize, gain: f64, seed: u64) {
    let mut a = SwarmEnv::new(cfg.clone(), seed).unwrap();
    let mut b = SwarmEnv::new(cfg, seed).unwrap();
    a.set_pair_search(PairSearch::AllPairs);
    b.set_pair_search(PairSearch::Grid);
    a.reset(None);
    b.reset(None);
    let n = a.n_drones();
    let mut r = stream_rng(seed, Stream::Expert);
    let mut act = vec![0.0f32; 3 * n];
    let mut crashed = 0;
    for k in 0..steps {
        assert!(
            a.observations() == b.observations(),
            "obs differ at step {k}"
        );
        if a.status() != Status::Running {
            break;
        }
        for v in act.iter_mut() {
            *v = (gain * uniform(&mut r, [-1.0, 1.0])) as f32;
        }
        a.step(&act).unwrap();
        b.step(&act).unwrap();
        let bits = |e: &SwarmEnv| e.rewards().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "rewards differ at step {k}");
        assert_eq!(a.causes(), b.causes(), "causes differ at step {k}");
        assert_eq!(a.terminated(), b.terminated());
        assert_eq!(a.truncated(), b.truncated());
        assert_eq!(
            serde_json::to_string(&a.metrics()).unwrap(),
            serde_json::to_string(&b.metrics()).unwrap(),
            "metrics differ at step {k}"
        );
        crashed += a.terminated().iter().filter(|&&t| t).count();
    }
    println!("{n} drones: {crashed} crashed");
}

#[test]
fn grid_equals_all_pairs_on_swarms_up_to_2000_drones() {
    // A 500-diamond line (2,000 drones) coasting: the formation's exact distance ties.
    let mut c = ScenarioConfig::random();
    c.swarm.n_groups = 500;
    c.observation.k_neighbors = 6;
    lockstep(c.clone(), 12, 0.0, 1);
    // The same under random actions.
    lockstep(c, 12, 1.0, 2);
    // 250 crowded octagons (2,000 drones) with obstacles among them: contacts of every kind.
    let mut c = crowded();
    c.swarm.n_groups = 250;
    if let ObstaclesConfig::Random(r) = &mut c.obstacles {
        r.count = [6, 6];
        r.crossing_time_s = [0.2, 2.0];
        r.crossing_offset_m = [0.0, 900.0];
    }
    lockstep(c.clone(), 25, 1.0, 3);
    // Smaller crowded swarms over whole episodes.
    c.swarm.n_groups = 20;
    for seed in 4..8 {
        lockstep(c.clone(), 200, 1.0, seed);
    }
}

/// The `nearest` obstacle slots and the grid-position subgroup feature: the indexed
/// observation (a grid over the obstacle estimates) equals the all-pairs reference (every
/// filter tested, a selection sort) after every step, on large swarms with more obstacles
/// than slots.
#[test]
fn nearest_obstacle_slots_equal_the_all_pairs_reference() {
    use swarm_core::config::{ObstacleSlots, SubgroupFeature};
    // The 120-drone large preset, then many obstacles among a crowded swarm with 2 slots.
    let mut c = ScenarioConfig::large_with(30);
    assert_eq!(c.observation.obstacle_slots, ObstacleSlots::Nearest);
    lockstep(c.clone(), 160, 1.0, 11);
    c.observation.conflict_features = true;
    lockstep(c, 60, 0.3, 12);
    let mut c = crowded();
    c.swarm.n_groups = 60;
    c.observation.obstacle_slots = ObstacleSlots::Nearest;
    c.observation.subgroup_feature = SubgroupFeature::GridPosition;
    c.swarm.columns = 6;
    c.observation.max_obstacles = 2;
    c.observation.obstacle_range_m = 25.0;
    if let ObstaclesConfig::Random(r) = &mut c.obstacles {
        r.count = [12, 20];
        r.crossing_time_s = [0.5, 4.0];
        r.crossing_offset_m = [0.0, 40.0];
        r.lateral_offset_m = [-20.0, 20.0];
    }
    for seed in 13..16 {
        lockstep(c.clone(), 80, 1.0, seed);
    }
}

/// What [`ObstacleSlots::Nearest`] promises, against a brute-force sort written here: slot a
/// holds the a-th visible obstacle by (dx·dx + dy·dy, index), with exact distance ties (four
/// obstacles at the same horizontal distance of a drone, at different altitudes, and two at
/// the same place) broken by the smaller index; an obstacle at exactly the range is not
/// visible. Checked for every drone in both searches, at reset and over steps.
#[test]
fn nearest_slots_follow_the_stated_rule_with_ties() {
    use swarm_core::config::{MotionModel, ObstacleSlots, ObstacleSpec, SensorConfig};
    let mut c = ScenarioConfig::paper();
    c.sensor = SensorConfig {
        noise_sigma_m: 0.0,
        ..SensorConfig::default()
    };
    // Drone 0 starts at (23, 0, 10) (front diamond, front slot).
    let d0 = [23.0, 0.0, 10.0];
    let at = |dx: f64, dy: f64, dz: f64, vy: f64| ObstacleSpec {
        position_m: [d0[0] + dx, d0[1] + dy, d0[2] + dz],
        velocity_mps: [15.0, vy, 0.0],
        motion: MotionModel::ConstantVelocity,
    };
    c.obstacles = ObstaclesConfig::Explicit {
        obstacles: vec![
            at(0.0, 60.0, 0.0, 0.0), // exactly at the range: invisible to drone 0
            at(0.0, -30.0, 2.0, 0.0),
            at(30.0, 0.0, 0.0, 0.0),
            at(-30.0, 0.0, -3.0, 0.0),
            at(0.0, 30.0, 1.0, 0.0),
            at(18.0, 24.0, 0.0, 0.0), // 30 m too (18² + 24² = 900)
            at(30.0, 0.0, 0.0, 0.0),  // same place as obstacle 2
            at(12.0, 5.0, 0.0, 0.5),  // 13 m: the nearest
        ],
    };
    c.observation.obstacle_slots = ObstacleSlots::Nearest;
    c.observation.max_obstacles = 4;
    c.episode_steps = 30;
    c.validate().unwrap();
    let base = 7 + 3 + 7 * c.observation.k_neighbors;
    for search in [PairSearch::AllPairs, PairSearch::Grid] {
        let mut env = SwarmEnv::new(c.clone(), 0).unwrap();
        env.set_pair_search(search);
        env.reset(Some(0));
        let d = env.obs_dim();
        let mut checked_ties = false;
        for k in 0..20 {
            let w = &env.world;
            let range = c.observation.obstacle_range_m;
            for i in 0..env.n_drones() {
                let p = w.pos[i];
                let mut vis: Vec<(f64, usize)> = w
                    .filters
                    .iter()
                    .enumerate()
                    .filter_map(|(o, f)| {
                        let r = f.position() - p;
                        let d2 = r.x * r.x + r.y * r.y;
                        (d2.sqrt() < range).then_some((d2, o))
                    })
                    .collect();
                vis.sort_by(|a, b| a.partial_cmp(b).unwrap());
                if k == 0 && i == 0 {
                    let order: Vec<usize> = vis.iter().map(|v| v.1).collect();
                    assert_eq!(order, [7, 1, 2, 3, 4, 5, 6], "the rule itself");
                    checked_ties = true;
                }
                let row = &env.observations()[i * d..(i + 1) * d];
                for a in 0..4 {
                    let slot = &row[base + 10 * a..base + 10 * (a + 1)];
                    match vis.get(a) {
                        None => assert!(slot.iter().all(|&x| x == 0.0), "slot {a} empty"),
                        Some(&(_, o)) => {
                            let rel = w.filters[o].position() - p;
                            let want: Vec<f32> = (0..3)
                                .map(|c| (rel[c] / range).clamp(-1.0, 1.0) as f32)
                                .collect();
                            assert_eq!(
                                &slot[..3],
                                &want[..],
                                "{search:?} step {k} drone {i} slot {a}"
                            );
                            let v = w.filters[o].velocity();
                            assert_eq!(slot[3], (v.x / 20.0).clamp(-1.0, 1.0) as f32);
                            assert_eq!(slot[9], 1.0);
                        }
                    }
                }
            }
            env.step(&vec![0.0; 3 * env.n_drones()]).unwrap();
        }
        assert!(checked_ties);
    }
}
