"""The calibration figure: the predicted probability of a completed lift against the rate measured
under perturbations, per mass (``npimitate.experiment.calibration``)."""

from __future__ import annotations

import numpy as np


def plot_calibration(record: dict):
    """Two panels from a ``Calibration.record()``: both rates over the mass, with the measured
    rate's binomial standard error; and predicted against measured, one point per mass, beside
    the diagonal of a calibrated forecast. Returns the figure."""
    import matplotlib.pyplot as plt

    masses = np.asarray(record["masses_kg"], dtype=float)
    predicted = np.asarray(record["predicted_probability"], dtype=float)
    measured = np.asarray(record["measured_rate"], dtype=float)
    runs = int(record["runs"])
    se = np.sqrt(measured * (1.0 - measured) / max(runs, 1))
    fig, (ax_mass, ax_rel) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    ax_mass.plot(masses, predicted, "o-", label=f"predicted ({len(record['draws'])} NUTS draws)")
    ax_mass.errorbar(masses, measured, yerr=se, fmt="s--", capsize=3,
                     label=f"measured ({runs} perturbed runs)")  # fmt: skip
    ax_mass.plot(masses, np.asarray(record["unperturbed"], dtype=float), "kx", ms=7,
                 label="MAP policy, unperturbed")  # fmt: skip
    ax_mass.set(xlabel="object mass (kg)", ylabel="P(lift completed)", ylim=(-0.05, 1.05))
    ax_mass.legend(fontsize=8, loc="lower left")
    ax_rel.plot([0, 1], [0, 1], color="0.6", lw=1, label="calibrated")
    ax_rel.scatter(predicted, measured, c=masses, cmap="viridis", zorder=3)
    for m, p, r in zip(masses, predicted, measured, strict=True):
        ax_rel.annotate(f"{m:g}", (p, r), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax_rel.set(xlabel="predicted", ylabel="measured", xlim=(-0.05, 1.05), ylim=(-0.05, 1.05),
               title=f"Brier score {record['brier']:.3f} "
                     f"(one unperturbed try: {record['brier_unperturbed']:.3f})")  # fmt: skip
    ax_rel.set_aspect("equal")
    ax_rel.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig
