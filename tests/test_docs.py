"""Every README topic is in the documentation site, with its figure.

The site's pages include the README's sections between ``<!-- docs:NAME -->`` and
``<!-- /docs:NAME -->`` markers (the build itself, ``scripts/docs.sh``, runs in
scripts/test.sh with warnings as errors); these tests check that no README section or figure
is left out and that every marker block is included by a page.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PAGES = {p.name: p.read_text() for p in (ROOT / "docs").glob("*.md")}
# README sections that the site shows from their source instead of including them.
SHOWN_ELSEWHERE = {
    # The env page is the env classes' docstrings, of which the README's "Spaces" is a summary.
    "Spaces": ("environment.md", "<!-- swarm:docstring swarm_env.parallel.SwarmParallelEnv -->"),
}


def _blocks() -> dict[str, str]:
    starts = re.findall(r"^<!-- docs:([a-z-]+) -->$", README, re.M)
    ends = re.findall(r"^<!-- /docs:([a-z-]+) -->$", README, re.M)
    assert starts == ends, "README markers must come in start/end pairs, in order"
    return {
        name: README.split(f"<!-- docs:{name} -->\n", 1)[1].split(f"<!-- /docs:{name} -->", 1)[0] for name in starts
    }


def _included() -> set[str]:
    names = set()
    for text in PAGES.values():
        for block in re.findall(r"```\{include\} \.\./README\.md\n(.*?)```", text, re.S):
            start = re.search(r":start-after: <!-- docs:([a-z-]+) -->", block)
            end = re.search(r":end-before: <!-- /docs:([a-z-]+) -->", block)
            assert start and end and start[1] == end[1], block
            names.add(start[1])
    return names


def test_every_marker_block_is_included_by_a_page():
    assert set(_blocks()) == _included()


def test_every_readme_section_is_in_the_docs():
    blocks = _blocks()
    included = "".join(blocks[name] for name in _included())
    for title in re.findall(r"^## (.+)$", README, re.M):
        if title in SHOWN_ELSEWHERE:
            page, marker = SHOWN_ELSEWHERE[title]
            assert marker in PAGES[page], title
        else:
            assert f"## {title}\n" in included, f"README section {title!r} is in no docs page"


def test_every_readme_figure_is_in_the_docs_and_exists():
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert figures, "the README has figures"
    included = "".join(_blocks()[name] for name in _included())
    for fig in figures:
        assert (ROOT / fig).is_file(), fig
        assert f"]({fig})" in included, f"figure {fig} is in no docs page"
    for name, text in PAGES.items():
        for block in re.findall(r"```\{include\} \.\./README\.md\n(.*?)```", text, re.S):
            start = re.search(r":start-after: <!-- docs:([a-z-]+) -->", block)
            assert start is not None
            if "](" in _blocks()[start[1]]:
                assert ":relative-images:" in block, f"{name}: include of {start[1]} needs :relative-images:"


def test_every_config_dataclass_has_a_reference_table():
    import dataclasses
    import inspect

    import swarm_env.config
    import swarm_env.expert
    import swarm_env.shield

    markers = set(re.findall(r"^<!-- swarm:config ([\w.]+) -->$", "".join(PAGES.values()), re.M))
    for module in (swarm_env.config, swarm_env.expert, swarm_env.shield):
        for name, obj in inspect.getmembers(module, inspect.isclass):
            if dataclasses.is_dataclass(obj) and obj.__module__ == module.__name__ and not name.startswith("_"):
                assert f"{module.__name__}.{name}" in markers, f"{module.__name__}.{name} has no table in docs/"
