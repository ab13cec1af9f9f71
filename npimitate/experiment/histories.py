"""The GP policy's state and its training data: the ``POLICY_INPUTS`` choices of the state's
features, and the histories H = (a_{1:T}, s_{1:T}) of executed plans (paper, section III) as
``History`` records, built from a planning result or from a plan folder's arrays."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from npimitate.experiment.controller import motion_phase
from npimitate.inference.planning_result import PlanningResult
from npimitate.inference.policy_gp import holdout_split
from npimitate.sim.lift_task import LiftTask
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.sensors import foot_load, total_foot_force

POLICY_INPUTS: tuple[str, ...] = ("posture+cop", "posture+cop+phase", "cop+load+phase")
"""The GP policy's state, its features joined by ``+`` (``policy_features``). The paper's is the
latent posture and the COP. From that state alone the policy cannot tell the start of the lift
from a moment of standing still (the plans barely move in their first steps, so the learned
field has a fixed point at the start pose), nor the way down from the way up where the two pass
close in latent space. The phase t / (T - 1) of the motion separates both; the COP still carries
the object's mass.

``"cop+load+phase"`` drops the posture and adds the load the feet felt at the start
(``sim.sensors.foot_load`` of the reset observation, held for the episode): the held mass over
the robot's, sensed once, at rest. Without the posture the policy cannot drift along its own
path onto one of its histories, as the policies of the posture states do on the CMU clip, and
the load tells it the mass. On the CMU clip its fitted COP length scales are long, so it acts as
the two plans blended by the sensed load, much as a movement primitive conditioned on the load
would (docs/results.md, "Where it differs from the paper, and why"). The features are those of
``npimitate.experiment.controller.FEATURES``."""
DEFAULT_POLICY_INPUTS = "cop+load+phase"
"""The default state: chosen by counts over seeds on the shipped recording (docs/results.md,
"Where it differs from the paper, and why"): it completes 0-1.0 kg and the perturbed 1.0 kg lift
more often than the posture states. ``"posture+cop"`` is the paper's state."""


def policy_features(policy_inputs: str) -> tuple[str, ...]:
    """The features of a ``POLICY_INPUTS`` choice, in state order; a ``ValueError`` names an
    unknown choice."""
    if policy_inputs not in POLICY_INPUTS:
        raise ValueError(
            f"policy_inputs: expected one of {list(POLICY_INPUTS)}, got {policy_inputs!r}"
        )
    return tuple(policy_inputs.split("+"))


def state_names(policy_inputs: str, latent_dim: int = 2) -> list[str]:
    """The names of a ``POLICY_INPUTS`` state's columns, in order: ``z1 .. z<latent_dim>`` for
    the posture, then ``cop``, ``load``, ``phase`` as chosen (the order of the GP's ARD length
    scales)."""
    names = []
    for feature in policy_features(policy_inputs):
        names += [f"z{i + 1}" for i in range(latent_dim)] if feature == "posture" else [feature]
    return names


def uses_phase(policy_inputs: str) -> bool:
    """Whether a ``POLICY_INPUTS`` choice puts the motion's phase in the policy's state."""
    return "phase" in policy_features(policy_inputs)


def rest_foot_force(servo: ServoProfile = COMPLIANT) -> float:
    """The total force (N) the robot's feet sense standing at rest in the start pose with nothing
    held, read at a reset of the robot with ``servo``: the reference of the load feature."""
    return _rest_foot_force(servo)


@functools.lru_cache(maxsize=4)
def _rest_foot_force(servo: ServoProfile) -> float:
    return float(total_foot_force(LiftTask(servo=servo).reset(0.0).pressures))


def start_load(mass_kg: float, servo: ServoProfile = COMPLIANT) -> float:
    """The load the feet feel at the reset observation holding ``mass_kg`` (``foot_load``
    against ``rest_foot_force``) on the robot with ``servo``: what the ``load`` feature of a
    policy state holds through an episode at that mass."""
    return _start_load(float(mass_kg), servo)


@functools.lru_cache(maxsize=256)
def _start_load(mass_kg: float, servo: ServoProfile) -> float:
    pressures = LiftTask(servo=servo).reset(mass_kg).pressures
    return float(foot_load(pressures, rest_foot_force(servo)))


@dataclasses.dataclass(frozen=True)
class History:
    """H = (a_{1:T}, s_{1:T}) of one stable plan execution (paper, section III).

    Attributes:
        mass_kg: the plan's mass.
        states: ``(T, 3)`` policy states (z1, z2, cop) in which each action was taken
            (s_1 is the reset observation; cop through ``filter_cop``), or ``(T, 4)`` with the
            phase t / (T - 1) as the last column; other ``POLICY_INPUTS`` in their order.
        actions: ``(T, 2)`` latent actions a_t.
        inputs: the ``POLICY_INPUTS`` choice of the states' columns; None: the posture and the
            COP, with the phase where ``states`` has a column more (``policy_inputs``).
        postures: ``(T, d_a)`` the latent posture in each state, where the states do not begin
            with it (``latent_postures``).
    """

    mass_kg: float
    states: np.ndarray
    actions: np.ndarray
    inputs: str | None = None
    postures: np.ndarray | None = None

    @property
    def latent_postures(self) -> np.ndarray:
        """``(T, d_a)`` the latent posture in which each action was taken."""
        if self.postures is not None:
            return np.asarray(self.postures, dtype=float)
        if policy_features(self.policy_inputs)[0] != "posture":
            raise ValueError(
                f"postures: a history of inputs {self.policy_inputs!r} needs its postures given"
            )
        return np.asarray(self.states, dtype=float)[:, : np.shape(self.actions)[1]]

    def posture_and_cop(self) -> np.ndarray:
        """``(T, d_a + 1)`` the latent posture and the filtered COP of each state (figure 5)."""
        cop = self.states[:, policy_features(self.policy_inputs).index("cop")]
        return np.column_stack([self.latent_postures, cop])

    @property
    def policy_inputs(self) -> str:
        """The ``POLICY_INPUTS`` choice of ``states``' columns."""
        if self.inputs is not None:
            return self.inputs
        d_a = np.shape(self.actions)[1]
        return "posture+cop+phase" if np.shape(self.states)[1] == d_a + 2 else "posture+cop"


