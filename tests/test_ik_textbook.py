"""Fairness of notebook 05's IK cases to code that follows the notebook's text: the textbook solvers of
``tests/ik_textbook.py`` (scipy's rotations, the contracts' stated iteration budgets, nothing of the master's),
and pin_foot built on either, pass every fixed case and the random cases of many student ids. A case that
fails them grades a rule the text does not state, whatever the master does.
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import ik_textbook
import numpy as np
import pytest

from grader.course.cases import case_seed, generate_cases
from grader.course.protocol import CaseContext
from grader.grade import DEFAULT_SEED
from grader.judge.compare import judge
from grader.kinematics.robots import RobotLibrary
from grader.model.cases import Case

NOTEBOOK = "05_inverse_kinematics"
#: Student ids whose random rows are judged (each function's fixed rows are the same for every id).
STUDENTS = tuple(f"student{i:02d}" for i in range(12))
SOLVERS: dict[str, Callable[..., Any]] = {"ccd_ik": ik_textbook.ccd, "jacobian_ik": ik_textbook.damped_least_squares,
                                          "pin_foot": ik_textbook.pin_foot}
#: (graded function, the panel's answer): each solver, and pin_foot built on either of them.
PANEL = {"ccd_ik": SOLVERS["ccd_ik"], "jacobian_ik": SOLVERS["jacobian_ik"], "pin_foot/ccd": SOLVERS["pin_foot"],
         "pin_foot/damped_least_squares": functools.partial(ik_textbook.pin_foot, solver=ik_textbook.damped_least_squares)}


def _failures(notebook, ctx: CaseContext, function: str, cases: list[Case],
              solver: Callable[..., Any] | None = None) -> list[str]:
    """What ``solver`` (the panel's for ``function`` by default) fails of ``cases``, as the grade judges it."""
    solver = solver or SOLVERS[function]
    rubric = next(f for f in notebook.rubric.functions if f.name == function)
    expected = notebook.module.oracles[rubric.oracle].expected
    failed = []
    for case in cases:
        verdict = judge(case, expected(case, ctx), solver(*case.args, **case.kwargs), rubric,
                        notebook.module.comparators)
        if not verdict.passed:
            failed.append(f"{case.label}: {verdict.message}")
    return failed


@pytest.mark.slow
@pytest.mark.parametrize("answer", sorted(PANEL))
def test_textbook_solvers_pass_every_case_for_every_student(course, answer):
    function = answer.split("/")[0]
    notebook = course.notebook(NOTEBOOK)
    ctx = CaseContext(RobotLibrary())
    rubric = next(f for f in notebook.rubric.functions if f.name == function)
    generator = notebook.module.cases[function]
    fixed = [c for c in generate_cases(generator, 0, np.random.default_rng(0), ctx) if "random" not in c.tags]
    random_rows = [c for student in STUDENTS
                   for c in generate_cases(generator, rubric.hidden,
                                           np.random.default_rng(case_seed(DEFAULT_SEED, student, NOTEBOOK)), ctx)
                   if "random" in c.tags]
    assert len(random_rows) >= len(STUDENTS) * rubric.hidden // 2, "the random rows were not drawn"
    assert _failures(notebook, ctx, function, fixed + random_rows, PANEL[answer]) == []


def test_the_textbook_fk_is_pinocchios():
    """The panel's own FK is right (so a failure above is the case's, not the panel's): Pinocchio agrees."""
    from test_inverse_kinematics import _pinocchio_positions

    from grader.course.character_animation import random_skeleton
    from grader.course.inverse_kinematics import random_pose

    rng = np.random.default_rng(7)
    for _ in range(5):
        skeleton = random_skeleton(rng, 9, end_sites=2)
        pose = random_pose(rng, skeleton)
        np.testing.assert_allclose(ik_textbook.fk(skeleton["parents"], *pose)[0], _pinocchio_positions(skeleton, pose),
                                   atol=1e-12)


def test_a_solver_that_ignores_the_stated_damping_rule_fails_an_unreachable_case(course):
    """The panel can fail: fixed damping alone (no raise when a step overshoots) does not settle on the arm's
    out-of-reach target within the budget, a public case, so `check` shows it too."""
    notebook = course.notebook(NOTEBOOK)
    ctx = CaseContext(RobotLibrary())
    case = next(c for c in generate_cases(notebook.module.cases["jacobian_ik"], 0, np.random.default_rng(0), ctx)
                if c.public and "unreachable" in c.tags)
    fixed_damping = functools.partial(ik_textbook.damped_least_squares, adapt=False)
    assert _failures(notebook, ctx, "jacobian_ik", [case], fixed_damping)
    assert _failures(notebook, ctx, "jacobian_ik", [case]) == []

