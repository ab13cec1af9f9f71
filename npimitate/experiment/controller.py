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
controller's own step counter (``npimitate.experiment.histories.POLICY_INPUTS`` says why).
``features`` chooses the state's inputs and their order among the posture, the COP, the phase and
the load on the feet read at the episode's first observation (``npimitate.sim.sensors.foot_load``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from npimitate.inference.joint_targets import joint_target_at
from npimitate.inference.runtime_policy import EntropyGate
from npimitate.sim.lift_task import STAND_POSE, Observation
from npimitate.sim.sensors import foot_load

FEATURES = ("posture", "cop", "load", "phase")
"""What a policy state can be made of (``PolicyController``'s ``features``)."""


def motion_phase(t, steps: int):
    """Phase ``t / (steps - 1)`` of control step ``t`` (array or int), clipped to [0, 1]."""
    return np.clip(np.asarray(t, dtype=float) / max(steps - 1, 1), 0.0, 1.0)


PolicyFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""state ``(d_s,)`` -> (action mean ``(d_a,)``, action variance ``(d_a,)``)."""


class PolicyController:
    """Observation -> joint targets ``(25,)`` through a latent-space policy, with an entropy gate.

    Args:
        latent_space: ``LatentSpace`` (encodes joint angles, decodes actions).
        policy: ``state (state_dim,) -> (mean (d_a,), variance (d_a,))``.
        nominal_actions: ``(T, d_a)`` the fallback action per time step (a plan's actions).
        entropy_threshold: nats; above it the nominal action is used. ``None`` disables the gate.
        cop_filter: weight of the newest COP reading in a causal exponential filter (the
            histories' COP must be filtered the same way); ``None``: raw COP.
        phase_steps: ``T`` of the histories when the policy's state has the phase
            t / (T - 1); ``None``: no phase.
        features: the state's inputs in order, from ``FEATURES``; ``None``: the posture and the
            COP, then the phase with ``phase_steps`` (the paper's state, and with the phase).
            ``"load"`` is the load on the feet at the episode's first observation, held.
        rest_force_n: with the load feature, the total force (N) the robot's feet sensed
            standing at rest with nothing held
            (``npimitate.experiment.histories.rest_foot_force``): the load is the first
            observation's foot force relative to it.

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
        features: tuple[str, ...] | None = None,
        rest_force_n: float | None = None,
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
        if features is None:
            features = ("posture", "cop") + (("phase",) if phase_steps is not None else ())
        features = tuple(features)
        unknown = [f for f in features if f not in FEATURES]
        if unknown or not features or len(set(features)) != len(features):
            raise ValueError(
                f"features: expected distinct names from {list(FEATURES)}, got {list(features)}"
            )
        if ("phase" in features) != (phase_steps is not None):
            raise ValueError(
                f"phase_steps: the phase feature needs phase_steps and only it uses them; got "
                f"features {list(features)} with phase_steps {phase_steps!r}"
            )
        self.features = features
        if ("load" in features) != (rest_force_n is not None):
            raise ValueError(
                f"rest_force_n: the load feature needs the force the feet sensed at rest, and "
                f"only it uses it; got features {list(features)} with rest_force_n "
                f"{rest_force_n!r}"
            )
        if rest_force_n is not None and not rest_force_n > 0:
            raise ValueError(f"rest_force_n: expected a force > 0 N, got {rest_force_n!r}")
        self.rest_force_n = rest_force_n
        self.reset()

    @property
    def state_dim(self) -> int:
        """Size of the policy state: the latent posture counts ``d_a``, every other feature 1."""
        d_a = self.nominal_actions.shape[1]
        return sum(d_a if f == "posture" else 1 for f in self.features)

    def reset(self) -> None:
        self._cop: float | None = None
        self._load: float | None = None
        self._postures: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._states: list[np.ndarray] = []
        self._gated: list[bool] = []
        self._first_target: np.ndarray | None = None

    def state_of(self, obs: Observation) -> np.ndarray:
        """Policy state ``(state_dim,)``, ``features`` in order (default: latent posture,
        filtered cop[, phase]); advances the COP filter, and reads the load at the episode's
        first observation. The phase is that of the next action, ``len(actions) /
        (phase_steps - 1)``."""
        return self._observe(obs)[0]

    def _observe(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """(policy state ``(state_dim,)``, latent posture ``(d_a,)``) of ``obs``; see
        ``state_of``."""
        cop = float(obs.cop)
        if self.cop_filter is not None:
            previous = cop if self._cop is None else self._cop
            cop = self.cop_filter * cop + (1.0 - self.cop_filter) * previous
        self._cop = cop
        if self._load is None and self.rest_force_n is not None:
            self._load = float(foot_load(obs.pressures, self.rest_force_n))
        posture = self.latent_space.encode_one(np.asarray(obs.joint_angles, dtype=float))
        parts = []
        for feature in self.features:
            if feature == "posture":
                parts.append(posture)
            elif feature == "cop":
                parts.append([cop])
            elif feature == "load":
                parts.append([self._load])
            else:
                parts.append([motion_phase(len(self._actions), self.phase_steps)])
        state = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
        return state, posture

    def __call__(self, obs: Observation) -> np.ndarray:
        return self.targets(self.act(obs))

    def targets(self, action: np.ndarray) -> np.ndarray:
        """Joint targets ``(25,)`` of the latent ``action`` taken at the current step (the last
        ``act``), the episode's lead-in out of the standing pose blended in
        (``npimitate.inference.joint_targets``), as an open-loop rollout of the same actions."""
        decoded = np.asarray(self.latent_space.decode_one(action), dtype=float)
        t = max(len(self._actions) - 1, 0)
        if t == 0:
            self._first_target = decoded
        return joint_target_at(decoded, self._first_target, t, STAND_POSE)

    def act(self, obs: Observation) -> np.ndarray:
        """The latent action ``(d_a,)`` for ``obs``, recorded as ``__call__`` records it, not yet
        decoded into joint targets (``PerturbedController`` offsets it first)."""
        t = min(len(self._actions), len(self.nominal_actions) - 1)
        state, posture = self._observe(obs)
        if self.gate is None:
            action, unsure = np.asarray(self.policy(state)[0], dtype=float), False
        else:
            decision = self.gate(state, self.nominal_actions[t])
            action, unsure = np.asarray(decision.action, dtype=float), not decision.confident
        if not np.all(np.isfinite(action)):
            action, unsure = self.nominal_actions[t], True
        self._states.append(state)
        self._postures.append(posture)
        self._actions.append(action)
        self._gated.append(bool(unsure))
        return action

    @property
    def steps(self) -> int:
        """Actions taken so far in this episode."""
        return len(self._actions)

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
    def postures(self) -> np.ndarray:
        """``(t, d_a)`` the latent posture at each state, whether or not the state holds it."""
        d_a = self.nominal_actions.shape[1]
        return np.array(self._postures, dtype=float).reshape(len(self._postures), d_a)

    @property
    def gated(self) -> np.ndarray:
        return np.array(self._gated, dtype=bool)
