//! The MPC plans kept for replays (`Expert::record_plans`): keeping them changes no action, and
//! each plan is the solved input sequence through the MPC's model (eq. 11) from the drone's state.

use swarm_core::control::expert::{Ablation, Expert, ExpertConfig};
use swarm_core::control::mpc::MpcSolverKind;
use swarm_core::env::Status;
use swarm_core::{ScenarioConfig, SwarmEnv};

#[test]
fn keeping_the_plans_changes_no_action_and_each_plan_starts_at_its_drone() {
    for kind in [MpcSolverKind::Fast, MpcSolverKind::Clarabel] {
        for (sc, mut ex) in [
            (ScenarioConfig::paper(), ExpertConfig::adaptive()),
            (ScenarioConfig::random(), ExpertConfig::paper()),
        ] {
            ex.mpc_solver = kind;
            let seed = 3;
            let mut plain_env = SwarmEnv::new(sc.clone(), seed).unwrap();
            plain_env.reset(Some(seed));
            let mut plain = Expert::new(ex.clone(), &plain_env).unwrap();
            let mut env = SwarmEnv::new(sc.clone(), seed).unwrap();
            env.reset(Some(seed));
            let mut kept = Expert::new(ex.clone(), &env).unwrap();
            kept.record_plans(true);
            assert!(plain.plans().is_none());
            let (n, h, ts) = (env.n_drones(), sc.horizon, sc.ts);
            while env.status() == Status::Running {
                let a = plain.act(&mut plain_env).unwrap().to_vec();
                let b = kept.act(&mut env).unwrap().to_vec();
                assert_eq!(
                    a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    b.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    "{kind:?} step {}",
                    env.world.k
                );
                let plans = kept.plans().unwrap();
                assert_eq!(plans.len(), n * (h + 1) * 3);
                for i in 0..n {
                    let p = &plans[i * (h + 1) * 3..(i + 1) * (h + 1) * 3];
                    if !env.world.alive[i] {
                        assert!(p.iter().all(|x| x.is_nan()));
                        continue;
                    }
                    let (pos, vel) = (env.world.pos[i], env.world.vel[i]);
                    for c in 0..3 {
                        assert_eq!(p[c], pos[c]);
                        // B has no Ts²/2 term: the first input moves the position from step 2.
                        assert!((p[3 + c] - (pos[c] + ts * vel[c])).abs() < 1e-12);
                    }
                }
                plain_env.step(&a).unwrap();
                env.step(&b).unwrap();
            }
            kept.record_plans(false);
            assert!(kept.plans().is_none());
        }
    }
}

#[test]
fn repulsion_only_has_no_plan() {
    let sc = ScenarioConfig::paper();
    let ex = ExpertConfig {
        ablation: Ablation::RepulsionOnly,
        ..ExpertConfig::adaptive()
    };
    let mut env = SwarmEnv::new(sc, 0).unwrap();
    env.reset(Some(0));
    let mut expert = Expert::new(ex, &env).unwrap();
    expert.record_plans(true);
    expert.act(&mut env).unwrap();
    assert!(expert.plans().unwrap().iter().all(|x| x.is_nan()));
}
