"""Field sensing from Python: the ``field`` preset and its config, bad input, pickling with the
tracker's state, and the tracker against Stone Soup (an independent, maintained tracking
framework) on the same recorded measurement sequences."""

from __future__ import annotations

import dataclasses
import json
import pickle
from datetime import datetime, timedelta
from typing import Any

import numpy as np
import pytest
from _support import require

import swarm_env
from swarm_env import _core
from swarm_env.config import RangeBearingConfig, ScenarioConfig, SensorConfig, TrackerConfig, make_config


def test_the_field_preset_and_its_id():
    cfg = ScenarioConfig.field()
    assert cfg.sensor.model == "range_bearing"
    assert cfg.dynamics.model == "quadrotor"
    assert cfg.sensor.dropout_probability > 0 and cfg.sensor.delay_steps == 1
    assert make_config("field") == cfg
    assert ScenarioConfig.from_core(json.loads(cfg.to_json())) == cfg
    env = swarm_env.parallel_env("field")
    obs, _ = env.reset(seed=3)
    assert all(o.shape == env.observation_space(a).shape for a, o in obs.items())
    # Position sensing stays the default.
    assert SensorConfig().model == "position"


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: SensorConfig(model="radar"), "sensor.model"),
        (lambda: RangeBearingConfig(fov_deg=float("nan")), "sensor.range_bearing.fov_deg"),
        (lambda: RangeBearingConfig(p_detect="high"), "sensor.range_bearing.p_detect"),
        (lambda: TrackerConfig(confirm_window=2.5), "tracker.confirm_window"),
        (lambda: TrackerConfig(initiation="three_point"), "tracker.initiation"),
        (lambda: TrackerConfig(confirmation="sprt"), "tracker.confirmation"),
        (lambda: SensorConfig(range_bearing=3), "sensor.range_bearing"),
    ],
)
def test_bad_values_name_their_field(make, field):
    with pytest.raises((ValueError, TypeError), match=field.replace(".", r"\.")):
        make()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(confirm_hits=5)), "tracker.confirm_hits"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(max_speed_mps=0.0)), "tracker.max_speed_mps"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(merge_distance_m=11.0)), "tracker.merge_distance_m"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(merge_distance_m=-1.0)), "tracker.merge_distance_m"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(score_confirm=0.0)), "tracker.score_confirm"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(score_delete=0.0)), "tracker.score_delete"),
        (lambda c: dataclasses.replace(c, tracker=TrackerConfig(score_delete=float("-inf"))), "tracker.score_delete"),
        (
            lambda c: dataclasses.replace(
                c, sensor=dataclasses.replace(c.sensor, range_bearing=RangeBearingConfig(fov_deg=400.0))
            ),
            "sensor.range_bearing.fov_deg",
        ),
        (
            lambda c: dataclasses.replace(
                c, sensor=dataclasses.replace(c.sensor, range_bearing=RangeBearingConfig(clutter_rate=-1.0))
            ),
            "sensor.range_bearing.clutter_rate",
        ),
    ],
)
def test_values_the_core_refuses_name_their_field(change, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        change(ScenarioConfig.field())


@pytest.mark.parametrize(
    ("initiation", "confirmation"), [("single_point", "m_of_n"), ("two_point", "m_of_n"), ("two_point", "score")]
)
def test_pickling_mid_episode_keeps_the_tracker(initiation, confirmation):
    cfg = make_config("field")
    tracker = dataclasses.replace(cfg.tracker, initiation=initiation, confirmation=confirmation)
    cfg = dataclasses.replace(cfg, tracker=tracker)
    env = swarm_env.parallel_env(cfg, seed=11)
    env.reset(seed=11)
    rng = np.random.default_rng(0)
    acts = [{a: rng.uniform(-0.3, 0.3, 3).astype(np.float32) for a in env.possible_agents} for _ in range(40)]
    for a in acts[:20]:
        env.step({k: v for k, v in a.items() if k in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    for a in acts[20:]:
        o1, *_ = env.step({k: v for k, v in a.items() if k in env.agents})
        o2, *_ = clone.step({k: v for k, v in a.items() if k in clone.agents})
        assert o1.keys() == o2.keys()
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k])
    t1, t2 = env.core.tracks(), clone.core.tracks()
    np.testing.assert_array_equal(t1["id"], t2["id"])
    np.testing.assert_array_equal(t1["position"], t2["position"])
    assert env.core.metrics() == clone.core.metrics()


def test_the_score_keeps_the_clutter_tracks_of_overlapping_views_out():
    # 120 drones (the large family's grid) with range–bearing sensing and the 1 m merge, zero
    # actions: M-of-N confirms clutter where the drones' views overlap, the score hardly any.
    base = ScenarioConfig.large(30)
    base = dataclasses.replace(base, sensor=dataclasses.replace(base.sensor, model="range_bearing"))
    false_tracks = {}
    for confirmation in ("m_of_n", "score"):
        tracker = TrackerConfig(confirmation=confirmation, merge_distance_m=1.0)
        env = swarm_env.parallel_env(dataclasses.replace(base, tracker=tracker), seed=2_990_100)
        env.reset(seed=2_990_100)
        for _ in range(40):
            env.step({a: np.zeros(3, np.float32) for a in env.agents})
        false_tracks[confirmation] = env.core.metrics()["false_tracks_per_step"]
    assert false_tracks["m_of_n"] > 1.0, false_tracks
    assert false_tracks["score"] < 0.25 * false_tracks["m_of_n"], false_tracks


# --- the tracker against Stone Soup ------------------------------------------------------------

N_EPISODES = 50
STEPS = 60


def _recorded_episodes(initiation: str) -> list[dict[str, Any]]:
    """The ``field`` preset with one diamond (4 drones) flying straight (zero actions), 50 episodes
    of 6 s: per step the detections (in the order the tracker took them), the true obstacles,
    the live drones, our confirmed tracks, and at the end our metrics."""
    base = json.loads(_core.preset_config_json("field"))
    base["swarm"]["n_groups"] = 1
    base["episode_steps"] = STEPS
    base["tracker"]["initiation"] = initiation
    out = []
    for e in range(N_EPISODES):
        env = _core.CoreEnv(json.dumps(base), 500 + e)
        env.reset(500 + e)
        steps = []
        while True:
            pos, *_ = env.drone_states()
            steps.append(
                {
                    "scan": env.scan(),
                    "truth": env.obstacle_states()[0],
                    "drones": pos[np.asarray(env.alive())],
                    "ours": env.tracks()["position"],
                }
            )
            if env.done:
                break
            env.step(np.zeros((env.n_drones, 3), np.float32))
        out.append({"steps": steps, "metrics": env.metrics()})
    return out


class _StoneSoupTracker:
    """Stone Soup's Kalman predictor and updater (the same white-noise-acceleration CV model,
    the standard-form covariance update), its squared-Mahalanobis distance hypothesiser with
    the same gate, and its ``GNNWith2DAssignment``, driven scan by scan with the same track
    management as the env's tracker (confirmed tracks first, births from the detections outside
    every gate — one- or two-point, as ``tracker.initiation`` says —, M-of-N, coasting,
    merging)."""

    def __init__(self, cfg: ScenarioConfig):
        from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
        from stonesoup.hypothesiser.distance import DistanceHypothesiser
        from stonesoup.measures import SquaredMahalanobis
        from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
        from stonesoup.predictor.kalman import KalmanPredictor
        from stonesoup.updater.kalman import KalmanUpdater

        q = cfg.filter.process_noise
        self.tc = cfg.tracker
        self.v0 = cfg.filter.initial_velocity_std_mps
        self.ts = cfg.ts
        transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q)] * 3)
        self.predictor = KalmanPredictor(transition)
        self.updater = KalmanUpdater(measurement_model=None, use_joseph_cov=False)

        class Gated(DistanceHypothesiser):  # type: ignore[misc]
            """Stone Soup's hypothesiser on the detections that can be in the track's gate
            (|ν| < √(gate·λ_max(S)) bounds νᵀS⁻¹ν from below: an exact pre-filter, for speed),
            recording which detections fell in some gate."""

            def hypothesise(self, track: Any, detections: Any, timestamp: Any, **kw: Any) -> Any:
                pred = self.predictor.predict(track, timestamp=timestamp)
                p = np.asarray(pred.state_vector).ravel()[[0, 2, 4]]
                lam_p = np.linalg.eigvalsh(np.asarray(pred.covar)[np.ix_((0, 2, 4), (0, 2, 4))]).max()
                cand = set()
                for d in detections:
                    lam = lam_p + np.linalg.eigvalsh(np.asarray(d.measurement_model.covar())).max()
                    if np.sum((np.asarray(d.state_vector).ravel() - p) ** 2) < self.missed_distance * lam:
                        cand.add(d)
                hyps = super().hypothesise(track, cand, timestamp, **kw)
                self.gated.update(h.measurement for h in hyps if h)
                return hyps

        self.hyp = Gated(
            self.predictor,
            self.updater,
            SquaredMahalanobis(state_covar_inv_cache_size=0),
            missed_distance=self.tc.gate_chi2,
        )
        self.hyp.gated = set()
        self.gnn = GNNWith2DAssignment(self.hyp)
        self.tracks: list[dict[str, Any]] = []
        # Two-point initiation: this step's unpaired detections (z, R, k) and the previous
        # step's, sorted by x (ties: in the order they came).
        self.candidates: list[tuple[np.ndarray, np.ndarray, int]] = []
        self.previous: list[tuple[np.ndarray, np.ndarray, int]] = []
        self.next_id = 0
        self.t0 = datetime(2026, 1, 1)

    def _state_at(self, tr: dict[str, Any], t: datetime) -> Any:
        s = tr["track"].state
        return s if s.timestamp == t else self.predictor.predict(s, timestamp=t)

    def step(self, k: int, scan: dict[str, np.ndarray]) -> None:
        from stonesoup.models.measurement.linear import LinearGaussian
        from stonesoup.types.array import CovarianceMatrix, StateVector
        from stonesoup.types.detection import Detection
        from stonesoup.types.state import GaussianState
        from stonesoup.types.track import Track

        t = self.t0 + timedelta(seconds=k * self.ts)
        for tr in self.tracks:
            tr["hit_now"] = False
        drones = scan["drone"]
        for d in dict.fromkeys(drones.tolist()):
            rows = np.flatnonzero(drones == d)
            dets = [
                Detection(
                    StateVector(scan["z"][r]),
                    timestamp=t,
                    measurement_model=LinearGaussian(6, (0, 2, 4), CovarianceMatrix(scan["covariance"][r])),
                )
                for r in rows
            ]
            taken: set[Any] = set()
            self.hyp.gated = set()
            # Confirmed tracks first, then the tentative ones with the detections left; a
            # taken detection is in a confirmed track's gate already.
            for confirmed in (True, False):
                group = [tr for tr in self.tracks if tr["confirmed"] == confirmed]
                by_track = {id(tr["track"]): tr for tr in group}
                free = set(dets) - taken
                for track, h in self.gnn.associate({tr["track"] for tr in group}, free, t).items():
                    if h:
                        track.append(self.updater.update(h))
                        by_track[id(track)]["hit_now"] = True
                        taken.add(h.measurement)
            in_gate = [dt in self.hyp.gated for dt in dets]
            for i, dt in enumerate(dets):
                if in_gate[i] or len(self.tracks) >= self.tc.max_tracks:
                    continue
                z, r = np.asarray(dt.state_vector).ravel(), scan["covariance"][rows[i]]
                p, v = (0, 2, 4), (1, 3, 5)
                cov, mean, earlier = np.zeros((6, 6)), np.zeros(6), 0
                mean[list(p)] = z
                cov[np.ix_(p, p)] = r
                if self.tc.initiation == "two_point":
                    j = self._pair(z, r)
                    if j is None:
                        self.candidates.append((z, r, k))
                        continue
                    z0, r0, _ = self.previous.pop(j)
                    mean[list(v)] = (z - z0) / self.ts
                    cov[np.ix_(p, v)] = cov[np.ix_(v, p)] = r / self.ts
                    cov[np.ix_(v, v)] = (r0 + r) / self.ts**2
                    earlier = 1  # the candidate's step is the track's first hit
                else:
                    cov[v, v] = self.v0**2
                state = GaussianState(StateVector(mean), CovarianceMatrix(cov), timestamp=t)
                self.tracks.append(
                    {
                        "id": self.next_id,
                        "track": Track([state]),
                        "confirmed": False,
                        "hits": earlier,
                        "age": earlier,
                        "misses": 0,
                        "hit_now": True,
                    }
                )
                self.next_id += 1
        self.previous = sorted((c for c in self.candidates if c[2] == k), key=lambda c: c[0][0])
        self.candidates = []
        self._book(t)

    def _pair(self, z: np.ndarray, r: np.ndarray) -> int | None:
        """The previous step's candidate nearest ``z`` within the velocity gate
        max_speed·Ts + √(gate·(tr R + tr R_c)), if any (ties: the first by x)."""
        best: tuple[float, int] | None = None
        for j, (zc, rc, _) in enumerate(self.previous):
            dist = float(np.linalg.norm(z - zc))
            gate = self.tc.max_speed_mps * self.ts + np.sqrt(self.tc.gate_chi2 * (np.trace(r) + np.trace(rc)))
            if dist <= gate and (best is None or dist < best[0]):
                best = (dist, j)
        return None if best is None else best[1]

    def _book(self, t: datetime) -> None:
        n, m = self.tc.confirm_window, self.tc.confirm_hits
        mask = (1 << n) - 1
        for tr in self.tracks:
            tr["hits"] = ((tr["hits"] << 1) | int(tr["hit_now"])) & mask
            tr["age"] += 1
            tr["misses"] = 0 if tr["hit_now"] else tr["misses"] + 1
            if not tr["confirmed"] and bin(tr["hits"]).count("1") >= m:
                tr["confirmed"] = True

        def keep(tr: dict[str, Any]) -> bool:
            if tr["confirmed"]:
                return bool(tr["misses"] < self.tc.max_coast_steps)
            return bool(min(tr["age"], n) - bin(tr["hits"]).count("1") <= n - m)

        self.tracks = [tr for tr in self.tracks if keep(tr)]
        states = [self._state_at(tr, t) for tr in self.tracks]
        pos = [np.asarray(s.state_vector).ravel()[[0, 2, 4]] for s in states]
        dead = [False] * len(self.tracks)
        for a in range(len(self.tracks)):
            for b in range(a + 1, len(self.tracks)):
                if dead[a] or dead[b] or np.sum((pos[a] - pos[b]) ** 2) > 100.0:
                    continue
                ta, tb = self.tracks[a], self.tracks[b]
                d = np.asarray(states[a].state_vector - states[b].state_vector).ravel()
                s = np.asarray(states[a].covar + states[b].covar)
                if ta["confirmed"] != tb["confirmed"]:
                    ip = [0, 2, 4]
                    if d[ip] @ np.linalg.solve(s[np.ix_(ip, ip)], d[ip]) < self.tc.gate_chi2:
                        dead[b if ta["confirmed"] else a] = True
                        continue
                if self.tc.merge_chi2 > 0 and d @ np.linalg.solve(s, d) < self.tc.merge_chi2:
                    keep_a = (ta["confirmed"], -ta["id"]) >= (tb["confirmed"], -tb["id"])
                    dead[b if keep_a else a] = True
        self.tracks = [tr for tr, x in zip(self.tracks, dead, strict=True) if not x]

    def confirmed_positions(self, t: datetime) -> np.ndarray:
        rows = [
            np.asarray(self._state_at(tr, t).state_vector).ravel()[[0, 2, 4]] for tr in self.tracks if tr["confirmed"]
        ]
        return np.array(rows).reshape(-1, 3)


