"""The ``npimitate`` command line.

Subcommands: ``lift`` (the whole experiment), ``demo``, ``plan``, ``fit-policy``, ``evaluate``,
``bench``. Bad input (a malformed file, an impossible option, an existing run folder) exits with
status 2 and a one-line message on stderr, never a traceback.
"""

from __future__ import annotations

import sys

import click

from npimitate import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="npimitate")
def cli() -> None:
    """Teach a simulated humanoid to lift objects of unseen mass from one demonstration.

    After Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008).
    """


# Errors that mean "the input was bad", reported in one line with exit status 2.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning usage and input errors into one line and status 2."""
    try:
        result = cli.main(args=argv, prog_name="npimitate", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        print("npimitate: aborted", file=sys.stderr)
        return 130
    except click.UsageError as exc:
        print(f"npimitate: error: {exc.format_message()}", file=sys.stderr)
        return 2
    except USER_ERRORS as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"npimitate: error: {message}", file=sys.stderr)
        return 2
    return result if isinstance(result, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
