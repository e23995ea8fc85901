"""The local hooks (.pre-commit-config.yaml) run exactly the gates CI runs (scripts/test.sh)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _ci_gates() -> list[str]:
    text = (ROOT / "scripts" / "test.sh").read_text()
    block = text.split("gate_start=$SECONDS\n", 1)[1].split('echo "gates passed', 1)[0]
    commands = [line.split(" # ", 1)[0].strip() for line in block.splitlines()]
    return [c.replace('"$PY" -m ', "python -m ") for c in commands if c]


def _hook_entries() -> list[str]:
    text = (ROOT / ".pre-commit-config.yaml").read_text()
    assert re.search(r"^\s+- repo: local$", text, re.M)
    return [m.strip() for m in re.findall(r"^\s+entry: (.+)$", text, re.M)]


def test_pre_commit_hooks_are_the_ci_gates():
    gates = _ci_gates()
    assert len(gates) == 5, gates  # rustfmt, clippy, ruff check, ruff format, mypy
    assert _hook_entries() == gates


def test_every_hook_is_a_local_system_hook_over_the_whole_tree():
    text = (ROOT / ".pre-commit-config.yaml").read_text()
    hooks = text.split("      - id: ")[1:]
    assert len(hooks) == 5
    for hook in hooks:
        assert "language: system" in hook and "pass_filenames: false" in hook, hook
