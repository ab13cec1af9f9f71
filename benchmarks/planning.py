"""Benchmark: trials and wall time to a stable plan (default 1.0 kg) from the shipped recording.

Target on a 2-core machine: <= 10 trials and <= 60 s for 1.0 kg. The report's ``holding`` says
whether any posture near the lift's key poses holds the mass still
(``npimitate.experiment.holding``): where none near the offering pose does, no plan can complete
the lift. Run alone with ``python benchmarks/planning.py --out planning.json [--mass 1.0]
[--quick]`` or through ``--servo rigid`` simulates the paper's servos.
Also reports the teacher path executed open loop at the same mass, to show what planning buys.

``--plan-model`` and ``--dynamics-approximation`` take comma-separated lists
(``PlannerConfig.plan_model``: ``mean_rollout``, ``state_space``; ``dynamics_approximation``:
``dtc``, ``vfe``, ``fitc``); every combination plans the same mass from the same seed in turn, in
this one process, and ``variants`` reports each, so that the choices compare side by side. The
first combination is the main result.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("--mass", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--demo", default="pick-up", help="'pick-up', 'synthetic' or a BVH file")
    parser.add_argument(
        "--sweep", action="store_true",
        help="also plan for 0 kg and execute that plan open loop at 0..1.5 kg (0.1 kg steps)",
    )  # fmt: skip
    parser.add_argument("--figure", default=None, help="write figure 3 of the main plan here")
    parser.add_argument("--servo", choices=("compliant", "rigid"), default="compliant")
    parser.add_argument("--unbalanced", action="store_true",
                        help="retarget the recording without its balancing step "
                             "(balance_limit=None): the planner must find the balance itself")
    parser.add_argument("--lean-axis", action="store_true",
                        help="give the planner's latent space the lean of the legs "
                             "(load_teacher(lean_axis=True))")
    parser.add_argument("--plan-model", default="state_space",
                        help="comma-separated planning DBNs (PlannerConfig.plan_model)")
    parser.add_argument("--dynamics-approximation", default="vfe",
                        help="comma-separated sparse approximations of the dynamics GP")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="planner wall-time bound in s (default: the config's; 0: none)",
    )
    args = parser.parse_args()

    import numpy as np

    import npimitate
    from npimitate.experiment import lift_test, load_teacher, plan_completes_lift
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.inference.exploration import rollout_latent_actions
    from npimitate.inference.planning import PlannerConfig, plan_for_mass
    from npimitate.io.runfolder import write_json
    from npimitate.sim.environment import SimulatedLift
    from npimitate.sim.robot import SERVO_PROFILES

    npimitate.configure()
    servo = SERVO_PROFILES[args.servo]
    start = time.perf_counter()
    retargeting = {"balance_limit": None} if args.unbalanced else {}
    if args.lean_axis:
        retargeting["lean_axis"] = True
    loaded = load_teacher(args.demo, seed=args.seed, **retargeting)
    latent, teacher = loaded.latent, loaded.path
    teacher_s = time.perf_counter() - start
    config = PlannerConfig.quick() if args.quick else PlannerConfig()
    import dataclasses

    if args.time_limit is not None:
        config = dataclasses.replace(config, time_limit_s=args.time_limit or None)
    variants, results = [], []
    for model in args.plan_model.split(","):
        for approximation in args.dynamics_approximation.split(","):
            variant = dataclasses.replace(config, plan_model=model,
                                          dynamics_approximation=approximation)  # fmt: skip
            planned = plan_for_mass(
                args.mass, teacher, latent, key=RunKeys.from_seed(args.seed).plan(0),
                config=variant, accept=lift_test(latent, teacher), env=SimulatedLift(servo),
            )  # fmt: skip
            results.append(planned)
            variants.append({
                "plan_model": model, "dynamics_approximation": approximation,
                **planned.metrics(),
                "completes_lift": plan_completes_lift(planned, latent, teacher),
                "posterior_converged": (None if planned.posterior is None
                                        else planned.posterior.diagnostics["converged"]),
            })  # fmt: skip
            print(json.dumps(variants[-1]), flush=True)
    result, config = results[0], dataclasses.replace(
        config, plan_model=variants[0]["plan_model"],
        dynamics_approximation=variants[0]["dynamics_approximation"],
    )  # fmt: skip
    open_loop = rollout_latent_actions(latent, teacher[None], args.mass,
                                       env=SimulatedLift(servo))  # fmt: skip
    report = {
        "benchmark": "planning",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "config": "quick" if args.quick else "default",
        "robot": servo.as_dict(),
        "teacher_seconds": teacher_s,
        **result.metrics(),
        "completes_lift": plan_completes_lift(result, latent, teacher),
        "target_trials": 10,
        "target_seconds": 60.0,
        "teacher_open_loop": {
            "failed": bool(open_loop.failed[0]),
            "fail_step": int(open_loop.fail_step[0]),
            "mean_abs_cop": float(np.mean(np.abs(open_loop.cop[0]))),
        },
    }
    report["demo"] = args.demo
    report["unbalanced"] = bool(args.unbalanced)
    report["lean_axis"] = bool(args.lean_axis)
    report["variants"] = variants
    # can the robot hold this mass still near the lift's key poses at all?
    # (npimitate.experiment.holding)
    from npimitate.experiment.holding import lift_pose_holding, robot_limit

    report["holding"] = robot_limit(lift_pose_holding(latent, teacher, [0.0, args.mass]))
    if args.figure:
        from npimitate.io.plan_io import trials_dataset
        from npimitate.report.figures.planning import save_planning_figure

        save_planning_figure(trials_dataset(result), args.figure)
    if args.sweep:
        zero = plan_for_mass(
            0.0, teacher, latent, key=RunKeys.from_seed(args.seed).plan(0), config=config,
            env=SimulatedLift(servo),
        )
        masses = np.round(np.arange(0.0, 1.5001, 0.1), 1)
        from npimitate.sim.rollout import rollout

        targets = np.asarray(latent.decode(np.repeat(zero.plan[None], len(masses), 0)))
        swept = rollout(targets, masses, servo=servo)
        stable = [float(m) for m, f in zip(masses, swept.failed, strict=True) if not f]
        largest = max((m for m in stable if all(m2 in stable for m2 in masses[masses <= m])),
                      default=None)  # fmt: skip
        report["zero_kg_plan"] = zero.metrics()
        report["zero_kg_plan_sweep"] = {
            "masses": masses.tolist(),
            "failed": swept.failed.tolist(),
            "fail_step": swept.fail_step.tolist(),
            "mean_abs_cop": np.abs(swept.cop).mean(1).tolist(),
            "largest_stable_mass_kg": largest,
        }
    write_json(args.out, report)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
