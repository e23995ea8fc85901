//! Rigid-body quadrotor dynamics with first-order motors, integrated with fixed-step RK4 at the
//! inner rate, and its onboard flight controller (the inner loops that turn an action into
//! rotor-speed commands).
//!
//! State of one drone: position p and velocity v (world frame, m, m/s), attitude q (unit
//! quaternion, body → world, Hamilton, scalar first), body rates ω (body frame, rad/s) and
//! rotor speeds η (rad/s). With f_i = k_η·η_i², R = R(q), l' = arm/√2, κ = k_m/k_η:
//!
//! ```text
//! ṗ = v
//! v̇ = R·((0, 0, Σf_i) + F_drag(Rᵀv)) / m − g·e_z + w          (w: wind acceleration)
//! q̇ = ½ q ⊗ (0, ω)
//! ω̇ = J⁻¹ (τ − ω × Jω),  τ = (l'(f₁−f₂−f₃+f₄), −l'(f₁+f₂−f₃−f₄), κ(f₁−f₂+f₃−f₄))
//! η̇ = (η_cmd − η) / τ_m
//! F_drag(v_b) = −diag(c_lin)·v_b − ‖v_b‖·diag(c_quad)·v_b
//! ```
//!
//! These are the equations of RotorPy's `Multirotor` with its rotor aerodynamics off and its
//! parasitic (quadratic) frame drag kept, the reference the tests compare with. The flight
//! controller runs once per substep and holds η_cmd over it (zero-order hold, as a flight
//! controller at that rate does); the quaternion is renormalised after every substep.
//!
//! One generic implementation ([`Real`]) serves a single drone (`f64`) and lanes of drones
//! ([`QuadModel::step_all`]: four in [`Lanes`] or in one AVX register per quantity,
//! `Avx2Lanes`, where the CPU has AVX2; eight in one AVX-512 register, `Avx512Lanes`, where it
//! has AVX-512F): the same operations in the same order, so all give the same bits.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::lanes::{arr4, arr8, map4, LaneArray, Lanes, Real, M3, MAX_LANES, V3};
#[cfg(target_arch = "x86_64")]
use super::lanes::{Avx2Lanes, Avx512Lanes};
use crate::config::{ActionLevel, QuadrotorParams};

/// The state of one quadrotor beyond its position and velocity.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Attitude {
    /// q = (w, x, y, z), body → world.
    pub q: [f64; 4],
    /// ω, body frame, rad/s.
    pub omega: Vector3<f64>,
    /// η, rad/s.
    pub rotor_speeds: [f64; 4],
}

impl Attitude {
    /// Level, at rest, rotors at `eta` rad/s.
    pub fn level(eta: f64) -> Self {
        Self {
            q: [1.0, 0.0, 0.0, 0.0],
            omega: Vector3::zeros(),
            rotor_speeds: [eta; 4],
        }
    }

    /// R(q), body → world.
    pub fn rotation(&self) -> Matrix3<f64> {
        let r = rotation(&self.q).0;
        Matrix3::from_fn(|i, j| r[i][j])
    }
}

/// What the flight controller is asked to track during one control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InnerCommand {
    /// A world-frame acceleration (m/s²), gravity excluded: the point mass's input.
    Acceleration(Vector3<f64>),
    /// Roll, pitch, yaw (ZYX Euler angles, rad) and the collective thrust (N).
    AttitudeThrust { rpy: Vector3<f64>, thrust: f64 },
    /// Body rates (rad/s) and the collective thrust (N).
    BodyRatesThrust { rates: Vector3<f64>, thrust: f64 },
    /// Rotor-speed commands, rad/s.
    MotorSpeeds([f64; 4]),
}

/// [`InnerCommand`] in the form the substep uses (desired attitudes as matrices), per drone
/// (`T = f64`) or per lane.
#[derive(Clone, Copy, Debug)]
enum Target<T> {
    Acceleration(V3<T>),
    Attitude { r_des: M3<T>, thrust: T },
    Rates { rates: V3<T>, thrust: T },
    Motors([T; 4]),
}

impl Target<f64> {
    fn of(c: &InnerCommand) -> Self {
        let v = |x: &Vector3<f64>| V3(x.x, x.y, x.z);
        match *c {
            InnerCommand::Acceleration(a) => Self::Acceleration(v(&a)),
            InnerCommand::AttitudeThrust { rpy, thrust } => Self::Attitude {
                r_des: from_euler_zyx(&rpy),
                thrust,
            },
            InnerCommand::BodyRatesThrust { rates, thrust } => Self::Rates {
                rates: v(&rates),
                thrust,
            },
            InnerCommand::MotorSpeeds(eta) => Self::Motors(eta),
        }
    }
}

