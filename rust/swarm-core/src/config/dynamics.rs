//! How the drones move: the dynamics model, the level an action commands, and the quadrotor's
//! parameters (data only; the dynamics are `world::quadrotor`).

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// How the drones move (SPEC §1 is the point mass; the quadrotor is the rigid-body model of
/// `world::quadrotor`) and which command a policy's action is.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicsConfig {
    pub model: DynamicsModel,
    /// What one drone's action commands; the point mass takes `acceleration` only.
    pub action: ActionLevel,
    /// The quadrotor's parameters (read when `model` is `quadrotor`).
    pub quadrotor: QuadrotorParams,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        Self {
            model: DynamicsModel::PointMass,
            action: ActionLevel::Acceleration,
            quadrotor: QuadrotorParams::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsModel {
    /// The paper's double integrator (eq. 2–6): the commanded acceleration acts at once.
    PointMass,
    /// A rigid-body quadrotor with first-order motors and an onboard flight controller.
    Quadrotor,
}

/// The command a normalised action a ∈ [−1, 1]^A stands for.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ActionLevel {
    /// A = 3: the acceleration u = (a_xy·max_acc projected on the disc, a_z·max_acc_z), m/s²
    /// (SPEC §6); on the quadrotor tracked by the onboard geometric controller, yaw held at 0.
    Acceleration,
    /// A = 4: roll and pitch ±max_tilt, yaw ±π (rad), collective thrust (a₄ + 1)/2·T_max.
    AttitudeThrust,
    /// A = 4: body rates ±max_body_rate (rad/s), collective thrust (a₄ + 1)/2·T_max.
    BodyRatesThrust,
    /// A = 4: rotor speeds η_min + (a_i + 1)/2·(η_max − η_min).
    MotorSpeeds,
}

impl ActionLevel {
    /// A, the length of one drone's action.
    pub fn dim(self) -> usize {
        match self {
            Self::Acceleration => 3,
            _ => 4,
        }
    }
}

/// Physical parameters of a rigid-body quadrotor in the X layout, and the gains of its onboard
/// flight controller. Body frame: x forward, y left, z up (the world's frame at zero attitude);
/// rotor i sits at arm_length·(±1/√2, ±1/√2, 0): 1 front-left, 2 front-right, 3 rear-right,
/// 4 rear-left; rotors 1 and 3 make a +z reaction torque, 2 and 4 a −z one. SI units.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct QuadrotorParams {
    /// m, kg.
    pub mass_kg: f64,
    /// Diagonal of the inertia tensor J in the body frame (Jxx, Jyy, Jzz), kg·m².
    pub inertia_kgm2: [f64; 3],
    /// Distance from the centre of mass to each rotor hub, m.
    pub arm_length_m: f64,
    /// k_η: rotor thrust T_i = k_η·η_i², N/(rad/s)².
    pub thrust_coefficient: f64,
    /// k_m: rotor reaction torque k_m·η_i² about body z, N·m/(rad/s)².
    pub torque_coefficient: f64,
    /// τ_m: first-order motor lag, η̇ = (η_cmd − η)/τ_m, s.
    pub motor_time_constant_s: f64,
    /// Rotor-speed limits [η_min, η_max], rad/s (commands and speeds stay inside).
    pub rotor_speed_limits_radps: [f64; 2],
    /// Linear body drag: F_b = −diag(c)·v_b, N/(m/s), body axes.
    pub drag_linear: [f64; 3],
    /// Quadratic body drag: F_b = −‖v_b‖·diag(c)·v_b, N/(m/s)², body axes (RotorPy's c_D).
    pub drag_quadratic: [f64; 3],
    /// g, m/s².
    pub gravity_mps2: f64,
    /// Rate of the integrator and of the onboard controller inside each control step, Hz
    /// (≥ 200): RK4 substeps of Ts / ⌈Ts·rate⌉.
    pub inner_rate_hz: f64,
    /// Attitude loop, per body axis: τ = J·(−k_R ⊙ e_R − k_ω ⊙ e_ω) + ω × Jω; k_R in 1/s².
    pub attitude_p: [f64; 3],
    /// k_ω, 1/s.
    pub attitude_d: [f64; 3],
    /// Body-rate loop (`body_rates_thrust`): τ = J·k_rate ⊙ (ω_cmd − ω) + ω × Jω, 1/s.
    pub rate_p: [f64; 3],
    /// Largest tilt of the thrust axis the acceleration and attitude levels command, deg.
    pub max_tilt_deg: f64,
    /// Body rates a `body_rates_thrust` action of ±1 commands (roll, pitch, yaw), rad/s.
    pub max_body_rate_radps: [f64; 3],
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self::px4_sih_quadx()
    }
}

