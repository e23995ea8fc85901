//! Per-episode metrics that need no controller (SPEC §5). Accumulated step by step in O(1)
//! memory per step; the expert adds its own (PSO runs, timing) on top.

use serde::{Deserialize, Serialize};

/// The figures of one episode. Distances in m, times in s.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct EpisodeMetrics {
    /// Steps simulated.
    pub steps: usize,
    /// Min over steps, live drones and obstacles of the 3-D distance to the true obstacle
    /// position, sampled at the control steps (∞ → reported as `null` when no obstacle).
    pub min_obstacle_distance_m: f64,
    /// The same, as the exact closest approach between steps.
    pub min_obstacle_distance_continuous_m: f64,
    /// Min over steps of the distance between two live drones (sampled).
    pub min_interdrone_distance_m: f64,
    /// Drones that touched an obstacle (continuous distance < r).
    pub obstacle_collisions: usize,
    /// Drones that touched another drone (continuous distance < drone_collision_distance_m).
    pub drone_collisions: usize,
    /// Drones that left bounds (too far from their slot, or below min altitude).
    pub out_of_bounds: usize,
    /// obstacle_collisions + drone_collisions.
    pub collisions: usize,
    /// RMS over steps and live drones of the distance to the nominal slot.
    pub formation_rms_m: f64,
    /// RMS over the live drones at the last step.
    pub final_formation_rms_m: f64,
    /// Max over steps and live drones of |z − z_slot|.
    pub max_altitude_excursion_m: f64,
    /// RMS error of the filters' horizon-end predictions against the truth N_h steps later.
    pub kf_prediction_rmse_m: f64,
    /// Drones alive at the end.
    pub survivors: usize,
    /// Sum over the episode of every drone's reward, divided by N (the mean agent return).
    pub mean_agent_return: f64,
    /// Per obstacle (spawn order): min over the episode of the continuous closest approach
    /// to any live drone, m.
    #[serde(default)]
    pub obstacle_min_distance_continuous_m: Vec<f64>,
    /// Per obstacle: start of its encounter, s (`None`: it never entered the conflict zone).
    /// The conflict zone of an obstacle is the set of steps at which some live drone is
    /// within `encounter_radius_m` (horizontal) of the obstacle's filter estimate — the
    /// expert's trigger test with its default d_trig = 22 m, evaluated whoever flies.
    #[serde(default)]
    pub encounter_start_s: Vec<Option<f64>>,
    /// Per obstacle: encounter time, s, from the first step in the conflict zone to the
    /// first step it is clear after its last step in the zone (an obstacle leaving and
    /// re-entering is one encounter; `None`: never in the zone). The paper's 2.70 s
    /// "avoidance time" is of this kind; an encounter still open at the end is measured to
    /// the end ([`encounter_unfinished`](Self::encounter_unfinished)).
    #[serde(default)]
    pub encounter_time_s: Vec<Option<f64>>,
    /// Per obstacle: the encounter was still open at the last step.
    #[serde(default)]
    pub encounter_unfinished: Vec<bool>,
    /// Per obstacle: PSO runs of the controller at the steps of its encounter (`None`: no
    /// controller reported, or no encounter). Runs are attributed by time: a run during two
    /// overlapping encounters counts for both. Paper: 11.
    #[serde(default)]
    pub encounter_pso_runs: Vec<Option<usize>>,
    /// Mean of the encounter times over the obstacles that had one, s.
    #[serde(default)]
    pub mean_encounter_time_s: Option<f64>,
    /// Mean of the encounter PSO runs over the obstacles that had an encounter.
    #[serde(default)]
    pub mean_encounter_pso_runs: Option<f64>,
    /// Tracking figures (`range_bearing` sensing; `None` with labelled `position`
    /// measurements, where filter j is obstacle j by construction).
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub tracking: Option<TrackingMetrics>,
    /// The controller's figures, when a controller (the expert) drove the episode.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerMetrics>,
}

