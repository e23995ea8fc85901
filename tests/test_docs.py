"""The README is the overview and the documentation site carries the rest.

The site's pages include the README's intro and quick start between ``<!-- docs:NAME -->``
and ``<!-- /docs:NAME -->`` markers (the build itself, ``scripts/docs.sh``, runs in
scripts/test.sh with warnings as errors); every other README section points to the page that
holds its topic. These tests check that no README section, figure or link is left without its
page or file.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PAGES = {p.name: p.read_text() for p in (ROOT / "docs").glob("*.md")}
LINK = re.compile(r"\]\(([^)\s]+)\)")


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


def _sections() -> dict[str, str]:
    parts = re.split(r"^## (.+)$", README, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_every_marker_block_is_included_by_a_page():
    assert set(_blocks()) == _included()


def test_every_readme_section_is_in_the_docs_or_points_to_its_page():
    blocks = _blocks()
    included = "".join(blocks[name] for name in _included())
    for title, body in _sections().items():
        if f"## {title}\n" in included:
            continue
        pages = [t for t in LINK.findall(body) if re.fullmatch(r"docs/[\w-]+\.md", t) or t == "CONTRIBUTING.md"]
        assert pages, f"README section {title!r} is neither included in the docs nor links to a docs page"


def test_readme_is_an_overview():
    assert len(README.splitlines()) <= 300, "the README is the product's overview: keep it ≤ 300 lines"


def test_every_readme_figure_is_in_the_docs_and_exists():
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert figures, "the README has a figure"
    for fig in figures:
        assert (ROOT / fig).is_file(), fig
        assert fig.startswith("docs/"), fig
        assert any(f"]({fig[len('docs/') :]})" in text for text in PAGES.values()), f"figure {fig} is in no docs page"
    for name, text in PAGES.items():
        for block in re.findall(r"```\{include\} \.\./README\.md\n(.*?)```", text, re.S):
            start = re.search(r":start-after: <!-- docs:([a-z-]+) -->", block)
            assert start is not None
            if "](" in _blocks()[start[1]]:
                assert ":relative-images:" in block, f"{name}: include of {start[1]} needs :relative-images:"


def _markdown_files() -> list[Path]:
    files = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "models" / "README.md"]
    files += sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs" / "results").rglob("README.md"))
    return files


def test_every_relative_link_points_to_a_file():
    """Links to repository files (results, pages, models) resolve from the file that has them."""
    broken = []
    for path in _markdown_files():
        text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # code blocks are not links
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target) or target.startswith(("#", "api/")) or "{" in target:
                continue
            target = target.split("#", 1)[0]
            if target and not (path.parent / target).exists():
                broken.append(f"{path.relative_to(ROOT)}: {target}")
    assert not broken, "broken links:\n" + "\n".join(broken)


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
