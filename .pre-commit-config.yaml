# The gates of scripts/test.sh, run locally before each commit (CONTRIBUTING.md, "Gates"):
#
#     pip install -e ".[test,dev]"   # ruff, mypy (pinned) and pre-commit, into your venv
#     pre-commit install             # then every `git commit` runs these hooks
#     pre-commit run --all-files     # or run them now, on the whole tree
#
# Local hooks (`language: system`): the tools are the pinned ones of the active venv (ruff,
# mypy via `python -m`) and the Rust toolchain's (rustfmt, clippy), so nothing is downloaded
# and the hooks run exactly the commands CI runs. Each hook checks the whole tree
# (`pass_filenames: false`) as CI does; it runs only when a file of its kind is staged.
# tests/test_gates.py checks that these entries and scripts/test.sh's gates stay the same.
repos:
  - repo: local
    hooks:
      - id: rustfmt
        name: rustfmt (cargo fmt --check)
        entry: cargo fmt --all --check
        language: system
        types: [rust]
        pass_filenames: false
      - id: clippy
        name: clippy (all targets, warnings are errors)
        entry: cargo clippy --workspace --all-targets --locked -- -D warnings
        language: system
        types_or: [rust, toml]
        pass_filenames: false
      - id: ruff-check
        name: ruff check (rules in pyproject.toml)
        entry: python -m ruff check .
        language: system
        types_or: [python, pyi, toml]
        pass_filenames: false
      - id: ruff-format
        name: ruff format --check
        entry: python -m ruff format --check .
        language: system
        types_or: [python, pyi, toml]
        pass_filenames: false
      - id: mypy
        name: mypy --strict (swarm_env, [tool.mypy] in pyproject.toml)
        entry: python -m mypy
        language: system
        types_or: [python, pyi, toml]
        pass_filenames: false
