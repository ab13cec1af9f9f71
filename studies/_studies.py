"""What the study scripts of ``studies/`` share (``policy_selection.py``,
...): each is run as ``python studies/NAME.py``, so this folder is on their import path."""

from __future__ import annotations


def floats(text: str) -> list[float]:
    """A comma-separated list of numbers, e.g. a ``--masses`` option: ``"0,0.5,"`` -> [0.0, 0.5]."""
    return [float(x) for x in text.split(",") if x.strip()]


def range_from_first(masses, lifts) -> float | None:
    """The heaviest mass of the run of lifted masses that starts at the first swept mass (None if
    that one fails): a sweep's range from 0 kg."""
    top = None
    for mass, ok in zip(masses, lifts, strict=True):
        if not ok:
            break
        top = mass
    return top
