"""Does NUTS over the policy's hyperparameters pass its checks at lift's settings, seed by seed?

    python studies/nuts_convergence.py --runs DIR --out FILE.json [--chains C] [--warmup W]
        [--samples S]

For every lift run folder under ``--runs`` (``npimitate sweep DIR --seeds 0-9 --quick`` makes
ten), the policy's histories are rebuilt from the run's 0 kg and 1.0 kg plans and NUTS runs on
them exactly as ``lift``'s NUTS stage would with the default configuration (its chains, warm-up,
draws and thinned steps, the MAP fit's noise held as ``--quick`` holds it). The record lists each
run's checks (``npimitate.inference.diagnostics.posterior_checks``) and seconds. ``--chains``,
``--warmup`` and ``--samples`` replace the default's to compare settings on the same histories.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import npimitate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    for name in ("chains", "warmup", "samples"):
        parser.add_argument(f"--{name}", type=int, default=None)
    args = parser.parse_args()
    npimitate.configure()
    from npimitate.experiment.lift_config import LiftExperimentConfig
    from npimitate.experiment.lift_result import nuts_settings
    from npimitate.experiment.plan_records import load_histories
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.stage_results import PolicyFit
    from npimitate.experiment.stages.nuts import nuts_stage

    chosen = {f"nuts_{k}": getattr(args, k) for k in ("chains", "warmup", "samples")}
    config = LiftExperimentConfig(**{k: v for k, v in chosen.items() if v is not None})
    settings = nuts_settings(config)
    rows = {}
    for folder in sorted(p.parent for p in args.runs.glob("*/report.json")):
        report = json.loads((folder / "report.json").read_text())
        plans = [folder / "plans" / name for name in ("0p00kg", "1p00kg")]
        histories = load_histories(plans, inputs=report["config"]["policy_inputs"])
        noise = report["policy"]["noise_variance"][0]

        class Held:  # the MAP fit's choices that NUTS keeps: its noise, held, and prior mean
            noise_prior = float(noise)
            prior_mean = report["policy"]["prior_mean"]

        started = time.perf_counter()
        stage = nuts_stage(histories, RunKeys.from_seed(report["seed"]).nuts,
                           PolicyFit(Held(), None, {}, None, {}), settings, log=print)  # fmt: skip
        rows[folder.name] = {"seconds": time.perf_counter() - started, **stage.checks}
        print(folder.name, "passes" if stage.checks["passes"] else stage.checks["failures"])
    passed = sum(row["passes"] for row in rows.values())
    record = {"settings": settings.__dict__, "passed": passed, "runs": len(rows), "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1, default=float))
    print(f"NUTS passes its checks on {passed} of {len(rows)} runs")


if __name__ == "__main__":
    main()
