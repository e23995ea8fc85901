//! The per-drone model predictive controller of the paper (eq. 10–12): the problem both
//! backends solve ([`problem`]), the backends, and the [`Mpc`] enum the expert holds per drone.
//!
//! Two backends solve the same QP, chosen by the expert's `mpc_solver` field
//! ([`MpcSolverKind`]) and used through the [`MpcSolver`] trait / the [`Mpc`] enum:
//! * `"fast"` (default): [`fast`] ([`FastMpc`]), exact and structure-exploiting (unconstrained
//!   closed form first, else a projected Newton method on the dual, warm-started), all
//!   config-only matrices shared by the drones in one `Arc`;
//! * `"clarabel"`: [`clarabel`] ([`DroneMpc`]), the general interior-point solver, kept
//!   unchanged as the reference.

pub mod clarabel;
pub mod fast;
pub mod problem;

pub use clarabel::{default_clarabel_settings, DroneMpc};
pub use fast::{FastMpc, FastMpcModel, FAST_MAX_ITERATIONS};
pub use problem::{
    MpcError, MpcParams, MpcSolution, MpcSolver, MpcSolverKind, MpcStatus, MAX_HORIZON,
};

/// One drone's MPC with the backend chosen by [`MpcSolverKind`] (static dispatch).
#[derive(Debug)]
#[allow(
    clippy::large_enum_variant,
    reason = "one Mpc per drone, in a Vec: the fast backend is the hot path and stays inline (no pointer chase per solve); the Clarabel reference is the boxed one"
)]
pub enum Mpc {
    Fast(FastMpc),
    Clarabel(Box<DroneMpc>),
}

impl Mpc {
    /// `count` controllers for `params`. The fast backend builds its model once and shares it
    /// (one `Arc`); Clarabel needs one solver (with its own copy of the data) per drone.
    pub fn build(
        kind: MpcSolverKind,
        params: &MpcParams,
        count: usize,
    ) -> Result<Vec<Mpc>, MpcError> {
        Self::build_sharing(kind, params, count, None)
    }

    /// [`Mpc::build`] reusing `model` for the fast backend when it was built for the same
    /// `params` (one model for every world of a batch or every episode of an evaluation);
    /// otherwise, or for Clarabel, as [`Mpc::build`].
    pub fn build_sharing(
        kind: MpcSolverKind,
        params: &MpcParams,
        count: usize,
        model: Option<&std::sync::Arc<FastMpcModel>>,
    ) -> Result<Vec<Mpc>, MpcError> {
        match kind {
            MpcSolverKind::Fast => {
                let model = match model {
                    Some(m) if m.params() == params => m.clone(),
                    _ => FastMpcModel::new(params)?,
                };
                Ok((0..count)
                    .map(|_| Mpc::Fast(FastMpc::new(model.clone())))
                    .collect())
            }
            MpcSolverKind::Clarabel => (0..count)
                .map(|_| DroneMpc::new(params).map(|m| Mpc::Clarabel(Box::new(m))))
                .collect(),
        }
    }

    /// The backend.
    pub fn kind(&self) -> MpcSolverKind {
        match self {
            Mpc::Fast(_) => MpcSolverKind::Fast,
            Mpc::Clarabel(_) => MpcSolverKind::Clarabel,
        }
    }

    fn inner(&mut self) -> &mut dyn MpcSolver {
        match self {
            Mpc::Fast(m) => m,
            Mpc::Clarabel(m) => m.as_mut(),
        }
    }
}

impl MpcSolver for Mpc {
    #[inline]
    fn solve(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]]) -> MpcSolution {
        match self {
            Mpc::Fast(m) => m.solve(x0, x_ref),
            Mpc::Clarabel(m) => m.solve(x0, x_ref),
        }
    }
    fn solve_full(&mut self, x0: &[f64; 6], x_ref: &[[f64; 6]], u_out: &mut [f64]) -> MpcSolution {
        self.inner().solve_full(x0, x_ref, u_out)
    }
    fn reset_warm_start(&mut self) {
        self.inner().reset_warm_start()
    }
    fn force_failure_for_test(&mut self, on: bool) {
        self.inner().force_failure_for_test(on)
    }
    fn last_was_unconstrained(&self) -> bool {
        match self {
            Mpc::Fast(m) => m.last_was_unconstrained(),
            Mpc::Clarabel(_) => false,
        }
    }
}
