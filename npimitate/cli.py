"""The ``npimitate`` command line.

Subcommands: ``lift`` (the whole experiment), ``demo``, ``plan``, ``fit-policy``, ``evaluate``,
``hold-map``. Bad input (a malformed file, an impossible option, an existing run
folder) exits with status 2 and a one-line message on stderr, never a traceback.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

import click

from npimitate import __version__, configure
from npimitate.commands.choices import THREADS_VARIABLE
from npimitate.errors import BadInput, NoStablePlanError, one_line
from npimitate.runtime import restart_with_fixed_hash_seed

# Subcommand name -> "module:attribute" of its click command. Each subcommand lives in its own
# module under npimitate/commands/ and is imported only when it runs, so `--help` stays fast.
COMMANDS: dict[str, str] = {
    "demo": "npimitate.commands.demo:demo",
    "plan": "npimitate.commands.plan:plan",
    "fit-policy": "npimitate.commands.fit_policy:fit_policy",
    "evaluate": "npimitate.commands.evaluate:evaluate",
    "lift": "npimitate.commands.lift:lift",
    "hold-map": "npimitate.commands.hold_map:hold_map",
    "play": "npimitate.commands.play:play",
    "sweep": "npimitate.commands.sweep:sweep",
    "table": "npimitate.commands.table:table",
}


class LazyGroup(click.Group):
    """A click group that imports a subcommand's module only when that subcommand is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        available = [
            name
            for name, target in COMMANDS.items()
            if importlib.util.find_spec(target.split(":")[0]) is not None
        ]
        return sorted(set(super().list_commands(ctx)) | set(available))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS:
            module_name, attribute = COMMANDS[cmd_name].split(":")
            if importlib.util.find_spec(module_name) is None:
                return None
            return configured(getattr(importlib.import_module(module_name), attribute))
        return super().get_command(ctx, cmd_name)


def configured(command: click.Command) -> click.Command:
    """``command`` whose body first calls ``npimitate.configure()``: JAX is set up when a
    command runs, after its options were read, never for ``--help`` or a usage error."""
    body = command.callback
    if body is None or getattr(body, "configures", False):
        return command

    @functools.wraps(body)
    def run(*args, **kwargs):
        configure()
        return body(*args, **kwargs)

    run.configures = True
    command.callback = run
    return command


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="npimitate")
@click.option("--threads", type=click.IntRange(1, 256), default=None,
              help="Threads of the batched simulations (default: every core; the environment "
              "variable NPIMITATE_THREADS). Results never depend on it.")  # fmt: skip
def cli(threads: int | None) -> None:
    """Teach a simulated humanoid to lift objects of unseen mass from one demonstration.

    After Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008).
    Compiled JAX programs are kept between runs in the folder that NPIMITATE_JAX_CACHE names
    (default ~/.cache/npimitate/jax; 'off' switches the cache off). 'npimitate --debug CMD ...'
    shows the traceback of an internal error instead of writing it to a log file.
    """
    if threads is not None:
        os.environ[THREADS_VARIABLE] = str(threads)  # read by npimitate.sim.rollout


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI. A usage error or bad input (``npimitate.errors.BadInput``) is
    one line and status 2; a mass without a stable plan one line and its status; an OS error
    (a full disk, say) one line naming the file and status 1; anything else is a fault of the
    program: one line naming the log file that holds its traceback, status 1, or, with
    ``--debug``, the traceback itself."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv[:1]
    if debug:
        argv = argv[1:]
    try:
        result = cli.main(args=argv, prog_name="npimitate", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except (click.exceptions.Abort, KeyboardInterrupt):
        print("npimitate: interrupted; the run folder was left as it was", file=sys.stderr)
        return 130
    except click.UsageError as exc:
        print(f"npimitate: error: {exc.format_message()}", file=sys.stderr)
        return 2
    except NoStablePlanError as exc:
        print(f"npimitate: {' '.join(str(exc).split())}", file=sys.stderr)
        return exc.exit_code
    except BadInput as exc:
        print(f"npimitate: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        if debug:
            raise
        print(f"npimitate: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 -- a fault of the program, reported as one
        if debug:
            raise
        log = write_traceback(exc)
        where = f"the traceback is in {log}" if log else "no log file could be written"
        print(f"npimitate: internal error: {one_line(exc)} ({where}; run 'npimitate --debug "
              f"...' to see it)", file=sys.stderr)  # fmt: skip
        return 1
    return result if isinstance(result, int) else 0


def write_traceback(error: BaseException) -> Path | None:
    """Write ``error``'s traceback to a new file under ``$XDG_CACHE_HOME/npimitate/logs`` (or the
    temporary folder); its path, or None where neither can be written."""
    text = "".join(traceback.format_exception(error))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    for folder in (Path(base) / "npimitate" / "logs", Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"npimitate-error-{stamp}-{os.getpid()}.log"
            path.write_text(text)
            return path
        except OSError:
            continue
    return None


def entry() -> None:
    """The ``npimitate`` console script: ``main``, its status the process's. An interrupted run
    leaves without the interpreter's teardown, where MuJoCo's rollout threads or XLA's thread
    pools could still be unwinding (a segfault at exit is what an interrupt once gave). It runs
    under a fixed string hash seed, so that JAX's compilation cache is reused across runs
    (``npimitate.runtime.restart_with_fixed_hash_seed``)."""
    restart_with_fixed_hash_seed()
    code = main()
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
