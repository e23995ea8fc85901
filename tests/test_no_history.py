"""The README, the docs, the result notes and the code speak of the product, not of its history.

How the work was organised (issue numbers, rounds, sessions, dates of work, "today") belongs in
CHANGELOG.md and the version control history. A variant is named by its config or policy name
(``ExpertConfig.adaptive_legacy()``, ``pso-mpc-legacy``), never by when it was built.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = [
    r"\b[Ii]ssue \d+",
    r"\b(?:[Ff]irst|[Ss]econd|[Tt]hird|[Ff]ourth|[Ff]ifth|[Tt]his|[Ll]ast|[Nn]ext|[Pp]revious|[Ee]arlier|[Ll]ater"
    r"|[Dd]esign|[Tt]uning)[- ]rounds?\b",
    r"\bround \d+\b",
    r"\b[Ss]essions?\b",
    r"\b[Cc]losing notes?\b",
    r"\b[Tt]oday(?:'s)?\b",
    r"\bstops? \d+\b",
    r"\b(?:January|February|March|April|May|June|July|August|September|October|November|December) \d{1,2}\b",
    r"\b20\d\d-\d\d-\d\d\b",
    r"\b[Pp]ilots?\b",
]
PATTERN = re.compile("|".join(f"(?:{p})" for p in FORBIDDEN))


def _texts() -> list[Path]:
    files = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "models" / "README.md", ROOT / "pyproject.toml"]
    files += sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs" / "results").rglob("README.md"))
    files += sorted((ROOT / "swarm_env").rglob("*.py")) + sorted((ROOT / "swarm_env").rglob("*.pyi"))
    files += sorted((ROOT / "scripts").glob("*.py")) + sorted((ROOT / "scripts").glob("*.sh"))
    files += sorted((ROOT / "baselines").glob("*.py")) + sorted((ROOT / "baselines").glob("*.sh"))
    files += [*sorted((ROOT / "rust").rglob("*.rs")), ROOT / ".ci" / "run"]
    return [f for f in files if f.is_file()]


def test_the_patterns_catch_history():
    for text in (
        "as in issue 8",
        "the third-round defaults",
        "this round",
        "in round 2",
        "last session",
        "see the closing note",
        "today's expert",
        "stop 28",
        "December 18",
        "2026-12-15",
        "a pilot",
    ):
        assert PATTERN.search(text), text
    for text in ("round-trips", "rounded to 3 digits", "DAgger round i = 0", "the episode stops", "a rotor"):
        assert not PATTERN.search(text), text


def test_no_history_in_docs_docstrings_and_result_notes():
    hits = []
    for path in _texts():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            m = PATTERN.search(line)
            if m:
                hits.append(f"{path.relative_to(ROOT)}:{n}: {m[0]!r} in {line.strip()[:100]}")
    assert not hits, "history words (they belong in CHANGELOG.md):\n" + "\n".join(hits)


def test_no_history_in_result_and_figure_names():
    names = [p for d in ("docs/results", "models") for p in (ROOT / d).rglob("*")] + list((ROOT / "docs").glob("*.png"))
    hits = [
        str(p.relative_to(ROOT))
        for p in names
        if PATTERN.search(p.name.replace("_", " "))
        or re.search(r"issue\d|_r\d\b|\d{4}-\d\d-\d\d|round\d|pilot", p.name)
    ]
    assert not hits, hits
