"""The evaluation protocol: disjoint seeds, intervals."""

import math

import pytest

from swarm_env import protocol


def test_training_worlds_never_reach_the_evaluation_seeds():
    assert protocol.train_world_seeds(0, 3) == [0, 1, 2]
    assert protocol.train_world_seeds(7, 2) == [70000, 70001]
    top = protocol.train_world_seeds(protocol.MAX_TRAINING_SEED, protocol.TRAIN_SEED_STRIDE)
    assert max(top) < protocol.EVAL_SEED_BASE == protocol.eval_seeds(1)[0]
    for bad in (-1, protocol.MAX_TRAINING_SEED + 1):
        with pytest.raises(ValueError, match="training seed"):
            protocol.train_world_seeds(bad, 1)
    with pytest.raises(ValueError, match="num_worlds"):
        protocol.train_world_seeds(0, protocol.TRAIN_SEED_STRIDE + 1)
    with pytest.raises(TypeError):
        protocol.train_world_seeds(1.5, 1)


def test_the_tuning_seeds_lie_between_the_evaluation_and_the_sealed_seeds():
    t = protocol.TUNING_SEEDS
    assert t.start == protocol.TUNE_SEED_BASE > protocol.EVAL_SEED_BASE + 999_999
    assert t.stop <= protocol.SEALED_SEED_BASE and t.step == 1


def test_seed_ranges_and_disjointness_check():
    assert protocol.seed_ranges([5, 1, 2, 3, 9, 10]) == [[1, 3], [5, 5], [9, 10]]
    meta = {"train_world_seeds": [[0, 15], [100, 100]]}
    protocol.check_disjoint(meta, protocol.eval_seeds(100))
    protocol.check_disjoint({}, range(10))  # a model without a record is not refused
    with pytest.raises(ValueError, match=r"\[100\]"):
        protocol.check_disjoint(meta, [99, 100, 101])


def test_mean_ci_matches_the_t_interval():
    r = protocol.mean_ci([0.1, 0.2, 0.3])
    # mean 0.2, sd 0.1, t(2) = 4.303: half-width 4.303 * 0.1 / sqrt(3)
    assert r["mean"] == pytest.approx(0.2) and r["half_width"] == pytest.approx(4.303 * 0.1 / math.sqrt(3))
    assert r["lo"] == pytest.approx(0.2 - r["half_width"]) and r["n"] == 3
    assert math.isnan(protocol.mean_ci([1.0])["half_width"])
    assert protocol.mean_ci([])["n"] == 0


def test_wilson_interval():
    lo, hi = protocol.wilson(0, 100)
    assert lo == 0.0 and hi == pytest.approx(0.0370, abs=2e-4)  # the rule of three's cousin
    lo, hi = protocol.wilson(50, 100)
    assert lo == pytest.approx(0.4038, abs=2e-4) and hi == pytest.approx(0.5962, abs=2e-4)


def test_learned_policies_are_evaluated_on_one_blas_thread():
    """evaluate() flies a per-step policy with BLAS limited to one thread (a 12-row forward
    gains nothing from more, and spins beside other jobs), and gives the limit back after."""
    from threadpoolctl import threadpool_info

    from swarm_env.evaluate import evaluate, run_random_policy

    def blas_threads():
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    before = blas_threads()
    assert before, "numpy's BLAS is visible to threadpoolctl"
    seen = []

    def episode(cfg, seed):
        seen.append(blas_threads())
        return run_random_policy(cfg, seed)

    rows = evaluate("random", "paper", episodes=2, progress=False, episode_fn=episode, episode_steps=5)
    assert len(rows) == 2 and seen == [[1] * len(before)] * 2
    assert blas_threads() == before
