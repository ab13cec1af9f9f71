"""Progress display for long steps: a rich progress bar on stderr, or nothing.

Library code reports progress through a plain callback
``progress(step: str, done: int, total: int)`` so it never depends on a terminal; the CLI passes
``Progress.callback``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

ProgressCallback = Callable[[str, int, int], None]


def silent(step: str, done: int, total: int) -> None:
    """A progress callback that shows nothing."""


class Progress:
    """A rich progress display with one bar per named step, written to stderr."""

    def __init__(self, *, enabled: bool = True):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
        )
        from rich.progress import Progress as RichProgress

        self.console = Console(file=sys.stderr)
        self._progress = RichProgress(
            TextColumn("{task.description:<40}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=self.console,
            disable=not enabled,
            transient=False,
        )
        self._tasks: dict[str, int] = {}

    def __enter__(self) -> Progress:
        self._progress.start()
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:  # an error leaves no half-drawn bars above its one-line message
            self._progress.live.transient = True
            self.console.quiet = True
        self._progress.stop()

    def callback(self, step: str, done: int, total: int) -> None:
        """Advance (or create) the bar named ``step`` to ``done`` of ``total``."""
        if step not in self._tasks:
            self._tasks[step] = self._progress.add_task(step, total=max(total, 1))
        self._progress.update(self._tasks[step], completed=done, total=max(total, 1))

    def log(self, message: str) -> None:
        self._progress.console.print(message)
