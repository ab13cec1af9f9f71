from __future__ import annotations

import subprocess
import sys

import pytest

from npimitate.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "npimitate.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_the_program():
    result = run_cli("--help")
    assert result.returncode == 0
    assert "Usage: npimitate" in result.stdout


def test_a_mujoco_gl_that_names_no_backend_stops_no_command():
    import os

    env = {**os.environ, "MUJOCO_GL": "badvalue"}
    for args in (["--help"], ["lift", "--help"], ["lift", "--quick", "--print-config"]):
        result = subprocess.run([sys.executable, "-m", "npimitate.cli", *args],
                                capture_output=True, text=True, timeout=120, env=env)  # fmt: skip
        assert result.returncode == 0 and "Traceback" not in result.stderr, (args, result.stderr)
    imported = subprocess.run(
        [sys.executable, "-c", "import os, npimitate.sim.robot; print(os.environ['MUJOCO_GL'])"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert imported.returncode == 0 and imported.stdout.strip() == "badvalue"


def test_unknown_option_is_one_line_and_status_2():
    result = run_cli("--no-such-option")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("npimitate: error:")
    assert "Traceback" not in result.stderr


def test_no_stable_plan_is_one_line_and_status_1(tmp_path, monkeypatch, capsys):
    """A training mass without a stable plan ends the run as an outcome, not a traceback."""
    from npimitate.cli import main
    from npimitate.errors import NoStablePlanError
    from npimitate.experiment import run_writer

    def no_plan(config, out, **kwargs):
        raise NoStablePlanError(f"no stable plan for the training mass 5.0 kg; trials in {out}")

    monkeypatch.setattr(run_writer, "run_lift_experiment", no_plan)
    assert main(["lift", "--train-masses", "0,5", "--out", str(tmp_path / "run")]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("npimitate: no stable plan")


def test_a_demonstration_no_lean_balances_is_one_line_and_status_2(tmp_path, monkeypatch, capsys):
    """The demonstration itself cannot be balanced at a training mass: exit 2, one line that
    names the frames and what the feet sensed there."""
    from npimitate.cli import main
    from npimitate.errors import NoStablePlanError
    from npimitate.experiment import run_writer

    message = ("the training mass 1 kg: the demonstration cannot be balanced on this robot at "
               "1 kg: at frame 63 (every hold tipped over: forward at 0-0.25 rad, back at "
               "0.26-0.5 rad)")  # fmt: skip

    def unbalanced(config, out, **kwargs):
        raise NoStablePlanError(message, unbalanced=True)

    monkeypatch.setattr(run_writer, "run_lift_experiment", unbalanced)
    assert main(["lift", "--out", str(tmp_path / "run")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "frame 63" in lines[0] and "tipped over" in lines[0]


def test_the_options_names_are_those_of_the_modules_that_define_them():
    from npimitate.commands import choices
    from npimitate.experiment import demonstration, histories, lift_config, policy_choice
    from npimitate.models import gp_policy, kernels
    from npimitate.sim import robot, rollout

    assert choices.THREADS_VARIABLE == rollout.THREADS_VARIABLE
    assert choices.DEFAULT_DEMO == demonstration.DEFAULT_DEMO
    assert choices.POLICY_INPUTS == histories.POLICY_INPUTS
    assert choices.DEFAULT_POLICY_INPUTS == histories.DEFAULT_POLICY_INPUTS
    assert choices.KERNELS == kernels.KERNELS
    assert choices.POLICY_PRIOR_MEANS == gp_policy.POLICY_PRIOR_MEANS
    assert choices.POLICY_MEANS == policy_choice.POLICY_MEANS
    assert choices.DEFAULT_POLICY_MEAN == policy_choice.DEFAULT_POLICY_MEAN
    assert choices.DEFAULT_POLICY_NOISE == policy_choice.DEFAULT_POLICY_NOISE
    assert choices.POLICY_NOISE_VARIANCE == policy_choice.POLICY_NOISE_VARIANCE
    assert choices.SERVO_NAMES == tuple(robot.SERVO_PROFILES)
    assert choices.FULL_SWEEP_KG == lift_config.FULL_SWEEP_KG


def test_help_imports_no_jax_and_changes_no_setting():
    code = (
        "import sys\n"
        "from npimitate.cli import main\n"
        "for args in (['--help'], ['lift', '--help'], ['evaluate', '--help'], ['plan', '--help'],"
        " ['fit-policy', '--help'], ['demo', '--help'], ['hold-map', '--help']):\n"
        "    assert main(args) == 0\n"
        "assert 'jax' not in sys.modules and 'mujoco' not in sys.modules, 'imported'\n"
        "import npimitate, jax\n"
        "assert not jax.config.jax_enable_x64  # importing npimitate changes nothing\n"
        "npimitate.configure()\n"
        "assert jax.config.jax_enable_x64\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert result.returncode == 0, result.stderr


def test_lift_offers_at_most_twelve_options_of_its_own(capsys):
    from npimitate.cli import main

    assert main(["lift", "--help"]) == 0
    options = [line.split()[0] for line in capsys.readouterr().out.splitlines()
               if line.startswith("  -") and not line.startswith("  -h")]  # fmt: skip
    assert len(options) <= 12, options


def test_a_fault_of_the_program_is_an_internal_error_with_its_traceback_logged(
    tmp_path, monkeypatch, capsys
):
    """A ValueError from inside the run is no user's fault: exit 1, one line naming the log."""
    import pytest

    from npimitate.cli import main
    from npimitate.experiment import run_writer

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(run_writer, "run_lift_experiment", broken)
    argv = ["lift", "--quick", "--demo", "synthetic", "--out", str(tmp_path / "run")]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("npimitate: internal error: operands"), err
    logs = list((tmp_path / "cache" / "npimitate" / "logs").glob("npimitate-error-*.log"))
    assert len(logs) == 1 and str(logs[0]) in err[0]
    assert "Traceback" in logs[0].read_text() and "broken" in logs[0].read_text()
    with pytest.raises(ValueError, match="broadcast"):
        main(["--debug", *argv])  # the traceback itself, for a developer
    bad = ["lift", "--quick", "--demo", str(tmp_path / "missing.bvh"), "--out", str(tmp_path / "r")]
    assert main(bad) == 2  # bad input stays bad input
    assert "missing.bvh" in capsys.readouterr().err


def test_threads_sets_the_simulations_threads_and_is_checked(monkeypatch, capsys):
    from npimitate.sim.rollout import THREADS_VARIABLE, rollout_threads

    monkeypatch.delenv(THREADS_VARIABLE, raising=False)
    assert main(["--threads", "3", "lift", "--quick", "--print-config"]) == 0
    assert rollout_threads() == 3
    monkeypatch.setenv(THREADS_VARIABLE, "many")
    with pytest.raises(ValueError, match=THREADS_VARIABLE):
        rollout_threads()
    capsys.readouterr()
    assert main(["--threads", "0", "lift", "--print-config"]) == 2
    assert "--threads" in capsys.readouterr().err
