"""``report.md`` and the summary table ``npimitate lift`` prints, from a ``report.json`` dict
(``npimitate.report.schema``): the measured figures beside the paper's."""

from __future__ import annotations

from typing import Any

import numpy as np

from npimitate.report.baselines import baseline_lines
from npimitate.report.posteriors import calibration_lines, posterior_lines
from npimitate.report.schema import PAPER


def _fmt(value: Any, spec: str = ".3f") -> str:
    if value is None:
        return "—"
    if isinstance(value, (list, tuple)):
        return "–".join(_fmt(v, ".2f") for v in value)
    if isinstance(value, float):
        return format(value, spec)
    return str(value)


def _kg(value: float | None) -> str:
    """A mass to three significant digits, always with a decimal point (1.0, 0.375, 0.55)."""
    text = _fmt(value, ".3g")
    return text if value is None or "." in text or "e" in text else text + ".0"


def comparison_rows(report: dict) -> list[tuple[str, str, str]]:
    """(quantity, paper, measured) rows for the summary table and report.md."""
    trained = " & ".join(f"{m:g}" for m in report["policy"]["trained_on_kg"])
    rows = [
        (
            "variance explained by 2 latent dims",
            _fmt(PAPER["latent_explained_variance"]),
            _fmt(float(np.sum(report["latent"]["explained_variance"]))),
        ),
        (
            "open-loop 0 kg plan: max stable mass (kg)",
            _fmt(PAPER["open_loop_max_stable_mass_kg"], ".1f"),
            _kg(report["open_loop"]["max_stable_mass_kg"]),
        ),
        (
            f"GP policy (paper: trained 0 & 1 kg; here {trained} kg): stable range (kg)",
            _fmt(PAPER["policy_stable_range_kg"]),
            _fmt(report["policy"]["stable_range_kg"]),
        ),
        (
            "hold-out MSE, GP policy",
            _fmt(PAPER["holdout_mse"]["gp"]),
            _fmt(report["holdout_mse"]["gp"], ".2g"),
        ),
        (
            "hold-out MSE, linear least squares",
            _fmt(PAPER["holdout_mse"]["linear"]),
            _fmt(report["holdout_mse"]["linear"], ".2g"),
        ),
        _cop_row(report["policy_vs_plan"]),
    ]
    rows[2:2] = _heavier_plan_rows(report)  # beside the 0 kg plan's
    return rows + _robustness_rows(report) + _robot_limit_rows(report)


def _robustness_rows(report: dict) -> list[tuple[str, str, str]]:
    robust = report.get("robustness")
    if not robust:
        return []
    return [
        (
            f"lifts completed at {robust['mass_kg']:g} kg under small action perturbations: "
            "policy / plan open loop",
            "not reported",
            f"{robust['policy_completed']} / {robust['plan_completed']} of {robust['runs']}",
        )
    ]


def _cop_row(versus: dict) -> tuple[str, str, str]:
    quantity = (
        f"COP RMSE to the plan for the untrained mass (paper 0.5, here {versus['mass_kg']:g} kg): "
        "policy / open loop"
    )
    measured = f"{_fmt(versus['cop_rmse_policy'])} / {_fmt(versus['cop_rmse_open_loop'])}"
    if "cop_rmse_open_loop_heavier" in versus:
        quantity += " (0 kg plan / heavier plan)"
        measured += f" / {_fmt(versus['cop_rmse_open_loop_heavier'])}"
    return quantity, "policy ≈ plan (fig. 6)", measured


def _heavier_plan_rows(report: dict) -> list[tuple[str, str, str]]:
    heavier = report.get("open_loop_heavier")
    if not heavier:
        return []
    return [
        (
            f"open-loop {heavier['plan_mass_kg']:g} kg plan (the heavier history): "
            "max stable mass (kg)",
            "not reported",
            _kg(heavier["max_stable_mass_kg"]),
        )
    ]


def _robot_limit_rows(report: dict) -> list[tuple[str, str, str]]:
    limit = report.get("robot_limit")
    if not limit:
        return []
    return [
        (
            "heaviest mass a posture near the offering pose holds still (kg)",
            f"{PAPER['feasible_max_kg']:.1f} (feasible range)",
            _kg(limit["max_held_kg"]),
        )
    ]


