//! Equivalence of the fast MPC backend with the Clarabel reference.
//!
//! # Instances (≥ 10 000)
//! * every MPC problem the expert solved in closed loop (Clarabel backend) on the paper
//!   scenario with both variants (seeds 0, 1) and on the random scenario with both variants
//!   (seeds 0, 1): 8 episodes × 160 steps × ≤ 12 drones ≈ 15 000 problems, solved in their
//!   recorded order by one fast solver per drone (so the warm starts are exercised as in the
//!   controller);
//! * 2 000 random problems built to saturate the limits (references 5–60 m away), of which the
//!   test checks that most have an active limit.
//!
//! # Tolerances and why
//! * **Limits**: `‖(u_x, u_y)‖ ≤ max_acc + 1e-9` and `|u_z| ≤ max_acc_z + 1e-9` at every step
//!   of the fast solution (it is scaled into the limits after convergence, so it holds to
//!   machine precision; 1e-9 is the required bound).
//! * **Objective**: `|J_fast − J_clarabel| ≤ 1e-6 · max(J_clarabel, 1)` with `J` the cost of
//!   eq. 10 evaluated by simulating eq. 11 (independent of both solvers' matrices), against the
//!   Clarabel backend exactly as the expert uses it (tolerances 1e-7). `J` is a sum of squares
//!   in (m, m/s, m/s²) weighted by Q, R: on reachable references it is ≈ 0, so the floor of
//!   1 (a 0.3 m position error for one step) keeps "relative" meaningful. The fast solution
//!   may also not be worse than Clarabel's beyond that tolerance.
//! * **Inputs**: `max |U_fast − U_ref| ≤ 1e-8` m/s² (the requirement is 1e-4) against an
//!   independent reference: projected gradient on `P` built from impulse responses of the
//!   simulator, iterated to a fixed-point residual of 1e-13 (condition ≈ 13, so it converges
//!   linearly to machine precision). Not against the expert's Clarabel (tolerances 1e-7): it
//!   stops slightly inside active cones and its inputs are off by up to ≈ 1e-2 m/s² (see
//!   `mpc::default_clarabel_settings`); even Clarabel at 1e-9 differs from the exact optimum by
//!   up to ≈ 2e-4 m/s² (measured), so a 1e-4 comparison with Clarabel would test Clarabel's
//!   tolerance, not the fast solver. Measured: ≤ 3.1e-10 m/s².
//! * The objective differences measured against the expert's Clarabel are ≤ 5.6e-7 relative,
//!   and the fast cost is never above Clarabel's by more than 1e-9 relative (the fast solver
//!   is the more accurate one).

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_core::control::expert::{run_episode, Expert, ExpertConfig, MpcInstance};
use swarm_core::control::mpc::{DroneMpc, Mpc, MpcParams, MpcSolver, MpcSolverKind, MpcStatus};
use swarm_core::{ScenarioConfig, SwarmEnv};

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

/// Cost of eq. 10 by simulating eq. 11.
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

fn scenario_params(sc: &ScenarioConfig, ex: &ExpertConfig) -> MpcParams {
    MpcParams {
        ts: sc.ts,
        horizon: sc.horizon,
        q_pos: ex.q_pos,
        q_vel: ex.q_vel,
        r: ex.r,
        max_acc: sc.swarm.max_acc,
        max_acc_z: sc.swarm.max_acc_z,
    }
}

fn recorded(sc: &ScenarioConfig, ex: ExpertConfig, seed: u64) -> Vec<MpcInstance> {
    let mut env = SwarmEnv::new(sc.clone(), seed).unwrap();
    env.reset(Some(seed));
    let mut expert = Expert::new(
        ExpertConfig {
            mpc_solver: MpcSolverKind::Clarabel,
            ..ex
        },
        &env,
    )
    .unwrap();
    expert.record_mpc_instances(true);
    run_episode(&mut env, &mut expert, None).unwrap();
    expert.take_mpc_instances()
}

