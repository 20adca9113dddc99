"""Stage 4b: a function's points from its judged cases (expected outputs come from ``oracle``).

``score_function`` is a pure function of (rubric, cases, expected, received).
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..course.tree import KinematicTree
from ..engine.harness import Missing, Opaque, Raised
from ..reports.results import CaseResult, FunctionResult
from ..rubric import FunctionRubric
from .boundary import Boundary, Stage
from .cases import Case
from .compare import Comparator, Verdict, describe, fk_joint_errors, judge

__all__ = ["score_function", "format_value", "Diagnoser"]


def _student_text(value: Any) -> list[str]:
    """The strings in a received value that the student's code chose: an exception's text and class name,
    an unreadable value's type name, returned strings and keys."""
    if isinstance(value, Raised):
        return [value.evalue, value.ename]
    if isinstance(value, Opaque):
        return [value.description]
    if isinstance(value, str):
        return [value]
    if isinstance(value, (tuple, list)):
        return [text for item in value for text in _student_text(item)]
    if isinstance(value, dict):
        return [text for key, item in value.items() for text in (*_student_text(key), *_student_text(item))]
    return []


def _label_message(verdict: Verdict, got: Any) -> str:
    """What a failed hidden case says where only its label is shown: the verdict's message when it is
    the grader's own words, else a phrase of the grader's. Text the student's code chose (an exception's
    message or class name, a type name, a returned string) and numbers (a shape such as (314159, 0))
    could each carry the hidden input out, case after case."""
    if isinstance(got, Missing) or (isinstance(got, Raised) and got.ename == "NotImplementedError"):
        return verdict.message  # the grader's reason (not defined, not run, the skeleton's own raise)
    message = verdict.message
    # an exception's class too, even a built-in one: one of some 60, chosen per case, is 6 bits of the input
    chosen = [got.evalue, got.ename] if isinstance(got, Raised) else [t for t in _student_text(got) if len(t) > 1]
    # a message with a measured error is replaced by its band (see score_function); any other number in a
    # message could be the student's (a shape)
    grader_numbers = verdict.error is not None or not any(ch.isdigit() for ch in message)
    if grader_numbers and not any(text and text in message for text in chosen):
        return message
    if isinstance(got, Raised):
        return "raised an exception"
    return "the answer is wrong"


def format_value(value: Any) -> str:
    """A readable, bounded rendering of an input or output for feedback."""
    if isinstance(value, Raised):
        return f"raised {value.ename}: {value.evalue}"
    if isinstance(value, (Missing, Opaque)):
        return describe(value) if isinstance(value, Opaque) else value.reason
    if isinstance(value, KinematicTree):
        return f"<tree {value.name}: {len(value.joints)} joints, nq = {value.nq}>"
    if isinstance(value, tuple):
        return "(" + ",\n ".join(format_value(v) for v in value) + ")"
    if isinstance(value, (np.ndarray, float, np.floating)):
        return np.array2string(np.asarray(value), precision=5, suppress_small=True, max_line_width=100, threshold=60)
    return repr(value)[:400]


def _invalid_input(case: Case, expected: Any) -> bool:
    """A case whose input the function must refuse (tagged ``invalid``, or the reference raised)."""
    return "invalid" in case.tags or isinstance(expected, Raised)


def _format_inputs(case: Case) -> str:
    parts = [format_value(a) for a in case.args] + [f"{k}={format_value(v)}" for k, v in case.kwargs.items()]
    return ",\n".join(parts)


#: In label mode a failed hidden case says only whether its answer is within this of the expected one (in
#: its comparison's unit: radians, metres, or the array's own), never by how much: a student who returns
#: chosen values and reads how far off each is would learn the expected value, one resubmission at a
#: time, and a right answer off by a chosen amount would carry the case's input out.
CLOSE = 1e-2


#: The misconception detector's shape: (rubric, case, expected, received) -> (name, hint) or None.
Diagnoser = Callable[[FunctionRubric, Case, Any, Any], "tuple[str, str] | None"]


