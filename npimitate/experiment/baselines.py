"""What the GP policy must beat, each run the same way: unperturbed over the mass sweep, and
perturbed (the same latent-action and start-posture offsets for every controller) at a few masses.

The controllers, by ``BASELINES`` name:

- ``lightest_plan``: the lightest training plan (0 kg) open loop, the paper's comparison;
- ``heaviest_plan``: the heaviest training plan open loop;
- ``nearest_plan``: the training plan whose mass the robot's feet sense nearest at the start
  (the load read at the first observation against each plan's start load; a lookup, no model),
  open loop;
- ``linear_policy``: the linear least-squares policy closed loop, on the GP's state;
- ``gp_cop_frozen``: the GP policy with its COP input replaced, at each step, by the COP of the
  training history nearest by sensed load: what the policy does without its feedback;
- ``gp_policy``: the GP policy closed loop.

Each is a controller (observation -> joint targets) with ``reset``, ``act``, ``targets`` and
``steps``, so ``npimitate.experiment.perturbation.PerturbedController`` offsets every one the same
way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import jax
import numpy as np

from npimitate.experiment.calibration import start_offsets
from npimitate.experiment.controller import PolicyController
from npimitate.experiment.histories import History, rest_foot_force, start_load
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.experiment.perturbation import PerturbedController, action_offsets
from npimitate.experiment.sweeps import max_stable_mass, stable_range
from npimitate.inference.joint_targets import joint_target_at, joint_targets
from npimitate.inference.keys import numpy_generator
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.lift_task import STAND_POSE, LiftTask, Observation
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.rollout import closed_loop, rollout, run_episodes
from npimitate.sim.sensors import foot_load

BASELINES = ("lightest_plan", "heaviest_plan", "nearest_plan", "linear_policy",
             "gp_cop_frozen", "gp_policy")  # fmt: skip
"""The controllers every report compares, the GP policy last."""


class PlanController:
    """A latent plan replayed open loop as a controller: action ``t`` of ``plans[k]``, where
    ``choose(obs)`` picks ``k`` at the episode's first observation (one plan: always it)."""

    def __init__(self, latent_space, plans: Sequence[np.ndarray],
                 choose: Callable[[Observation], int] | None = None):  # fmt: skip
        self.latent_space = latent_space
        self.plans = [np.asarray(p, dtype=float) for p in plans]
        self.choose = choose or (lambda obs: 0)
        self.reset()

    def reset(self) -> None:
        self._plan: np.ndarray | None = None
        self._first: np.ndarray | None = None
        self._t = 0
        self.chosen: int | None = None

    @property
    def steps(self) -> int:
        return self._t

    def act(self, obs: Observation) -> np.ndarray:
        if self._plan is None:
            self.chosen = int(self.choose(obs))
            self._plan = self.plans[self.chosen]
        action = self._plan[min(self._t, len(self._plan) - 1)]
        self._t += 1
        return action

    def targets(self, action: np.ndarray) -> np.ndarray:
        """As ``PolicyController.targets``: the lead-in out of the standing pose blended in."""
        decoded = np.asarray(self.latent_space.decode_one(action), dtype=float)
        if self._first is None:
            self._first = decoded
        return joint_target_at(decoded, self._first, self._t - 1, STAND_POSE)

    def __call__(self, obs: Observation) -> np.ndarray:
        return self.targets(self.act(obs))


def nearest_by_load(histories: Sequence[History], servo: ServoProfile = COMPLIANT):
    """``choose(obs)``: the index of the history whose start load (``start_load``) is nearest
    the load the feet sense at ``obs`` (``foot_load`` against ``rest_foot_force``)."""
    loads = np.array([start_load(h.mass_kg, servo) for h in histories])
    rest = rest_foot_force(servo)

    def choose(obs: Observation) -> int:
        return int(np.argmin(np.abs(loads - float(foot_load(obs.pressures, rest)))))

    return choose


