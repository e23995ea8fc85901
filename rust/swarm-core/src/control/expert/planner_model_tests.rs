//! The adaptive fitness's tracking model (`settle_steps`) and subgroup separation
//! (`subgroup_separation_m`), by behaviour, on the paper scenario's formation (three diamonds
//! of ±3 m, 10 m apart along track: 4 m between neighbouring subgroups).

use nalgebra::Vector3;

use super::*;
use crate::config::{ObstaclesConfig, ScenarioConfig};
use crate::sensing::kalman::CvKalman;

/// Each filter's estimate of this step as its turning prediction's anchor (no dropout).
pub(super) fn anchors(w: &World) -> Vec<TurnAnchor> {
    w.filters
        .iter()
        .map(|f| TurnAnchor::at(f.position(), f.velocity()))
        .collect()
}

fn world(obstacles: Vec<Vector3<f64>>) -> (World, Dims) {
    let sc = ScenarioConfig {
        obstacles: ObstaclesConfig::Explicit { obstacles: vec![] },
        ..ScenarioConfig::paper()
    };
    let mut w = World::new(sc.clone(), 0);
    w.filters = obstacles
        .into_iter()
        .map(|p| CvKalman::new(p, sc.ts, 0.5, 0.05, 0.1))
        .collect();
    let d = Dims::of(&sc);
    (w, d)
}

/// The planner holding `plan` (3·G; adopted at step 0, so the ramps start at no shift) and
/// the fitness it builds in world `w` (every estimate in the zone, no manoeuvre, no turn),
/// or None when there is nothing to penalise.
fn built(ex: &ExpertConfig, w: &World, d: Dims, plan: &[f64]) -> Option<(AnyPlanner, Search)> {
    let n_obs = w.filters.len();
    let (mut planner, mut s) = AnyPlanner::new(ex, d, n_obs.max(1));
    if let AnyPlanner::Adaptive(p) = &mut planner {
        p.adopt(0, plan);
    }
    let in_zone = vec![true; n_obs];
    let acc = vec![Vector3::zeros(); n_obs];
    let turn = vec![0.0; n_obs];
    let sit = Situation {
        cfg: ex,
        w,
        k: 0,
        climb: 0.0,
        in_zone: &in_zone,
        delay: 0,
        accel: &acc,
        turn: &turn,
        anchor: &anchors(w),
    };
    let has_terms = planner.build_terms(&sit, &mut s);
    has_terms.then_some((planner, s))
}

/// The fitness's penalty of the plan `plan` (see [`built`]) in world `w`.
fn plan_penalty_of(ex: &ExpertConfig, w: &World, d: Dims, plan: &[f64]) -> f64 {
    match built(ex, w, d, plan) {
        Some((planner, mut s)) => planner.plan_penalty(ex, &mut s),
        None => 0.0,
    }
}

fn shift_front_x(x: f64) -> Vec<f64> {
    let mut p = vec![0.0; 9];
    p[0] = x;
    p
}

#[test]
fn separation_penalises_a_subgroup_moved_into_its_neighbour() {
    let (w, d) = world(vec![]);
    // The geometry the numbers below rely on: the front subgroup's rear drone is 4 m ahead
    // of the middle subgroup's front drone.
    let t = w.time();
    let gap = (0..4)
        .flat_map(|a| (4..8).map(move |b| (a, b)))
        .map(|(a, b)| (w.formation.slot(a, t) - w.formation.slot(b, t)).norm())
        .fold(f64::INFINITY, f64::min);
    assert!((gap - 4.0).abs() < 1e-9, "nominal gap {gap}");
    let on = ExpertConfig::adaptive();
    assert_eq!(on.subgroup_separation_m, 2.5);
    let off = ExpertConfig {
        subgroup_separation_m: 0.0,
        ..on.clone()
    };
    assert_eq!(plan_penalty_of(&on, &w, d, &[0.0; 9]), 0.0);
    // Back 1 m: 3 m left, ≥ d_sep. Back 3 m: 1 m left. Back 7 m: the ramp passes through.
    assert_eq!(plan_penalty_of(&on, &w, d, &shift_front_x(-1.0)), 0.0);
    let close = plan_penalty_of(&on, &w, d, &shift_front_x(-3.0));
    let through = plan_penalty_of(&on, &w, d, &shift_front_x(-7.0));
    // W·(2.5 − 1)² for the one pair within d_sep.
    assert!((close - 1000.0 * 1.5f64.powi(2)).abs() < 1e-6, "{close}");
    assert!(through > close, "{through} vs {close}");
    // Moving away, or all subgroups together, keeps the spacing.
    assert_eq!(plan_penalty_of(&on, &w, d, &shift_front_x(5.0)), 0.0);
    let together = [-5.0, 2.0, 1.0, -5.0, 2.0, 1.0, -5.0, 2.0, 1.0];
    assert_eq!(plan_penalty_of(&on, &w, d, &together), 0.0);
    // Off: no term.
    assert_eq!(plan_penalty_of(&off, &w, d, &shift_front_x(-7.0)), 0.0);
}

