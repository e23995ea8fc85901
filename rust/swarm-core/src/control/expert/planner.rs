//! The two readings of the expert's planning layer (SPEC §4.2 / §4.3) behind one trait.
//!
//! A [`Planner`] owns everything that differs between the variants: the dimension and bounds
//! of the subgroup shift Δc_g, the PSO fitness (eq. 7, or its adaptive reading over every
//! drone, obstacle and N_p steps), how a PSO result becomes the held plan and how the plan
//! becomes MPC references (eq. 8, or a ramp from the commanded shift), and where the return
//! (eq. 13) pulls to. The controller ([`super::Expert`]) runs the §4 steps once and calls
//! the planner through [`AnyPlanner`], an enum over the two types (static dispatch, no
//! allocation per step). A new variant: a type implementing [`Planner`], a [`super::Variant`]
//! and an [`AnyPlanner`] arm.
//!
//! Units: m, s; positions in the world frame; shifts are offsets from the nominal slots.

use nalgebra::Vector3;

use super::turn::TurnAnchor;
use super::{Ablation, ExpertConfig, Variant};
use crate::control::pso::Pso;
use crate::sensing::kalman::CvKalman;
use crate::world::World;

/// Scenario constants a planner needs (fixed for an expert's life).
#[derive(Clone, Copy, Debug)]
pub(super) struct Dims {
    /// Drones N, subgroups G, drones per subgroup.
    pub n: usize,
    pub n_groups: usize,
    pub per_group: usize,
    /// MPC horizon N_h, steps, and control period Ts, s.
    pub horizon: usize,
    pub ts: f64,
}

impl Dims {
    /// The constants of scenario `sc`.
    pub fn of(sc: &crate::config::ScenarioConfig) -> Self {
        Self {
            n: sc.n_drones(),
            n_groups: sc.swarm.n_groups,
            per_group: sc.swarm.drones_per_group,
            horizon: sc.horizon,
            ts: sc.ts,
        }
    }
}

/// What a planner reads to build this step's fitness.
pub(super) struct Situation<'a> {
    pub cfg: &'a ExpertConfig,
    pub w: &'a World,
    /// Control step k.
    pub k: usize,
    /// The front subgroup's climb this step (H_clear or 0), m.
    pub climb: f64,
    /// Per obstacle estimate: within d_trig of a live drone this step.
    pub in_zone: &'a [bool],
    /// Steps the estimates are moved forward to describe the obstacles now (the known
    /// sensor delay with `compensate_sensor_delay`, else 0; adaptive only).
    pub delay: usize,
    /// Per obstacle estimate: the averaged change of its velocity estimate, m/s² (the
    /// manoeuvre margin's â; zeros when off).
    pub accel: &'a [Vector3<f64>],
    /// Per obstacle estimate: ω̂_j, the turn rate the prediction follows, rad/s (zeros with
    /// `turn_prediction` off: constant velocity).
    pub turn: &'a [f64],
    /// Per obstacle estimate: where its turning prediction starts (this step's estimate, or
    /// its last measured one while coasting through a dropout; used where ω̂_j ≠ 0).
    pub anchor: &'a [TurnAnchor],
}

/// The PSO's problem and scratch (no per-step allocation): penalty terms, the base shift
/// the candidates are measured from, the bounds of Δc, and the buffers of a run.
pub(super) struct Search {
    pub terms: Terms,
    /// base_g of the fitness's terms: 0 (paper) or the shift commanded now (adaptive).
    pub base: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Scratch: Δc_g − base_g per coordinate (reference fitness), the zero seed, the result.
    pub delta: Vec<f64>,
    pub zero: Vec<f64>,
    pub best: Vec<f64>,
    /// Scratch of the adaptive terms: obstacle estimates that may come within reach of a drone.
    pub near: Vec<usize>,
    /// Scratch of the adaptive terms: one drone's path pt(l), l = 0..=N_p, without the
    /// candidate's part (computed once, read by the culling and the terms).
    pub path: Vec<Vector3<f64>>,
    /// Scratch of the adaptive uncertainty margin: per obstacle j and prediction step l,
    /// the scale d_min / (d_min + k·σ_j(l)) at index j·(N_p + 1) + l.
    pub margin: Vec<f64>,
    /// Scratch of the adaptive terms: per obstacle j and prediction step l, its predicted
    /// position (`predict_turning`) at index j·(N_p + 1) + l, computed once per step for
    /// every drone (it does not depend on the drone).
    pub pred: Vec<Vector3<f64>>,
    /// Per obstacle: the culling's slack for its turning prediction (the arc's sagitta over
    /// the longer chord's span; 0 for a straight one), m.
    pub arc: Vec<f64>,
    /// The adaptive variant's subgroup-separation terms (`subgroup_separation_m`; empty
    /// when off and for the paper variant).
    pub sep: Separation,
    /// Scratch of a per-subgroup search: the shifts the separation terms see (those already
    /// chosen this step, then the held ones).
    pub mixed: Vec<f64>,
    /// κ of this run's plan-consistency cost κ·Σ_g ‖Δc_g − held_g‖² (weighted like the shift
    /// cost), set by the controller per run: `plan_consistency_weight` when the held plan is
    /// in conflict, else 0.
    pub consistency: f64,
    /// Test hook: evaluate the fitness with the reference code (no culling beyond the
    /// sphere test, array-of-terms loop) instead of the culled, subgroup-blocked one.
    pub reference: bool,
}

impl Search {
    /// A search for planner `P` (its Δc dimension and bounds) with room for `max_terms`
    /// terms and `n_obs` obstacle estimates.
    pub fn new<P: Planner>(cfg: &ExpertConfig, d: &Dims, max_terms: usize, n_obs: usize) -> Self {
        let dim = P::DIM * d.n_groups;
        let mut lower = vec![0.0; dim];
        let mut upper = vec![0.0; dim];
        P::bounds(cfg, &mut lower, &mut upper);
        Self {
            terms: Terms::with_capacity(max_terms, d.n_groups),
            base: vec![0.0; dim],
            lower,
            upper,
            delta: vec![0.0; dim],
            zero: vec![0.0; dim],
            best: vec![0.0; dim],
            near: Vec::with_capacity(n_obs),
            path: Vec::with_capacity(P::fitness_steps(cfg, d.horizon) + 1),
            margin: Vec::with_capacity(n_obs * (P::fitness_steps(cfg, d.horizon) + 1)),
            pred: Vec::with_capacity(n_obs * (P::fitness_steps(cfg, d.horizon) + 1)),
            arc: Vec::with_capacity(n_obs),
            sep: Separation::with_capacity(
                d.n_groups,
                d.per_group,
                P::DIM == 3 && cfg.subgroup_separation_m > 0.0,
            ),
            mixed: vec![0.0; dim],
            consistency: 0.0,
            reference: false,
        }
    }

    /// True when the term (d0, r, g) is 0 for every admissible shift: the box
    /// {d0 + r·(Δc_g − base_g) : Δc_g ∈ [lower, upper]} stays farther than d_min (with a
    /// margin of 1e-6 relative, far above the rounding of the fitness's own arithmetic) from
    /// the origin. Such a term never adds to the sum, so dropping it changes no bit of the
    /// fitness. `dim`: components of Δc_g (the others are 0).
    #[inline]
    fn always_zero(&self, dim: usize, dmin: f64, d0: Vector3<f64>, r: f64, g: usize) -> bool {
        let mut q2 = 0.0;
        for c in 0..3 {
            let (lo, hi) = if c < dim {
                let o = dim * g + c;
                (self.lower[o] - self.base[o], self.upper[o] - self.base[o])
            } else {
                (0.0, 0.0)
            };
            let (a, b) = (d0[c] + r * lo, d0[c] + r * hi);
            let q = if a > 0.0 {
                a
            } else if b < 0.0 {
                -b
            } else {
                0.0
            };
            q2 += q * q;
        }
        let far = dmin * (1.0 + 1e-6);
        q2 > far * far
    }
}

