"""The planner learns where the robot balances, from what its feet sense (section II-C's
constrained exploration, before the first plan).

A person and this robot have different proportions, so the imitated postures may put the robot's
weight over its toes. The planner does not know the robot's masses; it finds out by trying. A short
static-hold exploration: at ``phases`` postures spread over the teacher path, at each of the
``leans`` of the legs about the ankles (the latent space's lean axis), the robot moves from its
start pose to the posture and holds it, and the centre of pressure (COP) it settles to is read
from the foot pressure sensors. A hold that tips the robot over is a failed trial, kept as a
censored reading. ``npimitate.models.balance.cop_lean_model`` fits a line of COP against the lean
per posture (MAP by ``numpyro.infer.SVI``, ``map_estimate``); the lean at which each posture's COP
is at mid-foot, interpolated over the motion and faded in over its first steps, is the prior mean
of the plan's lean (the teacher path's lean coordinate, which the planning DBN infers through).

Nothing here reads the simulator's masses or centres of mass: the holds are rollouts whose joint
encoders, foot pressures and gyro are all the planner gets.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from npimitate.inference.environment import LiftEnvironment
from npimitate.inference.map import map_estimate
from npimitate.models.balance import (
    FELL_BACK,
    FELL_FORWARD,
    HELD,
    balancing_lean,
    cop_lean_model,
)

UNBALANCED = "the demonstration cannot be balanced on this robot"
"""How ``UnbalancedDemonstrationError``'s message begins."""


class UnbalancedDemonstrationError(ValueError):
    """No lean of the legs the holds tried brings some postures of the demonstration over the
    robot's feet; the message names the frames and the COP measured there."""


MAX_HOLDS = 200
"""The most static holds one mass's balance may take (``BalanceSettings.holds``)."""


