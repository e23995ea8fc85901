//! Runs the paper scenario with the expert and prints the metrics.
//! `cargo run --release --example paper_expert -- [paper|adaptive] [seed]`
use swarm_core::control::expert::{run_episode, Expert, ExpertConfig};
use swarm_core::{ScenarioConfig, SwarmEnv};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let variant = args.get(1).map(String::as_str).unwrap_or("adaptive");
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let cfg = if variant == "paper" {
        ExpertConfig::paper()
    } else {
        ExpertConfig::adaptive()
    };
    let mut env = SwarmEnv::new(ScenarioConfig::paper(), seed).unwrap();
    env.reset(Some(seed));
    let mut ex = Expert::new(cfg, &env).unwrap();
    run_episode(&mut env, &mut ex, None).unwrap();
    println!("{}", serde_json::to_string_pretty(&env.metrics()).unwrap());
}
