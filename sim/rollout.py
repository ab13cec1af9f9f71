"""Batched lift episodes: open-loop action sequences on all cores, or a feedback controller.

Row ``t`` of every output is the observation after the ``t``-th action has been held for one
control period (``CONTROL_DT``). After a row fails, its later rows repeat the values of the failing
step, exactly as ``LiftTask.step`` does, so a batch row equals the same episode run one by one.
"""

from __future__ import annotations

import copy
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from npimitate.sim.joints import N_JOINTS
from npimitate.sim.lift_task import (
    EPISODE_STEPS,
    FailureBounds,
    LiftTask,
    Observation,
    pose_reached,
    shared_model,
    start_state,
    substep_targets,
    validate_pose,
    validate_targets,
)
from npimitate.sim.robot import (
    COMPLIANT,
    ServoProfile,
    set_object_mass,
    validate_mass,
)

__all__ = ["RolloutResult", "closed_loop", "rollout", "run_episodes"]


class RolloutResult(NamedTuple):
    """Sensor histories of ``B`` episodes of ``T`` control steps.

    ``joint_angles (B, T, 25)`` rad, ``gyro (B, T, 3)`` rad/s, ``pitch_rate (B, T)`` rad/s,
    ``pressures (B, T, 8)`` N, ``cop (B, T)`` in [-1, 1], ``failed (B,)`` bool, ``fail_step (B,)``
    int (-1 if none), ``reached_final_pose (B,)`` bool (no failure and the final pose reached;
    whether the run did the lift is ``npimitate.experiment.lift_criterion.completed_lifts``);
    ``states (B, T, nstate)``: the full MuJoCo physics state (``mjSTATE_FULLPHYSICS``) of each row,
    for rendering and evaluation only (never a learner input).
    """

    joint_angles: np.ndarray
    gyro: np.ndarray
    pitch_rate: np.ndarray
    pressures: np.ndarray
    cop: np.ndarray
    failed: np.ndarray
    fail_step: np.ndarray
    reached_final_pose: np.ndarray
    states: np.ndarray | None = None


def _validate_masses(masses: np.ndarray) -> np.ndarray:
    m = np.asarray(masses, dtype=np.float64)
    if m.ndim != 1 or m.shape[0] < 1:
        raise ValueError(f"masses: expected shape (B,) with B >= 1, got {m.shape}")
    for i, value in enumerate(m):
        validate_mass(value, name=f"masses[{i}]")
    return m


def _first_failure(flags: np.ndarray) -> np.ndarray:
    """Index of the first True along the last axis of ``flags (B, T)``, -1 where none."""
    any_fail = flags.any(axis=-1)
    return np.where(any_fail, flags.argmax(axis=-1), -1)


def _hold_after_failure(values: np.ndarray, fail_step: np.ndarray) -> np.ndarray:
    """Repeat row ``fail_step[b]`` of ``values (B, T, ...)`` over the later rows of failed rows."""
    T = values.shape[1]
    t = np.arange(T)[None, :]
    last = np.where(fail_step[:, None] >= 0, np.minimum(t, fail_step[:, None]), t)
    return np.take_along_axis(values, last.reshape(last.shape + (1,) * (values.ndim - 2)), axis=1)


THREADS_VARIABLE = "NPIMITATE_THREADS"
"""The environment variable that sets the simulation threads (``npimitate --threads N`` sets it;
unset: every core)."""


def rollout_threads(nthread: int | None = None) -> int:
    """The threads a batch of episodes runs on: ``nthread``, else ``NPIMITATE_THREADS``, else
    every core. A row's result never depends on it."""
    if nthread is None:
        text = os.environ.get(THREADS_VARIABLE, "").strip()
        try:
            nthread = int(text) if text else os.cpu_count() or 1
        except ValueError:
            raise ValueError(
                f"{THREADS_VARIABLE}: expected a positive integer, got {text!r}"
            ) from None
    if isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1:
        raise ValueError(f"nthread: expected a positive number of threads, got {nthread!r}")
    return nthread