/// The per-drone states [`QuadModel::step_all`] advances.
struct LaneStates<'a> {
    pos: &'a mut [Vector3<f64>],
    vel: &'a mut [Vector3<f64>],
    att: &'a mut [Attitude],
}

/// The 17 states p, v, q, ω, η of one drone or one lane.
#[derive(Clone, Copy, Debug)]
struct QState<T> {
    p: V3<T>,
    v: V3<T>,
    q: [T; 4],
    w: V3<T>,
    eta: [T; 4],
}

impl QState<f64> {
    /// One drone's state.
    fn of(pos: &Vector3<f64>, vel: &Vector3<f64>, att: &Attitude) -> Self {
        Self {
            p: V3(pos.x, pos.y, pos.z),
            v: V3(vel.x, vel.y, vel.z),
            q: att.q,
            w: V3(att.omega.x, att.omega.y, att.omega.z),
            eta: att.rotor_speeds,
        }
    }

    /// Writes it back.
    fn store(&self, pos: &mut Vector3<f64>, vel: &mut Vector3<f64>, att: &mut Attitude) {
        *pos = Vector3::new(self.p.0, self.p.1, self.p.2);
        *vel = Vector3::new(self.v.0, self.v.1, self.v.2);
        att.q = self.q;
        att.omega = Vector3::new(self.w.0, self.w.1, self.w.2);
        att.rotor_speeds = self.eta;
    }
}

impl<T: Real> QState<T> {
    /// self + h·d.
    #[inline(always)]
    fn plus(&self, d: &Self, h: T) -> Self {
        let q = arr4(|i| self.q[i] + h * d.q[i]);
        let eta = arr4(|i| self.eta[i] + h * d.eta[i]);
        Self {
            p: self.p.plus(d.p.scale(h)),
            v: self.v.plus(d.v.scale(h)),
            q,
            w: self.w.plus(d.w.scale(h)),
            eta,
        }
    }
}

/// A quadrotor's parameters turned into what the step needs (cheap: built per step).
#[derive(Clone, Debug, PartialEq)]
pub struct QuadModel {
    pub p: QuadrotorParams,
    j: [f64; 3],
    j_inv: [f64; 3],
    /// l' = arm/√2, m.
    lp: f64,
    /// κ = k_m/k_η, m.
    kappa: f64,
    /// Per-rotor thrust limits k_η·η², N.
    f_lim: [f64; 2],
    tan_tilt: f64,
    inv_mass: f64,
    inv_motor_tau: f64,
    /// 1/(4l'), 1/(4κ), 1/k_η: the mixer's factors.
    quarter_inv_lp: f64,
    quarter_inv_kappa: f64,
    inv_kt: f64,
    substeps: usize,
}

impl QuadModel {
    /// `ts`: the control step, s.
    pub fn new(p: &QuadrotorParams, ts: f64) -> Self {
        let j = p.inertia_kgm2;
        let [lo, hi] = p.rotor_speed_limits_radps;
        let lp = p.arm_length_m / std::f64::consts::SQRT_2;
        let kappa = p.torque_coefficient / p.thrust_coefficient;
        Self {
            j,
            j_inv: j.map(|x| 1.0 / x),
            lp,
            kappa,
            quarter_inv_lp: 0.25 / lp,
            quarter_inv_kappa: 0.25 / kappa,
            inv_kt: 1.0 / p.thrust_coefficient,
            f_lim: [
                p.thrust_coefficient * lo * lo,
                p.thrust_coefficient * hi * hi,
            ],
            tan_tilt: p.max_tilt_deg.to_radians().tan(),
            inv_mass: 1.0 / p.mass_kg,
            inv_motor_tau: 1.0 / p.motor_time_constant_s,
            substeps: (ts * p.inner_rate_hz - 1e-9).ceil().max(1.0) as usize,
            p: p.clone(),
        }
    }

    /// RK4 substeps per control step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The trimmed state for steady flight at velocity `vel` (yaw 0): the thrust axis along
    /// m·g·e_z minus the drag, every rotor at the speed that gives that thrust, ω = 0 (a
    /// fixed point of the dynamics when the drag is isotropic; a few fixed-point iterations
    /// otherwise).
    pub fn trim(&self, vel: &Vector3<f64>) -> Attitude {
        let p = &self.p;
        let v = V3(vel.x, vel.y, vel.z);
        let mut r = M3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let mut f = V3(0.0, 0.0, 0.0);
        for _ in 0..4 {
            let d = r.mul_v(self.drag_body(r.tr_mul_v(v)));
            f = V3(-d.0, -d.1, p.mass_kg * p.gravity_mps2 - d.2);
            r = rotation_from_thrust_axis(f.scale(1.0 / f.norm()));
        }
        let m = Matrix3::from_fn(|i, j| r.0[i][j]);
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        let [lo, hi] = p.rotor_speed_limits_radps;
        let eta = (f.norm() / (4.0 * p.thrust_coefficient))
            .sqrt()
            .clamp(lo, hi);
        Attitude {
            q: [q.w, q.i, q.j, q.k],
            omega: Vector3::zeros(),
            rotor_speeds: [eta; 4],
        }
    }

