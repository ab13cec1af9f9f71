"""How good is ``lift``'s choice of GP policy, and how robust are the policies it chooses from?

    python studies/policy_selection.py --run RUN [--run RUN2 ...] --out FILE.json
        [--masses 0,0.1,...,1.2] [--perturbed-runs 4] [--scales 0.1,0.2] [--kernels se]
        [--inputs posture+cop+phase]

Each ``RUN`` is a folder written by ``npimitate lift``; its training plans are the histories and
nothing is re-planned. The policy's state is ``--inputs`` (``lift``'s ``policy_inputs``
setting; default ``lift``'s). Every candidate of ``policy_noise="select"`` with
``policy_mean="select"`` (each prior mean that ``lift`` tries on that state,
``prior_means_for``, at each noise of ``POLICY_NOISE_GRID``), for each kernel of ``--kernels``
(default the paper's ``se``), is fitted once and:

- swept closed loop over ``--masses``, so that the candidate ``lift`` selects (``choose_policy``
  on the training masses' lifts) can be set beside the best candidate in hindsight (the oracle);
- run closed loop at each training mass ``--perturbed-runs`` times with smooth perturbations of
  its latent actions (``explore_around`` of zero: ``--scales`` times the teacher path's std per
  latent dimension, correlation 30 steps, fading in over 20), counting the runs that still do the
  lift. The training plans themselves are executed open loop with the same perturbations, for
  comparison: does the closed loop correct what the open loop cannot? ``--perturbed-runs 0``
  leaves the perturbed runs out (the sweeps alone, about 15 s per candidate).

Writes ``{"runs": [{run, seed, inputs, masses_kg, trained_on_kg, candidates: [{kernel,
prior_mean, noise_variance, lifts, range_to_kg, perturbed_lifts: {scale: [per training mass]},
holdout_mse_gp, log_marginal_likelihood}], selected: {kernel: {prior_mean, noise_variance,
range_to_kg}}, oracle_range_to_kg: {kernel: ..., "any": ...}, plans_perturbed_lifts: {scale:
[per training mass]}}], "kernels", "inputs", "perturbed_runs", "seconds"}``, and prints one line
per candidate (``#`` lifted, ``.`` not). ``selected[k]`` is ``lift --kernel k``'s choice.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

from _studies import floats, range_from_first


def _best_range(candidates) -> float | None:
    """The widest range from 0 kg among ``candidates``: the best choice in hindsight."""
    reached = [c["range_to_kg"] for c in candidates if c["range_to_kg"] is not None]
    return max(reached) if reached else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="append", required=True, type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--masses", default=",".join(f"{0.1 * i:.1f}" for i in range(13)))
    parser.add_argument("--perturbed-runs", type=int, default=4)
    parser.add_argument("--scales", default="0.1,0.2", help="of the teacher path's std")
    parser.add_argument("--kernels", default="se", help="comma-separated names of --kernel")
    parser.add_argument(
        "--inputs", default=None, help="the policy's state (lift's policy_inputs; default lift's)"
    )
    args = parser.parse_args()
    import npimitate
    from npimitate.experiment.perturbation import PerturbedController
    from npimitate.experiment.run_keys import RunKeys

    npimitate.configure()
    scales = floats(args.scales) if args.perturbed_runs else []
    if args.perturbed_runs < 0 or (args.perturbed_runs and (not scales or min(scales) <= 0)):
        parser.error("--perturbed-runs must be >= 0 and every --scales value > 0")

    import numpy as np

    from npimitate import experiment as ex
    from npimitate.experiment.plan_records import load_histories
    from npimitate.inference.exploration import explore_around
    from npimitate.io.provenance import lift_run_origin
    from npimitate.io.runfolder import write_json
    from npimitate.sim.robot import COMPLIANT
    from npimitate.sim.rollout import closed_loop, rollout

    try:
        kernels = ex.parse_kernel_names(args.kernels)
    except ValueError as error:
        parser.error(f"--kernels: {error}")
    inputs = args.inputs or ex.DEFAULT_POLICY_INPUTS
    try:
        ex.policy_features(inputs)
    except ValueError as error:
        parser.error(f"--inputs: {error}")
    masses = floats(args.masses)
    started = time.perf_counter()
    records = []
    for run in args.run:
        origin = lift_run_origin(run)
        trained = origin["trained_on_kg"]
        missing = sorted(set(trained) - set(masses))
        if missing:
            parser.error(f"--masses must hold the training masses of {run}; missing {missing}")
        teacher = ex.load_teacher(origin["demo"], seed=origin["seed"], **origin["retargeting"])
        latent, path = teacher.latent, teacher.path
        histories = load_histories(origin["plan_folders"], inputs=inputs)
        prior_means = ex.prior_means_for("select", histories)
        steps = len(histories[0].actions)
        offsets = {  # the same perturbations for every candidate and for the plans
            s: explore_around(
                np.zeros((steps, 2)),
                np.random.default_rng(12345),
                args.perturbed_runs,
                s * path.std(0),
                correlation_steps=30.0,
                ramp_steps=20.0,
            )  # fmt: skip
            for s in scales
        }
        lift_index = [masses.index(m) for m in trained]
        candidates = []
        servo = origin["servo"] or COMPLIANT
        plans_perturbed = {}
        for s in scales:
            counts = []
            for history in histories:
                actions = history.actions[None] + offsets[s]  # (K, T, d_a)
                targets = np.asarray(latent.decode(actions.reshape(-1, actions.shape[-1])))
                result = rollout(
                    targets.reshape(args.perturbed_runs, steps, -1),
                    np.full(args.perturbed_runs, history.mass_kg), servo=servo,
                )
                counts.append(int(sum(ex.completed_lifts(result, latent, path))))
            plans_perturbed[str(s)] = counts
        grid = sorted(ex.POLICY_NOISE_GRID, reverse=True)
        for kernel, prior_mean, noise in itertools.product(kernels, prior_means, grid):
            gp, _, holdout = ex.fit_policies(
                histories, kernel=kernel, key=RunKeys.from_seed(origin["seed"]).policy, noise=noise,
                prior_mean=prior_mean,
            )  # fmt: skip
            controller = ex.policy_controller(latent, gp, histories, histories[0].actions)
            swept, *_ = ex.policy_sweep(controller, masses, steps, servo=servo)
            lifts = ex.completed_lifts(swept, latent, path)
            perturbed = {}
            for s in scales:
                counts = []
                for history in histories:
                    ok = 0
                    for k in range(args.perturbed_runs):
                        controller.reset()
                        result = closed_loop(
                            PerturbedController(controller, offsets[s][k]),
                            np.array([history.mass_kg]), steps, servo=servo,
                        )  # fmt: skip
                        ok += bool(ex.completed_lifts(result, latent, path)[0])
                    counts.append(ok)
                perturbed[str(s)] = counts
            candidate = {
                "kernel": kernel,
                "prior_mean": prior_mean,
                "noise_variance": noise,
                "lifts": lifts,
                "range_to_kg": range_from_first(masses, lifts),
                "perturbed_lifts": perturbed,
                "holdout_mse_gp": holdout["gp"],
                "log_marginal_likelihood": float(
                    np.sum(gp.evidence()["log_marginal_likelihood"])
                ),
            }
            candidates.append(candidate)
            marks = "".join("#" if ok else "." for ok in lifts)
            print(f"{run.name:>20} seed {origin['seed']} {kernel:>8} {prior_mean:>7} "
                  f"{noise:<6g} {marks} perturbed {perturbed}", flush=True)  # fmt: skip

        by_key = {(c["kernel"], c["prior_mean"], c["noise_variance"]): c for c in candidates}
        selected, oracle = {}, {}
        for kernel in kernels:
            mean, noise, _ = ex.choose_policy(
                prior_means, ex.POLICY_NOISE_GRID,
                lambda m, n, k=kernel, by_key=by_key, index=lift_index: [
                    by_key[k, m, n]["lifts"][i] for i in index
                ],
            )  # fmt: skip
            chosen = by_key[kernel, mean, noise]
            selected[kernel] = {"prior_mean": mean, "noise_variance": noise,
                                "range_to_kg": chosen["range_to_kg"]}  # fmt: skip
            oracle[kernel] = _best_range(c for c in candidates if c["kernel"] == kernel)
        oracle["any"] = _best_range(candidates)
        records.append({
            "run": str(run),
            "seed": origin["seed"],
            "inputs": inputs,
            "masses_kg": masses,
            "trained_on_kg": trained,
            "candidates": candidates,
            "selected": selected,
            "oracle_range_to_kg": oracle,
            "plans_perturbed_lifts": plans_perturbed,
        })  # fmt: skip
        for kernel, chosen in selected.items():
            print(
                f"{run.name:>20} {kernel} selected {chosen['prior_mean']} "
                f"{chosen['noise_variance']:g}: to {chosen['range_to_kg']} kg; oracle to "
                f"{oracle[kernel]} kg (any kernel: {oracle['any']}); plans perturbed "
                f"{plans_perturbed}",
                flush=True,
            )
    write_json(
        args.out,
        {"runs": records, "kernels": kernels, "inputs": inputs,
         "perturbed_runs": args.perturbed_runs,
         "seconds": time.perf_counter() - started},
    )  # fmt: skip


if __name__ == "__main__":
    main()
