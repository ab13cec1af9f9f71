"""The policy's training histories read back from plan folders on disk (written by ``npimitate
plan`` or ``npimitate lift``): what ``fit-policy``, ``evaluate``, the notebooks and the studies
train on, checked as the commands check them."""

from __future__ import annotations

from npimitate.experiment.histories import History, history_from_arrays
from npimitate.io.provenance import PlanOrigin, common_origin, read_checked_plan
from npimitate.io.runfolder import require_complete
from npimitate.sim.robot import COMPLIANT


def origin_of_plans(plan_folders) -> PlanOrigin:
    """``npimitate.io.provenance.common_origin`` of the plans, each of which must lie in a complete
    run folder (``runfolder.require_complete``). Raises ``ValueError`` naming the folder or the
    field the plans disagree on."""
    for folder in plan_folders:
        require_complete(folder, "--plan")
    return common_origin(plan_folders)


def load_histories(plan_folders, *, phase: bool = False, inputs: str | None = None,
                   origin: PlanOrigin | None = None) -> list[History]:  # fmt: skip
    """``History`` objects from the folders' ``plan.nc``; ``phase`` appends the motion's phase to
    the states, ``inputs`` (a ``POLICY_INPUTS`` choice) sets their columns
    (``history_from_arrays``).

    Every folder must lie in a complete, unchanged run folder and hold a plan.json that agrees
    with its plan.nc (``provenance.read_checked_plan``), and all must share one origin
    (``origin_of_plans``); ``origin``: theirs, already checked. Raises ``ValueError`` for an
    unstable plan, which is no demonstration of the lift.
    """
    origin = origin or origin_of_plans(plan_folders)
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
