"""How the GP policy's mass range depends on its kernel and its inputs: refit the policy of
finished lift runs with each kernel (and the ``--inputs`` given) and sweep it closed loop.

    python benchmarks/policy_kernels.py --run RUN [--run RUN2 ...] --out FILE.json
        [--kernels se,matern52] [--masses 0,0.1,...,1.2] [--inputs posture+cop+phase]
        [--policy-mean select|zero|posture] [--compare]

Each ``RUN`` is a folder written by ``npimitate lift``. Its training plans (``plans/<mass>kg``, the
masses of ``report.json``'s ``policy.trained_on_kg``) are the histories; the teacher is rebuilt as
the run built it (``report.json``: demonstration, seed, retargeting records, servo gains); the
policy's noise and prior mean are selected as ``lift`` does (``policy_noise="select"``,
``--policy-mean``, default ``select``; on the training masses only). Nothing is re-planned, so
every kernel sees the same histories, and the first kernel is normally the run's own: its row
reproduces the run's policy sweep (a check). ``--compare`` adds, where the run planned its
comparison mass (``report.json``'s ``policy_vs_plan``), the COP comparison ``lift`` makes there:
each row gains ``policy_vs_plan`` (``npimitate.experiment.policy_vs_plan``'s record).

Writes ``{"rows": [{run, seed, kernel, prior_mean, masses_kg, stable, stable_range_kg,
noise_variance, holdout_mse_gp, log_marginal_likelihood, loo_log_density}], "contiguous_to_kg":
{kernel: [per run]}, "seconds"}`` (the two evidence figures summed over the action dimensions,
standardised units: ``GPPolicyFit.evidence``), and prints one line per row (``#`` lifted, ``.``
not).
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
    parser.add_argument("--kernels", default="se,matern52")
    parser.add_argument("--masses", default=",".join(f"{0.1 * i:.1f}" for i in range(13)))
    parser.add_argument("--inputs", default="posture+cop+phase")
    parser.add_argument("--policy-mean", default="select", help="select, zero or posture")
    parser.add_argument("--compare", action="store_true",
                        help="the COP comparison at the run's comparison mass too")  # fmt: skip
    args = parser.parse_args()

    from npimitate.commands.evaluate import comparison_of, evaluate_plans
    from npimitate.commands.fit_policy import load_histories
    from npimitate.experiment import POLICY_INPUTS, check_policy_mean, parse_kernel_names
    from npimitate.plan_io import lift_plan_folder
    from npimitate.provenance import lift_run_origin
    from npimitate.report import stable_range
    from npimitate.runfolder import write_json
    from npimitate.sim.robot import modelled_servo_gains, servo_gains_in_effect

    try:
        kernels = parse_kernel_names(args.kernels)
    except ValueError as error:
        parser.error(f"--kernels: {error}")
    try:
        check_policy_mean(args.policy_mean)
    except ValueError as error:
        parser.error(str(error))
    if args.inputs not in POLICY_INPUTS:
        parser.error(f"--inputs: expected one of {list(POLICY_INPUTS)}, got {args.inputs!r}")
    masses = floats(args.masses)
    started = time.perf_counter()
    rows = []
    for run in args.run:
        origin = lift_run_origin(run)
        histories = load_histories(origin["plan_folders"], latent_dim=2, inputs=args.inputs)
        versus = origin["report"].get("policy_vs_plan") if args.compare else None
        comparison = None
        if versus is not None:
            compare_folder = lift_plan_folder(run, versus["mass_kg"])
            comparison = comparison_of(origin["plan_folders"], compare_folder)
        for kernel in kernels:
            with servo_gains_in_effect(origin["servo"] or modelled_servo_gains()):
                result = evaluate_plans(
                    histories, origin["demo"], masses, kernel, origin["seed"], args.inputs,
                    "select", retargeting=origin["retargeting"], policy_mean=args.policy_mean,
                    comparison=comparison,
                )  # fmt: skip
            stable = result["policy"]["stable"]
            row = {
                "run": str(run),
                "seed": origin["seed"],
                "kernel": kernel,
                "prior_mean": result["policy"]["prior_mean"],
                "masses_kg": masses,
                "stable": stable,
                "stable_range_kg": stable_range(masses, stable, origin["trained_on_kg"]),
                "noise_variance": result["policy"]["noise_variance"][0],
                "holdout_mse_gp": result["holdout_mse"]["gp"],
                **{k: sum(v) for k, v in result["policy"]["evidence"].items()},
            }
            if comparison is not None:
                row["policy_vs_plan"] = result["policy_vs_plan"]
            rows.append(row)
            marks = "".join("#" if ok else "." for ok in stable)
            line = f"{run.name:>20} seed {origin['seed']} {kernel:>12} {row['prior_mean']:>7} "
            line += f"{marks} "
            print(
                line + f"{row['stable_range_kg']} noise {row['noise_variance']:g} "
                f"lml {row['log_marginal_likelihood']:.1f} loo {row['loo_log_density']:.1f}",
                flush=True,
            )
    write_json(
        args.out,
        {
            "rows": rows,
            "contiguous_to_kg": {
                k: [
                    r["stable_range_kg"] and r["stable_range_kg"][1]
                    for r in rows
                    if r["kernel"] == k
                ]
                for k in kernels
            },  # fmt: skip
            "seconds": time.perf_counter() - started,
        },
    )


if __name__ == "__main__":
    main()
