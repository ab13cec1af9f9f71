"""``npimitate play``: run a fitted policy again, closed loop, at any mass, and watch it."""

from __future__ import annotations

from pathlib import Path

import click

VIDEO_SUFFIXES = (".mp4", ".gif")


def policy_path(run: Path) -> Path:
    """The policy file of a run folder: ``lift``'s ``policy/policy.nc`` or ``fit-policy``'s
    ``policy.nc``."""
    for candidate in (run / "policy" / "policy.nc", run / "policy.nc"):
        if candidate.is_file():
            return candidate
    raise click.BadParameter(
        f"{run} holds no policy.nc (a folder of npimitate lift or fit-policy)", param_hint="RUN"
    )


def check_video(video: Path, force: bool) -> None:
    """A ``--video`` path the command can write: a known suffix, a writer for it, no file there
    unless ``--force``, and an offscreen OpenGL context to draw with."""
    if video.suffix.lower() not in VIDEO_SUFFIXES:
        raise click.BadParameter(f"{video}: expected a .mp4 or .gif file", param_hint="--video")
    if video.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise click.BadParameter(
                f"{video}: writing mp4 needs imageio-ffmpeg (pip install 'npimitate[video]'); "
                "or write a .gif", param_hint="--video",
            ) from None  # fmt: skip
    if video.exists() and not force:
        raise click.BadParameter(f"{video} exists; pass --force to replace it",
                                 param_hint="--video")  # fmt: skip
    from npimitate.sim.render import RenderingUnavailable, offscreen_gl

    try:
        offscreen_gl()
    except RenderingUnavailable as err:
        raise click.BadParameter(str(err), param_hint="--video") from None


@click.command("play")
@click.argument("run", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--mass", type=float, required=True, help="Object mass in kg (0-5).")
@click.option("--video", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the lift as a video, .mp4 (needs imageio-ffmpeg) or .gif.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing --video file.")
def play(run: Path, mass: float, video: Path | None, force: bool) -> None:
    """Run RUN's fitted policy (lift's policy/policy.nc or fit-policy's policy.nc) closed loop
    at --mass on the robot it was fitted on, and say whether it completed the lift."""
    from npimitate.errors import checking_input
    from npimitate.io.policy_file import read_policy_file
    from npimitate.io.runfolder import require_complete
    from npimitate.sim.robot import validate_mass

    with checking_input():
        validate_mass(mass, name="--mass")
        require_complete(run, "RUN")
        path = policy_path(run)
        policy = read_policy_file(path)
        if video is not None:
            check_video(video, force)

    from npimitate.experiment.playback import play as play_policy

    result, lifted = play_policy(policy, mass)
    fell = int(result.fail_step[0])
    click.echo(
        f"{mass:g} kg: " + ("completed the lift" if lifted else
                            f"fell at step {fell}" if fell >= 0 else "did not complete the lift")
    )  # fmt: skip
    if video is not None:
        write_video(video, result.states[0], mass)
        click.echo(f"wrote {video}")


def write_video(path: Path, states, mass: float) -> None:
    """The lift's frames (``sim.render.render_frames`` of its physics states), one per control
    step, as an mp4 or a gif at the control rate; written atomically."""
    import imageio.v3 as iio
    import numpy as np

    from npimitate.io.runfolder import atomic_path
    from npimitate.sim.lift_task import CONTROL_DT
    from npimitate.sim.render import render_frames

    times = (np.arange(len(states)) + 1) * CONTROL_DT
    frames = np.stack(render_frames(states, times, mass=mass))
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            iio.imwrite(tmp, frames, extension=".gif", duration=CONTROL_DT * 1000, loop=0)
        else:
            import warnings

            with warnings.catch_warnings():  # the ffmpeg child is exec'd at once: no JAX in it
                warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
                iio.imwrite(tmp, frames, extension=".mp4", plugin="FFMPEG", fps=1 / CONTROL_DT)
