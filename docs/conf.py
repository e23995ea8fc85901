"""Sphinx configuration of the swarm-env documentation (built by scripts/docs.sh, warnings are errors).

* Pages are Markdown (MyST). Overview topics are the README's own sections, included between
  its ``<!-- docs:NAME -->`` / ``<!-- /docs:NAME -->`` markers, so the README and the site never
  disagree; the environment page is the env classes' docstrings (Farama's layout); config
  tables, CLI help and the env summary are generated from the package (``_ext/swarm_docs.py``).
* The API reference is sphinx-autoapi: it parses the sources and the native module's stubs
  (``swarm_env/_core.pyi``) without importing them, so it shows the stubs' types.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent / "_ext"))

with open(ROOT / "Cargo.toml", "rb") as f:
    release = tomllib.load(f)["workspace"]["package"]["version"]  # the one version (crate = package)
version = release

project = "swarm-env"
author = "the swarm-env developers"
copyright = "swarm-env developers, MIT licence"

extensions = [
    "myst_parser",
    "autoapi.extension",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served from _static: the equations render offline
    # Methods that override Gymnasium's, PettingZoo's or SB3's without a docstring of their
    # own show the base class's, which are Google style (Args:, Returns:).
    "sphinx.ext.napoleon",
    "swarm_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}  # autoapi writes its pages in the first
root_doc = "index"
exclude_patterns = ["_build", "results", "api/**/index.rst.bak"]
templates_path: list[str] = []

# -- MyST ------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "deflist", "colon_fence"]
myst_heading_anchors = 3
# README links to repository files (models/README.md, baselines/…); they are not pages here.
suppress_warnings = ["myst.xref_missing"]

# -- API reference (sphinx-autoapi) ----------------------------------------------------------
autoapi_type = "python"
autoapi_dirs = [str(ROOT / "swarm_env")]
autoapi_root = "api"
autoapi_file_patterns = ["*.pyi", "*.py"]  # a stub wins over a module of the same name
autoapi_options = ["members", "undoc-members", "show-inheritance", "show-module-summary"]
autoapi_member_order = "groupwise"
autoapi_keep_files = False
autoapi_add_toctree_entry = False  # the index's toctree lists api/index itself
autoapi_python_class_content = "both"  # class docstring and __init__'s
autodoc_typehints = "signature"

napoleon_google_docstring = True
napoleon_numpy_docstring = False

# -- HTML -------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"swarm-env {release}"
html_static_path: list[str] = []
html_theme_options = {"navigation_with_keys": True}
