"""What came back for one case besides a value: the function raised, returned something unreadable, or
nothing arrived. The harness makes these (in the kernel's stead), the judge reads them.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Raised", "Opaque", "Missing", "CODECS"]

#: The codecs a function's outputs may travel with from the kernel: ``"numbers"`` (numbers, arrays, bools,
#: None and tuples of them; the default) or ``"data"`` (also strings, dicts with string keys and lists).
CODECS = ("numbers", "data")


@dataclass(frozen=True)
class Raised:
    """The student's function raised: exception name, message, traceback tail."""

    ename: str
    evalue: str
    traceback: str = ""
    value_error: bool = False


@dataclass(frozen=True)
class Opaque:
    """A returned value that is not numbers (e.g. a string), or could not be encoded."""

    description: str


@dataclass(frozen=True)
class Missing:
    """No output arrived for this case (the function is not defined, or the kernel stopped)."""

    reason: str