COP_FILTER = 0.3
"""Weight of the newest reading in the causal exponential filter on the COP (time constant about
0.1 s at 32 ms). The paper lets the state be "robustly estimated from sensory observations using
a temporal filtering algorithm" (section II-A); raw corner-sensor COP jitters with every contact
transient, and a policy with a short COP length scale turns that jitter into jerky actions."""


def filter_cop(cop: np.ndarray, weight: float = COP_FILTER) -> np.ndarray:
    """Causal exponential filter of a COP series ``(T,)``, starting at its first reading."""
    cop = np.asarray(cop, dtype=float)
    out = np.empty_like(cop)
    level = cop[0]
    for t, value in enumerate(cop):
        level = weight * value + (1.0 - weight) * level
        out[t] = level
    return out


def history_from_arrays(
    mass_kg: float, plan: np.ndarray, history_states: np.ndarray, initial_state: np.ndarray,
    latent_dim: int, *, phase: bool = False, inputs: str | None = None,
    servo: ServoProfile = COMPLIANT,
) -> History:  # fmt: skip
    """A ``History`` from a plan ``(T, d_a)``, its observed states ``(T, d_s)`` (row t after
    action t: latent posture, COP, ...) and the state before the first action ``(d_s,)``.

    ``inputs``: the ``POLICY_INPUTS`` choice of the policy state's columns; None: the posture and
    the COP, with the motion's phase last where ``phase``. The COP is filtered as the controller
    filters it; the load is ``start_load(mass_kg, servo)``, as the controller reads it at the
    reset of the robot the plan ran on."""
    if inputs is None:
        inputs = "posture+cop+phase" if phase else "posture+cop"
    observed = np.vstack([np.asarray(initial_state)[None], np.asarray(history_states)[:-1]])
    steps = len(observed)
    columns = {
        "posture": lambda: observed[:, :latent_dim],
        "cop": lambda: filter_cop(observed[:, latent_dim])[:, None],
        "load": lambda: np.full((steps, 1), start_load(mass_kg, servo)),
        "phase": lambda: motion_phase(np.arange(steps), steps)[:, None],
    }
    states = np.column_stack([columns[f]() for f in policy_features(inputs)])
    postures = None if policy_features(inputs)[0] == "posture" else observed[:, :latent_dim]
    return History(float(mass_kg), states, np.asarray(plan, dtype=float), inputs, postures)


def history_from_plan(result: PlanningResult, latent_dim: int | None = None, *,
                      phase: bool = False, inputs: str | None = None,
                      servo: ServoProfile = COMPLIANT) -> History:  # fmt: skip
    """The policy's training pairs from one executed plan: s_t (before a_t) and a_t.

    The planner's ``history_states[t]`` is the observation after action t, so the state in which
    a_t was taken is the previous row (the reset observation for t = 0). The policy state keeps
    the latent posture and the COP (the paper's 3-D state), not the gyro; ``phase`` and
    ``inputs`` as ``history_from_arrays``; ``servo``: the robot the plan ran on. ``latent_dim``:
    the plan's latent dimensions (default: its own, the lean of the legs included).
    """
    plan_dim = np.asarray(result.plan).shape[1]
    if latent_dim is None:
        latent_dim = plan_dim
    if latent_dim != plan_dim:
        raise ValueError(
            f"latent_dim: the plan has {plan_dim} latent dimensions (the lean of the legs "
            f"included), got {latent_dim}"
        )
    return history_from_arrays(
        result.mass_kg, result.plan, result.history_states, result.initial_state, latent_dim,
        phase=phase, inputs=inputs, servo=servo,
    )  # fmt: skip


def starts_with_posture(histories: Sequence[History]) -> bool:
    """Whether the histories' states begin with the latent posture (what the ``"posture"``
    prior mean reads)."""
    return policy_features(histories[0].policy_inputs)[0] == "posture"


def stack_histories(histories: Sequence[History], holdout_every: int):
    """Stack histories and hold out every ``holdout_every``-th time step for the MSE comparison.

    Returns ``(train_states, train_actions, test_states, test_actions)``.
    """
    states = np.vstack([h.states for h in histories])
    actions = np.vstack([h.actions for h in histories])
    train, test = holdout_split(len(states), every=holdout_every)
    return states[train], actions[train], states[test], actions[test]