impl QuadrotorParams {
    /// A 1 kg quadrotor with the parameters of PX4's simulator-in-hardware airframe
    /// `10040_sihsim_quadx` (SIH_MASS 1 kg, SIH_IXX/IYY 0.025, SIH_IZZ 0.030 kg·m², SIH_T_MAX
    /// 5 N and SIH_Q_MAX 0.1 N·m per rotor at 1000 rad/s, SIH_T_TAU 0.05 s), as RotorPy's
    /// `px4_sihsim_quadx_params` gives them. Thrust-to-weight 2.04: cruising at 15 m/s against
    /// its 2.25 N of drag leaves ≈ 10 N of the 20 N for manoeuvres.
    pub fn px4_sih_quadx() -> Self {
        Self {
            mass_kg: 1.0,
            inertia_kgm2: [0.025, 0.025, 0.030],
            arm_length_m: 0.17 * std::f64::consts::SQRT_2,
            thrust_coefficient: 5e-6,
            torque_coefficient: 1e-7,
            motor_time_constant_s: 0.05,
            rotor_speed_limits_radps: [0.0, 1000.0],
            drag_linear: [0.0; 3],
            drag_quadratic: [1e-2; 3],
            gravity_mps2: 9.81,
            inner_rate_hz: 200.0,
            attitude_p: [100.0, 100.0, 36.0],
            attitude_d: [20.0, 20.0, 12.0],
            rate_p: [20.0, 20.0, 12.0],
            max_tilt_deg: 50.0,
            max_body_rate_radps: [6.0, 6.0, 3.0],
        }
    }

    /// A Crazyflie 2.x (27–30 g): RotorPy's `crazyflie_params`, from the system identification
    /// of Förster (2015, ETH) for the inertia and the thrust and torque coefficients, Bitcraze's
    /// propeller measurements for the speed limit, and Eschmann et al. (2024) for the motor
    /// delay. Thrust-to-weight 1.95; no frame drag (RotorPy's c_D = 0).
    pub fn crazyflie() -> Self {
        Self {
            mass_kg: 0.03,
            inertia_kgm2: [1.43e-5, 1.43e-5, 2.89e-5],
            arm_length_m: 0.043,
            thrust_coefficient: 2.3e-8,
            torque_coefficient: 7.8e-10,
            motor_time_constant_s: 0.072,
            rotor_speed_limits_radps: [0.0, 2500.0],
            drag_linear: [0.0; 3],
            drag_quadratic: [0.0; 3],
            gravity_mps2: 9.81,
            inner_rate_hz: 200.0,
            attitude_p: [64.0, 64.0, 25.0],
            attitude_d: [16.0, 16.0, 10.0],
            rate_p: [14.0, 14.0, 10.0],
            max_tilt_deg: 45.0,
            max_body_rate_radps: [6.0, 6.0, 3.0],
        }
    }

    /// Largest collective thrust, 4·k_η·η_max², N.
    pub fn max_thrust_n(&self) -> f64 {
        4.0 * self.thrust_coefficient * self.rotor_speed_limits_radps[1].powi(2)
    }

    /// The rotor speed at which the four rotors together carry the weight, rad/s.
    pub fn hover_rotor_speed_radps(&self) -> f64 {
        (self.mass_kg * self.gravity_mps2 / (4.0 * self.thrust_coefficient)).sqrt()
    }
}

impl DynamicsConfig {
    /// A, the length of one drone's action.
    pub fn action_dim(&self) -> usize {
        self.action.dim()
    }

    /// Entries the quadrotor adds to each agent's observation (0 on the point mass): the
    /// first two columns of R (6) and the body rates (3).
    pub fn obs_extra(&self) -> usize {
        match self.model {
            DynamicsModel::PointMass => 0,
            DynamicsModel::Quadrotor => 9,
        }
    }

