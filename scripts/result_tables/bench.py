"""Tables of the benchmarks: throughput, scaling, soak, RLlib sampling."""

from __future__ import annotations

from collections.abc import Callable

TABLES: dict[str, Callable[[], list[str]]] = {}
