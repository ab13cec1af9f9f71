"""``report.json`` of a lift run, built in one place from the stages' results (``lift_report``;
the schema and every key's meaning: ``npimitate.report.schema``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from npimitate.experiment.histories import state_names
from npimitate.report.posteriors import plan_posterior_checks
from npimitate.report.schema import SCHEMA, versions


def plan_record(planned) -> dict:
    """``report.json``'s entry of one planned mass (a ``PlannedMass``) in ``plans``."""
    result = planned.result
    return {
        "mass_kg": float(planned.mass_kg),
        "stable": bool(result.stable),
        "completes_lift": planned.completes_lift,
        "trials": int(result.plan_trials),  # of the attempt kept
        "attempts": len(planned.runs),
        "exploration_rollouts": int(sum(t.kind == "explore" for t in result.trials)),
        # the static holds that learned where the robot balances (once per mass), and the lean
        # they gave as the plan's prior beside the plan's own
        "balance_holds": 0 if result.balance is None else result.balance.holds,
        "lean": result.lean_record(),
        "seconds": planned.seconds,
        # how each MAP plan's SVI of the attempt kept ended, trial by trial (converged: None
        # where PlannerConfig.map_tolerance is None and a fixed number of steps ran)
        "map": [
            {"converged": t.map_converged, "steps": int(t.map_steps)}
            for t in result.trials
            if t.kind == "plan" and t.map_steps
        ],
        # the low-rank SVI posterior's checks (inference.svi.fit_plan_posterior)
        "posterior_converged": (  # None: no posterior, or not checked
            None if result.posterior is None else result.posterior.diagnostics["converged"]
        ),
        # PSIS's Pareto k of the posterior's guide against the DBN (at most 0.7 passes)
        "posterior_khat": (
            None if result.posterior is None else result.posterior.diagnostics.get("khat")
        ),
    }


def policy_map_record(fit, latent_dim: int) -> dict:
    """``policy_map.json`` of a ``PolicyFit``: how the policy was made, its state's names, its
    type-II MAP optimisation and hyperparameters, its evidence and its hold-out MSEs (``lift``'s
    ``policy/`` and ``fit-policy``'s folder)."""
    policy = fit.policy
    return {
        **fit.description,
        "state": state_names(fit.description["inputs"], latent_dim),
        "restarts_agree": bool(policy.restarts_agree),
        "evidence": {k: v.tolist() for k, v in policy.evidence().items()},
        "optimisation": [r.to_dict() for r in policy.restarts],
        "hyperparameters": [
            {k: np.asarray(v).tolist() for k, v in h.items()} for h in policy.hyperparameters
        ],
        "holdout_mse": fit.holdout_mse,
    }


def _record_or_none(stage):
    return None if stage is None else stage.record()


def lift_report(result) -> dict:
    """``report.json`` (schema ``npimitate.lift/6``) of a ``LiftResult``."""
    demo, latent = result.teacher.demo, result.teacher.latent
    sweeps = result.evaluation.sweeps
    return {
        "schema": SCHEMA,
        "demo": {
            "source": str(demo.source),
            "frames": int(demo.frames),
            "synthetic": bool(demo.synthetic),
            "balance": result.teacher.balance_record(),
            "pace": demo.pace_record(),
        },
        "latent": {
            "dim": int(latent.latent_dim),
            "explained_variance": [float(v) for v in latent.explained_variance],
        },
        "plans": [plan_record(planned) for planned in result.plans.values()],
        "open_loop": sweeps.open_loop_record(),
        "open_loop_heavier": sweeps.heavier_record(),
        "policy": result.evaluation.policy,
        "holdout_mse": result.fit.holdout_mse,
        "policy_vs_plan": result.comparison.record,
        "limit_probe": None if result.probe is None else result.probe.record,
        "robustness": _record_or_none(result.robustness),
        "calibration": _record_or_none(result.calibration),
        "baselines": result.baselines.record(),
        "posterior_checks": {
            "policy_nuts": None if result.nuts is None else result.nuts.checks,
            "plans": [
                plan_posterior_checks(m, planned.result.posterior)
                for m, planned in result.plans.items()
            ],
        },
        "robot_limit": None if result.holding is None else result.holding.robot_limit,
        "robot": result.config.servo.as_dict(),
        "seed": int(result.config.seed),
        "config": dataclasses.asdict(result.config),
        "seconds_total": float(result.seconds),
        "versions": versions(),
    }
