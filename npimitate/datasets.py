"""The netCDF datasets of a run folder: the teacher path and its latent space
(``latent_path.nc``, which ``npimitate demo`` and ``npimitate lift`` write) and the evaluation
sweeps (``lift``'s ``evaluation.nc``)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from npimitate.sim.joints import JOINT_NAMES


def latent_dataset(demo, latent, z):
    """The teacher path and its latent space as an ``xarray.Dataset``."""
    t = np.arange(demo.frames) * demo.dt
    latent_names = [f"z{i + 1}" for i in range(latent.latent_dim)]
    return xr.Dataset(
        {
            "z": (("time", "latent"), np.asarray(z)),
            "joint_angles": (("time", "joint"), np.asarray(demo.joint_angles)),
            "mean": (("joint",), np.asarray(latent.mean)),
            "components": (("joint", "latent"), np.asarray(latent.components)),
            "explained_variance": (("latent",), np.asarray(latent.explained_variance)),
        },
        coords={"time": t, "joint": list(JOINT_NAMES), "latent": latent_names},
        attrs={
            "source": str(demo.source),
            "synthetic": int(demo.synthetic),
            "noise_variance": float(latent.noise_variance),
            "control_dt_s": float(demo.dt),
            "description": "teacher path e_1:T in the PPCA latent posture space (Grimes & Rao "
            "2008, section II-B)",
        },
    )


def evaluation_dataset(
    masses, open_loop, policy_results, open_ok, policy_ok, policy_gated, heavier, heavier_result,
) -> xr.Dataset:  # fmt: skip
    """``evaluation.nc``: joint angles and sensor traces of every sweep, per mass, and the steps at
    which the policy's entropy gate fell back to the nominal plan. ``open_loop``: the nominal
    plan's sweep (a ``RolloutResult`` over ``masses``); ``policy_results``: the policy's, one
    one-mass ``RolloutResult`` per mass; ``open_ok``, ``policy_ok``: the lifts completed;
    ``policy_gated (masses, T)``; ``heavier`` (its ``open_loop_record``) and ``heavier_result``:
    the heaviest training plan's sweep, None where there is no heavier training plan."""
    fields = {
        "joint_angles": ("mass", "time", "joint"),
        "cop": ("mass", "time"),
        "pitch_rate": ("mass", "time"),
        "failed": ("mass",),
        "fail_step": ("mass",),
    }
    data = {}
    for field, dims in fields.items():
        data[f"open_loop_{field}"] = (dims, np.asarray(getattr(open_loop, field)))
        rows = [getattr(r, field) for r in policy_results]  # one row per mass
        data[f"policy_{field}"] = (dims, np.concatenate(rows))
        if heavier_result is not None:
            data[f"heavier_plan_{field}"] = (dims, np.asarray(getattr(heavier_result, field)))
    data["open_loop_completed_lift"] = ("mass", np.asarray(open_ok, dtype=bool))
    data["policy_completed_lift"] = ("mass", np.asarray(policy_ok, dtype=bool))
    data["policy_gated"] = (("mass", "time"), np.asarray(policy_gated, dtype=bool))
    if heavier is not None:
        data["heavier_plan_completed_lift"] = ("mass", np.asarray(heavier["stable"], bool))
    return xr.Dataset(
        data,
        coords={"mass": np.asarray(masses, dtype=float), "joint": list(JOINT_NAMES)},
        attrs={"description": "open-loop 0 kg plan, open-loop heaviest training plan "
               "(heavier_plan_*) and closed-loop GP policy, per mass (kg); cop in [-1, 1] "
               "(heel to toe), pitch_rate in rad/s, joint angles in rad; "
               "fail_step -1: no fall; policy_gated: the entropy gate handed that step to "
               "the nominal 0 kg plan"},
    )  # fmt: skip