/// How well the confirmed tracks followed the truth over an episode (`range_bearing`).
///
/// Per step, the obstacles in the surveillance region (within the sensor's `max_range_m` of
/// a live drone) are matched to the confirmed tracks by GOSPA ([`crate::sensing::gospa`],
/// c = [`GOSPA_CUTOFF_M`], p = 2, α = 2); the figures below are built on that matching.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TrackingMetrics {
    /// Mean over steps of the GOSPA distance, m.
    pub gospa_m: f64,
    /// Mean over steps of its localisation part, (Σ d²/n_matched)^(1/2) pooled, m.
    pub gospa_localisation_m: f64,
    /// Mean over steps of the obstacles in the region with no track within c.
    pub missed_targets_per_step: f64,
    /// Mean over steps of the confirmed tracks matched to no obstacle.
    pub false_tracks_per_step: f64,
    /// Times an obstacle's matched track changed from one id to another.
    pub id_switches: usize,
    /// Mean over obstacles of the time from the first detection of it (by any drone) to the
    /// first step it is matched to a confirmed track, s (`None`: none was both).
    pub track_latency_s: Option<f64>,
}

/// GOSPA cut-off c, m: a track farther than this from an obstacle is no track of it.
pub const GOSPA_CUTOFF_M: f64 = 5.0;

/// Running sums behind [`TrackingMetrics`].
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TrackingAcc {
    steps: usize,
    gospa_sum: f64,
    loc_sq: f64,
    loc_n: usize,
    missed: usize,
    false_tracks: usize,
    id_switches: usize,
    /// Per obstacle: the id of its last matched track, its first detection step and the
    /// first step it was matched.
    last_id: Vec<Option<u64>>,
    first_detected: Vec<Option<usize>>,
    first_tracked: Vec<Option<usize>>,
}

impl TrackingAcc {
    pub fn new(n_obstacles: usize) -> Self {
        Self {
            last_id: vec![None; n_obstacles],
            first_detected: vec![None; n_obstacles],
            first_tracked: vec![None; n_obstacles],
            ..Default::default()
        }
    }

    /// Books step `k`: its GOSPA, and `matched[j]`, the id of obstacle j's track (None:
    /// unmatched or outside the region); `detected` lists the obstacles detected this step.
    pub fn record(
        &mut self,
        k: usize,
        g: &crate::sensing::gospa::Gospa,
        matched: &[Option<u64>],
        detected: impl Iterator<Item = usize>,
    ) {
        self.steps += 1;
        self.gospa_sum += g.distance;
        self.loc_sq += g.localisation;
        self.loc_n += g.assignment.iter().flatten().count();
        self.missed += g.missed;
        self.false_tracks += g.false_tracks;
        for j in detected {
            if let Some(f) = self.first_detected.get_mut(j) {
                f.get_or_insert(k);
            }
        }
        for (j, id) in matched.iter().enumerate() {
            let Some(id) = *id else { continue };
            if self.last_id[j].is_some_and(|l| l != id) {
                self.id_switches += 1;
            }
            self.last_id[j] = Some(id);
            if self.first_detected[j].is_some() {
                self.first_tracked[j].get_or_insert(k);
            }
        }
    }

    pub fn figures(&self, ts: f64) -> TrackingMetrics {
        let per = |x: usize| x as f64 / self.steps.max(1) as f64;
        let lat: Vec<f64> = self
            .first_detected
            .iter()
            .zip(&self.first_tracked)
            .filter_map(|(d, t)| Some((t.as_ref()? - d.as_ref()?) as f64 * ts))
            .collect();
        TrackingMetrics {
            gospa_m: self.gospa_sum / self.steps.max(1) as f64,
            gospa_localisation_m: rms(self.loc_sq, self.loc_n),
            missed_targets_per_step: per(self.missed),
            false_tracks_per_step: per(self.false_tracks),
            id_switches: self.id_switches,
            track_latency_s: (!lat.is_empty()).then(|| lat.iter().sum::<f64>() / lat.len() as f64),
        }
    }
}

