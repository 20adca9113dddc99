"""A function earns the points of its invalid-input cases (where it must raise ValueError) only when it
also passes a case with a valid input: raising ValueError for everything computes nothing."""
from __future__ import annotations

import numpy as np
import pytest

from grader.course.registry import load_course
from grader.engine.sandbox import Sandbox
from grader.grade import GradingContext, GradingOptions, grade_in_process

#: Graded functions with invalid-input cases (a zero quaternion, a zero axis), by notebook.
WITH_INVALID = [("02_quaternions", "quat_normalize"), ("02_quaternions", "quat_inv"),
                ("02_quaternions", "quat_from_axis_angle"), ("01_rotations", "axis_angle_to_matrix")]


@pytest.fixture(scope="module")
def ctx(layout):
    return GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="invalid-inputs"))


def always_value_error(*args, **kwargs):
    raise ValueError("no")


@pytest.mark.parametrize("notebook,function", WITH_INVALID)
def test_raising_value_error_for_everything_earns_nothing(ctx, notebook, function):
    (result,) = grade_in_process(ctx, "eve", {function: always_value_error}, notebook, only=(function,))
    invalid = [c for c in result.cases if "invalid" in c.tags]
    assert invalid, "the course lost its invalid-input cases: this test would prove nothing"
    assert result.score == 0.0
    assert all(not c.passed and "counts only once the function also passes a case with a valid input" in c.message
               for c in invalid)


@pytest.mark.parametrize("notebook,function", WITH_INVALID)
def test_the_invalid_cases_count_once_a_valid_case_passes(ctx, refs, notebook, function):
    """The master passes everything; a function right on one valid input and raising everywhere else
    earns that case and the invalid-input cases."""
    (master,) = grade_in_process(ctx, "eve", {function: refs[function]}, notebook, only=(function,))
    assert master.score == master.max_score
    cases = ctx.cases("eve", ctx.rubrics[notebook])[function]
    first = cases[0]  # a public case with a valid input

    def right_once(*args, **kwargs):
        if all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(args, first.args)):
            return refs[function](*args, **kwargs)
        raise ValueError("no")

    (partial,) = grade_in_process(ctx, "eve", {function: right_once}, notebook, only=(function,))
    passed = [c for c in partial.cases if c.passed]
    invalid = [c for c in partial.cases if "invalid" in c.tags]
    assert partial.cases[0].passed and all(c.passed for c in invalid)
    assert partial.score == round(master.max_score * len(passed) / len(cases), 4)
    assert len(passed) == 1 + len(invalid)
