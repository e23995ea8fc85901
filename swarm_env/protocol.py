"""The evaluation protocol for learned policies: disjoint seeds and intervals.

Scenarios are named by seeds. ``reset(seed=s)`` derives the episode's 64-bit scenario seed from
a ChaCha8 stream keyed by ``s``; a world seeded with ``s`` that resets without a seed draws
its next scenario seeds from the same stream. So two seed sets give disjoint scenarios when
the seeds that *key* the streams are disjoint (later draws of a stream are 64-bit values: a
clash with another stream's first draw has probability ≈ 2⁻⁶⁴ per pair).

* **Training** world ``e`` of training seed ``t`` is keyed by ``t · 10 000 + e``
  (:func:`train_world_seeds`), ``t`` in 0–99, so every training stream is keyed below
  :data:`EVAL_SEED_BASE`.
* **Evaluation** uses the held-out seeds ``1 000 000, 1 000 001, …`` (:func:`eval_seeds`), the
  default of ``swarm-env evaluate``. The training scripts write the keys they used into the
  model's sidecar (``train_world_seeds``), and :func:`check_disjoint` refuses an evaluation
  whose seeds overlap them.
* **Tuning and validation** use 2 000 000 and up (:data:`TUNE_SEED_BASE`): read freely.
* **Sealed**: the expert's tables are reported on 9 000 000 and up (:data:`SEALED_SEED_BASE`),
  evaluated once per committed configuration and never read while designing; seeds
  1 000 000–1 000 999 served the expert's design (CONTRIBUTING.md, "Seeds").
* **Reporting**: a learned figure is the mean over ≥ 3 training seeds with a 95 % Student-t
  interval over seeds (:func:`mean_ci`); a collision rate pooled over episodes also gets a
  Wilson interval (:func:`wilson`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

#: First seed of the held-out evaluation scenarios.
EVAL_SEED_BASE = 1_000_000
#: First seed of validation and tuning (read freely while designing).
TUNE_SEED_BASE = 2_000_000
#: The tuning seeds the design studies (``scripts/expert_survey.py``,
#: ``scripts/initiation_study.py``) accept; 3 000 000 and up hold held-out sets.
TUNING_SEEDS = range(TUNE_SEED_BASE, 3_000_000)
#: First seed of the sealed evaluation set of the expert's tables (evaluated once, never read while designing).
SEALED_SEED_BASE = 9_000_000
#: Training seed ``t`` keys its worlds with ``t · TRAIN_SEED_STRIDE + e``.
TRAIN_SEED_STRIDE = 10_000
#: Training seeds allowed by the protocol (keeps every training key below EVAL_SEED_BASE).
MAX_TRAINING_SEED = EVAL_SEED_BASE // TRAIN_SEED_STRIDE - 1

# Two-sided 95 % quantiles of Student's t for 1–30 degrees of freedom.
_T95 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip


def train_world_seeds(training_seed: int, num_worlds: int) -> list[int]:
    """The seeds that key the ``num_worlds`` training worlds of ``training_seed``."""
    if isinstance(training_seed, bool) or not isinstance(training_seed, int):
        raise TypeError(f"training seed must be an int, got {training_seed!r}")
    if not 0 <= training_seed <= MAX_TRAINING_SEED:
        raise ValueError(
            f"training seed must be in 0…{MAX_TRAINING_SEED} (disjoint from evaluation), got {training_seed}"
        )
    if not 1 <= num_worlds <= TRAIN_SEED_STRIDE:
        raise ValueError(f"num_worlds must be in 1…{TRAIN_SEED_STRIDE}, got {num_worlds}")
    base = training_seed * TRAIN_SEED_STRIDE
    return list(range(base, base + num_worlds))


def eval_seeds(episodes: int, start: int = EVAL_SEED_BASE) -> list[int]:
    """Seeds of ``episodes`` evaluation episodes from ``start`` on (default: held out)."""
    if episodes < 1:
        raise ValueError(f"episodes must be ≥ 1, got {episodes}")
    return list(range(start, start + episodes))


def seed_ranges(seeds: Sequence[int]) -> list[list[int]]:
    """Compact ``[[lo, hi], …]`` (inclusive) form of a seed list, for sidecars."""
    out: list[list[int]] = []
    for s in sorted({int(x) for x in seeds}):
        if out and s == out[-1][1] + 1:
            out[-1][1] = s
        else:
            out.append([s, s])
    return out


def check_disjoint(meta: dict[str, Any], seeds: Iterable[int], what: str = "model") -> None:
    """Raises ``ValueError`` when evaluation ``seeds`` key a stream the model trained on
    (``meta["train_world_seeds"]``: the ranges written by the training scripts)."""
    ranges = meta.get("train_world_seeds")
    if not ranges:
        return
    clash = [s for s in seeds if any(lo <= s <= hi for lo, hi in ranges)]
    if clash:
        raise ValueError(
            f"evaluation seeds {clash[:5]}{'…' if len(clash) > 5 else ''} were training worlds of this {what} "
            f"(train_world_seeds {ranges}); evaluate on held-out seeds, e.g. --seed {EVAL_SEED_BASE}"
        )


def mean_ci(values: Sequence[float], level: float = 0.95) -> dict[str, float]:
    """Mean and two-sided 95 % Student-t interval over ``values`` (e.g. one per training
    seed); the half-width is NaN for a single value."""
    if level != 0.95:
        raise ValueError("only the 95 % level is tabulated")
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(xs)
    if n == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "half_width": math.nan, "n": 0}
    mean = sum(xs) / n
    if n == 1:
        return {"mean": mean, "lo": math.nan, "hi": math.nan, "half_width": math.nan, "n": 1}
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    t = _T95[n - 2] if n - 1 <= len(_T95) else 1.960
    h = t * sd / math.sqrt(n)
    return {"mean": mean, "lo": mean - h, "hi": mean + h, "half_width": h, "n": n}


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of a proportion ``k / n``."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))