/// One variant's planning layer. The controller calls, per control step: [`Planner::climbs`]
/// (climb rule), [`Planner::start_return`] (phase change to Returning), then, while avoiding,
/// [`Planner::build_terms`] and [`Planner::plan`] (the held plan's penalty and the PSO's
/// seed) and [`Planner::adopt`] (the PSO's result), and per drone [`Planner::ref_shift`]
/// (references, eq. 8) and [`Planner::return_offset`] (eq. 13).
pub(super) trait Planner {
    /// Components of a subgroup shift Δc_g (2: x, y; 3: x, y, z). Δc ∈ R^{DIM·G}.
    const DIM: usize;
    /// Fills the bounds of Δc (length DIM·G), m.
    fn bounds(cfg: &ExpertConfig, lower: &mut [f64], upper: &mut [f64]);
    /// Steps of the fitness's prediction (at most; sizes the term buffer).
    fn fitness_steps(cfg: &ExpertConfig, horizon: usize) -> usize;
    /// Whether the front subgroup climbs by H_clear while a front drone is within d_trig.
    fn climbs(&self) -> bool;
    /// Episode start: no shift.
    fn reset(&mut self);
    /// The held plan Δc (the held shift, or the current ramp's target).
    fn plan(&self) -> &[f64];
    /// The avoidance period ended: Δc back to 0.
    fn start_return(&mut self, cfg: &ExpertConfig, k: usize);
    /// The PSO's result `best` at step k becomes the plan.
    fn adopt(&mut self, k: usize, best: &[f64]);
    /// Reference offset of subgroup g from its nominal slot l steps ahead of step k, m.
    fn ref_shift(&self, g: usize, k: usize, l: usize, climb: f64) -> [f64; 3];
    /// Where the return term β·(target − p) of eq. 13 pulls subgroup g at step k, as an
    /// offset from the slot (`None`: the slot itself).
    fn return_offset(&self, g: usize, k: usize) -> Option<[f64; 3]>;
    /// Precomputes the fitness's penalty terms and `s.base` for this step (pruning pairs no
    /// admissible shift can bring within d_min). False when there is nothing to penalise.
    fn build_terms(&self, sit: &Situation<'_>, s: &mut Search) -> bool;
    /// The shift cost of the fitness, Σ_g ‖Δc_g‖² (weighted), of candidate `x`.
    fn shift_cost(x: &[f64], wz: f64) -> f64;
    /// Σ_g ‖Δc_g − held_g‖² weighted like [`Planner::shift_cost`] (`held` as long as `x`).
    #[inline]
    fn change_cost(x: &[f64], held: &[f64], wz: f64) -> f64 {
        let mut c = 0.0;
        for g in 0..x.len() / Self::DIM {
            let o = Self::DIM * g;
            let (dx, dy) = (x[o] - held[o], x[o + 1] - held[o + 1]);
            c += dx * dx + dy * dy;
            if Self::DIM > 2 {
                let dz = x[o + 2] - held[o + 2];
                c += wz * dz * dz;
            }
        }
        c
    }
    /// The z component of Δc_g − base_g at offset `o = DIM·g` (0 without a z shift).
    fn dz(x: &[f64], base: &[f64], o: usize) -> f64;
}

/// Predicted position of obstacle estimate `f` l steps ahead (static for `no_prediction`).
#[inline]
pub(super) fn predict(cfg: &ExpertConfig, f: &CvKalman, l: usize) -> Vector3<f64> {
    if cfg.ablation == Ablation::NoPrediction {
        f.position()
    } else {
        f.predict_position(l)
    }
}

/// Predicted position of obstacle estimate `f` l steps ahead when the estimate lags the
/// obstacle by `delay` steps (the adaptive variant's `compensate_sensor_delay`; static for
/// `no_prediction`, moved by the delay only). With `delay` = 0 exactly [`predict`].
#[inline]
fn predict_delayed(cfg: &ExpertConfig, f: &CvKalman, l: usize, delay: usize) -> Vector3<f64> {
    match (delay, cfg.ablation) {
        (0, _) => predict(cfg, f, l),
        (d, Ablation::NoPrediction) => f.predict_position(d),
        (d, _) => f.predict_position(l + d),
    }
}

/// [`predict_delayed`] along a horizontal constant turn at `omega` (rad/s; the adaptive
/// variant's `turn_prediction`, `ts` the step, s) from the anchor `a` (the estimate `f` of
/// this step unless coasting through a dropout). With `omega` = 0, or for `no_prediction`,
/// exactly [`predict_delayed`].
#[inline]
pub(super) fn predict_turning(
    cfg: &ExpertConfig,
    f: &CvKalman,
    a: &TurnAnchor,
    l: usize,
    delay: usize,
    omega: f64,
    ts: f64,
) -> Vector3<f64> {
    if omega == 0.0 || cfg.ablation == Ablation::NoPrediction {
        return predict_delayed(cfg, f, l, delay);
    }
    a.predict(omega, l + delay, ts)
}

/// The adaptive fitness's tracking model with `settle_steps` = N_s > 0, at prediction step
/// l: the cubic Hermite basis (H00, H10, H01)(τ), τ = min(l/N_s, 1), so the drone's offset
/// from its slot is base + err·H00 + (v − v_c)·N_s·Ts·H10 + δ·H01: it starts at its position
/// and velocity and comes to rest at the candidate shift at l = N_s (r = H01 = 3τ² − 2τ³,
/// zero initial slope: the shift takes time to start, unlike the linear ramp's r = l/N_h).
#[inline]
fn settle_profile(l: usize, settle: usize) -> (f64, f64, f64) {
    let tau = (l as f64 / settle as f64).min(1.0);
    let t2 = tau * tau;
    let t3 = t2 * tau;
    (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + tau,
        3.0 * t2 - 2.0 * t3,
    )
}

/// Largest eigenvalue of a symmetric positive semi-definite 3×3 matrix (closed form, the
/// trigonometric solution of the characteristic cubic), ≥ 0.
pub(super) fn sym3_max_eigenvalue(a: &nalgebra::Matrix3<f64>) -> f64 {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let tr = a[(0, 0)] + a[(1, 1)] + a[(2, 2)];
    if p1 == 0.0 {
        return a[(0, 0)].max(a[(1, 1)]).max(a[(2, 2)]).max(0.0);
    }
    let q = tr / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = (a - nalgebra::Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    (q + 2.0 * p * phi.cos()).max(0.0)
}

/// σ_j(l) of the uncertainty margin: the square root of the largest eigenvalue of the
/// covariance of the position predicted `l` steps ahead (propagated estimate plus process
/// noise, [`CvKalman::predict_position_cov`]), m.
pub(super) fn prediction_sigma(f: &CvKalman, l: usize) -> f64 {
    sym3_max_eigenvalue(&f.predict_position_cov(l)).sqrt()
}

/// The paper's planner (SPEC §4.2): Δc_g ∈ R² (|Δc_x|, |Δc_y| ≤ bound), PSO over the front
/// subgroup against the priority obstacle (eq. 7), references interpolated from the unshifted
/// slot (eq. 8), the front subgroup climbing by H_clear while threatened.
pub(super) struct PaperPlanner {
    d: Dims,
    /// The held Δc (2·G).
    held: Vec<f64>,
}

impl PaperPlanner {
    pub fn new(d: Dims) -> Self {
        Self {
            d,
            held: vec![0.0; 2 * d.n_groups],
        }
    }
}

impl Planner for PaperPlanner {
    const DIM: usize = 2;

    fn bounds(cfg: &ExpertConfig, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-cfg.shift_bound_xy_m);
        upper.fill(cfg.shift_bound_xy_m);
    }

    fn fitness_steps(_cfg: &ExpertConfig, horizon: usize) -> usize {
        horizon
    }

    fn climbs(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        self.held.fill(0.0);
    }

    fn plan(&self) -> &[f64] {
        &self.held
    }

    fn start_return(&mut self, _cfg: &ExpertConfig, _k: usize) {
        self.held.fill(0.0);
    }

    fn adopt(&mut self, _k: usize, best: &[f64]) {
        self.held.copy_from_slice(best);
    }

    /// Eq. 8: linear interpolation from the unshifted slot, l/N_h of Δc_g; the front
    /// subgroup (g = 0) adds the climb in z.
    fn ref_shift(&self, g: usize, _k: usize, l: usize, climb: f64) -> [f64; 3] {
        let dz = if g == 0 { climb } else { 0.0 };
        let f = l as f64 / self.d.horizon as f64;
        [f * self.held[2 * g], f * self.held[2 * g + 1], dz]
    }

    /// Eq. 13 as written: u_rigid = β·(slot − p).
    fn return_offset(&self, _g: usize, _k: usize) -> Option<[f64; 3]> {
        None
    }

    /// Eq. 7: front subgroup only, against the priority obstacle: of those in the zone, the
    /// one nearest the front subgroup's centroid. Each front drone's reference moves at its
    /// velocity and climbs linearly to z0 + climb over N_h steps; term (i, l) is
    /// d0 = pt_i(l) − prediction(l), r = l/N_h.
    #[inline(never)]
    fn build_terms(&self, sit: &Situation<'_>, s: &mut Search) -> bool {
        let (cfg, w) = (sit.cfg, sit.w);
        s.terms.clear();
        let dmin = cfg.d_min_m;
        let b = cfg.shift_bound_xy_m;
        s.base.fill(0.0);
        let m = self.d.per_group;
        let mut fc = Vector3::zeros();
        let mut cnt = 0.0;
        for i in 0..m {
            if w.alive[i] {
                fc += w.pos[i];
                cnt += 1.0;
            }
        }
        if cnt == 0.0 {
            // No term; the blocks must match the (empty) term list.
            s.terms.finish(dmin, Self::DIM);
            return false;
        }
        fc /= cnt;
        let mut best: Option<(f64, usize)> = None;
        for (j, f) in w.filters.iter().enumerate() {
            if sit.in_zone[j] {
                let d = (f.position() - fc).xy().norm();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, j));
                }
            }
        }
        let Some((_, j)) = best else {
            s.terms.finish(dmin, Self::DIM);
            return false;
        };
        let f = &w.filters[j];
        let z_ref = w.formation.slot(0, w.time()).z + sit.climb;
        let smax = b * std::f64::consts::SQRT_2;
        let nh = self.d.horizon;
        for i in 0..m {
            if !w.alive[i] {
                continue;
            }
            let (p, v) = (w.pos[i], w.vel[i]);
            for l in 1..=nh {
                let r = l as f64 / nh as f64;
                let lt = l as f64 * self.d.ts;
                let pt = Vector3::new(p.x + lt * v.x, p.y + lt * v.y, p.z + r * (z_ref - p.z));
                let d0 = pt - predict(cfg, f, l);
                if d0.norm() < dmin + r * smax
                    && (s.reference || !s.always_zero(Self::DIM, dmin, d0, r, 0))
                {
                    s.terms.push(d0, r, 0);
                }
            }
        }
        s.terms.finish(dmin, Self::DIM);
        !s.terms.is_empty()
    }

    /// Eq. 7's Σ_g (Δc_x² + Δc_y²).
    #[inline]
    fn shift_cost(x: &[f64], _wz: f64) -> f64 {
        let mut c = 0.0;
        for g in 0..x.len() / 2 {
            c += x[2 * g] * x[2 * g] + x[2 * g + 1] * x[2 * g + 1];
        }
        c
    }

    #[inline]
    fn dz(_x: &[f64], _base: &[f64], _o: usize) -> f64 {
        0.0
    }
}

