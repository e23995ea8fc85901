//! The multi-target tracker of the range–bearing sensing ([`crate::config::TrackerConfig`]):
//! it fuses every drone's unlabelled scan into tracks, one constant-velocity Kalman filter
//! each (converted measurements: [`crate::sensing::sensor::Detection`] carries the world
//! position and its linearised covariance, so the filters stay linear and are the ones the
//! `position` sensing runs).
//!
//! One step: [`Tracker::begin_step`] predicts every track over Ts; [`Tracker::process_scan`]
//! takes one drone's scan — gating on the squared Mahalanobis distance of the innovation
//! (χ² with 3 degrees of freedom), then the global-nearest-neighbour association (the
//! assignment of least total distance, a track unassigned at the gate's cost, by
//! Kuhn–Munkres), an update per assigned pair (the standard form, [`CvKalman::update_standard`]),
//! and, from the measurements in no track's gate, tentative tracks ([`Initiation`]: by default
//! a pair of such measurements of consecutive steps within a velocity gate); the scans of the
//! step are processed one after another (sequential multi-sensor fusion). [`Tracker::end_step`]
//! books the hits: M-of-N confirmation, deletion of a tentative track that can no longer reach
//! M hits in its window and of a confirmed one after `max_coast_steps` steps without a hit,
//! and the deletion of the younger of two tracks whose states coincide (`merge_chi2`) or whose
//! positions are closer than `merge_distance_m`. With [`Confirmation::Score`] every scan
//! instead adds to each tentative track's score, a hit or a miss for each drone whose view
//! holds it ([`ScanOrigin`]), and the score decides.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{
    Confirmation, FilterConfig, Initiation, RangeBearingConfig, TrackerConfig,
    MAX_MERGE_DISTANCE_M, SCORE_MIN_CLUTTER_RATE,
};
use crate::sensing::assign::{assign_into, Workspace};
use crate::sensing::kalman::CvKalman;
use crate::sensing::sensor::{in_view, spherical, Detection};

/// Two tracks whose positions lie farther apart than this (squared, m²) are never merged:
/// [`Tracker::merge`]'s cheap bound before the distance and Mahalanobis tests.
const MERGE_DISTANCE_SQ: f64 = MAX_MERGE_DISTANCE_M * MAX_MERGE_DISTANCE_M;
/// Above this many tracks, [`Tracker::merge`] finds the close pairs by a sweep in x
/// (O(m log m) for spread-out tracks) instead of visiting all m(m − 1)/2.
const MERGE_SWEEP_ABOVE: usize = 48;

/// The pairs (a, b), a < b, of `points` (position, index a or b) no farther apart than
/// √[`MERGE_DISTANCE_SQ`], in lexicographic order, into `out`: by visiting every pair of
/// `points` in their order (which must then be by index), or, with `sweep`, by sorting them by
/// x and visiting only the pairs within that distance in x. Both give the same pairs.
fn close_pairs(points: &mut [(Vector3<f64>, usize)], sweep: bool, out: &mut Vec<(usize, usize)>) {
    out.clear();
    if !sweep {
        for (s, (pa, a)) in points.iter().enumerate() {
            for (pb, b) in &points[s + 1..] {
                if (pa - pb).norm_squared() <= MERGE_DISTANCE_SQ {
                    out.push((*a, *b));
                }
            }
        }
        return;
    }
    points.sort_unstable_by(|a, b| a.0.x.total_cmp(&b.0.x));
    for (s, (pa, a)) in points.iter().enumerate() {
        for (pb, b) in &points[s + 1..] {
            // ‖Δ‖² ≥ Δx² exactly (a rounded sum of non-negative terms), so a pair beyond the
            // slab is beyond the bound.
            let dx = pb.x - pa.x;
            if dx * dx > MERGE_DISTANCE_SQ {
                break;
            }
            if (pa - pb).norm_squared() <= MERGE_DISTANCE_SQ {
                out.push(((*a).min(*b), (*a).max(*b)));
            }
        }
    }
    out.sort_unstable();
}

/// One track.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Track {
    /// Unique within the episode, in order of creation.
    pub id: u64,
    pub filter: CvKalman,
    /// True once confirmed (M of the last N steps had a hit); stays so until deleted.
    pub confirmed: bool,
    /// Bit t: a hit t steps ago (bit 0: this step).
    hits: u32,
    /// Steps the track has been booked (1 after its first step).
    age: usize,
    /// Consecutive steps without a hit.
    pub misses: usize,
    /// A measurement updated it in the current step.
    pub hit_now: bool,
    /// The step it was created at.
    pub born_k: usize,
    /// With [`Confirmation::Score`]: the track score (log-likelihood ratio, nats), frozen once
    /// the track is confirmed; 0 under M-of-N.
    #[serde(default)]
    pub score: f64,
}

/// Where a scan was made from: the scanning drone's sensor, position (world frame, m) and
/// the heading its view is centred on (rad; any value for an all-round sensor), for
/// [`Confirmation::Score`]'s misses.
#[derive(Clone, Copy, Debug)]
pub struct ScanOrigin<'a> {
    pub sensor: TrackedSensor<'a>,
    pub pos: Vector3<f64>,
    pub yaw: f64,
}

/// A sensor as the tracker sees it: its configuration and the [`Confirmation::Score`] terms
/// every scan of it shares, worked out once (build it once per step, as the
/// [`crate::sensing::sensor::Scanner`]).
#[derive(Clone, Copy, Debug)]
pub struct TrackedSensor<'a> {
    pub cfg: &'a RangeBearingConfig,
    terms: ScoreTerms,
}

impl<'a> TrackedSensor<'a> {
    pub fn new(cfg: &'a RangeBearingConfig) -> Self {
        Self {
            cfg,
            terms: ScoreTerms::of(cfg),
        }
    }
}

/// The per-scan terms of [`Confirmation::Score`] for one sensor.
#[derive(Clone, Copy, Debug)]
struct ScoreTerms {
    /// ln P_D − ln λ − (3/2) ln 2π: a hit's score before −½ ln|S| − ½ d².
    hit: f64,
    /// ln(1 − P_D): a miss's (the gate's 1 % of missed associations left out: ln(1 − P_D·P_G)
    /// would be −2.22 at the defaults instead of −2.30).
    miss: f64,
}

impl ScoreTerms {
    fn of(sensor: &RangeBearingConfig) -> Self {
        // The sensed volume: ∫ r² dr dα cos ε dε over the sector, m³.
        let volume = sensor.max_range_m.powi(3) / 3.0
            * (2.0 * sensor.half_azimuth_rad().min(std::f64::consts::PI))
            * (2.0
                * sensor
                    .half_elevation_rad()
                    .min(std::f64::consts::FRAC_PI_2)
                    .sin());
        let lambda = sensor.clutter_rate.max(SCORE_MIN_CLUTTER_RATE) / volume;
        // P_D is kept within [10⁻⁶, 1 − 10⁻⁶] so that both terms stay finite (with
        // `p_detect` 1 one miss adds −13.8 and so deletes).
        let pd = sensor.p_detect.clamp(1e-6, 1.0 - 1e-6);
        Self {
            hit: pd.ln() - lambda.ln() - 1.5 * std::f64::consts::TAU.ln(),
            miss: (1.0 - pd).ln(),
        }
    }
}