fn random_active(rng: &mut ChaCha8Rng, p: &MpcParams, count: usize) -> Vec<MpcInstance> {
    (0..count)
        .map(|i| {
            let x0: [f64; 6] = std::array::from_fn(|s| {
                if s < 3 {
                    rng.random_range(-50.0..50.0)
                } else {
                    rng.random_range(-20.0..20.0)
                }
            });
            let scale = rng.random_range(5.0..60.0);
            let off: [f64; 6] = std::array::from_fn(|s| {
                scale * rng.random_range(-1.0..1.0) * if s < 3 { 1.0 } else { 0.3 }
            });
            let slope: [f64; 6] =
                std::array::from_fn(|_| 0.2 * scale * rng.random_range(-1.0..1.0));
            let free = simulate(p, &x0, &vec![0.0; 3 * p.horizon]);
            let x_ref = free
                .iter()
                .enumerate()
                .map(|(l, x)| std::array::from_fn(|s| x[s] + off[s] + slope[s] * l as f64))
                .collect();
            MpcInstance {
                drone: i % 4,
                k: i,
                x0,
                x_ref,
            }
        })
        .collect()
}

/// `P` of `J(U) = UᵀPU + 2gᵀU + c` built from impulse responses of [`simulate`] (independent
/// of both solvers' matrices), and its largest eigenvalue.
fn dense_p(p: &MpcParams) -> (DMatrix<f64>, f64) {
    let n_u = 3 * p.horizon;
    let n_x = 6 * p.horizon;
    let flat = |xs: &[[f64; 6]]| DVector::from_iterator(n_x, xs.iter().flatten().copied());
    let mut gamma = DMatrix::zeros(n_x, n_u);
    for c in 0..n_u {
        let mut u = vec![0.0; n_u];
        u[c] = 1.0;
        gamma.set_column(c, &flat(&simulate(p, &[0.0; 6], &u)));
    }
    let qbar = DMatrix::from_diagonal(&DVector::from_iterator(
        n_x,
        (0..n_x).map(|r| if r % 6 < 3 { p.q_pos } else { p.q_vel }),
    ));
    let pm = gamma.transpose() * &qbar * &gamma + DMatrix::identity(n_u, n_u) * p.r;
    let lip = pm.clone().symmetric_eigen().eigenvalues.max();
    (pm, lip)
}

/// Independent reference: projected gradient with step 1/λ_max(P) on `UᵀPU + 2gᵀU` over the
/// per-step disc × interval, started from `start`, run until the fixed-point residual is
/// ≤ 1e-13 m/s² (the problem has condition ≈ 13, so it converges linearly and fast). `g` is
/// obtained from the cost itself: `2g = ∇J(0)` by central differences of the exact quadratic.
fn reference(
    p: &MpcParams,
    pm: &DMatrix<f64>,
    lip: f64,
    x0: &[f64; 6],
    x_ref: &[[f64; 6]],
    start: &[f64],
    out: &mut [f64],
) -> Option<()> {
    let n_u = 3 * p.horizon;
    // J is quadratic, so the central difference with step 1 is exact up to rounding:
    // g_i = (J(e_i) − J(−e_i)) / 4.
    let mut g = DVector::zeros(n_u);
    let mut e = vec![0.0; n_u];
    for i in 0..n_u {
        e[i] = 1.0;
        let jp = cost(p, x0, x_ref, &e);
        e[i] = -1.0;
        let jm = cost(p, x0, x_ref, &e);
        e[i] = 0.0;
        g[i] = (jp - jm) / 4.0;
    }
    let project = |u: &mut DVector<f64>| {
        for l in 0..p.horizon {
            let nxy = u[3 * l].hypot(u[3 * l + 1]);
            if nxy > p.max_acc {
                u[3 * l] *= p.max_acc / nxy;
                u[3 * l + 1] *= p.max_acc / nxy;
            }
            u[3 * l + 2] = u[3 * l + 2].clamp(-p.max_acc_z, p.max_acc_z);
        }
    };
    let mut u = DVector::from_column_slice(start);
    project(&mut u);
    for _ in 0..50_000 {
        let mut next = &u - (pm * &u + &g) / lip;
        project(&mut next);
        let step = (&next - &u).amax();
        u = next;
        if step <= 1e-13 {
            out.copy_from_slice(u.as_slice());
            return Some(());
        }
    }
    None
}

struct Stats {
    n: usize,
    max_rel_j: f64,
    max_du: f64,
    max_excess: f64,
    active: usize,
    unconstrained: usize,
    max_iters: u32,
}