def _gospa(metric: Any, truth: np.ndarray, est: np.ndarray, t: datetime) -> float:
    from stonesoup.types.state import State

    if len(truth) == 0 and len(est) == 0:
        return 0.0  # (Stone Soup asks for at least one state to take the time from)
    g, _ = metric.compute_gospa_metric([State(e, timestamp=t) for e in est], [State(x, timestamp=t) for x in truth])
    return float(g.value["distance"])


@pytest.mark.parametrize("initiation", ["two_point", "single_point"])
def test_the_tracker_agrees_with_stone_soup_on_recorded_episodes(initiation):
    """Both trackers on the same detections of 50 recorded episodes; GOSPA (Stone Soup's
    ``GOSPAMetric``, c = 5 m, p = 2) of each against the truth in the surveillance region. Stated
    tolerance: the episode means agree within 1e-4 m in every episode (the same tracks up to
    rounding); and the env's own ``gospa_m`` is Stone Soup's GOSPA of the env's tracks."""
    require("stonesoup")
    from stonesoup.metricgenerator.ospametric import GOSPAMetric

    cfg = ScenarioConfig.field()
    cfg = dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, initiation=initiation))
    metric = GOSPAMetric(c=5.0, p=2.0)
    rng = cfg.sensor.range_bearing.max_range_m
    diffs, ours_vs_env = [], []
    for ep in _recorded_episodes(initiation):
        ref = _StoneSoupTracker(cfg)
        g_ours, g_ref = [], []
        for k, st in enumerate(ep["steps"]):
            ref.step(k, st["scan"])
            t = ref.t0 + timedelta(seconds=k * cfg.ts)
            truth = st["truth"]
            near = [x for x in truth if len(st["drones"]) and np.min(np.linalg.norm(st["drones"] - x, axis=1)) <= rng]
            truth_in = np.array(near).reshape(-1, 3)
            g_ours.append(_gospa(metric, truth_in, st["ours"], t))
            g_ref.append(_gospa(metric, truth_in, ref.confirmed_positions(t), t))
        diffs.append(abs(np.mean(g_ours) - np.mean(g_ref)))
        ours_vs_env.append(abs(np.mean(g_ours) - ep["metrics"]["gospa_m"]))
    diffs_a = np.array(diffs)
    assert diffs_a.max() <= 1e-4, f"episode |ΔGOSPA| (m): {diffs_a}"
    assert max(ours_vs_env) < 1e-6, f"env gospa_m vs Stone Soup's GOSPA of the same tracks: {max(ours_vs_env)}"
