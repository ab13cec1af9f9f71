"""``npimitate lift``: the whole experiment of the paper's section IV, from one demonstration.

The options are the ones a user needs; every other setting is a field of
``LiftExperimentConfig``, which ``--config FILE.toml`` sets and ``--print-config`` writes out
(``npimitate.io.config_file``).
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.options import (
    SEED,
    config_options,
    config_or_print,
    demo_option,
    mass_list,
    servo_options,
)

# option -> the LiftExperimentConfig field it sets (an error in a field names its option)
OPTION_FIELDS = {
    "--demo": "demo",
    "--seed": "seed",
    "--train-masses": "train_masses_kg",
    "--compare-mass": "compare_mass_kg",
    "--sweep-masses": "sweep_masses_kg",
    "--servo": "servo",
    "--no-filmstrip": "filmstrip",
}


@click.command("lift")
@demo_option()
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seeds every random step.")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=Path("runs/lift"),
    show_default=True,
    help="Run folder for report.json, report.md, figures/ and the netCDF files; it appears only "
    "once the run is complete.",
)
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option(
    "--train-masses", default=None, callback=mass_list,
    help="Comma-separated masses (kg) whose plans train the policy (default: the paper's 0,1.0).",
)  # fmt: skip
@click.option(
    "--compare-mass", type=float, default=None,
    help="An untrained mass (kg), planned too, to compare the policy with its plan (fig. 6; "
    "default: the paper's 0.5).",
)  # fmt: skip
@click.option(
    "--sweep-masses", default=None, callback=mass_list,
    help="Comma-separated masses (kg) of the open-loop and closed-loop sweeps (default: 0-2.5 "
    "in 0.1 steps; --quick: 0-2.5 in 0.25 steps); the training masses are always added.",
)  # fmt: skip
@servo_options
@click.option("--no-filmstrip", is_flag=True, help="Skip rendering the robot filmstrip (figure 7).")
@config_options
@click.pass_context
def lift(ctx: click.Context, demo: str, seed: int, out: Path, force: bool, train_masses,
         compare_mass, sweep_masses, servo: str, no_filmstrip: bool, quick: bool,
         config_file: Path | None, print_config: bool) -> None:  # fmt: skip
    """Teacher -> latent space -> plans -> GP policy -> mass sweeps -> report.

    Plans stable motions for the training masses by inference in the planning DBN, learns a
    Gaussian-process policy from their histories, and compares the open-loop 0 kg plan with the
    closed-loop policy over a sweep of object masses. Writes report.json (schema
    npimitate.lift/6), report.md, figures/ (the paper's figures 2-7) and InferenceData (netCDF).
    """
    from npimitate.errors import checking_input

    config = config_or_print(ctx, OPTION_FIELDS)
    if config is None:
        return  # --print-config

    from rich.console import Console

    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.experiment.run_writer import run_lift_experiment
    from npimitate.io.runfolder import check_run_target
    from npimitate.progress import Progress
    from npimitate.report.markdown import summary_table

    with checking_input():
        require_demo_source(config.demo)
        check_demonstration(config)  # a malformed recording stops here, not minutes in
        check_run_target(out, force)  # before the progress display starts
    with Progress() as progress:
        report = run_lift_experiment(
            config, out, force=force, progress=progress.callback, log=progress.log
        )
    console = Console()
    console.print(summary_table(report))
    seconds = report["seconds_total"]
    console.print(f"wrote {out}/report.json, report.md and figures/ in {seconds:.0f} s")


def check_demonstration(config) -> None:
    """Read and retarget ``config.demo`` as the run will (``load_demonstration``), so that a
    recording the run cannot use is refused before any work: a ``ValueError`` naming it."""
    from npimitate.experiment.demonstration import load_demonstration

    rules = {k: v for k, v in config.retargeting.items() if k in ("balance_limit", "speed_limit")}
    load_demonstration(config.demo, seed=config.seed, **rules)