class FrozenCopController(PolicyController):
    """A GP policy controller whose COP input at step ``t`` is the COP of the training history
    nearest by sensed load (``nearest_by_load``) at ``t``, not the sensed one."""

    def __init__(self, controller: PolicyController, histories: Sequence[History],
                 servo: ServoProfile = COMPLIANT):  # fmt: skip
        if "cop" not in controller.features:
            raise ValueError(
                f"FrozenCopController: the policy's state has no COP: {list(controller.features)}"
            )
        super().__init__(
            controller.latent_space, controller.policy, controller.nominal_actions,
            controller.entropy_threshold, cop_filter=controller.cop_filter,
            phase_steps=controller.phase_steps, features=controller.features,
            rest_force_n=controller.rest_force_n,
        )  # fmt: skip
        self._cop_at = self._cop_column()
        self._traces = [np.asarray(h.states[:, self._cop_at], dtype=float) for h in histories]
        self._choose = nearest_by_load(histories, servo)

    def _cop_column(self) -> int:
        d_a = self.nominal_actions.shape[1]
        column = 0
        for feature in self.features:
            if feature == "cop":
                break
            column += d_a if feature == "posture" else 1
        return column

    def reset(self) -> None:
        super().reset()
        self._trace: np.ndarray | None = None

    def _observe(self, obs: Observation):
        if self._trace is None:
            self._trace = self._traces[self._choose(obs)]
        state, posture = super()._observe(obs)
        state = state.copy()
        state[self._cop_at] = self._trace[min(len(self._actions), len(self._trace) - 1)]
        return state, posture


def linear_controller(latent_space, linear, gp_controller: PolicyController) -> PolicyController:
    """The linear policy ``linear`` (``fit_linear_policy``) closed loop on the GP controller's
    state, with no entropy gate (its variance is one number per output)."""

    def policy(state):
        mean, variance = linear.predict(np.asarray(state, dtype=float)[None])
        return mean[0], variance[0]

    return PolicyController(
        latent_space, policy, gp_controller.nominal_actions, None,
        cop_filter=gp_controller.cop_filter, phase_steps=gp_controller.phase_steps,
        features=gp_controller.features, rest_force_n=gp_controller.rest_force_n,
    )  # fmt: skip


def baseline_controllers(latent_space, histories: Sequence[History], gp_controller, linear, *,
                         servo: ServoProfile = COMPLIANT) -> dict:  # fmt: skip
    """Every ``BASELINES`` controller, by name, for ``histories`` ordered by mass."""
    ordered = sorted(histories, key=lambda h: h.mass_kg)
    plans = [h.actions for h in ordered]
    return {
        "lightest_plan": PlanController(latent_space, plans[:1]),
        "heaviest_plan": PlanController(latent_space, plans[-1:]),
        "nearest_plan": PlanController(latent_space, plans, nearest_by_load(ordered, servo)),
        "linear_policy": linear_controller(latent_space, linear, gp_controller),
        "gp_cop_frozen": FrozenCopController(gp_controller, ordered, servo),
        "gp_policy": gp_controller,
    }


@dataclasses.dataclass(frozen=True)
class BaselineRuns:
    """Each controller's lifts (``run_baselines``).

    Attributes:
        masses_kg: the unperturbed sweep; perturbed_masses_kg: the perturbed one.
        trained_on_kg: the training masses.
        lifted: name -> ``(masses,)`` completed lifts unperturbed.
        perturbed: name -> ``(runs, perturbed masses)`` completed lifts under the perturbations.
        scale, start_sigma_rad: the perturbations' sizes.
    """

    masses_kg: list[float]
    perturbed_masses_kg: list[float]
    trained_on_kg: list[float]
    lifted: dict[str, np.ndarray]
    perturbed: dict[str, np.ndarray]
    scale: float
    start_sigma_rad: float

    def record(self) -> dict:
        """``report.json``'s ``baselines``: per controller its unperturbed sweep (the run of
        lifts from the lightest mass, whether the sweep's top cut it off) and its perturbed
        counts per mass."""
        top = max(self.masses_kg)
        rows = {}
        for name in self.lifted:
            lifted = [bool(v) for v in self.lifted[name]]
            best = max_stable_mass(self.masses_kg, lifted)
            perturbed = self.perturbed.get(name)
            rows[name] = {
                "stable": lifted,
                "max_stable_mass_kg": best,
                "stable_range_kg": stable_range(self.masses_kg, lifted, self.trained_on_kg),
                # the range reaches the sweep's top: the robot may go further
                "censored": best is not None and best >= top,
                "perturbed_completed": None if perturbed is None
                else [int(v) for v in perturbed.sum(axis=0)],
                "perturbed_total": None if perturbed is None else int(perturbed.sum()),
            }  # fmt: skip
        return {
            "masses_kg": self.masses_kg,
            "perturbed_masses_kg": self.perturbed_masses_kg,
            "perturbed_runs": int(next(iter(self.perturbed.values())).shape[0])
            if self.perturbed else 0,
            "scale": self.scale,
            "start_sigma_rad": self.start_sigma_rad,
            "controllers": rows,
        }  # fmt: skip


