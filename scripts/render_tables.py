#!/usr/bin/env python3
"""Renders the results tables of the README and the docs from the committed result files.

    python scripts/render_tables.py           # rewrites every table between its markers
    python scripts/render_tables.py --check   # exit 1 if a table differs from its files

A table lives between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` in README.md,
``docs/*.md`` or a ``docs/results/**/README.md``; NAME is a key of ``result_tables.TABLES``
(``scripts/result_tables/``, one module per topic). Each renderer reads only committed files
under ``docs/results/``, so a table and its files cannot disagree: ``tests/test_tables.py``
re-renders every table and fails on a difference.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
sys.path.insert(0, str(ROOT / "scripts"))

from result_tables import TABLES  # noqa: E402

MARKER = re.compile(r"(<!-- table:([a-z0-9-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.S)


def targets() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted(RESULTS.rglob("README.md"))]


def _relink(lines: list[str], path: Path) -> list[str]:
    """Links are written relative to the repository root; rewrite them for ``path``'s folder."""
    base = os.path.relpath(RESULTS, path.parent).replace(os.sep, "/") + "/"
    return [line.replace("](docs/results/", "](" + base) for line in lines]


def render(path: Path) -> tuple[str, list[str]]:
    """The file's text with every table re-rendered, and the table names found in it."""
    text = path.read_text()
    found: list[str] = []

    def sub(m: re.Match[str]) -> str:
        name = m[2]
        if name not in TABLES:
            raise SystemExit(f"{path.relative_to(ROOT)}: unknown table {name!r} (known: {sorted(TABLES)})")
        found.append(name)
        return m[1] + "\n".join(_relink(TABLES[name](), path)) + "\n" + m[4]

    return MARKER.sub(sub, text), found


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="fail if a table differs from its files")
    args = p.parse_args(argv)
    stale = []
    for path in targets():
        new, found = render(path)
        if not found:
            continue
        if new != path.read_text():
            stale.append(path.relative_to(ROOT))
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print("tables out of date (run python scripts/render_tables.py): " + ", ".join(map(str, stale)))
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
