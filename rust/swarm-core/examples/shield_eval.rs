//! Shielded vs unshielded closed loops of simple policies over random scenarios.
//! `cargo run --release -p swarm-core --example shield_eval -- [episodes] [shield-json]`
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_core::control::shield::{SafetyShield, ShieldConfig};
use swarm_core::env::Status;
use swarm_core::{ScenarioConfig, SwarmEnv};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let episodes: u64 = args.get(1).map_or(100, |s| s.parse().unwrap());
    let cfg = match args.get(2) {
        Some(j) => ShieldConfig::from_json(j).unwrap(),
        None => ShieldConfig::default(),
    };
    for policy in ["zero", "random"] {
        for shielded in [false, true] {
            let mut shield = SafetyShield::new(cfg.clone()).unwrap();
            let (mut coll_eps, mut contacts, mut steps) = (0, 0, 0u64);
            let mut t = 0.0;
            let mut min_d = f64::INFINITY;
            let mut mins = Vec::new();
            for seed in 0..episodes {
                let mut env = SwarmEnv::new(ScenarioConfig::random(), seed).unwrap();
                env.reset(Some(seed));
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut a = vec![0.0f32; 36];
                while env.status() == Status::Running {
                    if policy == "random" {
                        a.iter_mut().for_each(|x| *x = rng.random_range(-1.0..1.0));
                    }
                    if shielded {
                        let t0 = Instant::now();
                        let out = shield.filter(&env, &a).unwrap().to_vec();
                        t += t0.elapsed().as_secs_f64();
                        steps += 1;
                        env.step(&out).unwrap();
                    } else {
                        env.step(&a).unwrap();
                    }
                }
                let m = env.metrics();
                contacts += m.collisions;
                if m.collisions > 0 {
                    coll_eps += 1;
                }
                min_d = min_d.min(m.min_obstacle_distance_continuous_m);
                mins.push(m.min_obstacle_distance_continuous_m);
            }
            let st = shield.stats();
            mins.sort_by(|a, b| a.total_cmp(b));
            println!(
                "{policy:7} shield={shielded:5}: collision rate {:.2} ({contacts} contacts), min cont. dist {:.2} (p10 {:.2}), interventions {:.4} infeasible {:.4} solves/decision {:.4} fails {} | {:.1} µs/step, {:.1} µs/solve (incl. pass-through work), {:.1} constraints/solve",
                coll_eps as f64 / episodes as f64,
                min_d,
                mins[mins.len() / 10],
                st.interventions as f64 / st.decisions.max(1) as f64,
                st.infeasible as f64 / st.decisions.max(1) as f64,
                st.solves as f64 / st.decisions.max(1) as f64,
                st.solver_failures,
                1e6 * t / steps.max(1) as f64,
                1e6 * t / st.solves.max(1) as f64,
                st.constraints as f64 / st.solves.max(1) as f64
            );
        }
    }
}
