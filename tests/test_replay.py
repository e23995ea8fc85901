"""Rerun replays (swarm_env.replay): what a recording holds, read back from the file.

The recordings are read with Rerun's chunk API (``rerun.chunk.RrdReader``: every chunk of the
file as an Arrow record batch, one row per logged time point), so the checks see what the
viewer gets: entity paths, one frame per step on the ``step`` and ``sim_time`` timelines, and
the values, compared with the trace they were written from.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from _support import require

import swarm_env
from swarm_env import _core, cli, replay
from swarm_env.config import make_config
from swarm_env.evaluate import evaluate
from swarm_env.expert import expert_config, run_expert_episode
from swarm_env.integrations.policy_runner import EpisodeRunner

TIMING = {k for k in run_expert_episode("paper", "repulsion")[0] if k.endswith(("_us_median", "_us_p95"))}

WORLD = (
    "/world/drones",
    "/world/formation/slots",
    "/world/formation/targets",
    "/world/mpc_plans",
    "/world/obstacles",
    "/world/estimates",
    "/world/predictions",
)
SERIES = (
    "/metrics/min_obstacle_distance_m",
    "/metrics/formation_rms_m",
    "/metrics/safety_radius_m",
    "/status/phase",
    "/status/pso_runs",
    "/status/crashed_drones",
)


def read(path):
    """The recording at ``path``: (static, temporal), each entity path → list of rows (a row:
    column name → value); temporal rows sorted by step."""
    rr_chunk = require("rerun.chunk")
    static, temporal = {}, {}
    for ch in rr_chunk.RrdReader(path).stream():
        batch = ch.to_record_batch().to_pydict()
        names = [c for c in batch if c != "rerun.controls.RowId"]
        rows = [{c: batch[c][r] for c in names} for r in range(ch.num_rows)]
        (static if ch.is_static else temporal).setdefault(ch.entity_path, []).extend(rows)
    for rows in temporal.values():
        rows.sort(key=lambda r: r["step"])
    return static, temporal


def column(rows, name):
    return [r[name] for r in rows]


@pytest.fixture(scope="module")
def expert_recording(tmp_path_factory):
    require("rerun")
    cfg = make_config("paper")
    metrics, trace = run_expert_episode(cfg, "pso-mpc", seed=0, record=True)
    path = replay.write_recording(
        tmp_path_factory.mktemp("replay") / "ep.rrd", trace, cfg, metrics=metrics, title="pso-mpc on paper, seed 0"
    )
    return cfg, metrics, trace, read(path)


def test_the_recording_has_every_entity_with_one_frame_per_step(expert_recording):
    cfg, metrics, trace, (static, temporal) = expert_recording
    steps = metrics["steps"]
    assert steps == len(trace["t"]) == cfg.episode_steps
    assert set(WORLD) | set(SERIES) | {"/events"} <= set(temporal)
    assert {"/world", "/episode"} <= set(static)
    for entity in (*WORLD, *SERIES):
        rows = temporal[entity]
        assert column(rows, "step") == list(range(steps)), entity
        # sim_time is k·Ts, s (a duration timeline).
        sim = [r["sim_time"].total_seconds() for r in rows]
        np.testing.assert_allclose(sim, trace["t"], atol=1e-6, err_msg=entity)
    np.testing.assert_allclose(trace["t"], np.arange(steps) * cfg.ts, atol=1e-9)
    # The 3-D view is Forward-Left-Up (x forward, y left, z up) and the subgroups are classes.
    assert any("ViewCoordinates:xyz" in r for r in static["/world"])
    doc = next(r["TextDocument:text"][0] for r in static["/episode"])
    assert "pso-mpc on paper, seed 0" in doc and f"| pso_runs | {metrics['pso_runs']} |" in doc
    context = next(r["AnnotationContext:context"][0] for r in static["/world"] if "AnnotationContext:context" in r)
    labels = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    assert labels == {0: "front", 1: "middle", 2: "rear", replay.CRASHED_CLASS: "crashed"}


def test_drones_slots_targets_and_plans_are_the_traces(expert_recording):
    cfg, _, trace, (_, temporal) = expert_recording
    n, per = cfg.swarm.n_drones, cfg.swarm.drones_per_group
    group = np.arange(n) // per
    for k in (0, 37, 100, len(trace["t"]) - 1):
        d = temporal["/world/drones"][k]
        np.testing.assert_allclose(d["Points3D:positions"], trace["drones"][k], rtol=0, atol=1e-5)
        assert d["Points3D:class_ids"] == list(group)  # every drone alive: its subgroup's class
        assert d["Points3D:radii"] == [pytest.approx(0.5 * cfg.drone_collision_distance_m)]
        slots = temporal["/world/formation/slots"][k]["Points3D:positions"]
        np.testing.assert_allclose(slots, trace["slots"][k], atol=1e-5)
        targets = temporal["/world/formation/targets"][k]["Points3D:positions"]
        np.testing.assert_allclose(targets, trace["slots"][k] + trace["shift"][k][group], atol=1e-5)
        plans = temporal["/world/mpc_plans"][k]["LineStrips3D:strips"]
        assert len(plans) == n
        np.testing.assert_allclose(plans, trace["plans"][k], atol=1e-5)
    # The avoidance moves the targets: some frame has a non-zero commanded shift.
    assert np.abs(trace["shift"]).max() > 0.5


def test_obstacles_estimates_and_predictions(expert_recording):
    cfg, _, trace, (_, temporal) = expert_recording
    m = trace["obstacles"].shape[1]
    for k in (0, 50, 120):
        o = temporal["/world/obstacles"][k]
        np.testing.assert_allclose(o["Ellipsoids3D:centers"], trace["obstacles"][k], atol=1e-5)
        # Spheres of the safety radius r.
        np.testing.assert_allclose(o["Ellipsoids3D:half_sizes"], np.full((m, 3), cfg.safety_radius_m), atol=1e-6)
        e = temporal["/world/estimates"][k]
        np.testing.assert_allclose(e["Ellipsoids3D:centers"], trace["estimates"][k], atol=1e-5)
        # 1σ ellipsoids: R·diag(half²)·Rᵀ is the filter's position covariance.
        for half, (x, y, z, w), cov in zip(
            e["Ellipsoids3D:half_sizes"], e["Ellipsoids3D:quaternions"], trace["estimate_cov"][k]
        ):
            rot = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                ]
            )
            np.testing.assert_allclose(rot @ np.diag(np.square(half)) @ rot.T, cov, rtol=1e-4, atol=1e-8)
        p = temporal["/world/predictions"][k]["LineStrips3D:strips"]
        np.testing.assert_allclose(p, trace["predictions"][k], atol=1e-5)
    # The adaptive planner predicts N_p = 25 steps ahead; its path starts at the estimate.
    assert trace["predictions"].shape[2] == expert_config("pso-mpc").prediction_steps + 1
    np.testing.assert_array_equal(trace["predictions"][:, :, 0], trace["estimates"])


def test_metric_series_and_events(expert_recording):
    cfg, metrics, trace, (_, temporal) = expert_recording
    dmin = [r["Scalars:scalars"][0] for r in temporal["/metrics/min_obstacle_distance_m"]]
    np.testing.assert_array_equal(dmin, trace["min_obstacle_distance"])
    # The metric is the minimum over the states after each step (frames 1 … T, the last not a
    # frame); in this episode no drone is lost and the closest approach is mid-episode, so the
    # frames' minimum is the metric, bit for bit.
    assert metrics["survivors"] == cfg.swarm.n_drones and int(np.argmin(dmin)) not in (0, len(dmin) - 1)
    assert min(dmin[1:]) == metrics["min_obstacle_distance_m"]
    rms = [r["Scalars:scalars"][0] for r in temporal["/metrics/formation_rms_m"]]
    err = np.linalg.norm(trace["drones"] - trace["slots"], axis=2)
    np.testing.assert_allclose(rms, np.sqrt(np.mean(err**2, axis=1)), rtol=1e-12)
    phase = [r["Scalars:scalars"][0] for r in temporal["/status/phase"]]
    np.testing.assert_array_equal(phase, trace["phase"])
    runs = [r["Scalars:scalars"][0] for r in temporal["/status/pso_runs"]]
    assert runs[-1] == metrics["pso_runs"] == int(trace["pso_ran"].sum())
    texts = [(r["step"], r["TextLog:level"][0], r["TextLog:text"][0]) for r in temporal["/events"]]
    assert sum("PSO run" in t for _, _, t in texts) == metrics["pso_runs"]
    triggers = [k for k, level, t in texts if t.startswith("trigger")]
    assert triggers == list(np.nonzero(trace["onset"])[0]) and all(
        level == "WARN" for _, level, t in texts if t.startswith("trigger")
    )
    assert triggers and triggers[0] == int(np.argmax(trace["phase"] == 1))
    returns = [k for k, _, t in texts if t.startswith("return")]
    assert returns == [k for k in range(1, len(trace["phase"])) if trace["phase"][k] == 2 != trace["phase"][k - 1]]
    back = [k for k, _, t in texts if t.startswith("back in formation")]
    assert back == [k for k in range(1, len(trace["phase"])) if trace["phase"][k] == 0 != trace["phase"][k - 1]]
    assert len(back) == len(metrics["avoidance_periods_s"]) == 1


def test_the_new_trace_fields_and_the_unchanged_episode():
    """The recording's trace fields (slots, covariances, predictions, MPC plans, onsets,
    causes) are consistent with the rest of the trace, and recording changes nothing."""
    for policy in ("pso-mpc", "pso-mpc-paper", "repulsion"):
        off, _ = run_expert_episode("paper", policy, seed=0)
        on, tr = run_expert_episode("paper", policy, seed=0, record=True)
        assert {k: v for k, v in on.items() if k not in TIMING} == {k: v for k, v in off.items() if k not in TIMING}
        t, n = tr["alive"].shape
        assert tr["plans"].shape == (t, n, make_config("paper").horizon + 1, 3)
        assert tr["estimate_cov"].shape == (t, tr["obstacles"].shape[1], 3, 3)
        np.testing.assert_array_equal(tr["estimate_cov"], np.swapaxes(tr["estimate_cov"], 2, 3))
        assert np.all(np.linalg.eigvalsh(tr["estimate_cov"]) > 0)
        alive = tr["alive"]
        if policy == "repulsion":  # no MPC: no plans
            assert np.isnan(tr["plans"]).all()
        else:  # a plan starts at the drone (point mass: no actuation lag)
            np.testing.assert_array_equal(tr["plans"][:, :, 0][alive], tr["drones"][alive])
            assert np.isnan(tr["plans"][~alive]).all()
        # A cause in step k → k + 1 ends a live drone: dead from frame k + 1 on.
        ks, idx = np.nonzero(tr["causes"])
        for k, i in zip(ks, idx):
            assert alive[k, i] and (k + 1 == t or not alive[k + 1, i])
        assert len(ks) == on["collisions"] + on["out_of_bounds"] == n - on["survivors"]
    assert len(ks) > 0, "the repulsion-only ablation loses drones on the paper scenario"
    # The paper variant predicts N_h steps at constant velocity: p + v·l·Ts.
    _, tr = run_expert_episode("paper", "pso-mpc-paper", seed=0, record=True)
    assert tr["predictions"].shape[2] == make_config("paper").horizon + 1


class _ExpertRunner(EpisodeRunner):
    """The expert as a learned policy would fly (through the ParallelEnv, fly_episode)."""

    def __init__(self, policy):
        self.policy = policy
        self.meta = {}

    def start(self, core):
        ex = _core.Expert(expert_config(self.policy).to_json(), core)
        return lambda obs: ex.act(core)


@pytest.mark.parametrize("policy", ["pso-mpc-paper", "repulsion"])
def test_the_env_recorder_sees_what_the_expert_trace_sees(policy, tmp_path):
    """EnvRecorder (for policies that are not the expert) records the same frames from the env
    as the expert's own trace: the expert flown through RecordingRunner is the same episode."""
    require("rerun")
    cfg = make_config("paper")
    metrics, trace = run_expert_episode(cfg, policy, seed=3, record=True)
    rec = replay.EnvRecorder()
    m = replay.RecordingRunner(_ExpertRunner(policy), rec)(cfg, 3)
    assert {k: v for k, v in m.items() if k not in TIMING and k != "inference_us_per_step"} == {
        k: v for k, v in metrics.items() if k not in TIMING
    }
    env = rec.trace()
    for key in ("t", "drones", "alive", "slots", "obstacles", "estimates", "min_obstacle_distance", "causes"):
        np.testing.assert_allclose(env[key], trace[key], rtol=0, atol=1e-12, err_msg=key)
    # Its predictions are the filters' constant-velocity paths over N_h: the paper variant's.
    if policy == "pso-mpc-paper":
        np.testing.assert_allclose(env["predictions"], trace["predictions"], rtol=0, atol=1e-9)
    assert "estimate_cov" not in env  # position sensing: the env does not expose the covariance
    path = replay.write_recording(tmp_path / "env.rrd", env, cfg, metrics=m)
    _, temporal = read(path)
    assert len(temporal["/world/drones"]) == metrics["steps"]
    assert "/world/mpc_plans" not in temporal and "/status/phase" not in temporal
    lost = [r for r in temporal.get("/events", []) if "lost" in r["TextLog:text"][0]]
    assert len(lost) == cfg.swarm.n_drones - metrics["survivors"]
    crashed = [r["Scalars:scalars"][0] for r in temporal["/status/crashed_drones"]]
    assert crashed == list((~trace["alive"]).sum(axis=1))


