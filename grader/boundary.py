"""The one boundary around a student's value: whatever fails on it is that case's failure, never the grader's.

Everything the grader does with a value that came back from a student's code runs through
:meth:`Boundary.guard`: decoding it (``engine/harness.py``), comparing it with the expected value
(``compare.judge``), looking for a misconception in it and formatting it for the case's record
(``score.score_function``), and drawing it (``grade.judge_outputs``). A comparator, codec, detector,
picture or formatter that raises on such a value costs the case (or only the aid: a hint, a picture),
with the stage's fallback and a note; it never makes the notebook ``error``.

The grader's own faults stay faults: a :class:`~grader.errors.KinegradeError` (raised on purpose, such
as a detector naming a mistake that has no hint) passes through, and so does a failure that the
grader's own value repeats: a stage given ``own`` (a comparator judging the expected value against
itself) that fails there too re-raises the first failure, which the per-notebook boundary records as
``error``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import TypeVar

from .errors import KinegradeError

__all__ = ["Boundary", "Stage", "Fault", "COULD_NOT_COMPARE"]

T = TypeVar("T")

#: A case whose answer made the comparison fail says this: the grader's own words, without a number or
#: anything the student's code chose (what a hidden case's record may say, see ``score._label_message``).
COULD_NOT_COMPARE = "the answer could not be compared with the expected one"


class Stage(str, Enum):
    """What the grader was doing with the student's value."""

    DECODE = "decode"
    COMPARE = "compare"
    DIAGNOSE = "diagnose"
    FORMAT = "format"
    PICTURE = "picture"


@dataclass(frozen=True)
class Fault:
    """One failure on a student's value: where, on which function's case, and the exception's class
    (shown for public cases only: on a hidden case the class the student's value provoked is a choice
    of the student's, a few bits of the input)."""

    stage: Stage
    function: str
    public: bool
    error: str


@dataclass
class Boundary:
    """Collects the faults of one notebook's judging; :meth:`notes` says them once per function and stage."""

    faults: list[Fault] = field(default_factory=list)

    def guard(self, stage: Stage, function: str, public: bool, work: Callable[[], T], fallback: Callable[[], T],
              own: Callable[[], object] | None = None) -> T:
        """``work()``, or ``fallback()`` when it raises, with the fault recorded. A grader's error raised on
        purpose passes through; so does the failure when ``own()`` (the same work on the grader's own value)
        raises too: then the stage itself is broken."""
        try:
            return work()
        except KinegradeError:
            raise
        except Exception as exc:  # the boundary: anything raised on a student's value is that case's failure
            failure = exc
        if own is not None and _raises(own):
            raise failure
        self.faults.append(Fault(stage, function, public, type(failure).__name__))
        return fallback()

    def notes(self) -> list[str]:
        """One note per (stage, function) that failed, in the order they first failed."""
        groups: dict[tuple[Stage, str], list[Fault]] = {}
        for fault in self.faults:
            groups.setdefault((fault.stage, fault.function), []).append(fault)
        return [_note(stage, function, faults) for (stage, function), faults in groups.items()]


def _raises(work: Callable[[], object]) -> bool:
    try:
        work()
    except Exception:  # the stage fails on the grader's own value: the stage is at fault
        return True
    return False


def _note(stage: Stage, function: str, faults: list[Fault]) -> str:
    errors = sorted({f.error for f in faults if f.public})
    why = f" ({', '.join(errors)})" if errors else ""
    n = len(faults)
    cases = f"{n} case" if n == 1 else f"{n} cases"
    if stage is Stage.DIAGNOSE:
        return f"the misconception check of {function} failed on {cases}{why}; no hint given there"
    if stage is Stage.PICTURE:
        return f"the picture of {function} could not be drawn{why}; left out"
    if stage is Stage.FORMAT:
        return f"{function}: the answer of {cases} could not be shown{why}; the case's verdict stands"
    what = "read" if stage is Stage.DECODE else "compared with the expected one"
    return f"{function}: the answer of {cases} could not be {what}{why}; {'it fails' if n == 1 else 'they fail'}"
