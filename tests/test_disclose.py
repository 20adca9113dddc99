"""Disclosure alone: what a case's full record keeps under each hidden_feedback mode. In label mode two hidden
records that differ only in what the student's code chose (an exception's class or text, a type name, a
returned string, a shape, a traceback, how far off the answer is within one band) disclose alike."""
from __future__ import annotations

from dataclasses import replace

import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st

from grader.judge.disclose import CLOSE, Judged, disclose
from grader.model.results import CaseResult
from grader.model.values import Missing, Opaque, Raised

#: A failed hidden case as the judge records it in full: the grader's input and expected value, a diagnosis.
FULL = CaseResult(label="hidden 7", public=False, passed=False, message="", tags=("random",),
                  inputs="array([0.1, 0.2, 0.3])", expected="array([[1., 0., 0.], ...])", unit="rad",
                  diagnosis="transposed", hint="Your matrix is the transpose.", joints=(("joint 0", 0.1, 2.0),))

TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=2, max_size=40)
#: An exception's class (the skeleton's own NotImplementedError is the grader's reason: the judge words it itself).
NAME = st.from_regex(r"[A-Z][A-Za-z]{1,20}(Error|Exception)?", fullmatch=True).filter(lambda n: n != "NotImplementedError")
SHAPE = st.lists(st.integers(0, 10**6), min_size=1, max_size=3).map(tuple)


@st.composite
def student_choices(draw: st.DrawFn) -> tuple[str, float | None, object, str, str]:
    """(message, error, what came back, received as text, traceback) of one failed hidden case whose every
    student-chosen part is drawn: the judge's message says what came back as comparators do."""
    kind = draw(st.sampled_from(["raised", "opaque", "string", "shape", "off_far", "off_close"]))
    if kind == "raised":
        ename, evalue = draw(NAME), draw(TEXT)
        got: object = Raised(ename, evalue, draw(TEXT))
        return f"raised {ename}: {evalue}", None, got, f"raised {ename}: {evalue}", got.traceback
    if kind == "opaque":
        description = draw(TEXT)
        return f"the result should be an array of shape (3, 3), got {description}", None, Opaque(description), \
            description, ""
    if kind == "string":
        text = draw(TEXT)
        return f"skeleton['names'] is wrong: got {text!r}", None, text, repr(text), ""
    if kind == "shape":
        shape = draw(SHAPE)
        return f"the result should have shape (3, 3), got shape {shape}", None, draw(st.just(object())), str(shape), ""
    low, high = (CLOSE * 1.0001, 10.0) if kind == "off_far" else (1e-9, CLOSE)
    error = draw(st.floats(low, high))
    return f"the rotation is off by {error:.4g}° (geodesic angle)", error, object(), f"{error!r}", ""


def record(choices: tuple[str, float | None, object, str, str]) -> Judged:
    message, error, got, received, traceback = choices
    return Judged(replace(FULL, message=message, error=error, received=received, traceback=traceback), got)


def band(choices: tuple[str, float | None, object, str, str]) -> str:
    """What the grader may say of an answer (its kind and, measured, its band): the one bit a mode shows."""
    _, error, got, _, _ = choices
    if error is not None:
        return "close" if error <= CLOSE else "far"
    return "raised" if isinstance(got, Raised) else "answer"


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(200)
@given(student_choices(), student_choices())
def test_label_mode_discloses_nothing_the_students_code_chose(first, second):
    shown = [disclose(record(c), "label") for c in (first, second)]
    if band(first) == band(second):
        assert shown[0] == shown[1], shown
    for choices, case in zip((first, second), shown):
        assert case.inputs == case.expected == case.received == case.traceback == "" and case.joints == ()
        assert case.error is None and case.label == "hidden 7" and case.diagnosis == "transposed"
        for chosen in (choices[3], choices[4]):
            assert len(chosen) < 2 or chosen not in case.message


def test_label_mode_keeps_the_graders_own_words():
    """A message that names nothing the student chose stays; a measured error becomes its band."""
    for got in (Missing("the notebook does not define a function named rot_x"),
                Raised("NotImplementedError", "", "Traceback ..."), object()):
        judged = Judged(replace(FULL, message="should return a tuple (axis, angle)"), got)
        assert disclose(judged, "label").message == "should return a tuple (axis, angle)"
    off = Judged(replace(FULL, message="off by 0.5°", error=0.2), object())
    assert disclose(off, "label").message == f"the answer is wrong: off by more than {CLOSE:g} rad"
    refusal = Judged(replace(FULL, message="raised ValueError, as it should for this input, but it counts only once "
                                           "the function also passes a case with a valid input"),
                     Raised("ValueError", "zero axis 12"), grader_message=True)
    assert disclose(refusal, "label").message == refusal.full.message


def test_a_returned_string_is_found_in_a_message_that_quotes_it_escaped():
    """Found by the property above: a comparator writing the answer with repr escapes it (':\\r'), and the raw
    string was not found in its message."""
    judged = Judged(replace(FULL, message="the name is wrong: got ':\\r'"), ":\r")
    assert disclose(judged, "label").message == "the answer is wrong"


@pytest.mark.parametrize("mode", ["label", "input", "full"])
def test_public_cases_keep_everything_in_every_mode(mode):
    public = Judged(replace(FULL, public=True, message="raised KeyError: 'x'", error=0.3, received="raised KeyError",
                            traceback="Traceback (most recent call last): ..."), Raised("KeyError", "'x'"))
    assert disclose(public, mode) == public.full


def test_input_mode_shows_all_but_the_expected_value_and_full_mode_everything():
    hidden = Judged(replace(FULL, message="the rotation is off by 3°", error=0.05, received="array(...)",
                            traceback="Traceback ..."), object())
    shown = disclose(hidden, "input")
    # beside it, what label mode would say: all an always-visible report (Gradescope's tests) may show at once
    sealed = "the answer is wrong: off by more than 0.01 rad"
    assert disclose(hidden, "label").message == sealed
    assert shown == replace(hidden.full, expected="", label_message=sealed)
    assert disclose(hidden, "full") == replace(hidden.full, label_message=sealed)
    public = Judged(replace(hidden.full, public=True), object())
    assert all(disclose(public, mode) == public.full for mode in ("label", "input", "full"))


@pytest.mark.parametrize("mode", ["label", "input"])
def test_a_hidden_case_never_run_is_only_counted(mode):
    never = Judged(replace(FULL, ran=False, message="not tested: the kernel died"), Missing("not tested: the kernel died"))
    shown = disclose(never, mode)
    assert shown.label == "" and not shown.ran and shown.message == "not tested: the kernel died"
    assert disclose(never, "full").label == "hidden 7"
