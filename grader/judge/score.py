"""Stage 4b: a function's points from its judged cases (expected outputs come from ``oracle``).

``judge_cases`` makes each case's full record; ``score_function`` counts the points and keeps each record as
the rubric's ``hidden_feedback`` lets it be shown (``judge/disclose.py``). Both are pure functions of (rubric,
cases, expected, received).
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..boundary import Boundary, Stage
from ..kinematics.tree import KinematicTree
from ..model.cases import Case
from ..model.results import CaseResult, FunctionResult
from ..model.values import Missing, Opaque, Raised
from ..model.verdicts import Verdict
from ..rubric import FunctionRubric
from .compare import Comparison, JointErrors, comparison, describe, judge
from .disclose import Judged, disclose

__all__ = ["score_function", "judge_cases", "format_value", "Diagnoser"]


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


#: The misconception detector's shape: (rubric, case, expected, received) -> (name, hint) or None.
Diagnoser = Callable[[FunctionRubric, Case, Any, Any], "tuple[str, str] | None"]


def judge_cases(rubric: FunctionRubric, cases: list[Case], expected: list[Any], received: list[Any],
                signature: str = "", diagnose: Diagnoser | None = None,
                comparators: Mapping[str, Comparison] | None = None, boundary: Boundary | None = None
                ) -> list[Judged]:
    """Every case judged, with its full record (everything known, as a public case shows it) and what came
    back: what :func:`~grader.judge.disclose.disclose` strips for a hidden case, and what the points count.
    ``comparators`` are the course module's, for a ``compare`` that is not built in. Whatever is done with a
    received value (compared, diagnosed, formatted) runs in ``boundary``: what fails there fails that case
    (or loses its hint, or shows no answer), with a note."""
    boundary = boundary or Boundary()
    verdicts = [judge(case, exp, got, rubric, comparators, boundary) for case, exp, got in zip(cases, expected, received)]
    # An invalid input is answered right by raising ValueError, which a function that computes nothing
    # does too: such cases count only once the function also passes a case with a valid input.
    invalid = [_invalid_input(case, exp) for case, exp in zip(cases, expected)]
    works = any(v.passed for v, bad in zip(verdicts, invalid) if not bad) or all(invalid)
    joints = _joints(rubric.compare, comparators)
    judged = []
    for case, exp, got, verdict, bad in zip(cases, expected, received, verdicts, invalid):
        refused_only = bad and verdict.passed and not works
        if refused_only:
            verdict = Verdict(False, "raised ValueError, as it should for this input, but it counts only once "
                                     "the function also passes a case with a valid input")
        diagnosis = ("", "")
        if not verdict.passed and diagnose is not None:
            diagnosis = boundary.guard(Stage.DIAGNOSE, rubric.name, case.public,
                                       functools.partial(_diagnosis, diagnose, rubric, case, exp, got), lambda: ("", ""))
        message = verdict.message
        if case.public and isinstance(got, Raised) and got.ename == "TypeError" and "argument" in got.evalue and signature:
            message += f". The grader calls {signature}: keep the signature of the assignment"
        failed = not verdict.passed
        answer = _Answer(message)
        if failed:
            answer = boundary.guard(Stage.FORMAT, rubric.name, case.public,
                                    functools.partial(_answer, message, case, exp, got, joints),
                                    functools.partial(_unshown, message, case, got))
        full = CaseResult(
            label=case.label, public=case.public, passed=verdict.passed, message=answer.message, tags=case.tags,
            inputs=_format_inputs(case) if failed else "", expected=format_value(exp) if failed else "",
            received=answer.received, error=verdict.error, unit=verdict.unit,
            diagnosis=diagnosis[0], hint=diagnosis[1], traceback=got.traceback if isinstance(got, Raised) else "",
            ran=not isinstance(got, Missing), joints=answer.joints)
        judged.append(Judged(full, got, grader_message=refused_only or answer.grader_message))
    return judged


def _diagnosis(diagnose: Diagnoser, rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> tuple[str, str]:
    found = diagnose(rubric, case, expected, received)
    return ("", "") if found is None else (str(found[0]), str(found[1]))


@dataclass(frozen=True)
class _Answer:
    """What a failed case's full record shows of the answer: its message, the answer itself, the joints that
    are off; ``grader_message`` when the message is a phrase of the grader's in place of the judge's."""

    message: str
    received: str = ""
    joints: tuple[tuple[str, float, float], ...] = ()
    grader_message: bool = False


def _answer(message: str, case: Case, expected: Any, received: Any, joints: JointErrors | None) -> _Answer:
    return _Answer(message, format_value(received), joints(case, expected, received) if joints else ())


def _unshown(message: str, case: Case, received: Any) -> _Answer:
    """The record of a failed case whose answer could not be shown: the judge's words where everything may
    be shown, else a phrase of the grader's."""
    if case.public:
        return _Answer(message)
    return _Answer("raised an exception" if isinstance(received, Raised) else "the answer is wrong",
                   grader_message=True)


def _joints(compare: str, comparators: Mapping[str, Comparison] | None) -> JointErrors | None:
    """The per-joint error table of the comparison (None for one without, or a name no comparison has: the
    judge says so for each case that reaches it)."""
    try:
        return comparison(compare, comparators).joints
    except KeyError:
        return None


def score_function(rubric: FunctionRubric, cases: list[Case], expected: list[Any], received: list[Any],
                   signature: str = "", diagnose: Diagnoser | None = None,
                   hidden_feedback: str = "label", comparators: Mapping[str, Comparison] | None = None,
                   boundary: Boundary | None = None) -> FunctionResult:
    """Judge every case (:func:`judge_cases`); points = rubric points x the share of cases passed (+ the
    diagnosed share of each failed case with a diagnosis), the bonus cases (``rubric.is_bonus``) for the bonus
    points, the others for the function's own; each record as ``hidden_feedback`` (a rubric's,
    see ``rubric.HIDDEN_FEEDBACK``) lets it be shown (:func:`~grader.judge.disclose.disclose`)."""
    judged = judge_cases(rubric, cases, expected, received, signature, diagnose, comparators, boundary)
    bonus = [rubric.is_bonus(case) for case in cases]
    main_score = rubric.main_points * _share(rubric, [j for j, b in zip(judged, bonus) if not b])
    bonus_score = rubric.bonus_points * _share(rubric, [j for j, b in zip(judged, bonus) if b])
    return FunctionResult(rubric.name, round(main_score + bonus_score, 4), float(rubric.main_points + rubric.bonus_points),
                          tuple(disclose(j, hidden_feedback) for j in judged), signature,
                          bonus_max=float(rubric.bonus_points), bonus_score=round(bonus_score, 4))


def _share(rubric: FunctionRubric, judged: list[Judged]) -> float:
    """The share of ``judged``'s points earned: passed cases, and the diagnosed share of failed ones with a
    diagnosis (0 of none)."""
    credit = sum((1.0 if j.full.passed else (rubric.diagnosed_share if j.full.diagnosis else 0.0) for j in judged), 0.0)
    return credit / len(judged) if judged else 0.0
