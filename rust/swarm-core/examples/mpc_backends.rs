//! Times both MPC backends on the MPC problems of closed-loop episodes.
//! `cargo run --release --example mpc_backends -- [paper|random] [paper|adaptive] [episodes]`
use swarm_core::control::expert::bench::{record_instances, time_backends};
use swarm_core::control::expert::ExpertConfig;
use swarm_core::control::mpc::MpcSolverKind;
use swarm_core::ScenarioConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sc = match args.get(1).map(String::as_str) {
        Some("random") => ScenarioConfig::random(),
        _ => ScenarioConfig::paper(),
    };
    let ex = match args.get(2).map(String::as_str) {
        Some("paper") => ExpertConfig::paper(),
        _ => ExpertConfig::adaptive(),
    };
    let episodes: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(2);
    let ex = ExpertConfig {
        mpc_solver: MpcSolverKind::Clarabel,
        ..ex
    };
    let seeds: Vec<u64> = (0..episodes).collect();
    let (params, inst) = record_instances(&sc, &ex, &seeds).unwrap();
    for t in time_backends(&params, &inst, 3).unwrap() {
        println!("{}", serde_json::to_string(&t).unwrap());
    }
}
