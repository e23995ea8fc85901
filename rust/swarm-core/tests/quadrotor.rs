//! The quadrotor model (`world::quadrotor`) against closed forms, its flight controller's step
//! responses against documented bounds, the lane-batched step against the single-drone one,
//! and the env on the `quadrotor` preset.

use nalgebra::Vector3;
use swarm_core::config::{ActionLevel, DynamicsModel, QuadrotorParams, ScenarioConfig};
use swarm_core::world::quadrotor::{Attitude, InnerCommand, QuadModel};
use swarm_core::SwarmEnv;

fn presets() -> [(&'static str, QuadrotorParams); 2] {
    [
        ("px4_sih_quadx", QuadrotorParams::px4_sih_quadx()),
        ("crazyflie", QuadrotorParams::crazyflie()),
    ]
}

fn no_drag(mut p: QuadrotorParams) -> QuadrotorParams {
    p.drag_linear = [0.0; 3];
    p.drag_quadratic = [0.0; 3];
    p
}

fn run(
    m: &QuadModel,
    x: &mut Vector3<f64>,
    v: &mut Vector3<f64>,
    a: &mut Attitude,
    c: InnerCommand,
    steps: usize,
    ts: f64,
) {
    for _ in 0..steps {
        m.step(x, v, a, &c, Vector3::zeros(), ts);
    }
}

#[test]
fn hover_at_the_weight_holds_position() {
    for (name, p) in presets() {
        let m = QuadModel::new(&p, 0.1);
        let h = p.hover_rotor_speed_radps();
        let start = Vector3::new(1.0, 2.0, 10.0);
        let (mut x, mut v, mut a) = (start, Vector3::zeros(), Attitude::level(h));
        run(
            &m,
            &mut x,
            &mut v,
            &mut a,
            InnerCommand::MotorSpeeds([h; 4]),
            100,
            0.1,
        );
        assert!((x - start).norm() < 1e-9, "{name}: {x}");
        // The same under the flight controller asked for zero acceleration.
        let (mut x, mut v, mut a) = (start, Vector3::zeros(), Attitude::level(h));
        run(
            &m,
            &mut x,
            &mut v,
            &mut a,
            InnerCommand::Acceleration(Vector3::zeros()),
            100,
            0.1,
        );
        assert!((x - start).norm() < 1e-9, "{name}: {x}");
    }
}

#[test]
fn free_fall_with_the_rotors_stopped() {
    let p = no_drag(QuadrotorParams::px4_sih_quadx());
    let m = QuadModel::new(&p, 0.1);
    let (mut x, mut v, mut a) = (
        Vector3::new(0.0, 0.0, 100.0),
        Vector3::new(3.0, 0.0, 0.0),
        Attitude::level(0.0),
    );
    for k in 1..=30 {
        run(
            &m,
            &mut x,
            &mut v,
            &mut a,
            InnerCommand::MotorSpeeds([0.0; 4]),
            1,
            0.1,
        );
        let t = 0.1 * k as f64;
        let want = Vector3::new(3.0 * t, 0.0, 100.0 - 0.5 * p.gravity_mps2 * t * t);
        assert!((x - want).norm() < 1e-9, "t = {t}: {x} vs {want}");
        assert!((v.z + p.gravity_mps2 * t).abs() < 1e-9);
    }
}

#[test]
fn a_pure_yaw_torque_spins_up_linearly() {
    let p = no_drag(QuadrotorParams::px4_sih_quadx());
    let m = QuadModel::new(&p, 0.1);
    let (ea, eb) = (700.0, 650.0);
    // Rotors 1 and 3 faster: τ_z = k_m·2(η_a² − η_b²), no roll or pitch torque, ω ∥ z so
    // ω × Jω = 0: ω_z(t) = τ_z/J_zz·t.
    let eta = [ea, eb, ea, eb];
    let mut a = Attitude::level(0.0);
    a.rotor_speeds = eta;
    let (mut x, mut v) = (Vector3::new(0.0, 0.0, 10.0), Vector3::zeros());
    let tz = p.torque_coefficient * 2.0 * (ea * ea - eb * eb);
    for k in 1..=10 {
        run(
            &m,
            &mut x,
            &mut v,
            &mut a,
            InnerCommand::MotorSpeeds(eta),
            1,
            0.1,
        );
        let t = 0.1 * k as f64;
        assert!(
            (a.omega.z - tz / p.inertia_kgm2[2] * t).abs() < 1e-9,
            "{}",
            a.omega.z
        );
        assert!(a.omega.xy().norm() < 1e-12);
    }
}

#[test]
fn a_rotor_speed_difference_rolls_at_its_closed_form_rate() {
    let p = no_drag(QuadrotorParams::px4_sih_quadx());
    let m = QuadModel::new(&p, 0.1);
    let (ea, eb) = (700.0, 650.0);
    // The left rotors (1, 4) faster: τ_x = l/√2·2k_η(η_a² − η_b²), α = τ_x/J_xx, φ = α t²/2.
    let eta = [ea, eb, eb, ea];
    let mut a = Attitude::level(0.0);
    a.rotor_speeds = eta;
    let (mut x, mut v) = (Vector3::new(0.0, 0.0, 10.0), Vector3::zeros());
    let tx = p.arm_length_m / 2f64.sqrt() * 2.0 * p.thrust_coefficient * (ea * ea - eb * eb);
    let alpha = tx / p.inertia_kgm2[0];
    for k in 1..=5 {
        run(
            &m,
            &mut x,
            &mut v,
            &mut a,
            InnerCommand::MotorSpeeds(eta),
            1,
            0.1,
        );
        let t = 0.1 * k as f64;
        assert!((a.omega.x - alpha * t).abs() < 1e-9);
        let phi = 0.5 * alpha * t * t;
        assert!((a.q[0] - (phi / 2.0).cos()).abs() < 1e-9, "{:?} {phi}", a.q);
        assert!((a.q[1] - (phi / 2.0).sin()).abs() < 1e-9, "{:?} {phi}", a.q);
    }
}

#[test]
fn the_cruise_trim_is_a_fixed_point() {
    let p = QuadrotorParams::px4_sih_quadx();
    let m = QuadModel::new(&p, 0.1);
    let v0 = Vector3::new(15.0, 0.0, 0.0);
    let a0 = m.trim(&v0);
    let start = Vector3::new(0.0, 0.0, 10.0);
    for c in [
        InnerCommand::MotorSpeeds(a0.rotor_speeds),
        InnerCommand::Acceleration(Vector3::zeros()),
    ] {
        let (mut x, mut v, mut a) = (start, v0, a0);
        run(&m, &mut x, &mut v, &mut a, c, 100, 0.1);
        assert!(
            (x - Vector3::new(150.0, 0.0, 10.0)).norm() < 1e-8,
            "{c:?}: {x}"
        );
    }
    // Nose down by atan(drag / weight) = atan(0.01·15² / 9.81).
    let pitch = (-a0.rotation()[(2, 0)]).asin();
    assert!((pitch - (2.25f64 / 9.81).atan()).abs() < 1e-12, "{pitch}");
}

/// Rise time (10 → 90 %), overshoot (fraction) and 5 % settling time of `y` towards `target`.
fn response(y: &[f64], target: f64, dt: f64) -> (f64, f64, f64) {
    let first = |f: f64| {
        y.iter()
            .position(|&v| v >= f * target)
            .expect("never reached") as f64
            * dt
    };
    let peak = y.iter().cloned().fold(f64::MIN, f64::max);
    let last_out = y
        .iter()
        .rposition(|&v| (v - target).abs() > 0.05 * target.abs())
        .map_or(0, |k| k + 1);
    (
        first(0.9) - first(0.1),
        (peak - target) / target,
        last_out as f64 * dt,
    )
}

#[test]
fn flight_controller_step_responses_are_within_documented_bounds() {
    let dt = 0.005;
    for (name, p) in presets() {
        let m = QuadModel::new(&p, dt);
        let h = p.hover_rotor_speed_radps();
        let level = || {
            (
                Vector3::new(0.0, 0.0, 10.0),
                Vector3::zeros(),
                Attitude::level(h),
            )
        };
        let weight = p.mass_kg * p.gravity_mps2;
        // Acceleration: a_x = 3 m/s² from hover (the net acceleration, dv/dt).
        let (mut x, mut v, mut a) = level();
        let mut ax = Vec::new();
        for _ in 0..400 {
            let v0 = v.x;
            run(
                &m,
                &mut x,
                &mut v,
                &mut a,
                InnerCommand::Acceleration(Vector3::new(3.0, 0.0, 0.0)),
                1,
                dt,
            );
            ax.push((v.x - v0) / dt);
        }
        let (rise, over, settle) = response(&ax, 3.0, dt);
        assert!(
            rise <= 0.3 && over <= 0.05 && settle <= 0.75,
            "{name} acceleration: {rise} {over} {settle}"
        );
        assert!(
            (x.z - 10.0).abs() < 0.1,
            "{name}: altitude held within 0.1 m while tilting, {}",
            x.z
        );
        // Attitude: roll 0.2 rad at the weight's thrust.
        let (mut x, mut v, mut a) = level();
        let mut roll = Vec::new();
        let c = InnerCommand::AttitudeThrust {
            rpy: Vector3::new(0.2, 0.0, 0.0),
            thrust: weight,
        };
        for _ in 0..400 {
            run(&m, &mut x, &mut v, &mut a, c, 1, dt);
            let r = a.rotation();
            roll.push(r[(2, 1)].atan2(r[(2, 2)]));
        }
        let (rise, over, settle) = response(&roll, 0.2, dt);
        assert!(
            rise <= 0.3 && over <= 0.05 && settle <= 0.75,
            "{name} attitude: {rise} {over} {settle}"
        );
        // Body rate: 1 rad/s about x.
        let (mut x, mut v, mut a) = level();
        let mut rate = Vec::new();
        let c = InnerCommand::BodyRatesThrust {
            rates: Vector3::new(1.0, 0.0, 0.0),
            thrust: weight,
        };
        for _ in 0..400 {
            run(&m, &mut x, &mut v, &mut a, c, 1, dt);
            rate.push(a.omega.x);
        }
        let (rise, over, settle) = response(&rate, 1.0, dt);
        assert!(
            rise <= 0.15 && over <= 0.25 && settle <= 0.5,
            "{name} body rate: {rise} {over} {settle}"
        );
    }
}

#[test]
fn lanes_match_single_drones_bit_for_bit() {
    let p = QuadrotorParams::px4_sih_quadx();
    let m = QuadModel::new(&p, 0.1);
    // 6, 12 and 20 live drones: with AVX-512 one padded 8-wide lane; one 8-wide and one
    // 4-wide; two 8-wide and one 4-wide (with AVX2 alone: 4-wide lanes, the last padded).
    for (level, n) in [
        ActionLevel::Acceleration,
        ActionLevel::AttitudeThrust,
        ActionLevel::BodyRatesThrust,
        ActionLevel::MotorSpeeds,
    ]
    .into_iter()
    .flat_map(|l| [(l, 7), (l, 13), (l, 21)])
    {
        let mut pos: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(i as f64, 0.5 * i as f64, 10.0))
            .collect();
        let mut vel: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(15.0 - i as f64, 0.3, -0.1))
            .collect();
        let mut att: Vec<Attitude> = vel.iter().map(|v| m.trim(v)).collect();
        let (mut p2, mut v2, mut a2) = (pos.clone(), vel.clone(), att.clone());
        let alive: Vec<bool> = (0..n).map(|i| i != 3).collect();
        let wind = Vector3::new(0.1, 0.0, 0.0);
        for k in 0..5 {
            let cmd = |i: usize| {
                let a = [0.3 * ((i + k) as f32).sin(), -0.2, 0.1 * i as f32, 0.05];
                match level {
                    ActionLevel::Acceleration => InnerCommand::Acceleration(Vector3::new(
                        a[0] as f64 * 5.0,
                        a[1] as f64 * 5.0,
                        a[2] as f64,
                    )),
                    _ => m.command_for(level, &a),
                }
            };
            m.step_all(&alive, &mut pos, &mut vel, &mut att, cmd, wind, 0.1);
            for i in (0..n).filter(|&i| alive[i]) {
                m.step(&mut p2[i], &mut v2[i], &mut a2[i], &cmd(i), wind, 0.1);
            }
        }
        assert_eq!(pos, p2, "{level:?} n {n}");
        assert_eq!(vel, v2, "{level:?} n {n}");
        assert_eq!(att, a2, "{level:?} n {n}");
        assert_eq!(
            pos[3],
            Vector3::new(3.0, 1.5, 10.0),
            "a crashed drone does not move"
        );
    }
}