/// The extent of one scan's measurements: their bounding box (world frame, m) and the largest
/// trace of their covariances (m²), for [`ScanReach::out_of_reach`].
struct ScanReach {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    max_trace: f64,
}

impl ScanReach {
    fn of(dets: &[Detection]) -> Self {
        let mut r = ScanReach {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
            max_trace: f64::NEG_INFINITY,
        };
        for d in dets {
            r.lo = r.lo.inf(&d.z);
            r.hi = r.hi.sup(&d.z);
            r.max_trace = r.max_trace.max(d.cov.trace());
        }
        r
    }

    /// True when no measurement z of the scan can pass the gating bound
    /// ‖z − p‖² < gate·(trace_p + tr R_z) of a track at `p`: the squared distance from `p` to
    /// the bounding box is at least gate·(trace_p + max tr R). Exact in floating point, not
    /// only in real arithmetic: each coordinate's distance to the box is a correctly rounded
    /// difference with one operand moved towards `p`, so it is at most |z_i − p_i| as
    /// computed, and the squares are summed in `norm_squared`'s order, as for ‖z − p‖².
    fn out_of_reach(&self, p: &Vector3<f64>, gate: f64, trace_p: f64) -> bool {
        // Branch-free (the signs are data-dependent): at most one term is positive, as lo ≤ hi.
        // (A comparison, not `f64::max`: one `maxsd` each; a NaN difference counts as 0 in both.)
        let pos = |x: f64| if x > 0.0 { x } else { 0.0 };
        let gap = |i: usize| pos(self.lo[i] - p[i]) + pos(p[i] - self.hi[i]);
        Vector3::new(gap(0), gap(1), gap(2)).norm_squared() >= gate * (trace_p + self.max_trace)
    }
}

/// A measurement in no track's gate, held for [`Initiation::TwoPoint`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Candidate {
    /// Position and covariance of the measurement, world frame, m and m².
    pub z: Vector3<f64>,
    pub cov: Matrix3<f64>,
    /// The step it was measured at.
    pub k: usize,
}

/// The tracker's state (part of the world: pickled with it).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Tracker {
    pub tracks: Vec<Track>,
    /// Two-point initiation's candidates of the current step (empty with single-point).
    #[serde(default)]
    pub candidates: Vec<Candidate>,
    /// Those of the previous step, the ones this step's measurements may pair with, sorted by
    /// their x coordinate (a pairing search visits only the slab its gate can reach).
    #[serde(default)]
    pub previous: Vec<Candidate>,
    /// The largest covariance trace among `previous`, m².
    #[serde(default)]
    previous_max_trace: f64,
    next_id: u64,
    /// Buffers reused from scan to scan (no state: skipped by serde, equal in `==`).
    #[serde(skip)]
    scratch: Scratch,
}

/// [`Tracker::process_scan`]'s working memory.
#[derive(Clone, Debug, Default)]
struct Scratch {
    in_gate: Vec<bool>,
    taken: Vec<bool>,
    rows: Vec<usize>,
    d2: Vec<Option<f64>>,
    /// The tracks the scan's bounding box may reach (index, position m, trace of the
    /// position covariance m²) and the trace of each measurement's covariance, m².
    reachable: Vec<(usize, Vector3<f64>, f64)>,
    det_trace: Vec<f64>,
    /// The assignment's buffers and its result (the measurement of each row).
    assignment: Workspace,
    chosen: Vec<Option<usize>>,
    /// The measurements of the scan in no track's gate.
    fresh: Vec<usize>,
    /// With [`Confirmation::Score`]: the tracks a measurement of the current scan updated.
    updated: Vec<bool>,
    /// [`Tracker::merge`]'s: the tracks' positions and indices sorted by x, the pairs within
    /// [`MERGE_DISTANCE_SQ`] and the deleted tracks.
    order: Vec<(Vector3<f64>, usize)>,
    close: Vec<(usize, usize)>,
    dead: Vec<bool>,
}

impl PartialEq for Scratch {
    /// Scratch space carries no state: any two are equal.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Tracker {
    /// Forgets every track (a new episode).
    pub fn clear(&mut self) {
        self.tracks.clear();
        self.candidates.clear();
        self.previous.clear();
        self.previous_max_trace = 0.0;
        self.next_id = 0;
    }

    /// Time update of every track over one period.
    pub fn begin_step(&mut self) {
        for t in &mut self.tracks {
            t.filter.predict();
            t.hit_now = false;
        }
    }

    /// Associates and applies the scan `dets` made from `origin` (see the module doc),
    /// creating tentative tracks at step `k`.
    pub fn process_scan(
        &mut self,
        cfg: &TrackerConfig,
        filter: &FilterConfig,
        ts: f64,
        k: usize,
        origin: &ScanOrigin,
        dets: &[Detection],
    ) {
        let score = (cfg.confirmation == Confirmation::Score).then_some(origin.sensor.terms);
        let before = self.tracks.len();
        if let Some(terms) = score {
            self.scratch.updated.clear();
            self.scratch.updated.resize(before, false);
            if !dets.is_empty() {
                self.associate_scan(cfg, Some(terms), dets);
            }
            self.book_misses(cfg, terms, origin);
        } else if !dets.is_empty() {
            self.associate_scan(cfg, None, dets);
        }
        if !dets.is_empty() {
            self.initiate(cfg, filter, ts, k, dets);
        }
    }

    /// With [`Confirmation::Score`]: a miss for every tentative track, undecided and not
    /// updated by this scan, whose estimated position (predicted over the step, then updated
    /// by the step's earlier scans) lies in the view of `origin`.
    fn book_misses(&mut self, cfg: &TrackerConfig, terms: ScoreTerms, origin: &ScanOrigin) {
        let sensor = origin.sensor.cfg;
        for (t, &updated) in self.tracks.iter_mut().zip(&self.scratch.updated) {
            if t.confirmed || updated || t.score <= cfg.score_delete {
                continue;
            }
            let d = t.filter.position() - origin.pos;
            if d.norm() <= sensor.max_range_m && in_view(sensor, &spherical(&d), origin.yaw) {
                t.score += terms.miss;
            }
        }
    }

    /// Gating, assignment and updates of one scan (the tracks already held).
    fn associate_scan(
        &mut self,
        cfg: &TrackerConfig,
        terms: Option<ScoreTerms>,
        dets: &[Detection],
    ) {
        let scratch = &mut self.scratch;
        scratch.in_gate.clear();
        scratch.in_gate.resize(dets.len(), false);
        scratch.taken.clear();
        scratch.taken.resize(dets.len(), false);
        let reach = ScanReach::of(dets);
        // Confirmed tracks first, then the tentative ones with what is left: a tentative
        // track's large velocity uncertainty must not draw a confirmed target's measurements.
        // One test against the whole scan first: a track whose per-measurement bound (in
        // `associate`) fails for every measurement of the scan takes no part. Neither pass
        // moves the other's tracks, so one list serves both.
        scratch.reachable.clear();
        for (ti, t) in self.tracks.iter().enumerate() {
            // A tentative track whose score fell to the deletion threshold is decided: it
            // takes no measurement (one that would have gone to it may start a candidate)
            // and goes at the end of the step, holding its `max_tracks` slot until then.
            if terms.is_some() && !t.confirmed && t.score <= cfg.score_delete {
                continue;
            }
            let p = t.filter.position();
            let c = t.filter.covariance();
            let trace_p = c[(0, 0)] + c[(1, 1)] + c[(2, 2)];
            if !reach.out_of_reach(&p, cfg.gate_chi2, trace_p) {
                scratch.reachable.push((ti, p, trace_p));
            }
        }
        scratch.det_trace.clear();
        scratch.det_trace.extend(dets.iter().map(|d| d.cov.trace()));
        for confirmed in [true, false] {
            associate(&mut self.tracks, cfg, terms, confirmed, dets, scratch);
        }
    }

