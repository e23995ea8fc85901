//! The Clarabel backend (`mpc_solver = "clarabel"`): [`DroneMpc`], the general interior-point
//! solver on the condensed QP of [`super::problem`], kept unchanged as the reference.
//!
//! # Condensed QP in Clarabel
//! `P`, the constraint matrix, its right-hand side and the cones are constant: they are built once
//! in [`DroneMpc::new`], together with one persistent Clarabel solver. Each [`DroneMpc::solve`]
//! only recomputes `q` (into a preallocated buffer) and hands it to Clarabel's data-updating API
//! (`DefaultSolver::update_q`). Clarabel minimises `½ Uᵀ P' U + q'ᵀ U`; we pass `P' = P`,
//! `q' = q`, which has the same minimiser as `J` (the factor 2 scales the whole objective).
//!
//! Cones (Clarabel's convention `s = b − A U ∈ K`):
//! * per step `l`: `SecondOrderConeT(3)` on `(max_acc, u_x(l), u_y(l))`, i.e. the xy limit of
//!   eq. 12 as a genuine second-order cone;
//! * one `NonnegativeConeT(2N)` holding `max_acc_z − u_z(l) ≥ 0` and `max_acc_z + u_z(l) ≥ 0` for
//!   every step. This is exactly the Cartesian product of the N per-step boxes (`R²₊` per step);
//!   one cone of dimension `2N` is the same set and saves Clarabel per-cone overhead.
//!
//! # Solver settings and speed
//! See [`default_clarabel_settings`]. Data updates require `presolve_enable = false` and
//! `input_sparse_dropzeros = false` (checked with `is_data_update_allowed()` after setup; if an
//! update were ever refused, the controller falls back to rebuilding the solver on every call,
//! which is correct but slower). Chordal decomposition only exists with Clarabel's `sdp`
//! feature and only acts on PSD cones, which this problem has none of, so it is not touched.
//! Clarabel 0.11 has no warm start: every solve starts from its default initial point, so a
//! solve depends only on `(x0, x_ref)`, not on earlier calls. Clarabel's equilibration
//! (including its overall cost scaling, computed from `q = 0` at setup) is fixed at
//! construction and re-applied to each new `q` by `update_q`. Measured timings are in the
//! [`DroneMpc`] docs.
//!
//! # Failure handling (SPEC §4.1)
//! Only Clarabel's `SolverStatus::Solved` counts as [`MpcStatus::Solved`]. Everything else,
//! including `AlmostSolved` (reduced-accuracy convergence), `MaxIterations`, `MaxTime`,
//! `NumericalError`, `InsufficientProgress` and the infeasibility certificates, is
//! [`MpcStatus::Failed`] and the returned input is `u0 = [0, 0, 0]`, as SPEC §4.1 (following the
//! paper) prescribes: "if the solver reports anything but solved, apply u = 0". The problem is
//! always feasible (`U = 0` is feasible) and strictly convex (`r > 0`), so `Failed` is rare: 0
//! in 100 000 random solves with the default settings (see [`default_clarabel_settings`] for
//! why the tolerances are 1e-7). The raw Clarabel status of the last call is available from
//! [`DroneMpc::last_solver_status`] for diagnostics.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::problem::{MpcError, MpcParams, MpcSolution, MpcSolver, MpcStatus};

/// Clarabel settings used by [`DroneMpc::new`].
///
/// * `verbose = false`;
/// * `presolve_enable = false`, `input_sparse_dropzeros = false`: required for `update_q`;
/// * `direct_solve_method = "qdldl"`: fixed (rather than `"auto"`) so results do not change if
///   another crate enables Clarabel's `faer-sparse` feature;
/// * `tol_gap_abs = tol_gap_rel = tol_feas = 1e-7` (Clarabel's defaults are `1e-8`). Measured
///   over 100 000 random solves (`N = 10`): with `1e-7` no solve ended other than `Solved`;
///   with `1e-8` about 1 in 10 000 ended `AlmostSolved` (stalled at the tight tolerance), which
///   would trigger the `u = 0` fallback. Accuracy of `u0` at `1e-7` against a `1e-10`
///   reference: median 1e-5, p99 6e-4, max 1.4e-2 m/s² (`1e-8`: 3e-6 / 1.5e-4 / 2.7e-3);
///   costs agree with an independent projected-gradient solution to ≤ ~3e-8 relative.
/// * `iterative_refinement_enable = false`: ≈ 1.5× faster (see [`DroneMpc`]) with the same
///   iteration counts and no measurable loss of accuracy (the IPM's termination tests use the
///   exact residuals).
///
/// Everything else is Clarabel's default (`max_iter = 200`, equilibration on).
pub fn default_clarabel_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        presolve_enable: false,
        input_sparse_dropzeros: false,
        direct_solve_method: "qdldl".to_string(),
        iterative_refinement_enable: false,
        tol_gap_abs: 1e-7,
        tol_gap_rel: 1e-7,
        tol_feas: 1e-7,
        ..DefaultSettings::default()
    }
}

