//! Bit-identity of the expert's closed loop with either MPC backend across refactors.
//!
//! `fixtures/expert_traces_clarabel.txt` was recorded with the code of main at commit
//! `da9f1d3` (before the solver interface, the PSO fitness rewrite and the `Planner`
//! refactor) by this test's recording mode (`SWARM_RECORD_EXPERT_FIXTURE=clarabel`). Each line
//! is one episode: a name, then an FNV-1a hash over the bit patterns of every traced f64 (drone
//! positions, applied accelerations, commanded shifts, obstacle estimates, min distances) and
//! of the phase / PSO flags, then the controller-independent metrics and the PSO/fallback
//! counts. Any change of a single bit in any step of any of these episodes fails the test.
//! Timing figures are excluded (they are wall-clock).
//!
//! `fixtures/expert_traces_fast.txt` is the same set of episodes with the fast backend,
//! recorded at main `68a55e1` (before the PSO culling, the batched PSO draws and the per-step
//! report) with `SWARM_RECORD_EXPERT_FIXTURE=fast`.

use swarm_core::control::expert::{run_episode, Ablation, Expert, ExpertConfig, Trace};
use swarm_core::control::mpc::MpcSolverKind;
use swarm_core::{ScenarioConfig, SwarmEnv};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/expert_traces_clarabel.txt"
);
const FIXTURE_FAST: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/expert_traces_fast.txt"
);

struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Self(0xcbf29ce484222325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x100000001b3);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// `ex` with the MPC backend `kind` (the field only exists after the solver interface was
/// added; the Clarabel recording at `da9f1d3` used the only solver there was).
fn with_backend(mut ex: ExpertConfig, kind: MpcSolverKind) -> ExpertConfig {
    ex.mpc_solver = kind;
    ex
}

fn cases() -> Vec<(String, ScenarioConfig, ExpertConfig, u64)> {
    let mut out = Vec::new();
    for seed in [0u64, 1] {
        out.push((
            format!("paper/paper/{seed}"),
            ScenarioConfig::paper(),
            ExpertConfig::paper(),
            seed,
        ));
        out.push((
            format!("paper/adaptive/{seed}"),
            ScenarioConfig::paper(),
            ExpertConfig::adaptive_legacy(),
            seed,
        ));
    }
    for seed in [0u64, 3, 7] {
        out.push((
            format!("random/paper/{seed}"),
            ScenarioConfig::random(),
            ExpertConfig::paper(),
            seed,
        ));
        out.push((
            format!("random/adaptive/{seed}"),
            ScenarioConfig::random(),
            ExpertConfig::adaptive_legacy(),
            seed,
        ));
    }
    for (name, ab) in [
        ("no_prediction", Ablation::NoPrediction),
        ("no_pso", Ablation::NoPso),
        ("repulsion_only", Ablation::RepulsionOnly),
    ] {
        let ex = ExpertConfig {
            ablation: ab,
            ..ExpertConfig::adaptive_legacy()
        };
        out.push((format!("random/{name}/5"), ScenarioConfig::random(), ex, 5));
    }
    out
}

fn line(
    name: &str,
    sc: ScenarioConfig,
    ex: ExpertConfig,
    seed: u64,
    kind: MpcSolverKind,
) -> String {
    let mut env = SwarmEnv::new(sc, seed).unwrap();
    env.reset(Some(seed));
    let mut expert = Expert::new(with_backend(ex, kind), &env).unwrap();
    let mut tr = Trace::default();
    run_episode(&mut env, &mut expert, Some(&mut tr)).unwrap();
    let mut h = Fnv::new();
    h.f64s(&tr.t);
    h.f64s(&tr.drones);
    h.f64s(&tr.accel);
    h.f64s(&tr.shift);
    h.f64s(&tr.estimates);
    h.f64s(&tr.min_obstacle_distance);
    h.bytes(&tr.phase);
    h.bytes(&tr.pso_ran.iter().map(|&b| b as u8).collect::<Vec<_>>());
    h.bytes(&tr.alive.iter().map(|&b| b as u8).collect::<Vec<_>>());
    let m = env.metrics();
    let c = m.controller.clone().unwrap();
    format!(
        "{name} {:016x} steps={} coll={} surv={} dmin={:e} rms={:e} pso_runs={} fallbacks={} periods={:?}",
        h.0,
        m.steps,
        m.collisions,
        m.survivors,
        m.min_obstacle_distance_continuous_m,
        m.formation_rms_m,
        c.pso_runs,
        c.mpc_fallbacks,
        c.avoidance_periods_s
    )
}

fn check_against(fixture: &str, kind: MpcSolverKind) {
    let lines: Vec<String> = cases()
        .into_iter()
        .map(|(n, sc, ex, s)| line(&n, sc, ex, s, kind))
        .collect();
    if std::env::var("SWARM_RECORD_EXPERT_FIXTURE").is_ok_and(|v| v == kind.name()) {
        std::fs::write(fixture, lines.join("\n") + "\n").unwrap();
        return;
    }
    let want = std::fs::read_to_string(fixture).expect("fixture present");
    let want: Vec<&str> = want.lines().collect();
    assert_eq!(want.len(), lines.len(), "number of recorded episodes");
    for (w, got) in want.iter().zip(&lines) {
        assert_eq!(*w, got.as_str());
    }
}

#[test]
fn clarabel_backend_traces_are_bit_identical_to_the_recording() {
    check_against(FIXTURE, MpcSolverKind::Clarabel);
}

#[test]
fn fast_backend_traces_are_bit_identical_to_the_recording() {
    check_against(FIXTURE_FAST, MpcSolverKind::Fast);
}
