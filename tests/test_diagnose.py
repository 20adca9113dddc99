"""The misconception detector: one notebook per classic mistake, each mistake named with its hint."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import rendered_text
from mistakes import MISTAKES
from real_bugs import BUGGY

from grader.course.forward_kinematics import fk_chain_variant, fk_tree_variant
from grader.course.misconceptions import HINTS
from grader.course.robot_sets import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS
from grader.judge.diagnose import helper_failures
from grader.judge.score import score_function
from grader.kinematics.robots import pin_fk
from grader.kinematics.tree import random_configuration
from grader.model.cases import Case
from grader.model.results import CaseResult, FunctionResult
from grader.reports.store import read_result
from grader.rubric import FunctionRubric

#: Names that may appear beside a mistake's own: code without a gimbal-lock branch misses the noisy locks too.
ALSO = {"gimbal_lock": {"gimbal_exact_test"}}


def test_every_misconception_has_a_notebook(course):
    """A graded notebook for every named mistake (real code in real_bugs, judged in
    test_fairness, names only mistakes that have one); each course module has the hints it names."""
    named = {name for n in course.notebooks for name in n.module.hints}
    assert {m[0] for m in MISTAKES} == named == set(HINTS)
    assert {v.diagnosis for v in BUGGY if v.diagnosis} <= named
    for mistake, notebook, _, _ in MISTAKES:
        assert course.module(notebook).hints[mistake] == HINTS[mistake]


def test_the_grading_guide_counts_the_misconceptions_of_the_course(course, layout):
    (count,) = re.findall(r"\.\.\. (\d+) in all\)", (layout.root / "docs" / "grading.md").read_text())
    assert int(count) == len({name for n in course.notebooks for name in n.module.hints})


@pytest.mark.xdist_group("mistakes")  # the readers of the graded mistakes in one process (test_fairness's too)
@pytest.mark.slow  # grades every mistake notebook (in process: the judging is the subject; test_fairness
# checks in-process judging against kernels)
@pytest.mark.parametrize("mistake,notebook,function,edit", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_the_mistake_is_named_with_its_hint(graded_mistakes_in_process, mistake, notebook, function, edit):
    diagnosed = graded_mistakes_in_process
    result = read_result(diagnosed / mistake / "result.json")
    fn = next(f for nb in result.notebooks for f in nb.functions if f.name == function)
    failed = [c for c in fn.cases if not c.passed]
    assert failed, "the mistake should fail some cases"
    assert any(c.diagnosis == mistake for c in failed), {c.diagnosis for c in failed}
    # never a wrong name: the cases it names are named for this mistake
    assert {c.diagnosis for c in failed} - {"", mistake} - ALSO.get(mistake, set()) == set()
    assert " ".join(HINTS[mistake].split()) in rendered_text(diagnosed / mistake / "feedback.md")


@pytest.mark.parametrize("robot", STUDENT_ROBOTS + ORACLE_ROBOTS[:4] + SYNTHETIC_ROBOTS)
def test_fk_variant_without_a_bug_is_pinocchio(robots, robot):
    tree = robots.tree(robot)
    q = random_configuration(tree, np.random.default_rng(3))
    for got, want in zip(fk_tree_variant(tree, q), pin_fk(robots.model(robot), q)):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_fk_chain_variant_without_a_bug_is_the_reference(refs, rng):
    offsets, rotations = rng.normal(size=(4, 3)), np.array([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(4)])
    for got, want in zip(fk_chain_variant(offsets, rotations), refs["fk_chain"](offsets, rotations)):
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_a_diagnosis_gives_points_only_when_the_rubric_says_so():
    cases = [Case("c", ())] * 4
    expected, received = [np.eye(3)] * 4, [np.eye(3)] * 2 + [np.diag([1.0, -1.0, -1.0])] * 2
    always = lambda *args: ("transposed", "hint")  # noqa: E731
    plain = score_function(FunctionRubric("f", 8, "rotation"), cases, expected, received, diagnose=always)
    assert plain.score == 4 and [c.diagnosis for c in plain.cases] == ["", "", "transposed", "transposed"]
    shared = score_function(FunctionRubric("f", 8, "rotation", diagnosed_share=0.5), cases, expected, received,
                            diagnose=always)
    assert shared.score == 6


@pytest.mark.parametrize("function,axis,other", [("rot_x", "x", "R_y"), ("rot_y", "y", "R_z"), ("rot_z", "z", "R_y")])
def test_the_hint_names_the_function_that_was_tested(function, axis, other):
    from grader.course.registry import load_course_module
    from grader.judge.diagnose import diagnose

    module = load_course_module("grader.course.rotations", Path("rubrics/01_rotations.toml"))
    c, s = np.cos(0.7), np.sin(0.7)
    right = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
             "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    right = np.array(right)
    name, hint = diagnose(module, FunctionRubric(function, 3, "rotation"), Case("angle 0.7", (0.7,)), right, right.T)
    assert name in ("negative_angle", "transposed")
    assert other not in hint  # the transposed rot_z used to get a hint about R_y
    if name == "negative_angle":
        assert f"R_{axis} = " in hint


def test_a_failure_that_may_follow_from_a_failed_helper_says_so():
    def result(name, passed):
        return FunctionResult(name, 0.0 if not all(passed) else 1.0, 1.0,
                              tuple(CaseResult(f"c{i}", False, p) for i, p in enumerate(passed)))
    sources = ["def rot_y(a):\n    return a\n",
               "def _step(a):\n    return rot_y(a)\n\ndef euler_to_matrix(a, order):\n    return _step(a)\n",
               "def fk(x):\n    return euler_to_matrix(x, 'ZYX')\n", "def broken(:\n"]
    functions = [result("rot_y", [False, True, False]), result("euler_to_matrix", [False]), result("fk", [False])]
    assert helper_failures(sources, functions) == [
        "euler_to_matrix calls your rot_y, which fails 2 of 3 cases: fix rot_y first, and euler_to_matrix may pass with it",
        "fk calls your euler_to_matrix, which fails 1 of 1 cases: fix euler_to_matrix first, and fk may pass with it"]
    # a helper that passes, or one the failing function never calls, explains nothing
    assert helper_failures(sources, [result("rot_y", [True]), result("euler_to_matrix", [False])]) == []
    assert helper_failures(sources[:1] + sources[2:], functions[:1] + functions[2:]) == []
