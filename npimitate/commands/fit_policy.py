"""``npimitate fit-policy``: fit the GP policy (and the linear baseline) on planned histories."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import KERNELS, POLICY_INPUTS
from npimitate.commands.options import (
    SEED,
    command_config,
    config_options,
    echo_config,
    mean_option,
    noise_option,
)


def origin_of_plans(plan_folders):
    """``npimitate.experiment.plan_records.origin_of_plans``, a refusal as a ``--plan`` error."""
    from npimitate.errors import BadInput
    from npimitate.experiment.plan_records import origin_of_plans as checked_origin

    try:
        return checked_origin(plan_folders)
    except BadInput:
        raise  # an incomplete run folder: its own message names it
    except ValueError as err:
        raise click.BadParameter(str(err), param_hint="--plan") from None


plan_option = click.option(
    "--plan",
    "plans",
    multiple=True,
    required=True,
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="A folder written by `npimitate plan` (repeat for each training mass).",
)
policy_options_help = {
    "--kernel": "The GP policy's kernel (default: the configuration's, se: the paper's eq. 5).",
    "--policy-inputs": "The policy's state: the paper's (z1, z2, cop), with the motion's phase "
    "added, or the COP, the load the feet felt at the start and the phase "
    "(npimitate.experiment.POLICY_INPUTS; default: the configuration's).",
}

# option -> the LiftExperimentConfig field it sets (lift's names)
POLICY_FIELDS = {
    "--demo": "demo",
    "--seed": "seed",
    "--kernel": "kernel",
    "--policy-inputs": "policy_inputs",
    "--policy-noise": "policy_noise",
    "--policy-mean": "policy_mean",
}


def policy_options(command):
    """The options of the commands that fit the policy on plan folders (``fit-policy``,
    ``evaluate``): ``--plan``, ``--demo``, ``--seed``, ``--kernel``, ``--policy-inputs``,
    ``--policy-noise``, ``--policy-mean`` and the configuration's three, each field lift's."""
    command = config_options(command)
    command = mean_option()(command)
    command = noise_option()(command)
    command = click.option("--policy-inputs", type=click.Choice(POLICY_INPUTS), default=None,
                           help=policy_options_help["--policy-inputs"])(command)  # fmt: skip
    command = click.option("--kernel", type=click.Choice(KERNELS), default=None,
                           help=policy_options_help["--kernel"])(command)  # fmt: skip
    command = click.option(
        "--seed", type=SEED, default=None,
        help="Seeds the fit; the plans' latent space is rebuilt from the seed their plan.json "
        "records, which a seed given must equal (default: theirs).",
    )(command)  # fmt: skip
    command = click.option(
        "--demo", default=None,
        help="The demonstration of the plans (rebuilds the latent space); default: the one "
        "their plan.json records.",
    )(command)  # fmt: skip
    return plan_option(command)


def plans_config(ctx: click.Context, plan_folders, fields: dict[str, str]):
    """The configuration of a command on plan folders (``command_config``), with the
    demonstration, seed, retargeting rules and servos the plans were made with, and that origin
    (``origin_of_plans``): a ``--demo`` or ``--seed`` given that contradicts it is refused."""
    import dataclasses

    def given(option):
        name = option.lstrip("-").replace("-", "_")
        if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
            return ctx.params[name]
        return None

    config = command_config(ctx, fields)
    origin = origin_of_plans(plan_folders)
    demo = recorded_or_given("--demo", given("--demo"), origin.demo, config.demo)
    seed = recorded_or_given("--seed", given("--seed"), origin.seed, config.seed)
    config = dataclasses.replace(
        config, demo=demo, seed=seed, servo=origin.servo or config.servo,
        retargeting=origin.retargeting_options,
    )  # fmt: skip
    return config, origin


def recorded_or_given(option: str, given, recorded, default):
    """The value of ``option``: as given, else as the plans recorded it, else ``default``; a
    given value the plans contradict is refused (it would rebuild another teacher)."""
    from npimitate.io.provenance import same_demo

    if given is None:
        return default if recorded is None else recorded
    same = same_demo(str(given), str(recorded)) if option == "--demo" else given == recorded
    if recorded is not None and not same:
        raise click.BadParameter(
            f"the plans were made with {option} {recorded} (their plan.json), not {given}; "
            "leave the option out to use theirs",
            param_hint=option,
        )
    return given


def plans_teacher(config, histories):
    """The teacher the plans were made from, rebuilt (``load_teacher`` with ``config``'s
    demonstration, seed and retargeting, as ``plans_config`` set them); plans that act in other
    latent dimensions than its latent space are refused (a ``--plan`` error)."""
    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.experiment.teacher import load_teacher

    require_demo_source(config.demo)
    teacher = load_teacher(config.demo, latent_dim=config.latent_dim, seed=config.seed,
                           **config.retargeting)  # fmt: skip
    dims = {h.actions.shape[1] for h in histories}
    if dims != {teacher.latent.latent_dim}:
        raise click.BadParameter(
            f"the plans act in {', '.join(map(str, sorted(dims)))} latent dimensions, the "
            f"latent space rebuilt from their plan.json in {teacher.latent.latent_dim}",
            param_hint="--plan",
        )
    return teacher


def read_plans(ctx: click.Context, plans, fields: dict[str, str], out, force: bool, every=None):
    """What a command on plan folders starts from: its configuration (``plans_config`` over
    ``every`` folder, default ``plans``) and the histories of ``plans``; None after
    ``--print-config`` printed the configuration. ``--out`` is checked first
    (``check_run_target``), before any work."""
    from npimitate.errors import checking_input
    from npimitate.experiment.plan_records import load_histories
    from npimitate.io.runfolder import check_run_target

    with checking_input():
        config, origin = plans_config(ctx, every or plans, fields)
    if ctx.params["print_config"]:
        echo_config(config)
        return None
    with checking_input():
        check_run_target(out, force)
        histories = load_histories(plans, inputs=config.policy_inputs, origin=origin)
    return config, histories


@click.command("fit-policy")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for policy_map.json.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@policy_options
@click.pass_context
def fit_policy(ctx: click.Context, out, force, plans, demo, seed, kernel, policy_inputs,
               policy_noise, policy_mean, quick, config_file, print_config) -> None:  # fmt: skip
    """Fit the GP policy s = (z1, z2, cop[, phase]) -> a = (z1', z2') on the plans' histories
    (eq. 4-8), or with the state of another --policy-inputs choice, as lift's policy stage does.

    Every holdout_every-th time step is held out; writes policy_map.json (lift's policy/
    policy_map.json): how the policy was chosen, the MAP hyperparameters, whether the restarts
    agree, and the hold-out MSE of the GP and of the linear least-squares baseline; and
    policy.nc, the policy to run again (npimitate play), with the first --plan as its nominal
    plan.
    """
    read = read_plans(ctx, plans, POLICY_FIELDS, out, force)
    if read is None:
        return  # --print-config
    config, histories = read
    from npimitate.errors import checking_input
    from npimitate.experiment.lift_report import policy_map_record
    from npimitate.experiment.lift_result import policy_settings
    from npimitate.experiment.policy_choice import policy_controller
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.stages.policy import policy_stage
    from npimitate.io.policy_file import write_policy_file
    from npimitate.io.runfolder import open_run_folder, write_json

    with checking_input():
        teacher = plans_teacher(config, histories)
    with open_run_folder(out, force=force) as folder:
        fit = policy_stage(
            histories, teacher.latent, teacher.path, RunKeys.from_seed(config.seed).policy,
            policy_settings(config), servo=config.servo, log=lambda message: None,
        )  # fmt: skip
        write_json(folder / "policy_map.json", policy_map_record(fit, teacher.latent.latent_dim))
        controller = policy_controller(
            teacher.latent, fit.policy, histories, histories[0].actions,
            margin=config.entropy_margin, threshold=config.entropy_threshold, servo=config.servo,
        )  # fmt: skip
        write_policy_file(folder / "policy.nc", fit.policy, controller, teacher.path,
                          fit.description, config.servo)  # fmt: skip
        holdout = fit.holdout_mse
        click.echo(
            f"hold-out MSE: GP {holdout['gp']:.4g}, linear {holdout['linear']:.4g} "
            f"({holdout['n_test']} held-out steps); wrote {out / 'policy_map.json'}"
        )