/// What a controller reports about an episode (SPEC §5; filled by the expert).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ControllerMetrics {
    /// PSO runs (SPEC §4.1 schedule). Paper: 11.
    pub pso_runs: usize,
    /// MPC solves that did not report "solved" (u = 0 applied instead).
    pub mpc_fallbacks: usize,
    /// Avoidance periods, from a trigger onset to the end of the return to formation, s.
    pub avoidance_periods_s: Vec<f64>,
    /// True when the last period was still open at the end of the episode (it is included,
    /// measured to the end).
    pub avoidance_unfinished: bool,
    /// Mean of the periods, s (`None`: no trigger). Paper: 2.70 s.
    pub avoidance_time_s: Option<f64>,
    /// From the first trigger to the first step where a front drone's commanded vertical
    /// acceleration exceeds the threshold (0.5 m/s²), s (`None`: never). Paper: ≈ 0.
    pub response_delay_s: Option<f64>,
    /// Wall-clock time of one control step of the controller, µs (median, 95th percentile).
    pub control_step_us_median: f64,
    pub control_step_us_p95: f64,
    /// Per PSO run, µs.
    pub pso_us_median: f64,
    pub pso_us_p95: f64,
    /// Per MPC solve, µs.
    pub mpc_solve_us_median: f64,
    pub mpc_solve_us_p95: f64,
    /// A control step split into [PSO, all MPC solves, the rest], µs (median and p95 of
    /// each part over the steps; PSO is 0 on the steps without a run).
    pub step_split_us_median: [f64; 3],
    pub step_split_us_p95: [f64; 3],
}

impl ControllerMetrics {
    /// Zeroes the wall-clock figures (for comparing episodes, which must agree in all else).
    pub fn clear_timing(&mut self) {
        self.control_step_us_median = 0.0;
        self.control_step_us_p95 = 0.0;
        self.pso_us_median = 0.0;
        self.pso_us_p95 = 0.0;
        self.mpc_solve_us_median = 0.0;
        self.mpc_solve_us_p95 = 0.0;
        self.step_split_us_median = [0.0; 3];
        self.step_split_us_p95 = [0.0; 3];
    }
}

/// Raw per-episode data a controller writes into the env (reset with the episode).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ControllerReport {
    pub active: bool,
    pub pso_runs: usize,
    pub mpc_fallbacks: usize,
    pub periods_s: Vec<f64>,
    pub period_start_k: Option<usize>,
    pub first_trigger_k: Option<usize>,
    pub response_k: Option<usize>,
    pub step_us: Vec<f64>,
    pub pso_us: Vec<f64>,
    pub mpc_us: Vec<f64>,
    /// Per control step: [PSO, MPC total, rest], µs.
    pub step_split_us: Vec<[f64; 3]>,
}

impl ControllerReport {
    /// Empties the report for a new episode, keeping the allocations.
    pub fn clear(&mut self) {
        self.active = false;
        self.pso_runs = 0;
        self.mpc_fallbacks = 0;
        self.periods_s.clear();
        self.period_start_k = None;
        self.first_trigger_k = None;
        self.response_k = None;
        self.step_us.clear();
        self.pso_us.clear();
        self.mpc_us.clear();
        self.step_split_us.clear();
    }