    /// The command a normalised action `a` (`level.dim()` entries, clipped to [−1, 1])
    /// stands for at a level other than `acceleration` (see [`ActionLevel`]). Acceleration
    /// actions need the swarm's limits and are mapped by
    /// [`crate::world::dynamics::action_to_accel`]; given here, `a` is taken as m/s².
    pub fn command_for(&self, level: ActionLevel, a: &[f32]) -> InnerCommand {
        let c = |i: usize| (a[i] as f64).clamp(-1.0, 1.0);
        let p = &self.p;
        let thrust = |i: usize| 0.5 * (c(i) + 1.0) * p.max_thrust_n();
        match level {
            ActionLevel::Acceleration => InnerCommand::Acceleration(Vector3::new(c(0), c(1), c(2))),
            ActionLevel::AttitudeThrust => {
                let tilt = p.max_tilt_deg.to_radians();
                InnerCommand::AttitudeThrust {
                    rpy: Vector3::new(c(0) * tilt, c(1) * tilt, c(2) * std::f64::consts::PI),
                    thrust: thrust(3),
                }
            }
            ActionLevel::BodyRatesThrust => InnerCommand::BodyRatesThrust {
                rates: Vector3::new(c(0), c(1), c(2))
                    .component_mul(&Vector3::from(p.max_body_rate_radps)),
                thrust: thrust(3),
            },
            ActionLevel::MotorSpeeds => {
                let [lo, hi] = p.rotor_speed_limits_radps;
                InnerCommand::MotorSpeeds(arr4(|i| lo + 0.5 * (c(i) + 1.0) * (hi - lo)))
            }
        }
    }

    /// Advances one drone one control step of `ts` seconds: `substeps` RK4 steps, each with
    /// the controller's rotor-speed command for `cmd` held over it. `wind`: an external
    /// acceleration, m/s². The reference for [`Self::step_all`].
    pub fn step(
        &self,
        pos: &mut Vector3<f64>,
        vel: &mut Vector3<f64>,
        att: &mut Attitude,
        cmd: &InnerCommand,
        wind: Vector3<f64>,
        ts: f64,
    ) {
        let mut x = QState::of(pos, vel, att);
        let target = Target::of(cmd);
        let wind = V3(wind.x, wind.y, wind.z);
        let h = ts / self.substeps as f64;
        for _ in 0..self.substeps {
            x = self.substep(&x, &target, wind, h);
        }
        x.store(pos, vel, att);
    }

