//! `Expert::act` allocates nothing after warm-up (fast MPC backend), counted by a global
//! allocator that is only installed in this test binary. One `#[test]` only, so no other test
//! thread allocates while counting is on.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use swarm_core::control::expert::{Expert, ExpertConfig};
use swarm_core::control::mpc::MpcSolverKind;
use swarm_core::env::Status;
use swarm_core::{ScenarioConfig, SwarmEnv};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs one episode of `seed`, counting allocations inside `Expert::act` only when `count`.
/// Returns (allocations, act calls, PSO runs, constrained MPC solves seen).
fn episode(env: &mut SwarmEnv, ex: &mut Expert, seed: u64, count: bool) -> (usize, usize, usize) {
    env.reset(Some(seed));
    let mut actions = vec![0.0f32; 3 * env.n_drones()];
    let mut calls = 0;
    ALLOCS.store(0, Ordering::SeqCst);
    while env.status() == Status::Running {
        COUNTING.store(count, Ordering::SeqCst);
        let a = ex.act(env).unwrap();
        COUNTING.store(false, Ordering::SeqCst);
        actions.copy_from_slice(a);
        calls += 1;
        env.step(&actions).unwrap();
    }
    let pso = env.metrics().controller.unwrap().pso_runs;
    (ALLOCS.load(Ordering::SeqCst), calls, pso)
}

#[test]
fn expert_act_allocates_nothing_after_warm_up() {
    for (name, cfg) in [
        ("paper", ExpertConfig::paper()),
        ("adaptive", ExpertConfig::adaptive()),
    ] {
        assert_eq!(cfg.mpc_solver, MpcSolverKind::Fast);
        let mut env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
        env.reset(Some(0));
        let mut ex = Expert::new(cfg, &env).unwrap();
        // Warm-up: the same episode once (the env's per-episode report vectors reach their
        // size and keep their capacity across resets).
        episode(&mut env, &mut ex, 0, false);
        let (allocs, calls, pso) = episode(&mut env, &mut ex, 0, true);
        assert!(
            calls > 100 && pso > 0,
            "{name}: the episode must exercise PSO ({calls} steps, {pso} PSO runs)"
        );
        assert_eq!(
            allocs, 0,
            "{name}: {allocs} allocations in {calls} calls of Expert::act"
        );
    }
    // The counter sees allocations inside `act`: the Clarabel backend allocates in its solves,
    // so the same measurement is not 0 there.
    let mut env = SwarmEnv::new(ScenarioConfig::paper(), 0).unwrap();
    env.reset(Some(0));
    let cfg = ExpertConfig {
        mpc_solver: MpcSolverKind::Clarabel,
        ..ExpertConfig::adaptive()
    };
    let mut ex = Expert::new(cfg, &env).unwrap();
    episode(&mut env, &mut ex, 0, false);
    let (allocs, calls, _) = episode(&mut env, &mut ex, 0, true);
    eprintln!("Clarabel backend: {allocs} allocations in {calls} calls of Expert::act");
    assert!(allocs > 0);
    // And the counter itself works: a Vec allocates.
    COUNTING.store(true, Ordering::SeqCst);
    let v: Vec<u64> = Vec::with_capacity(3);
    COUNTING.store(false, Ordering::SeqCst);
    assert!(ALLOCS.load(Ordering::SeqCst) >= 1);
    drop(v);
}