def test_range_bearing_estimates_carry_the_track_covariance():
    require("rerun")
    cfg = make_config("field")
    env = swarm_env.parallel_env(cfg)
    env.reset(seed=2_000_000)
    rec = replay.EnvRecorder()
    while env.agents and env.core.step_index < 40:
        rec.capture(env.core)
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    tr = rec.trace()
    cov = tr["estimate_cov"]
    seen = np.all(np.isfinite(cov), axis=(2, 3))
    assert seen.any() and np.all(np.isfinite(tr["estimates"])[seen.nonzero()])
    np.testing.assert_array_equal(cov[seen], np.swapaxes(cov[seen], 1, 2))


def test_evaluate_records_the_first_k_episodes(tmp_path):
    require("rerun")
    rows = evaluate("pso-mpc", "paper", episodes=3, seed=2_000_000, progress=False, record=tmp_path, record_episodes=2)
    files = sorted(tmp_path.glob("*.rrd"))
    assert [f.name for f in files] == ["pso-mpc_paper_seed2000000.rrd", "pso-mpc_paper_seed2000001.rrd"]
    for f, row in zip(files, rows):
        _, temporal = read(f)
        assert len(temporal["/world/drones"]) == row["steps"]
        runs = temporal["/status/pso_runs"][-1]["Scalars:scalars"][0]
        assert runs == row["pso_runs"]  # the recorded episode is the evaluated one
        dmin = [r["Scalars:scalars"][0] for r in temporal["/metrics/min_obstacle_distance_m"]]
        assert min(dmin[1:]) >= row["min_obstacle_distance_m"] - 1e-12
    # A non-expert policy: the evaluated episodes are recorded as they fly.
    rows = evaluate("random", "paper", episodes=2, seed=2_000_000, progress=False, record=tmp_path / "random")
    for row in rows:
        _, temporal = read(replay.recording_path(tmp_path / "random", "random", "paper", row["seed"]))
        assert len(temporal["/world/drones"]) == row["steps"]
        crashed = temporal["/status/crashed_drones"][-1]["Scalars:scalars"][0]
        lost = [r for r in temporal.get("/events", []) if "lost" in r["TextLog:text"][0]]
        # Every lost drone is an event (the last step's too, at step T).
        assert len(lost) == make_config("paper").swarm.n_drones - row["survivors"] >= crashed


