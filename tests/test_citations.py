"""Every citation in the project leads to something a reader has.

A docstring, comment, test, notebook or page cites the seed paper's
equation number or a page of the repository's ``docs/`` with a section
title or an equation label, e.g. ``docs/theory/seed-model.md, "The sign
trap"`` or ``docs/theory/seed-model.md, eq. (eq-nutation-frequency)``.  This
test reads the tracked text files (``git ls-files``: a build folder or an
ignored file is not the project's) and fails, naming file and line,

* on any mention of a design note that is not in the repository (the names
  are built below, so this file does not contain them);
* on a cited page of ``docs/`` that does not exist, a quoted section title
  that is not a heading of the page it follows, or an equation label that no
  page of ``docs/`` defines.

The planted citations of the last test are built from pieces, so that this
file cites nothing that is not there either.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: What is scanned: these tracked paths, and files with these endings.
SCANNED = ("src", "controllers", "estimators", "tests", "benchmarks", "notebooks", "docs", "README.md")
SUFFIXES = (".py", ".md", ".rst", ".ipynb", ".toml", ".txt", ".bib")

#: Notes that were never part of the repository nor of the wheel.
NOT_IN_THE_REPOSITORY = tuple(name + ".md" for name in ("MODEL", "BURN", "COAST")) + ("shared" + "/design",)

#: A page of ``docs/``, then a comma or an opening parenthesis, then a quoted
#: title; the title may run over a line break (see :func:`_joined`).
_TITLE = re.compile(r"(docs/[\w/.-]+?\.md)(?:,\s*|\s*\()\"([^\"]+)\"")
#: A page of ``docs/``, a comma, then an equation label as ``eq. (label)``.
_PAGE_LABEL = re.compile(r"(docs/[\w/.-]+?\.md),\s*eq\.\s*\((eq-[\w-]+)\)")
#: Any equation label cited as ``eq. (label)``.
_LABEL = re.compile(r"eq\.\s*\((eq-[\w-]+)\)")
#: A cited page.
_PAGE = re.compile(r"\bdocs/[\w/.-]+?\.md\b")
#: A MyST label after a displayed equation: ``$$ (label)``.
_DEFINED_LABEL = re.compile(r"^\$\$\s*\((eq-[\w-]+)\)\s*$", re.M)
#: A markdown heading.
_HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*$", re.M)


#: Folders of a tree that is not a git checkout that hold no source of the project.
_NOT_SOURCE = ("_build", "generated", "__pycache__", ".ipynb_checkpoints", "results")


def tracked_files() -> list[Path]:
    """The tracked text files under :data:`SCANNED`, as absolute paths.

    Outside a git checkout (an unpacked source tree) every file under
    :data:`SCANNED` is read instead, build output left out."""
    try:
        run = subprocess.run(
            ["git", "ls-files", "-z", "--", *SCANNED], cwd=ROOT, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        found = []
        for name in SCANNED:
            where = ROOT / name
            paths = [where] if where.is_file() else sorted(where.rglob("*"))
            found += [
                path
                for path in paths
                if path.is_file()
                and path.name.endswith(SUFFIXES)
                and not set(path.relative_to(ROOT).parts) & set(_NOT_SOURCE)
            ]
        return found
    names = [name for name in run.stdout.split("\0") if name.endswith(SUFFIXES)]
    return [ROOT / name for name in names if (ROOT / name).is_file()]


def forbidden(text: str) -> list[tuple[int, str]]:
    """``(line number, name)`` of every mention of a note not in the repository."""
    hits = []
    for number, line in enumerate(text.splitlines(), start=1):
        hits += [(number, name) for name in NOT_IN_THE_REPOSITORY if name in line]
    return hits


def _joined(path: Path) -> str:
    """The file's prose on one line: a notebook's cell sources, or the text
    with each line break, its indentation and a leading ``#`` or ``#:``
    replaced by one space, so that a citation wrapped over lines reads whole."""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".ipynb":
        text = "\n".join("".join(cell["source"]) for cell in json.loads(text)["cells"])
    return re.sub(r"\s*\n\s*(?:#:?\s)?\s*", " ", text)


def _headings(page: Path) -> set[str]:
    return {re.sub(r"\s+", " ", h) for h in _HEADING.findall(page.read_text(encoding="utf-8"))}


def _labels(page: Path) -> set[str]:
    return set(_DEFINED_LABEL.findall(page.read_text(encoding="utf-8")))


def broken_citations(path: Path) -> list[str]:
    """What the file cites under ``docs/`` that does not exist there."""
    text = _joined(path)
    all_labels = set().union(*(_labels(page) for page in (ROOT / "docs").rglob("*.md")))
    problems = []
    for page in sorted(set(_PAGE.findall(text))):
        if not (ROOT / page).is_file():
            problems.append(f"no page {page}")
    for page, title in _TITLE.findall(text):
        if (ROOT / page).is_file() and re.sub(r"\s+", " ", title) not in _headings(ROOT / page):
            problems.append(f'{page} has no section "{title}"')
    for page, label in _PAGE_LABEL.findall(text):
        if (ROOT / page).is_file() and label not in _labels(ROOT / page):
            problems.append(f"{page} has no equation ({label})")
    for label in sorted(set(_LABEL.findall(text)) - all_labels):
        problems.append(f"no page of docs/ labels the equation ({label})")
    return problems


def test_no_file_cites_a_note_outside_the_repository() -> None:
    files = tracked_files()
    assert any(path.name == "analytic.py" for path in files), "the walk found no sources"
    hits = []
    for path in files:
        for number, name in forbidden(path.read_text(encoding="utf-8")):
            hits.append(f"{path.relative_to(ROOT)}:{number}: {name}")
    assert not hits, "cites notes that are not in the repository:\n" + "\n".join(hits)


def test_cited_pages_sections_and_equation_labels_exist() -> None:
    problems = []
    for path in tracked_files():
        problems += [f"{path.relative_to(ROOT)}: {problem}" for problem in broken_citations(path)]
    assert not problems, "\n".join(problems)


def test_the_checks_catch_what_they_are_for(tmp_path: Path) -> None:
    # The scanners themselves, on planted text: each must fire.
    name = NOT_IN_THE_REPOSITORY[0]
    assert forbidden(f"fine\nsee {name}, section 2\n") == [(2, name)]
    seed, missing, eq = "docs/" + "theory/seed-model.md", "docs/" + "theory/no-such-page.md", "eq. ("
    planted = tmp_path / "planted.py"
    planted.write_text(
        f'"""From {seed}, "The sign\n    trap", and {seed}, "No such\n'
        f'    section"; {seed}, {eq}eq-nutation-frequency) and {eq}eq-no-such-label);\n'
        f'    {missing}."""\n',
        encoding="utf-8",
    )
    assert broken_citations(planted) == [
        f"no page {missing}",
        f'{seed} has no section "No such section"',
        "no page of docs/ labels the equation (eq-no-such-label)",
    ]


def test_outside_a_git_checkout_every_source_file_is_read(monkeypatch) -> None:
    """Without git the walk reads the folders themselves: the same source files, no build output."""
    tracked = set(tracked_files())

    def no_git(*args, **kwargs):
        raise OSError("git: not found")

    monkeypatch.setattr(subprocess, "run", no_git)
    walked = set(tracked_files())
    assert Path(__file__).resolve() in walked
    assert tracked <= walked
    assert not any("_build" in path.parts for path in walked)
