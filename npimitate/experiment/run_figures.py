"""The figures of a lift run (``npimitate.experiment.lift_result.LiftResult``): the paper's figures
2-7 redrawn from the run, its holding maps and its calibration, as PNG files in the run folder's
``figures/``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from npimitate.experiment.evaluation import ComparisonRuns, open_loop_sweep
from npimitate.experiment.histories import policy_features, starts_with_posture
from npimitate.inference.runtime_policy import RuntimePolicy
from npimitate.io.plan_io import mass_tag, trials_dataset
from npimitate.io.runfolder import atomic_path
from npimitate.progress import ProgressCallback, silent
from npimitate.report.figures.calibration import plot_calibration
from npimitate.report.figures.holding import plot_holding_map
from npimitate.report.figures.latent import plot_latent_path
from npimitate.report.figures.planning import plot_planning_trials
from npimitate.report.figures.policy import (
    plot_load_policy_field,
    plot_policy_field,
    plot_state_sequences,
)
from npimitate.report.figures.traces import HEAVIER_TRACE, plot_policy_vs_plan
from npimitate.sim.lift_task import CONTROL_DT
from npimitate.sim.robot import COMPLIANT, ServoProfile


class FigureWriter:
    """Saves figures into ``folder/figures`` and records each one (caption -> path in the run
    folder) in ``captions``, for report.md."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        (self.folder / "figures").mkdir(parents=True, exist_ok=True)
        self.captions: dict[str, str] = {}

    def save(self, caption: str, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        with atomic_path(self.folder / "figures" / name) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        plt.close(fig)
        self.captions[caption] = f"figures/{name}"


def draw_run_figures(
    result, folder: Path, *, progress: ProgressCallback = silent, log=print
) -> dict[str, str]:
    """Draw the figures of the ``LiftResult`` ``result`` into ``folder/figures``: the paper's
    figures 2-7, the holding maps and the calibration. Returns caption -> path in ``folder``."""
    config, latent = result.config, result.teacher.latent
    plans = {m: planned.result for m, planned in result.plans.items()}
    histories, controller = result.histories, result.evaluation.controller
    out = FigureWriter(folder)
    progress("figures", 0, 6)
    executed = np.vstack([plans[config.train_masses_kg[0]].history_states[:, : latent.latent_dim]])
    fig = plot_latent_path(
        executed, latent, dt=result.teacher.demo.dt,
        title="State history of the 0 kg plan in latent space",
    )  # fmt: skip
    out.save("Fig. 2: latent posture space", "fig2_latent_path.png", fig)
    for m in config.train_masses_kg:
        fig = plot_planning_trials(trials_dataset(plans[m]))
        out.save(f"Fig. 3: planning trials at {m:g} kg", f"fig3_planning_{mass_tag(m)}kg.png", fig)
    progress("figures", 2, 6)
    runtime = RuntimePolicy(result.fit.policy)
    labelled = {f"{h.mass_kg:g} kg plan": h.states for h in histories}
    if starts_with_posture(histories):
        fig = plot_policy_field(runtime.batch, labelled, threshold=controller.entropy_threshold,
                                latent_dim=latent.latent_dim)  # fmt: skip
        out.save("Fig. 4: policy field with entropy gate", "fig4_policy_field.png", fig)
    elif policy_features(config.policy_inputs) == ("cop", "load", "phase"):
        fig = plot_load_policy_field(
            runtime.batch, labelled,
            {f"{h.mass_kg:g} kg plan": h.latent_postures for h in histories},
            threshold=controller.entropy_threshold,
        )  # fmt: skip
        out.save("Fig. 4: policy over phase and load, with entropy gate",
                 "fig4_policy_field.png", fig)  # fmt: skip
    else:
        log(f"figures: no fig. 4: the policy's state ({config.policy_inputs}) holds no latent "
            "posture to draw its field over")  # fmt: skip
    labelled = {f"{h.mass_kg:g} kg plan": h.posture_and_cop() for h in histories}
    m = config.compare_mass_kg
    runs_at_m = result.comparison.runs
    policy_states = np.column_stack(
        [np.asarray(latent.encode(runs_at_m.policy.joint_angles[0])), runs_at_m.policy.cop[0]]
    )
    fig = plot_state_sequences(labelled, {f"policy at {m:g} kg": policy_states})
    out.save("Fig. 5: state sequences", "fig5_state_sequences.png", fig)
    progress("figures", 4, 6)
    nominal = result.nominal.result

    def trace(rollout, actions):
        return {
            "z1": np.asarray(latent.encode(rollout.joint_angles[0]))[:, 0],
            "action_z1": np.asarray(actions)[:, 0],
            "pitch_rate": rollout.pitch_rate[0],
            "cop": rollout.cop[0],
        }

    plan_m = plans[m]
    runs = {
        "open loop": trace(runs_at_m.open_loop, nominal.plan),
        "plan": {
            "z1": plan_m.history_states[:, 0],
            "action_z1": plan_m.plan[:, 0],
            "pitch_rate": plan_m.history_states[:, -1],
            "cop": plan_m.history_states[:, -2],
        },
        "policy": trace(runs_at_m.policy, runs_at_m.policy_actions),
    }
    if runs_at_m.open_loop_heavier is not None:
        runs[HEAVIER_TRACE] = trace(runs_at_m.open_loop_heavier, result.heaviest.result.plan)
    fig = plot_policy_vs_plan(runs, mass_kg=m)
    out.save(f"Fig. 6: the GP policy vs the {m:g} kg plan, beside the 0 kg plan (the paper's "
             "baseline) and the heaviest training plan run open loop", "fig6_policy_vs_plan.png",
             fig)  # fmt: skip
    if config.filmstrip and filmstrip_or_warning(
        log, folder, latent, nominal, result.nominal.mass_kg, plans[m].plan, m, runs_at_m,
        servo=config.servo,
    ):  # fmt: skip
        out.captions["Fig. 7: filmstrip"] = "figures/fig7_filmstrip.png"
    if result.holding is not None:
        fig = plot_holding_map(result.holding.maps, result.teacher.path)
        out.save("Robot's limit: holding maps near the lift's key poses", "holding_map.png", fig)
    if result.calibration is not None:
        fig = plot_calibration(result.calibration.record())
        out.save("Calibration: predicted against measured lift success", "calibration.png", fig)
    progress("figures", 6, 6)
    return out.captions


def filmstrip_or_warning(log, *args, **kwargs) -> Path | None:
    """``draw_filmstrip(*args, **kwargs)``, or, where this machine cannot draw (no OpenGL, or a
    ``MUJOCO_GL`` that names no backend), one warning through ``log`` and None: the run goes on
    without figure 7."""
    from npimitate.sim.render import RenderingUnavailable

    try:
        return draw_filmstrip(*args, **kwargs)
    except RenderingUnavailable as reason:
        log(f"warning: figure 7 (the filmstrip) skipped: {reason}")
        return None


def draw_filmstrip(
    folder: Path, latent, nominal, nominal_mass: float, plan_m: np.ndarray, m: float,
    runs_at_m: ComparisonRuns, *, servo: ServoProfile = COMPLIANT,
) -> Path:  # fmt: skip
    """Figure 7, ``folder/figures/fig7_filmstrip.png``: the nominal plan at its own mass, the
    nominal plan at ``m``, the policy at ``m`` and the plan for ``m`` (``plan_m``), six frames
    each over the whole motion."""
    from npimitate.sim.render import render_frames, save_filmstrip

    m0 = nominal_mass
    at_zero = open_loop_sweep(latent, nominal.plan, [m0], servo=servo)
    planned = open_loop_sweep(latent, plan_m, [m], servo=servo)
    times = np.linspace(0.0, (len(nominal.plan) - 1) * CONTROL_DT, 6)
    rows = [
        (f"plan {m0:g} kg, actual {m0:g} kg", at_zero, m0),
        (f"plan {m0:g} kg, actual {m:g} kg", runs_at_m.open_loop, m),
        (f"GP policy, actual {m:g} kg", runs_at_m.policy, m),
        (f"plan {m:g} kg, actual {m:g} kg", planned, m),
    ]
    strip = [(label, render_frames(rollout.states[0], times, mass=mass))
             for label, rollout, mass in rows]  # fmt: skip
    path = Path(folder) / "figures" / "fig7_filmstrip.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # the temporary name keeps the .png suffix
        save_filmstrip(tmp, strip, times=times)
    return path