/// The adaptive planner (SPEC §4.3): Δc_g ∈ R³ for every subgroup (xy ±bound, z within
/// `shift_bounds_z_m`), penalty over every live drone and obstacle over N_p steps, references
/// ramping from the currently commanded shift to the plan in N_h steps (so a held shift is
/// fully realised), the return ramped back to 0 at a limited rate.
pub(super) struct AdaptivePlanner {
    d: Dims,
    /// The target of the current ramp (3·G).
    target: Vec<f64>,
    /// The shift at the start of the current ramp, its step, and its length (N_h, or longer
    /// for the return), steps.
    ramp_from: Vec<f64>,
    ramp_k0: usize,
    ramp_len: usize,
}

impl AdaptivePlanner {
    pub fn new(d: Dims) -> Self {
        Self {
            d,
            target: vec![0.0; 3 * d.n_groups],
            ramp_from: vec![0.0; 3 * d.n_groups],
            ramp_k0: 0,
            ramp_len: d.horizon,
        }
    }

    /// Starts a ramp at step `k` from the shift commanded now to `new_target` (`None`: 0),
    /// lasting N_h steps, or with `rate` (m/s) at least ‖Δ‖/rate (the longest subgroup's).
    fn start_ramp(&mut self, k: usize, new_target: Option<&[f64]>, rate: Option<f64>) {
        for i in 0..self.target.len() {
            // ramp() of index i reads only index i of ramp_from/target.
            let now = self.ramp(i / 3, i % 3, k);
            self.ramp_from[i] = now;
            self.target[i] = new_target.map_or(0.0, |t| t[i]);
        }
        let mut longest: f64 = 0.0;
        for g in 0..self.d.n_groups {
            let d2: f64 = (0..3)
                .map(|c| (self.target[3 * g + c] - self.ramp_from[3 * g + c]).powi(2))
                .sum();
            longest = longest.max(d2.sqrt());
        }
        self.ramp_k0 = k;
        self.ramp_len = match rate {
            Some(r) => self
                .d
                .horizon
                .max((longest / (r * self.d.ts)).ceil() as usize),
            None => self.d.horizon,
        };
    }

    /// The shift of subgroup `g` commanded at step `k` (the ramp), component `c`, m.
    #[inline]
    fn ramp(&self, g: usize, c: usize, k: usize) -> f64 {
        let i = 3 * g + c;
        let frac = ((k - self.ramp_k0) as f64 / self.ramp_len as f64).min(1.0);
        self.ramp_from[i] + frac * (self.target[i] - self.ramp_from[i])
    }
}

impl Planner for AdaptivePlanner {
    const DIM: usize = 3;

