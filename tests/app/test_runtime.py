"""``npimitate.runtime``: the command line's processes run under one string hash seed, so that
they trace the same programs and reuse each other's compiled ones."""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = (
    "from npimitate.runtime import restart_with_fixed_hash_seed\n"
    "restart_with_fixed_hash_seed()\n"
    "import os\n"
    "print(os.environ['PYTHONHASHSEED'], hash('site names'))\n"
)


def _run(env_seed: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONHASHSEED"}
    if env_seed is not None:
        env["PYTHONHASHSEED"] = env_seed
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=120, check=True)  # fmt: skip
    return done.stdout.strip()


def test_a_process_without_a_hash_seed_restarts_under_seed_zero():
    first, second = _run(None), _run(None)
    assert first.split()[0] == "0" and first == second  # the same string hashes in both


def test_a_hash_seed_the_user_set_is_kept():
    assert _run("7").split()[0] == "7"
    assert _run("7").split()[1] != _run("0").split()[1]  # another seed, other hashes