    /// [`Self::step`] for every drone `i` with `alive[i]`, commanded `command(i)`, a lane of
    /// drones at a time: the same result bit for bit, several times faster. Every command
    /// must be of the same kind (one action level per scenario). On x86-64 CPUs with AVX-512F
    /// the drones go eight at a time in `Avx512Lanes` (a last group of at most four in
    /// `Avx2Lanes`), with AVX2 four at a time in `Avx2Lanes`, each operation one 8- or 4-wide
    /// instruction (no FMA: the same roundings as the portable code); elsewhere in [`Lanes`].
    #[allow(clippy::too_many_arguments)]
    pub fn step_all(
        &self,
        alive: &[bool],
        pos: &mut [Vector3<f64>],
        vel: &mut [Vector3<f64>],
        att: &mut [Attitude],
        command: impl Fn(usize) -> InnerCommand,
        wind: Vector3<f64>,
        ts: f64,
    ) {
        let mut s = LaneStates { pos, vel, att };
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX-512F and AVX2, checked just above.
                unsafe { self.step_all_avx512(alive, &mut s, &command, wind, ts) };
                return;
            }
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe { self.step_all_avx2(alive, &mut s, &command, wind, ts) };
                return;
            }
        }
        let live = (0..alive.len()).filter(|&i| alive[i]);
        self.step_all_lanes::<Lanes>(live, &mut s, &command, wind, ts);
    }

    /// [`Self::step_all_lanes`] over every live drone, compiled with AVX2 enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_all_avx2(
        &self,
        alive: &[bool],
        s: &mut LaneStates<'_>,
        command: &dyn Fn(usize) -> InnerCommand,
        wind: Vector3<f64>,
        ts: f64,
    ) {
        let live = (0..alive.len()).filter(|&i| alive[i]);
        self.step_all_lanes::<Avx2Lanes>(live, s, command, wind, ts);
    }

    /// [`Self::step_all_lanes`] compiled with AVX-512F and AVX2 enabled: the live drones in
    /// lanes of eight, except a last group of one to four, which goes in a lane of four (an
    /// 8-wide lane costs about what a 4-wide one does, so 12 drones take one of each).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2")]
    unsafe fn step_all_avx512(
        &self,
        alive: &[bool],
        s: &mut LaneStates<'_>,
        command: &dyn Fn(usize) -> InnerCommand,
        wind: Vector3<f64>,
        ts: f64,
    ) {
        let n = alive.iter().filter(|&&a| a).count();
        let rest = n % MAX_LANES;
        let wide = if rest <= Avx2Lanes::WIDTH {
            n - rest
        } else {
            n
        };
        let live = || (0..alive.len()).filter(|&i| alive[i]);
        self.step_all_lanes::<Avx512Lanes>(live().take(wide), s, command, wind, ts);
        self.step_all_lanes::<Avx2Lanes>(live().skip(wide), s, command, wind, ts);
    }

    /// Steps the drones `live` yields, [`LaneArray::WIDTH`] at a time in lanes of `L`.
    #[inline(always)]
    fn step_all_lanes<L: LaneArray>(
        &self,
        live: impl Iterator<Item = usize>,
        s: &mut LaneStates<'_>,
        command: &dyn Fn(usize) -> InnerCommand,
        wind: Vector3<f64>,
        ts: f64,
    ) {
        let LaneStates { pos, vel, att } = s;
        let h = ts / self.substeps as f64;
        let wl = V3(L::splat(wind.x), L::splat(wind.y), L::splat(wind.z));
        let mut live = live.peekable();
        while live.peek().is_some() {
            let mut chunk = [0usize; MAX_LANES];
            let mut len = 0;
            for slot in chunk.iter_mut().take(L::WIDTH) {
                match live.next() {
                    Some(i) => {
                        *slot = i;
                        len += 1;
                    }
                    None => break,
                }
            }
            let chunk = &chunk[..len];
            // A short last chunk repeats its first drone in the spare lanes (discarded).
            let lane = |l: usize| if l < chunk.len() { chunk[l] } else { chunk[0] };
            let pick = |f: &dyn Fn(usize) -> f64| L::from_array(arr8(|l| f(lane(l))));
            let v3 = |f: &dyn Fn(usize) -> Vector3<f64>| {
                V3(pick(&|i| f(i).x), pick(&|i| f(i).y), pick(&|i| f(i).z))
            };
            let mut x = QState {
                p: v3(&|i| pos[i]),
                v: v3(&|i| vel[i]),
                q: arr4(|k| pick(&|i| att[i].q[k])),
                w: v3(&|i| att[i].omega),
                eta: arr4(|k| pick(&|i| att[i].rotor_speeds[k])),
            };
            let first = Target::of(&command(lane(0)));
            let targets = arr8(|l| {
                if l > 0 && l < chunk.len() {
                    Target::of(&command(lane(l)))
                } else {
                    first
                }
            });
            let target = pack_targets::<L>(&targets);
            for _ in 0..self.substeps {
                x = self.substep(&x, &target, wl, h);
            }
            let a = |c: L| c.to_array();
            let v3 = |v: V3<L>| (a(v.0), a(v.1), a(v.2));
            let (p, v, w) = (v3(x.p), v3(x.v), v3(x.w));
            let (q, eta) = (map4(x.q, a), map4(x.eta, a));
            for (l, &i) in chunk.iter().enumerate() {
                pos[i] = Vector3::new(p.0[l], p.1[l], p.2[l]);
                vel[i] = Vector3::new(v.0[l], v.1[l], v.2[l]);
                att[i].q = map4(q, |c| c[l]);
                att[i].omega = Vector3::new(w.0[l], w.1[l], w.2[l]);
                att[i].rotor_speeds = map4(eta, |c| c[l]);
            }
        }
    }

    /// One substep of `h` seconds: the flight controller's rotor-speed command for `target`,
    /// held over one RK4 step.
    #[inline(always)]
    fn substep<T: Real>(
        &self,
        x: &QState<T>,
        target: &Target<T>,
        wind: V3<T>,
        h: f64,
    ) -> QState<T> {
        let r = rotation(&x.q);
        let d = self.drag_body(r.tr_mul_v(x.v));
        let eta_cmd = self.rotor_command(x, &r, d, target);
        self.rk4(x, &r, d, &eta_cmd, wind, h)
    }

    /// One RK4 step of `h` seconds of one drone with the rotor-speed commands `eta_cmd`
    /// (rad/s) held and no flight controller: the rigid body alone (the tests' reference
    /// comparisons drive this).
    pub fn rk4_step(
        &self,
        pos: &mut Vector3<f64>,
        vel: &mut Vector3<f64>,
        att: &mut Attitude,
        eta_cmd: &[f64; 4],
        wind: Vector3<f64>,
        h: f64,
    ) {
        let x = QState::of(pos, vel, att);
        let r = rotation(&x.q);
        let d = self.drag_body(r.tr_mul_v(x.v));
        let x = self.rk4(&x, &r, d, eta_cmd, V3(wind.x, wind.y, wind.z), h);
        x.store(pos, vel, att);
    }

    /// One RK4 step of `h` seconds with the rotor-speed command `eta_cmd` held (`r0` = R(q)
    /// and `d0` the body drag at the start, which the flight controller computed already);
    /// the quaternion is renormalised afterwards.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4<T: Real>(
        &self,
        x: &QState<T>,
        r0: &M3<T>,
        d0: V3<T>,
        eta_cmd: &[T; 4],
        wind: V3<T>,
        h: f64,
    ) -> QState<T> {
        let (hh, h2, h6) = (T::splat(h), T::splat(0.5 * h), T::splat(h / 6.0));
        // The stages call `derivative` directly: a closure may be left out of line, outside
        // the AVX2 function (see `arr4`).
        let k1 = self.derivative_with_drag(x, r0, d0, eta_cmd, wind);
        let x2 = x.plus(&k1, h2);
        let k2 = self.derivative(&x2, &rotation(&x2.q), eta_cmd, wind);
        let x3 = x.plus(&k2, h2);
        let k3 = self.derivative(&x3, &rotation(&x3.q), eta_cmd, wind);
        let x4 = x.plus(&k3, hh);
        let k4 = self.derivative(&x4, &rotation(&x4.q), eta_cmd, wind);
        let slope = QState {
            p: rk4_slope3(k1.p, k2.p, k3.p, k4.p),
            v: rk4_slope3(k1.v, k2.v, k3.v, k4.v),
            q: arr4(|i| rk4_slope(k1.q[i], k2.q[i], k3.q[i], k4.q[i])),
            w: rk4_slope3(k1.w, k2.w, k3.w, k4.w),
            eta: arr4(|i| rk4_slope(k1.eta[i], k2.eta[i], k3.eta[i], k4.eta[i])),
        };
        let mut out = x.plus(&slope, h6);
        let q = out.q;
        let n = T::splat(1.0) / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        out.q = map4(q, |c| c * n);
        out
    }

    /// ẋ of the rigid body with motors at state `x` (attitude `r` = R(x.q)) with command
    /// `eta_cmd` (rad/s).
    #[inline(always)]
    fn derivative<T: Real>(
        &self,
        x: &QState<T>,
        r: &M3<T>,
        eta_cmd: &[T; 4],
        wind: V3<T>,
    ) -> QState<T> {
        self.derivative_with_drag(x, r, self.drag_body(r.tr_mul_v(x.v)), eta_cmd, wind)
    }

    /// [`Self::derivative`] with the body drag `d` at `x` (N) given.
    #[inline(always)]
    fn derivative_with_drag<T: Real>(
        &self,
        x: &QState<T>,
        r: &M3<T>,
        d: V3<T>,
        eta_cmd: &[T; 4],
        wind: V3<T>,
    ) -> QState<T> {
        let kt = T::splat(self.p.thrust_coefficient);
        let f = map4(x.eta, |e| kt * e * e);
        let thrust = f[0] + f[1] + f[2] + f[3];
        let force_b = V3(d.0, d.1, d.2 + thrust);
        let acc = r.mul_v(force_b).scale(T::splat(self.inv_mass)).plus(wind);
        let tau = self.torque(&f);
        let w = x.w;
        let j = V3(
            T::splat(self.j[0]),
            T::splat(self.j[1]),
            T::splat(self.j[2]),
        );
        let j_inv = V3(
            T::splat(self.j_inv[0]),
            T::splat(self.j_inv[1]),
            T::splat(self.j_inv[2]),
        );
        let w_dot = tau.minus(w.cross(w.hadamard(j))).hadamard(j_inv);
        let half = T::splat(0.5);
        let [qw, qx, qy, qz] = x.q;
        // q̇ = ½ q ⊗ (0, ω).
        let q_dot = [
            half * (-(qx * w.0) - qy * w.1 - qz * w.2),
            half * (qw * w.0 + qy * w.2 - qz * w.1),
            half * (qw * w.1 - qx * w.2 + qz * w.0),
            half * (qw * w.2 + qx * w.1 - qy * w.0),
        ];
        let it = T::splat(self.inv_motor_tau);
        QState {
            p: x.v,
            v: V3(acc.0, acc.1, acc.2 - T::splat(self.p.gravity_mps2)),
            q: q_dot,
            w: w_dot,
            eta: arr4(|i| (eta_cmd[i] - x.eta[i]) * it),
        }
    }

    /// F_drag in the body frame for the body-frame airspeed `vb`, N.
    #[inline(always)]
    fn drag_body<T: Real>(&self, vb: V3<T>) -> V3<T> {
        let (cl, cq) = (&self.p.drag_linear, &self.p.drag_quadratic);
        let n = vb.norm();
        let c = |i: usize| T::splat(cl[i]) + n * T::splat(cq[i]);
        V3(-(c(0) * vb.0), -(c(1) * vb.1), -(c(2) * vb.2))
    }

    /// Body torque of the rotor thrusts `f` (N): arms and reaction torques (X layout).
    #[inline(always)]
    fn torque<T: Real>(&self, f: &[T; 4]) -> V3<T> {
        let (l, k) = (T::splat(self.lp), T::splat(self.kappa));
        V3(
            l * (f[0] - f[1] - f[2] + f[3]),
            -(l * (f[0] + f[1] - f[2] - f[3])),
            k * (f[0] - f[1] + f[2] - f[3]),
        )
    }

    /// The mixer: rotor-speed commands for collective thrust `t` (N) and torque `tau` (N·m),
    /// the inverse of [`Self::torque`] with Σf = t, each thrust clipped to the rotor's limits.
    #[inline(always)]
    fn mix<T: Real>(&self, t: T, tau: V3<T>) -> [T; 4] {
        let (q, ql) = (T::splat(0.25), T::splat(self.quarter_inv_lp));
        let (a, b, c, d) = (
            q * t,
            ql * tau.0,
            ql * tau.1,
            T::splat(self.quarter_inv_kappa) * tau.2,
        );
        let (lo, hi) = (T::splat(self.f_lim[0]), T::splat(self.f_lim[1]));
        let ik = T::splat(self.inv_kt);
        map4(
            [a + b - c + d, a - b - c - d, a - b + c + d, a + b + c - d],
            |f| (f.max(lo).min(hi) * ik).sqrt(),
        )
    }

    /// The flight controller: rotor-speed commands for `target` at state `x` (attitude `r`,
    /// body drag `d`, N).
    #[inline(always)]
    fn rotor_command<T: Real>(
        &self,
        x: &QState<T>,
        r: &M3<T>,
        d: V3<T>,
        target: &Target<T>,
    ) -> [T; 4] {
        let (thrust, tau) = match *target {
            Target::Motors(eta) => {
                let [lo, hi] = self.p.rotor_speed_limits_radps;
                return map4(eta, |e| e.max(T::splat(lo)).min(T::splat(hi)));
            }
            Target::Acceleration(a) => {
                let f = self.thrust_vector(a, r.mul_v(d));
                let r_des = rotation_from_thrust_axis(f.scale(T::splat(1.0) / f.norm()));
                (f.dot(r.col(2)), self.attitude_torque(r, &r_des, x.w))
            }
            Target::Attitude { r_des, thrust } => (thrust, self.attitude_torque(r, &r_des, x.w)),
            Target::Rates { rates, thrust } => {
                let w = x.w;
                let j = V3(
                    T::splat(self.j[0]),
                    T::splat(self.j[1]),
                    T::splat(self.j[2]),
                );
                let k = &self.p.rate_p;
                let kw = V3(T::splat(k[0]), T::splat(k[1]), T::splat(k[2]));
                (
                    thrust,
                    j.hadamard(kw.hadamard(rates.minus(w)))
                        .plus(w.cross(j.hadamard(w))),
                )
            }
        };
        self.mix(thrust, tau)
    }

    /// The thrust vector (world frame, N) that gives the net acceleration `a`: m·(a + g·e_z)
    /// minus the drag `drag` (world frame, N), its tilt limited to `max_tilt_deg` (the horizontal
    /// part shortened, the vertical kept; the vertical at least 0.1 % of the weight).
    #[inline(always)]
    fn thrust_vector<T: Real>(&self, a: V3<T>, drag: V3<T>) -> V3<T> {
        let p = &self.p;
        let m = T::splat(p.mass_kg);
        let fz = (m * (a.2 + T::splat(p.gravity_mps2)) - drag.2)
            .max(T::splat(1e-3 * p.mass_kg * p.gravity_mps2));
        let (fx, fy) = (m * a.0 - drag.0, m * a.1 - drag.1);
        let h = (fx * fx + fy * fy).sqrt();
        let h_max = fz * T::splat(self.tan_tilt);
        // h_max / max(h, h_max): exactly 1 inside the cone.
        let s = h_max / h.max(h_max);
        V3(fx * s, fy * s, fz)
    }

    /// The geometric attitude controller on SO(3) (Lee, Leok & McClamroch 2010), ω_des = 0:
    /// e_R = ½ vee(R_desᵀR − RᵀR_des), τ = J·(−k_R ⊙ e_R − k_ω ⊙ ω) + ω × Jω.
    #[inline(always)]
    fn attitude_torque<T: Real>(&self, r: &M3<T>, r_des: &M3<T>, w: V3<T>) -> V3<T> {
        let a = r_des.tr_mul(r).0;
        let b = r.tr_mul(r_des).0;
        let half = T::splat(0.5);
        let e_r = V3(
            half * (a[2][1] - b[2][1]),
            half * (a[0][2] - b[0][2]),
            half * (a[1][0] - b[1][0]),
        );
        let p = &self.p;
        let s3 = |v: &[f64; 3]| V3(T::splat(v[0]), T::splat(v[1]), T::splat(v[2]));
        let j = s3(&p.inertia_kgm2);
        let u = s3(&p.attitude_p)
            .hadamard(e_r)
            .plus(s3(&p.attitude_d).hadamard(w));
        V3(-u.0, -u.1, -u.2)
            .hadamard(j)
            .plus(w.cross(j.hadamard(w)))
    }
}

