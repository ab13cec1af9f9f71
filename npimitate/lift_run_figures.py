"""The figures of a lift run (``npimitate.lift_run.LiftRun``): the paper's figures 2-7 redrawn
from the run, and its holding maps, into ``figures/``."""

from __future__ import annotations

import numpy as np

from npimitate.evaluation import open_loop_sweep
from npimitate.figures.calibration import plot_calibration
from npimitate.figures.holding import plot_holding_map
from npimitate.figures.latent import plot_latent_path
from npimitate.figures.planning import plot_planning_trials
from npimitate.figures.policy import plot_load_policy_field, plot_policy_field, plot_state_sequences
from npimitate.figures.traces import HEAVIER_TRACE, plot_policy_vs_plan
from npimitate.histories import policy_features, starts_with_posture
from npimitate.inference.runtime_policy import RuntimePolicy
from npimitate.plan_io import mass_tag, trials_dataset
from npimitate.runfolder import atomic_path
from npimitate.sim.lift_task import CONTROL_DT


class RunFigures:
    """``LiftRun``'s figures; they read the run's ``config``, ``folder``, ``log``, ``_step``,
    ``_compare_runs`` and ``_holding``, and record each figure in ``figures`` (caption -> path in
    the run folder)."""

    def _save_figure(self, caption: str, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        path = self.folder / "figures" / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        plt.close(fig)
        self.figures[caption] = f"figures/{name}"

    def figures_of_run(self, demo, latent, teacher, plans, histories, policy, controller,
                       calibration: dict | None = None) -> None:  # fmt: skip
        """The paper's figures 2-7 redrawn from this run, its holding maps and its calibration
        (``calibration``: ``report.json``'s record, None: no figure)."""
        config = self.config
        self._step("figures", 0, 6)
        executed = np.vstack([plans[config.train_masses_kg[0]].history_states[:, :2]])
        fig = plot_latent_path(
            executed, latent, dt=demo.dt, title="State history of the 0 kg plan in latent space"
        )
        self._save_figure("Fig. 2: latent posture space", "fig2_latent_path.png", fig)
        for m in config.train_masses_kg:
            fig = plot_planning_trials(
                trials_dataset(plans[m]), title=f"Planning trials at {m:g} kg"
            )
            self._save_figure(
                f"Fig. 3: planning trials at {m:g} kg", f"fig3_planning_{mass_tag(m)}kg.png", fig
            )
        self._step("figures", 2, 6)
        runtime = RuntimePolicy(policy)
        labelled = {f"{h.mass_kg:g} kg plan": h.states for h in histories}
        if starts_with_posture(histories):
            fig = plot_policy_field(runtime.batch, labelled, threshold=controller.entropy_threshold)
            self._save_figure(
                "Fig. 4: policy field with entropy gate", "fig4_policy_field.png", fig
            )
        elif policy_features(config.policy_inputs) == ("cop", "load", "phase"):
            fig = plot_load_policy_field(
                runtime.batch, labelled,
                {f"{h.mass_kg:g} kg plan": h.latent_postures for h in histories},
                threshold=controller.entropy_threshold,
            )  # fmt: skip
            self._save_figure(
                "Fig. 4: policy over phase and load, with entropy gate", "fig4_policy_field.png",
                fig,
            )  # fmt: skip
        else:
            self.log(f"figures: no fig. 4: the policy's state ({config.policy_inputs}) holds no "
                     "latent posture to draw its field over")  # fmt: skip
        labelled = {f"{h.mass_kg:g} kg plan": h.posture_and_cop() for h in histories}
        m = config.compare_mass_kg
        runs_at_m = self._compare_runs
        policy_states = np.column_stack(
            [np.asarray(latent.encode(runs_at_m.policy.joint_angles[0])), runs_at_m.policy.cop[0]]
        )
        fig = plot_state_sequences(labelled, {f"policy at {m:g} kg": policy_states})
        self._save_figure("Fig. 5: state sequences", "fig5_state_sequences.png", fig)
        self._step("figures", 4, 6)
        nominal = plans[config.train_masses_kg[0]]

        def trace(result, actions):
            return {
                "z1": np.asarray(latent.encode(result.joint_angles[0]))[:, 0],
                "action_z1": np.asarray(actions)[:, 0],
                "pitch_rate": result.pitch_rate[0],
                "cop": result.cop[0],
            }

        plan_m = plans[m]
        plan_trace = {
            "z1": plan_m.history_states[:, 0],
            "action_z1": plan_m.plan[:, 0],
            "pitch_rate": plan_m.history_states[:, 3],
            "cop": plan_m.history_states[:, 2],
        }
        runs = {
            "open loop": trace(runs_at_m.open_loop, nominal.plan),
            "plan": plan_trace,
            "policy": trace(runs_at_m.policy, runs_at_m.policy_actions),
        }
        if runs_at_m.open_loop_heavier is not None:
            heaviest = plans[max(config.train_masses_kg)]
            runs[HEAVIER_TRACE] = trace(runs_at_m.open_loop_heavier, heaviest.plan)
        fig = plot_policy_vs_plan(runs, mass_kg=m)
        self._save_figure("Fig. 6: policy vs plan", "fig6_policy_vs_plan.png", fig)
        if config.filmstrip:
            self.filmstrip(latent, plans, nominal)
        if self._holding is not None:
            fig = plot_holding_map(self._holding, teacher)
            self._save_figure("Robot's limit: holding maps near the lift's key poses",
                              "holding_map.png", fig)  # fmt: skip
        if calibration is not None:
            fig = plot_calibration(calibration)
            self._save_figure("Calibration: predicted against measured lift success",
                              "calibration.png", fig)  # fmt: skip
        self._step("figures", 6, 6)

    def filmstrip(self, latent, plans, nominal) -> None:
        """Figure 7: 0 kg plan at 0 kg, 0 kg plan at m, policy at m, the plan for m."""
        from npimitate.sim.render import render_frames, save_filmstrip

        m, m0 = self.config.compare_mass_kg, nominal.mass_kg
        runs_at_m = self._compare_runs
        at_zero = open_loop_sweep(latent, nominal.plan, [nominal.mass_kg], servo=self.config.servo)
        planned = open_loop_sweep(latent, plans[m].plan, [m], servo=self.config.servo)
        steps = len(nominal.plan)  # six frames over the whole motion
        times = np.linspace(0.0, (steps - 1) * CONTROL_DT, 6)
        rows = [
            (f"plan {m0:g} kg, actual {m0:g} kg", at_zero, m0),
            (f"plan {m0:g} kg, actual {m:g} kg", runs_at_m.open_loop, m),
            (f"GP policy, actual {m:g} kg", runs_at_m.policy, m),
            (f"plan {m:g} kg, actual {m:g} kg", planned, m),
        ]
        strip = [
            (label, render_frames(result.states[0], times, mass=mass))
            for label, result, mass in rows
        ]
        path = self.folder / "figures" / "fig7_filmstrip.png"
        with atomic_path(path) as tmp:  # the temporary name keeps the .png suffix
            save_filmstrip(tmp, strip, times=times)
        self.figures["Fig. 7: filmstrip"] = "figures/fig7_filmstrip.png"
