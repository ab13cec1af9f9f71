"""Plan folders for command tests, written without simulation."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from npimitate.io.runfolder import MANIFEST, MANIFEST_SCHEMA, manifest_files
from npimitate.sim.robot import COMPLIANT

ORIGIN = {
    "demo": "synthetic",
    "demo_sha256": None,
    "seed": 0,
    "balance": {"limit": None, "frames": 0, "max_lean_rad": 0.0},
    "pace": {"speed_limit_rad_s": 2.5, "time_scale": 1.0},
    "robot": COMPLIANT.as_dict(),
}
"""What ``plan.json`` records of a plan of the synthetic lift, seed 0, on the compliant robot."""


def summary(mass_kg=0.0, stable=True, origin=None, **changes) -> dict:
    """A ``plan.json`` record: the plan's mass and stability, ``origin`` (default ``ORIGIN``)
    and ``changes``."""
    return {"mass_kg": float(mass_kg), "stable": bool(stable),
            **(ORIGIN if origin is None else origin), **changes}  # fmt: skip


def rewrite_summary(folder, **changes) -> None:
    """Change keys of a plan folder's ``plan.json`` and rewrite its manifest too, as someone who
    edits both would: what is left to refuse the edit is the reader's check of the keys."""
    path = folder / "plan.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))
    mark_complete(folder)


def mark_complete(folder) -> None:
    """Give ``folder`` the manifest of a run folder that was written to the end."""
    (folder / MANIFEST).write_text(
        json.dumps({"schema": MANIFEST_SCHEMA, "status": "complete",
                    "files": manifest_files(folder)})
    )


def write_fake_plan(folder, *, mass_kg=0.0, stable=True, steps=20, origin=None):
    """A complete plan folder holding a ``plan.nc`` with the fields ``npimitate plan`` writes
    (random numbers) and ``plan.json`` with ``origin`` (default ``ORIGIN``): enough for the
    commands to read it, with no simulation."""
    rng = np.random.default_rng(0)
    folder.mkdir(parents=True)
    xr.Dataset(
        {
            "plan": (("time", "latent_dim"), rng.normal(size=(steps, 2))),
            "history_states": (("time", "state"), rng.normal(size=(steps, 4))),
            "initial_state": (("state",), np.zeros(4)),
        },
        attrs={"mass_kg": float(mass_kg), "stable": int(stable)},
    ).to_netcdf(folder / "plan.nc", engine="h5netcdf")
    (folder / "plan.json").write_text(json.dumps(summary(mass_kg, stable, origin)))
    mark_complete(folder)
    return folder
