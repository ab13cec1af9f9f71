"""The results table over lift runs: one column per set of runs (``report.json`` records),
one row per result beside the paper's figure. ``npimitate table RUNS_DIR`` writes it for any
folder of runs; ``docs/make_tables.py`` writes the documents' tables with it."""

from __future__ import annotations

import json
from pathlib import Path


def load_records(folder: str | Path) -> dict[str, dict]:
    """Every ``*.json`` record in ``folder`` by name (``seed2`` before ``seed10``)."""
    paths = sorted(Path(folder).glob("*.json"), key=lambda p: (len(p.stem), p.stem))
    return {p.stem: json.loads(p.read_text()) for p in paths}


def span(values, spec=".2f") -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "none"
    lo, hi = format(min(values), spec), format(max(values), spec)
    return lo if lo == hi else f"{lo} to {hi}" if min(values) < 0 else f"{lo}-{hi}"


def _swept(record: dict) -> list[tuple[float, bool]]:
    """(mass, completed) of the policy's sweep, from a report.json or an evaluation.json."""
    masses = record["policy"].get("masses_kg", record.get("masses_kg"))
    return list(zip(masses, record["policy"]["stable"], strict=True))


def _lifts_to_1kg(record: dict) -> bool:
    """The policy completes every swept mass from 0 to 1.0 kg."""
    return all(ok for m, ok in _swept(record) if m <= 1.0 + 1e-9)


def range_to(record: dict) -> float | None:
    """The heaviest mass of the policy's run of completed lifts from 0 kg."""
    top = None
    for m, ok in _swept(record):
        if not ok:
            break
        top = m
    return top


def _cop_closer(record: dict) -> bool:
    versus = record["policy_vs_plan"]
    return versus["cop_rmse_policy"] < versus["cop_rmse_open_loop"]


def run_stopped(record: dict) -> bool:
    """The record is a run's manifest: the run stopped before it learned a policy."""
    return record.get("status") == "failed"


def plans_lift(record: dict, masses=(0.0, 1.0)) -> bool:
    by = {p["mass_kg"]: p for p in record["plans"]}
    return all(m in by and by[m]["completes_lift"] for m in masses)


def trials_per_seed(records: dict[str, dict], mass: float) -> str:
    """The kept planning run's trials of ``mass`` per seed, with the planning runs where more
    than one was needed (``trials/runs``)."""
    cells = []
    for r in records.values():
        plan = next((p for p in r["plans"] if p["mass_kg"] == mass), None)
        if plan is None:
            cells.append("-")
            continue
        runs = plan.get("attempts", 1)
        cells.append(f"{plan['trials']}" + (f"/{runs}" if runs > 1 else ""))
    return ", ".join(cells)


def _baseline(record: dict, name: str) -> dict | None:
    return (record.get("baselines") or {}).get("controllers", {}).get(name)


def _reach(records, name) -> str:
    rows = [_baseline(r, name) for r in records.values()]
    rows = [row for row in rows if row is not None]
    if not rows:
        return "not run"
    censored = sum(row["censored"] for row in rows)
    reach = [row["max_stable_mass_kg"] for row in rows]
    if all(m is None for m in reach):
        return "none lifts 0 kg"
    failed = sum(m is None for m in reach)
    return (f"to {span(reach, '.1f')} kg"
            + (f" ({censored} at the sweep's top)" if censored else "")
            + (f"; {failed} lift none" if failed else ""))  # fmt: skip


COMPARED = ("lightest_plan", "heaviest_plan", "nearest_plan", "linear_policy", "gp_cop_frozen")


