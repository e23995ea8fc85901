"""The results tables of the README and the docs are rendered from committed files.

``scripts/render_tables.py`` writes each table between its ``<!-- table:NAME -->`` markers from
files under ``docs/results/``; a table edited by hand, or a result file changed without
re-rendering, fails here. The learned-policy aggregates are themselves checked against the
per-seed evaluation files they name.
"""

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


render_tables = _module(ROOT / "scripts" / "render_tables.py", "render_tables")
aggregate = sys.modules["aggregate"]


def test_every_table_matches_its_files():
    stale = []
    for path in render_tables.targets():
        new, _ = render_tables.render(path)
        if new != path.read_text():
            stale.append(str(path.relative_to(ROOT)))
    assert not stale, f"tables out of date, run `python scripts/render_tables.py`: {stale}"


def test_the_readme_and_the_docs_carry_the_main_tables():
    found = {p.relative_to(ROOT).as_posix(): set(render_tables.render(p)[1]) for p in render_tables.targets()}
    assert {"expert", "learned"} <= found["README.md"]
    assert {
        "expert",
        "expert-sealed",
        "expert-checks",
        "expert-paper",
        "expert-heldout-1000",
        "expert-perturbed",
    } <= found["docs/expert.md"]
    assert {"learned-full", "learned-hard-full"} <= found["docs/training.md"]
    used = set().union(*found.values())
    assert used == set(render_tables.TABLES), f"tables rendered nowhere: {set(render_tables.TABLES) - used}"


def test_a_hand_edited_table_is_caught(tmp_path):
    text = (ROOT / "README.md").read_text()
    start = text.index("<!-- table:expert -->")
    row = text.index("| `random` | `pso-mpc` |", start)
    edited = text[:row] + text[row:].replace(" 0 / 1,000 ", " 0 / 999 ", 1)
    page = ROOT / "docs" / "_table_probe.md"  # under a target folder, removed below
    try:
        page.write_text(edited)
        new, found = render_tables.render(page)
        assert "expert" in found and new != edited
        assert " 0 / 999 " not in new and "| `random` | `pso-mpc` | 9,000,000–9,000,999 | 0 / 1,000 |" in new
    finally:
        page.unlink()


def test_unknown_table_names_fail_loudly(tmp_path):
    page = ROOT / "docs" / "_table_probe_unknown.md"
    try:
        page.write_text("<!-- table:no-such-table -->\n<!-- /table:no-such-table -->\n")
        with pytest.raises(SystemExit, match="unknown table"):
            render_tables.render(page)
    finally:
        page.unlink()


@pytest.mark.parametrize("summary", ["learned/summary.json", "learned/summary_hard.json"])
def test_learned_aggregates_match_their_per_seed_files(summary):
    rows = json.loads((ROOT / "docs" / "results" / summary).read_text())
    assert rows
    for row in rows:
        files = [str(ROOT / f) for f in row["files"]]
        assert all(Path(f).is_file() for f in files), row["label"]
        again = aggregate.aggregate(row["label"], files)
        for key, _, _ in aggregate.FIGURES:
            a, b = row[key]["mean"], again[key]["mean"]
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12), (row["label"], key)
