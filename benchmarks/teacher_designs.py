"""How much can the built-in demonstration carry if its key postures change?  (teacher only)

    python benchmarks/teacher_designs.py --variant SPEC [--variant SPEC ...] --out FILE.json
        [--seed 0] [--masses 0,0.1,...,1.6] [--hold-masses 0,0.4,...,1.4] [--grid 5]

Each ``SPEC`` is the shipped design (``shipped``) or comma-separated changes of it:
``POSE.CHANNEL=DEGREES`` (poses and channels of ``npimitate.sim.synthetic_teacher.DESIGN`` and
``CHANNELS``), and ``arms-back``, which ends the arm track as session 20's probe did: the offer
over 3.4-4.8 s, then the arms back to the standing pose's over 5.0-6.4 s. For example
``offer.ankle=0`` offers with the hips back (docs/robot.md, "Offering with the hips back"), and
``bottom.ankle=28,bottom.pelvis=18,offer.ankle=0`` pitches the squat forward too.

For each variant, with nothing planned and no policy fitted: the variance two latent dimensions
keep, the teacher path played open loop at every mass of ``--masses`` (which masses complete the
lift, ``npimitate.experiment.completed_lifts``, and the step each run fell at), the teacher's COP
at 0 kg (its peak over control steps 40-90, the squat, and its mean over 150-200, the hold), and
the holding maps of ``npimitate.holding.lift_pose_holding`` near the deepest and the offering
pose (``--grid`` postures a side) at ``--hold-masses``: the share of the postures that hold each
mass still. What a teacher carries open loop is, in every probe of docs/robot.md, about what the
planner's plans near it carry. ``npimitate.experiment.load_teacher("builtin", design=...)`` gives
a variant's teacher to the library's functions; ``lift`` itself runs the shipped design only (the
full runs of docs/robot.md replaced ``npimitate.demonstration.DESIGN`` in a probe script), since
its run folders record the demonstration by name.

Writes ``{"variants": [{spec, seed, explained_variance, masses_kg, lifts, fail_step,
lift_range_to_kg, cop_at_0kg: {squat_peak, hold_mean}, hold_masses_kg, share_held: {pose: [per
mass]}, max_held_kg: {pose: kg}}], "seconds"}`` and prints a line per variant.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from _studies import floats, range_from_first

SQUAT_STEPS = slice(40, 90)
HOLD_STEPS = slice(150, 200)
ARMS_BACK = ((0.1, 2.0, "bottom"), (1.9, 3.6, "chest"), (3.4, 4.8, "offer"), (5.0, 6.4, "stand"))


def design_of(spec: str):
    """The ``LiftDesign`` a ``--variant`` spec names; a ``ValueError`` names a bad part."""
    from npimitate.sim.synthetic_teacher import DESIGN

    design = DESIGN
    if spec == "shipped":
        return design
    for part in spec.split(","):
        part = part.strip()
        if part == "arms-back":
            design = dataclasses.replace(design, arm_track=ARMS_BACK)
            continue
        name, _, value = part.partition("=")
        pose, _, channel = name.partition(".")
        try:
            degrees = float(value)
        except ValueError:
            degrees = None
        if degrees is None or not channel:
            raise ValueError(f"--variant: expected POSE.CHANNEL=DEGREES or arms-back, got {part!r}")
        design = design.with_channels(pose, **{channel: degrees})
    return design


def variant_record(spec: str, seed: int, masses, hold_masses, grid: int) -> dict:
    import numpy as np

    from npimitate import experiment as ex
    from npimitate.holding import lift_pose_holding

    teacher = ex.load_teacher("builtin", seed=seed, design=design_of(spec))
    result = ex.open_loop_sweep(teacher.latent, teacher.path, masses)
    lifts = ex.completed_lifts(result, teacher.latent, teacher.path)
    cop = np.asarray(result.cop)[list(masses).index(0.0)] if 0.0 in masses else None
    maps = lift_pose_holding(teacher.latent, teacher.path, hold_masses, per_axis=grid)
    share = {pose: [float(v) for v in m.held.mean(axis=0)] for pose, m in maps.items()}
    held = {
        pose: max((m for m, s in zip(hold_masses, shares, strict=True) if s > 0), default=None)
        for pose, shares in share.items()
    }
    return {
        "spec": spec,
        "seed": seed,
        "explained_variance": float(np.sum(teacher.latent.explained_variance)),
        "masses_kg": list(masses),
        "lifts": lifts,
        "fail_step": [int(s) for s in result.fail_step],
        "lift_range_to_kg": range_from_first(masses, lifts),
        "cop_at_0kg": None if cop is None else {
            "squat_peak": float(cop[SQUAT_STEPS].max()),
            "hold_mean": float(cop[HOLD_STEPS].mean()),
        },
        "hold_masses_kg": list(hold_masses),
        "share_held": share,
        "max_held_kg": held,
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variant", action="append", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--masses", default=",".join(f"{0.1 * i:.1f}" for i in range(17)))
    parser.add_argument("--hold-masses", default="0,0.4,0.6,0.8,1.0,1.2,1.4")
    parser.add_argument("--grid", type=int, default=5, help="holding-map postures a side")
    args = parser.parse_args()
    for spec in args.variant:
        design_of(spec)  # every spec is checked before the first simulation

    from npimitate.runfolder import write_json

    started = time.perf_counter()
    records = []
    for spec in args.variant:
        record = variant_record(
            spec, args.seed, floats(args.masses), floats(args.hold_masses), args.grid
        )
        records.append(record)
        marks = "".join("#" if ok else "." for ok in record["lifts"])
        print(f"{spec:>40} variance {record['explained_variance']:.3f} open loop {marks} "
              f"COP at 0 kg {record['cop_at_0kg']} held {record['max_held_kg']}",
              flush=True)  # fmt: skip
    write_json(args.out, {"variants": records, "seconds": time.perf_counter() - started})


if __name__ == "__main__":
    main()
