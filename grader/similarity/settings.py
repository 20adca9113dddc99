"""How ``kinegrade similarity`` compares code: its one value type of options, with no imports, so that the
command line can show the defaults without loading the rest."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Settings", "DEFAULT_THRESHOLD"]

#: The score at or above which a pair is reported. The test class (tests/similarity_class.py) puts its
#: honest pairs at 0.38 or less and its copies at 0.79 or more; docs/similarity.md says more.
DEFAULT_THRESHOLD = 0.6


@dataclass(frozen=True)
class Settings:
    """How code is compared. ``k`` tokens make a k-gram (about a line of code), ``window`` k-grams a
    winnowing window: a shared run of ``k + window - 1`` tokens or more is always found. A function with
    fewer than ``min_tokens`` tokens of its own is not compared; a k-gram in more than ``common`` students'
    code of a function does not count between students."""

    threshold: float = DEFAULT_THRESHOLD
    min_tokens: int = 40
    common: int = 10
    k: int = 12
    window: int = 6
