"""The command line: demo, evaluate and bench run and write what they promise."""

import json

import numpy as np
import pytest
from _support import require

from swarm_env import cli


def test_demo_writes_metrics_and_figures(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "paper (reported)" in out and "adaptive variant" in out
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert set(doc["runs"]) == {"paper variant", "adaptive variant"}
    assert doc["runs"]["adaptive variant"]["collisions"] == 0
    import matplotlib.image

    for name in ("trajectories_3d", "altitude", "min_distance", "shifts"):
        path = tmp_path / f"{name}.png"
        assert path.stat().st_size > 10_000
        img = matplotlib.image.imread(path)  # a decodable, non-blank figure
        assert img.ndim == 3 and min(img.shape[:2]) > 200
        assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 50, name
    # The printed table and the JSON agree.
    adaptive = doc["runs"]["adaptive variant"]
    assert f"{adaptive['min_obstacle_distance_m']:.3f}" in out


def test_evaluate_writes_a_table(tmp_path, capsys):
    for policy in ("pso-mpc", "random"):
        assert (
            cli.main(
                [
                    "evaluate",
                    "--policy",
                    policy,
                    "--scenario",
                    "random",
                    "--episodes",
                    "3",
                    "--seed",
                    "1",
                    "--out",
                    str(tmp_path),
                    "--quiet",
                ]
            )
            == 0
        )
    out = capsys.readouterr().out
    assert "collision rate" in out and "±" in out
    summary = json.loads((tmp_path / "eval_pso-mpc_random_3ep_seed1.json").read_text())
    assert summary["episodes"] == 3
    assert (tmp_path / "eval_random_random_3ep_seed1.csv").read_text().count("\n") == 4


def test_bench_prints_figures(capsys):
    assert cli.main(["bench", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "agent-steps/s" in out and "frames/s" in out and "per control step" in out


def test_bench_batch_reports_the_median_of_its_windows_and_their_range():
    from swarm_env import bench

    r = bench.bench_batch(2, 0.3, windows=3)
    lo, hi = r["engine_agent_steps_per_s_range"]
    assert 0 < lo <= r["engine_agent_steps_per_s"] <= hi
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="windows"):
            bench.bench_batch(1, 0.1, windows=bad)


def test_bench_field_cost_reports_paired_ratios(monkeypatch):
    from swarm_env import bench

    # Rates per label and round (agent-steps/s): the ratios are random's over the variant's.
    rates = {
        None: [4.0, 6.0, 5.0],
        "random+range_bearing": [2.0, 2.0, 2.5],
        "random+range_bearing_single_point": [1.0, 2.0, 1.0],
    }
    calls = dict.fromkeys(rates, 0)

    def fake(worlds, seconds, scenario, label=None, windows=3):
        assert (worlds, seconds, scenario, windows) == (1, 0.5, "random", 1)
        calls[label] += 1
        return {"engine_agent_steps_per_s": rates[label][calls[label] - 1]}

    monkeypatch.setattr(bench, "bench_batch", fake)
    r = bench.bench_field_cost(1, rounds=3, seconds=0.5)
    assert r["random+range_bearing"]["median"] == 2.0  # ratios 2, 3, 2
    assert r["random+range_bearing"]["range"] == [2.0, 3.0]
    assert r["random+range_bearing_single_point"]["median"] == 4.0  # ratios 4, 3, 5
    assert r["random_median"] == 5.0
    for bad in (1, 2.0, True):
        with pytest.raises(ValueError, match="rounds"):
            bench.bench_field_cost(1, rounds=bad)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["evaluate", "--episodes", "0", "--quiet"], "--episodes must be ≥ 1, got 0"),
        (["evaluate", "--policy", "sb3:missing.zip", "--quiet"], "no such model file: 'missing.zip'"),
        (["evaluate", "--policy", "nonsense", "--quiet"], "unknown policy 'nonsense'"),
        (["evaluate", "--seed", "-1", "--episodes", "2", "--quiet"], "--seed must be in"),
        (["demo", "--seed", "-5"], "--seed must be in"),
        (["bench", "--seconds", "0"], "--seconds must be in"),
    ],
)
def test_bad_values_are_one_line_errors_with_exit_code_2(argv, needle, capsys, tmp_path):
    assert cli.main([*argv, "--out", str(tmp_path)] if argv[0] != "bench" else argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"swarm-env {argv[0]}: error: ") and needle in err, err
    assert not any(tmp_path.iterdir()), "nothing is written on a usage error"


def test_an_unreadable_model_is_a_one_line_error(capsys, tmp_path):
    require("stable_baselines3")  # the rl extra: without it the error names the missing extra instead
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    assert cli.main(["evaluate", "--policy", f"sb3:{bad}", "--episodes", "1", "--quiet", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot evaluate sb3:{bad}" in err, err


@pytest.mark.parametrize("command", [[], ["demo"], ["evaluate"], ["bench"]])
def test_every_help_shows_the_defaults(command, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([*command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    if command:
        assert "(default: " in out
    expected = {
        "demo": ["(default: out)", "(default: 0)"],
        "evaluate": ["(default: pso-mpc)", "(default: 100)"],
        "bench": ["(default: 3.0)"],
    }
    for s in expected.get(command[0] if command else "", []):
        assert s in out, (s, out)
