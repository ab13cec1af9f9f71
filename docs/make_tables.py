"""Write the results tables of README.md and docs/results.md from the committed run records.

    python docs/make_tables.py          # rewrite the tables in place
    python docs/make_tables.py --check  # exit 1 if a document's table differs from the records

The records are in ``docs/runs/``: ``default/seedN.json`` (``report.json`` of ``npimitate lift
--seed N``), ``servo_other/seedN.json`` (the same with the other servo profile),
``quick/seedN.json`` (``lift --quick``), ``quick_trust_region/seedN.json`` (the same with the
plan MAP's trust region, docs/results.md), ``com_prelean/seedN.json`` (``lift`` with the
retargeting's centre-of-mass pre-lean in place of the learned lean), ``single/NAME.json`` (one
``lift`` each) and ``posture_phase/seedN.json`` (``--policy-inputs posture+cop+phase``, a
hypothesis of docs/results.md)
and ``calibration/NAME.json`` (``report.json`` of a ``lift`` with its calibration) and
``planner_balance/NAME.json`` (``python studies/planner_balance.py``, rows of seeds) and
``planning/seedN.json`` (``python benchmarks/planning.py --seed N`` over planning models).
A table sits in a document between the lines ``<!-- table:NAME -->`` and
``<!-- /table:NAME -->``.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from npimitate.report.tables import (
    load_records,
    plans_lift,
    range_to,
    results_table,
    run_stopped,
    seeds_label,
    span,
    trials_per_seed,
)

DOCS = Path(__file__).resolve().parent
RUNS = DOCS / "runs"
DOCUMENTS = (DOCS.parent / "README.md", DOCS / "results.md")


def _load(folder: str) -> dict[str, dict]:
    return load_records(RUNS / folder)


def default_table() -> str:
    """The paper's results and the baselines over the seeds, for each servo profile (the
    default's records in ``default/``, the other's in ``servo_other/``)."""
    default, other = _load("default"), _load("servo_other")
    name = next(iter(default.values()))["robot"]["servo_profile"] if default else "?"
    other_name = next(iter(other.values()))["robot"]["servo_profile"] if other else "?"
    return results_table([(f"default (`{name}` servos), {seeds_label(default)}", default),
                   (f"`--servo {other_name}`, {seeds_label(other)}", other)])  # fmt: skip


def quick_table() -> str:
    """The same rows for ``lift --quick`` over its seeds (``quick/``), beside the same with the
    plan MAP's trust region in place of its reach prior (``quick_trust_region/``)."""
    quick, trust = _load("quick"), _load("quick_trust_region")
    return results_table([(f"`--quick`, {seeds_label(quick)}", quick),
                          (f"`--quick`, trust-region plans, {seeds_label(trust)}", trust)])


def balance_table() -> str:
    """The sensor-learned lean (the default's records) beside the centre-of-mass pre-lean of
    the retargeting (``com_prelean/``), same seeds, same servos."""
    learned, prelean = _load("default"), _load("com_prelean")
    if any(r["robot"]["servo_profile"] != "compliant" for r in learned.values()):
        learned = _load("servo_other")  # the pre-lean's records are of compliant servos
    lines = []
    for label, seeds in (("lean learned from static holds (sensors only)", learned),
                         ("centre of mass computed from the model (pre-lean)", prelean)):
        runs = {k: r for k, r in seeds.items() if not run_stopped(r)}
        reach = [range_to(r) for r in runs.values()]
        lines.append(
            f"| {label} | {sum(plans_lift(r) for r in seeds.values())} of {len(seeds)} "
            f"| {trials_per_seed(seeds, 0.0)} | {trials_per_seed(seeds, 1.0)} "
            f"| {span([r['open_loop']['max_stable_mass_kg'] for r in runs.values()], '.1f')} "
            f"| {span(reach, '.1f')} |"
        )
    head = ("| balance | 0 and 1.0 kg plans that lift | trials, 0 kg (trials/runs) | trials, "
            "1.0 kg | open-loop 0 kg plan lifts to (kg) | policy lifts from 0 kg to (kg) |"
            "\n|" + "---|" * 6)
    return head + "\n" + "\n".join(lines)


