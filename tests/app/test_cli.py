from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "npimitate.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_the_program():
    result = run_cli("--help")
    assert result.returncode == 0
    assert "Usage: npimitate" in result.stdout


def test_unknown_option_is_one_line_and_status_2():
    result = run_cli("--no-such-option")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("npimitate: error:")
    assert "Traceback" not in result.stderr
