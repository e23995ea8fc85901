//! Core env step timing for profiling (also the run used under perf / callgrind): the `large`
//! family with uniformly random actions, one thread, thread CPU time per drone-step.
//! `cargo run --release --example env_profile -- [groups=300] [steps=400] [grid|all_pairs] [batch worlds=0] [position|range_bearing|range_bearing_single_point|quadrotor]`
//! (`groups` diamonds of 4 drones: 3 → 12 drones, 30 → 120, 300 → 1,200). The env resets
//! when its episode is done, as `swarm-env bench` does. With `batch worlds` > 0 a
//! `BatchEnv` of that many worlds is stepped instead (sequentially, on this thread). The last
//! argument picks the sensor model (`range_bearing`: the field sensors and the tracker at
//! their defaults; `range_bearing_single_point`: with single-point track initiation) or, with
//! `quadrotor`, the rigid-body dynamics (position sensing).
use swarm_core::config::{DynamicsModel, Initiation, SensorModel};
use swarm_core::env::batch::BatchEnv;
use swarm_core::env::Status;
use swarm_core::world::spatial::PairSearch;
use swarm_core::{ScenarioConfig, SwarmEnv};

/// This thread's CPU time, s (Linux: /proc/thread-self/schedstat, ns resolution).
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map(|ns| ns * 1e-9)
        .unwrap_or(f64::NAN)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let groups: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(300);
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(400);
    let search = match args.get(3).map(String::as_str) {
        Some("all_pairs") => PairSearch::AllPairs,
        _ => PairSearch::Grid,
    };
    let worlds: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut cfg = ScenarioConfig::large_with(groups);
    match args.get(5).map(String::as_str) {
        Some("range_bearing") => cfg.sensor.model = SensorModel::RangeBearing,
        Some("range_bearing_single_point") => {
            cfg.sensor.model = SensorModel::RangeBearing;
            cfg.tracker.initiation = Initiation::SinglePoint;
        }
        Some("quadrotor") => cfg.dynamics.model = DynamicsModel::Quadrotor,
        _ => {}
    }
    let n = cfg.n_drones();
    // xorshift64*: deterministic uniform actions in [-1, 1].
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        ((x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let rows = n * worlds.max(1);
    let acts: Vec<Vec<f32>> = (0..8)
        .map(|_| (0..3 * rows).map(|_| next()).collect())
        .collect();
    let (t0, c0);
    if worlds == 0 {
        let mut env = SwarmEnv::new(cfg.clone(), 0).unwrap();
        env.set_pair_search(search);
        env.reset(Some(0));
        for a in acts.iter().take(4) {
            env.step(a).unwrap();
        }
        env.reset(Some(0));
        t0 = std::time::Instant::now();
        c0 = thread_cpu_s();
        let mut resets = 0;
        for k in 0..steps {
            if env.status() == Status::Done {
                env.reset(None);
                resets += 1;
            }
            env.step(&acts[k % 8]).unwrap();
        }
        eprintln!("resets={resets} obs_dim={}", env.obs_dim());
    } else {
        let seeds: Vec<u64> = (0..worlds as u64).collect();
        let mut b = BatchEnv::new(&cfg, &seeds).unwrap();
        b.set_parallel(false);
        let mut obs = vec![0.0f32; b.rows() * b.obs_dim()];
        t0 = std::time::Instant::now();
        c0 = thread_cpu_s();
        let mut ends = 0;
        for k in 0..steps {
            b.step(&acts[k % 8]).unwrap();
            b.write_observations(&mut obs);
            ends += (0..worlds).filter(|&e| b.ended(e)).count();
        }
        eprintln!("episode ends={ends} obs_dim={}", b.obs_dim());
    }
    let cpu = thread_cpu_s() - c0;
    let wall = t0.elapsed().as_secs_f64();
    let ds = (steps * rows) as f64;
    println!(
        "drones={n} rows={rows} steps={steps} search={search:?} thread_cpu_us_per_drone={:.3} \
         wall_us_per_drone={:.3} agent_steps_per_s_cpu={:.0}",
        cpu / ds * 1e6,
        wall / ds * 1e6,
        ds / cpu
    );
}
