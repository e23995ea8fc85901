//! The structure-exploiting MPC backend (`mpc_solver = "fast"`): the same QP as
//! [`super::clarabel::DroneMpc`] (eq. 10–12), solved exactly without a general-purpose solver.
//!
//! # Structure
//! In the condensed form `J(U) = Uᵀ P U + 2 qᵀ U` (see [`super::problem`]) the Hessian only couples
//! equal axes: `P = H ⊗ I₃` for one `N × N` block `H` (Γ of one axis, `Q`, `R`), the same for x,
//! y and z, every drone, step and world. The limits of eq. 12 are per step: a disc on
//! `(u_x(l), u_y(l))` and an interval on `u_z(l)`. So the problem splits into two independent
//! groups, **xy** (two axes, disc of radius `max_acc`) and **z** (one axis, interval
//! `[−max_acc_z, max_acc_z]`), sharing `H`. Everything that depends only on
//! `(N, Ts, Q, R, limits)` — `H`, its Cholesky factor, the coefficients of the linear term —
//! lives in one [`FastMpcModel`] shared by all drones through an `Arc`; a [`FastMpc`] holds
//! only its linear term, warm-start multipliers and scratch.
//!
//! # Algorithm (exact)
//! 1. **Unconstrained optimum** `U_a = −H⁻¹ q_a` per axis with the cached factor (`3 · N²`
//!    flops). If it satisfies a group's limits it *is* that group's solution (the groups are
//!    decoupled): on the paper scenario ≈ 80 % of solves end here.
//! 2. Otherwise, per violating group, a **projected Newton method on the dual** (Bertsekas 1982).
//!    Writing each step's limit as the equivalent convex constraint `Σ_a u_a(l)² ≤ c²`
//!    (`c = max_acc` for xy, `max_acc_z` for z), the Lagrangian's minimiser for multipliers
//!    `μ ≥ 0` is `U_a(μ) = −(H + diag μ)⁻¹ q_a` and the (negated) dual
//!    `f(μ) = Σ_a q_aᵀ (H + diag μ)⁻¹ q_a + c² Σ_l μ_l` is smooth and convex with
//!    `∇f_l = c² − Σ_a U_a(l)²` and `∇²f = 2 (H + diag μ)⁻¹ ∘ Σ_a U_a U_aᵀ` (Hadamard product).
//!    Minimising `f` over `μ ≥ 0` (Slater holds: `U = 0` is strictly feasible, so there is no
//!    duality gap) gives the primal optimum `U(μ*)`. Each iteration fixes the ε-active bounds,
//!    takes a Newton step on the free multipliers and an Armijo search along the projected arc.
//!    Convergence is quadratic; it stops when the natural residual
//!    `max_l |μ_l − max(μ_l − ∇f_l, 0)|` is below `1e-11 · c²`, i.e. every limit holds, and
//!    every multiplier is complementary, to ≈ 1e-11 relative. The final `U` is then scaled
//!    into the limits step by step (a change of at most that size), so the limits hold to
//!    machine precision.
//! 3. **Warm start**: the multipliers of the previous solve, shifted by one step (the MPC
//!    recedes by one step per call), start the Newton method. Measured on the paper
//!    scenario's recorded problems: ≈ 5–6 Newton iterations per constrained solve (both
//!    groups together), at most 31 on 2 000 random saturating problems whose warm starts come
//!    from unrelated problems. [`FastMpc::reset_warm_start`] forgets them (the expert calls
//!    it at each new episode, so an episode does not depend on the one before).
//! 4. An iteration cap ([`FAST_MAX_ITERATIONS`] Newton iterations per group) or any numerical
//!    failure maps to [`MpcStatus::Failed`] and `u0 = 0`, exactly like a Clarabel failure
//!    (SPEC §4.1), counted by the expert as an MPC fallback.
//!
//! Compared with ADMM (the other candidate): a first-order method needs tens of iterations
//! and a polishing step to reach 1e-6 relative objective accuracy; the dual Newton method
//! reaches machine-precision KKT residuals in a handful of `N × N` factorizations.
//!
//! # Allocation
//! [`FastMpcModel::new`] and [`FastMpc::new`] allocate; [`FastMpc::solve`] allocates nothing.

use std::sync::Arc;

use super::problem::{MpcError, MpcParams, MpcSolution, MpcSolver, MpcStatus};