def open_loop_outcomes(controller: PlanController, masses_kg: Sequence[float], latent_space,
                       teacher: np.ndarray, *, offsets: np.ndarray, pose: np.ndarray,
                       servo: ServoProfile = COMPLIANT) -> np.ndarray:  # fmt: skip
    """``(masses,)`` completed lifts of ``controller``'s plans replayed open loop with latent
    ``offsets (T, d_a)`` from the start ``pose``, as one batch of ``mujoco.rollout``: the plan is
    chosen from each mass's reset observation, as the controller chooses it."""
    task = LiftTask(servo=servo)
    actions = []
    for mass in masses_kg:
        plan = controller.plans[int(controller.choose(task.reset(float(mass), pose)))]
        actions.append(plan + offsets[: len(plan)])
    targets = joint_targets(latent_space, np.stack(actions), STAND_POSE)
    result = rollout(targets, np.asarray(masses_kg, dtype=float), pose=pose, servo=servo)
    return np.asarray(completed_lifts(result, latent_space, teacher), dtype=bool)


def run_baselines(
    controllers: dict, masses_kg: Sequence[float], perturbed_masses_kg: Sequence[float],
    latent_space, teacher: np.ndarray, *, runs: int, scale: float, start_sigma_rad: float,
    key: jax.Array, steps: int, trained_on_kg: Sequence[float],
    known: dict | None = None, servo: ServoProfile = COMPLIANT,
    progress: ProgressCallback = silent,
) -> BaselineRuns:  # fmt: skip
    """Run every controller unperturbed at ``masses_kg`` and under ``runs`` perturbations at
    ``perturbed_masses_kg``: latent-action offsets of ``scale`` teacher-path standard deviations
    and start-posture offsets of ``start_sigma_rad`` per joint, drawn once from
    ``numpy_generator(key)``, the same for every controller and mass (the comparison is paired).
    A run whose simulation diverges is a failed lift. ``known``: name -> the unperturbed lifts
    at ``masses_kg`` already run the same way (the evaluation's sweeps), not run again. A plan
    replayed open loop (``PlanController``) runs as a batch (``open_loop_outcomes``): the same
    targets as one at a time, on every core."""
    known = known or {}
    teacher = np.asarray(teacher, dtype=float)
    rng = numpy_generator(key)
    offsets = action_offsets(teacher, runs, scale, rng) if runs else None
    starts = STAND_POSE[None, :] + start_offsets(runs, start_sigma_rad, rng) if runs else None
    lifted, perturbed = {}, {}
    total = len(controllers) * (len(masses_kg) + runs * len(perturbed_masses_kg))
    done = 0

    def lift(mass, r=None):
        def job(c):
            pose = None if r is None else starts[r]
            runner = c if r is None else PerturbedController(c, offsets[r])
            result = closed_loop(runner, np.array([mass]), steps, pose=pose, servo=servo)
            return bool(completed_lifts(result, latent_space, teacher)[0])

        return job

    for name, controller in controllers.items():
        if name in known:
            outcomes = list(known[name])
        else:
            progress(f"baselines: {name}", done, total)
            outcomes = run_episodes(
                controller, [lift(float(m)) for m in masses_kg],
                done=lambda i, name=name, start=done: progress(f"baselines: {name}", start + i + 1,
                                                               total),
            )  # fmt: skip
        done += len(masses_kg)
        lifted[name] = np.array(outcomes, dtype=bool)
        if not runs:
            continue
        if isinstance(controller, PlanController):
            perturbed[name] = np.stack([
                open_loop_outcomes(controller, perturbed_masses_kg, latent_space, teacher,
                                   offsets=offsets[r], pose=starts[r], servo=servo)
                for r in range(runs)
            ])  # fmt: skip
            done += runs * len(perturbed_masses_kg)
            continue
        masses = [float(m) for m in perturbed_masses_kg]
        progress(f"baselines: {name}, perturbed", done, total)
        outcomes = run_episodes(
            controller, [lift(m, r) for r in range(runs) for m in masses],
            done=lambda i, name=name, start=done: progress(f"baselines: {name}, perturbed",
                                                           start + i + 1, total),
        )  # fmt: skip
        done += runs * len(masses)
        perturbed[name] = np.array(outcomes, dtype=bool).reshape(runs, len(masses))
    progress("baselines", total, total)
    return BaselineRuns(
        masses_kg=[float(m) for m in masses_kg],
        perturbed_masses_kg=[float(m) for m in perturbed_masses_kg],
        trained_on_kg=[float(m) for m in trained_on_kg], lifted=lifted, perturbed=perturbed,
        scale=float(scale), start_sigma_rad=float(start_sigma_rad),
    )  # fmt: skip