#[test]
fn the_settling_model_carries_the_drones_velocity() {
    // Drone 0 climbs at 4 m/s relative to its slot. An estimate waits 3.4 m above where its
    // slot will be 0.6 s ahead (every other drone passes ≥ 3.4 m below it): the legacy model (the error decays, the
    // velocity is ignored) keeps 3.4 m > d_min; the settling model sees the drift (≈ 1.2 m
    // at its peak with N_s = 20) and penalises the no-shift plan.
    let (mut w, d) = world(vec![]);
    w.vel[0] += Vector3::new(0.0, 0.0, 4.0);
    let t = w.time();
    let p = w.formation.slot(0, t + 0.6) + Vector3::new(0.0, 0.0, 3.4);
    w.filters = vec![CvKalman::new(p, w.cfg.ts, 0.5, 0.05, 0.1)];
    let legacy = ExpertConfig::adaptive_legacy();
    let settle = ExpertConfig {
        settle_steps: 20,
        ..legacy.clone()
    };
    assert_eq!(plan_penalty_of(&legacy, &w, d, &[0.0; 9]), 0.0);
    assert!(plan_penalty_of(&settle, &w, d, &[0.0; 9]) > 0.0);
    // Drifting the other way, the settling model keeps clear too.
    w.vel[0] -= Vector3::new(0.0, 0.0, 8.0);
    assert_eq!(plan_penalty_of(&settle, &w, d, &[0.0; 9]), 0.0);
}

#[test]
fn the_settling_profile_is_a_hermite_basis() {
    for n in [1usize, 10, 20] {
        let (h00, h10, h01) = settle_profile(0, n);
        assert_eq!((h00, h10, h01), (1.0, 0.0, 0.0));
        assert_eq!(settle_profile(n, n), (0.0, 0.0, 1.0));
        assert_eq!(settle_profile(3 * n, n), (0.0, 0.0, 1.0));
        for l in 0..=n {
            let (a, _, c) = settle_profile(l, n);
            assert!((a + c - 1.0).abs() < 1e-12);
            assert!((0.0..=1.0).contains(&c));
        }
    }
}

/// A filter that has tracked a point moving at `v` to end at `p` (m, m/s).
fn moving_estimate(p: Vector3<f64>, v: Vector3<f64>, ts: f64) -> CvKalman {
    let n = 40;
    let start = p - v * (n as f64 * ts);
    let mut f = CvKalman::new(start, ts, 0.5, 0.05, 0.1);
    for k in 1..=n {
        f.step(start + v * (k as f64 * ts));
    }
    f
}

/// The fitness's penalty of `plan`, culled and reference, with turn rates `turn` from the
/// anchors `anchor` (None: this step's estimates).
fn both(
    ex: &ExpertConfig,
    w: &World,
    d: Dims,
    plan: &[f64],
    turn: &[f64],
    anchor: Option<&[TurnAnchor]>,
) -> (f64, f64) {
    let n_obs = w.filters.len();
    let mut out = [0.0; 2];
    for (slot, reference) in out.iter_mut().zip([false, true]) {
        let (mut planner, mut s) = AnyPlanner::new(ex, d, n_obs.max(1));
        s.reference = reference;
        let in_zone = vec![true; n_obs];
        let acc = vec![Vector3::zeros(); n_obs];
        let own = anchors(w);
        let sit = Situation {
            cfg: ex,
            w,
            k: 0,
            climb: 0.0,
            in_zone: &in_zone,
            delay: 1,
            accel: &acc,
            turn,
            anchor: anchor.unwrap_or(&own),
        };
        // The terms are built for the plan held now (the ramps start at 0).
        if let AnyPlanner::Adaptive(p) = &mut planner {
            p.adopt(0, &[0.0; 9]);
        }
        if planner.build_terms(&sit, &mut s) {
            let f = Fitness::<AdaptivePlanner>::new(
                ex, &s.terms, &s.base, &s.sep, plan, 0.0, reference,
            );
            let mut delta = vec![0.0; 9];
            *slot = f.penalty(plan, &mut delta, 0.0, f64::INFINITY);
        }
    }
    (out[0], out[1])
}

