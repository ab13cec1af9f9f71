"""Many lift runs as Dask tasks (``npimitate sweep``): a grid of seeds and settings, one run folder
each, resumable, each failure kept with its traceback while the others go on.

A ``SweepRun`` is one lift: its name (``seed3`` or ``seed3-servo=rigid``) and its configuration
as TOML text (``npimitate.io.config_file``, which reads back to the same configuration), so that
a task needs nothing but the text to run on any worker. ``run_sweep`` submits every run whose
folder under ``out`` is not complete yet to a ``distributed.Client`` (a ``LocalCluster`` the
command starts, or the scheduler it is given) and writes ``out/failed/NAME.txt`` (the traceback)
for each run that raised, ``out/sweep.json`` (each run's status) and ``out/table.md`` (the
results table over every complete run, ``npimitate table``).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.progress import ProgressCallback, silent


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """One lift of a sweep: its folder's ``name`` and its configuration as TOML ``config``."""

    name: str
    config: str


def parse_setting(text: str) -> tuple[str, list[str]]:
    """``FIELD=V1,V2`` of ``--set``: the field (``planner.NAME`` for a planner setting) and its
    values, as TOML values (a bare word is a string)."""
    field, sep, values = text.partition("=")
    field = field.strip()
    if not sep or not field or not values.strip():
        raise ValueError(f"--set {text!r}: expected FIELD=VALUE[,VALUE...]")
    return field, [v.strip() for v in values.split(",") if v.strip()]


def _toml_value(value: str) -> str:
    import tomllib

    try:
        tomllib.loads(f"x = {value}")
        return value
    except tomllib.TOMLDecodeError:
        return json.dumps(value)  # a bare word: a string


def config_with(base: LiftExperimentConfig, field: str, value: str) -> LiftExperimentConfig:
    """``base`` with ``field`` (``planner.NAME``, ``servo`` by profile name, or any field of
    ``LiftExperimentConfig``) set to ``value``, checked as a ``--config`` file's would be."""
    from npimitate.io.config_file import config_from_toml
    from npimitate.sim.robot import SERVO_PROFILES

    source = f"--set {field}={value}"
    if field == "servo":
        if value not in SERVO_PROFILES:
            raise ValueError(f"{source}: expected one of {sorted(SERVO_PROFILES)}")
        return dataclasses.replace(base, servo=SERVO_PROFILES[value])
    table, _, name = field.rpartition(".")
    line = f"{name} = {_toml_value(value)}"
    return config_from_toml(f"[{table}]\n{line}\n" if table else line + "\n", base, source)


def sweep_runs(base: LiftExperimentConfig, seeds: Sequence[int],
               settings: Sequence[tuple[str, list[str]]]) -> list[SweepRun]:  # fmt: skip
    """Every run of the grid: each seed with each combination of the settings' values."""
    from npimitate.io.config_file import config_to_toml

    runs = []
    fields = [field for field, _ in settings]
    for seed in seeds:
        for values in itertools.product(*(values for _, values in settings)):
            config = dataclasses.replace(base, seed=int(seed))
            for field, value in zip(fields, values, strict=True):
                config = config_with(config, field, value)
            name = "-".join([f"seed{seed}", *(f"{f}={v}" for f, v in zip(fields, values,
                                                                           strict=True))])
            runs.append(SweepRun(name.replace("/", "_"), config_to_toml(config)))
    return runs


def run_one(config: str, folder: str) -> dict:
    """A Dask task: the lift of the TOML ``config`` into ``folder`` (replacing a folder that a
    run cut short left there); returns what ``report.json`` says of its figures."""
    import npimitate
    from npimitate.experiment.run_writer import run_lift_experiment
    from npimitate.io.config_file import config_from_toml

    npimitate.configure()
    report = run_lift_experiment(config_from_toml(config), folder, force=True,
                                 log=lambda message: None)  # fmt: skip
    return {"seconds_total": report["seconds_total"],
            "policy_stable_range_kg": report["policy"]["stable_range_kg"]}  # fmt: skip


def is_complete(folder: Path) -> bool:
    """Whether ``folder`` is a run folder written to the end (``runfolder.require_complete``)."""
    from npimitate.io.runfolder import require_complete

    try:
        require_complete(folder)
    except (OSError, ValueError):
        return False
    return True


def run_sweep(runs: Sequence[SweepRun], out: Path, client, *, task: Callable = run_one,
              progress: ProgressCallback = silent, log=print) -> dict[str, str]:  # fmt: skip
    """Run every ``runs`` entry whose folder ``out/NAME`` is not complete on ``client``; returns
    name -> ``"complete"`` (run before), ``"done"`` or ``"failed"``, also in ``out/sweep.json``."""
    from distributed import as_completed

    from npimitate.io.runfolder import write_json, write_text

    out.mkdir(parents=True, exist_ok=True)
    status = {run.name: "complete" for run in runs if is_complete(out / run.name)}
    todo = [run for run in runs if run.name not in status]
    log(f"sweep: {len(runs)} runs, {len(status)} complete already, {len(todo)} to run")
    # pure=False: a fresh task key each time, so a run that failed before is run again
    futures = {client.submit(task, run.config, str(out / run.name), pure=False): run
               for run in todo}  # fmt: skip
    progress("sweep", 0, len(todo))
    for done, future in enumerate(as_completed(futures), start=1):
        run = futures[future]
        try:
            future.result()
        except Exception as err:  # noqa: BLE001 -- a failed run is recorded, the others go on
            status[run.name] = "failed"
            text = "".join(traceback.format_exception(err))
            write_text(out / "failed" / f"{run.name}.txt", text)
            log(f"sweep: {run.name} failed: {' '.join(str(err).split())[:200]}")
        else:
            status[run.name] = "done"
            (out / "failed" / f"{run.name}.txt").unlink(missing_ok=True)
        progress("sweep", done, len(todo))
    status = {run.name: status[run.name] for run in runs}
    write_json(out / "sweep.json", {"runs": status})
    return status
