"""The results tables of the README and the docs, one module per topic.

Each module has a ``TABLES`` dict: table name → a function returning the table's Markdown lines,
read from committed files under ``docs/results/`` only. Links are written relative to the
repository root (``docs/results/…``); ``scripts/render_tables.py`` rewrites them per page.
"""

from __future__ import annotations

from collections.abc import Callable

from . import bench, expert, learned, presets, shield, studies

TABLES: dict[str, Callable[[], list[str]]] = {}
for _module in (bench, expert, learned, presets, shield, studies):
    for _name, _fn in _module.TABLES.items():
        if _name in TABLES:
            raise RuntimeError(f"table {_name!r} is defined twice")
        TABLES[_name] = _fn
