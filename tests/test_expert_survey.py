"""``scripts/expert_survey.py``: an expert's contact rate on a range of tuning seeds, its
contacts classified by ``scripts/hard_study.py``. Checked against a direct evaluation of the
same seeds; held-out seeds are refused."""

import json
import sys
from pathlib import Path

import pytest
from _support import require

from swarm_env import evaluate
from swarm_env.protocol import wilson

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import expert_survey

require("scipy")  # the avoidability LP


def test_the_survey_counts_and_classifies_the_contacts_of_its_seeds(tmp_path):
    out = tmp_path / "survey.json"
    args = ["--scenario", "random", "--policy", "pso-mpc-paper", "--seed", "2990000", "--episodes", "4"]
    assert expert_survey.main([*args, "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    rows = evaluate.evaluate("pso-mpc-paper", "random", episodes=4, seed=2_990_000, progress=False)
    want = [r["seed"] for r in rows if r["collisions"] > 0]
    assert want, "the paper expert collides in most random episodes: the contact path must run"
    assert s["colliding_seeds"] == want and s["colliding_episodes"] == len(want) and s["episodes"] == 4
    assert s["collision_rate_wilson95"] == list(wilson(len(want), 4))
    # The paper expert's contacts are with obstacles: every colliding seed has its records.
    assert s["contacts"] and {c["seed"] for c in s["contacts"]} == set(want)
    for c in s["contacts"]:
        assert c["min_distance_m"] < 1.0 + 1e-6  # a drone-obstacle contact (r = 1 m)
        assert c["verdict"] in ("avoidable (point-mass relaxation)", "no escape found (not a proof)")
        assert (c["avoidable_from_trigger"] is not None) == c["verdict"].startswith("avoidable")


@pytest.mark.parametrize(
    ("seed", "episodes"), [("1000000", "10"), ("1999995", "10"), ("2999991", "10"), ("8999990", "10"), ("2000000", "0")]
)
def test_held_out_seeds_and_empty_ranges_are_refused(seed, episodes, capsys):
    with pytest.raises(SystemExit) as e:
        expert_survey.main(["--seed", seed, "--episodes", episodes])
    assert e.value.code == 2
    assert ("--episodes must be" if episodes == "0" else "tuning seeds") in capsys.readouterr().err


@pytest.mark.parametrize("seed", ["2000000", "2999990"])
def test_the_edges_of_the_tuning_range_are_accepted(seed, tmp_path):
    out = tmp_path / "s.json"
    assert expert_survey.main(["--scenario", "random", "--seed", seed, "--episodes", "10", "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["seeds"] == [int(seed), int(seed) + 9] and s["episodes"] == 10
