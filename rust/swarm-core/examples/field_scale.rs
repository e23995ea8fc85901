//! Tracking quality and step cost of `range_bearing` sensing as the swarm grows: the `large`
//! family (`groups` diamonds of 4 drones) with the field sensors and the tracker at their
//! defaults, for `merge_distance_m` 0 (the default) and 1 m, and with 1 m and no clutter
//! (`clutter_rate` 0: what is left without clutter), each of the last two under M-of-N
//! confirmation (the default) and the track score. The drones hold the formation at cruise
//! (zero actions, no avoidance; `live_drones` is the mean number still flying, and scanning,
//! per step). Per step, averaged over all steps of the episodes: the scenario's obstacles,
//! the tracker's confirmed and tentative tracks and the share of steps it holds `max_tracks`;
//! the tracking figures are the episodes' own (`metrics().tracking`, whose means include the
//! reset step), weighted by their records; the measurements (targets' and clutter) per drone of
//! the swarm and step. A `position` row per swarm size (labelled fixes, no tracker) gives the
//! step's cost without the tracker. The time columns are the median over 3 rounds of the same
//! episodes (one thread, wall time of the steps), per drone of the swarm and per measurement.
//! `cargo run --release --example field_scale -- [episodes=5] [steps=150] [first seed=2810000]`
use swarm_core::config::{Confirmation, SensorModel};
use swarm_core::env::Status;
use swarm_core::{ScenarioConfig, SwarmEnv};

/// Sums over the steps of a run.
#[derive(Default)]
struct Sums {
    steps: usize,
    live: usize,
    at_cap: usize,
    /// The tracking figures' records (steps and reset steps).
    records: usize,
    obstacles: usize,
    confirmed: usize,
    tentative: usize,
    false_tracks: f64,
    missed: f64,
    gospa: f64,
    id_switches: usize,
    measurements: usize,
}

/// `episodes` episodes of `steps` steps from seed `first` on: the sums and the seconds taken.
fn run(cfg: &ScenarioConfig, episodes: u64, steps: usize, first: u64) -> (Sums, f64) {
    let zero = vec![0.0f32; cfg.action_dim() * cfg.n_drones()];
    let mut env = SwarmEnv::new(cfg.clone(), first).expect("a valid config");
    let (mut s, mut seconds) = (Sums::default(), 0.0);
    for e in 0..episodes {
        env.reset(Some(first + e));
        let t0 = std::time::Instant::now();
        let mut k = 0;
        while k < steps && env.status() != Status::Done {
            env.step(&zero).expect("valid actions");
            let t = &env.world.tracker;
            let c = t.confirmed().count();
            s.confirmed += c;
            s.tentative += t.tracks.len() - c;
            s.at_cap += usize::from(t.tracks.len() >= cfg.tracker.max_tracks);
            s.obstacles += env.world.obstacles.len();
            s.live += env.world.alive.iter().filter(|&&a| a).count();
            s.measurements += env.world.scan.len();
            k += 1;
        }
        seconds += t0.elapsed().as_secs_f64();
        s.steps += k;
        if let Some(m) = env.metrics().tracking {
            let records = (k + 1) as f64;
            s.false_tracks += m.false_tracks_per_step * records;
            s.missed += m.missed_targets_per_step * records;
            s.gospa += m.gospa_m * records;
            s.id_switches += m.id_switches;
            s.records += k + 1;
        }
    }
    (s, seconds)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: u64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (episodes, steps, first) = (arg(1, 5), arg(2, 150) as usize, arg(3, 2_810_000));
    println!(
        "# cargo run --release --example field_scale -- {episodes} {steps} {first}  \
         (seeds {first}+, zero actions, one thread, median wall time of 3 rounds)"
    );
    println!(
        "drones tracker live_drones obstacles confirmed_tracks tentative_tracks at_max_tracks \
         false_tracks missed_targets id_switches_per_episode gospa_m measurements_per_drone \
         us_per_drone_step us_per_measurement"
    );
    for groups in [3, 30, 300] {
        let (m_of_n, score) = (Confirmation::MOfN, Confirmation::Score);
        for tracker in [
            None,
            Some((0.0, 1.0, m_of_n)),
            Some((1.0, 1.0, m_of_n)),
            Some((1.0, 0.0, m_of_n)),
            Some((1.0, 1.0, score)),
            Some((1.0, 0.0, score)),
        ] {
            let mut cfg = ScenarioConfig::large_with(groups);
            if let Some((d, clutter, confirmation)) = tracker {
                cfg.sensor.model = SensorModel::RangeBearing;
                cfg.sensor.range_bearing.clutter_rate = clutter;
                cfg.tracker.merge_distance_m = d;
                cfg.tracker.confirmation = confirmation;
            }
            let n = cfg.n_drones();
            let mut times = Vec::new();
            let mut sums = Sums::default();
            for _ in 0..3 {
                let (s, t) = run(&cfg, episodes, steps, first);
                times.push(t);
                sums = s;
            }
            times.sort_by(f64::total_cmp);
            let us = times[1] / (sums.steps * n) as f64 * 1e6;
            let us_per_measurement = times[1] / sums.measurements.max(1) as f64 * 1e6;
            let measurements = sums.measurements as f64 / (sums.steps * n) as f64;
            let per = |x: usize| x as f64 / sums.steps as f64;
            let per_record = |x: f64| x / sums.records.max(1) as f64;
            let (live, obstacles) = (per(sums.live), per(sums.obstacles));
            match tracker {
                None => println!("{n} position {live:.1} {obstacles:.1} – – – – – – – – {us:.3} –"),
                Some((d, c, confirmation)) => println!(
                    "{n} merge_distance_m={d},clutter_rate={c},confirmation={} {live:.1} {obstacles:.1} {:.1} {:.1} {:.2} {:.2} {:.2} {:.1} {:.2} {measurements:.2} {us:.3} {us_per_measurement:.3}",
                    if confirmation == score { "score" } else { "m_of_n" },
                    per(sums.confirmed),
                    per(sums.tentative),
                    per(sums.at_cap),
                    per_record(sums.false_tracks),
                    per_record(sums.missed),
                    sums.id_switches as f64 / episodes as f64,
                    per_record(sums.gospa),
                ),
            }
        }
    }
}