def test_evaluate_refuses_bad_record_arguments(tmp_path):
    require("rerun")
    with pytest.raises(ValueError, match="episode_fn"):
        evaluate("mine", "paper", episodes=1, progress=False, episode_fn=lambda c, s: {}, record=tmp_path)
    with pytest.raises(ValueError, match="record_episodes needs record"):
        evaluate("pso-mpc", "paper", episodes=1, progress=False, record_episodes=1)
    with pytest.raises(ValueError, match="record_episodes must be"):
        evaluate("pso-mpc", "paper", episodes=1, progress=False, record=tmp_path, record_episodes=0)


def test_recording_paths():
    assert replay.recording_path("d", "pso-mpc", "random", 7).as_posix() == "d/pso-mpc_random_seed7.rrd"
    assert replay.recording_path("d", "sb3:models/ppo_x.zip", "hard", 1).name == "ppo_x_hard_seed1.rrd"
    assert replay.recording_path("d", "rllib:runs/rllib_y/checkpoint", "random", 1).name == "rllib_y_random_seed1.rrd"
    assert replay.recording_path("d", "pso-mpc", make_config("paper"), 1).name == "pso-mpc_custom_seed1.rrd"


def test_sigma_ellipsoids_of_a_rotated_covariance():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3, 3))
    cov = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(3)
    half, quat = replay.sigma_ellipsoids(cov)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0)
    x, y, z, w = quat.T
    rot = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )
    np.testing.assert_allclose(rot @ (np.square(half)[:, :, None] * np.swapaxes(rot, 1, 2)), cov, atol=1e-9)