/// Newton iterations per group (xy, z) before the solve counts as failed. The recorded
/// closed-loop problems need ≤ 21 (both groups), random saturating ones ≤ 31
/// (`tests/mpc_equivalence.rs`).
pub const FAST_MAX_ITERATIONS: u32 = 50;

/// Stopping tolerance on the natural KKT residual, relative to `c²` (see the module docs).
const KKT_TOL: f64 = 1e-11;

/// Everything of the QP that depends only on the configuration, shared by all drones.
#[derive(Debug)]
pub struct FastMpcModel {
    params: MpcParams,
    n: usize,
    /// `H`, `N × N`, row-major (symmetric).
    h: Vec<f64>,
    /// Lower Cholesky factor of `H`, row-major.
    h_chol: Vec<f64>,
    /// Linear-term coefficients: `q_a[j] = Σ_l gp[j·N + l]·e_p(l)[a] + gv · Σ_{l ≥ j} e_v(l)[a]`
    /// with `e(l) = (Φ x0 − X_ref)(l + 1)` (0-based `l`), `gp[j·N + l] = (l − j)·Ts²·q_pos` for
    /// `l > j`, 0 otherwise, and `gv = Ts·q_vel`.
    gp: Vec<f64>,
    gv: f64,
}

/// In-place Cholesky of a symmetric positive-definite `n × n` row-major matrix (lower factor,
/// the strict upper triangle is left untouched). Returns false if a pivot is not positive.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !d.is_finite() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place (`l` lower factor from [`cholesky`], row-major `n × n`).
/// Both substitutions run along rows of `L` (dot products forward, axpys backward), so the
/// inner loops are contiguous.
fn chol_solve(l: &[f64], n: usize, x: &mut [f64]) {
    forward(l, n, x, 0);
    for i in (0..n).rev() {
        let row = &l[i * n..i * n + i];
        let xi = x[i] / l[i * n + i];
        x[i] = xi;
        for (xk, lik) in x[..i].iter_mut().zip(row) {
            *xk -= lik * xi;
        }
    }
}

/// Forward substitution `L y = x` in place, for an `x` whose entries before `start` are 0.
fn forward(l: &[f64], n: usize, x: &mut [f64], start: usize) {
    for i in start..n {
        let row = &l[i * n + start..i * n + i];
        let s: f64 = row.iter().zip(&x[start..i]).map(|(a, b)| a * b).sum();
        x[i] = (x[i] - s) / l[i * n + i];
    }
}

impl FastMpcModel {
    /// Validates `params` and builds the shared data (`H`, its factor, linear-term coefficients).
    pub fn new(params: &MpcParams) -> Result<Arc<Self>, MpcError> {
        params.validate()?;
        let n = params.horizon;
        let ts = params.ts;
        // Γ of one axis: position row of state step l (1-based) w.r.t. input j is
        // (l − 1 − j)·Ts² for j < l, velocity row Ts for j < l (see mpc::condensed).
        let mut h = vec![0.0; n * n];
        for j1 in 0..n {
            for j2 in 0..n {
                let mut v = 0.0;
                for l in 1..=n {
                    if j1 < l && j2 < l {
                        let p1 = (l - 1 - j1) as f64 * ts * ts;
                        let p2 = (l - 1 - j2) as f64 * ts * ts;
                        v += p1 * params.q_pos * p2 + ts * params.q_vel * ts;
                    }
                }
                if j1 == j2 {
                    v += params.r;
                }
                h[j1 * n + j2] = v;
            }
        }
        let mut h_chol = h.clone();
        if !cholesky(&mut h_chol, n) {
            return Err(MpcError::Solver(
                "the condensed Hessian is not positive definite".into(),
            ));
        }
        let mut gp = vec![0.0; n * n];
        for j in 0..n {
            for l in j + 1..n {
                gp[j * n + l] = (l - j) as f64 * ts * ts * params.q_pos;
            }
        }
        Ok(Arc::new(Self {
            params: params.clone(),
            n,
            h,
            h_chol,
            gp,
            gv: ts * params.q_vel,
        }))
    }

    /// The parameters of the model.
    pub fn params(&self) -> &MpcParams {
        &self.params
    }

    /// `H` (`N × N`, row-major): `P = H ⊗ I₃` in the interleaved layout of [`super::problem`].
    pub fn hessian_block(&self) -> &[f64] {
        &self.h
    }
}

