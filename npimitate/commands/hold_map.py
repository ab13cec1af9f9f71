"""``npimitate hold-map``: which object masses the robot can hold still near the lift's key poses.

Writes into ``--out``: ``holding_map.json`` (``robot_limit``: the share of the postures near each
key pose that holds each mass, the heaviest held; and every posture's result) and
``holding_map.png``. Needs only the simulator: no planning, no policy. A lift must end near the
offering pose, so a mass no posture there holds is one no plan or policy can lift
(``npimitate.experiment.holding``).
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import DEFAULT_DEMO
from npimitate.commands.options import SEED, mass_list, servo_from_options, servo_options


@click.command("hold-map")
@click.option(
    "--demo", "demo", default=DEFAULT_DEMO, show_default=True,
    help="The demonstration: 'pick-up' (the shipped CMU recording), 'synthetic' (a generated "
    "lift and offer) or a BVH file.",
)  # fmt: skip
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the demo and PPCA.")
@click.option(
    "--masses", default="0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0,1.1,1.2,1.3,1.4,1.5",
    show_default=True, callback=mass_list, help="Comma-separated object masses (kg) to hold.",
)  # fmt: skip
@click.option(
    "--grid", type=click.IntRange(3, 25), default=7, show_default=True,
    help="Points per axis of the square grid over each disc (7: 29 postures per disc).",
)  # fmt: skip
@click.option(
    "--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Output folder (default runs/hold-map).",
)  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@servo_options
def hold_map(demo: str, seed: int, masses: tuple[float, ...], grid: int, out: Path | None,
             force: bool, servo: str) -> None:  # fmt: skip
    """Hold postures near the lift test's deepest and offering poses still, with each mass.

    Each posture of a grid over the lift test's disc around each key pose (radius: half the
    teacher path's spread in latent space) is decoded to joint targets, placed on the floor
    holding the object and held for 3 s. Prints the share that holds each mass and the heaviest
    mass a lift can end with.
    """
    from rich.console import Console
    from rich.table import Table

    from npimitate.errors import checking_input
    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.experiment.holding import holding_record, lift_pose_holding
    from npimitate.experiment.teacher import load_teacher
    from npimitate.io.runfolder import atomic_path, open_run_folder, write_json
    from npimitate.progress import Progress
    from npimitate.report.figures.holding import plot_holding_map

    servo = servo_from_options(servo)
    with checking_input():
        require_demo_source(demo)
    out = out or Path("runs/hold-map")
    with open_run_folder(out, force=force) as folder:
        with checking_input():
            teacher = load_teacher(demo, seed=seed)
        with Progress() as progress:
            maps = lift_pose_holding(
                teacher.latent, teacher.path, masses, per_axis=grid, progress=progress.callback,
                servo=servo,
            )
            record = {"demo": demo, "seed": seed, **holding_record(maps, servo)}
        summary = record["robot_limit"]
        write_json(folder / "holding_map.json", record)
        fig = plot_holding_map(maps, teacher.path)
        with atomic_path(folder / "holding_map.png") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")

        table = Table(
            title=f"share of postures holding each mass still ({summary['hold_s']:.0f} s)"
        )
        table.add_column("mass (kg)", justify="right")
        for name in summary["poses"]:
            table.add_column(f"near the {name} pose", justify="right")
        for i, m in enumerate(summary["masses_kg"]):
            shares = [f"{100 * p['share_held'][i]:.0f} %" for p in summary["poses"].values()]
            table.add_row(f"{m:g}", *shares)
        console = Console()
        console.print(table)
        limit = summary["max_held_kg"]
        console.print(
            "no posture near the offering pose holds any of these masses"
            if limit is None
            else f"heaviest mass a lift can end with: {limit:g} kg",
        )
        console.print(f"wrote {out}/holding_map.json and holding_map.png")