    /// Entries the quadrotor adds per drone to the global state (0 on the point mass): R's
    /// first two columns (6), body rates (3), rotor speeds (4).
    pub fn state_extra_per_drone(&self) -> usize {
        match self.model {
            DynamicsModel::PointMass => 0,
            DynamicsModel::Quadrotor => 13,
        }
    }

    pub(crate) fn validate(&self, ts: f64) -> Result<(), ConfigError> {
        if self.model == DynamicsModel::PointMass {
            if self.action != ActionLevel::Acceleration {
                return Err(ConfigError::new(
                    "dynamics.action",
                    format!(
                        "the point mass takes acceleration actions only, got {:?} (set dynamics.model = \"quadrotor\")",
                        self.action
                    ),
                ));
            }
            return Ok(());
        }
        self.quadrotor.validate(ts)
    }
}

impl QuadrotorParams {
    fn validate(&self, ts: f64) -> Result<(), ConfigError> {
        let f = |name: &str| format!("dynamics.quadrotor.{name}");
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(
                    f(name),
                    format!("must be positive and finite, got {v}"),
                ))
            }
        };
        let non_neg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(
                    f(name),
                    format!("must be ≥ 0 and finite, got {v}"),
                ))
            }
        };
        pos("mass_kg", self.mass_kg)?;
        for (i, &j) in self.inertia_kgm2.iter().enumerate() {
            pos(&format!("inertia_kgm2[{i}]"), j)?;
        }
        pos("arm_length_m", self.arm_length_m)?;
        pos("thrust_coefficient", self.thrust_coefficient)?;
        pos("torque_coefficient", self.torque_coefficient)?;
        pos("motor_time_constant_s", self.motor_time_constant_s)?;
        let [lo, hi] = self.rotor_speed_limits_radps;
        non_neg("rotor_speed_limits_radps[0]", lo)?;
        pos("rotor_speed_limits_radps[1]", hi)?;
        if lo >= hi {
            return Err(ConfigError::new(
                f("rotor_speed_limits_radps"),
                format!("needs η_min < η_max, got [{lo}, {hi}]"),
            ));
        }
        for i in 0..3 {
            non_neg(&format!("drag_linear[{i}]"), self.drag_linear[i])?;
            non_neg(&format!("drag_quadratic[{i}]"), self.drag_quadratic[i])?;
            pos(&format!("attitude_p[{i}]"), self.attitude_p[i])?;
            non_neg(&format!("attitude_d[{i}]"), self.attitude_d[i])?;
            pos(&format!("rate_p[{i}]"), self.rate_p[i])?;
            non_neg(
                &format!("max_body_rate_radps[{i}]"),
                self.max_body_rate_radps[i],
            )?;
        }
        pos("gravity_mps2", self.gravity_mps2)?;
        if !(self.inner_rate_hz.is_finite() && self.inner_rate_hz >= MIN_INNER_RATE_HZ) {
            return Err(ConfigError::new(
                f("inner_rate_hz"),
                format!(
                    "must be ≥ {MIN_INNER_RATE_HZ} Hz, got {}",
                    self.inner_rate_hz
                ),
            ));
        }
        let sub = ts * self.inner_rate_hz;
        if sub > MAX_SUBSTEPS as f64 {
            return Err(ConfigError::new(
                f("inner_rate_hz"),
                format!("Ts·rate = {sub:.0} substeps per control step exceeds {MAX_SUBSTEPS}"),
            ));
        }
        if !(self.max_tilt_deg.is_finite() && self.max_tilt_deg > 0.0 && self.max_tilt_deg < 90.0) {
            return Err(ConfigError::new(
                f("max_tilt_deg"),
                format!("must be in (0, 90) degrees, got {}", self.max_tilt_deg),
            ));
        }
        if self.max_thrust_n() <= self.mass_kg * self.gravity_mps2 {
            return Err(ConfigError::new(
                f("rotor_speed_limits_radps"),
                format!(
                    "the rotors' largest thrust 4·k_η·η_max² = {:.3} N cannot carry the weight m·g = {:.3} N",
                    self.max_thrust_n(),
                    self.mass_kg * self.gravity_mps2
                ),
            ));
        }
        Ok(())
    }
}

/// The lowest inner rate of the quadrotor's integrator and flight controller, Hz.
pub const MIN_INNER_RATE_HZ: f64 = 200.0;
/// The most RK4 substeps per control step.
pub const MAX_SUBSTEPS: usize = 10_000;
