//! Collision rates of the paper and adaptive variants over perturbed paper crossings:
//! obstacle start offsets ±5 m (x and y), speeds ±20 %.
//! `cargo run --release --example perturbed -- [runs] [adaptive d_min] [adaptive N_p]`
use rand::SeedableRng;
use swarm_core::config::ObstaclesConfig;
use swarm_core::control::expert::{run_episode, Expert, ExpertConfig, Variant};
use swarm_core::rng::uniform;
use swarm_core::{ScenarioConfig, SwarmEnv};

fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let dmin: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.5);
    let np: usize = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(25);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut coll = [0usize; 2];
    let mut mind = [f64::INFINITY; 2];
    for r in 0..runs {
        let mut cfg = ScenarioConfig::paper();
        if let ObstaclesConfig::Explicit { obstacles } = &mut cfg.obstacles {
            for o in obstacles.iter_mut() {
                o.position_m[0] += uniform(&mut rng, [-5.0, 5.0]);
                o.position_m[1] += uniform(&mut rng, [-5.0, 5.0]);
                let s = uniform(&mut rng, [0.8, 1.2]);
                for c in 0..3 {
                    o.velocity_mps[c] *= s;
                }
            }
        }
        let mut line = format!("run {r:3}:");
        for (vi, v) in [Variant::Paper, Variant::Adaptive].into_iter().enumerate() {
            let mut env = SwarmEnv::new(cfg.clone(), r as u64).unwrap();
            env.reset(Some(r as u64));
            let base = if v == Variant::Paper {
                ExpertConfig::paper()
            } else {
                ExpertConfig {
                    d_min_m: dmin,
                    prediction_steps: np,
                    ..ExpertConfig::adaptive()
                }
            };
            let mut ex = Expert::new(base, &env).unwrap();
            run_episode(&mut env, &mut ex, None).unwrap();
            let m = env.metrics();
            if m.collisions > 0 {
                coll[vi] += 1;
            }
            mind[vi] = mind[vi].min(m.min_obstacle_distance_continuous_m);
            line += &format!(
                "  {v:?}: coll={} dmin={:.2} pso={}",
                m.collisions,
                m.min_obstacle_distance_continuous_m,
                m.controller.as_ref().unwrap().pso_runs
            );
        }
        println!("{line}");
    }
    println!("collision rate: paper {}/{runs}, adaptive {}/{runs}; worst dmin paper {:.2}, adaptive {:.2}", coll[0], coll[1], mind[0], mind[1]);
}