    fn bounds(cfg: &ExpertConfig, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-cfg.shift_bound_xy_m);
        upper.fill(cfg.shift_bound_xy_m);
        for g in 0..lower.len() / 3 {
            lower[3 * g + 2] = cfg.shift_bounds_z_m[0];
            upper[3 * g + 2] = cfg.shift_bounds_z_m[1];
        }
    }

    fn fitness_steps(cfg: &ExpertConfig, _horizon: usize) -> usize {
        cfg.prediction_steps
    }

    fn climbs(&self) -> bool {
        false
    }

    fn reset(&mut self) {
        self.target.fill(0.0);
        self.ramp_from.fill(0.0);
        self.ramp_k0 = 0;
        self.ramp_len = self.d.horizon;
    }

    fn plan(&self) -> &[f64] {
        &self.target
    }

    /// Ramped from where the shift is, at most `return_shift_rate_mps`.
    fn start_return(&mut self, cfg: &ExpertConfig, k: usize) {
        self.start_ramp(k, None, Some(cfg.return_shift_rate_mps));
    }

    fn adopt(&mut self, k: usize, best: &[f64]) {
        self.start_ramp(k, Some(best), None);
    }

    /// The ramp's shift at step k + l (no climb: the z shift is planned).
    fn ref_shift(&self, g: usize, k: usize, l: usize, _climb: f64) -> [f64; 3] {
        [
            self.ramp(g, 0, k + l),
            self.ramp(g, 1, k + l),
            self.ramp(g, 2, k + l),
        ]
    }

    /// Towards the ramped reference (slot + s(k)), so the return does not fight the ramp.
    fn return_offset(&self, g: usize, k: usize) -> Option<[f64; 3]> {
        Some(self.ref_shift(g, k, 0, 0.0))
    }

    /// Every live drone against every obstacle over N_p steps, the reference ramping from
    /// the commanded shift s(k) (= base) to the candidate within N_h steps while the
    /// tracking error decays linearly to 0 at l = N_h; r = min(l/N_h, 1).
    #[inline(never)]
    fn build_terms(&self, sit: &Situation<'_>, s: &mut Search) -> bool {
        let (cfg, w, k) = (sit.cfg, sit.w, sit.k);
        s.terms.clear();
        let dmin = cfg.d_min_m;
        let b = cfg.shift_bound_xy_m;
        let zmax = cfg.shift_bounds_z_m[0]
            .abs()
            .max(cfg.shift_bounds_z_m[1].abs());
        for g in 0..self.d.n_groups {
            for c in 0..3 {
                s.base[3 * g + c] = self.ramp(g, c, k);
            }
        }
        if cfg.subgroup_separation_m > 0.0 {
            let [zlo, zhi] = cfg.shift_bounds_z_m;
            let bound_rel = (8.0 * b * b + (zhi - zlo).powi(2)).sqrt();
            s.sep.build(
                cfg.subgroup_separation_m,
                w,
                &self.d,
                &s.base,
                bound_rel,
                s.reference,
            );
        } else {
            s.sep.clear();
        }
        let t = w.time();
        let np = cfg.prediction_steps;
        let nh = self.d.horizon as f64;
        let settle = cfg.settle_steps;
        let delay = sit.delay;
        // Uncertainty margin: the term of obstacle j at step l is pushed scaled by
        // s = d_min / d_j(l), d_j(l) = d_min + k·σ_j(l): max(d_min − ‖s·(d0 + r·δ)‖, 0)² =
        // s²·max(d_j(l) − ‖d0 + r·δ‖, 0)², zero exactly when the distance is ≥ d_j(l). The
        // fitness, its culling and its blocks are unchanged (they see a term like any other).
        // The manoeuvre margin adds min(c·½·â_j·t_l², cap).
        let ksig = cfg.uncertainty_margin_sigmas;
        let cman = cfg.manoeuvre_margin_gain;
        let margins = ksig > 0.0 || cman > 0.0;
        let mut dreach = dmin;
        // The obstacles' predictions and their culling slack, once for every drone.
        let lk = (if settle == 0 { self.d.horizon } else { settle }).clamp(1, np);
        s.pred.clear();
        s.arc.clear();
        for (j, f) in w.filters.iter().enumerate() {
            let om = sit.turn.get(j).copied().unwrap_or(0.0);
            let an = &sit.anchor[j];
            s.pred
                .extend((0..=np).map(|l| predict_turning(cfg, f, an, l, delay, om, self.d.ts)));
            s.arc
                .push(if om != 0.0 && cfg.ablation != Ablation::NoPrediction {
                    let v = an.vel.xy().norm();
                    let span = (lk - 1).max(np - lk) as f64 * self.d.ts;
                    super::turn::arc_chord_deviation(v, om, span) * (1.0 + 1e-6)
                } else {
                    0.0
                });
        }
        s.margin.clear();
        if margins {
            for (j, f) in w.filters.iter().enumerate() {
                let a = sit.accel.get(j).map_or(0.0, |a| a.norm());
                for l in 0..=np {
                    let mut dj = dmin;
                    if ksig > 0.0 {
                        dj += ksig * prediction_sigma(f, l + delay);
                    }
                    if cman > 0.0 {
                        let tl = l as f64 * self.d.ts;
                        dj += (cman * 0.5 * a * tl * tl).min(cfg.manoeuvre_margin_max_m);
                    }
                    dreach = dreach.max(dj);
                    s.margin.push(dmin / dj);
                }
            }
        }
        for i in 0..self.d.n {
            if !w.alive[i] {
                continue;
            }
            let g = w.formation.group_of(i);
            let sh = Vector3::new(s.base[3 * g], s.base[3 * g + 1], s.base[3 * g + 2]);
            let smax = {
                let dx = b + sh.x.abs();
                let dy = b + sh.y.abs();
                let dz = zmax + sh.z.abs();
                (dx * dx + dy * dy + dz * dz).sqrt()
            };
            let err = w.pos[i] - w.formation.slot(i, t) - sh;
            // The drone's path without the candidate's part r(l)·δ: the tracking error
            // decays linearly to 0 at l = N_h (legacy), or, with `settle_steps` N_s, the
            // cubic Hermite from the drone's position and velocity relative to its slot to
            // rest at the new shift at l = N_s (r(l) = 3τ² − 2τ³, τ = l/N_s; see
            // `settle_profile`).
            let verr_t = (w.vel[i] - w.formation.cruise) * (settle as f64 * self.d.ts);
            let pt_at = |l: usize| {
                let slot = w.formation.slot(i, t + l as f64 * self.d.ts) + sh;
                if settle == 0 {
                    let decay = (1.0 - l as f64 / nh).max(0.0);
                    slot + err * decay
                } else {
                    let (h00, h10, _) = settle_profile(l, settle);
                    slot + err * h00 + verr_t * h10
                }
            };
            s.path.clear();
            s.path.extend((0..=np).map(pt_at));
            let path = &s.path;
            // Obstacle estimates that can contribute a term for this drone. d0(l) = pt(l) −
            // prediction(l) is piecewise linear in l (slots move at the cruise velocity,
            // the prediction is constant-velocity, the tracking error decays linearly to 0
            // at l = N_h), so its distance from the origin over l ∈ [1, N_p] is bounded
            // below by the distance of two segments. An estimate farther than the largest
            // sphere radius d_min + smax (plus a margin far above rounding) adds no term.
            // A turning prediction (ω̂_j ≠ 0) departs from the segments' chords by at most
            // the arc's sagitta over each segment's time span, added to the reach.
            s.near.clear();
            if s.reference {
                s.near.extend(0..w.filters.len());
            } else {
                let (p1, pk, pn) = (path[1], path[lk], path[np]);
                let mut reach = (dreach + smax) * (1.0 + 1e-6) + 1e-6;
                if settle > 0 {
                    // The Hermite path is cubic up to N_s: its largest departure from the
                    // two chords at the steps where terms exist, added to the reach.
                    let mut dev: f64 = 0.0;
                    for (l, &pl) in path.iter().enumerate().skip(1) {
                        let (a, b, la, lb) = if l <= lk {
                            (p1, pk, 1, lk)
                        } else {
                            (pk, pn, lk, np)
                        };
                        let f = if lb > la {
                            (l - la) as f64 / (lb - la) as f64
                        } else {
                            0.0
                        };
                        dev = dev.max((pl - (a + (b - a) * f)).norm());
                    }
                    reach += dev * (1.0 + 1e-6) + 1e-9;
                }
                for j in 0..w.filters.len() {
                    let pj = &s.pred[j * (np + 1)..(j + 1) * (np + 1)];
                    let a = p1 - pj[1];
                    let bk = pk - pj[lk];
                    let c = pn - pj[np];
                    let rj = reach + s.arc[j];
                    if segment_dist2(a, bk).min(segment_dist2(bk, c)) < rj * rj {
                        s.near.push(j);
                    }
                }
            }
            if s.near.is_empty() {
                continue;
            }
            for l in 1..=np {
                let r = if settle == 0 {
                    (l as f64 / nh).min(1.0)
                } else {
                    settle_profile(l, settle).2
                };
                let pt = s.path[l];
                for ni in 0..s.near.len() {
                    let j = s.near[ni];
                    let mut d0 = pt - s.pred[j * (np + 1) + l];
                    let mut r = r;
                    if margins {
                        let sc = s.margin[j * (np + 1) + l];
                        d0 *= sc;
                        r *= sc;
                    }
                    if d0.norm() < dmin + r * smax
                        && (s.reference || !s.always_zero(Self::DIM, dmin, d0, r, g))
                    {
                        s.terms.push(d0, r, g);
                    }
                }
            }
        }
        s.terms.finish(dmin, Self::DIM);
        !s.terms.is_empty() || !s.sep.is_empty()
    }

    /// Σ_g (Δc_x² + Δc_y² + w_z·Δc_z²).
    #[inline]
    fn shift_cost(x: &[f64], wz: f64) -> f64 {
        let mut c = 0.0;
        for g in 0..x.len() / 3 {
            c += x[3 * g] * x[3 * g] + x[3 * g + 1] * x[3 * g + 1];
            c += wz * x[3 * g + 2] * x[3 * g + 2];
        }
        c
    }

    #[inline]
    fn dz(x: &[f64], base: &[f64], o: usize) -> f64 {
        x[o + 2] - base[o + 2]
    }
}

/// The variant's planner, chosen by [`ExpertConfig::variant`] (static dispatch).
pub(super) enum AnyPlanner {
    Paper(PaperPlanner),
    Adaptive(AdaptivePlanner),
}

macro_rules! each {
    ($self:expr, $p:ident => $e:expr) => {
        match $self {
            AnyPlanner::Paper($p) => $e,
            AnyPlanner::Adaptive($p) => $e,
        }
    };
}

impl AnyPlanner {
    /// The planner of `cfg.variant` and its search.
    pub fn new(cfg: &ExpertConfig, d: Dims, n_obs: usize) -> (Self, Search) {
        fn search<P: Planner>(cfg: &ExpertConfig, d: &Dims, n_obs: usize) -> Search {
            let np = P::fitness_steps(cfg, d.horizon);
            Search::new::<P>(cfg, d, d.n * np * n_obs.max(1), n_obs)
        }
        match cfg.variant {
            Variant::Paper => (
                Self::Paper(PaperPlanner::new(d)),
                search::<PaperPlanner>(cfg, &d, n_obs),
            ),
            Variant::Adaptive => (
                Self::Adaptive(AdaptivePlanner::new(d)),
                search::<AdaptivePlanner>(cfg, &d, n_obs),
            ),
        }
    }

    /// Components of Δc_g.
    pub fn dim(&self) -> usize {
        match self {
            Self::Paper(_) => PaperPlanner::DIM,
            Self::Adaptive(_) => AdaptivePlanner::DIM,
        }
    }

    /// Steps ahead the fitness predicts the obstacles (N_h for the paper variant, N_p for the
    /// adaptive one).
    pub fn fitness_steps(&self, cfg: &ExpertConfig, horizon: usize) -> usize {
        match self {
            Self::Paper(_) => PaperPlanner::fitness_steps(cfg, horizon),
            Self::Adaptive(_) => AdaptivePlanner::fitness_steps(cfg, horizon),
        }
    }

    pub fn climbs(&self) -> bool {
        each!(self, p => p.climbs())
    }
    pub fn reset(&mut self) {
        each!(self, p => p.reset())
    }
    pub fn start_return(&mut self, cfg: &ExpertConfig, k: usize) {
        each!(self, p => p.start_return(cfg, k))
    }
    pub fn ref_shift(&self, g: usize, k: usize, l: usize, climb: f64) -> [f64; 3] {
        each!(self, p => p.ref_shift(g, k, l, climb))
    }
    pub fn return_offset(&self, g: usize, k: usize) -> Option<[f64; 3]> {
        each!(self, p => p.return_offset(g, k))
    }
    pub fn build_terms(&self, sit: &Situation<'_>, s: &mut Search) -> bool {
        each!(self, p => p.build_terms(sit, s))
    }
    /// The held plan Δc.
    pub fn plan(&self) -> &[f64] {
        each!(self, p => p.plan())
    }
    /// W·Σ max(d_min − ‖d0 + r·(Δc_g − base_g)‖, 0)² over the built terms, for the held plan.
    pub fn plan_penalty(&self, cfg: &ExpertConfig, s: &mut Search) -> f64 {
        each!(self, p => plan_penalty(p, cfg, s))
    }
    /// Runs the PSO on this step's fitness (seeded with the held plan and 0) and adopts its
    /// result: one run over all of Δc (`per_group_onset` `None`), or one per subgroup in
    /// conflict (`Some(onset)`, onset: an obstacle newly entered the zone this step;
    /// [`super::PsoDecomposition`]; `pso` then has dimension DIM). Returns the runs made.
    /// With `keep_if_same`, a result equal to the held plan is not re-adopted (the current
    /// ramp goes on instead of restarting).
    #[allow(
        clippy::too_many_arguments,
        reason = "the PSO's state, its problem and two schedule flags of one step"
    )]
    pub fn run_pso(
        &mut self,
        cfg: &ExpertConfig,
        pso: &mut Pso,
        s: &mut Search,
        rng: &mut rand_chacha::ChaCha8Rng,
        k: usize,
        per_group_onset: Option<bool>,
        keep_if_same: bool,
    ) -> usize {
        match per_group_onset {
            Some(onset) => {
                each!(self, p => run_pso_per_group(p, cfg, pso, s, rng, k, onset, keep_if_same))
            }
            None => {
                each!(self, p => run_pso(p, cfg, pso, s, rng, k, keep_if_same));
                1
            }
        }
    }
}

