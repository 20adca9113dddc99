"""The verdict on one case, and how a comparator fails a case with a message."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Verdict", "Mismatch"]


@dataclass(frozen=True)
class Verdict:
    """The outcome of one case. ``error`` is the size of the mistake in ``unit``, when it has one."""

    passed: bool
    message: str = ""
    error: float | None = None
    unit: str = ""


class Mismatch(Exception):
    """Raised inside comparators (the built-in ones and a course module's) to fail a case with a message."""
