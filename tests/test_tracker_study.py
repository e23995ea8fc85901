"""``scripts/tracker_study.py`` (and ``scripts/initiation_study.py``, its initiation comparison):
tracker variants under field sensing — the cost rows and the expert's tracking figures, checked
against a direct evaluation; held-out seeds refused."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import swarm_env
from swarm_env import _core
from swarm_env.expert import expert_config

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import initiation_study
import tracker_study


def test_the_study_reports_both_initiations_on_its_seeds(tmp_path):
    out = tmp_path / "initiation.json"
    args = ["--seed", "2990000", "--episodes", "3", "--rounds", "1", "--steps", "3"]
    assert initiation_study.main([*args, "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["command"] == "python scripts/initiation_study.py " + " ".join(args) + f" --out {out}"
    assert s["seeds"] == [2_990_000, 2_990_002]
    (row,) = s["cost_cpu_us_per_agent_step"]
    for i in initiation_study.INITIATIONS:
        assert row[f"ratio {i}"] == pytest.approx(row[f"random+range_bearing {i}"] / row["random"])
        assert row[f"random+range_bearing {i}"] > 0
    got = {r["initiation"]: r for r in s["expert_on_field"]}
    assert set(got) == set(initiation_study.INITIATIONS)
    field = swarm_env.make_config("field")
    for init, r in got.items():
        cfg = dataclasses.replace(field, tracker=dataclasses.replace(field.tracker, initiation=init))
        ms = _core.evaluate_expert(cfg.to_json(), expert_config("pso-mpc").to_json(), [2_990_000, 2_990_001, 2_990_002])
        assert r["gospa_m"] == pytest.approx(np.mean([m["gospa_m"] for m in ms]))
        assert r["id_switches_per_episode"] == pytest.approx(np.mean([m["id_switches"] for m in ms]))
        assert r["colliding_episodes"] == sum(m["collisions"] > 0 for m in ms)
    # The two initiations are different trackers: their tracks differ on these seeds.
    assert got["single_point"]["gospa_m"] != got["two_point"]["gospa_m"]


@pytest.mark.parametrize(
    ("seed", "episodes"), [("1000000", "10"), ("2999995", "10"), ("10000000", "5"), ("2000000", "0")]
)
def test_held_out_seeds_and_empty_ranges_are_refused(seed, episodes, tmp_path):
    with pytest.raises(SystemExit) as e:
        initiation_study.main(["--seed", seed, "--episodes", episodes, "--out", str(tmp_path / "x.json")])
    assert e.value.code == 2


def test_the_confirmation_study_reports_each_variant_as_a_direct_evaluation(tmp_path):
    out = tmp_path / "confirmation.json"
    args = ["--compare", "confirmation", "--seed", "2990000", "--episodes", "3", "--rounds", "1", "--steps", "3"]
    assert tracker_study.main([*args, "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["command"].startswith("python scripts/tracker_study.py --compare confirmation")
    names = tracker_study.VARIANTS["confirmation"]
    (row,) = s["cost_cpu_us_per_agent_step"]
    assert {f"ratio {n}" for n in names} <= set(row)
    got = {r["confirmation"]: r for r in s["expert_on_field"]}
    assert set(got) == set(names)
    field = swarm_env.make_config("field")
    seeds = [2_990_000, 2_990_001, 2_990_002]
    for name, r in got.items():
        cfg = dataclasses.replace(field, tracker=dataclasses.replace(field.tracker, **names[name]))
        ms = _core.evaluate_expert(cfg.to_json(), expert_config("pso-mpc").to_json(), seeds)
        assert r["gospa_m"] == pytest.approx(np.mean([m["gospa_m"] for m in ms]))
        assert r["false_tracks_per_step"] == pytest.approx(np.mean([m["false_tracks_per_step"] for m in ms]))
