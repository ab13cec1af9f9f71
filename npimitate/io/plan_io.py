"""Write and read a planning result as netCDF (xarray + h5netcdf): never pickle.

A plan folder holds

* ``plan.nc``: the plan ``a_{1:T}`` and its history ``H = (a_{1:T}, s_{1:T})`` (the observed
  states of its execution), the teacher path, the initial state, the model's predicted mean and
  variance for the plan; attributes ``mass_kg``, ``stable``, ``reason``, ``seconds``.
* ``trials.nc``: every rollout of the planning loop (exploration and executed plans): actions,
  observed states, joint angles, whether and when it failed, and the model's prediction.
* ``plan_posterior.nc``: ArviZ ``InferenceData`` of the low-rank SVI plan posterior (when stable).
* ``plan.json``: the plan's metrics and what it was made from (``write_plan_folder``;
  ``npimitate.io.provenance`` reads it back).

Every file is written to a temporary name in the same folder and renamed into place
(``npimitate.io.runfolder.atomic_path``).
"""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from npimitate.inference.planning_result import TrialRecord
from npimitate.inference.svi import plan_inference_data
from npimitate.io.runfolder import atomic_path, write_json
from npimitate.models.dynamics import state_names


def mass_tag(mass: float) -> str:
    """A mass as it appears in folder and file names: 0.5 -> ``0p50``."""
    return f"{mass:.2f}".replace(".", "p")


def lift_plan_folder(run: str | os.PathLike, mass: float) -> Path:
    """The folder of the plan for ``mass`` kg in the ``npimitate lift`` run folder ``run``."""
    return Path(run) / "plans" / f"{mass_tag(mass)}kg"


PLAN_FILE = "plan.nc"
TRIALS_FILE = "trials.nc"
POSTERIOR_FILE = "plan_posterior.nc"
SUMMARY_FILE = "plan.json"
def _write(dataset: xr.Dataset, path: Path) -> Path:
    with atomic_path(path) as tmp:
        dataset.to_netcdf(tmp, engine="h5netcdf")
    return path


def plan_dataset(result) -> xr.Dataset:
    """The plan, its history and the model's prediction as an ``xr.Dataset``."""
    final = result.final_trial
    d_a = result.plan.shape[1]
    coords = {
        "time": np.arange(result.plan.shape[0]),
        "latent_dim": [f"z{i + 1}" for i in range(d_a)],
        "state": list(state_names(d_a)),
    }
    return xr.Dataset(
        {
            "plan": (("time", "latent_dim"), result.plan),
            "history_states": (("time", "state"), result.history_states),
            "teacher": (("time", "latent_dim"), result.teacher),
            "initial_state": (("state",), result.initial_state),
            "predicted_mean": (("time", "state"), final.predicted_mean),
            "predicted_var": (("time", "state"), final.predicted_var),
        },
        coords=coords,
        attrs={
            "mass_kg": float(result.mass_kg),
            "stable": int(result.stable),
            "reason": result.reason,
            "seconds": float(result.seconds),
            "fail_step": int(final.fail_step),
        },
    )


def trials_dataset(result) -> xr.Dataset:
    """All rollouts of the planning loop as an ``xr.Dataset`` over ``trial``."""
    trials = result.trials
    d_a = trials[0].actions.shape[1]
    return xr.Dataset(
        {
            "kind": (("trial",), np.array([t.kind for t in trials], dtype=object)),
            "actions": (("trial", "time", "latent_dim"), np.stack([t.actions for t in trials])),
            "states": (("trial", "time", "state"), np.stack([t.states for t in trials])),
            "joint_angles": (
                ("trial", "time", "joint"),
                np.stack([t.joint_angles for t in trials]),
            ),
            "failed": (("trial",), np.array([t.failed for t in trials], dtype=np.int8)),
            "fail_step": (("trial",), np.array([t.fail_step for t in trials], dtype=np.int64)),
            "predicted_mean": (
                ("trial", "time", "state"),
                np.stack([t.predicted_mean for t in trials]),
            ),
            "predicted_var": (
                ("trial", "time", "state"),
                np.stack([t.predicted_var for t in trials]),
            ),
        },
        coords={
            "trial": np.arange(len(trials)),
            "time": np.arange(trials[0].actions.shape[0]),
            "latent_dim": [f"z{i + 1}" for i in range(d_a)],
            "state": list(state_names(d_a)),
        },
        attrs={
            "mass_kg": float(result.mass_kg),
            # the static holds that learned the lean prior (``inference.balance``) before these
            "balance_holds": 0 if result.balance is None else result.balance.holds,
            "balance_tipped": 0 if result.balance is None else result.balance.tipped,
        },
    )


