"""Whether a notebook is blank: handed in as released, every graded function still unwritten."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..model.values import Raised

__all__ = ["is_blank"]


def _not_implemented(value: Any) -> bool:
    return isinstance(value, Raised) and value.ename == "NotImplementedError"


def is_blank(outputs: Mapping[str, Sequence[Any]]) -> bool:
    """True when every graded function (``outputs``: function -> what each of its cases gave, as the harness
    returns it) raised NotImplementedError on every one of its cases, as the released skeleton does.

    Not blank: a function that is missing (deleted or renamed: nothing to call is not the skeleton), a
    function that answers any case (one that raises NotImplementedError on purpose for some inputs, or a
    notebook where others are answered), a function with no cases, and a notebook with no graded function.
    """
    return bool(outputs) and all(values and all(map(_not_implemented, values)) for values in outputs.values())
