"""Tables of the design studies: the expert's tuning and contacts, the reward study, the quadrotor expert's tuning."""

from __future__ import annotations

from collections.abc import Callable

TABLES: dict[str, Callable[[], list[str]]] = {}