fn plan_penalty<P: Planner>(p: &P, cfg: &ExpertConfig, s: &mut Search) -> f64 {
    let f = Fitness::<P>::new(
        cfg,
        &s.terms,
        &s.base,
        &s.sep,
        p.plan(),
        s.consistency,
        s.reference,
    );
    f.penalty(p.plan(), &mut s.delta, 0.0, f64::INFINITY)
}

#[inline(never)]
fn run_pso<P: Planner>(
    p: &mut P,
    cfg: &ExpertConfig,
    pso: &mut Pso,
    s: &mut Search,
    rng: &mut rand_chacha::ChaCha8Rng,
    k: usize,
    keep_if_same: bool,
) {
    let f = Fitness::<P>::new(
        cfg,
        &s.terms,
        &s.base,
        &s.sep,
        p.plan(),
        s.consistency,
        s.reference,
    );
    let delta = &mut s.delta;
    let fitness = |x: &[f64], bound: f64| -> f64 { f.value(x, delta, bound) };
    let seeds: [&[f64]; 2] = [p.plan(), &s.zero];
    match pso.minimize_bounded(fitness, &s.lower, &s.upper, &seeds, rng) {
        Ok(r) => s.best.copy_from_slice(r.best_position),
        Err(_) => return, // dimensions are fixed at construction: cannot happen
    }
    if keep_if_same && s.best == p.plan() {
        return;
    }
    p.adopt(k, &s.best);
}

/// [`run_pso`] decomposed by subgroup (the fitness is Σ_g f_g(Δc_g), see
/// [`super::PsoDecomposition::PerGroup`]): subgroup g whose shift cost and penalty are 0 at
/// Δc_g = 0 takes it (f_g ≥ 0, so 0 is its exact minimiser without the consistency cost,
/// and what the return flies anyway); otherwise, on an `onset` or when its held Δc_g has a
/// penalty, it gets its own PSO run over DIM coordinates, seeded with its held Δc_g and 0,
/// subgroups in order on the one random stream; otherwise it keeps its held Δc_g. Returns the
/// number of subgroups searched.
#[inline(never)]
#[allow(
    clippy::too_many_arguments,
    reason = "the PSO's state, its problem and two schedule flags of one step"
)]
fn run_pso_per_group<P: Planner>(
    p: &mut P,
    cfg: &ExpertConfig,
    pso: &mut Pso,
    s: &mut Search,
    rng: &mut rand_chacha::ChaCha8Rng,
    k: usize,
    onset: bool,
    keep_if_same: bool,
) -> usize {
    let dpg = P::DIM;
    let mut searched = 0;
    let plan = p.plan();
    // Subgroup g's separation terms see the subgroups before it at the shifts chosen this
    // step and those after it at their held shifts (one Gauss–Seidel sweep).
    s.mixed.copy_from_slice(plan);
    for g in 0..s.lower.len() / dpg {
        let o = dpg * g;
        let (lo, hi) = (&s.lower[o..o + dpg], &s.upper[o..o + dpg]);
        // (Not in the reference fitness, which the culled one is tested against.)
        if !s.sep.is_empty() && !s.reference {
            s.sep.activate::<P>(g, lo, hi, &s.mixed);
        }
        let f = Fitness::<P>::new(
            cfg,
            &s.terms,
            &s.base,
            &s.sep,
            &s.mixed,
            s.consistency,
            s.reference,
        );
        let zero = &mut s.zero[o..o + dpg];
        for c in 0..dpg {
            zero[c] = 0.0f64.clamp(lo[c], hi[c]);
        }
        let zero = &s.zero[o..o + dpg];
        // (Without the consistency cost: a conflict-free 0 is what the return flies anyway.)
        if P::shift_cost(zero, cfg.vertical_cost_weight) == 0.0
            && f.group_penalty_at(g, zero) == 0.0
        {
            s.best[o..o + dpg].copy_from_slice(zero);
            s.mixed[o..o + dpg].copy_from_slice(zero);
            continue;
        }
        let held = &plan[o..o + dpg];
        if !onset && f.group_penalty_at(g, held) == 0.0 {
            // The held shift is conflict-free.
            s.best[o..o + dpg].copy_from_slice(held);
            continue; // s.mixed already holds it
        }
        let fitness = |x: &[f64], bound: f64| -> f64 { f.group_value(g, x, bound) };
        let seeds: [&[f64]; 2] = [held, zero];
        match pso.minimize_bounded(fitness, lo, hi, &seeds, rng) {
            Ok(r) => s.best[o..o + dpg].copy_from_slice(r.best_position),
            Err(_) => return searched, // dimensions are fixed at construction: cannot happen
        }
        s.mixed[o..o + dpg].copy_from_slice(&s.best[o..o + dpg]);
        searched += 1;
    }
    if keep_if_same && s.best == p.plan() {
        return searched;
    }
    p.adopt(k, &s.best);
    searched
}

/// The fitness's penalty terms `max(d_min − ‖d0 + r·(Δc_g − base_g)‖, 0)²`, structure of
/// arrays (one contiguous array per field, in insertion order, so the fitness sums them in
/// exactly the order of the original array-of-structs code: bit-identical values).
#[derive(Clone, Debug, Default)]
pub(super) struct Terms {
    d0x: Vec<f64>,
    d0y: Vec<f64>,
    d0z: Vec<f64>,
    r: Vec<f64>,
    g: Vec<usize>,
    /// Terms are pushed in drone order, and drones are numbered subgroup by subgroup, so the
    /// terms of subgroup g are the contiguous range `group_start[g]..group_start[g + 1]`
    /// (filled by [`Terms::finish`]; G + 1 entries).
    group_start: Vec<usize>,
    /// Blocks of at most [`CHUNK`] consecutive terms of one subgroup (`chunk_end[c]` is the
    /// end of block c, its start the previous block's end) and, per block, a box in the space
    /// of δ = Δc_g − base_g outside of which every term of the block is 0: term j is non-zero
    /// only if ‖d0_j + r_j·δ‖ < d_min, i.e. δ in the ball of centre −d0_j/r_j and radius
    /// d_min/r_j; the box bounds these balls (radius with a 1e-6 relative margin).
    chunk_end: Vec<usize>,
    chunk_lo: Vec<[f64; 3]>,
    chunk_hi: Vec<[f64; 3]>,
    /// The terms again, block-major with every block padded to [`CHUNK`] lanes (padding:
    /// d0 = [`PAD_D0`], always far), so that the blocked fitness computes a block's squared
    /// distances in one fixed-length loop the compiler vectorises.
    lane_d0x: Vec<f64>,
    lane_d0y: Vec<f64>,
    lane_d0z: Vec<f64>,
    lane_r: Vec<f64>,
    /// Per subgroup, its first block (G + 1 entries).
    group_chunk: Vec<usize>,
}

/// Terms per block of the blocked fitness.
const CHUNK: usize = 8;
/// d0 components of a padding lane: its squared distance (≈ 3·10²⁰⁰) is beyond any d_min².
const PAD_D0: f64 = 1e100;

