"""The docs stand alone in the repository: every link resolves to a file of it (and a
heading, for a #fragment), none leads outside, and the command tables name every command."""

import io
import re
import subprocess
import tokenize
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


# --- citations: every bracketed key names a document of docs/devices.md's bibliography

DEVICES_PAGE = ROOT / "docs" / "devices.md"
#: A document key: an upper-case word of two or more letters and digits, with an optional
#: suffix after a hyphen (SICK, I2C, PXY-fw). A citation opens with "[" and a key followed
#: by a space, ";", "," or "]" (so ``x[N]``, ``[K]`` and ``[A, B]`` of Python are not one);
#: its other parts, after ";", may name more keys.
KEY = r"[A-Z][A-Z0-9]+(?:-[A-Za-z0-9]+)?"
CITATION = re.compile(rf"\[({KEY})(?=[\s;,\]])([^\[\]]*)")
PART_KEY = re.compile(rf"({KEY})(?=$|[\s,])")
#: Upper-case words in brackets that are not documents: a unit, a frame's optional field.
NOT_CITATIONS = {"RPM", "STATUS"}
#: This page cited by section, "docs/devices.md §N", maybe with a subsection's title.
PAGE_CITATION = re.compile(r'docs/devices\.md\s+§(\d+(?:\.\d+)*)(?:,?\s+"([^"]+)")?')
#: The name of the team's device reference, which is not in the repository (the code cites
#: docs/devices.md instead; the pattern is escaped so that this file does not match it).
OUTSIDE_REFERENCE = re.compile(r"DEVICES\.md|shared\/spec")


def _bibliography() -> set[str]:
    text = DEVICES_PAGE.read_text(encoding="utf-8")
    section = text[text.index("\n## The makers' documents\n"):]
    return {m.group(1) for m in re.finditer(r"^\| (\S+) \| ", section, re.MULTILINE)} \
        - {"key", "---"}


def _sections() -> dict[str, set[str]]:
    """docs/devices.md's numbered sections (``## 2 …``) and the ``###`` titles in each."""
    sections, current = {}, None
    for line in DEVICES_PAGE.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            number = re.match(r"## (\d+) ", line)
            current = number.group(1) if number else None
            if current:
                sections[current] = set()
        elif line.startswith("### ") and current:
            sections[current].add(line[4:].strip())
    return sections


def _python_texts(path: Path):
    """(first line, text) of each comment block and string of a Python file: the only places
    a citation can be. Consecutive comment lines make one block (a citation may go on over
    the next line), without their ``#`` / ``#:``."""
    source = path.read_text(encoding="utf-8")
    block, start, last = [], 0, -2
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            if token.start[0] != last + 1 and block:
                yield start, "\n".join(block)
                block = []
            if not block:
                start = token.start[0]
            block.append(token.string.lstrip("#:"))
            last = token.start[0]
        elif token.type == tokenize.STRING:
            yield token.start[0], token.string
    if block:
        yield start, "\n".join(block)


def _markdown_text(path: Path) -> str:
    """A Markdown page without its code, line for line: inline code spans and indented code
    blocks hold bytes and Python, not citations, and a link's text is not one either."""
    lines, code = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        code = line.startswith("    ") and (code or not lines or not lines[-1].strip()) \
            and not re.match(r"\s*([-*|]|\d+\.) ", line)
        lines.append("" if code else line)
    text = re.sub(r"`[^`\n]*`", "``", "\n".join(lines))
    return re.sub(r"\[[^\]\n]*\]\(", "(", text)


def _unresolved(where: str, first_line: int, text: str, keys: set[str],
                sections: dict[str, set[str]]) -> list[str]:
    """What in ``text`` (from line ``first_line`` of ``where``) does not resolve, each as
    ``where:line: why``."""
    def at(offset: int) -> str:
        line = first_line + text.count("\n", 0, offset)
        return f"{where}:{line}"

    problems = [f"{at(m.start())}: {m.group(0)!r} is not in the repository: cite "
                f"docs/devices.md §N" for m in OUTSIDE_REFERENCE.finditer(text)]
    problems += [f"{at(m.start())}: a section without its document: "
                 f"{' '.join(text[m.start():m.start() + 30].split())!r}"
                 for m in re.finditer(r"\[(?=§)", text)]
    for m in CITATION.finditer(text):
        if m.group(1) in NOT_CITATIONS:
            continue
        cited = [m.group(1)]
        for part in m.group(2).split(";")[1:]:
            more = PART_KEY.match(part.strip())
            if more:
                cited.append(more.group(1))
        problems += [f"{at(m.start())}: {key} is not in docs/devices.md's bibliography: "
                     f"{' '.join(m.group(0).split())}]" for key in cited if key not in keys]
    for m in PAGE_CITATION.finditer(text):
        number, title = m.group(1), m.group(2) and " ".join(m.group(2).split())
        if number not in sections:
            problems.append(f"{at(m.start())}: docs/devices.md has no §{number} (its "
                            f"sections: {', '.join(sorted(sections, key=int))})")
        elif title and title not in sections[number]:
            problems.append(f"{at(m.start())}: docs/devices.md §{number} has no "
                            f"subsection {title!r}")
    return problems


def _place(problem: str) -> tuple[str, int]:
    where, line, _ = problem.split(":", 2)
    return where, int(line)


def _tracked(pattern: str) -> list[Path]:
    listed = subprocess.run(["git", "ls-files", pattern], cwd=ROOT, capture_output=True,
                            text=True)
    if listed.returncode == 0 and listed.stdout.strip():
        return [ROOT / name for name in listed.stdout.split() if (ROOT / name).exists()]
    return [p for p in ROOT.rglob(pattern)                  # not a git checkout
            if not any(part.startswith((".", "build", "dist")) for part in
                       p.relative_to(ROOT).parts)]


def test_the_bibliography_defines_the_keys_and_the_sections_exist():
    keys, sections = _bibliography(), _sections()
    assert {"SICK", "MAE", "RQ", "HMR", "I2C", "SRF", "PXY"} <= keys
    assert sorted(sections, key=int) == [str(n) for n in range(1, 7)]


def test_every_citation_in_the_code_resolves():
    """Every bracketed citation in a comment or string of a tracked Python file names a key
    of docs/devices.md's bibliography, every ``docs/devices.md §N`` a section of that page
    (and the subsection it names); nothing cites the device reference outside the
    repository."""
    keys, sections = _bibliography(), _sections()
    problems = []
    for path in _tracked("*.py"):
        where = str(path.relative_to(ROOT))
        for first_line, text in _python_texts(path):
            problems += _unresolved(where, first_line, text, keys, sections)
    assert not problems, "unresolved citations:\n" + "\n".join(sorted(problems, key=_place))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_citation_in_the_docs_resolves(page):
    """The same for the pages' prose (their code left out)."""
    problems = _unresolved(str(page.relative_to(ROOT)), 1, _markdown_text(page),
                           _bibliography(), _sections())
    assert not problems, "unresolved citations:\n" + "\n".join(problems)


def test_the_command_line_is_parsed_without_the_studies_and_the_diagram():
    # (mssr --help, and every command before its own work: a montecarlo command starts its
    # workers' fork server first, while it parses nothing heavier than the scenario)
    import subprocess
    import sys

    code = ("import sys; from mssr_drake.cli import make_parser; make_parser(); "
            "print(sorted(m for m in ('mssr_drake.experiments.studies', 'mssr_drake.diagram', "
            "'matplotlib', 'mssr_drake.experiments.navigation') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
