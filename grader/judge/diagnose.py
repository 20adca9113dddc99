"""Misconception detector: recognise the classic rotation and FK mistakes in a failed case.

The course module of each notebook (``course/registry.py``) lists, per graded function, detectors
tried in order; each names the mistake that explains the student's answer, or returns None. Most
are built with :func:`from_variants`: the known wrong variants of the right answer are computed
from the same input (with the grader's own helpers, independent of the student's code) and
compared with what the student returned. The first match names the mistake, with the course's hint
pointing to the lecture's formula. Detectors never give points; the rubric's ``diagnosed_share`` may.
:func:`helper_failures` says when a failure may follow from a failed graded function the code calls.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``.
"""
from __future__ import annotations

import ast
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from ..errors import SolutionError
from ..model.cases import Case
from ..model.results import FunctionResult
from ..model.values import Missing, Opaque, Raised
from ..rubric import FunctionRubric

__all__ = ["diagnose", "Detector", "Variants", "from_variants", "close", "close_pair", "quat_close", "Misconceptions",
           "helper_failures"]

#: A detector: (rubric, case, expected, received) -> the name of the mistake, or None.
Detector = Callable[[FunctionRubric, Case, Any, Any], "str | None"]
#: Wrong variants of the right answer: (misconception name, value) pairs.
Variants = Iterator[tuple[str, Any]]


class Misconceptions(Protocol):
    """What the detector needs of a course module."""

    @property
    def name(self) -> str: ...

    @property
    def detectors(self) -> Mapping[str, tuple[Detector, ...]]: ...

    @property
    def hints(self) -> Mapping[str, str]: ...

    @property
    def function_hints(self) -> Mapping[tuple[str, str], str]: ...


def close(a: Any, b: Any, tol: float) -> bool:
    """Same shape, finite, and equal within ``tol`` (absolute) entry by entry."""
    try:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == b.shape and bool(np.all(np.isfinite(a))) and float(np.max(np.abs(a - b), initial=0.0)) <= tol


def close_pair(a: Any, b: Any, tol: float) -> bool:
    """Tuples of the same length whose items are :func:`close`."""
    return (isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b)
            and all(close(x, y, tol) for x, y in zip(a, b)))


def quat_close(a: Any, b: Any, tol: float) -> bool:
    """:func:`close` up to the sign of a quaternion."""
    return close(a, b, tol) or close(a, -np.asarray(b, dtype=float), tol)


def from_variants(variants: Callable[[Case, Any], Variants]) -> Detector:
    """A detector that matches the student's answer against ``variants(case, expected)`` in order.

    Tuples are matched item by item, quaternions standing for rotations (``compare =
    "quat_rotation"``) up to sign, everything else entry by entry, within the rubric's ``tol``
    (at least 1e-6)."""
    def detect(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
        tol = max(rubric.tol, 1e-6)
        for candidate, value in variants(case, expected):
            if isinstance(value, tuple):
                matched = close_pair(received, value, tol)
            elif rubric.compare == "quat_rotation":
                matched = quat_close(received, value, tol)
            else:
                matched = close(received, value, tol)
            if matched:
                return candidate
        return None
    return detect


def diagnose(module: Misconceptions, rubric: FunctionRubric, case: Case, expected: Any,
             received: Any) -> tuple[str, str] | None:
    """(name, hint) of the mistake that explains ``received``, from ``module``'s detectors, or None."""
    if isinstance(expected, Raised) or isinstance(received, (Raised, Missing, Opaque)) or received is None:
        return None  # only an actual answer can show a misconception
    name = None  # a detector that raises on the answer is the judging boundary's (score.score_function)
    for detect in module.detectors.get(rubric.name, ()):
        name = detect(rubric, case, expected, received)
        if name:
            break
    if not name:
        return None
    if name not in module.hints:
        raise SolutionError(f"course module {module.name}: a detector of {rubric.name} named {name!r}, "
                            f"which has no hint in its misconceptions")
    return name, module.hints[name] + module.function_hints.get((name, rubric.name), "")


def helper_failures(sources: Iterable[str], functions: Sequence[FunctionResult]) -> list[str]:
    """Notes for failed graded functions whose code (in ``sources``, the student's code cells) calls
    another graded function that failed too, directly or through the notebook's other functions:
    "fk_frame calls your channel_rotation, which fails 23 of 24 cases: fix channel_rotation first"."""
    names: dict[str, set[str]] = {}  # every top-level function of the notebook -> the names it uses
    for source in sources:
        try:
            tree = ast.parse(source)
        except (SyntaxError, ValueError, RecursionError, MemoryError):  # a cell that cannot be read calls nothing
            continue
        for node in tree.body:
            if isinstance(node, ast.FunctionDef):
                names[node.name] = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    failed = {f.name: f for f in functions if f.score < f.max_score and f.cases}
    notes = []
    for name in failed:
        reached: set[str] = set()
        todo = [name]
        while todo:  # through the notebook's other functions (private helpers), not through graded ones
            for used in names.get(todo.pop(), set()) - reached:
                reached.add(used)
                if used in names and used not in failed and used != name:
                    todo.append(used)
        for helper in (h for h in failed if h != name and h in reached):
            cases = failed[helper].cases
            notes.append(f"{name} calls your {helper}, which fails {sum(not c.passed for c in cases)} of "
                         f"{len(cases)} cases: fix {helper} first, and {name} may pass with it")
    return notes