impl Terms {
    fn with_capacity(n: usize, groups: usize) -> Self {
        Self {
            d0x: Vec::with_capacity(n),
            d0y: Vec::with_capacity(n),
            d0z: Vec::with_capacity(n),
            r: Vec::with_capacity(n),
            g: Vec::with_capacity(n),
            group_start: vec![0; groups + 1],
            chunk_end: Vec::with_capacity(n / CHUNK + groups + 1),
            chunk_lo: Vec::with_capacity(n / CHUNK + groups + 1),
            chunk_hi: Vec::with_capacity(n / CHUNK + groups + 1),
            lane_d0x: Vec::with_capacity(n + CHUNK * (groups + 1)),
            lane_d0y: Vec::with_capacity(n + CHUNK * (groups + 1)),
            lane_d0z: Vec::with_capacity(n + CHUNK * (groups + 1)),
            lane_r: Vec::with_capacity(n + CHUNK * (groups + 1)),
            group_chunk: vec![0; groups + 1],
        }
    }
    /// Fills `group_start` (the terms' subgroups are non-decreasing, see the field) and the
    /// blocks with their boxes for `d_min`. `dim`: components of Δc_g (2: δ_z is always 0,
    /// no z bound).
    fn finish(&mut self, dmin: f64, dim: usize) {
        let groups = self.group_start.len() - 1;
        self.chunk_end.clear();
        self.chunk_lo.clear();
        self.chunk_hi.clear();
        self.lane_d0x.clear();
        self.lane_d0y.clear();
        self.lane_d0z.clear();
        self.lane_r.clear();
        let rho0 = dmin * (1.0 + 1e-6);
        let mut j = 0;
        for g in 0..groups {
            self.group_start[g] = j;
            self.group_chunk[g] = self.chunk_end.len();
            let start = j;
            while j < self.g.len() && self.g[j] == g {
                j += 1;
            }
            let mut c0 = start;
            while c0 < j {
                let c1 = (c0 + CHUNK).min(j);
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for t in c0..c1 {
                    // r ≥ 1/N_h > 0 for every term.
                    let r = self.r[t];
                    let rho = rho0 / r + 1e-9;
                    for (c, d0) in [self.d0x[t], self.d0y[t], self.d0z[t]]
                        .into_iter()
                        .enumerate()
                    {
                        let centre = -d0 / r;
                        lo[c] = lo[c].min(centre - rho);
                        hi[c] = hi[c].max(centre + rho);
                    }
                }
                if dim < 3 {
                    lo[2] = f64::NEG_INFINITY;
                    hi[2] = f64::INFINITY;
                }
                self.chunk_end.push(c1);
                self.chunk_lo.push(lo);
                self.chunk_hi.push(hi);
                for t in c0..c0 + CHUNK {
                    if t < c1 {
                        self.lane_d0x.push(self.d0x[t]);
                        self.lane_d0y.push(self.d0y[t]);
                        self.lane_d0z.push(self.d0z[t]);
                        self.lane_r.push(self.r[t]);
                    } else {
                        self.lane_d0x.push(PAD_D0);
                        self.lane_d0y.push(PAD_D0);
                        self.lane_d0z.push(PAD_D0);
                        self.lane_r.push(1.0);
                    }
                }
                c0 = c1;
            }
        }
        self.group_start[groups] = j;
        self.group_chunk[groups] = self.chunk_end.len();
        debug_assert_eq!(j, self.g.len(), "terms out of subgroup order");
    }
    pub fn clear(&mut self) {
        self.d0x.clear();
        self.d0y.clear();
        self.d0z.clear();
        self.r.clear();
        self.g.clear();
    }
    fn push(&mut self, d0: Vector3<f64>, r: f64, g: usize) {
        self.d0x.push(d0.x);
        self.d0y.push(d0.y);
        self.d0z.push(d0.z);
        self.r.push(r);
        self.g.push(g);
    }
    fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
    /// Number of terms.
    pub fn len(&self) -> usize {
        self.r.len()
    }
}

/// The adaptive fitness's subgroup-separation terms (`subgroup_separation_m` = d_sep > 0):
/// for every pair of drones a ∈ g, b ∈ h of two subgroups whose shifted slots can meet,
/// max(d_sep − min_f ‖o_ab + (b_g − b_h) + f·((Δc_g − Δc_h) − (b_g − b_h))‖, 0)², f ∈ [0, 1],
/// o_ab = slot_a − slot_b (the formation is rigid) and b the commanded shifts the ramps start
/// from: the closest the two drones' references come while both ramp to the candidate (the
/// ramps restart together and share their profile). Keeps a plan from moving a subgroup into
/// its neighbour's space (without them, a front subgroup shifted 6 m back can meet the middle one).
#[derive(Clone, Debug, Default)]
pub(super) struct Separation {
    dsep: f64,
    pairs: Vec<SepPair>,
    /// o_ab of the pairs' drone pairs, pair after pair, each pair's sorted by u·o_ab (u its
    /// SepPair's), and those projections.
    offsets: Vec<Vector3<f64>>,
    proj: Vec<f64>,
    /// Per drone pair its threshold min(d_sep, ‖o_ab‖): a formation whose subgroups sit
    /// closer than d_sep is not penalised for its own nominal spacing.
    thr: Vec<f64>,
    /// Every pair of subgroups and every drone pair, no culling (the reference fitness).
    exhaustive: bool,
    /// Per subgroup g, the indices of the pairs it is in: `by_group[group_start[g]..
    /// group_start[g + 1]]` (G + 1 entries).
    group_start: Vec<usize>,
    by_group: Vec<usize>,
    /// Scratch: per subgroup its live slots' centroid and radius (None: no live drone).
    centres: Vec<Option<(Vector3<f64>, f64)>>,
    /// A per-subgroup search's pairs ([`Separation::activate`]): those of subgroup
    /// `active_for` that some shift within its bounds can bring within d_sep.
    active: Vec<usize>,
    active_for: Option<usize>,
}

/// Two subgroups g < h whose drones may come within d_sep under some admissible shift.
#[derive(Clone, Copy, Debug)]
struct SepPair {
    g: usize,
    h: usize,
    /// Centroid of g's live slots minus h's, m, and ρ_g + ρ_h + d_sep (ρ: the largest live
    /// slot's distance from its centroid): farther centres mean every pair is ≥ d_sep.
    centre: Vector3<f64>,
    reach: f64,
    /// u = centre/‖centre‖ and ‖centre‖ + u·(b_g − b_h): every point of the ramp is at
    /// least ‖centre‖ + min(u·(b_g − b_h), u·(Δc_g − Δc_h)) from the other centroid along u,
    /// the cheap first test.
    u: Vector3<f64>,
    ub: f64,
    cn: f64,
    /// Range of the pair's drone-pair offsets in `offsets`.
    start: usize,
    end: usize,
}

impl Separation {
    /// Buffers for `groups` subgroups of `per_group` drones (none unless `enabled`).
    fn with_capacity(groups: usize, per_group: usize, enabled: bool) -> Self {
        // Subgroup pairs within reach: all of them for a few subgroups, a neighbourhood of
        // ≈ 15–21 per subgroup in the `large` grid (up to ±8 m shifts; more only grows the
        // buffers once).
        let pairs = if enabled {
            (groups * groups.saturating_sub(1) / 2).min(32 * groups)
        } else {
            0
        };
        Self {
            dsep: 0.0,
            pairs: Vec::with_capacity(pairs),
            offsets: Vec::with_capacity(pairs * per_group * per_group),
            proj: Vec::with_capacity(pairs * per_group * per_group),
            thr: Vec::with_capacity(pairs * per_group * per_group),
            exhaustive: false,
            group_start: vec![0; groups + 1],
            by_group: Vec::with_capacity(2 * pairs),
            centres: Vec::with_capacity(groups),
            active: Vec::with_capacity(pairs),
            active_for: None,
        }
    }

    fn clear(&mut self) {
        self.pairs.clear();
        self.offsets.clear();
        self.proj.clear();
        self.thr.clear();
        self.by_group.clear();
        self.group_start.fill(0);
        self.active.clear();
        self.active_for = None;
    }

    fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Builds the terms of this step: `dsep` (m), the live drones' slots, `bound_rel` the
    /// largest ‖Δc_g − Δc_h‖ the bounds allow (with ‖b_g − b_h‖ added, pairs of subgroups
    /// farther apart than that can never meet); `exhaustive`: keep every pair (reference).
    fn build(
        &mut self,
        dsep: f64,
        w: &World,
        d: &Dims,
        base: &[f64],
        bound_rel: f64,
        exhaustive: bool,
    ) {
        self.clear();
        self.dsep = dsep;
        self.exhaustive = exhaustive;
        let t = w.time();
        let m = d.per_group;
        self.centres.clear();
        for g in 0..d.n_groups {
            let mut c = Vector3::zeros();
            let mut n = 0.0;
            for i in g * m..(g + 1) * m {
                if w.alive[i] {
                    c += w.formation.slot(i, t);
                    n += 1.0;
                }
            }
            if n == 0.0 {
                self.centres.push(None);
                continue;
            }
            c /= n;
            let mut r: f64 = 0.0;
            for i in g * m..(g + 1) * m {
                if w.alive[i] {
                    r = r.max((w.formation.slot(i, t) - c).norm());
                }
            }
            self.centres.push(Some((c, r)));
        }
        for g in 0..d.n_groups {
            let Some((cg, rg)) = self.centres[g] else {
                continue;
            };
            for h in g + 1..d.n_groups {
                let Some((ch, rh)) = self.centres[h] else {
                    continue;
                };
                let centre = cg - ch;
                let reach = rg + rh + dsep;
                let b = Vector3::new(
                    base[3 * g] - base[3 * h],
                    base[3 * g + 1] - base[3 * h + 1],
                    base[3 * g + 2] - base[3 * h + 2],
                );
                if !exhaustive
                    && centre.norm() >= (reach + bound_rel + b.norm()) * (1.0 + 1e-9) + 1e-9
                {
                    continue;
                }
                let cn = centre.norm();
                let u = if cn > 0.0 {
                    centre / cn
                } else {
                    Vector3::zeros()
                };
                let start = self.offsets.len();
                for a in g * m..(g + 1) * m {
                    for bb in h * m..(h + 1) * m {
                        if w.alive[a] && w.alive[bb] {
                            self.offsets
                                .push(w.formation.slot(a, t) - w.formation.slot(bb, t));
                        }
                    }
                }
                // Nearest along u first (in place, no allocation).
                self.offsets[start..].sort_unstable_by(|a, b| u.dot(a).total_cmp(&u.dot(b)));
                for i in start..self.offsets.len() {
                    let o = self.offsets[i];
                    self.proj.push(u.dot(&o));
                    self.thr.push(dsep.min(o.norm()));
                }
                self.pairs.push(SepPair {
                    g,
                    h,
                    centre,
                    reach: reach * (1.0 + 1e-9),
                    u,
                    ub: cn + u.dot(&b),
                    cn,
                    start,
                    end: self.offsets.len(),
                });
            }
        }
        // The per-subgroup index (a counting sort of the pairs by each of their subgroups).
        for p in &self.pairs {
            self.group_start[p.g + 1] += 1;
            self.group_start[p.h + 1] += 1;
        }
        for g in 0..d.n_groups {
            self.group_start[g + 1] += self.group_start[g];
        }
        self.by_group.resize(2 * self.pairs.len(), 0);
        for (i, p) in self.pairs.iter().enumerate() {
            for q in [p.g, p.h] {
                // group_start[q] is the next free slot of q until the pass ends …
                self.by_group[self.group_start[q]] = i;
                self.group_start[q] += 1;
            }
        }
        // … after which it is q's end: shift back by one subgroup.
        for g in (1..=d.n_groups).rev() {
            self.group_start[g] = self.group_start[g - 1];
        }
        self.group_start[0] = 0;
    }