@dataclasses.dataclass(frozen=True)
class BalanceSettings:
    """The static-hold exploration's settings (``PlannerConfig.balance``).

    Attributes:
        phases: postures held, evenly spaced over the teacher path (its first and last frame
            included).
        leans: the leans of the legs tried at each posture (rad, ankles -1 and hips +1 per rad).
        move_steps: control steps of the smooth move from the start pose into the held posture.
        hold_steps: control steps the posture is then held; the COP is read over the last half.
        target_cop: the COP the plan's lean prior aims at (0: mid-foot).
        lean_margin: how far (rad) beyond the leans tried a balancing lean may be extrapolated
            before the posture counts as one no lean balances.
        restarts, num_steps: the MAP of the COP model.
    """

    phases: int = 12
    leans: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
    move_steps: int = 60
    hold_steps: int = 40
    target_cop: float = 0.0
    lean_margin: float = 0.1
    restarts: int = 2
    num_steps: int = 1500

    def __post_init__(self) -> None:
        for name in ("phases", "move_steps", "hold_steps", "restarts", "num_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"BalanceSettings.{name} must be an integer >= 1, got {value!r}")
        if not 2 <= self.phases <= 100:
            raise ValueError(f"BalanceSettings.phases must be 2-100, got {self.phases!r}")
        leans = np.asarray(self.leans, dtype=float)
        if leans.ndim != 1 or not 2 <= len(leans) <= 20 or not np.all(np.isfinite(leans)) or (
            np.any(np.diff(leans) <= 0) or np.any(np.abs(leans) > 1.0)
        ):
            raise ValueError(
                f"BalanceSettings.leans must be 2-20 increasing finite leans within +-1 rad, "
                f"got {self.leans!r}"
            )
        if self.phases * len(leans) > MAX_HOLDS:
            raise ValueError(
                f"BalanceSettings: {self.phases} phases x {len(leans)} leans is "
                f"{self.phases * len(leans)} holds per mass, more than {MAX_HOLDS}"
            )
        if not -1.0 < self.target_cop < 1.0:
            raise ValueError(
                f"BalanceSettings.target_cop must lie strictly between -1 and 1, got "
                f"{self.target_cop!r}"
            )
        if not self.lean_margin >= 0:
            raise ValueError(
                f"BalanceSettings.lean_margin must be >= 0, got {self.lean_margin!r}"
            )

    @property
    def holds(self) -> int:
        """Holds per mass: ``phases * len(leans)``."""
        return self.phases * len(self.leans)


@dataclasses.dataclass(frozen=True)
class BalanceEstimate:
    """What the holds found (``learn_balance``).

    Attributes:
        mass_kg: the held mass.
        frames: ``(K,)`` the teacher-path frames held.
        leans: ``(L,)`` the leans tried (rad).
        cop: ``(K, L)`` the COP each hold settled to (where it tipped: the COP as it tipped).
        outcome: ``(K, L)`` ``HELD``, ``FELL_FORWARD`` or ``FELL_BACK`` (``models.balance``).
        alpha, beta: ``(K,)`` the fitted COP lines (COP at no lean, COP per rad of lean).
        sigma: the COP's fitted scatter about the lines.
        knot_lean: ``(K,)`` the lean at which each posture's COP line reaches the target.
        lean_path: ``(T,)`` the prior mean of the plan's lean over the motion.
        target_cop: the COP aimed at.
    """

    mass_kg: float
    frames: np.ndarray
    leans: np.ndarray
    cop: np.ndarray
    outcome: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    sigma: float
    knot_lean: np.ndarray
    lean_path: np.ndarray
    target_cop: float

    @property
    def holds(self) -> int:
        return int(self.outcome.size)

    @property
    def tipped(self) -> int:
        """Holds that tipped the robot over (failed trials)."""
        return int(np.count_nonzero(self.outcome != HELD))

    def record(self) -> dict:
        """The JSON summary of ``report.json`` and ``plan.json``."""
        return {
            "mass_kg": float(self.mass_kg),
            "holds": self.holds,
            "tipped": self.tipped,
            "frames": [int(f) for f in self.frames],
            "leans_rad": [float(v) for v in self.leans],
            "target_cop": float(self.target_cop),
            "cop_per_rad": [float(b) for b in self.beta],
            "knot_lean_rad": [float(v) for v in self.knot_lean],
            "prior_lean_rad": {
                "mean": float(np.mean(self.lean_path)), "max": float(np.max(self.lean_path)),
            },  # fmt: skip
            "cop_scatter": float(self.sigma),
        }


def hold_targets(
    postures: np.ndarray, start_pose: np.ndarray, move_steps: int, hold_steps: int
) -> np.ndarray:
    """Joint targets ``(N, move_steps + hold_steps, 25)``: a smooth move (a smoothstep in joint
    space) from ``start_pose (25,)`` into each of ``postures (N, 25)``, then held."""
    steps = move_steps + hold_steps
    u = np.minimum(np.arange(1, steps + 1, dtype=float) / move_steps, 1.0)
    s = (u * u * (3.0 - 2.0 * u))[None, :, None]
    return start_pose[None, None] * (1.0 - s) + np.asarray(postures)[:, None] * s


def learn_balance(
    latent_space,
    teacher: np.ndarray,
    mass: float,
    *,
    key: jax.Array,
    env: LiftEnvironment,
    settings: BalanceSettings | None = None,
) -> BalanceEstimate:
    """Learn the lean of the legs that keeps the robot's COP at mid-foot along ``teacher``.

    Args:
        latent_space: a ``LatentSpace`` whose last axis is the lean (``with_axis``).
        teacher: ``(T, d_a)`` the teacher path; its lean coordinate is ignored.
        mass: the held mass (kg) of the holds.
        key: PRNG key of the COP model's MAP restarts.
        env: the robot and its task (``npimitate.inference.environment.LiftEnvironment``): the
            holds start from its start pose and run as one batch.
        settings: ``BalanceSettings`` (default ``BalanceSettings()``).

    Raises:
        UnbalancedDemonstrationError: at some held postures no lean tried (plus
            ``lean_margin``) brings the COP to the target; the message names the frames and the
            COP measured there.
    """
    settings = settings or BalanceSettings()
    teacher = np.asarray(teacher, dtype=float)
    if latent_space.added_axes < 1:
        raise ValueError("learn_balance: the latent space has no lean axis (with_axis)")
    steps = len(teacher)
    frames = np.unique(np.linspace(0, steps - 1, settings.phases).round().astype(int))
    leans = np.asarray(settings.leans, dtype=float)
    goals = np.repeat(teacher[frames], len(leans), axis=0)
    goals[:, -1] = np.tile(leans, len(frames))
    postures = np.asarray(latent_space.decode(goals), dtype=float)
    targets = hold_targets(postures, env.start_pose, settings.move_steps, settings.hold_steps)
    result = env.rollout(targets, np.full(len(targets), float(mass)))
    cop, outcome = _readings(result, settings.hold_steps)
    posture = np.repeat(np.arange(len(frames)), len(leans))
    lean = np.tile(leans, len(frames))
    fit = map_estimate(
        cop_lean_model, key, jnp.asarray(posture), jnp.asarray(lean), jnp.asarray(cop),
        jnp.asarray(outcome), num_postures=len(frames), restarts=settings.restarts,
        num_steps=settings.num_steps,
    )  # fmt: skip
    alpha, beta = np.asarray(fit.params["alpha"]), np.asarray(fit.params["beta"])
    knot = np.asarray(balancing_lean(alpha, beta, settings.target_cop), dtype=float)
    shape = (len(frames), len(leans))
    _check_balanced(knot, frames, leans, cop.reshape(shape), outcome.reshape(shape), settings,
                    float(mass))  # fmt: skip
    # only forward overhangs are corrected: a posture already behind the target keeps its legs
    knot = np.clip(knot, 0.0, leans[-1] + settings.lean_margin)
    # from the first step: the first posture needs its lean at once (a lean faded in over the
    # lead-in leaves the robot over its toes while it comes)
    path = np.interp(np.arange(steps), frames, knot)
    return BalanceEstimate(
        mass_kg=float(mass), frames=frames, leans=leans, cop=cop.reshape(shape),
        outcome=outcome.reshape(shape), alpha=alpha, beta=beta,
        sigma=float(fit.params["sigma"]), knot_lean=knot, lean_path=path,
        target_cop=float(settings.target_cop),
    )  # fmt: skip


def with_lean(teacher: np.ndarray, balance: BalanceEstimate) -> np.ndarray:
    """``teacher (T, d_a)`` with its last (lean) coordinate set to ``balance.lean_path``."""
    path = np.array(teacher, dtype=float)
    path[:, -1] = balance.lean_path
    return path


def _readings(result, hold_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(cop (N,), outcome (N,))`` of hold rollouts: the mean COP over the last half of the hold
    where the robot held; where it tipped, the COP at the step it tipped and the side."""
    read = max(hold_steps // 2, 1)
    cop = np.asarray(result.cop, dtype=float)
    settled = cop[:, -read:].mean(axis=1)
    failed = np.asarray(result.failed, dtype=bool) | ~np.isfinite(settled)
    at_fail = np.array(
        [cop[i, max(int(f), 0)] if ok else np.nan
         for i, (f, ok) in enumerate(zip(result.fail_step, failed, strict=True))]
    )  # fmt: skip
    side = np.where(np.nan_to_num(at_fail) >= 0.0, FELL_FORWARD, FELL_BACK)
    outcome = np.where(failed, side, HELD).astype(np.int32)
    return np.where(failed, np.nan_to_num(at_fail), settled), outcome


def _check_balanced(knot, frames, leans, cop, outcome, settings: BalanceSettings,
                    mass: float) -> None:  # fmt: skip
    lo, hi = leans[0] - settings.lean_margin, leans[-1] + settings.lean_margin
    bad = ~np.isfinite(knot) | (knot > hi) | (knot < lo) | np.all(outcome != HELD, axis=1)
    # a posture whose COP is behind the target at no lean needs none (knot < lo is fine there)
    bad &= ~(np.isfinite(knot) & (knot < lo) & np.any(outcome == HELD, axis=1))
    if not bad.any():
        return
    spans = []
    for i in np.flatnonzero(bad):
        held = outcome[i] == HELD
        if held.any():
            measured = f"COP {cop[i][held].min():+.2f} to {cop[i][held].max():+.2f}"
        else:
            sides = [(name, leans[outcome[i] == side]) for name, side in
                     (("forward", FELL_FORWARD), ("back", FELL_BACK))]  # fmt: skip
            measured = "every hold tipped over: " + ", ".join(
                f"{name} at {where.min():g}-{where.max():g} rad" for name, where in sides
                if len(where)
            )
        spans.append(f"frame {frames[i]} ({measured})")
    raise UnbalancedDemonstrationError(
        f"{UNBALANCED} at {mass:g} kg: at {', '.join(spans)}, no lean of "
        f"the legs from {leans[0]:g} to {leans[-1]:g} rad brought the centre of pressure the "
        f"feet sensed to {settings.target_cop:g} (-1 heels, +1 toes)"
    )
