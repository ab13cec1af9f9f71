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

import click

from npimitate import __version__, configure
from npimitate.errors import NoStablePlanError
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
def cli() -> None:
    """Teach a simulated humanoid to lift objects of unseen mass from one demonstration.

    After Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008).
    Compiled JAX programs are kept between runs in the folder that NPIMITATE_JAX_CACHE names
    (default ~/.cache/npimitate/jax; 'off' switches the cache off).
    """


# Errors that mean "the input was bad", reported in one line with exit status 2.
# OSError covers a missing file, a folder in place of a file, no permission and a full disk.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, OverflowError)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning usage and input errors into one line and status 2."""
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
    except USER_ERRORS as exc:
        print(f"npimitate: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    return result if isinstance(result, int) else 0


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


def _one_line(exc: BaseException) -> str:
    """The error as one line; an OS error names its path."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        return f"{exc.filename}: {exc.strerror}"
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    entry()