def lean_table() -> str:
    """Per training mass over the default's seeds: the static holds, the COP's slope against the
    lean they measured, the lean prior they gave and the plan's own lean."""
    runs = {k: r for k, r in _load("default").items() if not run_stopped(r)}
    lines = []
    for mass in (0.0, 1.0):
        plans = [p for r in runs.values() for p in r["plans"] if p["mass_kg"] == mass]
        leans = [p["lean"] for p in plans if p.get("lean") and p["lean"]["prior"]]
        if not leans:
            continue
        prior = [x["prior"] for x in leans]
        slopes = [b for x in prior for b in x["cop_per_rad"]]
        lines.append(
            f"| {mass:g} | {span([x['holds'] for x in prior], 'd')} "
            f"({span([x['tipped'] for x in prior], 'd')} tipped) "
            f"| {span(slopes, '.1f')} "
            f"| {span([x['prior_lean_rad']['mean'] for x in prior], '.3f')} / "
            f"{span([x['prior_lean_rad']['max'] for x in prior], '.3f')} "
            f"| {leans[0]['prior_scale_rad']:g} "
            f"| {span([x['plan_lean_rad']['mean'] for x in leans], '.3f')} / "
            f"{span([x['plan_lean_rad']['max'] for x in leans], '.3f')} |"
        )
    head = ("| mass (kg) | static holds per seed | COP per rad of lean | prior lean, mean / max "
            "over the motion (rad) | prior scale (rad) | plan's lean, mean / max (rad) |\n|"
            + "---|" * 6)  # fmt: skip
    return head + "\n" + "\n".join(lines)