def _perturbed(records) -> dict[str, str]:
    totals = {name: [] for name in (*COMPARED, "gp_policy")}
    for r in records.values():
        for name in totals:
            row = _baseline(r, name)
            totals[name].append(None if row is None else row["perturbed_total"])
    runs = [r.get("baselines") for r in records.values() if r.get("baselines")]
    if not runs or any(v is None for v in totals["gp_policy"]):
        return {"beats_all": "not run", "beats_frozen": "not run", "counts": "not run"}
    n = len(records)
    per_seed = runs[0]["perturbed_runs"] * len(runs[0]["perturbed_masses_kg"])
    gp = totals["gp_policy"]
    beats_all = sum(all(g > totals[b][i] for b in COMPARED) for i, g in enumerate(gp))
    beats_frozen = sum(g > f for g, f in zip(gp, totals["gp_cop_frozen"], strict=True))
    counts = ", ".join(f"{LABELS[name]} {sum(totals[name])}" for name in (*COMPARED, "gp_policy"))
    return {
        "beats_all": f"{beats_all} of {n}",
        "beats_frozen": f"{beats_frozen} of {n}",
        "counts": f"of {per_seed * n}: {counts}",
    }


LABELS = {"lightest_plan": "0 kg plan", "heaviest_plan": "1.0 kg plan",
          "nearest_plan": "nearest plan", "linear_policy": "linear policy",
          "gp_cop_frozen": "GP, COP frozen", "gp_policy": "GP policy"}  # fmt: skip


def _column(seeds: dict[str, dict]) -> dict[str, str]:
    """The figures of one set of seeds' ``report.json`` records, by row."""
    runs = {name: r for name, r in seeds.items() if not run_stopped(r)}
    stopped = [f"{name.removeprefix('seed')} ({r['error']})" for name, r in seeds.items()
               if run_stopped(r)]  # fmt: skip
    n = len(runs)
    if not n:
        return {"runs": f"0 of {len(seeds)}; stopped: seed " + "; seed ".join(stopped)}
    open_loop = [r["open_loop"]["max_stable_mass_kg"] for r in runs.values()]
    fails = sum(m is not None and m < 1.0 for m in open_loop)
    reach = [range_to(r) for r in runs.values()]
    gp_better = sum(r["holdout_mse"]["gp"] < r["holdout_mse"]["linear"] for r in runs.values())
    perturbed = _perturbed(runs)
    return {
        "runs": f"{n} of {len(seeds)}"
        + (f"; stopped: seed {'; seed '.join(stopped)}" if stopped else ""),
        "plans": f"{sum(plans_lift(r) for r in seeds.values())} of {len(seeds)} "
        f"(trials per seed, 0 kg: {trials_per_seed(seeds, 0.0)}; "
        f"1.0 kg: {trials_per_seed(seeds, 1.0)})",
        "open_loop": f"{fails} of {n} (lifts to {span(open_loop, '.1f')} kg)",
        "lifts": f"{sum(map(_lifts_to_1kg, runs.values()))} of {n} "
        + (f"(to {span(reach, '.1f')} kg)" if any(m is not None for m in reach)
           else "(none lifts 0 kg)"),
        "mse": f"{gp_better} of {n} "
        f"(GP {span([r['holdout_mse']['gp'] for r in runs.values()], '.1e')}, "
        f"linear {span([r['holdout_mse']['linear'] for r in runs.values()], '.2f')})",
        "cop": f"{sum(map(_cop_closer, runs.values()))} of {n} (policy "
        f"{span([r['policy_vs_plan']['cop_rmse_policy'] for r in runs.values()], '.3f')}, "
        f"0 kg plan "
        f"{span([r['policy_vs_plan']['cop_rmse_open_loop'] for r in runs.values()], '.3f')})",
        "beats_all": perturbed["beats_all"],
        "beats_frozen": perturbed["beats_frozen"],
        "perturbed": perturbed["counts"],
        **{f"reach_{name}": _reach(runs, name) for name in (*COMPARED, "gp_policy")},
        "limit": f"{span([r['robot_limit']['max_held_kg'] for r in runs.values()], '.1f')} kg",
        "variance": span([sum(r["latent"]["explained_variance"]) for r in runs.values()],
                          ".3f"),  # fmt: skip
        "seconds": span([r["seconds_total"] for r in runs.values()], ".0f"),
        "whole": _whole_plan_mse(runs),
        "map": _map_settled(seeds),
    }


