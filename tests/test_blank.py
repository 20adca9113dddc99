"""Status ``blank``: a notebook handed in as released (every graded function still raises
NotImplementedError) is told apart from an attempt that failed; deleting a function, or raising
NotImplementedError on purpose beside answered functions, is an attempt."""
from __future__ import annotations

import csv
import io
import json

import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st

from grader.grade import BLANK_MESSAGE, GradingContext, GradingOptions, grade_student
from grader.judge.blank import is_blank
from grader.model.results import FunctionResult, NotebookResult, StudentResult
from grader.model.status import Status
from grader.model.values import Missing, Opaque, Raised
from grader.reports.class_report import class_report_markdown, summarize
from grader.reports.feedback import feedback_markdown
from grader.reports.gradebook import gradebook_csv, summary_table

NIE = Raised("NotImplementedError", "")
#: Anything else a case can give back: a value, another exception, nothing, something unreadable.
OTHER = st.one_of(st.floats(allow_nan=False), st.just(Raised("ValueError", "bad axis", value_error=True)),
                  st.just(Raised("TypeError", "")), st.just(Missing("the notebook does not define a function named f")),
                  st.just(Opaque("a str")), st.just(Raised("NotImplementedErrorX", "")))


def test_every_case_of_every_function_not_implemented_is_blank():
    assert is_blank({"f": [NIE, NIE], "g": [Raised("NotImplementedError", "todo", "tb")]})


@given(st.dictionaries(st.sampled_from("fghij"), st.lists(st.just(NIE), min_size=1, max_size=4), min_size=1),
       st.data())
@scaled(60, deadline=None)
def test_one_case_that_gives_anything_else_is_not_blank(outputs, data):
    function = data.draw(st.sampled_from(sorted(outputs)))
    cases = list(outputs[function])
    cases[data.draw(st.integers(0, len(cases) - 1))] = data.draw(OTHER)
    assert not is_blank({**outputs, function: cases})


def test_nothing_to_judge_is_not_blank():
    assert not is_blank({})
    assert not is_blank({"f": [NIE], "g": []})


def _nb(name: str, status: Status, score: float = 0.0) -> NotebookResult:
    return NotebookResult(name, status, score, 10.0, BLANK_MESSAGE if status is Status.BLANK else "",
                          (FunctionResult("f", score, 10.0),))


def test_blank_is_told_apart_in_the_gradebook_the_class_report_and_the_terminal():
    blank = StudentResult("ben", (_nb("01_a", Status.BLANK), _nb("02_b", Status.GRADED, 10.0)), "s", "none", "h", "v")
    failed = StudentResult("cat", (_nb("01_a", Status.GRADED), _nb("02_b", Status.GRADED, 10.0)), "s", "none", "h", "v")
    rows = {r["student"]: r for r in csv.DictReader(io.StringIO(gradebook_csv([blank, failed])))}
    assert (rows["ben"]["01_a"], rows["ben"]["status"], rows["cat"]["01_a"], rows["cat"]["status"]) == (
        "0.00", "blank", "0.00", "graded")
    terminal = summary_table([blank, failed]).splitlines()
    assert terminal[2].split()[-1] == "blank" and terminal[3].split()[-1] == "graded"
    summary = summarize([blank, failed])
    assert summary.blank == [("ben", "01_a")] and summary.not_graded == []
    # the pass rate of 01_a's f is cat's alone: ben did not try
    assert [(n, f, share) for n, f, share, *_ in summary.pass_rates if n == "01_a"] == [("01_a", "f", 0.0)]
    text = class_report_markdown(summary)
    assert "## Blank" in text and "| ben | 01_a |" in text
    assert "01_a: 0.00 / 10.00 (blank)" in feedback_markdown(blank)
    assert BLANK_MESSAGE in feedback_markdown(blank)


# --- graded for real: the released notebook, and attempts made from it --------------------------------------

def _edited(make_student, layout, student: str, edit) -> StudentResult:
    """``student`` handing in the released 02_quaternions with ``edit(cell source) -> source`` applied to
    the cell that defines quat_conj."""
    folder = make_student(student, "ben_untouched", ["02_quaternions"])
    path = folder / "02_quaternions.ipynb"
    nb = json.loads(path.read_text())
    (cell,) = [c for c in nb["cells"] if "quat_conj" in c.get("metadata", {}).get("kinegrade", {}).get("functions", [])]
    cell["source"] = edit("".join(cell["source"]))
    path.write_text(json.dumps(nb))
    return folder


@pytest.mark.slow
@pytest.mark.parametrize(("edit", "status"), [
    (lambda src: src, Status.BLANK),
    # the same skeleton with NotImplementedError raised in other words: still nothing answered
    (lambda src: src.replace("raise NotImplementedError()", "raise NotImplementedError('later')"), Status.BLANK),
    # quat_conj deleted: the grader has nothing to call, which is not the skeleton
    (lambda src: src.split("def quat_norm")[0].replace("def quat_conj(q):", "def quat_conj_renamed(q):")
     + "def quat_norm" + src.split("def quat_norm")[1], Status.GRADED),
    # quat_conj answered, every other function left as released
    (lambda src: src.replace('"""Conjugate [w, -x, -y, -z] (4,)."""\n    raise NotImplementedError()',
                             '"""Conjugate."""\n    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)'),
     Status.GRADED),
    # NotImplementedError on purpose for some inputs only
    (lambda src: src.replace('"""Conjugate [w, -x, -y, -z] (4,)."""\n    raise NotImplementedError()',
                             '"""Conjugate."""\n    if q[0] < 0:\n        raise NotImplementedError("negative w")\n'
                             '    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)'), Status.GRADED),
], ids=["as released", "reworded", "one deleted", "one answered", "on purpose"])
def test_graded_status_of_the_released_notebook_and_of_attempts(make_student, layout, course, sandbox, edit, status):
    folder = _edited(make_student, layout, "zoe", edit)
    ctx = GradingContext(course, GradingOptions(layout, sandbox, only=("02_quaternions",)))
    (nb,) = grade_student(ctx, "zoe", folder).notebooks
    assert nb.status is status
    if status is Status.BLANK:
        assert nb.score == 0 and nb.message == BLANK_MESSAGE
    else:
        assert nb.message == ""
