"""Study: does the planner balance the recorded lift by itself, given a lean of the legs?

The recorded pick-up clip, retargeted without its balancing step, puts the robot's centre of mass
over its toes. ``npimitate.teacher.load_teacher(lean_axis=True)`` gives the latent space the lean
of the legs about the ankles as a third axis, which the teacher path holds at 0, so the planner
may lean the motion back under the constraint targets. For each seed this plans the 0 kg and
1.0 kg lifts as ``npimitate lift`` plans its first attempt (the planning key
``RunKeys.plan(i)`` of the i-th training mass, one planning run of the planner's trial budget),
once with the lean on the unbalanced clip and once as the default does it (the clip balanced by
the retargeting, no lean), and sweeps each 0 kg plan that does the lift open loop over the full
sweep's masses. Writes, per seed, mode and mass: whether the plan does the lift, its trials, its
seconds, its largest lean, and the 0 kg plan's open-loop range from 0 kg.

``python studies/planner_balance.py --out FILE.json [--seeds 0,1,...] [--modes lean,retargeted]
[--planner JSON]``; ``--planner`` overrides ``PlannerConfig`` fields, e.g.
``'{"lean_scale": 0.2}'``. ``--constant-leans`` plans nothing: it executes the unbalanced
teacher path of each seed with one constant lean added (``CONSTANT_LEANS_RAD``) open loop at
each mass, the physical check of whether the lean axis can balance the lift at all.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from _studies import floats, range_from_first

MODES = {
    # the unbalanced clip with the planner's lean, and the default: balanced by the retargeting
    "lean": {"balance_limit": None, "lean_axis": True},
    "retargeted": {},
}
CONSTANT_LEANS_RAD = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", default="0,1,2,3,4,5,6,7,8,9")
    parser.add_argument("--modes", default="lean,retargeted")
    parser.add_argument("--masses", default="0,1.0", help="the training masses, in lift's order")
    parser.add_argument("--planner", default="{}", help="PlannerConfig overrides (a JSON object)")
    parser.add_argument("--constant-leans", action="store_true",
                        help="execute the teacher path with constant leans; plan nothing")
    args = parser.parse_args()
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f"--modes: expected some of {sorted(MODES)}, got {unknown}")

    import numpy as np

    import npimitate

    npimitate.configure()

    from npimitate.evaluation import open_loop_sweep
    from npimitate.experiment import load_teacher
    from npimitate.inference.exploration import rollout_latent_actions
    from npimitate.inference.planner_config import PlannerConfig
    from npimitate.lift_config import FULL_SWEEP_KG
    from npimitate.lift_criterion import completed_lifts
    from npimitate.planning_runs import plan_until_lift
    from npimitate.run_keys import RunKeys

    overrides = json.loads(args.planner)
    config = PlannerConfig(**overrides)
    rows = []
    for seed in (int(s) for s in floats(args.seeds)):
        if args.constant_leans:
            teacher = load_teacher(seed=seed, **MODES["lean"])
            for mass in floats(args.masses):
                actions = np.repeat(teacher.path[None], len(CONSTANT_LEANS_RAD), axis=0)
                actions[:, :, -1] = np.asarray(CONSTANT_LEANS_RAD)[:, None]
                result = rollout_latent_actions(teacher.latent, actions, mass)
                lifted = completed_lifts(result, teacher.latent, teacher.path)
                for k, lean in enumerate(CONSTANT_LEANS_RAD):
                    row = {"seed": seed, "mass_kg": mass, "constant_lean_rad": lean,
                           "completes_lift": bool(lifted[k]),
                           "fail_step": int(result.fail_step[k])}  # fmt: skip
                    rows.append(row)
                    print(json.dumps(row), flush=True)
            continue
        for mode in modes:
            teacher = load_teacher(seed=seed, **MODES[mode])
            for i, mass in enumerate(floats(args.masses)):
                started = time.perf_counter()
                runs, _ = plan_until_lift(
                    mass, teacher.path, teacher.latent, key=RunKeys.from_seed(seed).plan(i),
                    config=config,
                )
                run = runs[0]
                row = {
                    "seed": seed, "mode": mode, "mass_kg": mass,
                    "completes_lift": bool(run.completes_lift), "stable": bool(run.result.stable),
                    "trials": int(run.result.plan_trials),
                    "seconds": round(time.perf_counter() - started, 1),
                    "max_lean_rad": (float(np.max(run.result.plan[:, -1]))
                                     if teacher.latent.added_axes else None),
                    "open_loop_range_kg": None,
                }  # fmt: skip
                if mass == 0.0 and run.completes_lift:
                    swept = open_loop_sweep(teacher.latent, run.result.plan, FULL_SWEEP_KG)
                    lifted = completed_lifts(swept, teacher.latent, teacher.path)
                    row["open_loop_range_kg"] = range_from_first(FULL_SWEEP_KG, lifted)
                rows.append(row)
                print(json.dumps(row), flush=True)
    record = {
        "study": "planner_balance", "seeds": args.seeds, "modes": modes,
        "planner": overrides, "rows": rows,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }  # fmt: skip
    with open(args.out, "w") as f:
        json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
