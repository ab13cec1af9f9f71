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


def qpos_of(states: np.ndarray) -> np.ndarray:
    """MuJoCo's ``qpos`` (the free base's position and quaternion, then every joint) of full
    physics states ``(..., nstate)`` (``mjSTATE_FULLPHYSICS``: time, qpos, qvel, ...)."""
    from npimitate.sim.lift_task import shared_model
    from npimitate.sim.robot import COMPLIANT

    _, kin = shared_model(COMPLIANT)
    return np.asarray(states)[..., kin.qpos_start : kin.qpos_start + kin.nq]


def evaluation_dataset(sweeps) -> xr.Dataset:
    """``evaluation.nc`` of ``npimitate.experiment.sweeps.MassSweeps``: joint angles and sensor
    traces of every sweep, per mass, the lifts each completed, and the steps at which the policy's
    entropy gate fell back to the nominal plan (``heavier_plan_*`` only where a heavier training
    plan was swept)."""
    fields = {
        "joint_angles": ("mass", "time", "joint"),
        "cop": ("mass", "time"),
        "pitch_rate": ("mass", "time"),
        "failed": ("mass",),
        "fail_step": ("mass",),
    }
    swept = {"open_loop": (sweeps.open_loop, sweeps.open_loop_lifted),
             "policy": (sweeps.policy, sweeps.policy_lifted)}  # fmt: skip
    if sweeps.heavier is not None:
        swept["heavier_plan"] = (sweeps.heavier, sweeps.heavier_lifted)
    data = {}
    for name, (result, lifted) in swept.items():
        for field, dims in fields.items():
            data[f"{name}_{field}"] = (dims, np.asarray(getattr(result, field)))
        data[f"{name}_completed_lift"] = ("mass", np.asarray(lifted, dtype=bool))
        if result.states is not None:  # MuJoCo's qpos: the whole body, to replay a lift
            data[f"{name}_qpos"] = (("mass", "time", "qpos"), qpos_of(result.states))
    data["policy_gated"] = (("mass", "time"), np.asarray(sweeps.gated, dtype=bool))
    masses = sweeps.masses_kg
    return xr.Dataset(
        data,
        coords={"mass": np.asarray(masses, dtype=float), "joint": list(JOINT_NAMES)},
        attrs={"description": "open-loop 0 kg plan, open-loop heaviest training plan "
               "(heavier_plan_*) and closed-loop GP policy, per mass (kg); cop in [-1, 1] "
               "(heel to toe), pitch_rate in rad/s, joint angles in rad; "
               "fail_step -1: no fall; policy_gated: the entropy gate handed that step to "
               "the nominal 0 kg plan; *_qpos: MuJoCo's qpos after each step (mj_forward of it "
               "redraws the robot)"},
    )  # fmt: skip
