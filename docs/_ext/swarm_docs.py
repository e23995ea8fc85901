"""Generated parts of the swarm-env documentation, so that no page copies what the code says.

A page (Markdown) holds a marker comment on a line of its own; at ``source-read`` it is
replaced by Markdown generated from the package:

``<!-- swarm:docstring swarm_env.parallel.SwarmParallelEnv [demote] -->``
    The class docstring (read from the source with ``ast``, no import), its reST roles
    (``:class:`x```) turned into MyST roles; ``demote`` moves its headings one level down.
``<!-- swarm:config swarm_env.expert.ExpertConfig -->``
    A table of the dataclass's fields: name, type, default (from the class itself) and the
    field's docstring (from the source).
``<!-- swarm:cli demo -->``
    ``swarm-env demo --help`` as printed by the installed command line.
``<!-- swarm:env-summary -->``
    Farama's summary table (ids, spaces, import) computed from real env instances.

A marker that names something missing fails the build (an ``ExtensionError``).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import itertools
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

from sphinx.application import Sphinx
from sphinx.errors import ExtensionError

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- swarm:(?P<kind>[a-z-]+)(?P<args>(?: [^ \n]+)*) -->$", re.M)
ROLE = re.compile(r":(?P<role>class|func|meth|data|attr|mod):`(?P<target>[^`]+)`")


def _myst_roles(text: str) -> str:
    """reST roles (``:class:`x```) as MyST roles (``{py:class}`x```)."""
    return ROLE.sub(r"{py:\g<role>}`\g<target>`", text)


def _class_node(dotted: str) -> ast.ClassDef:
    module, _, name = dotted.rpartition(".")
    path = ROOT / (module.replace(".", "/") + ".py")
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return node
    raise ExtensionError(f"swarm_docs: no class {name} in {path}")


def docstring_markdown(dotted: str, demote: bool = False) -> str:
    doc = ast.get_docstring(_class_node(dotted))
    if not doc:
        raise ExtensionError(f"swarm_docs: {dotted} has no docstring")
    doc = _myst_roles(doc)
    if demote:
        doc = re.sub(r"^(#+) ", r"\1# ", doc, flags=re.M)
    return doc


def _field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (a string literal right after the field) from the source."""
    node = _class_node(f"{cls.__module__}.{cls.__name__}")
    docs: dict[str, str] = {}
    body = node.body
    for stmt, nxt in itertools.pairwise(body):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[stmt.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


def _short(value: Any) -> str:
    """``repr`` with dataclass instances showing only their non-default fields."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        parts = []
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                parts.append(_short(v))
            elif f.default is not dataclasses.MISSING and v != f.default:
                parts.append(f"{f.name}={_short(v)}")
        return f"{type(value).__name__}({', '.join(parts)})"
    if isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
        return "(" + ", ".join(_short(v) for v in value) + ")"
    return repr(value)


def _default(f: dataclasses.Field[Any]) -> str:
    if f.default is not dataclasses.MISSING:
        return f"`{_short(f.default)}`"
    if f.default_factory is not dataclasses.MISSING:
        return f"`{_short(f.default_factory())}`"
    return "required"


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def config_markdown(dotted: str) -> str:
    module, _, name = dotted.rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    if not dataclasses.is_dataclass(cls):
        raise ExtensionError(f"swarm_docs: {dotted} is not a dataclass")
    docs = _field_docs(cls)
    rows = ["| field | type | default | meaning |", "|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        doc = docs.get(f.name, "")
        if not doc and f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory):
            sub = f.default_factory
            doc = f"see {{py:class}}`~{sub.__module__}.{sub.__name__}`"
        doc = _myst_roles(doc)
        rows.append(f"| `{f.name}` | `{_cell(str(f.type))}` | {_cell(_default(f))} | {_cell(doc)} |")
    return "\n".join(rows)


def cli_markdown(args: list[str]) -> str:
    env = {**os.environ, "COLUMNS": "100", "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "swarm_env.cli", *args, "--help"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    if out.returncode != 0:
        raise ExtensionError(f"swarm_docs: {' '.join(cmd)} failed: {out.stderr}")
    usage = out.stdout.replace("usage: cli.py", "usage: swarm-env").replace("usage: __main__.py", "usage: swarm-env")
    return f"```text\n$ {' '.join(['swarm-env', *args, '--help'])}\n{usage.rstrip()}\n```"


def env_summary_markdown() -> str:
    import gymnasium as gym
    import pettingzoo

    import swarm_env

    par = swarm_env.parallel_env("paper")
    genv = gym.make("swarm_env/Swarm-v0")
    a0 = par.possible_agents[0]
    rows = [
        ("Import", '`swarm_env.parallel_env(scenario=...)` (PettingZoo), `gym.make("swarm_env/Swarm-v0")`'),
        ("PettingZoo ids", '`pettingzoo.make("parallel" \\| "aec", "swarm_env/Swarm-v0")`, `swarm_env/SwarmRandom-v0`'),
        ("Gymnasium ids", ", ".join(f"`{i}`" for i in sorted(gym.registry) if i.startswith("swarm_env/"))),
        ("Module", f'`swarm_env.swarm_v0` (`metadata["name"] == {par.metadata["name"]!r}`)'),
        ("Agents", f"`{a0}` … `{par.possible_agents[-1]}` ({len(par.possible_agents)} in the paper scenario)"),
        ("Action space (per agent)", f"`{par.action_space(a0)}`"),
        ("Observation space (per agent)", f"`{par.observation_space(a0)}`"),
        ("State space", f"`{par.state_space}`"),
        ("Gymnasium action / observation", f"`{genv.action_space}` / `{genv.observation_space}`"),
        ("Render modes, fps", f"{par.metadata['render_modes']}, {par.metadata['render_fps']:g} (1 / Ts)"),
        ("Parallel API / AEC", f"yes / via `parallel_to_aec` (PettingZoo {pettingzoo.__version__})"),
    ]
    genv.close()
    lines = ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def _expand(docname: str, text: str) -> str:
    def replace(m: re.Match[str]) -> str:
        kind, args = m["kind"], m["args"].split()
        if kind == "docstring":
            return docstring_markdown(args[0], demote="demote" in args[1:])
        if kind == "config":
            return config_markdown(args[0])
        if kind == "cli":
            return cli_markdown(args)
        if kind == "env-summary":
            return env_summary_markdown()
        raise ExtensionError(f"swarm_docs: unknown marker swarm:{kind} in {docname}")

    return MARKER.sub(replace, text)


def _source_read(app: Sphinx, docname: str, source: list[str]) -> None:
    if "<!-- swarm:" in source[0]:
        source[0] = _expand(docname, source[0])


def _api_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The env classes' docstrings are Markdown in Farama's layout (``## Description`` …),
    rendered on the environment page; in the API reference (reST) they would be mangled, so
    there they are their first paragraph and a link to that page."""
    if not any(line.startswith("## ") for line in lines):
        return
    first: list[str] = []
    for line in lines:
        if not line.strip():
            if first:
                break
            continue
        first.append(line)
    lines[:] = [
        *first,
        "",
        "Spaces, rewards, starting state, episode end, arguments and version history:",
        ":doc:`/environment`.",
        "",
    ]


def _api_skip(app: Sphinx, what: str, name: str, obj: Any, skip: bool, options: Any) -> bool | None:
    """The native module is private by name (``_core``) but public by use (``env.core`` is a
    ``_core.CoreEnv``): document it, from its stubs."""
    if name == "swarm_env._core":
        return False
    return None


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("autoapi-skip-member", _api_skip)
    app.connect("source-read", _source_read)
    app.connect("autodoc-process-docstring", _api_docstring)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
