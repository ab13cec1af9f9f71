"""``npimitate lift``: the whole experiment of the paper's section IV, from one demonstration."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.demonstration import DEFAULT_DEMO
from npimitate.experiment import (
    DEFAULT_POLICY_INPUTS,
    DEFAULT_POLICY_MEAN,
    DEFAULT_POLICY_NOISE,
    POLICY_INPUTS,
    POLICY_MEANS,
)


def mass_list(ctx: click.Context | None, param: click.Parameter | None, text: str | None):
    """Click callback: comma-separated masses -> ``tuple`` of finite floats >= 0 kg (click names
    the option in its errors); an unset option (None) stays None."""
    import math

    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(f"expected comma-separated masses in kg, got {text!r}") from None
    if not values:
        raise click.BadParameter("expected at least one mass")
    if any(not math.isfinite(v) or v < 0 for v in values):
        raise click.BadParameter(f"masses must be finite numbers >= 0 kg, got {text!r}")
    return values


def policy_noise(ctx: click.Context | None, param: click.Parameter | None, text: str):
    """Click callback: ``"select"``, ``"map"`` or a finite variance > 0 (float)."""
    from npimitate.experiment import check_policy_noise

    word = text.strip().lower()
    try:
        return check_policy_noise(word if word in ("select", "map") else float(text))
    except ValueError:
        raise click.BadParameter(
            f"expected 'select', 'map' or a variance > 0, got {text!r}"
        ) from None


def noise_option(default: str):
    """The ``--policy-noise`` option with its default (``"select"`` where the command can run
    the robot)."""
    return click.option(
        "--policy-noise", default=default, show_default=True, callback=policy_noise,
        help="The GP policy's noise variance on standardised actions: 'select' picks the "
        "largest of npimitate.experiment.POLICY_NOISE_GRID whose policy still lifts every "
        "training mass closed loop; a number holds it fixed; 'map' fits it by type-II MAP as "
        "the paper did (on noiseless histories MAP drives it to ~0; see docs/results.md).",
    )  # fmt: skip


def mean_option(choices=POLICY_MEANS, default: str = DEFAULT_POLICY_MEAN):
    """The ``--policy-mean`` option: the GP policy's prior mean (``"select"`` only where the
    command can run the robot)."""
    text = (
        "The GP policy's prior mean: 'zero' is the paper's (away from its histories the policy "
        "reverts to the motion's average posture); 'posture' makes the GP learn the step from "
        "the current posture"
    )
    if "select" in choices:
        text += (
            "; 'select' takes the paper's unless no noise lifts every training mass with it, "
            "then 'posture'"
        )
    return click.option(
        "--policy-mean", type=click.Choice(choices), default=default, show_default=True,
        help=text + " (docs/results.md, \"The policy's prior mean\").",
    )  # fmt: skip


def servo_options(command):
    """``--servo``: the robot's servo profile (``npimitate.sim.robot.SERVO_PROFILES``); read it
    with ``servo_from_options``."""
    from npimitate.sim.robot import SERVO_PROFILES

    return click.option(
        "--servo", type=click.Choice(list(SERVO_PROFILES)), default="compliant",
        show_default=True,
        help="The joint servos: 'compliant' (a soft position spring, kp 40 N m/rad) or 'rigid' "
        "(the paper's simulator: stiff below 9 N m, targets interpolated); docs/robot.md.",
    )(command)  # fmt: skip


def servo_from_options(name: str):
    """The ``ServoProfile`` of ``--servo``."""
    from npimitate.sim.robot import SERVO_PROFILES

    return SERVO_PROFILES[name]


_OFF = object()
"""What ``--balance-limit none`` parses to: the rule switched off (None in Python, where None on
the command line means "not given")."""


def _limit_or_none(ctx, param, text: str | None):
    """Click callback: an unset option stays None (not given); ``"none"`` switches the rule off
    (``_OFF``); otherwise a float."""
    if text is None:
        return None
    if text.strip().lower() == "none":
        return _OFF
    try:
        return float(text)
    except ValueError:
        raise click.BadParameter(f"expected a number or 'none', got {text!r}") from None


def retargeting_options(command):
    """``--balance-limit`` and ``--max-joint-speed``: the retargeting rules of
    ``npimitate.demonstration`` (default: its own); read them with ``retargeting_from_options``."""
    command = click.option(
        "--max-joint-speed", default=None, callback=_limit_or_none,
        help="Slow the demonstration down until no joint moves faster (rad/s), or 'none' to play "
        "it as demonstrated (default: npimitate.demonstration.MAX_JOINT_SPEED, 2.5).",
    )(command)  # fmt: skip
    return click.option(
        "--balance-limit", default=None, callback=_limit_or_none,
        help="Balance the postures' static centre of mass at 0 kg to at most this far over the "
        "feet (-1 heels .. 1 toes), or 'none' (default: recordings 0, the built-in lift none).",
    )(command)  # fmt: skip


def retargeting_from_options(balance_limit, max_joint_speed) -> dict:
    """``load_demonstration`` options from ``--balance-limit/--max-joint-speed``: only those
    given, each checked (``npimitate.demonstration.check_retargeting``)."""
    from npimitate.demonstration import check_retargeting

    given = {"balance_limit": balance_limit, "speed_limit": max_joint_speed}
    options = {k: (None if v is _OFF else v) for k, v in given.items() if v is not None}
    try:
        check_retargeting(**options)
    except ValueError as err:
        name = "--balance-limit" if str(err).startswith("balance") else "--max-joint-speed"
        raise click.BadParameter(str(err).split(": ", 1)[1], param_hint=name) from None
    return options


@click.command("lift")
@click.option(
    "--demo",
    "demo",
    default=DEFAULT_DEMO,
    show_default=True,
    help="The demonstration: 'pick-up' (the shipped CMU recording of a person picking a box "
    "up), 'synthetic' (a generated lift and offer) or a BVH file.",
)
@click.option(
    "--quick",
    is_flag=True,
    help="Small configuration (fewer exploration rollouts, coarser sweep, fewer NUTS draws): "
    "a few minutes on 2 cores, for tests and notebooks.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds every random step.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/lift"),
    show_default=True,
    help="Run folder for report.json, report.md, figures/ and the netCDF files.",
)
@click.option("--force", is_flag=True, help="Write into an existing non-empty --out folder.")
@click.option(
    "--train-masses",
    default="0,1.0",
    show_default=True,
    callback=mass_list,
    help="Comma-separated masses (kg) whose plans train the policy (the paper's: 0,1.0).",
)
@click.option(
    "--compare-mass",
    type=float,
    default=0.5,
    show_default=True,
    help="An untrained mass (kg), planned too, to compare the policy with its plan (fig. 6).",
)
@click.option(
    "--sweep-masses",
    default=None,
    callback=mass_list,
    help="Comma-separated masses (kg) of the open-loop and closed-loop sweeps (default: 0-1.5 "
    "in 0.1 steps; --quick: 0-1.5 in 0.25 steps); the training masses are always added.",
)
@click.option(
    "--plan-attempts",
    type=click.IntRange(1, 10),
    default=2,
    show_default=True,
    help="Planning runs per mass: a mass whose plan does not do the lift within the planner's "
    "trial budget is planned again from the teacher with a fresh seed (1: plan once).",
)
@click.option(
    "--kernel",
    default="se",
    show_default=True,
    help="GP policy kernel: se, matern32, matern52, rq or se+matern32.",
)
@click.option(
    "--policy-inputs",
    type=click.Choice(POLICY_INPUTS),
    default=DEFAULT_POLICY_INPUTS,
    show_default=True,
    help="The GP policy's state: the paper's (z1, z2, cop), with the motion's phase added, or "
    "the COP, the load the feet felt at the start and the phase, without the posture (see "
    "npimitate.experiment.POLICY_INPUTS).",
)
@noise_option(DEFAULT_POLICY_NOISE)
@mean_option()
@click.option("--no-filmstrip", is_flag=True, help="Skip rendering the robot filmstrip (figure 7).")
@servo_options
@retargeting_options
def lift(
    demo: str,
    quick: bool,
    seed: int,
    out: Path,
    force: bool,
    train_masses: tuple[float, ...],
    compare_mass: float,
    sweep_masses: tuple[float, ...] | None,
    plan_attempts: int,
    kernel: str,
    policy_inputs: str,
    policy_noise: float | str,
    policy_mean: str,
    no_filmstrip: bool,
    servo: str,
    balance_limit,
    max_joint_speed,
) -> None:
    """Teacher -> latent space -> plans -> GP policy -> mass sweeps -> report.

    Plans stable motions for the training masses by inference in the planning DBN, learns a
    Gaussian-process policy from their histories, and compares the open-loop 0 kg plan with the
    closed-loop policy over a sweep of object masses. Writes report.json (schema
    npimitate.lift/1), report.md, figures/ (the paper's figures 2-7) and InferenceData (netCDF).
    """
    from rich.console import Console

    from npimitate.demonstration import require_demo_source
    from npimitate.experiment import LiftExperimentConfig, run_lift_experiment
    from npimitate.progress import Progress
    from npimitate.report import summary_table

    settings = dict(
        demo=demo,
        seed=seed,
        train_masses_kg=train_masses,
        compare_mass_kg=compare_mass,
        plan_attempts=plan_attempts,
        kernel=kernel,
        policy_inputs=policy_inputs,
        policy_noise=policy_noise,
        policy_mean=policy_mean,
        filmstrip=not no_filmstrip,
        servo=servo_from_options(servo),
        retargeting=retargeting_from_options(balance_limit, max_joint_speed),
    )
    if sweep_masses is not None:
        settings["sweep_masses_kg"] = sweep_masses
    config = LiftExperimentConfig.quick(**settings) if quick else LiftExperimentConfig(**settings)
    require_demo_source(demo)
    with Progress() as progress:
        report = run_lift_experiment(
            config, out, force=force, progress=progress.callback, log=progress.log
        )
    console = Console()
    console.print(summary_table(report))
    seconds = report["seconds_total"]
    console.print(f"wrote {out}/report.json, report.md and figures/ in {seconds:.0f} s")
