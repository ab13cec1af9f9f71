"""Do blends of a run's two training plans lift?  Are the histories the policy's limit, or is it?

    python benchmarks/plan_blends.py --run RUN [--run RUN2 ...] --out FILE.json
        [--masses 0,0.1,...,1.2] [--weights -0.2,-0.1,...,1.4] [--figure FILE.png]

Each ``RUN`` is a folder written by ``npimitate lift`` with two training masses m0 < m1; nothing
is re-planned and no policy is fitted. With p0 and p1 the two training plans (latent actions),
the blend of weight w is the latent plan ``(1 - w) p0 + w p1`` (w = 0: the lighter plan, 1: the
heavier, outside [0, 1]: extrapolated), decoded and executed open loop on the run's robot:

- at every mass of ``--masses`` for every weight of ``--weights``: which blends complete the lift
  (``npimitate.experiment.completed_lifts``) at which masses;
- at each mass m, the blend of the weight in proportion to the mass, w = (m - m0) / (m1 - m0):
  what a policy that interpolates its two histories by the load would do, open loop.

A GP policy generalises by interpolating its histories. Where the proportional blends lift every
mass between the training masses, a policy that fails there fails on its own account, not for
want of a motion between its histories that would do.

Writes ``{"runs": [{run, seed, trained_on_kg, masses_kg, weights, lifts: [per weight [per
mass]], lighter_range_to_kg, heavier_range_to_kg, proportional_lifts, proportional_range_to_kg,
plan_distance_rms, policy_range_kg}], "seconds"}`` (ranges: the contiguous run of lifted masses
from the first swept mass, ``null`` if that one fails; ``policy_range_kg``: the run's own
``report.json`` ``policy.stable_range_kg``), prints each run's grid (``#`` lifted, ``.`` not)
and, with ``--figure``, draws the grids.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _studies import floats, range_from_first


def blend_record(run: Path, masses: list[float], weights: list[float]) -> dict:
    """The blend grid and the proportional blends of one lift run folder."""
    import numpy as np

    from npimitate import experiment as ex
    from npimitate.commands.fit_policy import load_histories
    from npimitate.provenance import lift_run_origin
    from npimitate.sim.robot import modelled_servo_gains, servo_gains_in_effect
    from npimitate.sim.rollout import rollout

    origin = lift_run_origin(run)
    trained = origin["trained_on_kg"]
    if len(trained) != 2:
        raise ValueError(f"{run}: expected two training masses, got {trained}")
    teacher = ex.load_teacher(origin["demo"], seed=origin["seed"], **origin["retargeting"])
    lighter, heavier = sorted(
        load_histories(origin["plan_folders"], latent_dim=2, phase=True), key=lambda h: h.mass_kg
    )
    p0, p1 = lighter.actions, heavier.actions

    def lifted(plans, at_masses) -> list[bool]:
        targets = np.asarray(teacher.latent.decode(plans.reshape(-1, plans.shape[-1])))
        result = rollout(targets.reshape(plans.shape[:2] + (-1,)), np.asarray(at_masses))
        return [bool(v) for v in ex.completed_lifts(result, teacher.latent, teacher.path)]

    with servo_gains_in_effect(origin["servo"] or modelled_servo_gains()):
        grid = []
        for w in weights:
            plan = (1.0 - w) * p0 + w * p1
            grid.append(lifted(np.broadcast_to(plan, (len(masses),) + plan.shape).copy(), masses))
        proportional_weights = [
            (m - lighter.mass_kg) / (heavier.mass_kg - lighter.mass_kg) for m in masses
        ]
        proportional = lifted(
            np.stack([(1.0 - w) * p0 + w * p1 for w in proportional_weights]), masses
        )

    def row_range(w: float) -> float | None:
        return range_from_first(masses, grid[weights.index(w)]) if w in weights else None

    return {
        "run": str(run),
        "seed": origin["seed"],
        "trained_on_kg": [lighter.mass_kg, heavier.mass_kg],
        "masses_kg": masses,
        "weights": weights,
        "lifts": grid,
        "lighter_range_to_kg": row_range(0.0),
        "heavier_range_to_kg": row_range(1.0),
        "proportional_weights": proportional_weights,
        "proportional_lifts": proportional,
        "proportional_range_to_kg": range_from_first(masses, proportional),
        "plan_distance_rms": float(np.sqrt(np.mean(np.sum((p1 - p0) ** 2, axis=1)))),
        "policy_range_kg": origin["report"]["policy"].get("stable_range_kg"),
    }


def draw(records: list[dict], path: Path) -> None:
    """One panel per run: blend weight (rows) against mass (columns), lifted cells filled, the
    blend in proportion to the mass marked (a dot where it lifts, a cross where it does not)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from npimitate.runfolder import atomic_path

    cols = min(5, len(records))
    rows = -(-len(records) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.4 * cols, 2.4 * rows), squeeze=False,
                             sharex=True, sharey=True)  # fmt: skip
    for ax in axes.flat[len(records) :]:
        ax.axis("off")
    for ax, record in zip(axes.flat, records, strict=False):
        masses, weights = np.array(record["masses_kg"]), np.array(record["weights"])
        ax.pcolormesh(masses, weights, np.array(record["lifts"], float), cmap="Greens",
                      vmin=-0.3, vmax=1.0, shading="nearest")  # fmt: skip
        ok = np.array(record["proportional_lifts"])
        w = np.array(record["proportional_weights"])
        ax.plot(masses[ok], w[ok], "k.", ms=4)
        ax.plot(masses[~ok], w[~ok], "rx", ms=4)
        ax.set_title(f"{Path(record['run']).name} (seed {record['seed']})", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("mass (kg)")
    for ax in axes[:, 0]:
        ax.set_ylabel("blend weight w")
    fig.suptitle(
        "Blends (1-w) p_light + w p_heavy, open loop: dark lifts\n"
        "dots: w in proportion to the mass (x: no lift)",
        fontsize=9,
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="append", required=True, type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--masses", default=",".join(f"{0.1 * i:.1f}" for i in range(13)))
    parser.add_argument("--weights", default=",".join(f"{0.1 * i:.1f}" for i in range(-2, 15)))
    parser.add_argument("--figure", type=Path, help="a PNG of every run's grid")
    args = parser.parse_args()
    masses, weights = floats(args.masses), floats(args.weights)
    if not masses or not weights:
        parser.error("--masses and --weights must each name at least one value")

    from npimitate.runfolder import write_json

    started = time.perf_counter()
    records = []
    for run in args.run:
        record = blend_record(run, masses, weights)
        records.append(record)
        for w, lifts in zip(weights, record["lifts"], strict=True):
            print(f"{run.name:>20} w={w:5.2f} {''.join('#' if ok else '.' for ok in lifts)}")
        marks = "".join("#" if ok else "." for ok in record["proportional_lifts"])
        print(f"{run.name:>20} seed {record['seed']} proportional {marks}; lighter plan to "
              f"{record['lighter_range_to_kg']} kg, heavier to {record['heavier_range_to_kg']} kg, "
              f"proportional blend to {record['proportional_range_to_kg']} kg; the run's policy "
              f"{record['policy_range_kg']}", flush=True)  # fmt: skip
    write_json(args.out, {"runs": records, "seconds": time.perf_counter() - started})
    if args.figure:
        draw(records, args.figure)


if __name__ == "__main__":
    main()