def _whole_plan_mse(runs: dict[str, dict]) -> str:
    """The hold-out MSE on the compare mass's plan held out whole, GP against linear."""
    pairs = [(r["holdout_mse"]["gp_whole"], r["holdout_mse"]["linear_whole"])
             for r in runs.values() if "gp_whole" in r["holdout_mse"]]  # fmt: skip
    if not pairs:
        return ""
    better = sum(gp < linear for gp, linear in pairs)
    return (f"{better} of {len(pairs)} (GP {span([g for g, _ in pairs], '.1e')}, "
            f"linear {span([lin for _, lin in pairs], '.2f')})")  # fmt: skip


def _map_settled(seeds: dict[str, dict]) -> str:
    """How many of the MAP plans (every plan trial of every planned mass) settled within the
    planner's tolerance, and their SVI steps; records from before the count (``npimitate.lift/5``)
    planned with a trust region of 200 steps."""
    if not any("map" in p for r in seeds.values() for p in r["plans"]):
        return "not recorded (a trust region: 200 steps)"
    fits = [m for r in seeds.values() for p in r["plans"] for m in p.get("map") or []]
    if not fits:
        return ""
    if all(m["converged"] is None for m in fits):
        return f"no tolerance: {span([m['steps'] for m in fits], '.0f')} steps each"
    settled = [m["steps"] for m in fits if m["converged"]]
    stopped = [m["steps"] for m in fits if not m["converged"]]
    return (f"{len(settled)} of {len(fits)} (in {span(settled, '.0f')} steps"
            + (f"; the rest stopped at {span(stopped, '.0f')})" if stopped else ")"))


ROWS = (
    ("runs", "runs that learn a policy (the rows below are over these)", ""),
    ("plans", "0 kg and 1.0 kg plans that do the lift within the planner's budget (3 planning "
              "runs x 10 trials; trials/runs where more than one run was needed)", "all"),
    ("open_loop", "the open-loop 0 kg plan fails below 1.0 kg", "fails above 0.4 kg"),
    ("lifts", "the policy lifts every mass 0-1.0 kg", "0-1.2 kg"),
    ("mse", "GP hold-out MSE below the linear fit's (interleaved steps)", "0.023 / 0.339"),
    ("cop", "COP at 0.5 kg closer to the 0.5 kg plan's than the open-loop 0 kg plan's",
     "match closely"),
    ("beats_all", "perturbed lifts: the GP policy completes more than every baseline",
     "not reported"),
    ("beats_frozen", "perturbed lifts: the GP policy completes more than with its COP frozen",
     "not reported"),
    ("perturbed", "perturbed lifts completed, all seeds", "not reported"),
    ("reach_heaviest_plan", "unperturbed: the 1.0 kg plan open loop lifts from 0 kg", ""),
    ("reach_nearest_plan", "unperturbed: the nearest plan by sensed load lifts from 0 kg", ""),
    ("reach_linear_policy", "unperturbed: the linear policy closed loop lifts from 0 kg",
     "not run closed loop"),
    ("reach_gp_cop_frozen", "unperturbed: the GP with its COP frozen lifts from 0 kg", ""),
    ("limit", "heaviest mass a posture near the final pose holds still", "1.2 kg"),
    ("variance", "variance explained by 2 latent dimensions", "0.98"),
    ("seconds", "seconds per run (up to four at a time on 2 cores)", ""),
    ("whole", "GP hold-out MSE below the linear fit's (the 0.5 kg plan held out whole)", ""),
    ("map", "MAP plans whose SVI settled within the planner's tolerance", "not reported"),
)  # fmt: skip


def results_table(columns: list[tuple[str, dict[str, dict]]]) -> str:
    columns = [(head, _column(seeds)) for head, seeds in columns if seeds]
    head = "| result | paper | " + " | ".join(h for h, _ in columns) + " |\n|---|---|"
    head += "---|" * len(columns)
    lines = [f"| {label} | {paper} | " + " | ".join(c.get(key, "") for _, c in columns) + " |"
             for key, label, paper in ROWS]  # fmt: skip
    return head + "\n" + "\n".join(lines)


def seeds_label(records: dict) -> str:
    seeds = sorted(int(name.removeprefix("seed")) for name in records)
    if not seeds:
        return "no seeds"
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))
