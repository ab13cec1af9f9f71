"""The results tables of README.md and docs/results.md are what ``docs/make_tables.py`` writes
from the committed records, and the README keeps its two commands on its first screen."""

from __future__ import annotations

import importlib.util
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
    assert 'pip install -e ".[dev]" && npimitate lift' in head and "\npytest\n" in head
    assert len(lines) <= 160
