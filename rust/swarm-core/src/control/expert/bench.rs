//! Benchmark paths of the expert (`swarm-env bench`): both MPC backends timed on the same
//! recorded MPC problems.

use std::time::Instant;

use serde::Serialize;

use super::{run_episode, Expert, ExpertConfig, MpcInstance};
use crate::config::ScenarioConfig;
use crate::control::mpc::{Mpc, MpcParams, MpcSolver, MpcSolverKind, MpcStatus};
use crate::env::metrics::percentiles;
use crate::env::SwarmEnv;
use crate::error::ConfigError;

/// Per-solve timing of one MPC backend over a set of recorded problems.
#[derive(Clone, Debug, Serialize)]
pub struct SolveTiming {
    /// `"fast"` or `"clarabel"`.
    pub backend: &'static str,
    /// Solves timed (problems × repeats).
    pub solves: usize,
    /// Wall-clock time per solve, µs (one `Instant` pair around each call).
    pub mean_us: f64,
    pub median_us: f64,
    pub p95_us: f64,
    /// Share of solves that ended with the unconstrained optimum (fast backend; 0 for Clarabel).
    pub unconstrained_share: f64,
    /// Mean solver iterations per solve (IPM iterations, or dual Newton iterations).
    pub mean_iterations: f64,
    /// Solves that did not end `Solved`.
    pub failed: usize,
}

/// The MPC problems of closed-loop episodes: one episode per seed with the expert `expert`
/// (its own backend) on `scenario`, every solve recorded in order.
pub fn record_instances(
    scenario: &ScenarioConfig,
    expert: &ExpertConfig,
    seeds: &[u64],
) -> Result<(MpcParams, Vec<MpcInstance>), ConfigError> {
    let mut all = Vec::new();
    for &seed in seeds {
        let mut env = SwarmEnv::new(scenario.clone(), seed)?;
        env.reset(Some(seed));
        let mut ex = Expert::new(expert.clone(), &env)?;
        ex.record_mpc_instances(true);
        run_episode(&mut env, &mut ex, None)
            .map_err(|e| ConfigError::new("expert", e.to_string()))?;
        all.extend(ex.take_mpc_instances());
    }
    let params = MpcParams {
        ts: scenario.ts,
        horizon: scenario.horizon,
        q_pos: expert.q_pos,
        q_vel: expert.q_vel,
        r: expert.r,
        max_acc: scenario.swarm.max_acc,
        max_acc_z: scenario.swarm.max_acc_z,
    };
    Ok((params, all))
}

/// Times both backends on the same problems, in their recorded order with one solver per
/// drone (so the fast backend's warm starts see what they see in the controller), `repeats`
/// times, the backends interleaved per repeat so that load from other processes hits both.
pub fn time_backends(
    params: &MpcParams,
    instances: &[MpcInstance],
    repeats: usize,
) -> Result<Vec<SolveTiming>, ConfigError> {
    let n_drones = instances.iter().map(|m| m.drone + 1).max().unwrap_or(1);
    let kinds = [MpcSolverKind::Fast, MpcSolverKind::Clarabel];
    let mut times: Vec<Vec<f64>> = (0..2)
        .map(|_| Vec::with_capacity(instances.len() * repeats))
        .collect();
    let mut unc = [0usize; 2];
    let mut iters = [0u64; 2];
    let mut failed = [0usize; 2];
    for _ in 0..repeats.max(1) {
        for (b, &kind) in kinds.iter().enumerate() {
            let mut mpcs = Mpc::build(kind, params, n_drones)
                .map_err(|e| ConfigError::new("expert", e.to_string()))?;
            for inst in instances {
                let m = &mut mpcs[inst.drone];
                let t0 = Instant::now();
                let sol = m.solve(&inst.x0, &inst.x_ref);
                times[b].push(t0.elapsed().as_secs_f64() * 1e6);
                unc[b] += m.last_was_unconstrained() as usize;
                iters[b] += sol.iterations as u64;
                failed[b] += (sol.status != MpcStatus::Solved) as usize;
            }
        }
    }
    Ok(kinds
        .iter()
        .enumerate()
        .map(|(b, kind)| {
            let t = &times[b];
            let (median_us, p95_us) = percentiles(t);
            let n = t.len().max(1) as f64;
            SolveTiming {
                backend: kind.name(),
                solves: t.len(),
                mean_us: t.iter().sum::<f64>() / n,
                median_us,
                p95_us,
                unconstrained_share: unc[b] as f64 / n,
                mean_iterations: iters[b] as f64 / n,
                failed: failed[b],
            }
        })
        .collect())
}

/// Both backends' whole optimal input sequences for `instances` (row-major `n × 3N`, each row
/// `U = (u(0), …, u(N−1))` interleaved `[u_x, u_y, u_z]`, m/s²; zeros where a solve failed), in
/// the recorded order with one solver per drone as in [`time_backends`]. For comparing the
/// project's QP with an outside solver (`swarm_env.bench.cvxpy_mpc_problem`,
/// `tests/test_mpc_reference.py`).
pub fn solve_instances(
    params: &MpcParams,
    instances: &[MpcInstance],
) -> Result<[Vec<f64>; 2], ConfigError> {
    let n_drones = instances.iter().map(|m| m.drone + 1).max().unwrap_or(1);
    let n_u = 3 * params.horizon;
    let mut out = [
        vec![0.0; instances.len() * n_u],
        vec![0.0; instances.len() * n_u],
    ];
    for (b, kind) in [MpcSolverKind::Fast, MpcSolverKind::Clarabel]
        .into_iter()
        .enumerate()
    {
        let mut mpcs = Mpc::build(kind, params, n_drones)
            .map_err(|e| ConfigError::new("expert", e.to_string()))?;
        for (i, inst) in instances.iter().enumerate() {
            mpcs[inst.drone].solve_full(&inst.x0, &inst.x_ref, &mut out[b][i * n_u..(i + 1) * n_u]);
        }
    }
    Ok(out)
}
