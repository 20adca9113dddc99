"""A test case: one call of a graded function, as the course's generators make it and the engine runs it."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Case"]


@dataclass(frozen=True)
class Case:
    """One call of a graded function: ``function(*args, **kwargs)``. Public cases are the ones
    ``kinegrade check`` runs; ``tags`` (``gimbal``, ``pi``, ``random`` ...) tell cases apart."""

    label: str
    args: tuple[Any, ...]
    kwargs: dict[str, Any] = field(default_factory=dict)
    public: bool = False
    tags: tuple[str, ...] = ()