def test_a_missing_rerun_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun → ImportError
    with pytest.raises(ImportError, match=r"pip install 'swarm-env\[replay\]'"):
        replay.require_rerun()
    argv = ["evaluate", "--episodes", "1", "--quiet", "--record", str(tmp_path / "r"), "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm-env evaluate: error: --record:") and "swarm-env[replay]" in err
    assert not any(tmp_path.iterdir())


# -- the command line --------------------------------------------------------------------------


def test_cli_evaluate_record_writes_a_readable_recording(tmp_path, capsys):
    require("rerun")
    rec = tmp_path / "rec"
    argv = ["evaluate", "--scenario", "paper", "--episodes", "1", "--seed", "2000000", "--quiet"]
    assert cli.main([*argv, "--record", str(rec), "--out", str(tmp_path)]) == 0
    assert "wrote 1 Rerun recording(s)" in capsys.readouterr().out
    (f,) = rec.glob("*.rrd")
    assert f.name == "pso-mpc_paper_seed2000000.rrd"
    row = json.loads((tmp_path / "eval_pso-mpc_paper_1ep_seed2000000.json").read_text())
    _, temporal = read(f)
    assert set(WORLD) <= set(temporal) and len(temporal["/world/drones"]) == make_config("paper").episode_steps
    runs = temporal["/status/pso_runs"][-1]["Scalars:scalars"][0]
    assert math.isclose(runs, row["pso_runs"]["mean"])


