"""Misconception detector: recognise the classic rotation and FK mistakes in a failed case."""
from __future__ import annotations

from typing import Any

from .cases import Case
from .rubric import FunctionRubric

__all__ = ["diagnose"]


def diagnose(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> tuple[str, str] | None:
    """(name, hint) of the mistake that explains ``received``, or None."""
    return None
