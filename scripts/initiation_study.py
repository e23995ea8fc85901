#!/usr/bin/env python3
"""Single-point against two-point track initiation (``tracker.initiation``) under field sensing:
``scripts/tracker_study.py --compare initiation`` (the cost per step and the adaptive expert's
tracking and flight under each, on tuning seeds).

    python scripts/initiation_study.py --seed 2230000 --episodes 2000

Writes ``docs/results/field/initiation_<seed>_<episodes>.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tracker_study

INITIATIONS = tuple(tracker_study.VARIANTS["initiation"])


def main(argv: list[str] | None = None) -> int:
    return tracker_study.main(argv, compare="initiation", script="initiation_study.py")


if __name__ == "__main__":
    raise SystemExit(main())