def score_function(rubric: FunctionRubric, cases: list[Case], expected: list[Any], received: list[Any],
                   signature: str = "", diagnose: Diagnoser | None = None,
                   hidden_feedback: str = "label", comparators: Mapping[str, Comparator] | None = None,
                   boundary: Boundary | None = None) -> FunctionResult:
    """Judge every case; points = rubric points x the share of cases passed (+ diagnosed share).
    ``comparators`` are the course module's, for a ``compare`` that is not built in. Whatever is done with a
    received value (compared, diagnosed, formatted) runs in ``boundary``: what fails there fails that case
    (or loses its hint), with a note.

    ``hidden_feedback`` (a rubric's, see ``rubric.HIDDEN_FEEDBACK``) decides what the record of a failed
    hidden case keeps: always its label, pass or fail, whether it is within :data:`CLOSE`, and its
    diagnosis (``label``); ``input`` adds the error size, the input, what came back and the traceback;
    ``full`` the expected value. Public cases keep everything.
    """
    boundary = boundary or Boundary()
    results, credit = [], 0.0
    verdicts = [judge(case, exp, got, rubric, comparators, boundary) for case, exp, got in zip(cases, expected, received)]
    # An invalid input is answered right by raising ValueError, which a function that computes nothing
    # does too: such cases count only once the function also passes a case with a valid input.
    invalid = [_invalid_input(case, exp) for case, exp in zip(cases, expected)]
    works = any(v.passed for v, bad in zip(verdicts, invalid) if not bad) or all(invalid)
    for case, exp, got, verdict, bad in zip(cases, expected, received, verdicts, invalid):
        refused_only = bad and verdict.passed and not works
        if refused_only:
            verdict = Verdict(False, "raised ValueError, as it should for this input, but it counts only once "
                                     "the function also passes a case with a valid input")
        diagnosis = ("", "")
        if not verdict.passed and diagnose is not None:
            diagnosis = boundary.guard(Stage.DIAGNOSE, rubric.name, case.public,
                                       functools.partial(_diagnosis, diagnose, rubric, case, exp, got), lambda: ("", ""))
        shown = "full" if case.public else hidden_feedback
        label_only = shown == "label" and not verdict.passed and not refused_only  # that message is the grader's
        failed = not verdict.passed
        answer = _Shown(verdict.message)
        if failed:
            answer = boundary.guard(Stage.FORMAT, rubric.name, case.public,
                                    functools.partial(_shown_answer, rubric, case, exp, got, verdict,
                                                      label_only, shown != "label", signature),
                                    functools.partial(_unshown, case, got, verdict))
        message, error = answer.message, verdict.error
        if label_only and error is not None:
            # how far off an answer is, in the student's hands, would measure the expected value (or, off a
            # right answer by a chosen amount, carry a hidden input out): a band, no number
            unit = f" {verdict.unit}" if verdict.unit else ""
            message = (f"the answer is close, but not within the tolerance: off by less than {CLOSE:g}{unit}"
                       if error <= CLOSE else f"the answer is wrong: off by more than {CLOSE:g}{unit}")
            error = None
        credit += 1.0 if verdict.passed else (rubric.diagnosed_share if diagnosis[0] else 0.0)
        ran = not isinstance(got, Missing)
        results.append(CaseResult(
            # a hidden case never run is only counted: not even its label is kept
            label=case.label if ran or shown == "full" else "", public=case.public, passed=verdict.passed, message=message,
            tags=case.tags, inputs=_format_inputs(case) if failed and shown != "label" else "",
            expected=format_value(exp) if failed and shown == "full" else "",
            received=answer.received, error=error, unit=verdict.unit, diagnosis=diagnosis[0], hint=diagnosis[1],
            traceback=got.traceback if isinstance(got, Raised) and shown != "label" else "",
            ran=ran, joints=answer.joints))
    score = rubric.points * credit / len(cases) if cases else 0.0
    return FunctionResult(rubric.name, round(score, 4), float(rubric.points), tuple(results), signature)


def _diagnosis(diagnose: Diagnoser, rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> tuple[str, str]:
    found = diagnose(rubric, case, expected, received)
    return ("", "") if found is None else (str(found[0]), str(found[1]))


@dataclass(frozen=True)
class _Shown:
    """What a case's record shows of the answer: its message, the answer itself, the FK joints that are off."""

    message: str
    received: str = ""
    joints: tuple[tuple[str, float, float], ...] = ()


def _shown_answer(rubric: FunctionRubric, case: Case, expected: Any, received: Any, verdict: Verdict,
                  label_only: bool, detail: bool, signature: str) -> _Shown:
    """A failed case's message (a phrase of the grader's where only its label is shown) and, with ``detail``,
    the received value and the FK joints' errors."""
    message = _label_message(verdict, received) if label_only else verdict.message
    if case.public and isinstance(received, Raised) and received.ename == "TypeError" and "argument" in received.evalue \
            and signature:
        message += f". The grader calls {signature}: keep the signature of the assignment"
    if not detail:
        return _Shown(message)
    return _Shown(message, format_value(received), fk_joint_errors(rubric.compare, case, expected, received))


def _unshown(case: Case, received: Any, verdict: Verdict) -> _Shown:
    """The record of a failed case whose answer could not be shown: the verdict's words where everything
    may be shown, else a phrase of the grader's."""
    if case.public:
        return _Shown(verdict.message)
    return _Shown("raised an exception" if isinstance(received, Raised) else "the answer is wrong")
