"""The posteriors' part of a lift report: report.json's ``posterior_checks.plans`` records and
report.md's "Posterior checks" section (the NUTS policy posterior's ArviZ checks come from
``npimitate.inference.diagnostics.posterior_checks``)."""

from __future__ import annotations

import numpy as np


def plan_posterior_checks(mass_kg: float, posterior) -> dict:
    """``posterior_checks.plans[]`` of one plan: its ``PlanPosterior.diagnostics`` as JSON
    numbers and booleans; ``passes``: its ``converged`` (two starts agree) and, where PSIS's
    Pareto k was computed, ``khat_passes`` (null: not checked or no posterior)."""
    if posterior is None:
        return {"mass_kg": float(mass_kg), "fitted": False, "passes": None}
    values = {
        name: bool(v) if isinstance(v, (bool, np.bool_)) else float(v)
        for name, v in posterior.diagnostics.items()
        if v is not None
    }
    verdicts = [posterior.diagnostics.get(k) for k in ("converged", "khat_passes")]
    verdicts = [bool(v) for v in verdicts if v is not None]
    passes = all(verdicts) if verdicts else None
    return {"mass_kg": float(mass_kg), "fitted": True, **values, "passes": passes}


def posterior_lines(report: dict) -> list[str]:
    """report.md's section on the posteriors' checks (nothing for a report without them)."""
    checks = report.get("posterior_checks")
    if not checks:
        return []
    lines = ["", "## Posterior checks", ""]
    nuts = checks.get("policy_nuts")
    if nuts is None:
        lines += ["NUTS over the policy's hyperparameters was not run.", ""]
    else:
        k_max = max((v["pareto_k_max"] for v in nuts["loo"].values()), default=float("nan"))
        verdict = "passes" if nuts["passes"] else "**fails**: " + "; ".join(nuts["failures"])
        lines += [
            "| posterior | r-hat (max) | bulk ESS (min) | tail ESS (min) | divergences "
            "| Pareto k (max) | verdict |",
            "|---|---|---|---|---|---|---|",
            f"| policy hyperparameters, NUTS ({nuts['draws']} draws) | {nuts['r_hat_max']:.3f} "
            f"| {nuts['ess_bulk_min']:.0f} | {nuts['ess_tail_min']:.0f} | {nuts['divergences']} "
            f"| {k_max:.2f} | {verdict} |",
            "",
        ]
    lines += ["| plan posterior (low-rank SVI) | ELBO levelled off | width ratio of two starts "
              "| Pareto k (PSIS, at most 0.7) | verdict |", "|---|---|---|---|---|"]  # fmt: skip
    for plan in checks.get("plans", []):
        if not plan.get("fitted"):
            cells = ["—", "—", "—", "no posterior (no stable plan)"]
        else:
            ratio = plan.get("sd_ratio_between_starts")
            passes = plan.get("passes")
            verdict = "not checked" if passes is None else "passes" if passes else "**fails**"
            khat = plan.get("khat")
            cells = [str(plan.get("elbo_level", "—")),
                     "—" if ratio is None else f"{ratio:.2f}",
                     "—" if khat is None else f"{khat:.2f}", verdict]  # fmt: skip
        lines.append(f"| {plan['mass_kg']:.2f} kg | " + " | ".join(cells) + " |")
    return lines


def calibration_lines(report: dict) -> list[str]:
    """report.md's section on the calibration (``npimitate.experiment.calibration``; nothing
    without one)."""
    calibration = report.get("calibration")
    if not calibration:
        return []
    lines = [
        "",
        "## How sure the policy is, per mass",
        "",
        f"Predicted: the share of {len(calibration['draws'])} NUTS draws of the policy's "
        f"hyperparameters whose policy completes the lift. Measured: the share of "
        f"{calibration['runs']} perturbed lifts the MAP policy completes (latent-action offsets "
        f"of {calibration['scale']:g} teacher-path standard deviations, start posture offsets of "
        f"{calibration['start_sigma_rad']:g} rad per joint). Brier score "
        f"{calibration['brier']:.3f} (0 is perfect; a constant 0.5 scores 0.25; the MAP "
        f"policy's unperturbed outcome taken as the forecast scores "
        f"{calibration['brier_unperturbed']:.3f}).",
        "",
        "| mass (kg) | predicted | measured | MAP policy unperturbed |",
        "|---|---|---|---|",
    ]
    for m, p, r, one in zip(calibration["masses_kg"], calibration["predicted_probability"],
                            calibration["measured_rate"], calibration["unperturbed"],
                            strict=True):  # fmt: skip
        lines.append(f"| {m:g} | {p:.2f} | {r:.2f} | {'lifts' if one else 'fails'} |")
    return lines
