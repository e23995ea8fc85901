//! Field sensing (`sensor.model = range_bearing` and the multi-target tracker) in the env:
//! the `field` preset flown by the expert, what reaches downstream, the tracking metrics,
//! determinism and restoring mid-episode, and the `position` sensing left as it was.

mod common;

use common::episode;
use swarm_core::config::{SensorModel, TrackerConfig};
use swarm_core::control::expert::ExpertConfig;
use swarm_core::{ScenarioConfig, SwarmEnv};

fn field_point_mass() -> ScenarioConfig {
    let mut c = ScenarioConfig::field();
    c.dynamics = Default::default();
    c
}

#[test]
fn the_field_preset_is_range_bearing_on_the_quadrotor() {
    let c = ScenarioConfig::field();
    assert_eq!(c.sensor.model, SensorModel::RangeBearing);
    assert!(c.sensor.dropouts_on() && c.sensor.delay_steps == 1 && c.wind.on());
    assert_eq!(ScenarioConfig::preset("field"), Some(c.clone()));
    c.validate().unwrap();
}

#[test]
fn downstream_sees_confirmed_tracks_only() {
    let mut env = SwarmEnv::new(field_point_mass(), 7).unwrap();
    env.reset(Some(7));
    // At reset nothing is confirmed yet (M = 3 hits are needed).
    assert!(env.world.filters.is_empty());
    assert!(env.world.measurements.is_empty());
    let n = env.n_drones();
    let zero = vec![0.0f32; 3 * n];
    let mut seen = false;
    for _ in 0..40 {
        env.step(&zero).unwrap();
        let w = &env.world;
        assert_eq!(w.filters.len(), w.track_ids.len());
        assert_eq!(w.filters.len(), w.tracker.confirmed().count());
        seen |= !w.filters.is_empty();
        // Every detection the tracker was given came from a live drone within range.
        for d in &w.scan {
            assert!(w.alive[d.drone as usize]);
            assert!(d.rbe[0] <= w.cfg.sensor.range_bearing.max_range_m + 1.0);
        }
    }
    assert!(seen, "no track confirmed in 4 s");
    let m = env.metrics();
    let t = m.tracking.expect("tracking figures with range_bearing");
    assert!(t.gospa_m.is_finite() && t.gospa_m >= 0.0);
    assert!(ScenarioConfig::random().sensor.model == SensorModel::Position);
    let (env_pos, _) = episode(ScenarioConfig::random(), ExpertConfig::adaptive(), 3);
    assert!(env_pos.metrics().tracking.is_none());
}

#[test]
fn deterministic_and_restorable_mid_episode() {
    let cfg = ScenarioConfig::field();
    let run = |restore_at: Option<usize>| {
        let mut env = SwarmEnv::new(cfg.clone(), 21).unwrap();
        env.reset(Some(21));
        let n = env.n_drones();
        let a: Vec<f32> = (0..3 * n).map(|i| ((i % 5) as f32 - 2.0) * 0.1).collect();
        for k in 0..60 {
            if Some(k) == restore_at {
                env = SwarmEnv::from_state_bytes(&env.to_state_bytes()).unwrap();
            }
            env.step(&a).unwrap();
        }
        (env.world.tracker.clone(), env.metrics())
    };
    let (a, ma) = run(None);
    let (b, mb) = run(Some(30));
    assert_eq!(a, b);
    assert_eq!(ma, mb);
}

#[test]
fn the_adaptive_expert_flies_field_episodes() {
    for seed in [1, 2, 3] {
        let (env, tr) = episode(ScenarioConfig::field(), ExpertConfig::adaptive(), seed);
        let m = env.metrics();
        let t = m.tracking.clone().unwrap();
        assert!(
            t.gospa_m < 3.0,
            "seed {seed}: GOSPA {} m over the episode",
            t.gospa_m
        );
        assert!(tr.steps > 0);
        assert!(
            m.obstacle_collisions + m.drone_collisions == 0,
            "seed {seed}: {m:?}"
        );
    }
}

#[test]
fn bad_tracker_and_sensor_settings_name_their_field() {
    let mut c = ScenarioConfig::field();
    c.tracker = TrackerConfig {
        confirm_hits: 5,
        confirm_window: 4,
        ..Default::default()
    };
    assert_eq!(c.validate().unwrap_err().field, "tracker.confirm_hits");
    let mut c = ScenarioConfig::field();
    c.sensor.range_bearing.fov_deg = 400.0;
    assert_eq!(
        c.validate().unwrap_err().field,
        "sensor.range_bearing.fov_deg"
    );
    let mut c = ScenarioConfig::field();
    c.sensor.range_bearing.p_detect = f64::NAN;
    assert_eq!(
        c.validate().unwrap_err().field,
        "sensor.range_bearing.p_detect"
    );
    for d in [-1.0, 10.5, f64::NAN] {
        let mut c = ScenarioConfig::field();
        c.tracker.merge_distance_m = d;
        assert_eq!(c.validate().unwrap_err().field, "tracker.merge_distance_m");
    }
    for v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut c = ScenarioConfig::field();
        c.tracker.score_confirm = v;
        assert_eq!(c.validate().unwrap_err().field, "tracker.score_confirm");
    }
    for v in [0.0, 1.0, f64::NAN, f64::NEG_INFINITY] {
        let mut c = ScenarioConfig::field();
        c.tracker.score_delete = v;
        assert_eq!(c.validate().unwrap_err().field, "tracker.score_delete");
    }
}

#[test]
fn more_confirmed_tracks_than_obstacle_slots_are_observed_without_fault() {
    // Heavy clutter confirmed at once (1 of 1): well over MAX_OBSTACLES (64) confirmed
    // tracks after the first step, under both initiations and both pair searches. The
    // observation keeps its nearest slots; every value stays finite.
    use swarm_core::config::{Initiation, MAX_OBSTACLES};
    use swarm_core::world::spatial::PairSearch;
    for initiation in [Initiation::SinglePoint, Initiation::TwoPoint] {
        for search in [PairSearch::Grid, PairSearch::AllPairs] {
            let mut c = ScenarioConfig::field();
            c.sensor.range_bearing.clutter_rate = 12.0;
            c.tracker = TrackerConfig {
                confirm_hits: 1,
                confirm_window: 1,
                max_tracks: 1024,
                max_speed_mps: 200.0,
                initiation,
                ..Default::default()
            };
            let mut env = SwarmEnv::new(c.clone(), 5).unwrap();
            env.set_pair_search(search);
            env.reset(Some(5));
            let a = vec![0.0f32; env.action_dim() * c.n_drones()];
            let mut most = 0;
            for _ in 0..6 {
                env.step(&a).unwrap();
                most = most.max(env.world.filters.len());
                assert!(env.observations().iter().all(|x| x.is_finite()));
            }
            assert!(
                most > MAX_OBSTACLES,
                "{initiation:?}: at most {most} confirmed tracks"
            );
        }
    }
}
