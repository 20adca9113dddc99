"""Late work: the course's policy, a student's extension, and the penalty, as pure functions.

Times are naive ``datetime`` values in the LMS's local time (zip archives, from which ``collect`` takes
submission times, hold no time zone; a course's deadlines are written in the same clock). A submission
``late_by`` after its deadline (after any extension) is on time within the grace period; past it, it loses
``penalty`` percent of its raw score for every started ``unit`` (a day or an hour) counted from the
deadline, at most ``cap`` percent. An excused submission keeps its raw score. The raw score is never
changed: a :class:`LateMark` says what was deducted, beside it.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from datetime import datetime, timedelta
from typing import Any

__all__ = ["LatePolicy", "Extension", "LateMark", "LateInputs", "late_percent", "penalised", "late_marks", "NO_EXTENSION"]


@dataclass(frozen=True)
class LatePolicy:
    """A course's late policy (``course.toml``'s ``[late]``); ``deadlines`` by notebook name. Percentages are
    of a notebook's raw score, 0 <= ``penalty``, ``cap`` <= 100 (checked where the file is read)."""

    deadlines: Mapping[str, datetime] = field(default_factory=dict)
    grace: timedelta = timedelta(0)
    penalty: float = 0.0
    unit: timedelta = timedelta(days=1)
    cap: float = 100.0


@dataclass(frozen=True)
class Extension:
    """What an instructor granted one student for one notebook: ``excused`` (no penalty at all), or
    ``extra`` time added to the deadline."""

    excused: bool = False
    extra: timedelta = timedelta(0)


NO_EXTENSION = Extension()


def late_percent(late_by: timedelta, policy: LatePolicy) -> float:
    """The percent of the raw score deducted for a submission ``late_by`` after its deadline (negative:
    early). Non-decreasing in ``late_by``; 0 up to the grace period; at most ``policy.cap``."""
    if late_by <= policy.grace or late_by <= timedelta(0):
        return 0.0
    started_units = -(-late_by // policy.unit)  # exact: timedelta // timedelta is an int
    return float(min(policy.cap, started_units * policy.penalty))


def penalised(raw: float, late_by: timedelta | None, policy: LatePolicy, extension: Extension = NO_EXTENSION) -> float:
    """The score after the penalty: ``raw`` when the submission time is unknown (``None``) or the student is
    excused; else ``raw`` less :func:`late_percent` of it, with the extension's time added to the deadline.
    Never below 0 nor above ``raw`` (for ``raw`` >= 0)."""
    if late_by is None or extension.excused:
        return raw
    percent = late_percent(late_by - extension.extra, policy)
    return raw if percent == 0 else min(raw, max(0.0, raw - raw * percent / 100))


@dataclass(frozen=True)
class LateMark:
    """One notebook submitted after its deadline: when, against which deadline (with the extension), how much
    was deducted. Times as ISO text, as result.json keeps them."""

    notebook: str
    submitted: str
    deadline: str
    #: The deadline with the student's extension (the same as ``deadline`` without one).
    extended: str
    late_seconds: float
    percent: float
    deducted: float
    excused: bool = False
    within_grace: bool = False
    #: The policy applied: percent per started unit, the unit in hours, the cap, the grace period in minutes.
    penalty: float = 0.0
    unit_hours: float = 24.0
    cap: float = 100.0
    grace_minutes: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LateMark:
        return cls(**data)


def late_marks(scores: Mapping[str, float], submitted: Mapping[str, datetime], policy: LatePolicy,
               extensions: Mapping[str, Extension]) -> tuple[LateMark, ...]:
    """A mark for each notebook of ``scores`` (notebook -> raw score, in order) that has a deadline and a
    submission time after it; ``extensions`` by notebook. A submission on time, or of unknown time, gets none."""
    marks = []
    for notebook, raw in scores.items():
        deadline, when = policy.deadlines.get(notebook), submitted.get(notebook)
        if deadline is None or when is None or when <= deadline:
            continue
        extension = extensions.get(notebook, NO_EXTENSION)
        late_by = when - deadline
        after = penalised(raw, late_by, policy, extension)
        extended = deadline + extension.extra
        marks.append(LateMark(notebook, when.isoformat(sep=" "), deadline.isoformat(sep=" "),
                              extended.isoformat(sep=" "), late_by.total_seconds(),
                              0.0 if extension.excused else late_percent(late_by - extension.extra, policy),
                              round(raw - after, 4), extension.excused,
                              within_grace=not extension.excused and when > extended and when - extended <= policy.grace,
                              penalty=policy.penalty, unit_hours=policy.unit / timedelta(hours=1), cap=policy.cap,
                              grace_minutes=policy.grace / timedelta(minutes=1)))
    return tuple(marks)


@dataclass(frozen=True)
class LateInputs:
    """What the late policy needs for a class: the policy, each student's submission times (student ->
    notebook -> time) and extensions (student -> notebook -> extension)."""

    policy: LatePolicy
    times: Mapping[str, Mapping[str, datetime]] = field(default_factory=dict)
    extensions: Mapping[str, Mapping[str, Extension]] = field(default_factory=dict)

    def marks(self, student: str, scores: Mapping[str, float]) -> tuple[LateMark, ...]:
        """:func:`late_marks` of ``student``'s raw ``scores`` (notebook -> score)."""
        return late_marks(scores, self.times.get(student, {}), self.policy, self.extensions.get(student, {}))
