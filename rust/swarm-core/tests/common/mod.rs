//! Helpers shared by the expert's integration tests (each test binary uses a subset).
#![allow(dead_code)]

use swarm_core::control::expert::{run_episode, Expert, ExpertConfig, Trace};
use swarm_core::{ScenarioConfig, SwarmEnv};

/// One traced closed-loop episode of `ex` on `cfg` from `seed`: the env after it and the trace.
pub fn episode(cfg: ScenarioConfig, ex: ExpertConfig, seed: u64) -> (SwarmEnv, Trace) {
    let mut env = SwarmEnv::new(cfg, seed).unwrap();
    env.reset(Some(seed));
    let mut expert = Expert::new(ex, &env).unwrap();
    let mut tr = Trace::default();
    run_episode(&mut env, &mut expert, Some(&mut tr)).unwrap();
    (env, tr)
}

/// The bit patterns of `v`, for bit-identity comparisons.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Asserts two traces equal bit for bit: steps, PSO schedule, commanded shifts, applied
/// accelerations and drone positions.
pub fn assert_same_trace(a: &Trace, b: &Trace, ctx: &str) {
    assert_eq!(a.steps, b.steps, "{ctx}: steps");
    assert_eq!(a.pso_ran, b.pso_ran, "{ctx}: PSO schedule");
    assert_eq!(bits(&a.shift), bits(&b.shift), "{ctx}: shifts");
    assert_eq!(bits(&a.accel), bits(&b.accel), "{ctx}: accelerations");
    assert_eq!(bits(&a.drones), bits(&b.drones), "{ctx}: positions");
}