/// Scratch of the dual Newton method (sizes fixed by `N`).
#[derive(Clone, Debug)]
struct Work {
    /// Cholesky factor of `H + diag μ` at the current iterate / at the trial point.
    l: Vec<f64>,
    l_trial: Vec<f64>,
    /// `U` of the group (axis-major, `d × N`) at the current iterate / the trial point.
    u: Vec<f64>,
    u_trial: Vec<f64>,
    mu_trial: Vec<f64>,
    grad: Vec<f64>,
    dir: Vec<f64>,
    /// Free set, the ε-active mask, and the reduced Newton system on the free set.
    free: Vec<usize>,
    active: Vec<bool>,
    hess: Vec<f64>,
    /// Columns `L⁻¹ e_b` for the free indices (`nf × N`).
    linv: Vec<f64>,
    rhs: Vec<f64>,
}

impl Work {
    fn new(n: usize) -> Self {
        Self {
            l: vec![0.0; n * n],
            l_trial: vec![0.0; n * n],
            u: vec![0.0; 2 * n],
            u_trial: vec![0.0; 2 * n],
            mu_trial: vec![0.0; n],
            grad: vec![0.0; n],
            dir: vec![0.0; n],
            free: Vec::with_capacity(n),
            active: vec![false; n],
            hess: vec![0.0; n * n],
            linv: vec![0.0; n * n],
            rhs: vec![0.0; n],
        }
    }
}

/// One drone's fast MPC: the shared model plus per-drone buffers.
#[derive(Clone, Debug)]
pub struct FastMpc {
    model: Arc<FastMpcModel>,
    /// Linear term, axis-major: `q[a·N + j]`.
    q: Vec<f64>,
    /// Solution, axis-major: `u[a·N + j]`.
    u: Vec<f64>,
    /// Multipliers of the last solve (xy group, z group), per step.
    mu_xy: Vec<f64>,
    mu_z: Vec<f64>,
    work: Work,
    force_failure: bool,
    last_unconstrained: bool,
    max_iterations: u32,
}

impl FastMpc {
    /// A controller on the shared `model`.
    pub fn new(model: Arc<FastMpcModel>) -> Self {
        let n = model.n;
        Self {
            q: vec![0.0; 3 * n],
            u: vec![0.0; 3 * n],
            mu_xy: vec![0.0; n],
            mu_z: vec![0.0; n],
            work: Work::new(n),
            force_failure: false,
            last_unconstrained: false,
            max_iterations: FAST_MAX_ITERATIONS,
            model,
        }
    }

    /// The shared model.
    pub fn model(&self) -> &Arc<FastMpcModel> {
        &self.model
    }

    /// Whether the last solve ended with the unconstrained optimum (no Newton iteration).
    pub fn last_was_unconstrained(&self) -> bool {
        self.last_unconstrained
    }

    /// Forgets the warm-start multipliers.
    pub fn reset_warm_start(&mut self) {
        self.mu_xy.fill(0.0);
        self.mu_z.fill(0.0);
    }

    /// Makes every following solve return `Failed` (for tests of the fallback) when `on`.
    #[doc(hidden)]
    pub fn force_failure_for_test(&mut self, on: bool) {
        self.force_failure = on;
    }

    /// Changes the Newton iteration cap per group (tests of the cap → `Failed` mapping).
    #[doc(hidden)]
    pub fn set_max_iterations_for_test(&mut self, cap: u32) {
        self.max_iterations = cap;
    }