#[test]
fn the_quadrotor_preset_cruises_its_slots_with_zero_actions() {
    let cfg = ScenarioConfig::quadrotor();
    assert_eq!(cfg.dynamics.model, DynamicsModel::Quadrotor);
    let mut env = SwarmEnv::new(cfg.clone(), 3).unwrap();
    assert_eq!(
        env.obs_dim(),
        cfg.observation.obs_dim(cfg.swarm.n_groups) + 9
    );
    assert_eq!(env.state_dim(), 20 * 12 + 13 * 3 + 1);
    assert_eq!(env.action_dim(), 3);
    env.reset(Some(3));
    let n = env.n_drones();
    for _ in 0..20 {
        env.step(&vec![0.0; 3 * n]).unwrap();
    }
    let w = &env.world;
    for i in 0..n {
        assert!(
            (w.pos[i] - w.slot(i)).norm() < 1e-8,
            "drone {i} off its slot: {}",
            (w.pos[i] - w.slot(i)).norm()
        );
    }
    // The attitude block: body x of a trimmed cruise is pitched down, no body rates.
    let d = env.obs_dim();
    let obs = &env.observations()[..d];
    assert!(
        obs[d - 9] > 0.97 && obs[d - 7] < -0.2,
        "{:?}",
        &obs[d - 9..]
    );
    assert!(obs[d - 3..].iter().all(|&x| x.abs() < 1e-6));
}