    /// Σ of one pair's terms, the relative shift ramping from `rb` to `rx`: per drone pair
    /// the distance of the segment [o + rb, o + rx] from the origin (every segment has the
    /// direction rx − rb).
    #[inline]
    fn pair<P: Planner>(&self, p: &SepPair, xa: &[f64], xb: &[f64], base: &[f64]) -> f64 {
        // Projection test first (a lower bound of every distance below, with 1e-9 relative
        // slack far above rounding).
        let mut ux = 0.0;
        for c in 0..P::DIM.min(3) {
            ux += p.u[c] * (xa[c] - xb[c]);
        }
        // min over the ramp of u·(relative shift).
        let mproj = (p.ub - p.cn).min(ux);
        let cull = !self.exhaustive;
        if cull && p.cn + mproj >= p.reach {
            return 0.0;
        }
        let (rb, rx) = rel_pair::<P>(xa, xb, base, p.g, p.h);
        let ab = rx - rb;
        let l2 = ab.norm_squared();
        let inv = if l2 > 0.0 { 1.0 / l2 } else { 0.0 };
        let dist2 = |a: Vector3<f64>| {
            let t = (-a.dot(&ab) * inv).clamp(0.0, 1.0);
            (a + ab * t).norm_squared()
        };
        if cull && dist2(p.centre + rb) >= p.reach * p.reach {
            return 0.0;
        }
        // Each offset's distance is ≥ u·o + mproj: once that reaches d_sep (≥ every
        // threshold; the offsets ascend in u·o) no later one is within its threshold.
        let stop = self.dsep * (1.0 + 1e-9) - mproj;
        let mut pen = 0.0;
        for ((o, &uo), &thr) in self.offsets[p.start..p.end]
            .iter()
            .zip(&self.proj[p.start..p.end])
            .zip(&self.thr[p.start..p.end])
        {
            if cull && uo >= stop {
                break;
            }
            let q = dist2(o + rb);
            if q < thr * thr {
                let e = thr - q.sqrt();
                pen += e * e;
            }
        }
        pen
    }

    /// Σ of every term at the full candidate `x` (joint search). The fitness is then
    /// c + (pen + w·Σ): exact while that is below `bound`, else a partial sum for which it is
    /// already ≥ `bound` (the terms are ≥ 0).
    #[allow(
        clippy::too_many_arguments,
        reason = "the candidate and the early exit's terms"
    )]
    fn joint<P: Planner>(
        &self,
        x: &[f64],
        base: &[f64],
        c: f64,
        pen: f64,
        w: f64,
        bound: f64,
    ) -> f64 {
        let d = P::DIM;
        let mut sep = 0.0;
        for p in &self.pairs {
            sep += self.pair::<P>(p, &x[d * p.g..d * p.g + d], &x[d * p.h..d * p.h + d], base);
            if c + (pen + w * sep) >= bound {
                break;
            }
        }
        sep
    }

    /// Restricts subgroup g's terms, for a search of its shift within [`lo`, `hi`] (length
    /// DIM) with the others at `others`, to the pairs such a shift can bring within d_sep
    /// (the projection bound of [`Separation::pair`] minimised over the box). Exact: a pair
    /// left out is 0 for every shift in the box.
    fn activate<P: Planner>(&mut self, g: usize, lo: &[f64], hi: &[f64], others: &[f64]) {
        let d = P::DIM;
        self.active.clear();
        for &pi in &self.by_group[self.group_start[g]..self.group_start[g + 1]] {
            let p = &self.pairs[pi];
            // min over the box of u·(shift of p.g − shift of p.h).
            let mut m = 0.0;
            for c in 0..d.min(3) {
                let (a, b) = (p.u[c] * lo[c], p.u[c] * hi[c]);
                if p.g == g {
                    m += a.min(b) - p.u[c] * others[d * p.h + c];
                } else {
                    m += p.u[c] * others[d * p.g + c] - a.max(b);
                }
            }
            // 1e-9 relative slack: the box minimum is rounded differently from pair()'s sum.
            if (p.ub.min(p.cn + m)) < p.reach * (1.0 + 1e-9) + 1e-9 {
                self.active.push(pi);
            }
        }
        self.active_for = Some(g);
    }

    /// Σ of the terms of subgroup g at its candidate `xg` (length DIM), the other subgroups
    /// at `others` (the full held plan); over [`Separation::activate`]'s pairs when it was
    /// called for g.
    fn group<P: Planner>(&self, g: usize, xg: &[f64], others: &[f64], base: &[f64]) -> f64 {
        let d = P::DIM;
        let mut pen = 0.0;
        let pairs = if self.active_for == Some(g) {
            &self.active[..]
        } else {
            &self.by_group[self.group_start[g]..self.group_start[g + 1]]
        };
        for &pi in pairs {
            let p = &self.pairs[pi];
            let (xa, xb): (&[f64], &[f64]) = if p.g == g {
                (xg, &others[d * p.h..d * p.h + d])
            } else {
                (&others[d * p.g..d * p.g + d], xg)
            };
            pen += self.pair::<P>(p, xa, xb, base);
        }
        pen
    }
}

/// (b_g − b_h, x_g − x_h) from the subgroups' own shifts `xa` (g) and `xb` (h), length DIM.
#[inline]
fn rel_pair<P: Planner>(
    xa: &[f64],
    xb: &[f64],
    base: &[f64],
    g: usize,
    h: usize,
) -> (Vector3<f64>, Vector3<f64>) {
    let d = P::DIM;
    let mut rb = Vector3::zeros();
    let mut rx = Vector3::zeros();
    for c in 0..d.min(3) {
        rb[c] = base[d * g + c] - base[d * h + c];
        rx[c] = xa[c] - xb[c];
    }
    (rb, rx)
}

/// The PSO fitness: Σ_g (Δc_x² + Δc_y² [+ w_z·Δc_z²]) + W·Σ_terms max(d_min − ‖…‖, 0)²
/// (eq. 7 and its adaptive reading).
struct Fitness<'a, P> {
    terms: &'a Terms,
    base: &'a [f64],
    /// The subgroup-separation terms, and the shifts of the other subgroups they use in a
    /// per-subgroup evaluation (the held plan).
    sep: &'a Separation,
    others: &'a [f64],
    /// κ of the plan-consistency cost; the held plan is `others` (in a per-subgroup run the
    /// subgroup's own entries are still its held shift while it is searched).
    kc: f64,
    dmin: f64,
    w: f64,
    wz: f64,
    /// Evaluate with [`Fitness::penalty_reference`] (the pre-blocking code) instead of
    /// [`Fitness::penalty_blocked`].
    reference: bool,
    planner: std::marker::PhantomData<P>,
}

impl<'a, P: Planner> Fitness<'a, P> {
    fn new(
        cfg: &ExpertConfig,
        terms: &'a Terms,
        base: &'a [f64],
        sep: &'a Separation,
        others: &'a [f64],
        kc: f64,
        reference: bool,
    ) -> Self {
        Self {
            terms,
            base,
            sep,
            others,
            kc,
            dmin: cfg.d_min_m,
            w: cfg.penalty_weight,
            wz: cfg.vertical_cost_weight,
            reference,
            planner: std::marker::PhantomData,
        }
    }

