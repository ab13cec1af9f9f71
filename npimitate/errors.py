"""Outcomes that end a run early without being bad input."""

from __future__ import annotations


class NoStablePlanError(RuntimeError):
    """A mass the run needs has no stable plan within the planner's budget.

    Raised after everything planned so far has been written to the run folder, so the trials can
    be inspected; the CLI reports it in one line with exit status 1.
    """
