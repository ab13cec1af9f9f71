"""``npimitate demo``: import and retarget a demonstration, fit its latent posture space.

Writes into ``--out``: ``demo.json`` (``{source, synthetic, frames, duration_s, latent_dim,
explained_variance, clipped_joints, balance, pace}``; ``balance``: ``{limit, frames,
max_lean_rad}``, the frames whose legs the retargeting turned back to balance the robot; ``pace``:
``{speed_limit_rad_s, time_scale}``, how much slower than demonstrated the motion is played; see
:mod:`npimitate.experiment.demonstration`), ``latent_path.nc`` (netCDF: the teacher path z, the
robot joint angles and the latent space), ``figures/latent_path.png`` (the paper's figure 2) and
``figures/filmstrip.png`` (human above robot at key frames), and with ``--render``
``figures/filmstrip_render.png`` (the robot rendered by MuJoCo). Every file is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import DEFAULT_DEMO
from npimitate.commands.options import SEED, retargeting_from_options, retargeting_options
from npimitate.io.runfolder import atomic_path, open_run_folder, write_json


@click.command("demo")
@click.option(
    "--demo",
    "source",
    default=DEFAULT_DEMO,
    show_default=True,
    help="The demonstration: 'pick-up' (the shipped CMU recording), 'synthetic' (a generated "
    "lift and offer) or a BVH file.",
)
@click.option(
    "--latent-dim",
    type=click.IntRange(1, 24),
    default=2,
    show_default=True,
    help="Dimension of the latent posture space (2 in the paper).",
)
@click.option(
    "--seed",
    type=SEED,
    default=0,
    show_default=True,
    help="Seed of the synthetic demonstration and of the fit's initialisation.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Run folder for demo.json, latent_path.nc and figures/.",
)
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option(
    "--render",
    is_flag=True,
    help="Also write figures/filmstrip_render.png with the robot rendered by MuJoCo "
    "(needs offscreen OpenGL: EGL or OSMesa).",
)
@retargeting_options
def demo(source: str, latent_dim: int, seed: int, out: Path, force: bool, render: bool,
         balance_limit, max_joint_speed, lean_axis) -> None:  # fmt: skip
    """Import and retarget a demonstration and fit its latent posture space."""
    from npimitate.errors import checking_input
    from npimitate.experiment.demonstration import require_demo_source

    retargeting = retargeting_from_options(balance_limit, max_joint_speed, lean_axis)
    with checking_input():
        require_demo_source(source)
    with open_run_folder(out, force=force) as run:
        from npimitate.experiment.teacher import load_teacher
        from npimitate.io.datasets import latent_dataset
        from npimitate.progress import Progress
        from npimitate.report.figures.latent import (
            key_frames,
            plot_filmstrip,
            plot_latent_path,
            plot_rendered_filmstrip,
            save_figure,
        )

        with Progress() as progress:
            progress.callback("teacher: retargeting and latent posture space", 0, 1)
            with checking_input():
                teacher = load_teacher(source, latent_dim=latent_dim, seed=seed, **retargeting)
            progress.callback("teacher: retargeting and latent posture space", 1, 1)
        demonstration, latent, z = teacher.demo, teacher.latent, teacher.path
        with atomic_path(run / "latent_path.nc") as tmp:
            latent_dataset(demonstration, latent, z).to_netcdf(tmp, engine="h5netcdf")
        frames = key_frames(demonstration.frames)
        label = "synthetic demonstration" if demonstration.synthetic else Path(source).name
        save_figure(
            plot_latent_path(
                z,
                latent,
                dt=demonstration.dt,
                frames=frames,
                title=f"Teacher path in latent posture space ({label})",
            ),
            run / "figures" / "latent_path.png",
        )
        save_figure(
            plot_filmstrip(
                demonstration.joint_angles,
                demonstration.human_positions,
                demonstration.human_parents,
                dt=demonstration.dt,
                frames=frames,
                title=f"{label}: human (top), robot kinematic playback (bottom)",
            ),
            run / "figures" / "filmstrip.png",
        )
        if render:
            save_figure(
                plot_rendered_filmstrip(
                    demonstration.joint_angles,
                    demonstration.human_positions,
                    demonstration.human_parents,
                    dt=demonstration.dt,
                    frames=frames,
                    title=f"{label}: human, robot (MuJoCo)",
                ),
                run / "figures" / "filmstrip_render.png",
            )
        summary = {
            "source": demonstration.source,
            "synthetic": demonstration.synthetic,
            "frames": demonstration.frames,
            "duration_s": demonstration.duration_s,
            # the principal axes (--latent-dim); the lean of the legs, where added, is the
            # latent space's last axis (latent_path.nc) and explains no variance
            "latent_dim": int(latent.posture_dim),
            "explained_variance": [
                float(v) for v in latent.explained_variance[: latent.posture_dim]
            ],
            "clipped_joints": list(demonstration.clipped_joints),
            "balance": teacher.balance_record(),
            "pace": demonstration.pace_record(),
        }
        write_json(run / "demo.json", summary)
        total = sum(summary["explained_variance"])
        click.echo(
            f"{label}: {summary['frames']} frames ({summary['duration_s']:.2f} s), "
            f"{latent_dim} latent dims explain {100 * total:.1f} % of the joint-angle variance; "
            + (
                f"played {demonstration.time_scale:.2f} times slower (joints at most "
                f"{demonstration.speed_limit:g} rad/s); "
                if demonstration.time_scale != 1.0
                else ""
            )
            + (
                f"{demonstration.balanced_frames} frames balanced (legs turned back by up to "
                f"{summary['balance']['max_lean_rad']:.3f} rad); "
                if demonstration.balanced_frames
                else ""
            )
            + f"wrote {out}"
        )