    /// The fitness of `x`, exact when it is below `bound`; otherwise possibly a partial sum
    /// that is already ≥ `bound` (every term is ≥ 0 and IEEE addition and multiplication are
    /// monotone, so the full sum is ≥ the partial one: the PSO's `value < personal best` test
    /// gets the same answer). Allocates nothing (`delta` is scratch of length `dim`).
    #[inline]
    fn value(&self, x: &[f64], delta: &mut [f64], bound: f64) -> f64 {
        let mut c = P::shift_cost(x, self.wz);
        if self.kc > 0.0 {
            c += self.kc * P::change_cost(x, self.others, self.wz);
        }
        if c >= bound {
            return c;
        }
        c + self.penalty(x, delta, c, bound)
    }

    /// Subgroup g's part f_g of the fitness at its shift `x` (length DIM): its shift cost plus
    /// W·Σ of its terms, exact when below `bound` (like [`Fitness::value`]). With the
    /// reference switch on, the same sum term by term without the blocks' boxes.
    #[inline]
    fn group_value(&self, g: usize, x: &[f64], bound: f64) -> f64 {
        let mut c = P::shift_cost(x, self.wz);
        if self.kc > 0.0 {
            let o = P::DIM * g;
            c += self.kc * P::change_cost(x, &self.others[o..o + P::DIM], self.wz);
        }
        if c >= bound {
            return c;
        }
        c + self.group_weighted_penalty(g, x, c, bound)
    }

    /// W·Σ of subgroup g's terms at its shift `x` (length DIM), exact when `c` + it is below
    /// `bound`.
    #[inline]
    fn group_weighted_penalty(&self, g: usize, x: &[f64], c: f64, bound: f64) -> f64 {
        let o = P::DIM * g;
        let sx = x[0] - self.base[o];
        let sy = x[1] - self.base[o + 1];
        let sz = if P::DIM > 2 {
            x[2] - self.base[o + 2]
        } else {
            0.0
        };
        let pen = if self.reference {
            self.group_penalty_reference(g, [sx, sy, sz])
        } else {
            self.group_penalty(g, [sx, sy, sz], c, 0.0, bound).0
        };
        if self.sep.is_empty() || c + self.w * pen >= bound {
            self.w * pen
        } else {
            self.w * pen + self.w * self.sep.group::<P>(g, x, self.others, self.base)
        }
    }

    /// W·Σ of subgroup g's terms at its shift `x`, exact.
    fn group_penalty_at(&self, g: usize, x: &[f64]) -> f64 {
        self.group_weighted_penalty(g, x, 0.0, f64::INFINITY)
    }

    /// Σ of subgroup g's terms at δ = `s`, one term at a time (the reference for
    /// [`Fitness::group_value`]).
    fn group_penalty_reference(&self, g: usize, s: [f64; 3]) -> f64 {
        let t = self.terms;
        let dmin = self.dmin;
        let mut pen = 0.0;
        for j in t.group_start[g]..t.group_start[g + 1] {
            let r = t.r[j];
            let d = Vector3::new(
                t.d0x[j] + r * s[0],
                t.d0y[j] + r * s[1],
                t.d0z[j] + r * s[2],
            );
            let e = dmin - d.norm();
            if e > 0.0 {
                pen += e * e;
            }
        }
        pen
    }

    /// `W·Σ` of the penalty terms; stops early once `c + W·partial ≥ bound`.
    /// With separation terms their W·Σ is added after the obstacle terms, unless the sum is
    /// already ≥ `bound` (every part is ≥ 0, so the early exit stays sound).
    #[inline]
    fn penalty(&self, x: &[f64], delta: &mut [f64], c: f64, bound: f64) -> f64 {
        let pen = if self.reference {
            self.penalty_reference(x, delta, c, bound)
        } else {
            self.penalty_blocked(x, c, bound)
        };
        if self.sep.is_empty() || c + pen >= bound {
            pen
        } else {
            pen + self.w * self.sep.joint::<P>(x, self.base, c, pen, self.w, bound)
        }
    }

    /// [`Fitness::penalty_reference`] one subgroup at a time: the subgroup's terms are
    /// contiguous, so its shift Δc_g − base_g is loaded once and the inner loop reads four
    /// contiguous arrays. The terms are summed in the same order with the same operations, so
    /// the value is bit-identical.
    #[inline]
    fn penalty_blocked(&self, x: &[f64], c: f64, bound: f64) -> f64 {
        let dpg = P::DIM;
        let t = self.terms;
        let mut pen = 0.0;
        for g in 0..t.group_start.len() - 1 {
            if t.group_chunk[g] == t.group_chunk[g + 1] {
                continue;
            }
            let o = dpg * g;
            let sx = x[o] - self.base[o];
            let sy = x[o + 1] - self.base[o + 1];
            let sz = P::dz(x, self.base, o);
            let exited;
            (pen, exited) = self.group_penalty(g, [sx, sy, sz], c, pen, bound);
            if exited {
                return self.w * pen;
            }
        }
        self.w * pen
    }

    /// Adds subgroup g's terms at δ = Δc_g − base_g (`s`) to the running sum `pen` (in term
    /// order). Returns the new sum and whether it stopped early because `c + W·pen ≥ bound`.
    #[inline(always)]
    fn group_penalty(
        &self,
        g: usize,
        s: [f64; 3],
        c: f64,
        mut pen: f64,
        bound: f64,
    ) -> (f64, bool) {
        let dmin = self.dmin;
        let far2 = dmin * dmin * (1.0 + 1e-9);
        let t = self.terms;
        let [sx, sy, sz] = s;
        let (c_first, c_end) = (t.group_chunk[g], t.group_chunk[g + 1]);
        for ci in c_first..c_end {
            let (lo, hi) = (&t.chunk_lo[ci], &t.chunk_hi[ci]);
            // δ outside the block's box: every term of the block is 0.
            if sx < lo[0] || sx > hi[0] || sy < lo[1] || sy > hi[1] || sz < lo[2] || sz > hi[2] {
                continue;
            }
            // The block's squared distances, branch-free over its CHUNK lanes (same
            // operations per term as the reference; padding lanes are far).
            let lanes = ci * CHUNK..(ci + 1) * CHUNK;
            let (lx, ly) = (&t.lane_d0x[lanes.clone()], &t.lane_d0y[lanes.clone()]);
            let (lz, lr) = (&t.lane_d0z[lanes.clone()], &t.lane_r[lanes]);
            let mut n2 = [0.0; CHUNK];
            let mut near = false;
            for l in 0..CHUNK {
                let r = lr[l];
                let dx = lx[l] + r * sx;
                let dy = ly[l] + r * sy;
                let dz = lz[l] + r * sz;
                // Same evaluation order as nalgebra's Vector3::norm: (x² + y²) + z².
                n2[l] = dx * dx + dy * dy + dz * dz;
                near |= n2[l] <= far2;
            }
            if !near {
                // Every term of the block is 0 (‖·‖ > d_min for certain): the sum, and so the
                // early-exit test below, is unchanged.
                continue;
            }
            for &q in &n2 {
                // ‖·‖² above far2 ⇒ ‖·‖ > d_min: the term is 0 (NaN: no term either way).
                if q <= far2 {
                    let e = dmin - q.sqrt();
                    if e > 0.0 {
                        pen += e * e;
                    }
                }
            }
            if c + self.w * pen >= bound {
                return (pen, true);
            }
        }
        (pen, false)
    }

    /// The reference penalty (the code before subgroup blocking, kept to test against).
    #[inline]
    fn penalty_reference(&self, x: &[f64], delta: &mut [f64], c: f64, bound: f64) -> f64 {
        let dpg = P::DIM;
        for (d, (xi, bi)) in delta.iter_mut().zip(x.iter().zip(self.base)) {
            *d = xi - bi;
        }
        let dmin = self.dmin;
        // ‖·‖² above this ⇒ ‖·‖ > d_min for certain (margin ≫ rounding): the term is 0 and
        // the square root can be skipped without changing any bit of the sum.
        let far2 = dmin * dmin * (1.0 + 1e-9);
        let t = self.terms;
        let n = t.r.len();
        let mut pen = 0.0;
        let mut i = 0;
        while i < n {
            let end = (i + 16).min(n);
            for j in i..end {
                let o = dpg * t.g[j];
                let r = t.r[j];
                let sz = if P::DIM > 2 { delta[o + 2] } else { 0.0 };
                let dx = t.d0x[j] + r * delta[o];
                let dy = t.d0y[j] + r * delta[o + 1];
                let dz = t.d0z[j] + r * sz;
                // Same evaluation order as nalgebra's Vector3::norm: (x² + y²) + z².
                let n2 = dx * dx + dy * dy + dz * dz;
                if n2 > far2 {
                    continue;
                }
                let e = dmin - n2.sqrt();
                if e > 0.0 {
                    pen += e * e;
                }
            }
            i = end;
            if end < n && c + self.w * pen >= bound {
                return self.w * pen;
            }
        }
        self.w * pen
    }
}

/// Squared distance from the origin to the segment [a, b].
#[inline]
fn segment_dist2(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 0.0 {
        (-a.dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t).norm_squared()
}

#[cfg(test)]
#[path = "planner_margin_tests.rs"]
mod margin_tests;

#[cfg(test)]
#[path = "planner_model_tests.rs"]
mod model_tests;
