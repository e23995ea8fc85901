//! `ExpertConfig::pso_decomposition`: the per-subgroup PSO of large swarms against the joint
//! PSO (the paper's, and the code before the option).
//!
//! * `auto` is `joint` up to 3 subgroups: the paper, random and hard scenarios fly bit for bit
//!   as with `joint` (and as recorded before the option: `expert_trace_fixture.rs`).
//! * With one subgroup the two methods are the same optimisation (the fitness has one part),
//!   so they must give the same plans, bit for bit.
//! * On large swarms the per-subgroup method must not add collisions.

use swarm_core::control::expert::{Expert, ExpertConfig, PsoDecomposition, Trace};
use swarm_core::{ScenarioConfig, SwarmEnv};

mod common;
use common::{assert_same_trace, episode};

fn with(mut ex: ExpertConfig, d: PsoDecomposition) -> ExpertConfig {
    ex.pso_decomposition = d;
    ex
}

struct Flown {
    trace: Trace,
    metrics: swarm_core::env::metrics::EpisodeMetrics,
    pso_runs: usize,
}

fn fly(sc: &ScenarioConfig, ex: &ExpertConfig, seed: u64) -> Flown {
    let (env, trace) = episode(sc.clone(), ex.clone(), seed);
    Flown {
        trace,
        metrics: env.metrics(),
        pso_runs: env.report.pso_runs,
    }
}

fn assert_same(a: &Flown, b: &Flown, ctx: &str) {
    assert_eq!(a.pso_runs, b.pso_runs, "{ctx}: PSO runs");
    assert_same_trace(&a.trace, &b.trace, ctx);
}

#[test]
fn auto_is_joint_up_to_three_subgroups() {
    assert_eq!(
        ExpertConfig::default().pso_decomposition,
        PsoDecomposition::Auto
    );
    for g in 1..=3 {
        assert!(!PsoDecomposition::Auto.per_group(g));
    }
    assert!(PsoDecomposition::Auto.per_group(4));
    assert!(PsoDecomposition::PerGroup.per_group(1));
    assert!(!PsoDecomposition::Joint.per_group(300));
    let mut runs = 0;
    for (name, sc, seeds) in [
        ("paper", ScenarioConfig::paper(), 0..2u64),
        ("random", ScenarioConfig::random(), 0..4),
        ("hard", ScenarioConfig::hard(), 0..2),
    ] {
        for ex in [
            ExpertConfig::paper(),
            ExpertConfig::adaptive(),
            ExpertConfig::adaptive_legacy(),
        ] {
            for seed in seeds.clone() {
                let a = fly(&sc, &ex, seed);
                let b = fly(&sc, &with(ex.clone(), PsoDecomposition::Joint), seed);
                assert_same(&a, &b, &format!("{name} {:?} seed {seed}", ex.variant));
                runs += a.pso_runs;
            }
        }
    }
    assert!(runs > 50, "PSO barely ran ({runs})");
}

#[test]
fn one_subgroup_gives_the_same_plans_either_way() {
    // G = 1: f = f_1, so wherever the joint PSO has something to optimise (f(0) > 0) the
    // per-subgroup run is the same run: same seeds, same stream, same fitness values and
    // early exits. Where f(0) = 0 both plan Δc = 0, but only the joint one spends random
    // numbers on it (the per-subgroup one takes the exact minimiser without a run), so the
    // streams part there: the two experts are flown in lockstep and compared bit for bit up
    // to that step.
    let mut sc = ScenarioConfig::random();
    sc.swarm.n_groups = 1;
    let (mut compared_runs, mut full_episodes) = (0, 0);
    for ex in [
        ExpertConfig::paper(),
        ExpertConfig::adaptive(),
        ExpertConfig::adaptive_legacy(),
    ] {
        for seed in 0..8u64 {
            let mut envs = [0, 1].map(|_| {
                let mut e = SwarmEnv::new(sc.clone(), seed).unwrap();
                e.reset(Some(seed));
                e
            });
            let mut joint =
                Expert::new(with(ex.clone(), PsoDecomposition::Joint), &envs[0]).unwrap();
            let mut group =
                Expert::new(with(ex.clone(), PsoDecomposition::PerGroup), &envs[1]).unwrap();
            let mut parted = false;
            while envs[0].status() == swarm_core::env::Status::Running {
                let ctx = format!("{:?} seed {seed} step {}", ex.variant, envs[0].world.k);
                let (a, ra) = joint.decide(&mut envs[0]).unwrap();
                let (a, ra) = (a.to_vec(), ra.unwrap().clone());
                let (b, rb) = group.decide(&mut envs[1]).unwrap();
                let (b, rb) = (b.to_vec(), rb.unwrap().clone());
                assert_eq!(a, b, "{ctx}: actions");
                assert_eq!(
                    ra.pso_us.is_some(),
                    rb.pso_us.is_some(),
                    "{ctx}: PSO schedule"
                );
                assert_eq!(joint.info.shift, group.info.shift, "{ctx}: plan");
                if ra.pso_us.is_some() {
                    assert_eq!(ra.pso_searches, 1);
                    if rb.pso_searches == 0 {
                        // f(0) = 0: the plans agree (Δc = 0, checked above); the streams part.
                        assert!(group.info.shift.iter().all(|s| s[0] == 0.0 && s[1] == 0.0));
                        parted = true;
                        break;
                    }
                    assert_eq!(rb.pso_searches, 1, "{ctx}");
                    compared_runs += 1;
                }
                envs[0].step(&a).unwrap();
                envs[1].step(&b).unwrap();
                assert_eq!(envs[0].status(), envs[1].status(), "{ctx}");
            }
            full_episodes += usize::from(!parted);
        }
    }
    assert!(
        compared_runs > 20,
        "too few PSO runs compared ({compared_runs})"
    );
    assert!(full_episodes > 0, "no episode was compared to its end");
}

#[test]
fn per_subgroup_search_adds_no_collisions_on_large_swarms() {
    // 30 diamonds (120 drones) of the `large` family, where `auto` searches per subgroup.
    let sc = ScenarioConfig::large_with(30);
    let ex = ExpertConfig::adaptive();
    assert!(ex.pso_decomposition.per_group(30));
    let (mut joint_c, mut group_c) = (0, 0);
    for seed in 0..12u64 {
        let a = fly(&sc, &with(ex.clone(), PsoDecomposition::Joint), seed);
        let b = fly(&sc, &ex, seed);
        assert!(b.pso_runs > 0, "seed {seed}: no PSO run");
        eprintln!(
            "seed {seed}: collisions (obstacle, drone) joint {} ({}, {}) / per subgroup {} ({}, {}), \
             min distance {:.3} / {:.3} m, formation RMS {:.3} / {:.3} m",
            a.metrics.collisions,
            a.metrics.obstacle_collisions,
            a.metrics.drone_collisions,
            b.metrics.collisions,
            b.metrics.obstacle_collisions,
            b.metrics.drone_collisions,
            a.metrics.min_obstacle_distance_continuous_m,
            b.metrics.min_obstacle_distance_continuous_m,
            a.metrics.formation_rms_m,
            b.metrics.formation_rms_m
        );
        joint_c += a.metrics.collisions;
        group_c += b.metrics.collisions;
    }
    assert!(
        group_c <= joint_c,
        "{group_c} collisions per subgroup vs {joint_c} joint"
    );
}
