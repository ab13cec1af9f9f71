"""``npimitate bench``: run the benchmarks in ``benchmarks/`` and collect their JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import click

from npimitate.runfolder import prepare_run_folder, write_json

BENCHMARKS = ("sim", "gp_policy", "planning", "predictive_check")


def benchmarks_folder() -> Path:
    """The source checkout's ``benchmarks/`` folder (benchmarks are not installed)."""
    folder = Path(__file__).resolve().parents[2] / "benchmarks"
    if not folder.is_dir():
        raise FileNotFoundError(
            "benchmarks/ not found: `npimitate bench` runs from a source checkout "
            "(pip install -e .)"
        )
    return folder


@click.command("bench")
@click.option(
    "--only",
    type=click.Choice(BENCHMARKS),
    multiple=True,
    help="Run only these benchmarks (repeatable); default: all of them.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/bench"),
    show_default=True,
    help="Folder for one JSON file per benchmark and a combined bench.json.",
)
@click.option("--force", is_flag=True, help="Write into an existing non-empty --out folder.")
def bench(only: tuple[str, ...], out: Path, force: bool) -> None:
    """Measure simulator speed, GP-policy fit/query speed, planning cost and the calibration of
    the planner's predictions on this machine.

    Each benchmark is a script in benchmarks/ that can also be run alone, e.g.
    `python benchmarks/sim.py --out sim.json`. Results are JSON files other tools read.
    """
    folder = benchmarks_folder()
    run = prepare_run_folder(out, force=force)
    combined = {}
    for name in only or BENCHMARKS:
        script = folder / f"{name}.py"
        if not script.is_file():
            raise FileNotFoundError(f"benchmark script {script.name} is missing from benchmarks/")
        target = run / f"{name}.json"
        click.echo(f"running benchmarks/{script.name} ...", err=True)
        subprocess.run([sys.executable, str(script), "--out", str(target)], check=True)
        combined[name] = json.loads(target.read_text())
    write_json(run / "bench.json", combined)
    click.echo(json.dumps(combined, indent=2))