def limit_lines(report: dict) -> list[str]:
    """report.md's "Where the policy stops" section: the limit probe and the holding map."""
    probe, limit = report.get("limit_probe"), report.get("robot_limit")
    if not probe and not limit:
        return []
    lines = ["", "## Where the policy stops", ""]
    if probe:
        lines += [
            f"Planned at {probe['mass_kg']:g} kg, the first swept mass above the policy's range: "
            f"stable plan {'found' if probe['stable_plan_exists'] else 'not found'}, "
            f"{'it completes' if probe['plan_completes_lift'] else 'no plan completes'} the lift "
            f"— {probe['verdict']}.",
            "",
        ]
    if limit:
        heaviest = limit["max_held_kg"]
        lines += [
            f"Holding maps: postures within the lift test's radius of its key poses, each held "
            f"still for {limit['hold_s']:.0f} s with the object (`holding_map.json`). A lift must "
            "pass near the deepest pose and end near the offering pose.",
            "",
            "| pose | postures | "
            + " | ".join(f"{m:g} kg" for m in limit["masses_kg"])
            + " | heaviest held |",
            "|---|---|" + "---|" * len(limit["masses_kg"]) + "---|",
        ]
        for name, pose in limit["poses"].items():
            cells = " | ".join(f"{100 * s:.0f} %" for s in pose["share_held"])
            held = pose["max_held_kg"]
            lines.append(
                f"| {name} | {pose['postures']} | {cells} | "
                f"{'none' if held is None else f'{held:g} kg'} |"
            )
        lines += [
            "",
            "No posture near the offering pose holds any swept mass."
            if heaviest is None
            else f"No lift can end holding more than {heaviest:g} kg.",
        ]
    return lines


def sweep_outcomes(run: dict) -> dict[float, str]:
    """Mass -> "lift completed", "upright, no lift" or "falls" for one sweep of report.json
    ("fails" where an older report has no ``upright``)."""
    upright = run.get("upright", [None] * len(run["stable"]))
    outcomes = {}
    for m, ok, up in zip(run["masses_kg"], run["stable"], upright, strict=True):
        if ok:
            outcomes[m] = "lift completed"
        else:
            outcomes[m] = "fails" if up is None else ("upright, no lift" if up else "falls")
    return outcomes


def _robot_line(robot: dict | None) -> str:
    if not robot:
        return ""
    name = robot.get("servo_profile", "custom")
    return (
        f" Servos: {name}, kp {robot['servo_kp']:g} N m/rad, kv {robot['servo_kv']:g} N m s/rad"
        + (", targets interpolated across the physics substeps." if robot.get("servo_interpolate")
           else ".")
    )


def _pace_line(pace: dict | None) -> str:
    if not pace or pace["time_scale"] == 1.0:
        return ""
    return (
        f" Played {pace['time_scale']:.2f} times slower than demonstrated, so that no joint moves "
        f"faster than {pace['speed_limit_rad_s']:g} rad/s."
    )


def _balance_line(balance: dict | None) -> str:
    if not balance:
        return ""
    planner = (
        " The planner's latent space has the lean of the legs about the ankles as a further "
        "axis; the robot learns the lean that balances the motion from static holds (the COP "
        "its feet sense), and the plan infers it." if balance.get("lean_axis") else ""
    )
    if balance["limit"] is None or balance["frames"] == 0:
        return planner
    return (
        f" Balanced by the centre-of-mass comparison (it reads the simulator's masses): "
        f"{balance['frames']} frames' legs turned back (at most {balance['max_lean_rad']:.3f} "
        f"rad) so that the static centre of mass at 0 kg lies at most at {balance['limit']:g} "
        f"on the feet (-1 heel pads, 0 mid-foot, +1 toe pads)." + planner
    )


