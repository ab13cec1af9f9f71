"""The results tables of README.md and docs/results.md are what ``docs/make_tables.py`` writes
from the committed records, the README keeps its two commands on its first screen, and every
section of docs/ that the code or the docs cite exists."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def make_tables():
    spec = importlib.util.spec_from_file_location("make_tables", REPO / "docs" / "make_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_tables_are_written_from_the_records():
    module = make_tables()
    for path in module.DOCUMENTS:
        text = path.read_text()
        assert "<!-- table:default -->" in text, path.name
        assert module.render(text) == text, f"{path.name}: run python docs/make_tables.py"


def test_the_readme_gives_the_two_commands_first_and_stays_short():
    lines = (REPO / "README.md").read_text().splitlines()
    head = "\n".join(lines[:20])
    assert "pip install -e . && npimitate lift" in head
    assert 'pip install -e ".[dev]" && pytest' in head
    assert len(lines) <= 160


# docs/NAME.md, "Section" (or docs/NAME.md "Section"), quotes possibly escaped in Python strings
CITATION = re.compile(r'(docs/[a-z_]+\.md)\)?,?\s*(?:\\?["\u201c])([^"\u201d\\]{3,90})\\?["\u201d]')


def cited_sections():
    """``(file, doc, section)`` for every citation of a section of docs/ in the package, the
    tests, the notebooks, the benchmarks, the studies and the docs."""
    folders = ("npimitate", "models", "inference", "sim", "tests", "notebooks", "benchmarks",
               "studies", "docs")  # fmt: skip
    files = [REPO / "README.md"] + [
        p for folder in folders for p in (REPO / folder).rglob("*")
        if p.suffix in (".py", ".md", ".ipynb") and p.name != "test_docs.py"
    ]  # fmt: skip
    found = []
    for path in files:
        text = path.read_text(errors="ignore")
        # a citation may run over lines of a comment or a docstring, or a notebook's "\n"
        text = re.sub(r"\s*(?:\\n)?\s*\n\s*(?:#\s*)?", " ", text).replace("\\n", " ")
        for match in CITATION.finditer(text):
            found.append((path.relative_to(REPO), match.group(1), " ".join(match.group(2).split())))
    return found


def headings(doc: str) -> set[str]:
    lines = (REPO / doc).read_text().splitlines()
    return {line.lstrip("#").strip() for line in lines if line.startswith("#")}


def test_every_cited_section_of_the_docs_exists():
    citations = cited_sections()
    assert len(citations) >= 3  # the scan finds the citations there are
    missing = [f"{path}: {doc}, {section!r}" for path, doc, section in citations
               if not (REPO / doc).is_file() or section not in headings(doc)]  # fmt: skip
    assert not missing, "cited sections that do not exist: " + "; ".join(missing)


def test_the_notebooks_readme_describes_every_notebook_and_no_other():
    folder = Path(__file__).resolve().parents[1] / "notebooks"
    named = set(re.findall(r"\*\*`([\w-]+\.ipynb)`\*\*", (folder / "README.md").read_text()))
    assert named == {path.name for path in folder.glob("*.ipynb")}