/// RK4's slope a + 2b + 2c + d of the stages' derivatives a, b, c, d.
#[inline(always)]
fn rk4_slope<T: Real>(a: T, b: T, c: T, d: T) -> T {
    let two = T::splat(2.0);
    a + two * b + two * c + d
}

/// [`rk4_slope`] per component.
#[inline(always)]
fn rk4_slope3<T: Real>(a: V3<T>, b: V3<T>, c: V3<T>, d: V3<T>) -> V3<T> {
    V3(
        rk4_slope(a.0, b.0, c.0, d.0),
        rk4_slope(a.1, b.1, c.1, d.1),
        rk4_slope(a.2, b.2, c.2, d.2),
    )
}

/// The lanes' targets as one (all of one kind: one action level per scenario).
#[inline(always)]
fn pack_targets<L: LaneArray>(t: &[Target<f64>; MAX_LANES]) -> Target<L> {
    let l = |f: &dyn Fn(&Target<f64>) -> f64| L::from_array(arr8(|k| f(&t[k])));
    let v =
        |f: &dyn Fn(&Target<f64>) -> V3<f64>| V3(l(&|x| f(x).0), l(&|x| f(x).1), l(&|x| f(x).2));
    match t[0] {
        Target::Acceleration(_) => Target::Acceleration(v(&|x| match x {
            Target::Acceleration(a) => *a,
            _ => unreachable!("one action level per scenario"),
        })),
        Target::Attitude { .. } => {
            let get = |x: &Target<f64>| match x {
                Target::Attitude { r_des, thrust } => (*r_des, *thrust),
                _ => unreachable!("one action level per scenario"),
            };
            let mut r = [[L::splat(0.0); 3]; 3];
            for (i, row) in r.iter_mut().enumerate() {
                for (j, e) in row.iter_mut().enumerate() {
                    *e = l(&|x| get(x).0 .0[i][j]);
                }
            }
            Target::Attitude {
                r_des: M3(r),
                thrust: l(&|x| get(x).1),
            }
        }
        Target::Rates { .. } => {
            let get = |x: &Target<f64>| match x {
                Target::Rates { rates, thrust } => (*rates, *thrust),
                _ => unreachable!("one action level per scenario"),
            };
            Target::Rates {
                rates: v(&|x| get(x).0),
                thrust: l(&|x| get(x).1),
            }
        }
        Target::Motors(_) => Target::Motors(arr4(|k| {
            l(&|x| match x {
                Target::Motors(e) => e[k],
                _ => unreachable!("one action level per scenario"),
            })
        })),
    }
}

