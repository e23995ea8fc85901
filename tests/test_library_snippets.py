"""The code on docs/libraries.md ("Use it with your library") runs: every Python block is executed
in a fresh namespace, in page order, with its section's libraries required (a missing one fails
under SWARM_ENV_REQUIRE_ALL=1, as in CI; RLlib and Tianshou only in the Ray environment)."""

import atexit
import re
from pathlib import Path

import pytest
from _support import require, require_rllib

PAGE = Path(__file__).resolve().parents[1] / "docs" / "libraries.md"
# The libraries each section's snippets need (the first module is imported to check).
# Those of SECOND_ENV live in scripts/test.sh's second venv (.venv-rllib) only.
SECOND_ENV = {"ray.rllib", "tianshou"}
NEEDS = {
    "Stable-Baselines3": ["stable_baselines3"],
    "TorchRL (native)": ["torchrl"],
    "BenchMARL": ["benchmarl"],
    "skrl": ["skrl", "torch"],
    "Tianshou": ["tianshou", "torch"],
    "A CleanRL-style loop on the batch": [],
    "RLlib": ["ray.rllib"],
}


def _snippets() -> list[tuple[str, str]]:
    text = PAGE.read_text()
    out = []
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        title = section.splitlines()[0].strip()
        for code in re.findall(r"```python\n(.*?)```", section, re.S):
            out.append((title, code))
    return out


def test_every_section_with_code_is_known():
    titles = {t for t, _ in _snippets()}
    assert titles == set(NEEDS), f"add the new section's libraries to NEEDS: {titles ^ set(NEEDS)}"


@pytest.mark.parametrize(("title", "code"), _snippets(), ids=[t for t, _ in _snippets()])
def test_snippet_runs(title, code, monkeypatch):
    for module in NEEDS[title]:
        if module in SECOND_ENV:
            require_rllib(module)
        else:
            require(module)
    # Exit hooks a library registers (skrl's trainer closes the env and logs) run at the end of
    # the snippet, as they would at the end of a script, not after pytest has closed its streams.
    at_exit: list = []
    monkeypatch.setattr(atexit, "register", lambda f, *a, **k: at_exit.append((f, a, k)) or f)
    try:
        exec(compile(code, f"docs/libraries.md [{title}]", "exec"), {"__name__": "__snippet__"})
    finally:
        for f, a, k in reversed(at_exit):
            f(*a, **k)
