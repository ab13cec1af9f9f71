"""The closed-loop controller that runs a learned policy on the simulated robot.

Each control period (32 ms) the controller reads the robot's own sensors, forms the policy state
s_t = (z1, z2, cop) — the latent posture from the joint encoders through the PPCA projection,
and the front-back centre of pressure (paper, section II-B) — asks the policy for the next
latent action (eq. 4), and decodes it into 25 joint targets.

When the policy is unsure, i.e. the differential entropy of its Gaussian action distribution is
above ``entropy_threshold`` (the paper's figure 4 draws actions only below such a threshold), the
controller falls back to the nominal plan's action for that time step: the robot then does what
the plan it was bootstrapped from would do, rather than trust an extrapolation.

With ``phase_steps`` the state gains a fourth input, the motion's phase t / (T - 1) from the
controller's own step counter (``npimitate.experiment.POLICY_INPUTS`` says why).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from npimitate.inference.runtime_policy import EntropyGate
from npimitate.sim.lift_task import Observation


def motion_phase(t, steps: int):
    """Phase ``t / (steps - 1)`` of control step ``t`` (array or int), clipped to [0, 1]."""
    return np.clip(np.asarray(t, dtype=float) / max(steps - 1, 1), 0.0, 1.0)


PolicyFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""state ``(d_s,)`` -> (action mean ``(d_a,)``, action variance ``(d_a,)``)."""


class PolicyController:
    """Observation -> joint targets ``(25,)`` through a latent-space policy, with an entropy gate.

    Args:
        latent_space: ``LatentSpace`` (encodes joint angles, decodes actions).
        policy: ``state (3,) -> (mean (2,), variance (2,))``.
        nominal_actions: ``(T, d_a)`` the fallback action per time step (a plan's actions).
        entropy_threshold: nats; above it the nominal action is used. ``None`` disables the gate.
        cop_filter: weight of the newest COP reading in a causal exponential filter (the
            histories' COP must be filtered the same way); ``None``: raw COP.
        phase_steps: ``T`` of the histories when the policy's state ends with the phase
            t / (T - 1); ``None``: the paper's state (z1, z2, cop).

    The controller is stateful (it counts time steps for the fallback): call ``reset()`` before
    each episode. After an episode, ``actions (t, d_a)``, ``states (t, d_s)`` and ``gated (t,)``
    hold what it did.
    """

    def __init__(
        self,
        latent_space,
        policy: PolicyFn,
        nominal_actions: np.ndarray,
        entropy_threshold: float | None = None,
        *,
        cop_filter: float | None = None,
        phase_steps: int | None = None,
    ):
        nominal_actions = np.asarray(nominal_actions, dtype=float)
        if nominal_actions.ndim != 2:
            raise ValueError(
                f"nominal_actions: expected shape (T, d_a), got {nominal_actions.shape}"
            )
        self.latent_space = latent_space
        self.policy = policy
        self.nominal_actions = nominal_actions
        self.entropy_threshold = entropy_threshold
        self.gate = None if entropy_threshold is None else EntropyGate(policy, entropy_threshold)
        self.cop_filter = cop_filter
        if phase_steps is not None and phase_steps < 2:
            raise ValueError(f"phase_steps: expected an integer >= 2 or None, got {phase_steps!r}")
        self.phase_steps = phase_steps
        self.reset()

    @property
    def state_dim(self) -> int:
        """Size of the policy state: latent posture, COP and (with ``phase_steps``) the phase."""
        return self.nominal_actions.shape[1] + 1 + (self.phase_steps is not None)

    def reset(self) -> None:
        self._cop: float | None = None
        self._actions: list[np.ndarray] = []
        self._states: list[np.ndarray] = []
        self._gated: list[bool] = []

    def state_of(self, obs: Observation) -> np.ndarray:
        """Policy state ``(state_dim,)`` = (latent posture, filtered cop[, phase]); advances the
        COP filter. The phase is that of the next action, ``len(actions) / (phase_steps - 1)``."""
        z = np.asarray(self.latent_space.encode(np.asarray(obs.joint_angles)), dtype=float)
        cop = float(obs.cop)
        if self.cop_filter is not None:
            previous = cop if self._cop is None else self._cop
            cop = self.cop_filter * cop + (1.0 - self.cop_filter) * previous
        self._cop = cop
        if self.phase_steps is None:
            return np.concatenate([z, [cop]])
        return np.concatenate([z, [cop, motion_phase(len(self._actions), self.phase_steps)]])

    def __call__(self, obs: Observation) -> np.ndarray:
        t = min(len(self._actions), len(self.nominal_actions) - 1)
        state = self.state_of(obs)
        if self.gate is None:
            action, unsure = np.asarray(self.policy(state)[0], dtype=float), False
        else:
            decision = self.gate(state, self.nominal_actions[t])
            action, unsure = np.asarray(decision.action, dtype=float), not decision.confident
        if not np.all(np.isfinite(action)):
            action, unsure = self.nominal_actions[t], True
        self._states.append(state)
        self._actions.append(action)
        self._gated.append(bool(unsure))
        return np.asarray(self.latent_space.decode(action), dtype=float)

    @property
    def actions(self) -> np.ndarray:
        """``(t, d_a)`` the latent actions taken so far in this episode."""
        d_a = self.nominal_actions.shape[1]
        return np.array(self._actions, dtype=float).reshape(len(self._actions), d_a)

    @property
    def states(self) -> np.ndarray:
        """``(t, state_dim)`` the policy states seen so far in this episode."""
        return np.array(self._states, dtype=float).reshape(len(self._states), self.state_dim)

    @property
    def gated(self) -> np.ndarray:
        return np.array(self._gated, dtype=bool)