/// One drone's MPC: the constant condensed QP of eq. 10–12 plus a persistent Clarabel solver.
///
/// Build it once per drone with [`DroneMpc::new`] and call [`DroneMpc::solve`] every control
/// step. `solve` allocates nothing itself (the linear term and the free-response error live in
/// buffers owned by the struct); Clarabel's own iteration does its internal work in place.
///
/// # Timing
/// Release build on the 2-core development VM (another build running in parallel), 2000
/// random solves per variant, interleaved over the same instances (drone near its slot at
/// cruise, reference shifted by 0.3–30 m, a quarter of them saturating);
/// `examples/mpc_timing.rs` of the expert lab. Median / p95 µs per solve, mean IPM iterations:
///
/// | variant (tol 1e-7 unless noted)                     | N = 10       | N = 15       | iters (N=10) |
/// |-----------------------------------------------------|--------------|--------------|--------------|
/// | **persistent solver + `update_q`, IR off (default)** | **87 / 109** | **159 / 201** | 7.4 |
/// | persistent solver + `update_q`, IR on               | 133 / 168    | 237 / 299    | 7.4 |
/// | new solver every call, IR off                       | 131 / 156    | 245 / 291    | 8.2 |
/// | new solver every call, IR on                        | 182 / 220    | 341 / 395    | 8.2 |
/// | persistent solver + `update_q`, IR off, tol 1e-8    | 98 / 121     | 173 / 222    | 8.1 |
///
/// ("IR" = Clarabel's iterative refinement.) Rebuilding also needs one more iteration on
/// average because its cost scaling is recomputed from each `q`.
pub struct DroneMpc {
    params: MpcParams,
    /// `3N`: number of decision variables.
    n_u: usize,
    solver: DefaultSolver<f64>,
    settings: DefaultSettings<f64>,
    /// Upper triangle of `P` (CSC), kept for rebuilds.
    p_triu: CscMatrix<f64>,
    /// Constraint matrix `A` of `s = b − A U ∈ K` (CSC), kept for rebuilds.
    a_cons: CscMatrix<f64>,
    b_cons: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// `Γᵀ Q̄`, row-major `3N × 6N`.
    gq: Vec<f64>,
    /// Scratch: `Φ x0 − X_ref`, length `6N`.
    err: Vec<f64>,
    /// Scratch: linear term `q`, length `3N`.
    q: Vec<f64>,
    /// `true` if Clarabel refused data updates (or a benchmark asked for it): rebuild per call.
    rebuild_each_solve: bool,
    last_status: SolverStatus,
}

impl std::fmt::Debug for DroneMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DroneMpc")
            .field("params", &self.params)
            .field("rebuild_each_solve", &self.rebuild_each_solve)
            .field("last_status", &self.last_status)
            .finish_non_exhaustive()
    }
}

