"""The hand-written stubs cover the native module."""

import ast
from pathlib import Path

from swarm_env import _core


def test_stub_names_match_the_native_module():
    tree = ast.parse((Path(__file__).resolve().parents[1] / "swarm_env" / "_core.pyi").read_text())
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert public == stubbed
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        methods = {m.name for m in cls.body if isinstance(m, ast.FunctionDef)} - {"__init__"}
        native = {m for m in dir(getattr(_core, cls.name)) if not m.startswith("__") or m in methods}
        assert methods <= native | {"__getnewargs__", "__getstate__", "__setstate__"}, (cls.name, methods - native)
