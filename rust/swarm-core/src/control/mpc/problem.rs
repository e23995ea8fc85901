//! The MPC problem both backends solve (eq. 10–12 of the paper, SPEC §2) and the interface
//! they offer the controller: the parameters ([`MpcParams`]), one solve's outcome
//! ([`MpcSolution`], [`MpcStatus`]), the backend choice ([`MpcSolverKind`]) and the
//! [`MpcSolver`] trait.
//!
//! # Model (eq. 11, SPEC §2)
//! Each drone is a double integrator with state `x = (p, v) ∈ R⁶` (position in m, velocity in
//! m/s, world frame: x forward, y left, z up) and input `u ∈ R³` (acceleration, m/s²):
//!
//! ```text
//! x(k+1) = A x(k) + B u(k),   A = [[I₃, Ts·I₃], [0, I₃]],   B = [[0], [Ts·I₃]]
//! ```
//!
//! `B` is kept exactly as printed in the paper (no `Ts²/2` position term), so an input applied at
//! step `l` first moves the position at step `l + 2`.
//!
//! # Optimal control problem (eq. 10, 12)
//! ```text
//! minimise   Σ_{l=1..N} ‖x(l) − x_ref(l)‖²_Q + Σ_{l=0..N−1} ‖u(l)‖²_R
//! subject to x(l+1) = A x(l) + B u(l),  x(0) = x0                          (eq. 11)
//!            ‖(u_x(l), u_y(l))‖₂ ≤ max_acc,   |u_z(l)| ≤ max_acc_z          (eq. 12)
//! ```
//! with `Q = diag(q_pos·I₃, q_vel·I₃)` and `R = r·I₃`.
//!
//! # Condensed form
//! Stacking `X = (x(1), …, x(N)) = Φ x0 + Γ U` with `U = (u(0), …, u(N−1)) ∈ R^{3N}` gives
//!
//! ```text
//! J(U) = Uᵀ P U + 2 qᵀ U + const,   P = Γᵀ Q̄ Γ + R̄,   q = Γᵀ Q̄ (Φ x0 − X_ref)
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest accepted prediction horizon (steps). The condensed Hessian is dense per axis
/// (`3·N²` non-zeros), so absurd horizons are rejected instead of exhausting memory.
pub const MAX_HORIZON: usize = 200;

/// Errors of the MPC module.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpcError {
    /// A parameter is out of its valid range; `field` names it (e.g. `"horizon"`).
    #[error("invalid MPC parameter `{field}`: {reason}")]
    InvalidParam {
        /// Name of the offending [`MpcParams`] field.
        field: &'static str,
        /// Human-readable explanation including the rejected value.
        reason: String,
    },
    /// Clarabel refused the problem data or the settings during setup.
    #[error("Clarabel setup failed: {0}")]
    Solver(String),
}

/// Parameters of the per-drone MPC (eq. 10–12). SI units.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MpcParams {
    /// Sampling period `Ts` (s). Default 0.1.
    pub ts: f64,
    /// Prediction horizon `N` (steps, ≥ 1, ≤ [`MAX_HORIZON`]). Default 10.
    pub horizon: usize,
    /// Position weight (`Q = diag(q_pos·I₃, q_vel·I₃)`), 1/m². Default 10.
    pub q_pos: f64,
    /// Velocity weight, s²/m². Default 1.
    pub q_vel: f64,
    /// Input weight (`R = r·I₃`), s⁴/m². Default 0.1.
    pub r: f64,
    /// Limit on the horizontal acceleration `‖(u_x, u_y)‖₂` (m/s², eq. 12). Default 6.
    pub max_acc: f64,
    /// Limit on the vertical acceleration `|u_z|` (m/s², eq. 12). Default 3.
    pub max_acc_z: f64,
}

impl Default for MpcParams {
    fn default() -> Self {
        Self {
            ts: 0.1,
            horizon: 10,
            q_pos: 10.0,
            q_vel: 1.0,
            r: 0.1,
            max_acc: 6.0,
            max_acc_z: 3.0,
        }
    }
}

impl MpcParams {
    /// Checks every field: `ts`, the weights and the limits must be finite and `> 0`;
    /// `horizon` must be in `1..=MAX_HORIZON`. The error names the first offending field.
    pub fn validate(&self) -> Result<(), MpcError> {
        fn positive(field: &'static str, value: f64) -> Result<(), MpcError> {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(MpcError::InvalidParam {
                    field,
                    reason: format!("must be finite and > 0, got {value}"),
                })
            }
        }
        positive("ts", self.ts)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(MpcError::InvalidParam {
                field: "horizon",
                reason: format!("must be in 1..={MAX_HORIZON}, got {}", self.horizon),
            });
        }
        positive("q_pos", self.q_pos)?;
        positive("q_vel", self.q_vel)?;
        positive("r", self.r)?;
        positive("max_acc", self.max_acc)?;
        positive("max_acc_z", self.max_acc_z)?;
        Ok(())
    }
}

/// Outcome of one MPC solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MpcStatus {
    /// Clarabel reported `Solved`; the input is the optimal first move.
    Solved,
    /// Anything else (including `AlmostSolved`, iteration/time limits, numerical errors, or
    /// malformed input such as a reference of the wrong length or non-finite numbers). The input
    /// is `[0, 0, 0]` (SPEC §4.1); the caller counts it as an MPC fallback.
    Failed,
}

/// Result of one solve ([`MpcSolver::solve`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MpcSolution {
    /// First input `u(0)` (m/s², world frame) — the one to apply. `[0, 0, 0]` when `Failed`.
    pub u0: [f64; 3],
    /// Whether the solver solved the problem.
    pub status: MpcStatus,
    /// Clarabel: interior-point iterations (0 if the solver was not run). Fast backend: dual
    /// Newton iterations over both groups, 0 when the unconstrained optimum was feasible.
    pub iterations: u32,
}

impl MpcSolution {
    pub(super) const fn failed(iterations: u32) -> Self {
        Self {
            u0: [0.0; 3],
            status: MpcStatus::Failed,
            iterations,
        }
    }
}

/// Which backend solves the MPC (the expert's `mpc_solver` field).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MpcSolverKind {
    /// `FastMpc` ([`super::fast`]): exact, structure-exploiting (the default).
    #[default]
    Fast,
    /// `DroneMpc` ([`super::clarabel`]): Clarabel's interior-point method (the reference).
    Clarabel,
}

impl MpcSolverKind {
    /// The config spelling (`"fast"`, `"clarabel"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fast => "fast",
            Self::Clarabel => "clarabel",
        }
    }
}

/// What a per-drone MPC backend offers the controller.
pub trait MpcSolver: Send {
    /// Solves eq. 10–12 for the state `x0 = [p (m), v (m/s)]` and the reference `x_ref`
    /// (`N` entries `[p, v]` for steps `1..=N`, world frame) and returns `u(0)` (m/s²);
    /// `Failed` with `u0 = 0` on any failure or malformed input (SPEC §4.1).
    fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution;
    /// Like [`MpcSolver::solve`], also writing the whole `U` (interleaved `[u_x, u_y, u_z]` per
    /// step, length `3N`) into `u_out`; zeros on failure.
    fn solve_full(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]], u_out: &mut [f64]) -> MpcSolution;
    /// Forgets any state carried from earlier solves (warm starts). No-op for Clarabel.
    fn reset_warm_start(&mut self);
    /// Makes every following solve fail for real when `on` (tests of the fallback).
    fn force_failure_for_test(&mut self, on: bool);
    /// Whether the last solve ended with the unconstrained optimum (always false for Clarabel).
    fn last_was_unconstrained(&self) -> bool;
}
