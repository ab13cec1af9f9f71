"""``npimitate sweep``: many lift runs, over seeds and settings, as Dask tasks."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.options import config_options, config_or_print


def seed_list(ctx, param, text: str):
    """Click callback: ``0-9``, ``0,3,7`` or a mix (``0-2,5``) -> sorted distinct seeds."""
    seeds = set()
    try:
        for part in (p.strip() for p in text.split(",") if p.strip()):
            low, _, high = part.partition("-")
            first, last = int(low), int(high or low)
            if first > last or first < 0 or last > 2**32 - 1:
                raise ValueError
            seeds.update(range(first, last + 1))
    except ValueError:
        raise click.BadParameter(f"expected seeds such as 0-9 or 0,3,7, got {text!r}") from None
    if not seeds or len(seeds) > 10_000:
        raise click.BadParameter(f"expected 1-10000 seeds, got {len(seeds)}")
    return sorted(seeds)


@click.command("sweep")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--seeds", default="0", show_default=True, callback=seed_list,
              help="The seeds: 0-9, 0,3,7 or 0-2,5.")  # fmt: skip
@click.option("--set", "settings", multiple=True, metavar="FIELD=V1,V2",
              help="Run each value of a configuration field (repeatable: every combination), "
              "e.g. servo=rigid,compliant or planner.max_trials=5,10.")  # fmt: skip
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A running Dask scheduler (tcp://host:8786) whose workers see OUT; default: "
              "a LocalCluster on this machine.")  # fmt: skip
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True,
              help="Worker processes of the LocalCluster, each running one lift at a time.")
@click.option("--dry-run", is_flag=True, help="List the runs and which are complete, and exit.")
@config_options
@click.pass_context
def sweep(ctx: click.Context, out: Path, seeds, settings, scheduler, workers, dry_run, quick,
          config_file, print_config) -> None:  # fmt: skip
    """Run a lift for every seed and every combination of --set values, each in OUT/NAME
    (seed3-servo=rigid), as Dask tasks: resumable (complete runs are skipped), a failure kept
    in OUT/failed/NAME.txt with its traceback while the others go on; then OUT/table.md over
    every complete run (npimitate table) and OUT/sweep.json. The base configuration is lift's
    (--quick, --config)."""
    from npimitate.errors import checking_input
    from npimitate.experiment.sweep_runs import is_complete, parse_setting, sweep_runs

    base = config_or_print(ctx, {})
    if base is None:
        return  # --print-config
    with checking_input():
        grid = [parse_setting(text) for text in settings]
        runs = sweep_runs(base, seeds, grid)
    if dry_run:
        for run in runs:
            state = "complete" if is_complete(out / run.name) else "to run"
            click.echo(f"{run.name}: {state}")
        return

    from npimitate.experiment.sweep_runs import run_sweep
    from npimitate.progress import Progress

    with client_for(scheduler, workers) as client, Progress() as progress:
        status = run_sweep(runs, out, client, progress=progress.callback, log=progress.log)
    write_table(out)
    failed = [name for name, state in status.items() if state == "failed"]
    click.echo(f"{len(status) - len(failed)} of {len(status)} runs complete; "
               + (f"failed: {', '.join(failed)} (tracebacks in {out / 'failed'}); " if failed
                  else "")
               + f"wrote {out / 'table.md'}")  # fmt: skip
    if failed:
        ctx.exit(1)


BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class client_for:
    """A ``distributed.Client`` of ``scheduler``, or of a ``LocalCluster`` of ``workers``
    processes (one thread each; the simulation threads split the cores among them), closed
    after."""

    def __init__(self, scheduler: str | None, workers: int):
        self.scheduler, self.workers = scheduler, workers

    def __enter__(self):
        import os

        from distributed import Client, LocalCluster

        from npimitate.commands.choices import THREADS_VARIABLE

        if self.scheduler is not None:
            self.cluster = None
            self.client = Client(self.scheduler)
            return self.client
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        env = {THREADS_VARIABLE: os.environ.get(THREADS_VARIABLE)
               or str(max(1, cores // self.workers))}  # fmt: skip
        # Dask's nanny starts workers with one BLAS thread; the BLAS's thread count changes the
        # order of its sums, and a lift amplifies those ulps (seed 0 --quick: other plans and
        # hold-out MSEs in the 6th digit), so the workers get the command line's, as it has them
        for name in BLAS_THREAD_VARIABLES:
            env[name] = os.environ.get(name, str(cores))
        self.cluster = LocalCluster(
            n_workers=self.workers, threads_per_worker=1, processes=True,
            dashboard_address=None, env=env,
        )  # fmt: skip
        self.client = Client(self.cluster)
        return self.client

    def __exit__(self, *exc):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def write_table(out: Path) -> None:
    """``out/table.md``: ``npimitate table`` over the sweep's complete runs."""
    from npimitate.commands.table import run_reports, table_text
    from npimitate.io.runfolder import write_text

    reports = run_reports(out)
    write_text(out / "table.md", table_text(reports) if reports else "no run is complete\n")