    /// Tentative tracks from the measurements of the scan in no track's gate
    /// ([`Initiation`]).
    fn initiate(
        &mut self,
        cfg: &TrackerConfig,
        filter: &FilterConfig,
        ts: f64,
        k: usize,
        dets: &[Detection],
    ) {
        let scratch = &mut self.scratch;
        // A buffer of its own, as starting a track needs the whole tracker.
        let mut fresh = std::mem::take(&mut scratch.fresh);
        fresh.clear();
        fresh.extend((0..dets.len()).filter(|&i| !scratch.in_gate[i]));
        for d in fresh.iter().map(|&i| &dets[i]) {
            if self.tracks.len() >= cfg.max_tracks {
                break;
            }
            match cfg.initiation {
                Initiation::SinglePoint => {
                    let f = CvKalman::with_covariance(
                        d.z,
                        &d.cov,
                        ts,
                        filter.process_noise,
                        filter.initial_velocity_std_mps,
                    );
                    self.start_track(f, 0, k);
                }
                Initiation::TwoPoint => match self.pair_of(cfg, ts, k, d) {
                    Some(i) => {
                        let c = self.previous.remove(i);
                        let f = CvKalman::from_two_points(
                            &c.z,
                            &c.cov,
                            &d.z,
                            &d.cov,
                            ts,
                            ts,
                            filter.process_noise,
                        );
                        // The candidate's step counts as the track's first hit.
                        self.start_track(f, 1, k);
                    }
                    None => self.candidates.push(Candidate {
                        z: d.z,
                        cov: d.cov,
                        k,
                    }),
                },
            }
        }
        self.scratch.fresh = fresh;
    }

    /// A tentative track with filter `filter`, hit in this step, with `earlier_hits` hits
    /// booked before it (bit 0: the previous step), created at step `k`.
    fn start_track(&mut self, filter: CvKalman, earlier_hits: u32, k: usize) {
        self.tracks.push(Track {
            id: self.next_id,
            filter,
            confirmed: false,
            hits: earlier_hits,
            age: earlier_hits.count_ones() as usize,
            misses: 0,
            hit_now: true,
            born_k: k,
            score: 0.0,
        });
        self.next_id += 1;
    }

    /// The candidate of step `k` − 1 nearest the measurement `d` of step `k` within the
    /// velocity gate of [`Initiation::TwoPoint`], if any (ties: the smaller x).
    fn pair_of(&self, cfg: &TrackerConfig, ts: f64, k: usize, d: &Detection) -> Option<usize> {
        let reach = cfg.max_speed_mps * ts;
        let gate = |tr_c: f64| reach + (cfg.gate_chi2 * (d.cov.trace() + tr_c)).sqrt();
        // No candidate farther than the widest gate in x can pass: visit that slab only.
        let widest = gate(self.previous_max_trace);
        // (Differences, not shifted bounds: |Δx| ≤ ‖Δz‖ holds exactly in floating point.)
        let from = self.previous.partition_point(|c| d.z.x - c.z.x > widest);
        let mut best: Option<(f64, usize)> = None;
        for (i, c) in self.previous.iter().enumerate().skip(from) {
            if c.z.x - d.z.x > widest {
                break;
            }
            let dist = (d.z - c.z).norm();
            if c.k + 1 == k && dist <= gate(c.cov.trace()) && best.is_none_or(|(b, _)| dist < b) {
                best = Some((dist, i));
            }
        }
        best.map(|(_, i)| i)
    }

    /// Books the hits of step `k`: confirmation, deletion and merging (module doc); of the
    /// two-point candidates step `k`'s become the ones the next step's may pair with.
    pub fn end_step(&mut self, cfg: &TrackerConfig, k: usize) {
        self.previous.clear();
        if !self.candidates.is_empty() {
            std::mem::swap(&mut self.previous, &mut self.candidates);
            self.previous.retain(|c| c.k == k);
            self.previous.sort_by(|a, b| a.z.x.total_cmp(&b.z.x));
        }
        self.previous_max_trace = self
            .previous
            .iter()
            .map(|c| c.cov.trace())
            .fold(0.0, f64::max);
        let n = cfg.confirm_window;
        let mask = if n >= 32 { u32::MAX } else { (1u32 << n) - 1 };
        let m_of_n = cfg.confirmation == Confirmation::MOfN;
        for t in &mut self.tracks {
            t.hits = ((t.hits << 1) | u32::from(t.hit_now)) & mask;
            t.age += 1;
            t.misses = if t.hit_now { 0 } else { t.misses + 1 };
            // Under the score, the M hits too: a confirmed track's velocity rests on M steps.
            let evidence = m_of_n || t.score >= cfg.score_confirm;
            if evidence && !t.confirmed && t.hits.count_ones() as usize >= cfg.confirm_hits {
                t.confirmed = true;
            }
        }
        self.tracks.retain(|t| {
            if t.confirmed {
                t.misses < cfg.max_coast_steps
            } else if !m_of_n {
                t.score > cfg.score_delete && t.misses < cfg.max_coast_steps
            } else {
                let seen = t.age.min(n);
                let missed = seen - t.hits.count_ones() as usize;
                missed <= n - cfg.confirm_hits
            }
        });
        self.merge(cfg);
    }

    /// Deletes a tentative track whose position lies in a confirmed track's gate (a second
    /// track on one target, started by a measurement that fell just outside the gate), and
    /// of two tracks whose positions are closer than `merge_distance_m` or whose state
    /// distance is below `merge_chi2`, a tentative one before a confirmed one, and of two of a
    /// kind the younger (larger id).
    fn merge(&mut self, cfg: &TrackerConfig) {
        let m = self.tracks.len();
        let Scratch {
            dead, order, close, ..
        } = &mut self.scratch;
        // The pairs whose positions lie within 10 m (the only ones that can be one target),
        // visited in the order of the all-pairs loop (a < b, lexicographic), as the deletions
        // of earlier pairs decide later ones.
        order.clear();
        order.extend(
            self.tracks
                .iter()
                .enumerate()
                .map(|(i, t)| (t.filter.position(), i)),
        );
        close_pairs(order, m > MERGE_SWEEP_ABOVE, close);
        if close.is_empty() {
            return;
        }
        dead.clear();
        dead.resize(m, false);
        let resolution_sq = cfg.merge_distance_m * cfg.merge_distance_m;
        for &(a, b) in close.iter() {
            if dead[a] || dead[b] {
                continue;
            }
            let (ta, tb) = (&self.tracks[a], &self.tracks[b]);
            let younger = || {
                let keep_a = (ta.confirmed, std::cmp::Reverse(ta.id))
                    >= (tb.confirmed, std::cmp::Reverse(tb.id));
                if keep_a {
                    b
                } else {
                    a
                }
            };
            if (ta.filter.position() - tb.filter.position()).norm_squared() < resolution_sq {
                dead[younger()] = true;
                continue;
            }
            if ta.confirmed != tb.confirmed {
                let near = ta.filter.position_distance_sq(&tb.filter);
                if near.is_some_and(|x| x < cfg.gate_chi2) {
                    dead[if ta.confirmed { b } else { a }] = true;
                    continue;
                }
            }
            let same = ta.filter.state_distance_sq(&tb.filter);
            if cfg.merge_chi2 > 0.0 && same.is_some_and(|x| x < cfg.merge_chi2) {
                dead[younger()] = true;
            }
        }
        let mut i = 0;
        self.tracks.retain(|_| {
            i += 1;
            !dead[i - 1]
        });
    }

