"""The command line: demo, evaluate and bench run and write what they promise."""

import json

from swarm_env import cli


def test_demo_writes_metrics_and_figures(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "paper (reported)" in out and "adaptive variant" in out
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert set(doc["runs"]) == {"paper variant", "adaptive variant"}
    assert doc["runs"]["adaptive variant"]["collisions"] == 0
    for name in ("trajectories_3d", "altitude", "min_distance", "shifts"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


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
