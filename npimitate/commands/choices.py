"""The names and defaults the command line offers, written out so that building the options
imports none of what they name: ``npimitate --help`` and ``npimitate CMD --help`` start no JAX
and no renderer. Each is the value of the module that defines it, which a test checks
(tests/app/test_cli.py)."""

from __future__ import annotations

DEFAULT_DEMO = "pick-up"  # npimitate.experiment.demonstration.DEFAULT_DEMO
# npimitate.experiment.histories:
POLICY_INPUTS = ("posture+cop", "posture+cop+phase", "cop+load+phase")
DEFAULT_POLICY_INPUTS = "cop+load+phase"  # npimitate.experiment.histories
KERNELS = ("se", "matern32", "matern52", "rq", "se+matern32")  # npimitate.models.kernels
POLICY_PRIOR_MEANS = ("zero", "posture")  # npimitate.models.gp_policy
POLICY_MEANS = ("select", "zero", "posture")  # npimitate.experiment.policy_choice
DEFAULT_POLICY_MEAN = "select"  # npimitate.experiment.policy_choice
DEFAULT_POLICY_NOISE = "select"  # npimitate.experiment.policy_choice
POLICY_NOISE_VARIANCE = 1e-2  # npimitate.experiment.policy_choice
SERVO_NAMES = ("compliant", "rigid")  # npimitate.sim.robot.SERVO_PROFILES
FULL_SWEEP_KG = tuple(round(0.1 * i, 1) for i in range(26))  # npimitate.experiment.lift_config
THREADS_VARIABLE = "NPIMITATE_THREADS"  # npimitate.sim.rollout.THREADS_VARIABLE
