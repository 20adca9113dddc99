"""The picture of a failed case: the built-in comparisons' (coordinate frames of a failing rotation, a robot
skeleton for failing FK) and the choice of which failed case to draw. A course module's picture of a
function (its ``pictures``) replaces its comparison's. The drawing itself is ``figures.py``'s (matplotlib
is imported only when a picture is drawn).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .. import figures
from ..model.cases import Case
from ..model.results import FunctionResult
from ..rubric import FunctionRubric

__all__ = ["Picture", "picture_of_failure", "rotation_picture", "fk_chain_picture", "fk_tree_picture"]

#: The picture of a failed case: (rubric, case, expected, received) -> base64 PNG, or None when this case has
#: nothing to draw (an expected ``Raised``, a received ``Opaque``, arrays of the wrong shape).
Picture = Callable[[FunctionRubric, Case, Any, Any], "str | None"]


def rotation_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The expected axes and the received ones, both rotations (3, 3)."""
    want, frame = figures.finite(expected, (3, 3)), figures.finite(received, (3, 3))
    if want is None or frame is None:
        return None
    return figures.frames_png(want, frame, f"{rubric.name}: {case.label}")


def _skeletons(rubric: FunctionRubric, case: Case, expected: Any, received: Any, k: int,
               parents: Callable[[int], list[int]]) -> str | None:
    """Skeletons of the joint positions, item ``k`` (n, 3) of an FK answer's pair; ``parents(n)`` links them."""
    if not (figures.pair(expected) and figures.pair(received)):
        return None
    want = figures.finite(expected[k])
    positions = figures.finite(received[k], want.shape) if want is not None else None
    if want is None or positions is None or positions.ndim != 2 or positions.shape[1] != 3:
        return None
    links = parents(len(positions))
    if len(links) != len(positions):
        return None
    return figures.skeleton_png(links, want, positions, f"{rubric.name}: {case.label}")


def fk_chain_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """A chain's joint positions (the first of ``(positions, orientations)``), each joint the next one's parent."""
    return _skeletons(rubric, case, expected, received, 0, lambda n: list(range(-1, n - 1)))


def fk_tree_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """A tree's joint positions (the second of ``(rotations, translations)``), linked as the case's tree is."""
    return _skeletons(rubric, case, expected, received, 1, lambda n: list(case.args[0].parents))


def picture_of_failure(rubric: FunctionRubric, cases: list[Case], expected: list[Any], received: list[Any],
                       scored: FunctionResult, picture: Picture | None, *,
                       hidden_too: bool = False) -> tuple[str, str] | None:
    """(label, base64 PNG) of the first failed case that ``picture`` (the course module's picture of this
    function, else its comparison's) draws, or None. A picture shows the expected answer: of a hidden case
    only when ``hidden_too`` (a rubric whose ``hidden_feedback`` shows expected values anyway)."""
    if picture is None:
        return None
    for case, exp, got, result in zip(cases, expected, received, scored.cases):
        if result.passed or not (case.public or hidden_too):
            continue
        png = picture(rubric, case, exp, got)
        if png:
            return case.label, png
    return None