    /// The figures at step `k` (an open period is measured up to `k`).
    pub fn snapshot(&self, k: usize, ts: f64) -> ControllerMetrics {
        let mut periods = self.periods_s.clone();
        let unfinished = self.period_start_k.is_some();
        if let Some(s) = self.period_start_k {
            periods.push((k - s) as f64 * ts);
        }
        let mean = if periods.is_empty() {
            None
        } else {
            Some(periods.iter().sum::<f64>() / periods.len() as f64)
        };
        let delay = match (self.first_trigger_k, self.response_k) {
            (Some(a), Some(b)) => Some((b - a) as f64 * ts),
            _ => None,
        };
        let (sm, sp) = percentiles(&self.step_us);
        let (pm, pp) = percentiles(&self.pso_us);
        let (mm, mp) = percentiles(&self.mpc_us);
        let mut split_med = [0.0; 3];
        let mut split_p95 = [0.0; 3];
        for c in 0..3 {
            let col: Vec<f64> = self.step_split_us.iter().map(|s| s[c]).collect();
            (split_med[c], split_p95[c]) = percentiles(&col);
        }
        ControllerMetrics {
            pso_runs: self.pso_runs,
            mpc_fallbacks: self.mpc_fallbacks,
            avoidance_periods_s: periods,
            avoidance_unfinished: unfinished,
            avoidance_time_s: mean,
            response_delay_s: delay,
            control_step_us_median: sm,
            control_step_us_p95: sp,
            pso_us_median: pm,
            pso_us_p95: pp,
            mpc_solve_us_median: mm,
            mpc_solve_us_p95: mp,
            step_split_us_median: split_med,
            step_split_us_p95: split_p95,
        }
    }
}

/// (median, 95th percentile) by nearest rank; (0, 0) when empty.
pub fn percentiles(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    (at(0.5), at(0.95))
}

/// Per-obstacle running figures of its encounter.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct EncounterAcc {
    /// Min continuous distance to any live drone so far, m.
    pub min_continuous_m: f64,
    /// First and last step in the conflict zone.
    pub first_k: Option<usize>,
    pub last_k: Option<usize>,
}

/// Running sums behind [`EpisodeMetrics`].
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct MetricsAccumulator {
    pub m: EpisodeMetrics,
    form_sq: f64,
    form_n: usize,
    kf_sq: f64,
    kf_n: usize,
    #[serde(default)]
    encounters: Vec<EncounterAcc>,
    /// (step, runs) of the controller's PSO runs, in step order.
    #[serde(default)]
    pso_events: Vec<(usize, usize)>,
    /// The controller's PSO run counter as last seen.
    #[serde(default)]
    pso_seen: usize,
    /// Last step recorded.
    #[serde(default)]
    k: usize,
    /// The tracking figures' sums (`range_bearing` sensing only).
    #[serde(default)]
    pub tracking: Option<TrackingAcc>,
}

