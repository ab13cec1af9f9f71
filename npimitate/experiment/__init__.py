"""The lift experiment of the paper's section IV, end to end, in one namespace.

teacher -> latent space -> plans for the training masses -> histories -> GP policy (and the
linear baseline) -> open-loop and closed-loop mass sweeps -> a report.

``run_lift_experiment(config, out)`` does all of it and writes the run folder; the steps are also
public functions (``history_from_plan``, ``open_loop_sweep``, ``policy_sweep``...) so notebooks
and scripts reuse them. Each lives in the module of its stage, and this module gathers their
names for a reader who wants the whole experiment at hand:

- ``npimitate.experiment.lift_config``: the configuration, ``LiftExperimentConfig``, and the
  paper's masses;
- ``npimitate.experiment.teacher``: the demonstration and its latent space, ``load_teacher``;
- ``npimitate.experiment.histories``: the policy's state (``POLICY_INPUTS``) and its training
  histories;
- ``npimitate.experiment.lift_criterion``: the lift test;
- ``npimitate.experiment.planning_runs``: the planning runs of each mass, ``plan_masses``;
- ``npimitate.experiment.plan_records``: histories read back from plan folders,
  ``load_histories``;
- ``npimitate.experiment.policy_choice``: the policy's noise and prior mean, its fit and its
  controller;
- ``npimitate.experiment.evaluation``: the mass sweeps and the comparison with a plan;
- ``npimitate.models.kernels``: the policy's kernels by name;
- ``npimitate.experiment.stages``: the stages, one module each, in the order ``run_lift`` calls
  them;
- ``npimitate.experiment.lift_result``: the whole run in memory, ``run_lift``, and its
  ``LiftResult``; ``npimitate.experiment.lift_report`` builds ``report.json`` from it;
- ``npimitate.experiment.run_writer``: the run folder written from it, ``run_lift_experiment``.

Nothing in the package imports these names from here; each is loaded from its module on first
use (``__getattr__``).
"""

from __future__ import annotations

import importlib

# name -> the module that defines it: loaded on first use, so that importing one module of the
# package (the command line does, for its checks) does not import every stage
_MODULES = {
    "npimitate.experiment.evaluation": (
        "BLEND_MIN_GAP ComparisonRuns cop_rmse fallback_share history_blend history_separation "
        "mean_history_blend open_loop_sweep policy_sweep policy_vs_plan"
    ),
    "npimitate.experiment.histories": (
        "COP_FILTER DEFAULT_POLICY_INPUTS POLICY_INPUTS History filter_cop history_from_arrays "
        "history_from_plan policy_features stack_histories start_load starts_with_posture "
        "state_names uses_phase"
    ),
    "npimitate.experiment.lift_config": (
        "DEFAULT_COMPARE_KG DEFAULT_TRAIN_KG FULL_SWEEP_KG QUICK_SWEEP_KG LiftExperimentConfig"
    ),
    "npimitate.experiment.lift_criterion": (
        "LIFT_TOLERANCE completed_lifts lift_completed lift_gap lift_key_poses lift_radius "
        "lift_test plan_completes_lift"
    ),
    "npimitate.experiment.lift_result": (
        "LiftResult run_lift"
    ),
    "npimitate.experiment.plan_records": (
        "load_histories origin_of_plans"
    ),
    "npimitate.experiment.planning_runs": (
        "PlanningRun plan_masses plan_until_lift"
    ),
    "npimitate.experiment.policy_choice": (
        "DEFAULT_POLICY_MEAN DEFAULT_POLICY_NOISE ENTROPY_MARGIN_NATS POLICY_MEANS "
        "POLICY_NOISE_GRID POLICY_NOISE_VARIANCE SELECTED_PRIOR_MEANS check_policy_mean "
        "check_policy_noise choose_noise choose_policy fit_policies fit_policy_as_configured "
        "gate_threshold noise_prior noise_variances policy_controller prior_means_for "
        "prior_means_of select_policy_noise"
    ),
    "npimitate.experiment.run_writer": (
        "run_lift_experiment write_lift_result"
    ),
    "npimitate.experiment.teacher": (
        "Teacher load_teacher"
    ),
    "npimitate.models.kernels": (
        "KERNELS kernel_prior parse_kernel_names"
    ),
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names.split()}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
