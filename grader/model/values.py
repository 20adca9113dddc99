"""What came back for one case besides a value: the function raised, returned something unreadable, or
nothing arrived. The harness makes these (in the kernel's stead), the judge reads them. And the JSON
form of a case's values, as they are sent to the kernel and stored with the public expectations.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Raised", "Opaque", "Missing", "CODECS", "encode_value"]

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


def encode_value(value: Any) -> Any:
    """JSON form of a case argument: arrays become ``{"__ndarray__": nested lists, "shape": [...]}`` (the
    shape, since nested lists lose it when a dimension is 0); values with a ``to_json()`` (a kinematic tree)
    are sent as that data."""
    if hasattr(value, "to_json"):
        return encode_value(value.to_json())
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "shape": list(value.shape)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [encode_value(v) for v in value]
    if isinstance(value, dict):
        return {k: encode_value(v) for k, v in value.items()}
    return value