/// Condensed matrices of eq. 11: returns (`Γᵀ Q̄` row-major `3N × 6N`, `P` upper triangle CSC).
///
/// `Γ` block (state step `l = 1..N`, input step `j = 0..N−1`) is `A^{l−1−j} B =
/// [(l−1−j)·Ts²·I₃ ; Ts·I₃]` for `j < l` and 0 otherwise. `P` only couples equal axes.
fn condensed(params: &MpcParams) -> (Vec<f64>, CscMatrix<f64>) {
    let n = params.horizon;
    let ts = params.ts;
    let n_u = 3 * n;
    let n_x = 6 * n;
    // Γ entry for state row (l, s) and input column (j, a); l is 1-based.
    let gamma = |l: usize, s: usize, j: usize, a: usize| -> f64 {
        if j >= l || s % 3 != a {
            0.0
        } else if s < 3 {
            (l - 1 - j) as f64 * ts * ts
        } else {
            ts
        }
    };
    let qdiag = |s: usize| if s < 3 { params.q_pos } else { params.q_vel };

    let mut gq = vec![0.0; n_u * n_x];
    for j in 0..n {
        for a in 0..3 {
            let c = 3 * j + a;
            for l in 1..=n {
                for s in 0..6 {
                    let r = 6 * (l - 1) + s;
                    gq[c * n_x + r] = gamma(l, s, j, a) * qdiag(s);
                }
            }
        }
    }

    // Upper triangle of P, column by column; only equal-axis entries are non-zero.
    let mut colptr = Vec::with_capacity(n_u + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j2 in 0..n {
        for a in 0..3 {
            let c2 = 3 * j2 + a;
            for j1 in 0..=j2 {
                let c1 = 3 * j1 + a;
                let mut v = 0.0;
                for l in 1..=n {
                    for s in [a, a + 3] {
                        v += gamma(l, s, j1, a) * qdiag(s) * gamma(l, s, j2, a);
                    }
                }
                if c1 == c2 {
                    v += params.r;
                }
                rowval.push(c1);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
    }
    (gq, CscMatrix::new(n_u, n_u, colptr, rowval, nzval))
}

/// Constraints of eq. 12 in Clarabel form `s = b − A U ∈ K` (see the module docs).
fn constraints(params: &MpcParams) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
    let n = params.horizon;
    let m = 5 * n;
    let mut colptr = Vec::with_capacity(3 * n + 1);
    let mut rowval = Vec::with_capacity(4 * n);
    let mut nzval = Vec::with_capacity(4 * n);
    colptr.push(0);
    for l in 0..n {
        // u_x(l): SOC row 3l+1 (s = 0 − (−u_x))
        rowval.push(3 * l + 1);
        nzval.push(-1.0);
        colptr.push(rowval.len());
        // u_y(l): SOC row 3l+2
        rowval.push(3 * l + 2);
        nzval.push(-1.0);
        colptr.push(rowval.len());
        // u_z(l): box rows  max_z − u_z ≥ 0  and  max_z + u_z ≥ 0
        rowval.push(3 * n + 2 * l);
        nzval.push(1.0);
        rowval.push(3 * n + 2 * l + 1);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, 3 * n, colptr, rowval, nzval);
    let mut b = vec![0.0; m];
    for l in 0..n {
        b[3 * l] = params.max_acc; // SOC head t = max_acc (row 3l has no A entries)
        b[3 * n + 2 * l] = params.max_acc_z;
        b[3 * n + 2 * l + 1] = params.max_acc_z;
    }
    let mut cones = Vec::with_capacity(n + 1);
    cones.extend((0..n).map(|_| SupportedConeT::SecondOrderConeT(3)));
    cones.push(SupportedConeT::NonnegativeConeT(2 * n));
    (a, b, cones)
}

impl DroneMpc {
    /// Validates `params`, builds the constant condensed QP (eq. 10–12) and the persistent
    /// Clarabel solver with [`default_clarabel_settings`].
    pub fn new(params: &MpcParams) -> Result<Self, MpcError> {
        Self::with_clarabel_settings(params, default_clarabel_settings())
    }

    /// Like [`DroneMpc::new`] with caller-chosen Clarabel settings (`verbose` is forced off).
    /// If the settings prevent data updates (e.g. presolve on), every solve rebuilds the solver.
    #[doc(hidden)]
    pub fn with_clarabel_settings(
        params: &MpcParams,
        mut settings: DefaultSettings<f64>,
    ) -> Result<Self, MpcError> {
        params.validate()?;
        settings.verbose = false;
        let n_u = 3 * params.horizon;
        let (gq, p_triu) = condensed(params);
        let (a_cons, b_cons, cones) = constraints(params);
        let q = vec![0.0; n_u];
        let solver = DefaultSolver::new(&p_triu, &q, &a_cons, &b_cons, &cones, settings.clone())
            .map_err(|e| MpcError::Solver(e.to_string()))?;
        let rebuild_each_solve = !solver.is_data_update_allowed();
        Ok(Self {
            params: params.clone(),
            n_u,
            solver,
            settings,
            p_triu,
            a_cons,
            b_cons,
            cones,
            gq,
            err: vec![0.0; 2 * n_u],
            q,
            rebuild_each_solve,
            last_status: SolverStatus::Unsolved,
        })
    }

    /// The parameters this controller was built with.
    pub fn params(&self) -> &MpcParams {
        &self.params
    }

    /// Clarabel's raw status of the last solve (`Unsolved` before the first one, or when the
    /// last call was rejected before reaching the solver).
    pub fn last_solver_status(&self) -> SolverStatus {
        self.last_status
    }

    /// Solves eq. 10–12 for current state `x0 = [p (m), v (m/s)]` and reference `x_ref`
    /// (world frame), and returns the first input `u(0)` (m/s²).
    ///
    /// `x_ref` is laid out `l = 1..N`, each `[p(3), v(3)]`: its length must be `N`
    /// (`params().horizon`). A wrong length or any non-finite number gives `Failed` without
    /// running the solver. On any solver status other than `Solved`, `u0 = [0, 0, 0]` and the
    /// status is `Failed` (SPEC §4.1).
    pub fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        let sol = self.solve_inner(x0, x_ref);
        if sol.status != MpcStatus::Solved {
            return sol;
        }
        let x = &self.solver.solution.x;
        MpcSolution {
            u0: [x[0], x[1], x[2]],
            ..sol
        }
    }

    /// Like [`DroneMpc::solve`], and also writes the whole optimal input sequence
    /// `U = (u(0), …, u(N−1))` (m/s², each `[u_x, u_y, u_z]`) into `u_out`, which must have
    /// length `3N`. On failure (or a wrong `u_out` length) `u_out` is filled with zeros.
    pub fn solve_full(
        &mut self,
        x0: &[f64; 6],
        x_ref: &[[f64; 6]],
        u_out: &mut [f64],
    ) -> MpcSolution {
        if u_out.len() != self.n_u {
            u_out.fill(0.0);
            self.last_status = SolverStatus::Unsolved;
            return MpcSolution::failed(0);
        }
        let sol = self.solve(x0, x_ref);
        if sol.status == MpcStatus::Solved {
            u_out.copy_from_slice(&self.solver.solution.x);
        } else {
            u_out.fill(0.0);
        }
        sol
    }

    /// Makes every following solve fail for real (Clarabel's `max_iter = 0`, so it stops with
    /// `MaxIterations`/`AlmostSolved` instead of `Solved`) when `on`, and restores the
    /// configured iteration limit when `!on`. For exercising the fallback path in tests.
    #[doc(hidden)]
    pub fn force_failure_for_test(&mut self, on: bool) -> Result<(), MpcError> {
        let mut s = self.settings.clone();
        if on {
            s.max_iter = 0;
        }
        self.solver
            .update_settings(s)
            .map_err(|e| MpcError::Solver(e.to_string()))
    }

    /// Benchmark switch: rebuild the Clarabel solver on every call instead of `update_q`.
    /// Turning it off has no effect if Clarabel refuses data updates for these settings.
    #[doc(hidden)]
    pub fn set_rebuild_each_solve(&mut self, on: bool) {
        self.rebuild_each_solve = on || !self.solver.is_data_update_allowed();
    }

    /// Computes `q`, updates Clarabel, solves. On `Solved` the solution is in
    /// `self.solver.solution.x`; the returned `u0` is a placeholder.
    fn solve_inner(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        let n = self.params.horizon;
        if x_ref.len() != n || !x0.iter().all(|v| v.is_finite()) {
            self.last_status = SolverStatus::Unsolved;
            return MpcSolution::failed(0);
        }
        // Free response Φ x0: p(l) = p0 + l·Ts·v0, v(l) = v0.
        let ts = self.params.ts;
        for (l, xr) in x_ref.iter().enumerate() {
            let t = (l + 1) as f64 * ts;
            let e = &mut self.err[6 * l..6 * l + 6];
            for a in 0..3 {
                e[a] = x0[a] + t * x0[3 + a] - xr[a];
                e[3 + a] = x0[3 + a] - xr[3 + a];
            }
        }
        // q = Γᵀ Q̄ (Φ x0 − X_ref)
        let n_x = 2 * self.n_u;
        let mut finite = true;
        for (c, qc) in self.q.iter_mut().enumerate() {
            let row = &self.gq[c * n_x..(c + 1) * n_x];
            *qc = row.iter().zip(&self.err).map(|(g, e)| g * e).sum();
            finite &= qc.is_finite();
        }
        if !finite {
            self.last_status = SolverStatus::Unsolved;
            return MpcSolution::failed(0);
        }

        if self.rebuild_each_solve {
            match DefaultSolver::new(
                &self.p_triu,
                &self.q,
                &self.a_cons,
                &self.b_cons,
                &self.cones,
                self.solver.settings().clone(),
            ) {
                Ok(s) => self.solver = s,
                Err(_) => {
                    self.last_status = SolverStatus::Unsolved;
                    return MpcSolution::failed(0);
                }
            }
        } else if self.solver.update_q(&self.q).is_err() {
            self.last_status = SolverStatus::Unsolved;
            return MpcSolution::failed(0);
        }

        self.solver.solve();
        let status = self.solver.solution.status;
        let iterations = self.solver.solution.iterations;
        self.last_status = status;
        let ok =
            status == SolverStatus::Solved && self.solver.solution.x.iter().all(|v| v.is_finite());
        if ok {
            MpcSolution {
                u0: [0.0; 3],
                status: MpcStatus::Solved,
                iterations,
            }
        } else {
            MpcSolution::failed(iterations)
        }
    }
}

impl MpcSolver for DroneMpc {
    fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        DroneMpc::solve(self, x0, x_ref)
    }
    fn solve_full(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]], u_out: &mut [f64]) -> MpcSolution {
        DroneMpc::solve_full(self, x0, x_ref, u_out)
    }
    fn reset_warm_start(&mut self) {}
    fn force_failure_for_test(&mut self, on: bool) {
        let _ = DroneMpc::force_failure_for_test(self, on);
    }
    fn last_was_unconstrained(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::super::problem::MAX_HORIZON;
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Simulates eq. 11 directly (independent of the condensed matrices).
    fn simulate(p: &MpcParams, x0: &[f64; 6], u: &[f64]) -> Vec<[f64; 6]> {
        let mut x = *x0;
        let mut out = Vec::with_capacity(p.horizon);
        for l in 0..p.horizon {
            let ul = &u[3 * l..3 * l + 3];
            let mut nx = x;
            for a in 0..3 {
                nx[a] = x[a] + p.ts * x[3 + a];
                nx[3 + a] = x[3 + a] + p.ts * ul[a];
            }
            x = nx;
            out.push(x);
        }
        out
    }

    /// Cost of eq. 10 by simulation.
    fn cost(p: &MpcParams, x0: &[f64; 6], x_ref: &[[f64; 6]], u: &[f64]) -> f64 {
        let xs = simulate(p, x0, u);
        let mut j = 0.0;
        for (x, xr) in xs.iter().zip(x_ref) {
            for s in 0..6 {
                let w = if s < 3 { p.q_pos } else { p.q_vel };
                j += w * (x[s] - xr[s]).powi(2);
            }
        }
        j + p.r * u.iter().map(|v| v * v).sum::<f64>()
    }

    /// Independent condensed QP (H, g) with J(U) = UᵀHU + 2gᵀU + c, built from impulse
    /// responses of the simulator rather than from the closed-form Γ.
    fn independent_qp(
        p: &MpcParams,
        x0: &[f64; 6],
        x_ref: &[[f64; 6]],
    ) -> (DMatrix<f64>, DVector<f64>) {
        let n_u = 3 * p.horizon;
        let n_x = 6 * p.horizon;
        let flat = |xs: &[[f64; 6]]| DVector::from_iterator(n_x, xs.iter().flatten().copied());
        let zero = [0.0; 6];
        let mut gamma = DMatrix::zeros(n_x, n_u);
        for c in 0..n_u {
            let mut u = vec![0.0; n_u];
            u[c] = 1.0;
            gamma.set_column(c, &flat(&simulate(p, &zero, &u)));
        }
        let free = flat(&simulate(p, x0, &vec![0.0; n_u]));
        let e = free - flat(x_ref);
        let qbar = DMatrix::from_diagonal(&DVector::from_iterator(
            n_x,
            (0..n_x).map(|r| if r % 6 < 3 { p.q_pos } else { p.q_vel }),
        ));
        let h = gamma.transpose() * &qbar * &gamma + DMatrix::identity(n_u, n_u) * p.r;
        let g = gamma.transpose() * &qbar * e;
        (h, g)
    }

    fn cruise_ref(p: &MpcParams, x0: &[f64; 6]) -> Vec<[f64; 6]> {
        // Roll x0 forward with zero input.
        simulate(p, x0, &vec![0.0; 3 * p.horizon])
    }

    fn random_instance(
        rng: &mut ChaCha8Rng,
        p: &MpcParams,
        scale: f64,
    ) -> ([f64; 6], Vec<[f64; 6]>) {
        let mut x0 = [0.0; 6];
        for (s, v) in x0.iter_mut().enumerate() {
            *v = if s < 3 {
                rng.random_range(-50.0..50.0)
            } else {
                rng.random_range(-20.0..20.0)
            };
        }
        let base = cruise_ref(p, &x0);
        let off: [f64; 6] = std::array::from_fn(|s| {
            scale
                * if s < 3 {
                    rng.random_range(-1.0..1.0)
                } else {
                    0.3 * rng.random_range(-1.0..1.0)
                }
        });
        let slope: [f64; 6] = std::array::from_fn(|_| scale * 0.2 * rng.random_range(-1.0..1.0));
        let x_ref = base
            .iter()
            .enumerate()
            .map(|(l, x)| std::array::from_fn(|s| x[s] + off[s] + slope[s] * l as f64))
            .collect();
        (x0, x_ref)
    }

    fn check_limits(p: &MpcParams, u: &[f64]) -> (f64, f64) {
        // Returns the largest relative excess max(‖u_xy‖/max_acc − 1) and max(|u_z|/max_acc_z − 1)
        // over the steps (negative: strictly inside).
        let mut ex_xy = f64::NEG_INFINITY;
        let mut ex_z = f64::NEG_INFINITY;
        for ul in u.chunks(3) {
            ex_xy = ex_xy.max(ul[0].hypot(ul[1]) / p.max_acc - 1.0);
            ex_z = ex_z.max(ul[2].abs() / p.max_acc_z - 1.0);
        }
        (ex_xy, ex_z)
    }

    /// Accelerated projected gradient (FISTA with adaptive restart) on UᵀHU + 2gᵀU over the
    /// per-step disc × interval.
    fn projected_gradient(
        p: &MpcParams,
        h: &DMatrix<f64>,
        g: &DVector<f64>,
        iters: usize,
    ) -> Vec<f64> {
        let n = g.len();
        let hv: Vec<f64> = h.iter().copied().collect(); // column-major; H symmetric
        let lip = 2.0 * h.clone().symmetric_eigen().eigenvalues.max();
        let step = 1.0 / lip;
        let project = |u: &mut [f64]| {
            for ul in u.chunks_mut(3) {
                let nxy = ul[0].hypot(ul[1]);
                if nxy > p.max_acc {
                    ul[0] *= p.max_acc / nxy;
                    ul[1] *= p.max_acc / nxy;
                }
                ul[2] = ul[2].clamp(-p.max_acc_z, p.max_acc_z);
            }
        };
        let f = |u: &[f64]| -> f64 {
            let mut v = 0.0;
            for i in 0..n {
                let mut hu = 0.0;
                for k in 0..n {
                    hu += hv[k * n + i] * u[k];
                }
                v += u[i] * hu + 2.0 * g[i] * u[i];
            }
            v
        };
        let mut x = vec![0.0; n];
        let mut y = x.clone();
        let mut t = 1.0_f64;
        let mut fx = f(&x);
        let mut xn = vec![0.0; n];
        for _ in 0..iters {
            for i in 0..n {
                let mut hy = 0.0;
                for k in 0..n {
                    hy += hv[k * n + i] * y[k];
                }
                xn[i] = y[i] - step * 2.0 * (hy + g[i]);
            }
            project(&mut xn);
            let fxn = f(&xn);
            if fxn > fx {
                // restart momentum
                t = 1.0;
                y.copy_from_slice(&x);
                continue;
            }
            let tn = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
            for i in 0..n {
                y[i] = xn[i] + (t - 1.0) / tn * (xn[i] - x[i]);
            }
            x.copy_from_slice(&xn);
            fx = fxn;
            t = tn;
        }
        x
    }

    #[test]
    fn reachable_reference_gives_zero_input() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let x0 = [20.0, 3.0, 10.0, 15.0, 0.0, 0.0];
        let x_ref = cruise_ref(&p, &x0);
        let sol = mpc.solve(&x0, &x_ref);
        assert_eq!(sol.status, MpcStatus::Solved);
        let n = sol.u0.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(n < 1e-5, "u0 = {:?}", sol.u0);
        assert!(sol.iterations > 0);
    }

    #[test]
    fn large_step_saturates_both_limits() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let x0 = [0.0, 0.0, 10.0, 15.0, 0.0, 0.0];
        let mut x_ref = cruise_ref(&p, &x0);
        for x in &mut x_ref {
            x[1] += 50.0;
            x[2] += 50.0;
        }
        let sol = mpc.solve(&x0, &x_ref);
        assert_eq!(sol.status, MpcStatus::Solved);
        let [ux, uy, uz] = sol.u0;
        assert!((ux.hypot(uy) - p.max_acc).abs() < 1e-5, "u0 = {:?}", sol.u0);
        assert!((uz - p.max_acc_z).abs() < 1e-5, "u0 = {:?}", sol.u0);
        // Direction: straight to the side (+y), no forward component.
        assert!(ux.abs() < 1e-4 && uy > 0.0, "u0 = {:?}", sol.u0);
    }

    #[test]
    fn random_instances_respect_limits() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut u = vec![0.0; 3 * p.horizon];
        let mut saturated = 0;
        for i in 0..200 {
            let scale = [0.5, 5.0, 40.0][i % 3];
            let (x0, x_ref) = random_instance(&mut rng, &p, scale);
            let sol = mpc.solve_full(&x0, &x_ref, &mut u);
            assert_eq!(sol.status, MpcStatus::Solved, "instance {i}");
            assert_eq!(sol.u0, [u[0], u[1], u[2]]);
            let (ex_xy, ex_z) = check_limits(&p, &u);
            assert!(
                ex_xy <= 1e-6 && ex_z <= 1e-6,
                "instance {i}: {ex_xy} {ex_z}"
            );
            if ex_xy > -1e-4 || ex_z > -1e-4 {
                saturated += 1;
            }
        }
        // The test must actually exercise active constraints.
        assert!(saturated > 50, "only {saturated} instances hit a limit");
    }

    #[test]
    fn unconstrained_instances_match_lq_closed_form() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut u = vec![0.0; 3 * p.horizon];
        for i in 0..30 {
            let (x0, x_ref) = random_instance(&mut rng, &p, 0.1);
            let (h, g) = independent_qp(&p, &x0, &x_ref);
            let chol = h.clone().cholesky().expect("H is positive definite");
            let u_star = -chol.solve(&g);
            let (ex_xy, ex_z) = check_limits(&p, u_star.as_slice());
            assert!(
                ex_xy < -0.05 && ex_z < -0.05,
                "instance {i} not interior: {ex_xy} {ex_z} {:?} {:?}",
                &u_star.as_slice()[..6],
                x_ref[0]
            );
            let sol = mpc.solve_full(&x0, &x_ref, &mut u);
            assert_eq!(sol.status, MpcStatus::Solved);
            let err = u
                .iter()
                .zip(u_star.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-5, "instance {i}: max |U − U*| = {err}");
        }
    }

    #[test]
    fn condensed_matrices_match_simulation() {
        let p = MpcParams {
            horizon: 7,
            ts: 0.13,
            q_pos: 3.0,
            q_vel: 0.7,
            r: 0.2,
            ..MpcParams::default()
        };
        let mpc = DroneMpc::new(&p).unwrap();
        let (h, _) = independent_qp(&p, &[0.0; 6], &vec![[0.0; 6]; p.horizon]);
        let n_u = 3 * p.horizon;
        let pm = &mpc.p_triu;
        let mut dense = DMatrix::<f64>::zeros(n_u, n_u);
        for c in 0..n_u {
            for k in pm.colptr[c]..pm.colptr[c + 1] {
                dense[(pm.rowval[k], c)] = pm.nzval[k];
                dense[(c, pm.rowval[k])] = pm.nzval[k];
            }
        }
        assert!((dense - h).amax() < 1e-12);
    }

    #[test]
    fn active_limits_match_projected_gradient() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut u = vec![0.0; 3 * p.horizon];
        let mut active = 0;
        for i in 0..12 {
            let (x0, x_ref) = random_instance(&mut rng, &p, if i % 2 == 0 { 8.0 } else { 30.0 });
            let sol = mpc.solve_full(&x0, &x_ref, &mut u);
            assert_eq!(sol.status, MpcStatus::Solved);
            let (h, g) = independent_qp(&p, &x0, &x_ref);
            let u_pg = projected_gradient(&p, &h, &g, 20_000);
            let (ex_xy, ex_z) = check_limits(&p, &u);
            if ex_xy > -1e-4 || ex_z > -1e-4 {
                active += 1;
            }
            let j_cl = cost(&p, &x0, &x_ref, &u);
            let j_pg = cost(&p, &x0, &x_ref, &u_pg);
            let tol = 1e-6 * j_pg.abs().max(1.0);
            assert!(
                j_cl <= j_pg + tol,
                "instance {i}: Clarabel {j_cl} > PG {j_pg}"
            );
            assert!(
                (j_cl - j_pg).abs() <= tol,
                "instance {i}: Clarabel {j_cl} vs PG {j_pg}"
            );
            let du = u
                .iter()
                .zip(&u_pg)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            // With tol 1e-7 the IPM stops slightly inside active cones; the cost agrees to
            // ≤ ~3e-8 relative while single inputs may differ by up to ~1e-2 m/s² (observed).
            assert!(du < 5e-2, "instance {i}: max |U_cl − U_pg| = {du}");
        }
        assert!(active >= 10, "only {active} instances had an active limit");
    }

    #[test]
    fn forced_failure_falls_back_to_zero() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let x0 = [0.0, 0.0, 10.0, 15.0, 0.0, 0.0];
        let mut x_ref = cruise_ref(&p, &x0);
        for x in &mut x_ref {
            x[1] += 5.0;
        }
        let good = mpc.solve(&x0, &x_ref);
        assert_eq!(good.status, MpcStatus::Solved);
        assert!(good.u0[1] > 0.1);

        mpc.force_failure_for_test(true).unwrap();
        let bad = mpc.solve(&x0, &x_ref);
        assert_eq!(bad.status, MpcStatus::Failed);
        assert_eq!(bad.u0, [0.0; 3]);
        assert_ne!(mpc.last_solver_status(), SolverStatus::Solved);
        let mut u = vec![1.0; 3 * p.horizon];
        let bad_full = mpc.solve_full(&x0, &x_ref, &mut u);
        assert_eq!(bad_full.status, MpcStatus::Failed);
        assert!(u.iter().all(|&v| v == 0.0));

        mpc.force_failure_for_test(false).unwrap();
        let again = mpc.solve(&x0, &x_ref);
        assert_eq!(
            again, good,
            "the persistent solver must recover bit-identically"
        );
    }

    #[test]
    fn malformed_input_fails_without_panicking() {
        let p = MpcParams::default();
        let mut mpc = DroneMpc::new(&p).unwrap();
        let x0 = [0.0, 0.0, 10.0, 15.0, 0.0, 0.0];
        let x_ref = cruise_ref(&p, &x0);
        let short = mpc.solve(&x0, &x_ref[..p.horizon - 1]);
        assert_eq!(short.status, MpcStatus::Failed);
        assert_eq!(short.u0, [0.0; 3]);
        let mut nan_ref = x_ref.clone();
        nan_ref[3][4] = f64::NAN;
        assert_eq!(mpc.solve(&x0, &nan_ref).status, MpcStatus::Failed);
        let mut x0n = x0;
        x0n[0] = f64::INFINITY;
        assert_eq!(mpc.solve(&x0n, &x_ref).status, MpcStatus::Failed);
        let mut u = vec![0.0; 5];
        assert_eq!(
            mpc.solve_full(&x0, &x_ref, &mut u).status,
            MpcStatus::Failed
        );
        // and a valid call afterwards still works
        assert_eq!(mpc.solve(&x0, &x_ref).status, MpcStatus::Solved);
    }

    #[test]
    fn invalid_params_name_the_field() {
        let cases: Vec<(&str, MpcParams)> = vec![
            (
                "ts",
                MpcParams {
                    ts: 0.0,
                    ..Default::default()
                },
            ),
            (
                "ts",
                MpcParams {
                    ts: f64::NAN,
                    ..Default::default()
                },
            ),
            (
                "horizon",
                MpcParams {
                    horizon: 0,
                    ..Default::default()
                },
            ),
            (
                "horizon",
                MpcParams {
                    horizon: MAX_HORIZON + 1,
                    ..Default::default()
                },
            ),
            (
                "q_pos",
                MpcParams {
                    q_pos: -1.0,
                    ..Default::default()
                },
            ),
            (
                "q_vel",
                MpcParams {
                    q_vel: 0.0,
                    ..Default::default()
                },
            ),
            (
                "r",
                MpcParams {
                    r: f64::NAN,
                    ..Default::default()
                },
            ),
            (
                "max_acc",
                MpcParams {
                    max_acc: f64::INFINITY,
                    ..Default::default()
                },
            ),
            (
                "max_acc_z",
                MpcParams {
                    max_acc_z: -3.0,
                    ..Default::default()
                },
            ),
        ];
        for (field, p) in cases {
            match DroneMpc::new(&p) {
                Err(MpcError::InvalidParam { field: f, reason }) => {
                    assert_eq!(f, field, "{reason}");
                    assert!(MpcError::InvalidParam { field: f, reason }
                        .to_string()
                        .contains(field));
                }
                other => panic!("{field}: expected InvalidParam, got {other:?}"),
            }
        }
        assert!(MpcParams::default().validate().is_ok());
    }

    #[test]
    fn persistent_update_q_matches_rebuild() {
        let p = MpcParams::default();
        let mut fast = DroneMpc::new(&p).unwrap();
        assert!(
            !fast.rebuild_each_solve,
            "update_q must be allowed with the default settings"
        );
        let mut slow = DroneMpc::new(&p).unwrap();
        slow.set_rebuild_each_solve(true);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut ua, mut ub) = (vec![0.0; 3 * p.horizon], vec![0.0; 3 * p.horizon]);
        for i in 0..40 {
            let (x0, x_ref) = random_instance(&mut rng, &p, [0.5, 5.0, 40.0][i % 3]);
            let a = fast.solve_full(&x0, &x_ref, &mut ua);
            let b = slow.solve_full(&x0, &x_ref, &mut ub);
            assert_eq!(a.status, MpcStatus::Solved);
            assert_eq!(b.status, MpcStatus::Solved);
            // Not bit-equal: Clarabel's cost scaling is computed from q at setup (q = 0 for the
            // persistent solver), so the iterates differ at the tolerance level.
            let d = ua
                .iter()
                .zip(&ub)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            let (ja, jb) = (cost(&p, &x0, &x_ref, &ua), cost(&p, &x0, &x_ref, &ub));
            // Near active cones the IPM stops slightly inside the boundary, which moves U by up
            // to a few 1e-3 m/s² (observed) while the cost agrees to ≤ ~3e-8 relative.
            assert!(d < 5e-2, "instance {i}: max |ΔU| = {d}");
            assert!(
                (ja - jb).abs() <= 1e-6 * jb.max(1.0),
                "instance {i}: {ja} vs {jb}"
            );
        }
    }

    #[test]
    fn repeated_solve_is_deterministic_and_other_horizons_work() {
        for horizon in [1, 3, 15, 25] {
            let p = MpcParams {
                horizon,
                ..Default::default()
            };
            let mut mpc = DroneMpc::new(&p).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(horizon as u64);
            let (x0, x_ref) = random_instance(&mut rng, &p, 10.0);
            let a = mpc.solve(&x0, &x_ref);
            let (x0b, x_refb) = random_instance(&mut rng, &p, 10.0);
            let _ = mpc.solve(&x0b, &x_refb);
            let b = mpc.solve(&x0, &x_ref);
            assert_eq!(a.status, MpcStatus::Solved, "horizon {horizon}");
            assert_eq!(a, b, "horizon {horizon}");
            assert_eq!(mpc.params(), &p);
        }
    }

    #[test]
    fn drone_mpc_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<DroneMpc>();
    }
}
