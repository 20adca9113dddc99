"""What the late policy did, in words: one line for the gradebook and exports, a paragraph for feedback."""
from __future__ import annotations

from datetime import timedelta

from ..model.late import LateMark
from ..model.results import points

__all__ = ["late_summary", "late_explanation", "duration_text"]


def duration_text(seconds: float) -> str:
    """``1 d 3 h 12 min``, to the minute (``less than a minute`` below one)."""
    minutes = int(timedelta(seconds=seconds) // timedelta(minutes=1))
    if minutes <= 0:
        return "less than a minute"
    days, rest = divmod(minutes, 24 * 60)
    hours, mins = divmod(rest, 60)
    return " ".join(f"{n} {unit}" for n, unit in ((days, "d"), (hours, "h"), (mins, "min")) if n)


def _unit(mark: LateMark) -> str:
    return "hour" if mark.unit_hours == 1 else "day" if mark.unit_hours == 24 else f"{mark.unit_hours:g} hours"


def late_summary(mark: LateMark) -> str:
    """One line: how late, against which deadline, and what it cost."""
    extended = f" (extended to {mark.extended})" if mark.extended != mark.deadline else ""
    head = (f"{mark.notebook} submitted {mark.submitted}, {duration_text(mark.late_seconds)} after the deadline "
            f"{mark.deadline}{extended}")
    if mark.excused:
        return f"{head}: excused, nothing deducted"
    if mark.deducted == 0:
        why = "within the grace period" if mark.within_grace else "within the extension" if extended else "no penalty"
        return f"{head}: {why}, nothing deducted"
    return f"{head}: -{mark.percent:g}% (-{points(mark.deducted)} points)"


def late_explanation(mark: LateMark, raw: float) -> str:
    """The feedback's paragraph: :func:`late_summary`, the rule that gave it, and the score before and after."""
    line = late_summary(mark)
    if mark.excused or mark.deducted == 0:
        return f"Late: {line}. Your score stays {points(raw)}."
    grace = f" after a grace period of {mark.grace_minutes:g} min" if mark.grace_minutes else ""
    return (f"Late: {line}. The course deducts {mark.penalty:g}% of the notebook's points for every started {_unit(mark)} "
            f"after the deadline{grace}, at most {mark.cap:g}%. Your score: {points(raw - mark.deducted)} "
            f"({points(raw)} before the penalty).")