    /// Solves eq. 10–12 (same contract as [`super::clarabel::DroneMpc::solve`]). `iterations` is
    /// the number of dual Newton iterations over both groups: 0 means the unconstrained
    /// optimum was feasible.
    pub fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        match self.solve_inner(x0, x_ref) {
            Some(it) => MpcSolution {
                u0: [self.u[0], self.u[self.model.n], self.u[2 * self.model.n]],
                status: MpcStatus::Solved,
                iterations: it,
            },
            None => {
                self.u.fill(0.0);
                self.reset_warm_start();
                MpcSolution {
                    u0: [0.0; 3],
                    status: MpcStatus::Failed,
                    iterations: 0,
                }
            }
        }
    }

    /// Like [`FastMpc::solve`], also writing the whole sequence `U` (interleaved
    /// `[u_x, u_y, u_z]` per step, m/s², length `3N`) into `u_out`; zeros on failure.
    pub fn solve_full(
        &mut self,
        x0: &[f64; 6],
        x_ref: &[[f64; 6]],
        u_out: &mut [f64],
    ) -> MpcSolution {
        let n = self.model.n;
        if u_out.len() != 3 * n {
            u_out.fill(0.0);
            return MpcSolution {
                u0: [0.0; 3],
                status: MpcStatus::Failed,
                iterations: 0,
            };
        }
        let sol = self.solve(x0, x_ref);
        for j in 0..n {
            for a in 0..3 {
                u_out[3 * j + a] = self.u[a * n + j];
            }
        }
        sol
    }

    fn solve_inner(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> Option<u32> {
        let m = &*self.model;
        let n = m.n;
        self.last_unconstrained = false;
        if self.force_failure || x_ref.len() != n || !x0.iter().all(|v| v.is_finite()) {
            return None;
        }
        let ts = m.params.ts;
        // q_a[j] = Σ_{l > j} gp[j, l]·e_p(l) + gv·Σ_{l ≥ j} e_v(l) (0-based l, e(l) at step l+1).
        for a in 0..3 {
            let q = &mut self.q[a * n..(a + 1) * n];
            let mut ev_tail = 0.0;
            for j in (0..n).rev() {
                ev_tail += x0[3 + a] - x_ref[j][3 + a];
                let mut s = m.gv * ev_tail;
                let row = &m.gp[j * n..(j + 1) * n];
                for l in j + 1..n {
                    let t = (l + 1) as f64 * ts;
                    s += row[l] * (x0[a] + t * x0[3 + a] - x_ref[l][a]);
                }
                q[j] = s;
            }
        }
        if !self.q.iter().all(|v| v.is_finite()) {
            return None;
        }
        // (1) Unconstrained optimum per axis.
        for a in 0..3 {
            let u = &mut self.u[a * n..(a + 1) * n];
            for (uj, qj) in u.iter_mut().zip(&self.q[a * n..(a + 1) * n]) {
                *uj = -qj;
            }
            chol_solve(&m.h_chol, n, u);
        }
        let (c_xy, c_z) = (m.params.max_acc, m.params.max_acc_z);
        let xy_ok = (0..n).all(|j| self.u[j].hypot(self.u[n + j]) <= c_xy);
        let z_ok = (0..n).all(|j| self.u[2 * n + j].abs() <= c_z);
        let mut iters = 0;
        if xy_ok {
            self.mu_xy.fill(0.0);
        } else {
            shift_warm_start(&mut self.mu_xy);
            iters += dual_newton(
                m,
                self.max_iterations,
                &mut self.work,
                &self.q[..2 * n],
                2,
                c_xy,
                &mut self.mu_xy,
                &mut self.u[..2 * n],
            )?;
        }
        if z_ok {
            self.mu_z.fill(0.0);
        } else {
            shift_warm_start(&mut self.mu_z);
            iters += dual_newton(
                m,
                self.max_iterations,
                &mut self.work,
                &self.q[2 * n..],
                1,
                c_z,
                &mut self.mu_z,
                &mut self.u[2 * n..],
            )?;
        }
        self.last_unconstrained = iters == 0;
        self.u.iter().all(|v| v.is_finite()).then_some(iters)
    }
}

/// The previous solve's multipliers describe steps `1..N` of this solve's horizon.
fn shift_warm_start(mu: &mut [f64]) {
    let n = mu.len();
    mu.copy_within(1..n, 0);
}

/// `M = H + diag μ` factored into `l`, `U_a = −M⁻¹ q_a` into `u` (axis-major, `d` axes), and
/// `f(μ) = −Σ_a q_a·U_a + c² Σ μ`. `None` if the factorization fails.
fn eval_dual(
    m: &FastMpcModel,
    mu: &[f64],
    q: &[f64],
    d: usize,
    c2: f64,
    l: &mut [f64],
    u: &mut [f64],
) -> Option<f64> {
    let n = m.n;
    l.copy_from_slice(&m.h);
    for j in 0..n {
        l[j * n + j] += mu[j];
    }
    if !cholesky(l, n) {
        return None;
    }
    let mut f = c2 * mu.iter().sum::<f64>();
    for a in 0..d {
        let ua = &mut u[a * n..(a + 1) * n];
        let qa = &q[a * n..(a + 1) * n];
        for j in 0..n {
            ua[j] = -qa[j];
        }
        chol_solve(l, n, ua);
        for j in 0..n {
            f -= qa[j] * ua[j];
        }
    }
    f.is_finite().then_some(f)
}