impl MetricsAccumulator {
    pub fn new() -> Self {
        Self {
            m: EpisodeMetrics {
                min_obstacle_distance_m: f64::INFINITY,
                min_obstacle_distance_continuous_m: f64::INFINITY,
                min_interdrone_distance_m: f64::INFINITY,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    /// An accumulator for an episode with `n_obstacles` obstacles (per-encounter figures).
    pub fn with_obstacles(n_obstacles: usize) -> Self {
        let mut a = Self::new();
        a.encounters = vec![
            EncounterAcc {
                min_continuous_m: f64::INFINITY,
                ..Default::default()
            };
            n_obstacles
        ];
        a
    }

    /// A drone's distance to obstacle `j`: sampled at the step and continuous over it, m.
    #[inline]
    pub fn obstacle_distance(&mut self, j: usize, sampled: f64, continuous: f64) {
        self.m.min_obstacle_distance_m = self.m.min_obstacle_distance_m.min(sampled);
        self.m.min_obstacle_distance_continuous_m =
            self.m.min_obstacle_distance_continuous_m.min(continuous);
        if let Some(e) = self.encounters.get_mut(j) {
            e.min_continuous_m = e.min_continuous_m.min(continuous);
        }
    }

    /// The smallest continuous distance (m) of obstacle `j` to any drone so far (∞ before the
    /// first step); the all-obstacle minimum when `j` has no per-obstacle record.
    #[inline]
    pub fn obstacle_min_continuous(&self, j: usize) -> f64 {
        self.encounters
            .get(j)
            .map_or(self.m.min_obstacle_distance_continuous_m, |e| {
                e.min_continuous_m
            })
    }

    /// Records at step `k` whether obstacle `j` is in the conflict zone.
    #[inline]
    pub fn conflict_zone(&mut self, j: usize, k: usize, inside: bool) {
        self.k = k;
        if let (true, Some(e)) = (inside, self.encounters.get_mut(j)) {
            e.first_k.get_or_insert(k);
            e.last_k = Some(k);
        }
    }

    /// The controller's total PSO run count before the step from `k` is applied; the runs
    /// since the last call are attributed to step `k`.
    #[inline]
    pub fn pso_runs_seen(&mut self, k: usize, total: usize) {
        if total > self.pso_seen {
            self.pso_events.push((k, total - self.pso_seen));
        }
        self.pso_seen = total;
    }

    /// Writes the per-encounter figures into `m` (`controller`: whether PSO counts apply).
    fn encounter_figures(&self, m: &mut EpisodeMetrics, ts: f64, controller: bool) {
        let n = self.encounters.len();
        m.obstacle_min_distance_continuous_m =
            self.encounters.iter().map(|e| e.min_continuous_m).collect();
        m.encounter_start_s = Vec::with_capacity(n);
        m.encounter_time_s = Vec::with_capacity(n);
        m.encounter_unfinished = Vec::with_capacity(n);
        m.encounter_pso_runs = Vec::with_capacity(n);
        let (mut t_sum, mut r_sum, mut cnt) = (0.0, 0usize, 0usize);
        for e in &self.encounters {
            let (Some(a), Some(b)) = (e.first_k, e.last_k) else {
                m.encounter_start_s.push(None);
                m.encounter_time_s.push(None);
                m.encounter_unfinished.push(false);
                m.encounter_pso_runs.push(None);
                continue;
            };
            let open = b == self.k;
            let clear = if open { self.k } else { b + 1 };
            let t = (clear - a) as f64 * ts;
            let runs: usize = self
                .pso_events
                .iter()
                .filter(|(k, _)| (a..clear.max(a + 1)).contains(k))
                .map(|(_, r)| r)
                .sum();
            m.encounter_start_s.push(Some(a as f64 * ts));
            m.encounter_time_s.push(Some(t));
            m.encounter_unfinished.push(open);
            m.encounter_pso_runs.push(controller.then_some(runs));
            t_sum += t;
            r_sum += runs;
            cnt += 1;
        }
        m.mean_encounter_time_s = (cnt > 0).then(|| t_sum / cnt as f64);
        m.mean_encounter_pso_runs = (cnt > 0 && controller).then(|| r_sum as f64 / cnt as f64);
    }

    #[inline]
    pub fn interdrone_distance(&mut self, d: f64) {
        self.m.min_interdrone_distance_m = self.m.min_interdrone_distance_m.min(d);
    }

    #[inline]
    pub fn formation_error(&mut self, err: f64, dz: f64) {
        self.form_sq += err * err;
        self.form_n += 1;
        self.m.max_altitude_excursion_m = self.m.max_altitude_excursion_m.max(dz.abs());
    }

    #[inline]
    pub fn prediction_error(&mut self, err: f64) {
        self.kf_sq += err * err;
        self.kf_n += 1;
    }

    /// The figures so far (without controller figures; see [`ControllerReport`]); `ts` is
    /// the step (s) and `controller` says whether a controller reported PSO runs.
    pub fn snapshot(&self, ts: f64, controller: bool) -> EpisodeMetrics {
        let mut m = self.m.clone();
        self.encounter_figures(&mut m, ts, controller);
        m.collisions = m.obstacle_collisions + m.drone_collisions;
        m.formation_rms_m = rms(self.form_sq, self.form_n);
        m.kf_prediction_rmse_m = rms(self.kf_sq, self.kf_n);
        m.tracking = self.tracking.as_ref().map(|t| t.figures(ts));
        m
    }
}

fn rms(s: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}