/// The culling with the settling model and turning predictions keeps every term that can be
/// non-zero: obstacles placed around the culling radius of drones drifting fast, random
/// turn rates, and candidate plans across the whole box (corners included) give the same
/// penalty, bit for bit, as the reference without culling. Half the trials have tiny shift
/// bounds and no margins, so the culling radius is ≈ d_min and the Hermite path's slack in
/// it decides (with the default bounds the radius d_min + smax is only reached at r = 1,
/// l ≥ N_s, where the chords are exact). A third of the trials predict from an anchor that
/// has coasted through a dropout (lag 1–15 steps, its state off the filter's).
#[test]
fn culling_is_exact_with_settling_and_turning_predictions() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let wide = ExpertConfig {
        turn_prediction: true,
        ..ExpertConfig::adaptive()
    };
    // Tiny shift bounds and no margins: the reach is ≈ d_min, so the slack decides.
    let tight = ExpertConfig {
        shift_bound_xy_m: 1e-3,
        shift_bounds_z_m: [0.0, 1e-3],
        uncertainty_margin_sigmas: 0.0,
        manoeuvre_margin_gain: 0.0,
        ..wide.clone()
    };
    let (mut nonzero, mut trials) = (0, 0);
    for trial in 0..800 {
        let ex = if trial % 2 == 0 { &wide } else { &tight };
        let (lo, hi) = {
            let mut lo = vec![0.0; 9];
            let mut hi = vec![0.0; 9];
            AdaptivePlanner::bounds(ex, &mut lo, &mut hi);
            (lo, hi)
        };
        let near = if trial % 2 == 0 { 8.0..20.0 } else { 0.5..6.0 };
        let (mut w, d) = world(vec![]);
        for i in 0..w.n_drones() {
            w.vel[i] += Vector3::new(
                rng.random_range(-8.0..8.0),
                rng.random_range(-8.0..8.0),
                rng.random_range(-3.0..3.0),
            );
        }
        let t = w.time();
        let i = rng.random_range(0..w.n_drones());
        let l = rng.random_range(1..=ex.prediction_steps) as f64;
        let dir = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.3..0.3),
        )
        .normalize();
        let p = w.formation.slot(i, t + l * w.cfg.ts) + dir * rng.random_range(near);
        let v = Vector3::new(
            rng.random_range(-15.0..15.0),
            rng.random_range(-15.0..15.0),
            0.0,
        );
        w.filters = vec![moving_estimate(p, v, w.cfg.ts)];
        let turn = [rng.random_range(-0.6..0.6)];
        let coasted = (trial % 3 == 0).then(|| {
            let lag = rng.random_range(1..=15);
            [TurnAnchor {
                pos: p - v * (lag as f64 * w.cfg.ts)
                    + Vector3::new(
                        rng.random_range(-2.0..2.0),
                        rng.random_range(-2.0..2.0),
                        0.0,
                    ),
                vel: super::super::turn::rotate_xy(v, rng.random_range(-0.5..0.5)),
                lag,
            }]
        });
        for _ in 0..40 {
            let plan: Vec<f64> = (0..9)
                .map(|c| match rng.random_range(0..4) {
                    0 => lo[c],
                    1 => hi[c],
                    _ => rng.random_range(lo[c]..=hi[c]),
                })
                .collect();
            let (culled, reference) =
                both(ex, &w, d, &plan, &turn, coasted.as_ref().map(|a| &a[..]));
            assert_eq!(
                culled.to_bits(),
                reference.to_bits(),
                "{culled} vs {reference}"
            );
            trials += 1;
            nonzero += usize::from(reference > 0.0);
        }
    }
    assert!(
        nonzero > trials / 20,
        "too few penalised plans: {nonzero} of {trials}"
    );
}

/// The plan-consistency cost: κ·Σ_g ‖Δc_g − held_g‖² (z weighted like the shift cost) on
/// top of the fitness, in the joint and the per-subgroup value, and nothing with κ = 0.
#[test]
fn consistency_cost_is_the_weighted_change_from_the_held_plan() {
    let (w, d) = world(vec![Vector3::new(20.0, 0.0, 10.0)]);
    let ex = ExpertConfig {
        vertical_cost_weight: 2.0,
        ..ExpertConfig::adaptive()
    };
    let held = [1.0, -2.0, 0.5, 0.0, 0.0, 0.0, -3.0, 4.0, 2.0];
    let (_, s) = built(&ex, &w, d, &held).expect("the estimate is within reach");
    let x = [2.0, 1.0, 3.0, -1.0, 0.5, 0.0, -3.0, 4.0, 0.0];
    // Σ: (1² + 3² + 2·2.5²) + (1² + 0.5² + 0) + (0 + 0 + 2·2²).
    let change = (1.0 + 9.0 + 12.5) + 1.25 + 8.0;
    let mut delta = vec![0.0; 9];
    let f0 = Fitness::<AdaptivePlanner>::new(&ex, &s.terms, &s.base, &s.sep, &held, 0.0, false);
    let f3 = Fitness::<AdaptivePlanner>::new(&ex, &s.terms, &s.base, &s.sep, &held, 3.0, false);
    let (v0, v3) = (
        f0.value(&x, &mut delta, f64::INFINITY),
        f3.value(&x, &mut delta, f64::INFINITY),
    );
    assert!(
        v0 > AdaptivePlanner::shift_cost(&x, 2.0),
        "a penalised candidate"
    );
    assert!((v3 - v0 - 3.0 * change).abs() < 1e-9 * v3, "{v3} − {v0}");
    // Per subgroup: subgroup 0's part.
    let (g0, g3) = (
        f0.group_value(0, &x[..3], f64::INFINITY),
        f3.group_value(0, &x[..3], f64::INFINITY),
    );
    assert!((g3 - g0 - 3.0 * 22.5).abs() < 1e-9 * g3, "{g3} − {g0}");
    // The held plan itself costs nothing more.
    let (h0, h3) = (
        f0.value(&held, &mut delta, f64::INFINITY),
        f3.value(&held, &mut delta, f64::INFINITY),
    );
    assert_eq!(h0, h3);
}
