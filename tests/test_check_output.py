"""What `kinegrade check` prints, as a student needs it: a line per passing function, one for the functions not
written yet, a block per failing function (input, expected, received, error, hint once, the student's own line)
with its failed self-checks once, at the student's line; values cut only between entries, with an ellipsis."""
from __future__ import annotations

import numpy as np
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st

from grader.model.results import CaseResult, FunctionResult, NotebookResult
from grader.model.status import Status
from grader.notebooks import called_functions, defined_functions, failing_line, student_frame
from grader.reports.check import WIDTH, check_lines, fit

PENDING = "not implemented yet: replace `raise NotImplementedError()` with your code"
HINT = "The rotation goes the wrong way: the sign of sin(theta) is flipped."

#: What IPython prints for a self-check whose assert fails inside the notebook's own check helper (cell 1).
HELPER_TRACEBACK = """Traceback (most recent call last):

  Cell In[6], line 1
    check("rot_y(0.3)", rot_y(0.3), expected)

  Cell In[1], line 15 in check
    raise AssertionError(f"{what}\\n  expected: {expected}")

AssertionError: rot_y(0.3)
  expected: [[1. 0. 0.]]
  received: [[0. 0. 1.]]
"""
#: A student's function that raised inside numpy, called by a self-check.
LIBRARY_TRACEBACK = """Traceback (most recent call last):
  Cell In[7], line 2
    check("skew", skew([1, 2]), expected)
  Cell In[3], line 4, in skew
    return np.cross(np.eye(3), v)
  File "/venv/lib/python3.11/site-packages/numpy/_core/numeric.py", line 1630, in cross
    raise ValueError(msg)
ValueError: incompatible dimensions for cross product
"""


def test_the_students_line_is_not_inside_a_provided_helper():
    assert failing_line(HELPER_TRACEBACK) == 'raise AssertionError(f"{what}\\n  expected: {expected}")'
    assert student_frame(HELPER_TRACEBACK, {"check"}) == ('check("rot_y(0.3)", rot_y(0.3), expected)', "")


def test_the_students_line_is_not_inside_a_library():
    assert student_frame(LIBRARY_TRACEBACK, {"check"}) == ("return np.cross(np.eye(3), v)", "skew")


def test_what_a_cell_defines_and_calls():
    source = "def check(a, b):\n    pass\n\nx = rot_x(0.3) @ rot_y(1)\nprint(np.rot_x)\nrot_y(2)"
    assert defined_functions(source) == ["check"] and defined_functions("def (") == []
    assert called_functions(source, {"rot_x", "rot_y", "rot_z"}) == ["rot_x", "rot_y"]


def _case(label: str, expected: str, received: str, **kw) -> CaseResult:
    return CaseResult(label, True, False, "the rotation is off by 34.38° (geodesic angle)", inputs="0.3",
                      expected=expected, received=received, error=0.6, unit="rad", **kw)


def _notebook(*functions: FunctionResult, cell_errors: tuple[dict, ...] = ()) -> NotebookResult:
    return NotebookResult("01_rotations", Status.GRADED, 3.0, 12.0, functions=functions, cell_errors=cell_errors)


def _self_check(cell: int, line: str, functions: list[str], ename: str = "AssertionError", evalue: str = "") -> dict:
    return {"cell": cell, "where": f"code cell {cell}", "line": line, "functions": functions, "ename": ename,
            "evalue": evalue, "traceback": ""}


def test_a_failing_function_is_one_block_with_its_hint_once_and_its_self_check_once():
    tb = "Traceback (most recent call last):\n  Cell In[3], line 3, in rot_y\n    return np.array(R) @ s\nValueError: no"
    failing = FunctionResult("rot_y", 0.0, 3.0, (
        _case("angle 1.5708 (public)", "[[ 0. 0. 1.]]", "[[ 0. 0. -1.]]", hint=HINT, traceback=tb),
        _case("angle 0.3 (public)", "[[ 0.955 0. 0.295]]", "[[ 0.955 0. -0.295]]", hint=HINT)))
    passing = FunctionResult("rot_x", 3.0, 3.0, (CaseResult("a", True, True),))
    errors = (_self_check(3, "assert np.allclose(rot_y(np.pi / 2) @ [0, 0, 1], [1, 0, 0])", ["rot_y"]),
              _self_check(12, "assert np.allclose(matrix_to_euler(R, 'ZYX'), angles)", ["matrix_to_euler", "rot_y"]))
    lines, cut = check_lines("01_rotations.ipynb", _notebook(passing, failing, cell_errors=errors))
    assert not cut
    assert lines[1] == "  ok   rot_x                    1/1 public cases"
    assert lines[2] == "  FAIL rot_y                    0/2 public cases"
    text = "\n".join(lines)
    for label in ("input:", "expected:", "received:", "hint:", "your line:"):
        assert f"         {label}" in text
    assert text.count(HINT) == 1  # the same mistake is explained once
    assert "your line: `return np.array(R) @ s`" in text
    # both self-checks under rot_y: matrix_to_euler is not among this notebook's results, rot_y fails
    assert [line for line in lines if "self-check" in line] == [
        "       self-check in code cell 3 failed at `assert np.allclose(rot_y(np.pi / 2) @ [0, 0, 1], [1, 0, 0])`",
        "       self-check in code cell 12 failed at `assert np.allclose(matrix_to_euler(R, 'ZYX'), angles)`"]
    assert lines.index(lines[-1]) > lines.index("  FAIL rot_y                    0/2 public cases")