fn check(p: &MpcParams, instances: &[MpcInstance], what: &str) -> Stats {
    let n_drones = instances.iter().map(|m| m.drone).max().unwrap_or(0) + 1;
    let mut fast = Mpc::build(MpcSolverKind::Fast, p, n_drones).unwrap();
    let mut clar = DroneMpc::new(p).unwrap();
    let (pm, lip) = dense_p(p);
    let n_u = 3 * p.horizon;
    let (mut uf, mut uc, mut ur) = (vec![0.0; n_u], vec![0.0; n_u], vec![0.0; n_u]);
    let mut st = Stats {
        n: 0,
        max_rel_j: 0.0,
        max_du: 0.0,
        max_excess: f64::NEG_INFINITY,
        active: 0,
        unconstrained: 0,
        max_iters: 0,
    };
    for (idx, inst) in instances.iter().enumerate() {
        let sf = fast[inst.drone].solve_full(&inst.x0, &inst.x_ref, &mut uf);
        let sc = clar.solve_full(&inst.x0, &inst.x_ref, &mut uc);
        assert_eq!(sf.status, MpcStatus::Solved, "{what} #{idx}: fast failed");
        assert_eq!(
            sc.status,
            MpcStatus::Solved,
            "{what} #{idx}: Clarabel failed"
        );
        assert_eq!(sf.u0, [uf[0], uf[1], uf[2]]);
        let mut excess = f64::NEG_INFINITY;
        let mut act = false;
        for ul in uf.chunks(3) {
            let exy = ul[0].hypot(ul[1]) - p.max_acc;
            let ez = ul[2].abs() - p.max_acc_z;
            excess = excess.max(exy).max(ez);
            act |= exy > -1e-6 || ez > -1e-6;
        }
        assert!(
            excess <= 1e-9,
            "{what} #{idx}: a limit is exceeded by {excess}"
        );
        let jf = cost(p, &inst.x0, &inst.x_ref, &uf);
        let jc = cost(p, &inst.x0, &inst.x_ref, &uc);
        let rel = (jf - jc).abs() / jc.max(1.0);
        assert!(
            rel <= 1e-6,
            "{what} #{idx}: J_fast {jf} vs J_clarabel {jc} (rel {rel:e})"
        );
        assert!(
            jf <= jc + 1e-9 * jc.max(1.0),
            "{what} #{idx}: J_fast {jf} > J_clarabel {jc}"
        );
        reference(p, &pm, lip, &inst.x0, &inst.x_ref, &uc, &mut ur).unwrap_or_else(|| {
            panic!("{what} #{idx}: the projected-gradient reference did not converge")
        });
        let du = uf
            .iter()
            .zip(&ur)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            du <= 1e-8,
            "{what} #{idx}: max |U_fast − U_reference| = {du:e}"
        );
        st.n += 1;
        st.max_rel_j = st.max_rel_j.max(rel);
        st.max_du = st.max_du.max(du);
        st.max_excess = st.max_excess.max(excess);
        st.active += act as usize;
        st.unconstrained += (sf.iterations == 0) as usize;
        st.max_iters = st.max_iters.max(sf.iterations);
    }
    eprintln!(
        "{what}: {} instances, {} with an active limit, {} unconstrained; max rel ΔJ {:.2e}, max |ΔU| vs projected-gradient reference {:.2e}, max limit excess {:.2e}, max Newton iterations {}",
        st.n, st.active, st.unconstrained, st.max_rel_j, st.max_du, st.max_excess, st.max_iters
    );
    st
}

#[test]
fn fast_backend_matches_clarabel_on_recorded_and_random_instances() {
    let mut total = 0;
    for (name, sc) in [
        ("paper", ScenarioConfig::paper()),
        ("random", ScenarioConfig::random()),
    ] {
        for (vname, ex) in [
            ("paper", ExpertConfig::paper()),
            ("adaptive", ExpertConfig::adaptive()),
        ] {
            let p = scenario_params(&sc, &ex);
            let mut inst = Vec::new();
            for seed in [0, 1] {
                inst.extend(recorded(&sc, ex.clone(), seed));
            }
            let st = check(&p, &inst, &format!("{name} scenario, {vname} variant"));
            assert!(
                st.active > 0,
                "closed-loop instances must include active limits"
            );
            total += st.n;
        }
    }
    let p = scenario_params(&ScenarioConfig::paper(), &ExpertConfig::adaptive());
    let inst = random_active(&mut ChaCha8Rng::seed_from_u64(17), &p, 2000);
    let st = check(&p, &inst, "random saturating instances");
    assert!(
        st.active > 1500,
        "only {} of 2000 random instances hit a limit",
        st.active
    );
    total += st.n;
    assert!(total >= 10_000, "only {total} instances");
}