    /// The confirmed tracks, in order of creation.
    pub fn confirmed(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().filter(|t| t.confirmed)
    }

    /// True when every track's filter is valid, the ids are unique and below the next id, and
    /// every two-point candidate is finite, the previous step's sorted by x and within their
    /// recorded largest trace.
    pub fn is_valid(&self) -> bool {
        let mut ids: Vec<u64> = self.tracks.iter().map(|t| t.id).collect();
        ids.sort_unstable();
        ids.windows(2).all(|w| w[0] < w[1])
            && ids.last().is_none_or(|&l| l < self.next_id)
            && self.tracks.iter().all(|t| t.filter.is_valid())
            && self
                .candidates
                .iter()
                .chain(&self.previous)
                .all(|c| c.z.iter().chain(c.cov.iter()).all(|v| v.is_finite()))
            && self.previous.windows(2).all(|w| w[0].z.x <= w[1].z.x)
            && self
                .previous
                .iter()
                .all(|c| c.cov.trace() <= self.previous_max_trace)
    }

    /// The estimated position of every confirmed track.
    pub fn confirmed_positions(&self) -> Vec<Vector3<f64>> {
        self.confirmed().map(|t| t.filter.position()).collect()
    }
}

/// The assignment of the untaken `dets` to the tracks whose `confirmed` flag is
/// `confirmed`, and the updates; marks the measurements in some gate and those taken.
fn associate(
    tracks: &mut [Track],
    cfg: &TrackerConfig,
    terms: Option<ScoreTerms>,
    confirmed: bool,
    dets: &[Detection],
    scratch: &mut Scratch,
) {
    let gate = cfg.gate_chi2;
    // The gated distances, track-major: only tracks with a measurement in their gate
    // take part in the assignment.
    let Scratch {
        in_gate,
        taken,
        rows,
        d2,
        reachable,
        det_trace,
        assignment,
        chosen,
        updated,
        ..
    } = scratch;
    rows.clear();
    d2.clear();
    for &(ti, p, trace_p) in reachable.iter() {
        let t = &tracks[ti];
        if t.confirmed != confirmed {
            continue;
        }
        // νᵀS⁻¹ν ≥ ‖ν‖²/λ_max(S) ≥ ‖ν‖²/tr(S): most pairs are out of the gate by this
        // bound alone (exact: it never drops a pair inside the gate). A track with no
        // measurement within the bound takes no part (the usual case).
        let near =
            |(d, tr_r): (&Detection, &f64)| (d.z - p).norm_squared() < gate * (trace_p + tr_r);
        let Some(first) = dets.iter().zip(det_trace.iter()).position(near) else {
            continue;
        };
        let at = d2.len();
        d2.resize(at + first, None);
        let mut any = false;
        for (di, d) in dets.iter().enumerate().skip(first) {
            let x = if near((d, &det_trace[di])) {
                t.filter.mahalanobis_sq(&d.z, &d.cov).filter(|&x| x < gate)
            } else {
                None
            };
            if x.is_some() {
                in_gate[di] = true;
            }
            let x = x.filter(|_| !taken[di]);
            any |= x.is_some();
            d2.push(x);
        }
        if any {
            rows.push(ti);
        } else {
            d2.truncate(at);
        }
    }
    let nz = dets.len();
    assign_into(
        assignment,
        rows.len(),
        nz,
        gate,
        |r, c| d2[r * nz + c],
        chosen,
    );
    for (r, &c) in chosen.iter().enumerate() {
        if let Some(c) = c {
            let t = &mut tracks[rows[r]];
            if let (Some(terms), false) = (terms, t.confirmed) {
                // The hit's score, before the update: −½ ln|S| − ½ d² on top of the terms.
                let s = t.filter.covariance().fixed_view::<3, 3>(0, 0) + dets[c].cov;
                // (Always Some: an assigned pair is gated.)
                let d2 = d2[r * nz + c].unwrap_or(gate);
                t.score += terms.hit - 0.5 * (s.determinant().max(f64::MIN_POSITIVE).ln() + d2);
                updated[rows[r]] = true;
            }
            t.filter.update_standard(&dets[c].z, &dets[c].cov);
            t.hit_now = true;
            taken[c] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RangeBearingConfig;
    use crate::rng::{stream_rng, Stream};
    use crate::sensing::sensor::scan;

    /// `ScanReach::out_of_reach` skips a track only when the per-measurement bound of
    /// `associate` fails for every measurement of the scan: random scans and tracks at every
    /// scale, tracks on the box's faces and corners, and gates tuned to sit right at a
    /// measurement's bound (where rounding decides).
    #[test]
    fn scan_reach_never_skips_a_track_the_bound_would_keep() {
        use crate::rng::uniform;
        use nalgebra::Matrix3;
        let mut rng = stream_rng(7, Stream::Sensor);
        let (mut skipped, mut kept) = (0, 0);
        for case in 0..20_000 {
            let scale = [1e-3, 1.0, 40.0, 1e4][case % 4];
            let n = 1 + case % 5;
            let dets: Vec<Detection> = (0..n)
                .map(|_| {
                    let z = Vector3::from_fn(|_, _| uniform(&mut rng, [-scale, scale]));
                    let v = uniform(&mut rng, [1e-4, 2.0]) * scale * scale * 1e-2;
                    Detection {
                        z,
                        cov: Matrix3::from_diagonal(&Vector3::new(v, 2.0 * v, 0.5 * v)),
                        rbe: [0.0; 3],
                        drone: 0,
                        source: None,
                    }
                })
                .collect();
            let reach = ScanReach::of(&dets);
            let mut p = Vector3::from_fn(|_, _| uniform(&mut rng, [-3.0 * scale, 3.0 * scale]));
            if case % 3 == 0 {
                // onto a face or corner of the box
                for i in 0..3 {
                    if uniform(&mut rng, [0.0, 1.0]) < 0.5 {
                        p[i] = if uniform(&mut rng, [0.0, 1.0]) < 0.5 {
                            reach.lo[i]
                        } else {
                            reach.hi[i]
                        };
                    }
                }
            }
            let trace_p = uniform(&mut rng, [0.0, 1.0]) * scale * scale * 1e-2;
            let mut gate = uniform(&mut rng, [0.5, 20.0]);
            if case % 2 == 0 {
                // the gate at which one measurement's bound is met exactly
                let d = &dets[case % n];
                gate = (d.z - p).norm_squared() / (trace_p + d.cov.trace());
            }
            let near = dets
                .iter()
                .any(|d| (d.z - p).norm_squared() < gate * (trace_p + d.cov.trace()));
            if reach.out_of_reach(&p, gate, trace_p) {
                assert!(!near, "case {case}: skipped a track in reach");
                skipped += 1;
            } else {
                kept += 1;
            }
        }
        assert!(
            skipped > 2_000 && kept > 2_000,
            "{skipped} skipped, {kept} kept"
        );
    }

    /// The sweep finds exactly the pairs of the all-pairs loop, in its order: random points
    /// at several densities, pairs exactly 10 m apart in x (the slab's edge), repeated x and
    /// repeated points, and non-finite coordinates (which pair with nothing in either).
    #[test]
    fn close_pairs_by_sweep_match_all_pairs() {
        use crate::rng::uniform;
        let mut rng = stream_rng(11, Stream::Sensor);
        let (mut total, mut odd) = (0, 0);
        for case in 0..600 {
            let n = case % 90;
            let side = [15.0, 60.0, 400.0][case % 3];
            let mut pts: Vec<(Vector3<f64>, usize)> = (0..n)
                .map(|i| (Vector3::from_fn(|_, _| uniform(&mut rng, [-side, side])), i))
                .collect();
            for i in 1..n {
                let prev = pts[i - 1].0;
                match (i + case) % 9 {
                    // 10 m further in x only: on the bound.
                    0 => pts[i].0 = prev + Vector3::new(10.0, 0.0, 0.0),
                    // the same x
                    1 => pts[i].0.x = prev.x,
                    // the same point
                    2 => pts[i].0 = prev,
                    // non-finite coordinates, some cases only
                    3 if case % 4 == 0 => {
                        pts[i].0[i % 3] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][i % 3];
                        odd += 1;
                    }
                    _ => {}
                }
            }
            let (mut all, mut swept) = (Vec::new(), Vec::new());
            close_pairs(&mut pts.clone(), false, &mut all);
            close_pairs(&mut pts, true, &mut swept);
            assert_eq!(all, swept, "case {case}");
            total += all.len();
        }
        assert!(
            total > 2_000 && odd > 100,
            "{total} close pairs, {odd} odd points"
        );
    }

    /// A scan's origin at `pos`, heading 0.
    fn origin<'a>(sensor: &'a RangeBearingConfig, pos: &Vector3<f64>) -> ScanOrigin<'a> {
        ScanOrigin {
            sensor: TrackedSensor::new(sensor),
            pos: *pos,
            yaw: 0.0,
        }
    }

    fn run(
        targets: &mut [(Vector3<f64>, Vector3<f64>)],
        sensor: &RangeBearingConfig,
        steps: usize,
        seed: u64,
        each: impl FnMut(usize, &Tracker, &[(Vector3<f64>, Vector3<f64>)]),
    ) -> Tracker {
        run_with(
            &TrackerConfig::default(),
            targets,
            sensor,
            steps,
            seed,
            each,
        )
    }

    fn two_point() -> TrackerConfig {
        TrackerConfig {
            initiation: Initiation::TwoPoint,
            ..Default::default()
        }
    }

    fn single_point() -> TrackerConfig {
        TrackerConfig {
            initiation: Initiation::SinglePoint,
            ..Default::default()
        }
    }

    fn run_with(
        cfg: &TrackerConfig,
        targets: &mut [(Vector3<f64>, Vector3<f64>)],
        sensor: &RangeBearingConfig,
        steps: usize,
        seed: u64,
        mut each: impl FnMut(usize, &Tracker, &[(Vector3<f64>, Vector3<f64>)]),
    ) -> Tracker {
        let cfg = cfg.clone();
        let filt = FilterConfig::default();
        let mut tr = Tracker::default();
        let mut rng = stream_rng(seed, Stream::Sensor);
        let drones = [Vector3::new(0.0, 0.0, 10.0), Vector3::new(-6.0, 3.0, 10.0)];
        let ts = 0.1;
        for k in 0..steps {
            if k > 0 {
                for t in targets.iter_mut() {
                    t.0 += t.1 * ts;
                }
                tr.begin_step();
            }
            let pos: Vec<Vector3<f64>> = targets.iter().map(|t| t.0).collect();
            for (i, d) in drones.iter().enumerate() {
                let mut dets = Vec::new();
                scan(sensor, i as u32, d, 0.0, &pos, &mut rng, &mut dets);
                tr.process_scan(&cfg, &filt, ts, k, &origin(sensor, d), &dets);
            }
            tr.end_step(&cfg, k);
            each(k, &tr, targets);
        }
        tr
    }

    #[test]
    fn crossing_targets_keep_their_identities() {
        for cfg in [single_point(), two_point()] {
            crossing_targets_keep_their_identities_with(&cfg);
        }
    }

    fn crossing_targets_keep_their_identities_with(cfg: &TrackerConfig) {
        // Two targets crossing in an X, 4 m apart vertically at the crossing.
        let sensor = RangeBearingConfig::default();
        for seed in 0..20 {
            let mut targets = [
                (Vector3::new(30.0, -20.0, 8.0), Vector3::new(0.0, 8.0, 0.0)),
                (Vector3::new(30.0, 20.0, 12.0), Vector3::new(0.0, -8.0, 0.0)),
            ];
            let mut ids: [Option<u64>; 2] = [None, None];
            run_with(cfg, &mut targets, &sensor, 50, seed, |k, tr, tg| {
                for (j, t) in tg.iter().enumerate() {
                    let near = tr
                        .confirmed()
                        .filter(|c| (c.filter.position() - t.0).norm() < 1.5)
                        .map(|c| c.id)
                        .collect::<Vec<_>>();
                    if k >= 4 {
                        assert_eq!(near.len(), 1, "seed {seed} step {k} target {j}: {near:?}");
                        match ids[j] {
                            None => ids[j] = Some(near[0]),
                            Some(id) => assert_eq!(id, near[0], "seed {seed} step {k}"),
                        }
                    }
                }
            });
            assert_ne!(ids[0], ids[1]);
        }
    }

    #[test]
    fn clutter_alone_confirms_nothing() {
        // The default clutter rate (one per drone and scan) over 60 s of scans, each
        // initiation.
        let sensor = RangeBearingConfig::default();
        for cfg in [single_point(), two_point()] {
            let mut none: [(Vector3<f64>, Vector3<f64>); 0] = [];
            let tr = run_with(&cfg, &mut none, &sensor, 600, 3, |k, tr, _| {
                assert_eq!(
                    tr.confirmed().count(),
                    0,
                    "{:?}: a clutter track confirmed at step {k}",
                    cfg.initiation
                );
            });
            // Tentative clutter tracks die within the window.
            assert!(tr.tracks.len() <= 8, "{} tracks", tr.tracks.len());
        }
    }

    #[test]
    fn two_point_clutter_seldom_starts_a_track() {
        // The default clutter over 60 s of scans: single-point initiation carries several
        // tentative tracks at every step, two-point initiation nearly none, and neither
        // confirms one; candidates never outlive the step after theirs.
        let sensor = RangeBearingConfig::default();
        let mut none: [(Vector3<f64>, Vector3<f64>); 0] = [];
        let mut alive = [0usize; 2];
        for (c, cfg) in [single_point(), two_point()].iter().enumerate() {
            run_with(cfg, &mut none, &sensor, 600, 3, |k, tr, _| {
                assert_eq!(tr.confirmed().count(), 0, "confirmed at step {k}");
                // After the step: this step's candidates wait, sorted, for the next one.
                assert!(tr.candidates.is_empty(), "step {k}");
                assert!(tr.previous.iter().all(|d| d.k == k), "stale candidate");
                assert!(tr.previous.windows(2).all(|w| w[0].z.x <= w[1].z.x));
                alive[c] += tr.tracks.len();
            });
        }
        assert!(alive[0] >= 600, "single-point: {} track-steps", alive[0]);
        assert!(
            alive[1] * 100 <= alive[0],
            "two-point: {} track-steps vs {}",
            alive[1],
            alive[0]
        );
    }

    #[test]
    fn two_point_initiation_starts_with_the_pairs_velocity() {
        // Noise-free measurements of a target at 7 m/s: the track starts at the second with
        // the exact velocity, and confirms on the third, as single-point initiation does.
        let sensor = RangeBearingConfig {
            clutter_rate: 0.0,
            p_detect: 1.0,
            range_sigma_m: 0.0,
            azimuth_sigma_deg: 0.0,
            elevation_sigma_deg: 0.0,
            ..Default::default()
        };
        let v = Vector3::new(-3.0, 6.0, 2.0);
        for (cfg, born) in [(single_point(), 0), (two_point(), 1)] {
            let mut targets = [(Vector3::new(30.0, -5.0, 9.0), v)];
            run_with(&cfg, &mut targets, &sensor, 4, 0, |k, tr, tg| {
                let first = tr.tracks.iter().map(|t| t.born_k).min();
                assert_eq!(first, if k >= born { Some(born) } else { None }, "step {k}");
                assert_eq!(tr.confirmed().count(), usize::from(k >= 2), "step {k}");
                if k == 1 && born == 1 {
                    let t = &tr.tracks[0];
                    assert!(
                        (t.filter.velocity() - v).norm() < 1e-6,
                        "{:?}",
                        t.filter.velocity()
                    );
                    assert!((t.filter.position() - tg[0].0).norm() < 1e-6);
                }
            });
        }
    }

    /// The measurements `scans[k]` of each step k, noise-free, through a two-point tracker;
    /// the tracker after each step.
    fn two_point_run(scans: &[Vec<Vector3<f64>>]) -> Vec<Tracker> {
        let cfg = two_point();
        let filt = FilterConfig::default();
        let mut tr = Tracker::default();
        let cov = nalgebra::Matrix3::identity() * crate::sensing::kalman::MIN_MEASUREMENT_VAR;
        scans
            .iter()
            .enumerate()
            .map(|(k, zs)| {
                tr.begin_step();
                let dets: Vec<Detection> = zs
                    .iter()
                    .map(|&z| Detection {
                        z,
                        cov,
                        rbe: [0.0; 3],
                        drone: 0,
                        source: None,
                    })
                    .collect();
                let sensor = RangeBearingConfig::default();
                tr.process_scan(
                    &cfg,
                    &filt,
                    0.1,
                    k,
                    &origin(&sensor, &Vector3::zeros()),
                    &dets,
                );
                tr.end_step(&cfg, k);
                tr.clone()
            })
            .collect()
    }

    #[test]
    fn two_point_pairs_within_the_velocity_gate_of_the_previous_step_only() {
        // max_speed 30 m/s, Ts 0.1 s: a 3 m reach (plus √(χ²·2e-8) ≈ 5e-4 m of noise).
        let z0 = Vector3::new(10.0, -4.0, 8.0);
        let dir = Vector3::new(0.6, 0.0, 0.8);
        let at = |m: f64| z0 + dir * m;
        let tracks = |scans: &[Vec<Vector3<f64>>]| -> Vec<usize> {
            two_point_run(scans)
                .iter()
                .map(|t| t.tracks.len())
                .collect()
        };
        assert_eq!(tracks(&[vec![at(0.0)], vec![at(2.99)]]), [0, 1], "inside");
        assert_eq!(tracks(&[vec![at(0.0)], vec![at(3.01)]]), [0, 0], "outside");
        // A candidate two steps back does not pair (its step passed without a partner).
        assert_eq!(tracks(&[vec![at(0.0)], vec![], vec![at(1.0)]]), [0, 0, 0]);
        // Of two candidates the nearer is taken: the track's velocity is from that pair.
        let run = two_point_run(&[vec![at(2.5), at(0.0)], vec![at(1.0)]]);
        assert_eq!(run[0].previous.len(), 2);
        let t = &run[1].tracks;
        assert_eq!(t.len(), 1);
        assert!(
            (t[0].filter.velocity() - dir * 10.0).norm() < 1e-9,
            "{:?}",
            t[0].filter.velocity()
        );
        assert_eq!(run[1].previous.len(), 0, "the unpaired candidate lapses");
    }

    /// `n` drone positions on rings of 15–45 m about the origin, at 10–12 m altitude.
    fn ring_drones(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| {
                let (a, r) = (i as f64 * 2.4, 15.0 + (i % 7) as f64 * 5.0);
                Vector3::new(r * a.cos(), r * a.sin(), 10.0 + (i % 3) as f64)
            })
            .collect()
    }

    /// The confirmed tracks' ids after each step of one target (constant velocity) seen by
    /// `n_drones` drones on rings about its path, no clutter, and the largest distance of a
    /// confirmed track from the target (m; 0 with none).
    fn one_target_many_drones(
        cfg: &TrackerConfig,
        n_drones: usize,
        seed: u64,
    ) -> (Vec<Vec<u64>>, Vec<f64>) {
        let sensor = RangeBearingConfig {
            clutter_rate: 0.0,
            ..Default::default()
        };
        let filt = FilterConfig::default();
        let (mut tr, mut rng) = (Tracker::default(), stream_rng(seed, Stream::Sensor));
        let drones = ring_drones(n_drones);
        let (mut p, v, ts) = (
            Vector3::new(-8.0, 0.0, 10.0),
            Vector3::new(4.0, 1.0, 0.0),
            0.1,
        );
        let (mut ids, mut off) = (Vec::new(), Vec::new());
        for k in 0..40 {
            if k > 0 {
                p += v * ts;
                tr.begin_step();
            }
            for (i, d) in drones.iter().enumerate() {
                let mut dets = Vec::new();
                scan(&sensor, i as u32, d, 0.0, &[p], &mut rng, &mut dets);
                tr.process_scan(cfg, &filt, ts, k, &origin(&sensor, d), &dets);
            }
            tr.end_step(cfg, k);
            ids.push(tr.confirmed().map(|t| t.id).collect());
            off.push(
                tr.confirmed()
                    .map(|t| (t.filter.position() - p).norm())
                    .fold(0.0, f64::max),
            );
        }
        (ids, off)
    }

    #[test]
    fn the_merge_distance_keeps_one_track_on_a_target_many_drones_see() {
        let merging = TrackerConfig {
            merge_distance_m: 1.0,
            ..Default::default()
        };
        let mut duplicated = 0;
        for seed in 0..5 {
            // Without it the tracks the 200 drones' measurements start on the one target
            // stay (the case the test is for: 3-4 confirmed tracks from step 2 on)...
            let (plain, _) = one_target_many_drones(&TrackerConfig::default(), 200, seed);
            duplicated += plain.iter().filter(|c| c.len() > 1).count();
            // ... with it, from step 4 on, the target has one confirmed track, near it, with
            // one id.
            let (tracks, off) = one_target_many_drones(&merging, 200, seed);
            for (k, c) in tracks.iter().enumerate().skip(4) {
                assert_eq!(c.len(), 1, "seed {seed} step {k}");
                assert_eq!(c, &tracks[4], "seed {seed} step {k}");
                assert!(off[k] < 0.5, "seed {seed} step {k}: {} m off", off[k]);
            }
        }
        assert!(
            duplicated > 100,
            "{duplicated} of 190 steps (2-39, 5 seeds) with duplicates"
        );
    }

    #[test]
    fn a_lost_target_is_deleted_after_coasting() {
        let sensor = RangeBearingConfig {
            clutter_rate: 0.0,
            ..Default::default()
        };
        let mut targets = [(Vector3::new(20.0, 0.0, 10.0), Vector3::new(0.0, 5.0, 0.0))];
        let tr = run(&mut targets, &sensor, 20, 4, |_, _, _| {});
        assert_eq!(tr.confirmed().count(), 1);
        // Out of range from now on: it coasts max_coast_steps, then goes.
        let mut far = [Vector3::new(500.0, 0.0, 10.0)];
        let cfg = TrackerConfig::default();
        let mut tr2 = tr.clone();
        for k in 0..cfg.max_coast_steps {
            assert_eq!(tr2.confirmed().count(), 1, "deleted early at {k}");
            tr2.begin_step();
            let mut dets = Vec::new();
            let mut rng = stream_rng(0, Stream::Sensor);
            scan(
                &sensor,
                0,
                &Vector3::zeros(),
                0.0,
                &far,
                &mut rng,
                &mut dets,
            );
            assert!(dets.is_empty());
            tr2.end_step(&cfg, 20 + k);
            far[0].x += 1.0;
        }
        assert_eq!(tr2.tracks.len(), 0);
    }

    fn score_cfg() -> TrackerConfig {
        TrackerConfig {
            confirmation: Confirmation::Score,
            ..Default::default()
        }
    }

    #[test]
    fn a_hit_adds_the_log_likelihood_ratio_and_a_miss_ln_of_one_minus_p_d() {
        // (A confirmation threshold above one hit's score, to see a miss book on a tentative
        // track.)
        // A ball-shaped view (all round, ±90° elevation): V = 4/3 π R³.
        let sensor = RangeBearingConfig {
            fov_elevation_deg: 180.0,
            clutter_rate: 2.0,
            p_detect: 0.8,
            ..Default::default()
        };
        let cfg = TrackerConfig {
            score_confirm: 30.0,
            ..score_cfg()
        };
        let filt = FilterConfig::default();
        let mut tr = Tracker::default();
        let p0 = Vector3::new(10.0, 4.0, 9.0);
        let r0 = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.3);
        tr.start_track(
            CvKalman::with_covariance(p0, &r0, 0.1, filt.process_noise, 3.0),
            0,
            0,
        );
        tr.end_step(&cfg, 0);
        tr.begin_step();
        let before = tr.tracks[0].clone();
        // One measurement, 0.4 m off the prediction, from a drone 20 m away.
        let z = before.filter.position() + Vector3::new(0.3, -0.2, 0.15);
        let r = Matrix3::new(0.2, 0.0, 0.02, 0.0, 0.25, 0.0, 0.02, 0.0, 0.3);
        let det = Detection {
            z,
            cov: r,
            rbe: [0.0; 3],
            drone: 0,
            source: None,
        };
        let drone = Vector3::new(-10.0, 4.0, 9.0);
        tr.process_scan(
            &cfg,
            &filt,
            0.1,
            1,
            &origin(&sensor, &drone),
            std::slice::from_ref(&det),
        );
        let volume = 4.0 / 3.0 * std::f64::consts::PI * sensor.max_range_m.powi(3);
        let want = closed_form_hit(&sensor, volume, &before, &z, &r);
        let t = &tr.tracks[0];
        assert!((t.score - want).abs() < 1e-9, "{} vs {want}", t.score);
        assert!(!t.confirmed, "{want}");
        // An empty scan from a drone whose view holds the track: a miss; from one out of
        // range of it: nothing.
        let hit = t.score;
        tr.process_scan(&cfg, &filt, 0.1, 1, &origin(&sensor, &drone), &[]);
        let miss = (1.0 - sensor.p_detect).ln();
        assert!((tr.tracks[0].score - (hit + miss)).abs() < 1e-12);
        let far = drone + Vector3::new(-100.0, 0.0, 0.0);
        tr.process_scan(&cfg, &filt, 0.1, 1, &origin(&sensor, &far), &[]);
        assert_eq!(tr.tracks[0].score, hit + miss);
        // More hits raise the score past the threshold, but the track is confirmed only at
        // the end of a step with M of its last N steps hit (here the third step).
        for k in 1..4 {
            for _ in 0..3 {
                let det = Detection {
                    z: tr.tracks[0].filter.position(),
                    ..det.clone()
                };
                tr.process_scan(&cfg, &filt, 0.1, k, &origin(&sensor, &drone), &[det]);
            }
            assert_eq!(tr.tracks[0].confirmed, k > 2, "mid-step {k}");
            let score = tr.tracks[0].score;
            tr.end_step(&cfg, k);
            assert_eq!(tr.tracks[0].confirmed, k >= 2, "step {k}, score {score}");
            assert!(score >= cfg.score_confirm, "step {k}: {score}");
            tr.begin_step();
        }
        // Once confirmed, hits leave its score as it was.
        let frozen = tr.tracks[0].score;
        let det = Detection {
            z: tr.tracks[0].filter.position(),
            ..det
        };
        tr.process_scan(&cfg, &filt, 0.1, 4, &origin(&sensor, &drone), &[det]);
        assert_eq!(tr.tracks[0].score, frozen);
    }

    /// ln P_D − ln λ + ln N(z; p̂, S) for a track `t` and a measurement (z, R), by a Cholesky
    /// factor of S, with the sensed volume `volume` (m³).
    fn closed_form_hit(
        sensor: &RangeBearingConfig,
        volume: f64,
        t: &Track,
        z: &Vector3<f64>,
        r: &Matrix3<f64>,
    ) -> f64 {
        let s = t.filter.covariance().fixed_view::<3, 3>(0, 0) + r;
        let chol = s.cholesky().expect("S is positive definite");
        let nu = z - t.filter.position();
        let d2 = nu.dot(&chol.solve(&nu));
        let ln_det = 2.0 * (0..3).map(|i| chol.l()[(i, i)].ln()).sum::<f64>();
        let ln_pdf = -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + ln_det + d2);
        sensor.p_detect.ln() - (sensor.clutter_rate / volume).ln() + ln_pdf
    }

    #[test]
    fn each_assigned_track_scores_its_own_measurement_in_a_sector_view() {
        // A 90° × 60° sector looking along +y: V = (90/360)·(4/3)πR³·sin 30°.
        let sensor = RangeBearingConfig {
            fov_deg: 90.0,
            clutter_rate: 1.5,
            ..Default::default()
        };
        let volume = 0.25 * 4.0 / 3.0 * std::f64::consts::PI * sensor.max_range_m.powi(3) * 0.5;
        let cfg = TrackerConfig {
            score_confirm: 50.0,
            ..score_cfg()
        };
        let filt = FilterConfig::default();
        let mut tr = Tracker::default();
        let cov = Matrix3::identity() * 0.3;
        // Two tracks ahead of the drone (in view), one behind it (out of view).
        for p in [
            Vector3::new(-3.0, 20.0, 10.0),
            Vector3::new(4.0, 25.0, 11.0),
            Vector3::new(0.0, -20.0, 10.0),
        ] {
            let f = CvKalman::with_covariance(p, &cov, 0.1, filt.process_noise, 3.0);
            tr.start_track(f, 0, 0);
        }
        tr.end_step(&cfg, 0);
        tr.begin_step();
        let before = tr.tracks.clone();
        // The measurements in the opposite order of the tracks, with different covariances.
        let r = [
            Matrix3::new(0.2, 0.0, 0.02, 0.0, 0.25, 0.0, 0.02, 0.0, 0.3),
            Matrix3::new(0.4, 0.05, 0.0, 0.05, 0.3, 0.0, 0.0, 0.0, 0.2),
        ];
        let z = [
            before[1].filter.position() + Vector3::new(-0.2, 0.3, 0.1),
            before[0].filter.position() + Vector3::new(0.4, 0.1, -0.2),
        ];
        let dets: Vec<Detection> = (0..2)
            .map(|i| Detection {
                z: z[i],
                cov: r[i],
                rbe: [0.0; 3],
                drone: 0,
                source: None,
            })
            .collect();
        let drone = Vector3::new(0.0, 0.0, 10.0);
        let o = ScanOrigin {
            sensor: TrackedSensor::new(&sensor),
            pos: drone,
            yaw: std::f64::consts::FRAC_PI_2,
        };
        tr.process_scan(&cfg, &filt, 0.1, 1, &o, &dets);
        for (ti, di) in [(0, 1), (1, 0)] {
            let want = closed_form_hit(&sensor, volume, &before[ti], &z[di], &r[di]);
            let got = tr.tracks[ti].score;
            assert!((got - want).abs() < 1e-9, "track {ti}: {got} vs {want}");
        }
        // Behind the drone: no miss.
        assert_eq!(tr.tracks[2].score, 0.0);
        // An empty scan looking along −y: a miss for the track behind only.
        let back = ScanOrigin {
            yaw: -std::f64::consts::FRAC_PI_2,
            ..o
        };
        let scores: Vec<f64> = tr.tracks.iter().map(|t| t.score).collect();
        tr.process_scan(&cfg, &filt, 0.1, 1, &back, &[]);
        let miss = (1.0 - sensor.p_detect).ln();
        assert_eq!(tr.tracks[0].score, scores[0]);
        assert_eq!(tr.tracks[1].score, scores[1]);
        assert!((tr.tracks[2].score - miss).abs() < 1e-12);
    }

    #[test]
    fn an_unseen_tentative_track_goes_after_max_coast_steps_under_the_score() {
        // No drone's view holds it (no scan at all): no score, deleted by the coast rule.
        let cfg = score_cfg();
        let filt = FilterConfig::default();
        let mut tr = Tracker::default();
        let f = CvKalman::with_covariance(
            Vector3::new(0.0, 0.0, 10.0),
            &(Matrix3::identity() * 0.3),
            0.1,
            filt.process_noise,
            3.0,
        );
        tr.start_track(f, 0, 0);
        tr.end_step(&cfg, 0);
        for k in 1..=cfg.max_coast_steps {
            assert_eq!(tr.tracks.len(), 1, "deleted early, step {k}");
            tr.begin_step();
            tr.end_step(&cfg, k);
        }
        assert!(tr.tracks.is_empty());
    }

    #[test]
    fn score_confirmation_keeps_crossing_identities_and_confirms_no_clutter() {
        crossing_targets_keep_their_identities_with(&score_cfg());
        let sensor = RangeBearingConfig::default();
        let mut none: [(Vector3<f64>, Vector3<f64>); 0] = [];
        run_with(&score_cfg(), &mut none, &sensor, 600, 3, |k, tr, _| {
            assert_eq!(
                tr.confirmed().count(),
                0,
                "a clutter track confirmed at step {k}"
            );
        });
    }

    /// Steps with a confirmed clutter track, of 60, where `n_drones` drones on rings of 15-45 m
    /// see only clutter (one per scan) — and the most tracks held at once.
    fn overlapping_clutter(cfg: &TrackerConfig, n_drones: usize, seed: u64) -> (usize, usize) {
        let sensor = RangeBearingConfig::default();
        let filt = FilterConfig::default();
        let (mut tr, mut rng) = (Tracker::default(), stream_rng(seed, Stream::Sensor));
        let drones = ring_drones(n_drones);
        let (mut confirmed_steps, mut most) = (0, 0);
        for k in 0..60 {
            if k > 0 {
                tr.begin_step();
            }
            for (i, d) in drones.iter().enumerate() {
                let mut dets = Vec::new();
                scan(&sensor, i as u32, d, 0.0, &[], &mut rng, &mut dets);
                tr.process_scan(cfg, &filt, 0.1, k, &origin(&sensor, d), &dets);
            }
            tr.end_step(cfg, k);
            confirmed_steps += usize::from(tr.confirmed().count() > 0);
            most = most.max(tr.tracks.len());
        }
        (confirmed_steps, most)
    }

    #[test]
    fn the_score_confirms_no_clutter_where_hundreds_of_views_overlap() {
        let (mut m_of_n, mut score) = (0, 0);
        for seed in 0..3 {
            let (c, _) = overlapping_clutter(&TrackerConfig::default(), 300, seed);
            m_of_n += c;
            let (c, most) = overlapping_clutter(&score_cfg(), 300, seed);
            score += c;
            assert!(most <= 16, "seed {seed}: {most} tracks at once");
        }
        // M-of-N counts steps, not observers: 300 drones' clutter confirms tracks.
        assert!(
            m_of_n > 60,
            "M-of-N: {m_of_n} of 180 steps with a clutter track"
        );
        assert_eq!(score, 0, "score: {score} steps with a clutter track");
    }

    #[test]
    fn the_score_and_the_merge_keep_one_track_on_a_target_many_drones_see() {
        let cfg = TrackerConfig {
            merge_distance_m: 1.0,
            ..score_cfg()
        };
        for seed in 0..5 {
            let (tracks, off) = one_target_many_drones(&cfg, 200, seed);
            // Born in step 1 from its two-point pair's second measurement, confirmed in step
            // 2 (its third step with a hit).
            for (k, c) in tracks.iter().enumerate().skip(2) {
                assert_eq!(c.len(), 1, "seed {seed} step {k}: {c:?}");
                assert_eq!(c, &tracks[2], "seed {seed} step {k}");
                assert!(off[k] < 0.5, "seed {seed} step {k}: {} m off", off[k]);
            }
        }
    }
}