def write_planning_result(folder: str | os.PathLike, result) -> dict[str, Path]:
    """Write ``plan.nc``, ``trials.nc`` and (if any) ``plan_posterior.nc`` into ``folder``.

    Args:
        folder: an existing folder (see ``npimitate.io.runfolder.open_run_folder``).
        result: ``npimitate.inference.planning.PlanningResult``.

    Returns:
        file role -> path written.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"plan folder {folder} does not exist or is not a folder")
    written = {
        "plan": _write(plan_dataset(result), folder / PLAN_FILE),
        "trials": _write(trials_dataset(result), folder / TRIALS_FILE),
    }
    if result.posterior is not None:
        idata = plan_inference_data(result.posterior)
        with atomic_path(folder / POSTERIOR_FILE) as tmp:
            idata.to_netcdf(str(tmp), engine="h5netcdf")
        written["posterior"] = folder / POSTERIOR_FILE
    return written


def write_plan_folder(folder: str | os.PathLike, run, *, attempts: int, origin: dict) -> None:
    """Write one plan folder, as ``npimitate plan`` and each of ``lift``'s ``plans/`` hold it:
    the planning result's files (``write_planning_result``) and ``plan.json``, its metrics with
    whether it did the lift, its attempt (``PlanningRun.attempt``), the planning runs made for
    its mass (``attempts``) and ``origin`` (``npimitate.io.provenance.plan_origin_record``: what the
    plan was made from, so that ``npimitate evaluate`` can rebuild it).

    Args:
        folder: created if missing.
        run: ``npimitate.experiment.planning_runs.PlanningRun``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_planning_result(folder, run.result)
    write_json(
        folder / SUMMARY_FILE,
        {**run.result.metrics(), "completes_lift": run.completes_lift, **origin,
         "attempt": run.attempt, "attempts": attempts,
         "reason": run.result.reason},
    )  # fmt: skip


# What HDF5 raises for a damaged file depends on where the damage is: OSError for a bad
# signature, KeyError for a bad metadata checksum, ValueError or RuntimeError inside a variable.
DAMAGED_FILE_ERRORS = (OSError, KeyError, ValueError, RuntimeError, TypeError, IndexError)


def load_netcdf(path: str | os.PathLike, what: str, reader=None):
    """The netCDF file ``path`` loaded into memory (``xr.Dataset``, or what ``reader(path)``
    returns): a damaged file is a ``ValueError`` of one line naming it and ``what`` it should
    be, never a traceback from HDF5."""
    def read(p):
        with xr.open_dataset(p, engine="h5netcdf") as ds:
            return ds.load()

    # h5netcdf's half-opened file object fails again in its finaliser when it is collected,
    # which Python would print as an "Exception ignored" traceback: not for this reader
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None
    try:
        try:
            return (reader or read)(path)
        except DAMAGED_FILE_ERRORS as exc:
            detail = " ".join(str(exc).split())[:200]
        gc.collect()
    finally:
        sys.unraisablehook = hook
    raise ValueError(f"{path} is not a readable {what} ({detail})")


PLAN_VARIABLES = ("plan", "history_states", "initial_state")
PLAN_ATTRS = ("mass_kg", "stable")


def read_plan(folder: str | os.PathLike) -> xr.Dataset:
    """``plan.nc`` of a plan folder, loaded into memory.

    Raises:
        FileNotFoundError: the folder has no ``plan.nc``.
        ValueError: ``plan.nc`` is not a readable netCDF file, or lacks a variable or attribute
            that ``npimitate plan`` writes (``PLAN_VARIABLES``, ``PLAN_ATTRS``).
    """
    path = Path(folder) / PLAN_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {PLAN_FILE} in {folder}; run `npimitate plan` first")
    ds = load_netcdf(path, "plan file")
    missing = [v for v in PLAN_VARIABLES if v not in ds.variables]
    missing += [f"attribute {a}" for a in PLAN_ATTRS if a not in ds.attrs]
    if missing:
        raise ValueError(
            f"{path} is not a plan file written by `npimitate plan`: no {', '.join(missing)}"
        )
    mass = ds.attrs["mass_kg"]
    if not (np.ndim(mass) == 0 and np.isfinite(float(mass)) and float(mass) >= 0):
        raise ValueError(f"{path}: mass_kg: expected a finite mass >= 0 kg, got {mass!r}")
    for name in ("plan", "initial_state"):
        if not np.all(np.isfinite(ds[name].values)):
            raise ValueError(f"{path}: {name}: expected finite values, got NaN or inf")
    return ds


def read_trials(folder: str | os.PathLike) -> xr.Dataset:
    """``trials.nc`` of a plan folder, loaded into memory."""
    path = Path(folder) / TRIALS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {TRIALS_FILE} in {folder}; run `npimitate plan` first")
    return load_netcdf(path, "trials file")


def read_trial_records(folder: str | os.PathLike) -> list[TrialRecord]:
    """The planning loop's rollouts of a plan folder's ``trials.nc`` as ``TrialRecord`` objects,
    in order (what the planner saw: a study of its dynamics model refits from them). How each
    plan's MAP ended is not in the file: ``map_converged`` None."""
    ds = read_trials(folder)
    return [
        TrialRecord(
            index=int(i), kind=str(ds["kind"].values[i]),
            actions=ds["actions"].values[i], states=ds["states"].values[i],
            joint_angles=ds["joint_angles"].values[i], failed=bool(ds["failed"].values[i]),
            fail_step=int(ds["fail_step"].values[i]),
            predicted_mean=ds["predicted_mean"].values[i],
            predicted_var=ds["predicted_var"].values[i],
        )  # fmt: skip
        for i in range(ds.sizes["trial"])
    ]


def read_history(folder: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, float]:
    """The history H of a plan folder: ``actions (T, d_a)``, ``states (T, d_s)``, ``mass_kg``."""
    ds = read_plan(folder)
    return ds["plan"].values, ds["history_states"].values, float(ds.attrs["mass_kg"])


def read_plan_posterior(folder: str | os.PathLike):
    """``plan_posterior.nc`` as ArviZ ``InferenceData``."""
    import arviz as az

    path = Path(folder) / POSTERIOR_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {POSTERIOR_FILE} in {folder} (only stable plans have one)")
    return load_netcdf(path, "plan posterior", reader=lambda p: az.from_netcdf(str(p),
                                                                               engine="h5netcdf"))