/// Projected Newton on the dual of one group (see the module docs). On success writes the
/// primal solution into `u_out` (axis-major, `d × N`), leaves the multipliers in `mu` and
/// returns the number of Newton iterations (≥ 1).
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel takes one group's data (q, d, c) and its outputs (mu, u_out) explicitly, as the module docs' equations name them"
)]
#[allow(
    clippy::needless_range_loop,
    reason = "j runs through several per-step arrays at once (mu, grad, active, dir, mu_trial, U's columns)"
)]
fn dual_newton(
    m: &FastMpcModel,
    max_iterations: u32,
    w: &mut Work,
    q: &[f64],
    d: usize,
    c: f64,
    mu: &mut [f64],
    u_out: &mut [f64],
) -> Option<u32> {
    let n = m.n;
    let c2 = c * c;
    let tol = KKT_TOL * c2;
    for v in mu.iter_mut() {
        if !(*v >= 0.0 && v.is_finite()) {
            *v = 0.0;
        }
    }
    let mut f = eval_dual(m, mu, q, d, c2, &mut w.l, &mut w.u[..d * n])?;
    for it in 1..=max_iterations {
        // Gradient and natural residual.
        let mut res: f64 = 0.0;
        for j in 0..n {
            let mut s = 0.0;
            for a in 0..d {
                s += w.u[a * n + j] * w.u[a * n + j];
            }
            w.grad[j] = c2 - s;
            res = res.max((mu[j] - (mu[j] - w.grad[j]).max(0.0)).abs());
        }
        if res <= tol && it > 1 || res <= 0.1 * tol {
            // Converged (at least one Newton step taken unless already exact): scale into the
            // limits (by at most ≈ tol/c² relative) and hand out U.
            for j in 0..n {
                let mut s = 0.0;
                for a in 0..d {
                    s += w.u[a * n + j] * w.u[a * n + j];
                }
                let norm = s.sqrt();
                let k = if norm > c { c / norm } else { 1.0 };
                for a in 0..d {
                    u_out[a * n + j] = w.u[a * n + j] * k;
                }
            }
            return Some(it - 1);
        }
        // ε-active set: multipliers at (or near) zero whose gradient pushes them below zero.
        let eps = res.min(1e-3 * c2);
        w.free.clear();
        for j in 0..n {
            w.active[j] = mu[j] <= eps && w.grad[j] > 0.0;
            if !w.active[j] {
                w.free.push(j);
            }
        }
        // Reduced Hessian 2·(M⁻¹)_FF ∘ W_FF, W = Σ_a U_a U_aᵀ, with (M⁻¹)_ab = y_a·y_b for
        // y_b = L⁻¹ e_b (zero above b), one forward substitution per free index.
        let nf = w.free.len();
        for (bi, &jb) in w.free.iter().enumerate() {
            let y = &mut w.linv[bi * n..(bi + 1) * n];
            y.fill(0.0);
            y[jb] = 1.0;
            forward(&w.l, n, y, jb);
        }
        for bi in 0..nf {
            let jb = w.free[bi];
            for ai in 0..=bi {
                let ja = w.free[ai];
                let lo = ja.max(jb);
                let ya = &w.linv[ai * n + lo..(ai + 1) * n];
                let yb = &w.linv[bi * n + lo..(bi + 1) * n];
                let minv: f64 = ya.iter().zip(yb).map(|(a, b)| a * b).sum();
                let mut wab = 0.0;
                for a in 0..d {
                    wab += w.u[a * n + ja] * w.u[a * n + jb];
                }
                let v = 2.0 * minv * wab;
                w.hess[ai * nf + bi] = v;
                w.hess[bi * nf + ai] = v;
            }
        }
        // Regularise a little (W may be singular where U(l) = 0) and factor.
        let mut dmax: f64 = 0.0;
        for ai in 0..nf {
            dmax = dmax.max(w.hess[ai * nf + ai]);
        }
        let reg = 1e-13 * dmax + 1e-300;
        for ai in 0..nf {
            w.hess[ai * nf + ai] += reg;
        }
        let newton_ok = nf > 0 && cholesky(&mut w.hess[..nf * nf], nf);
        w.dir.fill(0.0);
        if newton_ok {
            for (ai, &ja) in w.free.iter().enumerate() {
                w.rhs[ai] = -w.grad[ja];
            }
            chol_solve(&w.hess[..nf * nf], nf, &mut w.rhs[..nf]);
            for (ai, &ja) in w.free.iter().enumerate() {
                w.dir[ja] = w.rhs[ai];
            }
        } else {
            // Scaled gradient step on the free set.
            for &j in &w.free {
                w.dir[j] = -w.grad[j] / dmax.max(1e-12);
            }
        }
        // Armijo search along the projected arc.
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..40 {
            let mut slope = 0.0;
            for j in 0..n {
                // Active multipliers move along −D·∇f with the diagonal scaling D = μ/∇f,
                // i.e. to (1 − α)·μ (Bertsekas' projected arc with a positive diagonal D).
                let t = if !w.active[j] {
                    (mu[j] + alpha * w.dir[j]).max(0.0)
                } else {
                    (1.0 - alpha) * mu[j]
                };
                w.mu_trial[j] = t;
                slope += w.grad[j] * (t - mu[j]);
            }
            let fe = eval_dual(
                m,
                &w.mu_trial,
                q,
                d,
                c2,
                &mut w.l_trial,
                &mut w.u_trial[..d * n],
            );
            if let Some(ft) = fe {
                let noise = 8.0 * f64::EPSILON * f.abs().max(c2);
                if ft <= f + 1e-4 * slope + noise {
                    f = ft;
                    mu.copy_from_slice(&w.mu_trial);
                    std::mem::swap(&mut w.l, &mut w.l_trial);
                    std::mem::swap(&mut w.u, &mut w.u_trial);
                    accepted = true;
                    break;
                }
            }
            alpha *= 0.5;
        }
        if !accepted {
            return None;
        }
    }
    None
}

