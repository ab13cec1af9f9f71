"""What ends a command early: bad input (``BadInput``, exit 2), a mass without a stable plan
(``NoStablePlanError``), and everything else, which is a fault of the program (``npimitate.cli``
reports it as an internal error, exit 1, with its traceback in a log file)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class BadInput(ValueError):
    """The user's input (an option, a file, a folder, a configuration) cannot be used; the
    message names it. Raised only where input is checked (``checking_input``)."""


@contextlib.contextmanager
def checking_input(what: str = "") -> Iterator[None]:
    """Within the block, what reads and checks the user's input runs: a ``ValueError``,
    ``OverflowError`` or ``OSError`` it raises is bad input (``BadInput``, the message prefixed
    with ``what`` where given). Outside such a block the same errors are faults of the program."""
    try:
        yield
    except BadInput:
        raise
    except (ValueError, OverflowError, OSError) as error:
        raise BadInput(f"{what}: {one_line(error)}" if what else one_line(error)) from error


def one_line(error: BaseException) -> str:
    """The error as one line; an OS error names its path."""
    if isinstance(error, OSError) and error.strerror and error.filename:
        return f"{error.filename}: {error.strerror}"
    return " ".join(str(error).split()) or type(error).__name__


class NoStablePlanError(RuntimeError):
    """A mass the run needs has no stable plan within the planner's budget.

    Raised after everything planned so far has been written to the run folder, so the trials can
    be inspected; the CLI reports it in one line with exit status ``exit_code``: 1, or 2 where
    the demonstration itself is the cause (no lean of the legs balances it on this robot at that
    mass, ``unbalanced``).
    """

    def __init__(self, message: str, *, unbalanced: bool = False):
        super().__init__(message)
        self.exit_code = 2 if unbalanced else 1
