"""How long ``npimitate --help`` and each ``npimitate CMD --help`` take, in a fresh process each
(the console script, its restart under a fixed hash seed included): the help imports no JAX.

Usage: ``python benchmarks/cli_help.py --out FILE.json`` writes the best of ``--repeats`` wall
seconds per command line.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import time
from pathlib import Path

from npimitate.cli import COMMANDS


def seconds(argv: list[str], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    program = shutil.which("npimitate")
    if program is None:
        raise SystemExit("npimitate is not installed here (pip install -e .)")
    lines = [["--help"], *([name, "--help"] for name in sorted(COMMANDS))]
    record = {" ".join(["npimitate", *line]): round(seconds([program, *line], args.repeats), 3)
              for line in lines}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"best_of": args.repeats, "seconds": record}, indent=2) + "\n")
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
