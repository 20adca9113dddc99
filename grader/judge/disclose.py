"""Stage 4c: what the record of a failed hidden case may show, decided after scoring and apart from it.

``score_function`` (``judge/score.py``) makes every case's full record: everything known, as a public
case shows it. :func:`disclose` is the only step that strips it, for the rubric's ``hidden_feedback``
(``rubric.HIDDEN_FEEDBACK``): a public case keeps everything; a hidden one keeps, in ``full`` mode,
everything too; in ``input`` mode all but the expected value (both with the label mode's message kept
beside, for what may be shown before grades are published); in ``label`` mode (the default) its label,
pass or fail, whether its answer is within :data:`CLOSE`, its diagnosis and hint, and a message only
when it is the grader's own words. A hidden case never run keeps no label in either of the last two.

Pure: the full record and the value that came back (whose student-chosen text decides whether a message
is the grader's own) decide the disclosed record, nothing else.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from ..model.results import CaseResult
from ..model.values import Missing, Opaque, Raised

__all__ = ["Judged", "disclose", "CLOSE"]

#: In label mode a failed hidden case says only whether its answer is within this of the expected one (in
#: its comparison's unit: radians, metres, or the array's own), never by how much: a student who returns
#: chosen values and reads how far off each is would learn the expected value, one resubmission at a
#: time, and a right answer off by a chosen amount would carry the case's input out.
CLOSE = 1e-2


@dataclass(frozen=True)
class Judged:
    """One case as the judge knows it, before disclosure: its full record (every field a public case shows)
    and what came back for it (an answer, or :class:`Raised`, :class:`Missing`, :class:`Opaque`).
    ``grader_message``: the message is the grader's own whatever came back (a refusal that counts only once
    the function passes a valid case)."""

    full: CaseResult
    received: Any
    grader_message: bool = False


def disclose(judged: Judged, hidden_feedback: str) -> CaseResult:
    """The record of ``judged.full`` that the results keep under ``hidden_feedback`` (see the module docstring).
    A hidden case shown beyond its label (``input``, ``full``) also keeps, as ``label_message``, the message
    label mode gives it: what it may say before grades are published (Gradescope's visible tests)."""
    full = judged.full
    if full.public:
        return full
    sealed = _label_record(judged)
    if hidden_feedback == "full":
        return replace(full, label_message=sealed.message)
    if hidden_feedback == "input":
        return replace(full, label=sealed.label, expected="", label_message=sealed.message)
    return sealed  # label mode, and any mode not known here: the least


def _label_record(judged: Judged) -> CaseResult:
    """A hidden case's record in label mode."""
    full = judged.full
    label = full.label if full.ran else ""  # a hidden case never run is only counted
    message, error = full.message, full.error
    if not full.passed and not judged.grader_message:
        message = _label_message(full.message, error, judged.received)
        if error is not None:
            # how far off an answer is, in the student's hands, would measure the expected value (or, off a
            # right answer by a chosen amount, carry a hidden input out): a band, no number
            unit = f" {full.unit}" if full.unit else ""
            message = (f"the answer is close, but not within the tolerance: off by less than {CLOSE:g}{unit}"
                       if error <= CLOSE else f"the answer is wrong: off by more than {CLOSE:g}{unit}")
            error = None
    return replace(full, label=label, message=message, error=error, inputs="", expected="", received="",
                   traceback="", joints=())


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


def _label_message(message: str, error: float | None, got: Any) -> str:
    """What a failed hidden case says where only its label is shown: the judge's message when it is the
    grader's own words, else a phrase of the grader's. Text the student's code chose (an exception's
    message or class name, a type name, a returned string) and numbers (a shape such as (314159, 0))
    could each carry the hidden input out, case after case."""
    if isinstance(got, Missing) or (isinstance(got, Raised) and got.ename == "NotImplementedError"):
        return message  # the grader's reason (not defined, not run, the skeleton's own raise)
    # an exception's class too, even a built-in one: one of some 60, chosen per case, is 6 bits of the input
    chosen = [got.evalue, got.ename] if isinstance(got, Raised) else [t for t in _student_text(got) if len(t) > 1]
    # a message with a measured error is replaced by its band (see disclose); any other number in a message
    # could be the student's (a shape)
    grader_numbers = error is not None or not any(ch.isdigit() for ch in message)
    # as written, or as a comparator's repr writes it (escaped: a '\r' of the student's is '\\r' there)
    if grader_numbers and not any(text and (text in message or repr(text)[1:-1] in message) for text in chosen):
        return message
    if isinstance(got, Raised):
        return "raised an exception"
    return "the answer is wrong"
