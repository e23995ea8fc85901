"""The committed models (models/*.zip) reproduce their committed held-out evaluations.

Each model's sidecar names its training worlds (disjoint from the evaluation seeds), and its
per-episode evaluation CSV (docs/results/learned/<name>/eval_*.csv) is what the README's
table aggregates; re-running the first episodes must give the same outcomes."""

import csv
import json
from pathlib import Path

import pytest
from _support import require

require("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "models").glob("*.zip"))


def test_models_are_committed_with_sidecars_and_evaluations():
    assert len(MODELS) >= 3, "models/ holds the learned policies behind the README's table"
    for m in MODELS:
        assert m.stat().st_size <= 5 * 2**20, f"{m.name} exceeds 5 MB"
        meta = json.loads(m.with_name(m.name.removesuffix(".zip") + ".swarm.json").read_text())
        assert meta["train_world_seeds"], m.name
        assert all(hi < 1_000_000 for _, hi in meta["train_world_seeds"]), "training worlds below the held-out seeds"
        assert (ROOT / "docs" / "results" / "learned" / m.stem).is_dir(), m.name


@pytest.mark.parametrize("model", MODELS, ids=[m.stem for m in MODELS])
def test_model_reproduces_its_first_evaluation_episodes(model):
    from swarm_env import evaluate

    name = model.stem.rsplit("_s", 1)[0]  # ppo_s0 → ppo
    # Models trained on `hard` (5 obstacle slots), `quadrotor` or `field` were evaluated there
    # (at the action level of their sidecar), the others on `random`; the table's rows are the
    # 1,000-episode evaluation (baselines/eval_1000.sh) where there is one, else the training
    # run's own.
    meta = json.loads(model.with_name(model.name.removesuffix(".zip") + ".swarm.json").read_text())
    scenario = meta["scenario"] if meta.get("scenario") in ("hard", "quadrotor", "field") else "random"
    root = ROOT / "docs" / "results" / "learned" / model.stem
    table = root / f"eval_{model.stem}_{scenario}_1000ep_seed1000000.csv"
    if not table.is_file():
        table = root / f"eval_{name}.csv"
    rows = list(csv.DictReader(table.open()))
    assert len(rows) in (100, 1000) and int(rows[0]["seed"]) == 1_000_000
    got = evaluate.evaluate(f"sb3:{model}", scenario, episodes=2, seed=1_000_000, progress=False)
    for want, have in zip(rows[:2], got):
        assert int(want["collisions"]) == have["collisions"]
        assert int(want["survivors"]) == have["survivors"]
        assert float(want["formation_rms_m"]) == pytest.approx(have["formation_rms_m"], rel=1e-3, abs=1e-3)


def _hard_table(model: Path) -> Path:
    root = ROOT / "docs" / "results" / "learned" / model.stem
    big = root / f"eval_{model.stem}_hard_1000ep_seed1000000.csv"
    return big if big.is_file() else root / f"eval_{model.stem}_hard_100ep_seed1000000.csv"


def _trained_on(model: Path) -> str:
    return json.loads(model.with_name(model.stem + ".swarm.json").read_text()).get("scenario", "random")


HARD = [m for m in MODELS if _trained_on(m) != "hard" and _hard_table(m).is_file()]


@pytest.mark.parametrize("model", HARD, ids=[m.stem for m in HARD])
def test_model_reproduces_its_first_hard_episodes_through_the_nearest_adapter(model):
    """The `hard` table (5 obstacle slots; the models have 3) flies through
    ``obstacle_slots="nearest"``; its committed episodes must come out again."""
    from swarm_env import evaluate

    rows = list(csv.DictReader(_hard_table(model).open()))
    got = evaluate.evaluate(
        f"sb3:{model}", "hard", episodes=2, seed=1_000_000, progress=False, obstacle_slots="nearest"
    )
    for want, have in zip(rows[:2], got):
        assert int(want["collisions"]) == have["collisions"]
        assert int(want["survivors"]) == have["survivors"]
        assert float(want["formation_rms_m"]) == pytest.approx(have["formation_rms_m"], rel=1e-3, abs=1e-3)
        assert float(want["obstacle_slots_dropped_rate"]) == pytest.approx(have["obstacle_slots_dropped_rate"])


def test_a_model_without_its_sidecar_is_refused_in_the_users_terms(tmp_path):
    """ppo_s0 was trained with conflict features (80 entries per drone); handed over without
    its sidecar the scenario's default observation has 68: refused before the first step,
    naming both sizes and the missing sidecar (not numpy's matmul error)."""
    import shutil

    from swarm_env.evaluate import evaluate

    bare = tmp_path / "ppo_s0.zip"
    shutil.copy(ROOT / "models" / "ppo_s0.zip", bare)
    with pytest.raises(ValueError) as e:
        evaluate(f"sb3:{bare}", "random", episodes=1, progress=False)
    msg = str(e.value)
    assert "expects 80 observation entries per drone, the scenario gives 68" in msg, msg
    assert "sidecar" in msg and "missing" in msg and "ppo_s0.swarm.json" in msg, msg


def test_a_model_on_another_action_level_is_refused_in_the_users_terms():
    """A model of 3-entry acceleration actions on the quadrotor's 4-entry body-rate level."""
    import dataclasses

    import swarm_env
    from swarm_env.evaluate import evaluate

    cfg = dataclasses.replace(
        swarm_env.make_config("quadrotor"),
        dynamics=swarm_env.DynamicsConfig(model="quadrotor", action="body_rates_thrust"),
    )
    with pytest.raises(ValueError, match=r"gives 3 action entries per drone, the scenario takes 4") as e:
        evaluate(f"sb3:{ROOT / 'models' / 'ppo_s0.zip'}", cfg, episodes=1, progress=False)
    assert "sidecar" not in str(e.value)
