"""The picture of a failed case for feedback: coordinate frames of a failing rotation, a robot skeleton for
failing FK, or the picture the course module adds (its ``PICTURES``, see ``course/registry.py``). The
drawing itself is ``figures.py``'s.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..figures import finite, frames_png, pair, skeleton_png
from ..model.cases import Case
from ..model.results import FunctionResult
from ..rubric import FunctionRubric

__all__ = ["picture_of_failure", "Picture"]

#: A course module's picture of a failed case: (rubric, case, expected, received) -> base64 PNG, or None
#: when this case has nothing to draw.
Picture = Callable[[FunctionRubric, Case, Any, Any], "str | None"]


def picture_of_failure(rubric: FunctionRubric, cases: list[Case], expected: list, received: list,
                       scored: FunctionResult, course: Picture | None = None, *,
                       hidden_too: bool = False) -> tuple[str, str] | None:
    """(label, base64 PNG) of the first failed case that has a picture, or None. ``course`` is the course
    module's picture of this function (its ``PICTURES``), tried instead of the built-in ones: frames for
    ``compare = "rotation"``, a skeleton for ``fk_tree`` and ``fk_chain``, drawn only where both the
    expected and the received answer are well-formed arrays (an expected ``Raised`` or a received
    ``Opaque`` has nothing to draw). A picture shows the expected answer: of a hidden case only when
    ``hidden_too`` (a rubric whose ``hidden_feedback`` shows expected values anyway)."""
    for case, exp, got, result in zip(cases, expected, received, scored.cases):
        if result.passed or not (case.public or hidden_too):
            continue
        title = f"{rubric.name}: {case.label}"
        if course is not None:
            png = course(rubric, case, exp, got)
            if png:
                return case.label, png
            continue
        if rubric.compare == "rotation":
            want, frame = finite(exp, (3, 3)), finite(got, (3, 3))
            if want is not None and frame is not None:
                return case.label, frames_png(want, frame, title)
        elif rubric.compare in ("fk_tree", "fk_chain") and pair(exp) and pair(got):
            k = 1 if rubric.compare == "fk_tree" else 0  # which of the pair holds the joint positions
            want = finite(exp[k])
            positions = finite(got[k], want.shape) if want is not None else None
            if want is None or positions is None or positions.ndim != 2 or positions.shape[1] != 3:
                continue
            parents = (case.args[0].parents if rubric.compare == "fk_tree"
                       else list(range(-1, len(positions) - 1)))
            if len(parents) == len(positions):
                return case.label, skeleton_png(parents, want, positions, title)
    return None
