"""Noise-injected histories: does training the GP policy on perturbed executions of its plans,
labelled with the plans' own actions (DART-style noise injection), make it read the load?

    python benchmarks/perturbed_histories.py --run RUN [--run RUN2 ...] --out FILE.json
        [--runs-per-plan 0,2] [--scale 0.25] [--thin 2] [--masses 0,0.1,...,1.2]
        [--policy-mean select|zero|posture]

Each ``RUN`` is a folder written by ``npimitate lift``; its training plans are executed again,
``K`` times each (every value of ``--runs-per-plan``; 0 is the run's own policy, a check), at the
plan's own mass, with smooth perturbations of the plan's actions
(``npimitate.noise_injection.perturbed_histories``: ``--scale`` times the teacher path's std per
latent dimension, fading in over ``--ramp-steps``). The states of every perturbed run that stood
are added to the policy's training data, each labelled with the action the plan takes at that step,
every ``--thin``-th step (rotating, so the runs together cover every step); runs that fell are
dropped. The policy's noise and prior mean are selected on the training masses as ``lift`` does
(``--policy-mean``, default ``select``); then the policy is swept closed loop over ``--masses``.

The question is the one docs/results.md's "Why the range depends on the seed" leaves: the policy of
two plan histories tells the masses apart by its own posture, so its closed-loop blend between the
histories does not follow the mass. Perturbed executions show it postures off its histories at the
same load, so only the COP (and phase) can tell the masses apart.

Writes ``{"rows": [{run, seed, runs_per_plan, kept, training_steps, prior_mean, noise_variance,
stable, fail_step, stable_range_kg, history_blend, seconds}], "seconds"}``, and prints one line per
row (``#`` lifted, ``.`` not). No hold-out MSE is reported: a perturbed run's label at a held-out
time step is the plan's own action there, so it would leak into the test.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _studies import floats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="append", required=True, type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--runs-per-plan", default="0,2", help="comma-separated K values")
    parser.add_argument("--scale", type=float, default=0.25, help="of the teacher path's std")
    parser.add_argument("--thin", type=int, default=2, help="keep every n-th perturbed step")
    parser.add_argument("--correlation-steps", type=float, default=30.0)
    parser.add_argument("--ramp-steps", type=float, default=20.0)
    parser.add_argument("--masses", default=",".join(f"{0.1 * i:.1f}" for i in range(13)))
    parser.add_argument("--draw", type=int, default=0, help="another draw of perturbations")
    parser.add_argument("--kernel", default="se")
    parser.add_argument("--inputs", default="posture+cop+phase")
    parser.add_argument("--policy-mean", default="select", help="select, zero or posture")
    args = parser.parse_args()
    counts = [int(k) for k in args.runs_per_plan.split(",") if k.strip()]
    if any(k < 0 for k in counts) or args.thin < 1 or args.scale <= 0:
        parser.error("--runs-per-plan must be >= 0, --thin >= 1 and --scale > 0")

    import numpy as np

    from npimitate.commands.fit_policy import load_histories
    from npimitate.experiment import (
        check_policy_mean,
        completed_lifts,
        load_teacher,
        mean_history_blend,
        policy_controller,
        policy_sweep,
        prior_means_of,
        select_policy_noise,
        uses_phase,
    )
    from npimitate.noise_injection import perturbed_histories
    from npimitate.plan_io import read_plan
    from npimitate.provenance import lift_run_origin
    from npimitate.report import stable_range
    from npimitate.runfolder import write_json
    from npimitate.sim.robot import modelled_servo_gains, servo_gains_in_effect

    try:
        prior_means = prior_means_of(check_policy_mean(args.policy_mean))
    except ValueError as error:
        parser.error(str(error))
    if args.inputs not in ("posture+cop", "posture+cop+phase"):
        parser.error(
            f"--inputs: the perturbed histories take posture+cop[+phase], not {args.inputs!r}"
        )
    masses = floats(args.masses)
    phase = uses_phase(args.inputs)
    started = time.perf_counter()
    rows = []
    for run in args.run:
        origin = lift_run_origin(run)
        trained = origin["trained_on_kg"]
        folders = origin["plan_folders"]
        base = load_histories(folders, latent_dim=2, phase=phase)
        teacher = load_teacher(origin["demo"], seed=origin["seed"], **origin["retargeting"])
        latent, path = teacher.latent, teacher.path
        lighter, heavier = (sorted(base, key=lambda h: h.mass_kg)[i].states[:, :2] for i in (0, -1))
        for runs in counts:
            row_started = time.perf_counter()
            rng = np.random.default_rng(origin["seed"] + 7919 * args.draw)
            with servo_gains_in_effect(origin["servo"] or modelled_servo_gains()):
                extra, kept = [], []
                for history, folder in zip(base, folders, strict=True):
                    ds = read_plan(folder)
                    more = perturbed_histories(
                        latent, history.mass_kg, ds["plan"].values, ds["initial_state"].values,
                        path, runs=runs, scale=args.scale, rng=rng, thin=args.thin,
                        correlation_steps=args.correlation_steps, ramp_steps=args.ramp_steps,
                        phase=phase,
                    )  # fmt: skip
                    extra += more
                    kept.append(len(more))
                histories = base + extra
                noise, _, (gp, _, _) = select_policy_noise(
                    latent, path, histories, kernel=args.kernel, seed=origin["seed"],
                    prior_means=prior_means,
                )  # fmt: skip
                controller = policy_controller(latent, gp, histories, base[0].actions)
                closed, _, states, _ = policy_sweep(controller, masses, len(base[0].actions))
            stable = completed_lifts(closed, latent, path)
            row = {
                "run": str(run),
                "seed": origin["seed"],
                "runs_per_plan": runs,
                "draw": args.draw,
                "kept": kept,
                "training_steps": int(sum(len(h.states) for h in histories)),
                "prior_mean": gp.prior_mean,
                "noise_variance": noise,
                "masses_kg": masses,
                "stable": stable,
                "fail_step": [int(s) for s in closed.fail_step],
                "stable_range_kg": stable_range(masses, stable, trained),
                "history_blend": [
                    mean_history_blend(s[:, :2], lighter, heavier) for s in states
                ],  # fmt: skip
                "seconds": time.perf_counter() - row_started,
            }
            rows.append(row)
            marks = "".join("#" if ok else "." for ok in stable)
            blends = " ".join("-" if b is None else f"{b:.2f}" for b in row["history_blend"])
            print(
                f"{run.name:>20} seed {origin['seed']} K={runs} (stood {kept}) {marks} "
                f"{row['stable_range_kg']} {gp.prior_mean} mean, noise {noise:g} blend {blends}",
                flush=True,
            )
    write_json(args.out, {"rows": rows, "seconds": time.perf_counter() - started})


if __name__ == "__main__":
    main()