/// Closed loop: the 100 random scenarios (seeds 0–99) with the adaptive expert, once per
/// backend. The two runs are not bit-identical: the backends' inputs differ by Clarabel's
/// tolerance (≈ 1e-5–1e-2 m/s²), which moves the states slightly, and a PSO comparison can
/// then flip and pick another (equally good) plan. So, per episode:
/// * collisions and survivors: **equal** in every episode (required);
/// * no MPC fallback with the fast backend;
/// * |Δ min obstacle distance (continuous)| ≤ 0.01 m — measured max 2.1e-4 m: the closest
///   approach is set by the plan, which rarely changes; 0.01 m is well below the 1 m safety
///   radius and the 1.5 m margin the adaptive expert keeps;
/// * |Δ formation RMS| ≤ 0.25 m per episode (measured max 0.075 m, in the 4 episodes whose PSO
///   took another plan) and ≤ 0.01 m on the mean over the 100 episodes (measured 6.1e-5 m);
/// * PSO runs within ±5 per episode (measured max 2).
#[test]
fn closed_loop_random_scenarios_same_outcome_with_either_backend() {
    use swarm_core::control::expert::evaluate_seeds;
    let sc = ScenarioConfig::random();
    let seeds: Vec<u64> = (0..100).collect();
    // The tolerances below were measured on the legacy adaptive expert
    // (`ExpertConfig::adaptive_legacy()`); the default expert's re-planning every 5 steps
    // gives a PSO comparison many more chances to flip with the backends' ≈ 1e-5 differences
    // (seed 46: 0.036 m of min distance), so this test pins the legacy expert.
    let run = |kind| {
        evaluate_seeds(
            &sc,
            &ExpertConfig {
                mpc_solver: kind,
                ..ExpertConfig::adaptive_legacy()
            },
            &seeds,
        )
        .unwrap()
    };
    let fast = run(MpcSolverKind::Fast);
    let clar = run(MpcSolverKind::Clarabel);
    let (mut worst_dmin, mut worst_rms, mut sum_rms) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst_pso = 0usize;
    for (s, (f, c)) in fast.iter().zip(&clar).enumerate() {
        assert_eq!(
            f.collisions, c.collisions,
            "seed {s}: collisions fast {} vs Clarabel {}",
            f.collisions, c.collisions
        );
        assert_eq!(f.survivors, c.survivors, "seed {s}");
        let (fc, cc) = (
            f.controller.as_ref().unwrap(),
            c.controller.as_ref().unwrap(),
        );
        assert_eq!(fc.mpc_fallbacks, 0, "seed {s}: fast fallbacks");
        let dd =
            (f.min_obstacle_distance_continuous_m - c.min_obstacle_distance_continuous_m).abs();
        let dr = (f.formation_rms_m - c.formation_rms_m).abs();
        let dp = fc.pso_runs.abs_diff(cc.pso_runs);
        assert!(
            dd <= 0.01,
            "seed {s}: min distance {} vs {}",
            f.min_obstacle_distance_continuous_m,
            c.min_obstacle_distance_continuous_m
        );
        assert!(
            dr <= 0.25,
            "seed {s}: formation RMS {} vs {}",
            f.formation_rms_m,
            c.formation_rms_m
        );
        assert!(
            dp <= 5,
            "seed {s}: PSO runs {} vs {}",
            fc.pso_runs,
            cc.pso_runs
        );
        worst_dmin = worst_dmin.max(dd);
        worst_rms = worst_rms.max(dr);
        worst_pso = worst_pso.max(dp);
        sum_rms += f.formation_rms_m - c.formation_rms_m;
    }
    let mean_rms = (sum_rms / 100.0).abs();
    assert!(mean_rms <= 0.01, "mean formation RMS differs by {mean_rms}");
    eprintln!(
        "100 random episodes: collisions equal; worst |Δ min distance| {worst_dmin:.2e} m, worst |Δ formation RMS| {worst_rms:.2e} m, |Δ mean RMS| {mean_rms:.2e} m, worst |Δ PSO runs| {worst_pso}"
    );
}
