"""The docs stand alone in the repository: every link resolves to a file of it (and a
heading, for a #fragment), none leads outside, and the command tables name every command."""

import re
from pathlib import Path

import pytest

from mssr_drake.cli import make_parser

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _anchor(heading: str) -> str:
    """The anchor a Markdown renderer (GitHub's rule) gives a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_anchor(line.lstrip("#")) for line in page.read_text().splitlines()
            if line.startswith("#")}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_stay_in_the_repository_and_resolve(page):
    text = page.read_text()
    assert "../shared" not in text and "SPEC.md" not in text and "DESIGN.md" not in text
    for target in LINK.findall(text):
        assert "://" not in target and not target.startswith("mailto:"), \
            f"{page.name}: a link outside the repository: {target}"
        path, _, fragment = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f"{page.name}: {target} does not exist"
        assert ROOT in resolved.parents or resolved == ROOT, \
            f"{page.name}: {target} leaves the repo"
        if fragment and resolved.suffix == ".md":
            assert fragment in _anchors(resolved), f"{page.name}: no heading #{fragment}"


def test_every_command_is_in_the_tables():
    parser = make_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    readme = (ROOT / "README.md").read_text()
    overview = (ROOT / "docs" / "commands" / "README.md").read_text()
    for name in commands:
        assert f"`mssr {name}" in readme, f"README's table lacks mssr {name}"
        assert f"`mssr {name}" in overview, f"docs/commands/README.md lacks mssr {name}"


def test_the_readme_is_a_front_page():
    assert len((ROOT / "README.md").read_text().splitlines()) < 120
    assert (ROOT / "LICENSE").read_text().startswith("BSD 3-Clause License")


def test_the_architecture_names_every_top_level_module():
    # docs/architecture.md's tree and its layer table: every module and package of the
    # package's top level, so that a new one is placed (and the page stays the map)
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    package = ROOT / "mssr_drake"
    names = sorted({p.stem for p in package.glob("*.py") if p.stem != "__init__"}
                   | {p.name for p in package.iterdir()
                      if p.is_dir() and (p / "__init__.py").exists()})
    tree = text[text.index("\n    mssr_drake/"):text.index("\n    models/")]
    missing = [n for n in names if not re.search(rf"\b{re.escape(n)}(\.py|/)", tree)]
    assert not missing, f"docs/architecture.md's tree leaves out {missing}"
    table = text[text.index("    0  foundation"):]
    table = table[:table.index("\n\n")]
    unplaced = [n for n in names if not re.search(rf"\b{re.escape(n)}\b", table)]
    assert not unplaced, f"docs/architecture.md's layer table leaves out {unplaced}"