def single_table() -> str:
    """One ``lift`` each at the default settings on other teachers and robots."""
    runs = _load("single")
    labels = {"synthetic": "`--demo synthetic`", "raise": "raise both hands (Bandai clip)",
              "rigid": "`--servo rigid`"}  # fmt: skip
    rows = []
    for name, r in runs.items():
        plans = " / ".join("yes" if p["completes_lift"] else "no" for p in r["plans"])
        if r.get("status") == "failed":  # the run's manifest: it stopped before a policy
            rows.append(f"| {labels.get(name, name)} | {plans} | the run stopped: {r['error']} "
                        "| | | | | | |")  # fmt: skip
            continue
        versus, robust = r["policy_vs_plan"], r.get("robustness") or {}
        rows.append(
            f"| {labels.get(name, name)} | {plans} | {r['open_loop']['max_stable_mass_kg']} | "
            f"{_fmt_range(r['policy']['stable_range_kg'])} | "
            f"{r['holdout_mse']['gp']:.1e} / {r['holdout_mse']['linear']:.2f} | "
            f"{versus['cop_rmse_policy']:.3f} / {versus['cop_rmse_open_loop']:.3f} | "
            f"{robust.get('policy_completed', '-')} / {robust.get('plan_completed', '-')} | "
            f"{r['robot_limit']['max_held_kg']} | {r['seconds_total']:.0f} |"
        )
    head = ("| run (seed 0) | plans 0 / 1.0 / 0.5 kg lift | open-loop 0 kg plan lifts to (kg) | "
            "policy lifts (kg) | hold-out MSE GP / linear | COP RMSE at 0.5 kg, policy / 0 kg "
            "plan | perturbed 1.0 kg lifts, policy / plan (of 20) | final-pose limit (kg) | s |"
            "\n|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    return head + "\n" + "\n".join(rows)


def _fmt_range(value) -> str:
    return "none" if value is None else f"{value[0]:g}-{value[1]:g}"


def calibration_table() -> str:
    """Per mass, the predicted probability of a completed lift against the measured rate, with
    the Brier score, of each ``lift`` in ``calibration/``."""
    rows = []
    for name, r in _load("calibration").items():
        cal = r["calibration"]
        cells = " | ".join(
            f"{p:.2f} / {m:.2f}"
            for p, m in zip(cal["predicted_probability"], cal["measured_rate"], strict=True)
        )
        rows.append(f"| {name} | {cells} | {cal['brier']:.3f} | {cal['brier_unperturbed']:.3f} |")
        masses = cal["masses_kg"]
    head = ("| run | " + " | ".join(f"{m:g} kg" for m in masses)
            + " | Brier score | Brier score of one unperturbed try |\n|"
            + "---|" * (len(masses) + 3))  # fmt: skip
    return head + "\n" + "\n".join(rows)


MODE_LABELS = {
    "retargeted": "pre-leaned by the centre of mass computed from the model, no lean axis",
    "lean": "unbalanced, the lean axis explored alone (slow held offsets, no holds)",
}


def planner_balance_table() -> str:
    """Per mode of ``studies/planner_balance.py``: the seeds whose 0 kg and 1.0 kg plans do the
    lift within one planning run, their trials, and the lifting 0 kg plans' open-loop ranges."""
    rows = [r for record in _load("planner_balance").values() for r in record["rows"]]
    lines = []
    for mode, label in MODE_LABELS.items():
        mine = [r for r in rows if r["mode"] == mode]
        seeds = sorted({r["seed"] for r in mine})
        if not seeds:
            continue
        by = {(r["seed"], r["mass_kg"]): r for r in mine}
        lifts = {key: r["completes_lift"] for key, r in by.items()}

        def trials(mass, by=by, seeds=seeds):
            return ", ".join(str(by[(s, mass)]["trials"]) for s in seeds if (s, mass) in by)

        light = sum(bool(lifts.get((s, 0.0))) for s in seeds)
        heavy = sum(bool(lifts.get((s, 1.0))) for s in seeds)
        both = sum(bool(lifts.get((s, 0.0)) and lifts.get((s, 1.0))) for s in seeds)
        ranges = [by[(s, 0.0)]["open_loop_range_kg"] for s in seeds if lifts.get((s, 0.0))]
        leans = [by[(s, m)]["max_lean_rad"] for s in seeds for m in (0.0, 1.0)
                 if lifts.get((s, m)) and by[(s, m)]["max_lean_rad"] is not None]  # fmt: skip
        lines.append(
            f"| {label} | {light} of {len(seeds)} | {heavy} of {len(seeds)} "
            f"| {both} of {len(seeds)} "
            f"| {trials(0.0)} | {trials(1.0)} "
            f"| {'none' if not ranges else span(ranges, 'g') + ' kg'} "
            f"| {span(leans, '.2f') if leans else '-'} |"
        )
    head = ("| planner | 0 kg plans that lift | 1.0 kg plans that lift | both | trials, 0 kg "
            "(10: budget spent) | trials, 1.0 kg | the lifting 0 kg plans lift open loop "
            "from 0 kg to | largest lean of a lifting plan (rad) |\n|" + "---|" * 8)
    return head + "\n" + "\n".join(lines)


def planning_table() -> str:
    """Per planning DBN and dynamics approximation of ``benchmarks/planning.py``: the seeds whose
    1.0 kg plan does the lift, the trials per seed, and seed 0's seconds and latent RMSE."""
    records = _load("planning")
    seeds = sorted(int(name.removeprefix("seed")) for name in records)
    variants = {}
    for seed in seeds:
        for v in records[f"seed{seed}"]["variants"]:
            variants.setdefault((v["plan_model"], v["dynamics_approximation"]), {})[seed] = v
    names = {"mean_rollout": "mean rollout", "state_space": "state space"}
    lines = []
    for (model, approximation), by_seed in variants.items():
        lifted = sum(v["completes_lift"] for v in by_seed.values())
        first = by_seed.get(0)
        alone = ("" if first is None else
                 f"{first['seconds']:.0f} s, {first['latent_rmse_to_teacher']:.3f}")  # fmt: skip
        lines.append(
            f"| {names[model]} / {approximation.upper()} | {lifted} of {len(by_seed)} "
            f"| {', '.join(str(by_seed[s]['trials']) for s in sorted(by_seed))} | {alone} |"
        )
    head = ("| planning DBN / dynamics approximation | 1.0 kg plans that do the lift | trials per "
            "seed (10: budget spent) | seed 0 alone: s, latent RMSE to the teacher |\n|"
            + "---|" * 4)  # fmt: skip
    return head + "\n" + "\n".join(lines)


TABLES = {"default": default_table, "quick": quick_table, "balance": balance_table,
          "lean": lean_table,
          "planning": planning_table, "single": single_table,
          "calibration": calibration_table, "planner_balance": planner_balance_table}  # fmt: skip


def render(text: str) -> str:
    """``text`` with every marked table replaced by its current form."""
    for name, make in TABLES.items():
        pattern = re.compile(rf"(<!-- table:{name} -->\n)(?:.*?\n)?(<!-- /table:{name} -->)", re.S)
        if pattern.search(text):
            table = make()
            text = pattern.sub(lambda m, t=table: m.group(1) + t + "\n" + m.group(2), text)
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    stale = []
    for path in DOCUMENTS:
        text = path.read_text()
        new = render(text)
        if new != text:
            stale.append(path.name)
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print(f"tables out of date in {', '.join(stale)}: run python docs/make_tables.py")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
