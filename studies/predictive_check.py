"""Study: how well the learned sensor dynamics predict the plans they choose.

Plans for each ``--masses`` x ``--seeds`` from the synthetic demonstration and scores every executed
plan (not only the final one) against the model's Monte Carlo prediction for it: the share of
steps whose executed COP lies in the 90 % band (``ppc_coverage_90``) and the mean COP residual in
band standard deviations (``ppc_cop_bias_sd``). Trials are grouped by their place in the planning
loop: the first plan is chosen by a model fitted to exploration rollouts only, later ones by a
model that has also seen the earlier plans' executions.

A calibrated model covers about 90 % with no bias. A positive bias means the executed plans lean
further towards the toes than the model that chose them predicted: the plan is the MAP of the
model's own prediction, so the model's errors are selected in the plan's favour.

``python studies/predictive_check.py --out ppc.json [--quick] [--masses 0,0.25,0.5]
[--seeds 0,1]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from _studies import floats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("--masses", default="0,0.25,0.5", help="kg, comma-separated")
    parser.add_argument("--seeds", default="0,1", help="planner seeds, comma-separated")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()

    import numpy as np

    import npimitate

    npimitate.configure()

    from npimitate.experiment import load_teacher
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.inference.planning import (
        PlannerConfig,
        plan_for_mass,
        predictive_bias,
        predictive_coverage,
    )
    from npimitate.io.runfolder import write_json
    from npimitate.sim.environment import SimulatedLift

    start = time.perf_counter()
    teacher = load_teacher("synthetic")
    config = PlannerConfig.quick() if args.quick else PlannerConfig()
    trials = []
    for seed in (int(s) for s in floats(args.seeds)):
        for mass in floats(args.masses):
            result = plan_for_mass(
                mass, teacher.path, teacher.latent, key=RunKeys.from_seed(seed).plan(0),
                env=SimulatedLift(), config=config,
            )
            plans = [t for t in result.trials if t.kind == "plan"]
            for place, trial in enumerate(plans, start=1):
                trials.append(
                    {
                        "mass_kg": mass,
                        "seed": seed,
                        "plan_trial": place,
                        "stood": not trial.failed,
                        "ppc_coverage_90": predictive_coverage(trial),
                        "ppc_cop_bias_sd": predictive_bias(trial),
                    }
                )

    def summary(rows):
        cov = [r["ppc_coverage_90"] for r in rows if np.isfinite(r["ppc_coverage_90"])]
        bias = [r["ppc_cop_bias_sd"] for r in rows if np.isfinite(r["ppc_cop_bias_sd"])]
        if not cov:
            return {"trials": 0}
        return {
            "trials": len(cov),
            "coverage_median": float(np.median(cov)),
            "coverage_mean": float(np.mean(cov)),
            "bias_sd_median": float(np.median(bias)),
            "share_biased_towards_toes": float(np.mean(np.asarray(bias) > 0)),
        }

    report = {
        "benchmark": "predictive_check",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "config": "quick" if args.quick else "default",
        "masses_kg": floats(args.masses),
        "seeds": [int(s) for s in floats(args.seeds)],
        "first_plan": summary([r for r in trials if r["plan_trial"] == 1]),
        "later_plans": summary([r for r in trials if r["plan_trial"] > 1]),
        "all_plans": summary(trials),
        "trials": trials,
        "seconds": time.perf_counter() - start,
    }
    write_json(args.out, report)
    print(json.dumps({k: v for k, v in report.items() if k != "trials"}, indent=2))


if __name__ == "__main__":
    main()