def test_a_self_check_goes_to_the_function_that_fails_not_the_one_it_calls_first():
    right = FunctionResult("matrix_to_euler", 14.0, 14.0, (CaseResult("a", True, True),))
    wrong = FunctionResult("euler_to_matrix", 0.0, 10.0, (_case("ZYX (public)", "[1.]", "[2.]"),))
    err = _self_check(12, "assert np.allclose(matrix_to_euler(R, 'ZYX'), angles)", ["matrix_to_euler", "euler_to_matrix"])
    lines, _ = check_lines("01.ipynb", _notebook(right, wrong, cell_errors=(err,)))
    at = [k for k, line in enumerate(lines) if "self-check" in line]
    assert len(at) == 1 and lines[at[0] - 1].strip().startswith("received:")  # inside euler_to_matrix's block
    assert lines[1] == "  ok   matrix_to_euler          1/1 public cases"


def test_a_passing_function_whose_self_check_fails_shows_the_check_in_full():
    passing = FunctionResult("skew", 4.0, 4.0, (CaseResult("a", True, True),))
    err = _self_check(14, "check('skew', skew(v), w)", ["skew"], evalue="skew\n  expected: [1. 2.]\n  received: [2. 1.]")
    lines, _ = check_lines("01.ipynb", _notebook(passing, cell_errors=(err,)))
    assert lines[1:] == ["  ok   skew                     1/1 public cases",
                         "       self-check in code cell 14 failed at `check('skew', skew(v), w)`",
                         "         said:     skew", "                   expected: [1. 2.]",
                         "                   received: [2. 1.]"]  # each line after the kit's indent: none starts one
    many = _self_check(14, "check()", ["skew"], evalue="\n".join(f"line {k}" for k in range(40)))
    lines, cut = check_lines("01.ipynb", _notebook(passing, cell_errors=(many,)))
    assert cut and len(lines) == 2 + 1 + 5 + 1 and lines[-1].strip() == "…"  # bounded


def test_an_untouched_notebook_is_a_few_lines():
    functions = tuple(FunctionResult(f"function_{k}", 0.0, 5.0, (CaseResult("a", True, False, PENDING),) * 2)
                      for k in range(20))
    pending = tuple(_self_check(k, f"check(function_{k}(1), 2)", [f"function_{k}"], "NotImplementedError")
                    for k in range(20))
    exercise = _self_check(40, "", [], "NotImplementedError")
    lines, _ = check_lines("01.ipynb", _notebook(*functions, cell_errors=(*pending, exercise)))
    assert len(lines) <= 6, lines
    assert lines[1] == "  1 cell still raises `NotImplementedError()` (an exercise to complete): code cell 40"
    assert lines[2].startswith("  not implemented yet: function_0, function_1,")
    assert all(f"function_{k}" in "\n".join(lines) for k in range(20))


def test_a_long_value_is_cut_where_expected_and_received_differ():
    expected = np.array2string(np.arange(60.0).reshape(20, 3))
    received_values = np.arange(60.0).reshape(20, 3)
    received_values[8, 1] = -1.0
    received = np.array2string(received_values)
    shown, cut = fit(received, expected)
    assert cut and shown.startswith("… ") and shown.endswith(" …") and len(shown) <= WIDTH
    assert "-1." in shown and "[24." in shown  # the entry that differs is in the window, with what comes before
    received_values[8, 1], received_values[18, 1] = 25.0, -1.0  # near the end: the window fills up from before
    shown, _ = fit(np.array2string(received_values), expected)
    assert shown.startswith("… ") and shown.endswith("59.]]") and len(shown) > WIDTH - 12
    fn = FunctionResult("f", 0.0, 3.0, (_case("long (public)", expected, received),))
    lines, cut = check_lines("01.ipynb", _notebook(fn))
    assert cut and any("-1." in line and line.strip().startswith("received:") for line in lines)


numbers = st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=80)


@scaled(200)
@given(numbers, numbers)
def test_a_value_is_never_cut_inside_an_entry(values, others):
    value, other = np.array2string(np.array(values), precision=5), np.array2string(np.array(others), precision=5)
    shown, cut = fit(value, other)
    entries = " ".join(value.split()).split(" ")
    kept = [e for e in shown.split(" ") if e != "…"]
    assert kept, shown
    start = next(k for k in range(len(entries)) if entries[k:k + len(kept)] == kept)  # a run of whole entries
    assert cut == (len(" ".join(entries)) > WIDTH)
    assert shown.startswith("…") == (start > 0) and shown.endswith("…") == (start + len(kept) < len(entries))
    assert not cut or len(shown) <= WIDTH or len(kept) == 1
