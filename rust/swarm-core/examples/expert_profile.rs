//! Closed-loop expert timing for profiling (also the run used under callgrind): per-run PSO,
//! per-step control time, one thread. `pso_us median` is over all PSO runs of all episodes
//! pooled; `median_of_episode_medians` is the median over episodes of each episode's median,
//! the figure `swarm_env.bench.bench_expert` reports (`pso_us_per_run_median`; it runs one
//! untimed warm-up episode first). On the paper scenario, seeds 0–4, the two agree within a
//! few µs.
//! `cargo run --release --example expert_profile -- [paper|random|large] [paper|adaptive] [episodes] [groups]`
//! (`groups` > 0 replaces the scenario's number of subgroups, 4 drones each: 3 → 12 drones,
//! 30 → 120, 300 → 1,200; `large` is `ScenarioConfig::large_with(groups)`, the grid of
//! diamonds with scaled obstacles, 300 groups by default). `SWARM_REFERENCE_FITNESS=1` uses
//! the reference PSO fitness; `SWARM_PSO_DECOMPOSITION=joint|per_group|auto` sets
//! `ExpertConfig::pso_decomposition` (default `auto`); `SWARM_EXPERT_OVERRIDES='{"settle_steps": 0}'`
//! sets any other fields. Also prints the episodes' collisions,
//! smallest drone–obstacle distance and mean formation RMS (to compare decompositions).
use swarm_core::control::expert::{run_episode, Expert, ExpertConfig};
use swarm_core::env::metrics::percentiles;
use swarm_core::{ScenarioConfig, SwarmEnv};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let groups = args
        .get(4)
        .and_then(|s| s.parse::<usize>().ok())
        .unwrap_or(0);
    let mut sc = match args.get(1).map(String::as_str) {
        Some("random") => ScenarioConfig::random(),
        Some("large") => ScenarioConfig::large_with(if groups > 0 { groups } else { 300 }),
        _ => ScenarioConfig::paper(),
    };
    let mut ex = match args.get(2).map(String::as_str) {
        Some("paper") => ExpertConfig::paper(),
        _ => ExpertConfig::adaptive(),
    };
    if let Ok(m) = std::env::var("SWARM_PSO_DECOMPOSITION") {
        ex.pso_decomposition = serde_json::from_value(serde_json::Value::String(m))
            .expect("SWARM_PSO_DECOMPOSITION: joint, per_group or auto");
    }
    if let Ok(j) = std::env::var("SWARM_EXPERT_OVERRIDES") {
        // JSON of ExpertConfig fields on top of the variant's, e.g. '{"settle_steps": 0}'.
        let mut v = serde_json::to_value(&ex).unwrap();
        let o: serde_json::Value = serde_json::from_str(&j).expect("SWARM_EXPERT_OVERRIDES: JSON");
        for (k, x) in o.as_object().expect("SWARM_EXPERT_OVERRIDES: an object") {
            v[k] = x.clone();
        }
        ex = serde_json::from_value(v).expect("SWARM_EXPERT_OVERRIDES: ExpertConfig fields");
    }
    let episodes: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    if groups > 0 {
        sc.swarm.n_groups = groups;
    }
    let (mut pso, mut step, mut mpc) = (Vec::new(), Vec::new(), Vec::new());
    let mut steps = 0usize;
    let (mut collisions, mut dmin, mut rms) = (0usize, f64::INFINITY, 0.0);
    // Per-episode PSO medians: `swarm_env.bench.bench_expert`'s figure is their median.
    let mut episode_pso_medians = Vec::new();
    let t0 = std::time::Instant::now();
    for seed in 0..episodes {
        let mut env = SwarmEnv::new(sc.clone(), seed).unwrap();
        env.reset(Some(seed));
        let mut expert = Expert::new(ex.clone(), &env).unwrap();
        expert.use_reference_fitness(std::env::var_os("SWARM_REFERENCE_FITNESS").is_some());
        run_episode(&mut env, &mut expert, None).unwrap();
        pso.extend_from_slice(&env.report.pso_us);
        if !env.report.pso_us.is_empty() {
            episode_pso_medians.push(percentiles(&env.report.pso_us).0);
        }
        step.extend_from_slice(&env.report.step_us);
        mpc.extend_from_slice(&env.report.mpc_us);
        steps += env.world.k;
        let m = env.metrics();
        collisions += m.collisions;
        dmin = dmin.min(m.min_obstacle_distance_continuous_m);
        rms += m.formation_rms_m / episodes as f64;
    }
    let wall = t0.elapsed().as_secs_f64();
    let (pm, pp) = percentiles(&pso);
    let (sm, sp) = percentiles(&step);
    let (mm, _) = percentiles(&mpc);
    let (pem, _) = percentiles(&episode_pso_medians);
    println!(
        "drones={} episodes={episodes} steps={steps} pso_runs={} pso_us median={pm:.1} p95={pp:.1} \
         median_of_episode_medians={pem:.1} \
         step_us median={sm:.1} p95={sp:.1} mpc_us median={mm:.2} decisions/s={:.0} \
         collisions={collisions} min_obstacle_distance_m={dmin:.3} formation_rms_m={rms:.3}",
        sc.n_drones(),
        pso.len(),
        steps as f64 * sc.n_drones() as f64 / wall
    );
}