def render_markdown(report: dict, figures: dict[str, str], command: str, date: str) -> str:
    """``report.md``: the paper's table beside the measured one, the plans, and the figures."""
    demo = report["demo"]
    lines = [
        "# npimitate lift report",
        "",
        f"Command: `{command}` — {date}, seed {report['seed']}, "
        f"{report['seconds_total']:.0f} s in all." + _robot_line(report.get("robot")),
        "",
        f"Demonstration: `{demo['source']}` ({demo['frames']} frames"
        + (", **synthetic** teacher" if demo["synthetic"] else "")
        + ")."
        + _balance_line(demo.get("balance"))
        + _pace_line(demo.get("pace")),
        "",
        "| quantity | paper (HOAP-2, Webots) | measured (npimitate, MuJoCo) |",
        "|---|---|---|",
    ]
    lines += [f"| {q} | {p} | {m} |" for q, p, m in comparison_rows(report)]
    lines += ["", "## Plans", "",
              "| mass (kg) | stable | completes the lift | trials | planning runs | static holds "
              "(tipped) | lean, prior / plan, max (rad) | seconds | posterior converged |",
              "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for plan in report["plans"]:
        mass, seconds = plan["mass_kg"], plan["seconds"]
        converged = plan.get("posterior_converged")
        if not plan["stable"]:
            converged = "—"  # no posterior
        elif converged is None:
            converged = "not checked"
        lean = plan.get("lean") or {}
        prior = lean.get("prior")
        holds = "—" if not prior else f"{prior['holds']} ({prior['tipped']})"
        leans = "—" if not lean else (
            f"{'—' if not prior else format(prior['prior_lean_rad']['max'], '.3f')} / "
            f"{lean['plan_lean_rad']['max']:.3f}"
        )  # fmt: skip
        lines.append(
            f"| {mass:.2f} | {plan['stable']} | {plan.get('completes_lift', '—')} | "
            f"{plan['trials']} | {plan.get('attempts', 1)} | {holds} | {leans} | {seconds:.1f} "
            f"| {converged} |"
        )
    lines += ["", "## Mass sweeps", ""]
    if "noise_variance" in report["policy"]:
        policy_run = report["policy"]
        noise = ", ".join(f"{v:.3g}" for v in policy_run["noise_variance"])
        rule = "fitted by type-II MAP" if policy_run.get("noise") == "map" else "held fixed"
        mean = policy_run.get("prior_mean", "zero")
        mean = "the paper's constant" if mean == "zero" else f"`{mean}`"
        lines += [
            f"GP policy: kernel `{policy_run['kernel']}`, prior mean {mean}, "
            f"state `{policy_run.get('inputs', '?')}`, "
            f"noise variance {noise} (standardised actions, {rule}).",
            "",
        ]
    heavier = report.get("open_loop_heavier")
    columns = ["mass (kg)", "open-loop 0 kg plan"]
    columns += [f"open-loop {heavier['plan_mass_kg']:g} kg plan"] if heavier else []
    columns += ["GP policy", "steps on the 0 kg plan (entropy gate)"]
    lines += ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    open_loop, policy = sweep_outcomes(report["open_loop"]), sweep_outcomes(report["policy"])
    heavy = sweep_outcomes(heavier) if heavier else {}
    shares = dict(
        zip(report["policy"]["masses_kg"], report["policy"].get("fallback_share", []), strict=False)
    )
    for m in sorted(set(open_loop) | set(policy)):
        share = f"{100 * shares[m]:.0f} %" if m in shares else "—"
        cells = [f"{m:.2f}", open_loop.get(m, "—")]
        cells += [heavy.get(m, "—")] if heavier else []
        cells += [policy.get(m, "—"), share]
        lines.append("| " + " | ".join(cells) + " |")
    lines += limit_lines(report)
    lines += baseline_lines(report)
    lines += posterior_lines(report) + calibration_lines(report)
    if figures:
        lines += ["", "## Figures", ""]
        inputs = report["policy"].get("inputs", "posture+cop")
        if "posture" not in inputs.split("+"):  # the features, as histories.policy_features
            if any(caption.startswith("Fig. 4") for caption in figures):
                lines += [f"Fig. 4 is drawn over the motion's phase and the load at the start, "
                          f"not over latent postures: the policy's state, `{inputs}`, holds no "
                          f"latent posture.", ""]  # fmt: skip
            else:
                lines += [f"Fig. 4 (the policy field over latent postures) is not drawn: the "
                          f"policy's state, `{inputs}`, holds no latent posture.", ""]  # fmt: skip
        for caption, rel in figures.items():
            lines += [f"**{caption}**", "", f"![{caption}]({rel})", ""]
    return "\n".join(lines) + "\n"


def summary_table(report: dict):
    """A one-screen rich table: the paper's numbers beside the measured ones."""
    from rich.table import Table

    table = Table(title="npimitate lift: paper vs measured")
    table.add_column("quantity")
    table.add_column("paper", justify="right")
    table.add_column("measured", justify="right")
    for row in comparison_rows(report):
        table.add_row(*row)
    return table
