"""Command-line options shared by several ``npimitate`` commands, and their checks.

Every command that runs part of the experiment reads one ``LiftExperimentConfig``
(``command_config``): the defaults or ``--quick``'s, then ``--config FILE``, then the options
given on its command line, each of which sets the configuration field of its name
(``config_options`` adds the three shared options; ``--print-config`` prints the result).
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import DEFAULT_DEMO, DEFAULT_POLICY_MEAN, POLICY_MEANS, SERVO_NAMES

SEED = click.IntRange(0, 2**32 - 1)
"""The ``--seed`` of every command: 0 .. 2^32 - 1."""


def demo_option(default: str | None = DEFAULT_DEMO, help_suffix: str = ""):
    """The ``--demo`` option: the shipped recording, the synthetic lift or a BVH file."""
    return click.option(
        "--demo", "demo", default=default, show_default=default is not None,
        help="The demonstration: 'pick-up' (the shipped CMU recording of a person picking a box "
        "up), 'synthetic' (a generated lift and offer) or a BVH file." + help_suffix,
    )  # fmt: skip


def mass_list(ctx: click.Context | None, param: click.Parameter | None, text: str | None):
    """Click callback: comma-separated masses -> ``tuple`` of finite floats in
    [0, ``MAX_MASS_KG``] kg, at most 200 of them (``lift_config.check_mass_list``; click names
    the option in its errors); an unset option (None) stays None."""
    if text is None:
        return None
    items = [v.strip() for v in text.split(",")]
    if items and items[-1] == "":
        items = items[:-1]  # a trailing comma
    if not items:
        raise click.BadParameter("expected at least one mass")
    if "" in items:
        raise click.BadParameter(f"an empty item in the mass list {text!r}")
    try:
        values = tuple(float(v) for v in items)
    except ValueError:
        raise click.BadParameter(f"expected comma-separated masses in kg, got {text!r}") from None
    from npimitate.experiment.lift_config import check_mass_list

    try:  # the configuration's own check: the same bounds as a --config file's
        return check_mass_list(values, "masses")
    except ValueError as err:
        raise click.BadParameter(f"{str(err).removeprefix('masses: ')} (in {text!r})") from None


def policy_noise(ctx: click.Context | None, param: click.Parameter | None, text: str | None):
    """Click callback: ``"select"``, ``"map"`` or a finite variance > 0 (float); unset: None."""
    if text is None:
        return None
    from npimitate.experiment.policy_choice import check_policy_noise

    word = text.strip().lower()
    try:
        return check_policy_noise(word if word in ("select", "map") else float(text))
    except ValueError:
        raise click.BadParameter(
            f"expected 'select', 'map' or a variance > 0, got {text!r}"
        ) from None


def noise_option():
    """The ``--policy-noise`` option (default: the configuration's)."""
    return click.option(
        "--policy-noise", default=None, callback=policy_noise,
        help="The GP policy's noise variance on standardised actions: 'select' picks the "
        "largest of npimitate.experiment.POLICY_NOISE_GRID whose policy still lifts every "
        "training mass closed loop; a number holds it fixed; 'map' fits it by type-II MAP as "
        "the paper did (on noiseless histories MAP drives it to ~0; see docs/results.md). Default: "
        "the configuration's, 'select'.",
    )  # fmt: skip


def mean_option(choices=POLICY_MEANS):
    """The ``--policy-mean`` option: the GP policy's prior mean (default: the
    configuration's)."""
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
        "--policy-mean", type=click.Choice(choices), default=None,
        help=text + f" (default: the configuration's, {DEFAULT_POLICY_MEAN!r}).",
    )  # fmt: skip


def servo_options(command):
    """``--servo``: the robot's servo profile (``npimitate.sim.robot.SERVO_PROFILES``); read it
    with ``servo_from_options``."""
    return click.option(
        "--servo", type=click.Choice(SERVO_NAMES), default="compliant",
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
    """``--balance-limit``, ``--max-joint-speed`` and ``--lean-axis/--no-lean-axis``: the
    retargeting rules of ``npimitate.experiment.demonstration`` and the planner's lean
    (``npimitate.experiment.teacher.load_teacher``), default their own; read them with
    ``retargeting_from_options``."""
    command = click.option(
        "--lean-axis/--no-lean-axis", "lean_axis", default=None,
        help="Give the planner's latent space the lean of the legs about the ankles, so that the "
        "planner balances the motion (default: npimitate.experiment.teacher.load_teacher's).",
    )(command)  # fmt: skip
    command = click.option(
        "--max-joint-speed", default=None, callback=_limit_or_none,
        help="Slow the demonstration down until no joint moves faster (rad/s), or 'none' to play "
        "it as demonstrated (default: npimitate.experiment.demonstration.MAX_JOINT_SPEED, 2.5).",
    )(command)  # fmt: skip
    return click.option(
        "--balance-limit", default=None, callback=_limit_or_none,
        help="Balance the postures' static centre of mass at 0 kg to at most this far over the "
        "feet (-1 heels .. 1 toes), or 'none' (default: recordings 0, the synthetic lift none).",
    )(command)  # fmt: skip


def retargeting_from_options(balance_limit, max_joint_speed, lean_axis=None) -> dict:
    """``load_teacher`` options from ``--balance-limit/--max-joint-speed/--lean-axis``: only
    those given, each checked (``npimitate.experiment.demonstration.check_retargeting``)."""
    from npimitate.experiment.demonstration import check_retargeting

    given = {"balance_limit": balance_limit, "speed_limit": max_joint_speed,
             "lean_axis": lean_axis}  # fmt: skip
    options = {k: (None if v is _OFF else v) for k, v in given.items() if v is not None}
    try:
        check_retargeting(**options)
    except ValueError as err:
        name = "--balance-limit" if str(err).startswith("balance") else "--max-joint-speed"
        raise click.BadParameter(str(err).split(": ", 1)[1], param_hint=name) from None
    return options


def config_options(command):
    """``--quick``, ``--config FILE`` and ``--print-config``: the configuration every experiment
    command reads (``command_config``), with the same names and defaults as ``lift``'s."""
    command = click.option(
        "--print-config", is_flag=True,
        help="Print the configuration these options make as TOML, and exit.",
    )(command)  # fmt: skip
    command = click.option(
        "--config", "config_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
        help="A TOML file of LiftExperimentConfig settings (see --print-config); the options "
        "given override it.",
    )(command)  # fmt: skip
    return click.option(
        "--quick", is_flag=True,
        help="Small configuration (fewer exploration rollouts, coarser sweep, shorter NUTS "
        "runs): a few minutes on 2 cores, for tests and notebooks.",
    )(command)  # fmt: skip


def _field_value(field: str, value):
    from npimitate.sim.robot import SERVO_PROFILES

    if field == "servo":
        return SERVO_PROFILES[value]
    if field == "filmstrip":
        return not value  # --no-filmstrip
    return value


def command_config(ctx: click.Context, fields: dict[str, str]):
    """The ``LiftExperimentConfig`` of a command line: the defaults (or ``--quick``'s), then
    ``--config``, then every option of ``fields`` (option -> field; ``planner.NAME`` and
    ``retargeting.NAME`` set a planner setting or a retargeting rule) given on the command line.
    A value the configuration refuses is a ``click.BadParameter`` naming its option."""
    import dataclasses

    from npimitate.experiment.lift_config import LiftExperimentConfig

    params = ctx.params
    base = LiftExperimentConfig.quick() if params.get("quick") else LiftExperimentConfig()
    if params.get("config_file") is not None:
        from npimitate.io.config_file import read_config

        base = read_config(params["config_file"], base)
    given, planner, retargeting = {}, {}, dict(base.retargeting)
    for option, field in fields.items():
        name = option.lstrip("-").replace("-", "_")
        if ctx.get_parameter_source(name) != click.core.ParameterSource.COMMANDLINE:
            continue
        value = _field_value(field, params[name])
        if field.startswith("planner."):
            planner[field.removeprefix("planner.")] = value
        elif field.startswith("retargeting."):
            retargeting[field.removeprefix("retargeting.")] = None if value is _OFF else value
        else:
            given[field] = value
    try:
        if planner:
            given["planner"] = dataclasses.replace(base.planner, **planner)
        if retargeting != base.retargeting:
            given["retargeting"] = retargeting
        return dataclasses.replace(base, **given)
    except (TypeError, ValueError) as err:
        message = str(err)
        for option, field in fields.items():
            if message.startswith(f"{field.split('.')[-1]}:") or message.startswith(f"{field}:"):
                raise click.BadParameter(message.split(": ", 1)[1], param_hint=option) from None
        raise click.BadParameter(message, param_hint="the options") from None


def config_or_print(ctx: click.Context, fields: dict[str, str]):
    """The command's ``command_config`` (a bad value: one line, exit 2); None after
    ``--print-config`` printed it, when the command has nothing more to do."""
    from npimitate.errors import checking_input

    with checking_input():
        config = command_config(ctx, fields)
    if ctx.params.get("print_config"):
        echo_config(config)
        return None
    return config


def echo_config(config) -> None:
    """``--print-config``: the configuration as TOML on standard output."""
    from npimitate.io.config_file import config_to_toml

    click.echo(config_to_toml(config), nl=False)

