//! `coast_through_dropouts`: while a constant-turn obstacle's measurements are
//! lost, the expert's belief keeps following the turn from the last measured estimate; without
//! it the belief is the filter's straight-line prediction and ω̂ decays to 0.

use swarm_core::config::{MotionModel, ObstacleSpec, ObstaclesConfig};
use swarm_core::control::expert::{Expert, ExpertConfig};
use swarm_core::{ScenarioConfig, SwarmEnv};

/// One obstacle turning at 0.25 rad/s at 12 m/s far to the side of the swarm (no avoidance),
/// measured with 0.1 m noise; dropouts possible (rarely) so the tracker reports them.
fn scenario() -> ScenarioConfig {
    let mut sc = ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit {
            obstacles: vec![ObstacleSpec {
                position_m: [60.0, 150.0, 10.0],
                velocity_mps: [12.0, 0.0, 0.0],
                motion: MotionModel::ConstantTurn {
                    turn_rate_rad_s: 0.25,
                },
            }],
        },
        ..ScenarioConfig::paper()
    };
    sc.sensor.noise_sigma_m = 0.1;
    sc.sensor.dropout_probability = 1e-12;
    sc.sensor.dropout_mean_steps = 1.0;
    sc.validate().unwrap();
    sc
}

/// Runs 40 steps with measurements, then `lost` steps without any; returns the error of the
/// expert's belief and of the filter's estimate against the true obstacle position, m.
fn belief_error(coast: bool, lost: usize) -> (f64, f64) {
    let sc = scenario();
    let mut env = SwarmEnv::new(sc, 3).unwrap();
    env.reset(Some(3));
    let ex = ExpertConfig {
        turn_prediction: true,
        coast_through_dropouts: coast,
        ..ExpertConfig::adaptive()
    };
    let mut expert = Expert::new(ex, &env).unwrap();
    let mut actions = vec![0.0f32; 3 * env.n_drones()];
    for k in 0..40 + lost {
        if k == 40 {
            // Every measurement from now on is lost.
            env.world.cfg.sensor.dropout_probability = 1.0;
            env.world.cfg.sensor.dropout_mean_steps = 1e9;
        }
        actions.copy_from_slice(expert.act(&mut env).unwrap());
        env.step(&actions).unwrap();
    }
    // The belief of the next step (the expert acts on the state after the last loss).
    expert.act(&mut env).unwrap();
    assert_eq!(env.world.disturbance.dropped[0], lost > 0);
    let truth = env.world.obstacles[0].pos;
    let belief = expert.believed_obstacle_position(&env, 0);
    let filter = env.world.filters[0].position();
    ((belief - truth).norm(), (filter - truth).norm())
}

#[test]
fn the_belief_follows_the_turn_through_a_dropout() {
    // 1.2 s without measurements: the straight line drifts ≈ ½·ω·v·t² ≈ 2.2 m off the arc,
    // more with the filter's lag (measured 3.3 m). Coasting follows the arc; what is left
    // (measured 0.93 m, from 0.16 m with measurements) is the constant-velocity filter's own
    // lag on a turn (its velocity estimate trails the true heading), carried along the arc.
    let (coasting, filter) = belief_error(true, 12);
    let (straight, filter_off) = belief_error(false, 12);
    assert_eq!(filter, filter_off, "the filter is the same either way");
    assert!(filter > 2.5, "the filter's straight line: {filter} m");
    assert_eq!(
        straight, filter,
        "without coasting the belief is the filter's estimate"
    );
    assert!(
        coasting < 1.2 && coasting < straight / 3.0,
        "coasting: {coasting} m vs {straight} m"
    );
    // Longer dropouts: the gap widens (the arc bends away from the straight line as t²).
    let (c15, s15) = belief_error(true, 15);
    assert!(c15 < s15 / 4.0, "15 steps: {c15} vs {s15} m");
    // With measurements arriving the two agree (no dropout, nothing to coast through).
    let (a, _) = belief_error(true, 0);
    let (b, _) = belief_error(false, 0);
    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
}