/// R(q) for q = (w, x, y, z), not assumed unit (RK4's intermediate stages are not).
#[inline(always)]
fn rotation<T: Real>(q: &[T; 4]) -> M3<T> {
    let [w, x, y, z] = *q;
    let one = T::splat(1.0);
    let s = T::splat(2.0) / (w * w + x * x + y * y + z * z);
    M3([
        [
            one - s * (y * y + z * z),
            s * (x * y - w * z),
            s * (x * z + w * y),
        ],
        [
            s * (x * y + w * z),
            one - s * (x * x + z * z),
            s * (y * z - w * x),
        ],
        [
            s * (x * z - w * y),
            s * (y * z + w * x),
            one - s * (x * x + y * y),
        ],
    ])
}

/// R = R_z(ψ)·R_y(θ)·R_x(φ) for `rpy` = (φ, θ, ψ).
fn from_euler_zyx(rpy: &Vector3<f64>) -> M3<f64> {
    let (sr, cr) = rpy.x.sin_cos();
    let (sp, cp) = rpy.y.sin_cos();
    let (sy, cy) = rpy.z.sin_cos();
    M3([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
}

/// The attitude with body z along the unit vector `b3` and heading 0 (yaw held):
/// b2 = b3 × x̂ normalised, b1 = b2 × b3.
#[inline(always)]
fn rotation_from_thrust_axis<T: Real>(b3: V3<T>) -> M3<T> {
    let zero = T::splat(0.0);
    let c = b3.cross(V3(T::splat(1.0), zero, zero));
    let b2 = c.scale(T::splat(1.0) / c.norm());
    let b1 = b2.cross(b3);
    M3([[b1.0, b2.0, b3.0], [b1.1, b2.1, b3.1], [b1.2, b2.2, b3.2]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(pos: &[Vector3<f64>], vel: &[Vector3<f64>], att: &[Attitude]) -> Vec<u64> {
        let mut out = Vec::new();
        for i in 0..pos.len() {
            let a = &att[i];
            let vals = pos[i]
                .iter()
                .chain(vel[i].iter())
                .chain(a.q.iter())
                .chain(a.omega.iter())
                .chain(a.rotor_speeds.iter());
            out.extend(vals.map(|x| x.to_bits()));
        }
        out
    }

    /// Every lane type the CPU has, and every split of 0–17 live drones into lanes (full,
    /// padded, 8-wide with a 4-wide remainder), gives one drone's `step`, compared as bits.
    #[test]
    fn every_lane_type_and_split_matches_single_drones_bit_for_bit() {
        let m = QuadModel::new(&QuadrotorParams::px4_sih_quadx(), 0.1);
        let wind = Vector3::new(0.1, -0.05, 0.0);
        for n in 0..=17usize {
            let alive: Vec<bool> = (0..n).map(|i| i % 5 != 2).collect();
            let init = || {
                let pos: Vec<Vector3<f64>> = (0..n)
                    .map(|i| Vector3::new(i as f64, -0.3 * i as f64, 10.0))
                    .collect();
                let vel: Vec<Vector3<f64>> = (0..n)
                    .map(|i| Vector3::new(12.0 - i as f64, 0.2, -0.1))
                    .collect();
                let att: Vec<Attitude> = vel.iter().map(|v| m.trim(v)).collect();
                (pos, vel, att)
            };
            let cmd = |i: usize| {
                InnerCommand::Acceleration(Vector3::new(
                    0.5 * (i as f64).sin(),
                    -0.3,
                    0.2 * i as f64 - 1.0,
                ))
            };
            let (mut p0, mut v0, mut a0) = init();
            for i in (0..n).filter(|&i| alive[i]) {
                m.step(&mut p0[i], &mut v0[i], &mut a0[i], &cmd(i), wind, 0.1);
            }
            let want = bits(&p0, &v0, &a0);
            let run = |f: &dyn Fn(&mut LaneStates<'_>)| {
                let (mut pos, mut vel, mut att) = init();
                f(&mut LaneStates {
                    pos: &mut pos,
                    vel: &mut vel,
                    att: &mut att,
                });
                bits(&pos, &vel, &att)
            };
            let live = || (0..n).filter(|&i| alive[i]);
            let portable = run(&|s| m.step_all_lanes::<Lanes>(live(), s, &cmd, wind, 0.1));
            assert_eq!(portable, want, "portable lanes, n = {n}");
            #[cfg(target_arch = "x86_64")]
            {
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 detected just above.
                    let got = run(&|s| unsafe { m.step_all_avx2(&alive, s, &cmd, wind, 0.1) });
                    assert_eq!(got, want, "AVX2 lanes, n = {n}");
                }
                if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx2")
                {
                    // SAFETY: AVX-512F and AVX2 detected just above.
                    let got = run(&|s| unsafe { m.step_all_avx512(&alive, s, &cmd, wind, 0.1) });
                    assert_eq!(got, want, "AVX-512 lanes, n = {n}");
                }
            }
        }
    }
}
