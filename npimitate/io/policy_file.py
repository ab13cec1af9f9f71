"""A fitted policy as a self-contained file, ``policy.nc``: everything its controller needs to run
it again, closed loop, without refitting (``lift`` writes ``policy/policy.nc``, ``fit-policy``
its ``--out/policy.nc``; ``npimitate play`` reads one).

The file is netCDF (xarray, h5netcdf), never a pickle. It holds, per action dimension, the GP
conditioned on its training data exactly as fitted: the standardised training states ``X``, the
Cholesky factor ``chol`` and ``alpha`` (``npimitate.models.gp.GPPosterior``), the constant mean,
the noise and the type-II MAP hyperparameters; the state and action standardisation and the
prior mean; the latent posture space (``LatentSpace``) that encodes the joint encoders and decodes
the actions; the teacher's latent path (the lift test's reference, ``lift_completed``); the
nominal plan the entropy gate falls back to and the gate's threshold; the
state's inputs, the COP filter, the phase steps and the rest load; the servos of the robot it
was fitted on; and how it was made (``policy_description``).

Its ``format`` is ``POLICY_FORMAT``, and ``sha256`` is the hash of every array and every other
attribute: a file of another format or one whose content does not match its hash is refused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import jax.numpy as jnp
import numpy as np
import xarray as xr

from npimitate.inference.policy_gp import GPPolicyFit, Standardizer
from npimitate.models.gp import GPPosterior, fill_kernel
from npimitate.models.kernels import kernel_prior
from npimitate.models.posture import LatentSpace
from npimitate.sim.robot import ServoProfile

POLICY_FORMAT = "npimitate.policy/1"
_LATENT_FIELDS = ("mean", "components", "noise_variance", "explained_variance", "lower", "upper")


@dataclasses.dataclass(frozen=True)
class PolicyFile:
    """What ``read_policy_file`` returns: the fitted GP policy and its controller's settings
    (``npimitate.experiment.controller.PolicyController``'s arguments of the same names)."""

    fit: GPPolicyFit
    latent: LatentSpace
    teacher: np.ndarray
    nominal_actions: np.ndarray
    entropy_threshold: float | None
    cop_filter: float | None
    phase_steps: int | None
    features: tuple[str, ...]
    rest_force_n: float | None
    servo: ServoProfile
    description: dict


def _digest(ds: xr.Dataset) -> str:
    """SHA-256 of every variable (name, dtype, shape, bytes) and every attribute but ``sha256``."""
    h = hashlib.sha256()
    for name in sorted(ds.variables):
        values = np.ascontiguousarray(ds[name].values)
        h.update(f"{name}|{values.dtype.str}|{values.shape}|".encode())
        h.update(values.tobytes())
    attrs = {k: str(v) for k, v in ds.attrs.items() if k != "sha256"}  # as netCDF reads them
    h.update(json.dumps(attrs, sort_keys=True).encode())
    return h.hexdigest()


def policy_dataset(fit: GPPolicyFit, controller, teacher: np.ndarray, description: dict,
                   servo: ServoProfile) -> xr.Dataset:  # fmt: skip
    """The file's dataset of a fitted policy, its ``controller`` (a ``PolicyController``) and the
    ``teacher (T, d)`` latent path."""
    if not all(isinstance(p, GPPosterior) for p in fit.posteriors):
        raise ValueError("a policy file holds an exact GP policy (fit_gp_policy), not a sparse one")
    data, sites = {}, []
    for j, (post, hypers) in enumerate(zip(fit.posteriors, fit.hyperparameters, strict=True)):
        data[f"X_{j}"] = ((f"n_{j}", "state"), np.asarray(post.X))
        data[f"chol_{j}"] = ((f"n_{j}", f"n_{j}b"), np.asarray(post.chol))
        data[f"alpha_{j}"] = ((f"n_{j}",), np.asarray(post.alpha))
        data[f"gp_mean_{j}"] = ((), np.asarray(post.mean, dtype=float))
        data[f"gp_noise_{j}"] = ((), np.asarray(post.noise_variance, dtype=float))
        for k, (site, value) in enumerate(sorted(hypers.items())):
            value = np.asarray(value, dtype=float)
            data[f"hyper_{j}_{k}"] = (tuple(f"hyper_{j}_{k}_{i}" for i in range(value.ndim)),
                                      value)  # fmt: skip
            sites.append([j, k, site])
    for name, scaler in (("state", fit.state_scaler), ("action", fit.action_scaler)):
        data[f"{name}_scaler_mean"] = ((f"{name}_dim",), np.asarray(scaler.mean, dtype=float))
        data[f"{name}_scaler_scale"] = ((f"{name}_dim",), np.asarray(scaler.scale, dtype=float))
    latent = controller.latent_space
    for name in _LATENT_FIELDS:
        value = np.asarray(getattr(latent, name), dtype=float)
        data[f"latent_{name}"] = (tuple(f"latent_{name}_{i}" for i in range(value.ndim)), value)
    if latent.encoder is not None:
        data["latent_encoder"] = (("latent", "joint"), np.asarray(latent.encoder, dtype=float))
    data["nominal_actions"] = (("time", "action_dim"), np.asarray(controller.nominal_actions))
    data["teacher"] = (("teacher_time", "latent"), np.asarray(teacher, dtype=float))
    optional = {"entropy_threshold": controller.entropy_threshold,
                "cop_filter": controller.cop_filter, "phase_steps": controller.phase_steps,
                "rest_force_n": controller.rest_force_n}  # fmt: skip
    ds = xr.Dataset(
        data,
        attrs={
            "format": POLICY_FORMAT,
            "kernel": description["kernel"],
            "prior_mean": fit.prior_mean,
            "hyperparameter_sites": json.dumps(sites),
            "latent_added_axes": int(latent.added_axes),
            "features": json.dumps(list(controller.features)),
            "settings": json.dumps({k: None if v is None else float(v)
                                    for k, v in optional.items()}),  # fmt: skip
            "servo": json.dumps(dataclasses.asdict(servo)),
            "description": json.dumps(description, default=float),
        },
    )
    ds.attrs["sha256"] = _digest(ds)
    return ds


def read_policy_file(path: str | os.PathLike) -> PolicyFile:
    """The ``PolicyFile`` of ``policy.nc``.

    Raises:
        ValueError: the file is not a policy file of ``POLICY_FORMAT``, or its content does not
            match its ``sha256`` (the message names the file).
    """
    from npimitate.io.plan_io import load_netcdf

    ds = load_netcdf(path, "policy file")
    found = ds.attrs.get("format")
    if found != POLICY_FORMAT:
        raise ValueError(f"{path}: not a policy file of format {POLICY_FORMAT} (found {found!r})")
    if ds.attrs.get("sha256") != _digest(ds):
        raise ValueError(f"{path}: its content does not match its sha256: the file was changed")
    try:
        return _policy_of(ds)
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: a malformed policy file ({err})") from None


def _policy_of(ds: xr.Dataset) -> PolicyFile:
    attrs = ds.attrs

    def values(name):
        return np.asarray(ds[name].values, dtype=float)

    state_scaler = Standardizer(values("state_scaler_mean"), values("state_scaler_scale"))
    action_scaler = Standardizer(values("action_scaler_mean"), values("action_scaler_scale"))
    template = kernel_prior(attrs["kernel"], state_scaler.mean.shape[0])
    d_a = action_scaler.mean.shape[0]
    hypers = [{} for _ in range(d_a)]
    for j, k, site in json.loads(attrs["hyperparameter_sites"]):
        hypers[j][site] = values(f"hyper_{j}_{k}")
    posteriors = tuple(
        GPPosterior(
            fill_kernel(template, hypers[j]), jnp.asarray(values(f"gp_noise_{j}")),
            jnp.asarray(values(f"X_{j}")), jnp.asarray(values(f"gp_mean_{j}")),
            jnp.asarray(values(f"chol_{j}")), jnp.asarray(values(f"alpha_{j}")),
        )  # fmt: skip
        for j in range(d_a)
    )
    noise = float(posteriors[0].noise_variance)
    fit = GPPolicyFit(state_scaler, action_scaler, template, noise, tuple(hypers), posteriors, (),
                      attrs["prior_mean"])  # fmt: skip
    latent = LatentSpace(
        *(jnp.asarray(values(f"latent_{name}")) for name in _LATENT_FIELDS),
        encoder=jnp.asarray(values("latent_encoder")) if "latent_encoder" in ds else None,
        added_axes=int(attrs["latent_added_axes"]),
    )  # fmt: skip
    settings = json.loads(attrs["settings"])
    return PolicyFile(
        fit=fit, latent=latent, teacher=values("teacher"),
        nominal_actions=values("nominal_actions"),
        entropy_threshold=settings["entropy_threshold"], cop_filter=settings["cop_filter"],
        phase_steps=None if settings["phase_steps"] is None else int(settings["phase_steps"]),
        features=tuple(json.loads(attrs["features"])), rest_force_n=settings["rest_force_n"],
        servo=ServoProfile(**json.loads(attrs["servo"])),
        description=json.loads(attrs["description"]),
    )  # fmt: skip


def write_policy_file(path: str | os.PathLike, fit: GPPolicyFit, controller, teacher: np.ndarray,
                      description: dict, servo: ServoProfile) -> None:  # fmt: skip
    """Write ``policy_dataset`` to ``path`` (atomically: a file appears only whole)."""
    from npimitate.io.runfolder import atomic_path

    ds = policy_dataset(fit, controller, teacher, description, servo)
    with atomic_path(path) as tmp:
        ds.to_netcdf(str(tmp), engine="h5netcdf")
