//! The culled, subgroup-blocked PSO fitness against the reference fitness (the code before it,
//! kept behind `Expert::use_reference_fitness`; its subgroup-separation terms keep every pair
//! of subgroups and drones, no culling): closed-loop episodes must be bit-identical —
//! every drone position, applied acceleration, commanded shift and PSO decision of every step —
//! while the culled version evaluates fewer penalty terms.

use swarm_core::control::expert::{run_episode, Expert, ExpertConfig, Trace};
use swarm_core::{ScenarioConfig, SwarmEnv};

mod common;
use common::assert_same_trace;

struct Run {
    trace: Trace,
    pso_runs: usize,
    terms: usize,
}

fn run(sc: &ScenarioConfig, ex: &ExpertConfig, seed: u64, reference: bool) -> Run {
    let mut env = SwarmEnv::new(sc.clone(), seed).unwrap();
    env.reset(Some(seed));
    let mut expert = Expert::new(ex.clone(), &env).unwrap();
    expert.use_reference_fitness(reference);
    let mut trace = Trace::default();
    let mut terms = 0;
    let mut actions = vec![0.0f32; 3 * env.n_drones()];
    while env.status() == swarm_core::env::Status::Running {
        actions.copy_from_slice(expert.act(&mut env).unwrap());
        terms += expert.fitness_terms();
        env.step(&actions).unwrap();
    }
    // A second, traced run of the same episode (run_episode is the closed loop users call).
    let mut env2 = SwarmEnv::new(sc.clone(), seed).unwrap();
    env2.reset(Some(seed));
    let mut expert2 = Expert::new(ex.clone(), &env2).unwrap();
    expert2.use_reference_fitness(reference);
    run_episode(&mut env2, &mut expert2, Some(&mut trace)).unwrap();
    Run {
        trace,
        pso_runs: env.report.pso_runs,
        terms,
    }
}

fn compare(
    sc: &ScenarioConfig,
    ex: &ExpertConfig,
    seeds: std::ops::Range<u64>,
) -> (usize, usize, usize) {
    let (mut runs, mut terms_fast, mut terms_ref) = (0, 0, 0);
    for seed in seeds {
        let a = run(sc, ex, seed, false);
        let b = run(sc, ex, seed, true);
        let ctx = format!("{:?} seed {seed}", ex.variant);
        assert_eq!(a.pso_runs, b.pso_runs, "{ctx}: PSO runs");
        assert_same_trace(&a.trace, &b.trace, &ctx);
        assert_eq!(a.trace.phase, b.trace.phase, "{ctx}: phases");
        assert!(a.terms <= b.terms, "{ctx}: culling added terms");
        runs += a.pso_runs;
        terms_fast += a.terms;
        terms_ref += b.terms;
    }
    (runs, terms_fast, terms_ref)
}

#[test]
fn culled_fitness_is_bit_identical_on_the_paper_scenario() {
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive()] {
        let (runs, fast, reference) = compare(&ScenarioConfig::paper(), &ex, 0..4);
        assert!(runs > 10, "{:?}: PSO barely ran ({runs})", ex.variant);
        assert!(
            fast < reference,
            "{:?}: nothing culled ({fast} vs {reference})",
            ex.variant
        );
    }
}

#[test]
fn culled_fitness_is_bit_identical_on_random_scenarios() {
    for ex in [ExpertConfig::paper(), ExpertConfig::adaptive()] {
        let (runs, fast, reference) = compare(&ScenarioConfig::random(), &ex, 0..24);
        assert!(runs > 50, "{:?}: PSO barely ran ({runs})", ex.variant);
        assert!(
            fast < reference,
            "{:?}: nothing culled ({fast} vs {reference})",
            ex.variant
        );
    }
}

#[test]
fn culled_fitness_is_bit_identical_for_a_larger_swarm_and_no_prediction() {
    // 10 subgroups (40 drones): more groups, more pairs to cull; and the static-obstacle
    // ablation, where the prediction is constant in l.
    let mut sc = ScenarioConfig::random();
    sc.swarm.n_groups = 10;
    let (runs, fast, reference) = compare(&sc, &ExpertConfig::adaptive(), 0..4);
    assert!(runs > 5, "PSO barely ran ({runs})");
    assert!(fast < reference);
    let ex = ExpertConfig {
        ablation: swarm_core::control::expert::Ablation::NoPrediction,
        ..ExpertConfig::adaptive()
    };
    let (runs, _, _) = compare(&ScenarioConfig::random(), &ex, 0..8);
    assert!(runs > 10, "PSO barely ran ({runs})");
}

#[test]
fn culled_fitness_is_bit_identical_with_turn_prediction_and_the_legacy_model() {
    // `hard` has constant-turn crossers and sensor dropouts: the culling's sagitta bound is
    // exercised, on predictions from anchors that coast through the dropouts.
    let turn = ExpertConfig {
        turn_prediction: true,
        coast_through_dropouts: true,
        ..ExpertConfig::adaptive()
    };
    let (runs, fast, reference) = compare(&ScenarioConfig::hard(), &turn, 0..12);
    assert!(runs > 20, "PSO barely ran ({runs})");
    assert!(fast < reference);
    // The defaults with straight-line prediction (no turn prediction, no coasting).
    let second = ExpertConfig {
        turn_prediction: false,
        coast_through_dropouts: false,
        ..ExpertConfig::adaptive()
    };
    let (runs, fast, reference) = compare(&ScenarioConfig::hard(), &second, 0..8);
    assert!(runs > 10, "PSO barely ran ({runs})");
    assert!(fast < reference);
    // Also without the settling model and the separation terms (the fitness of the expert
    // pinned in the `residual_ppo_v2` models' sidecars).
    let first = ExpertConfig {
        settle_steps: 0,
        subgroup_separation_m: 0.0,
        ..second
    };
    let (runs, fast, reference) = compare(&ScenarioConfig::hard(), &first, 0..8);
    assert!(runs > 10, "PSO barely ran ({runs})");
    assert!(fast < reference);
    // The legacy tracking model and no separation terms.
    let (runs, fast, reference) = compare(
        &ScenarioConfig::random(),
        &ExpertConfig::adaptive_legacy(),
        0..8,
    );
    assert!(runs > 10, "PSO barely ran ({runs})");
    assert!(fast < reference);
}