#[test]
fn every_action_level_steps_and_validates() {
    for level in [
        ActionLevel::AttitudeThrust,
        ActionLevel::BodyRatesThrust,
        ActionLevel::MotorSpeeds,
    ] {
        let mut cfg = ScenarioConfig::quadrotor();
        cfg.dynamics.action = level;
        let mut env = SwarmEnv::new(cfg, 1).unwrap();
        env.reset(Some(1));
        let n = env.n_drones();
        assert_eq!(env.action_dim(), 4);
        assert!(
            env.step(&vec![0.0; 3 * n]).is_err(),
            "3 values per drone are rejected at {level:?}"
        );
        env.step(&vec![0.1; 4 * n]).unwrap();
        assert!(env.observations().iter().all(|x| x.is_finite()));
    }
    let mut cfg = ScenarioConfig::random();
    cfg.dynamics.action = ActionLevel::MotorSpeeds;
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "dynamics.action", "{e}");
    let mut cfg = ScenarioConfig::quadrotor();
    cfg.dynamics.quadrotor.inner_rate_hz = 100.0;
    assert_eq!(
        cfg.validate().unwrap_err().field,
        "dynamics.quadrotor.inner_rate_hz"
    );
    let mut cfg = ScenarioConfig::quadrotor();
    cfg.dynamics.quadrotor.rotor_speed_limits_radps = [0.0, 600.0];
    assert_eq!(
        cfg.validate().unwrap_err().field,
        "dynamics.quadrotor.rotor_speed_limits_radps"
    );
}
