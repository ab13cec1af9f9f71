"""report.md's lines for the baselines (``report.json["baselines"]``,
``npimitate.experiment.baselines``): what the GP policy must beat, unperturbed and perturbed."""

from __future__ import annotations


def _kg(value: float | None) -> str:
    return "none" if value is None else f"{value:.2f}"


BASELINE_LABELS = {
    "lightest_plan": "lightest training plan, open loop",
    "heaviest_plan": "heaviest training plan, open loop",
    "nearest_plan": "nearest training plan by sensed load, open loop",
    "linear_policy": "linear policy, closed loop",
    "gp_cop_frozen": "GP policy, COP input frozen to the nearest history's",
    "gp_policy": "GP policy",
}
"""How report.md and the tables name each ``npimitate.experiment.baselines`` controller."""


def baseline_lines(report: dict) -> list[str]:
    """report.md's baselines table: each controller's unperturbed range and perturbed lifts."""
    baselines = report.get("baselines")
    if not baselines:
        return []
    masses = baselines["perturbed_masses_kg"]
    lines = [
        "", "## Baselines", "",
        f"Every controller unperturbed over the sweep, and under {baselines['perturbed_runs']} "
        f"perturbations per mass (latent-action offsets of {baselines['scale']:g} teacher-path "
        f"standard deviations, start-posture offsets of {baselines['start_sigma_rad']:g} rad "
        "per joint; the same for every controller).", "",
        "| controller | lifts from 0 kg to (kg) | "
        + " | ".join(f"perturbed {m:g} kg" for m in masses) + " | perturbed, all |",
        "|---|---|" + "---|" * len(masses) + "---|",
    ]  # fmt: skip
    for name, row in baselines["controllers"].items():
        reach = _kg(row["max_stable_mass_kg"]) + (" (the sweep's top)" if row["censored"] else "")
        counts = row["perturbed_completed"] or ["—"] * len(masses)
        total = row["perturbed_total"]
        lines.append(
            f"| {BASELINE_LABELS.get(name, name)} | {reach} | "
            + " | ".join(str(c) for c in counts)
            + f" | {'—' if total is None else total} |"
        )
    return lines