def rollout(
    actions: np.ndarray,
    masses: np.ndarray,
    *,
    nthread: int | None = None,
    pose: np.ndarray | None = None,
    bounds: FailureBounds | None = None,
    servo: ServoProfile = COMPLIANT,
) -> RolloutResult:
    """Run ``B`` open-loop episodes with ``mujoco.rollout`` on ``nthread`` threads (default
    ``rollout_threads()``).

    ``actions (B, T, 25)``: joint position targets (rad) per control step; ``masses (B,)`` kg, one
    per row (each row gets its own copy of the model). Every row starts from the settled start at
    ``pose`` (default ``STAND_POSE``), its joint servos simulated as ``servo``. Deterministic:
    equal inputs give bitwise-equal outputs, and a row does not depend on the other rows or on
    ``nthread``. A diverged row is a failed row.
    """
    masses = _validate_masses(masses)
    B = masses.shape[0]
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 3 or a.shape[0] != B or a.shape[2] != N_JOINTS or a.shape[1] < 1:
        raise ValueError(f"actions: expected shape ({B}, T, {N_JOINTS}) with T >= 1, got {a.shape}")
    a = validate_targets(a, a.shape, "actions")
    q0 = validate_pose(pose)
    bounds = bounds or FailureBounds()
    nthread = rollout_threads(nthread)
    base, kin = shared_model(servo)
    T, S = a.shape[1], kin.substeps
    models, states, warmstarts = [], [], []
    for m in masses:
        model = copy.copy(base)
        set_object_mass(model, m)
        state, warmstart = start_state(m, q0, servo)
        models.append(model)
        states.append(state)
        warmstarts.append(warmstart)
    previous = np.concatenate([np.broadcast_to(q0, (B, 1, N_JOINTS)), a[:, :-1]], axis=1)
    targets = substep_targets(previous, a, S, servo)  # (S, B, T, 25)
    control = np.zeros((B, T, S, base.nu))
    control[..., kin.index.actuator_ids] = np.moveaxis(targets, 0, 2)
    control = control.reshape(B, T * S, base.nu)
    nthread = min(nthread, B)
    datas = [mujoco.MjData(base) for _ in range(nthread)]
    with mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0) as runner:
        state, sensordata = runner.rollout(
            models, datas, np.stack(states), control, initial_warmstart=np.stack(warmstarts)
        )
    # one sample per control period: the last physics step of each period
    state, sensordata = state[:, S - 1 :: S], sensordata[:, S - 1 :: S]
    fail_step = _first_failure(kin.failure(state, sensordata, bounds))
    obs = {k: _hold_after_failure(v, fail_step) for k, v in kin.observe(state, sensordata).items()}
    failed = fail_step >= 0
    reached = ~failed & pose_reached(obs["joint_angles"][:, -1], a[:, -1])
    held_states = _hold_after_failure(state, fail_step)
    return RolloutResult(
        joint_angles=obs["joint_angles"],
        gyro=obs["gyro"],
        pitch_rate=obs["pitch_rate"],
        pressures=obs["pressures"],
        cop=obs["cop"],
        failed=failed,
        fail_step=fail_step.astype(np.int64),
        reached_final_pose=reached,
        states=held_states,
    )


def closed_loop(
    controller: Callable[[Observation], np.ndarray],
    masses: np.ndarray,
    steps: int = EPISODE_STEPS,
    *,
    pose: np.ndarray | None = None,
    bounds: FailureBounds | None = None,
    servo: ServoProfile = COMPLIANT,
) -> RolloutResult:
    """Run a feedback ``controller`` (observation -> targets ``(25,)``) for each mass ``(B,)``.

    The episodes run one after another (row 0 to the end, then row 1, ...), so a controller that
    keeps internal state sees one episode at a time. The controller first gets the observation
    after reset; once a row has failed it is no longer called for that row. Outputs as ``rollout``.
    """
    masses = _validate_masses(masses)
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps: expected a positive integer, got {steps!r}")
    steps = int(steps)
    task = LiftTask(bounds, servo)
    B = masses.shape[0]
    out = {
        "joint_angles": np.zeros((B, steps, N_JOINTS)),
        "gyro": np.zeros((B, steps, 3)),
        "pressures": np.zeros((B, steps, 8)),
        "cop": np.zeros((B, steps)),
        "pitch_rate": np.zeros((B, steps)),
    }
    states = np.zeros((B, steps, task.kin.nstate))
    failed = np.zeros(B, dtype=bool)
    fail_step = np.full(B, -1, dtype=np.int64)
    reached = np.zeros(B, dtype=bool)
    for b, m in enumerate(masses):
        obs = task.reset(m, pose)
        for t in range(steps):
            if not task.failed:
                target = validate_targets(controller(obs), (N_JOINTS,), "controller output")
                obs = task.step(target)
            for key in out:
                out[key][b, t] = getattr(obs, key)
            states[b, t] = task.state
        failed[b], fail_step[b], reached[b] = task.failed, task.fail_step, task.reached_final_pose
    return RolloutResult(
        joint_angles=out["joint_angles"],
        gyro=out["gyro"],
        pitch_rate=out["pitch_rate"],
        pressures=out["pressures"],
        cop=out["cop"],
        failed=failed,
        fail_step=fail_step,
        reached_final_pose=reached,
        states=states,
    )


def run_episodes(controller, jobs: Sequence[Callable], *, nthread: int | None = None,
                 done: Callable[[int], None] | None = None) -> list:  # fmt: skip
    """``[job(c) for job in jobs]``, the jobs spread over ``rollout_threads(nthread)`` threads.

    Each job runs one or more closed-loop episodes with the controller ``c`` it is given
    (``closed_loop(c, ...)``) and returns what it needs of them; ``c`` is reset before every job.
    On one thread ``c`` is ``controller`` itself; on several, each thread runs its jobs with a
    ``copy.deepcopy`` of ``controller`` of its own, made once. MuJoCo's ``mj_step`` releases the
    GIL, so the physics of two episodes runs at once. A job's result does not depend on the
    thread count, since every episode starts from ``reset()``. ``done(i)`` is called in the
    calling thread as job ``i`` finishes, in order (progress reports).
    """
    jobs = list(jobs)
    threads = min(rollout_threads(nthread), max(len(jobs), 1))
    results = []
    if threads == 1:
        for i, job in enumerate(jobs):
            controller.reset()
            results.append(job(controller))
            if done is not None:
                done(i)
        return results
    own = threading.local()

    def run(job):
        mine = getattr(own, "controller", None)
        if mine is None:
            mine = own.controller = copy.deepcopy(controller)
        mine.reset()
        return job(mine)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for i, result in enumerate(pool.map(run, jobs)):
            results.append(result)
            if done is not None:
                done(i)
    return results