def test_cli_demo_record_writes_both_variants(tmp_path, capsys):
    require("rerun")
    assert cli.main(["demo", "--out", str(tmp_path), "--record"]) == 0  # next to the figures
    assert cli.main(["demo", "--out", str(tmp_path / "b"), "--record", str(tmp_path / "elsewhere")]) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "metrics.json").read_text())
    for d in (tmp_path, tmp_path / "elsewhere"):
        names = sorted(f.name for f in d.glob("*.rrd"))
        assert names == ["pso-mpc-paper_paper_seed0.rrd", "pso-mpc_paper_seed0.rrd"], d
        assert str(d / "pso-mpc_paper_seed0.rrd") in out
    for label, policy in (("paper variant", "pso-mpc-paper"), ("adaptive variant", "pso-mpc")):
        _, temporal = read(tmp_path / f"{policy}_paper_seed0.rrd")
        runs = temporal["/status/pso_runs"][-1]["Scalars:scalars"][0]
        assert runs == doc["runs"][label]["pso_runs"]
    assert not list((tmp_path / "b").glob("*.rrd"))


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["evaluate", "--record-episodes", "2", "--quiet"], "--record-episodes needs --record DIR"),
        (["evaluate", "--record", "r", "--record-episodes", "0", "--quiet"], "--record-episodes must be ≥ 1"),
    ],
)
def test_cli_bad_record_values(argv, needle, capsys, tmp_path):
    assert cli.main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_a_learned_policy_is_recorded_as_it_is_evaluated(tmp_path):
    require("rerun")
    require("stable_baselines3")
    policy = f"sb3:{Path(__file__).resolve().parents[1] / 'models' / 'dagger_s0.zip'}"
    plain = evaluate(policy, "random", episodes=1, progress=False)
    recorded = evaluate(policy, "random", episodes=1, progress=False, record=tmp_path)
    del plain[0]["inference_us_per_step"], recorded[0]["inference_us_per_step"]  # wall-clock
    assert recorded[0] == plain[0]
    (f,) = tmp_path.glob("*.rrd")
    assert f.name == "dagger_s0_random_seed1000000.rrd"
    _, temporal = read(f)
    assert len(temporal["/world/drones"]) == plain[0]["steps"]
