"""``npimitate table``: the results table over a folder of lift runs, beside the paper's."""

from __future__ import annotations

from pathlib import Path

import click


def run_reports(folder: Path) -> dict[str, dict]:
    """Every lift run's ``report.json`` under ``folder`` (or a ``*.json`` record in it, as
    ``docs/runs/`` keeps them), by its path relative to ``folder``: the schemas from
    ``npimitate.lift/5`` on (``npimitate.report.schema``), whose keys the tables read."""
    import json

    from npimitate.report.schema import READABLE_SCHEMAS

    found = {}
    for path in sorted(folder.rglob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("schema") in READABLE_SCHEMAS:
            found[str(path.relative_to(folder))] = record
    return found


def flat_settings(record: dict) -> dict[str, str]:
    """A run's configuration less its seed as ``field -> value`` text, tables flattened
    (``planner.max_trials``) and the servos by their profile's name."""
    import json

    flat = {}
    for field, value in record["config"].items():
        if field == "seed":
            continue
        if field == "servo":
            flat[field] = record["robot"]["servo_profile"]
        elif isinstance(value, dict):
            flat.update({f"{field}.{k}": json.dumps(v) for k, v in value.items()})
        else:
            flat[field] = json.dumps(value)
    return flat


MOST_NAMED = 3
"""A column names at most this many settings; one whose runs differ from the others' in more is
named by number, with every difference listed under the table."""


def columns_of(reports: dict[str, dict]) -> tuple[list[tuple[str, dict[str, dict]]], list[str]]:
    """The runs grouped by their configuration less the seed: one column per group, named by the
    settings in which the groups differ (``servo=rigid``), each run by its seed; and the notes
    that list the settings of a column named by number."""
    groups: dict[tuple, dict[str, dict]] = {}
    for record in reports.values():
        key = tuple(sorted(flat_settings(record).items()))
        runs = groups.setdefault(key, {})
        label = f"seed{record['seed']}"
        runs[label if label not in runs else f"{label}-{len(runs)}"] = record
    settings = [dict(key) for key in groups]
    fields = sorted({f for s in settings for f in s})
    differing = [f for f in fields if len({s.get(f) for s in settings}) > 1]
    columns, notes = [], []
    for number, (key, runs) in enumerate(groups.items(), start=1):
        named = ", ".join(f"{f}={dict(key).get(f)}" for f in differing)
        if len(differing) > MOST_NAMED:
            notes.append(f"configuration {number}: {named}")
            named = f"configuration {number}"
        columns.append((f"{named or 'runs'} ({len(runs)} runs)", runs))
    return columns, notes


def table_text(reports: dict[str, dict]) -> str:
    """The Markdown results table of ``reports`` (``run_reports``), with its notes."""
    from npimitate.report.tables import results_table

    columns, notes = columns_of(reports)
    text = results_table(columns) + "\n" + "".join(f"\n- {note}" for note in notes)
    return text + ("\n" if notes else "")


@click.command("table")
@click.argument("runs", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the table to this Markdown file.")  # fmt: skip
def table(runs: Path, out: Path | None) -> None:
    """The results table of every lift run under RUNS (each run folder's report.json, or the
    records of docs/runs/), one column per configuration, beside the paper's figures: the table
    of README.md and docs/results.md, from the same code (npimitate.report.tables)."""
    from npimitate.errors import BadInput

    reports = run_reports(runs)
    if not reports:
        raise BadInput(f"RUNS: no report.json of a lift run under {runs}")
    text = table_text(reports)
    click.echo(text, nl=False)
    if out is not None:
        from npimitate.io.runfolder import write_text

        write_text(out, text)
