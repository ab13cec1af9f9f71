"""``npimitate fit-policy``: fit the GP policy (and the linear baseline) on planned histories."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import (
    DEFAULT_POLICY_INPUTS,
    KERNELS,
    POLICY_INPUTS,
    POLICY_NOISE_VARIANCE,
    POLICY_PRIOR_MEANS,
)
from npimitate.commands.options import SEED, mean_option, noise_option


def load_histories(plan_folders, *, phase: bool = False, inputs: str | None = None):
    """``History`` objects from folders written by ``npimitate plan`` or ``lift`` (their
    ``plan.nc``); ``phase`` appends the motion's phase to the states, ``inputs`` (a
    ``POLICY_INPUTS`` choice) sets their columns (``history_from_arrays``).

    Every folder must lie in a complete, unchanged run folder and hold a plan.json that agrees
    with its plan.nc (``provenance.read_checked_plan``), and all must share one origin
    (``provenance.common_origin``).
    """
    from npimitate.experiment.histories import history_from_arrays
    from npimitate.io.provenance import read_checked_plan
    from npimitate.sim.robot import COMPLIANT

    origin = origin_of_plans(plan_folders)
    servo = origin.servo or COMPLIANT  # the robot the plans ran on: its reset load
    histories = []
    for folder in plan_folders:
        ds = read_checked_plan(folder)
        if not int(ds.attrs["stable"]):
            raise ValueError(f"--plan {folder}: that plan is not stable; only stable plans train")
        histories.append(
            history_from_arrays(
                float(ds.attrs["mass_kg"]),
                ds["plan"].values,
                ds["history_states"].values,
                ds["initial_state"].values,
                ds["plan"].shape[1],  # the latent dimensions the plan acts in
                phase=phase,
                inputs=inputs,
                servo=servo,
            )  # fmt: skip
        )
    return histories


def origin_of_plans(plan_folders):
    """``npimitate.io.provenance.common_origin`` of the plans, each of which must lie in a complete
    run folder (``runfolder.require_complete``); a refusal is a ``--plan`` error."""
    from npimitate.io.provenance import common_origin
    from npimitate.io.runfolder import require_complete

    for folder in plan_folders:
        require_complete(folder, "--plan")
    try:
        return common_origin(plan_folders)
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
inputs_option = click.option(
    "--inputs", type=click.Choice(POLICY_INPUTS), default=DEFAULT_POLICY_INPUTS, show_default=True,
    help="The policy's state: the paper's (z1, z2, cop), with the motion's phase added, or the "
    "COP, the load the feet felt at the start and the phase (npimitate.experiment.POLICY_INPUTS).",
)  # fmt: skip


@click.command("fit-policy")
@plan_option
@click.option("--kernel", type=click.Choice(KERNELS), default="se", show_default=True,
              help="GP kernel (ARD squared exponential is the paper's eq. 5).")  # fmt: skip
@click.option("--restarts", type=int, default=2, show_default=True,
              help="Type-II MAP restarts per action dimension, then hops.")  # fmt: skip
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seeds the restarts.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for policy.json.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@inputs_option
@noise_option(str(POLICY_NOISE_VARIANCE))
@mean_option(POLICY_PRIOR_MEANS, "zero")
def fit_policy(plans, kernel, restarts, seed, out, force, inputs, policy_noise,
               policy_mean) -> None:  # fmt: skip
    """Fit the GP policy s = (z1, z2, cop[, phase]) -> a = (z1', z2') on the plans' histories
    (eq. 4-8), or with the state of another --inputs choice.

    Every 5th time step is held out; writes policy.json with the MAP hyperparameters, whether the
    restarts agree, and the hold-out MSE of the GP and of the linear least-squares baseline.
    """
    from npimitate.experiment.policy_choice import fit_policies, noise_variances
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.io.runfolder import open_run_folder, write_json

    if policy_noise == "select":
        raise click.BadParameter(
            "'select' runs the policy on the robot; use `npimitate evaluate` or `lift`",
            param_hint="--policy-noise",
        )
    from npimitate.errors import checking_input

    with checking_input():
        histories = load_histories(plans, inputs=inputs)
    with open_run_folder(out, force=force) as folder:
        gp, _, holdout = fit_policies(
            histories, kernel=kernel, key=RunKeys.from_seed(seed).policy, restarts=restarts,
            noise=policy_noise,
            prior_mean=policy_mean,
        )  # fmt: skip
        summary = {
            "trained_on_kg": [h.mass_kg for h in histories],
            "kernel": kernel,
            "inputs": inputs,
            "prior_mean": policy_mean,
            "noise": policy_noise,
            "noise_variance": noise_variances(gp),
            "restarts_agree": bool(gp.restarts_agree),
            "optimisation": [r.to_dict() for r in gp.restarts],
            "hyperparameters": [
                {k: v.tolist() for k, v in h.items()} for h in gp.hyperparameters
            ],
            "holdout_mse": holdout,
        }
        write_json(folder / "policy.json", summary)
        click.echo(
            f"hold-out MSE: GP {holdout['gp']:.4g}, linear {holdout['linear']:.4g} "
            f"({holdout['n_test']} held-out steps); wrote {out / 'policy.json'}"
        )