impl MpcSolver for FastMpc {
    fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        FastMpc::solve(self, x0, x_ref)
    }
    fn solve_full(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]], u_out: &mut [f64]) -> MpcSolution {
        FastMpc::solve_full(self, x0, x_ref, u_out)
    }
    fn reset_warm_start(&mut self) {
        FastMpc::reset_warm_start(self)
    }
    fn force_failure_for_test(&mut self, on: bool) {
        FastMpc::force_failure_for_test(self, on)
    }
    fn last_was_unconstrained(&self) -> bool {
        FastMpc::last_was_unconstrained(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // A = [[4, 2], [2, 3]], b = [2, 1] → x = [0.5, 0]
        let mut a = vec![4.0, 2.0, 2.0, 3.0];
        assert!(cholesky(&mut a, 2));
        let mut x = vec![2.0, 1.0];
        chol_solve(&a, 2, &mut x);
        assert!((x[0] - 0.5).abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
        let mut not_pd = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut not_pd, 2));
    }

    fn saturating() -> ([f64; 6], Vec<[f64; 6]>) {
        let p = MpcParams::default();
        let x0 = [0.0, 0.0, 10.0, 15.0, 0.0, 0.0];
        let x_ref = (1..=p.horizon)
            .map(|l| {
                let t = l as f64 * p.ts;
                [15.0 * t, 40.0, 30.0, 15.0, 0.0, 0.0]
            })
            .collect();
        (x0, x_ref)
    }

    #[test]
    fn saturating_step_hits_both_limits_exactly() {
        let p = MpcParams::default();
        let mut mpc = FastMpc::new(FastMpcModel::new(&p).unwrap());
        let (x0, x_ref) = saturating();
        let sol = mpc.solve(&x0, &x_ref);
        assert_eq!(sol.status, MpcStatus::Solved);
        assert!(sol.iterations > 0 && !mpc.last_was_unconstrained());
        let [ux, uy, uz] = sol.u0;
        assert!((ux.hypot(uy) - p.max_acc).abs() < 1e-12, "{:?}", sol.u0);
        assert!((uz - p.max_acc_z).abs() < 1e-12, "{:?}", sol.u0);
        assert!(ux.abs() < 1e-6 && uy > 0.0, "{:?}", sol.u0);
    }

    #[test]
    fn warm_start_changes_iterations_not_the_solution() {
        let p = MpcParams::default();
        let model = FastMpcModel::new(&p).unwrap();
        let (x0, x_ref) = saturating();
        let mut cold = FastMpc::new(model.clone());
        let mut warm = FastMpc::new(model);
        let (mut uc, mut uw) = (vec![0.0; 3 * p.horizon], vec![0.0; 3 * p.horizon]);
        // Warm: solve a neighbouring problem first, so the multipliers carry over.
        let mut near = x_ref.clone();
        for x in &mut near {
            x[1] -= 0.5;
        }
        warm.solve(&x0, &near);
        let a = cold.solve_full(&x0, &x_ref, &mut uc);
        let b = warm.solve_full(&x0, &x_ref, &mut uw);
        assert_eq!((a.status, b.status), (MpcStatus::Solved, MpcStatus::Solved));
        let d = uc
            .iter()
            .zip(&uw)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9, "cold vs warm differ by {d}");
        // After a reset the warm solver is a cold one again, bit for bit.
        warm.reset_warm_start();
        let c = warm.solve_full(&x0, &x_ref, &mut uw);
        assert_eq!(a, c);
        assert_eq!(uc, uw);
    }

    #[test]
    fn iteration_cap_forced_failure_and_bad_input_give_zero() {
        let p = MpcParams::default();
        let mut mpc = FastMpc::new(FastMpcModel::new(&p).unwrap());
        let (x0, x_ref) = saturating();
        let mut u = vec![1.0; 3 * p.horizon];
        mpc.set_max_iterations_for_test(1);
        let s = mpc.solve_full(&x0, &x_ref, &mut u);
        assert_eq!(s.status, MpcStatus::Failed);
        assert_eq!(s.u0, [0.0; 3]);
        assert!(u.iter().all(|&v| v == 0.0));
        mpc.set_max_iterations_for_test(FAST_MAX_ITERATIONS);
        assert_eq!(mpc.solve(&x0, &x_ref).status, MpcStatus::Solved);
        mpc.force_failure_for_test(true);
        assert_eq!(mpc.solve(&x0, &x_ref).status, MpcStatus::Failed);
        mpc.force_failure_for_test(false);
        assert_eq!(
            mpc.solve(&x0, &x_ref[..p.horizon - 1]).status,
            MpcStatus::Failed
        );
        let mut nan = x_ref.clone();
        nan[2][3] = f64::NAN;
        assert_eq!(mpc.solve(&x0, &nan).status, MpcStatus::Failed);
        let mut inf = x0;
        inf[4] = f64::INFINITY;
        assert_eq!(mpc.solve(&inf, &x_ref).status, MpcStatus::Failed);
        assert_eq!(
            mpc.solve_full(&x0, &x_ref, &mut [0.0; 4]).status,
            MpcStatus::Failed
        );
        assert_eq!(mpc.solve(&x0, &x_ref).status, MpcStatus::Solved);
    }

    #[test]
    fn hessian_block_matches_impulse_responses() {
        // H against one axis of eq. 11 simulated directly.
        let p = MpcParams {
            horizon: 7,
            ts: 0.13,
            q_pos: 3.0,
            q_vel: 0.7,
            r: 0.2,
            ..MpcParams::default()
        };
        let model = FastMpcModel::new(&p).unwrap();
        let h = model.hessian_block();
        let mut sim_h = vec![0.0; 49];
        // Impulse responses of eq. 11 on one axis: p(l) after a unit input at step j.
        let resp = |j: usize| -> Vec<(f64, f64)> {
            let (mut pos, mut vel) = (0.0, 0.0);
            (0..p.horizon)
                .map(|l| {
                    pos += p.ts * vel;
                    vel += if l == j { p.ts } else { 0.0 };
                    (pos, vel)
                })
                .collect()
        };
        for a in 0..7 {
            for b in 0..7 {
                let (ra, rb) = (resp(a), resp(b));
                sim_h[a * 7 + b] = ra
                    .iter()
                    .zip(&rb)
                    .map(|(x, y)| p.q_pos * x.0 * y.0 + p.q_vel * x.1 * y.1)
                    .sum::<f64>()
                    + if a == b { p.r } else { 0.0 };
            }
        }
        let err = h
            .iter()
            .zip(&sim_h)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "{err}");
    }

    #[test]
    fn model_is_shared_not_copied() {
        let model = FastMpcModel::new(&MpcParams::default()).unwrap();
        let a = FastMpc::new(model.clone());
        let b = FastMpc::new(model.clone());
        assert!(Arc::ptr_eq(a.model(), b.model()));
        assert_eq!(Arc::strong_count(&model), 3);
    }
}
