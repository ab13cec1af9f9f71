"""Outcomes that end a run early without being bad input."""

from __future__ import annotations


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
