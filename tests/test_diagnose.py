"""The misconception detector: one notebook per classic mistake, each mistake named with its hint."""
from __future__ import annotations

import re
from pathlib import Path

import nbformat
import numpy as np
import pytest
from helpers import rendered_text
from real_bugs import BUGGY

from grader.batch import Submission, grade_batch
from grader.course.forward_kinematics import fk_chain_variant, fk_tree_variant
from grader.course.misconceptions import HINTS
from grader.course.robot_sets import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS
from grader.grade import GradingContext, GradingOptions
from grader.judge.diagnose import helper_failures
from grader.judge.score import score_function
from grader.kinematics.robots import pin_fk
from grader.kinematics.tree import random_configuration
from grader.model.cases import Case
from grader.model.results import CaseResult, FunctionResult
from grader.notebooks import normalized_text
from grader.reports.store import read_result
from grader.rubric import FunctionRubric


def wrap(function: str, body: str) -> str:
    """A last cell that keeps the student's right function and returns it with one mistake."""
    return f"_right_{function} = {function}\n\n" + body.replace("RIGHT", f"_right_{function}")


# (mistake, notebook, function, edit): an edit is a final cell, or (old, new) text in the notebook
MISTAKES = [
    ("transposed", "02_quaternions", "quat_to_matrix", wrap("quat_to_matrix", "def quat_to_matrix(q):\n    return RIGHT(q).T")),
    ("order_reversed", "02_quaternions", "quat_mul", ("np.cross(v1, v2)", "np.cross(v2, v1)")),
    ("intrinsic_extrinsic", "01_rotations", "euler_to_matrix",
     wrap("euler_to_matrix", "def euler_to_matrix(angles, order):\n    return RIGHT(angles, order.swapcase())")),
    ("degrees", "01_rotations", "rot_z", wrap("rot_z", "def rot_z(angle):\n    return RIGHT(np.radians(angle))")),
    ("xyzw", "02_quaternions", "matrix_to_quat",
     wrap("matrix_to_quat", "def matrix_to_quat(R):\n    w, x, y, z = RIGHT(R)\n    return np.array([x, y, z, w])")),
    ("conjugate", "02_quaternions", "quat_from_axis_angle",
     wrap("quat_from_axis_angle", "def quat_from_axis_angle(axis, angle):\n    return quat_conj(RIGHT(axis, angle))")),
    ("half_angle", "02_quaternions", "quat_from_axis_angle",
     ("[[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis / n]", "[[np.cos(angle)], np.sin(angle) * axis / n]")),
    ("negative_angle", "01_rotations", "rot_y",
     ("return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])",
      "return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])")),
    ("axis_not_normalized", "01_rotations", "axis_angle_to_matrix",
     "def axis_angle_to_matrix(axis, angle):\n    K = skew(axis)\n"
     "    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K"),
    ("not_normalized", "01_rotations", "sixd_to_matrix",
     "def sixd_to_matrix(x):\n    x = np.asarray(x, dtype=float)\n    b1 = x[:3]\n"
     "    b2 = x[3:] - (b1 @ x[3:]) / (b1 @ b1) * b1\n"
     "    return np.column_stack([b1, b2, np.cross(b1, b2)])"),
    ("long_arc", "02_quaternions", "quat_slerp", ("    if q0 @ q1 < 0.0:\n        q1 = -q1\n", "")),
    ("axis_angle_range", "01_rotations", "matrix_to_axis_angle",
     wrap("matrix_to_axis_angle",
          "def matrix_to_axis_angle(R):\n    axis, angle = RIGHT(R)\n    return -axis, 2 * np.pi - angle")),
    ("axis_flipped", "02_quaternions", "quat_to_axis_angle",
     wrap("quat_to_axis_angle", "def quat_to_axis_angle(q):\n    axis, angle = RIGHT(q)\n    return -axis, angle")),
    ("gimbal_lock", "01_rotations", "matrix_to_euler",
     ("    if abs(np.cos(b)) < 1e-7:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n", "")),
    ("fk_order", "03_forward_kinematics", "fk_chain", ("        Q = Q @ rotations[i]\n", "        Q = rotations[i] @ Q\n")),
    ("fk_child_rotation", "03_forward_kinematics", "fk_chain",
     "def fk_chain(offsets, rotations):\n    offsets, rotations = np.asarray(offsets, float), np.asarray(rotations, float)\n"
     "    n = len(offsets)\n    Q = [np.eye(3)]\n    for R in rotations:\n        Q.append(Q[-1] @ R)\n"
     "    positions = np.zeros((n + 1, 3))\n    for i in range(n):\n"
     "        child = Q[i + 2] if i + 1 < n else Q[i + 1]  # the next joint's orientation\n"
     "        positions[i + 1] = positions[i] + child @ offsets[i]\n    return positions, np.array(Q[1:])"),
    ("fk_placement_rotation", "03_forward_kinematics", "forward_kinematics",
     ("R_local, t_local = Rp @ Rq, Rp @ tq + tp", "R_local, t_local = Rq, tq + tp")),
    ("fk_world_axis", "03_forward_kinematics", "forward_kinematics",
     ("        rotations[k] = R_parent @ R_local\n        translations[k] = R_parent @ t_local + t_parent",
      "        rotations[k] = Rq @ R_parent @ Rp\n        translations[k] = Rq @ (R_parent @ tp + t_parent) + tq")),
    ("fk_freeflyer_order", "03_forward_kinematics", "forward_kinematics",
     ("tq, Rq = v[:3], quaternion_matrix(v[3:])", "tq, Rq = v[:3], quaternion_matrix([v[6], v[3], v[4], v[5]])")),
    # the mistakes seen in real third-party code (tests/real_bugs.py), each also through a kernel here
    ("gimbal_exact_test", "01_rotations", "matrix_to_euler",
     ("    if abs(np.cos(b)) < 1e-7:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n"
      "    return np.array([np.arctan2(-e * R[j, k]",
      "    if abs(R[i, k]) == 1.0:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n"
      "    return np.array([np.arctan2(-e * R[j, k]")),
    ("pi_axis_sign", "01_rotations", "matrix_to_axis_angle",
     wrap("matrix_to_axis_angle",
          "def matrix_to_axis_angle(R):\n    axis, angle = RIGHT(R)\n    if angle > np.pi - 1e-6:  # signs from R - R^T\n"
          "        R = np.asarray(R, dtype=float)\n"
          "        s = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])\n"
          "        axis = np.abs(axis) * np.where(s < 0, -1.0, 1.0)\n    return axis, angle")),
    ("inverse_norm", "02_quaternions", "quat_inv",
     wrap("quat_inv", "def quat_inv(q):\n    RIGHT(q)  # raises for zero\n"
                      "    return quat_conj(q) / np.linalg.norm(np.asarray(q, dtype=float))")),
    ("normalize_sign_flip", "02_quaternions", "quat_normalize",
     wrap("quat_normalize", "def quat_normalize(q):\n    u = RIGHT(q)\n    return -u if u[0] < 0 else u")),
    ("input_not_normalized", "02_quaternions", "quat_rotate",
     wrap("quat_rotate", "def quat_rotate(q, v):\n    p = np.concatenate([[0.0], np.asarray(v, dtype=float)])\n"
                         "    return quat_mul(quat_mul(q, p), quat_conj(q))[1:]")),
    # the six classic BVH mistakes (notebook 04)
    ("bvh_channel_order", "04_character_animation", "channel_rotation",
     ("for name, value in zip(channels, values):", "for name, value in sorted(zip(channels, values)):")),
    ("bvh_degrees", "04_character_animation", "channel_rotation",
     ("R = R @ axis_rotation(name[0], np.radians(value))", "R = R @ axis_rotation(name[0], value)")),
    ("bvh_extrinsic", "04_character_animation", "channel_rotation",
     ("R = R @ axis_rotation(name[0], np.radians(value))", "R = axis_rotation(name[0], np.radians(value)) @ R")),
    ("bvh_own_rotation", "04_character_animation", "fk_frame",
     ("positions[j] = positions[parent] + orientations[parent] @ t", "positions[j] = positions[parent] + orientations[j] @ t")),
    ("bvh_compose_order", "04_character_animation", "fk_frame",
     ("orientations[j] = orientations[parent] @ R", "orientations[j] = R @ orientations[parent]")),
    ("bvh_xyzw", "04_character_animation", "fk_clip",
     wrap("fk_clip", "def fk_clip(skeleton, motion):\n    positions, q = RIGHT(skeleton, motion)\n"
                     "    return positions, q[..., [1, 2, 3, 0]]")),
]


#: Names that may appear beside a mistake's own: code without a gimbal-lock branch misses the noisy locks too.
ALSO = {"gimbal_lock": {"gimbal_exact_test"}}


def test_every_misconception_has_a_notebook(course):
    """A notebook graded through the kernel for every named mistake (real code in real_bugs, judged in
    test_fairness, names only mistakes that have one); each course module has the hints it names."""
    named = {name for n in course.notebooks for name in n.module.hints}
    assert {m[0] for m in MISTAKES} == named == set(HINTS)
    assert {v.diagnosis for v in BUGGY if v.diagnosis} <= named
    for mistake, notebook, _, _ in MISTAKES:
        assert course.module(notebook).hints[mistake] == HINTS[mistake]


def test_the_grading_guide_counts_the_misconceptions_of_the_course(course, layout):
    (count,) = re.findall(r"\.\.\. (\d+) in all\)", (layout.root / "docs" / "grading.md").read_text())
    assert int(count) == len({name for n in course.notebooks for name in n.module.hints})


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory, layout, sandbox, course):
    root = tmp_path_factory.mktemp("mistakes")
    submissions = []
    for mistake, notebook, _function, edit in MISTAKES:
        folder = root / "submissions" / mistake
        folder.mkdir(parents=True)
        nb = nbformat.read(layout.examples / "ada_complete" / f"{notebook}.ipynb", 4)
        if isinstance(edit, tuple):
            hits = [c for c in nb.cells if c.cell_type == "code" and edit[0] in c.source]
            assert len(hits) == 1, mistake
            hits[0].source = hits[0].source.replace(*edit)
        else:
            nb.cells.append(nbformat.v4.new_code_cell(edit))
        (folder / f"{notebook}.ipynb").write_text(normalized_text(nb))
        submissions.append(Submission(mistake, folder, only=(notebook,)))
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="diagnose-tests"))
    grade_batch(ctx, submissions, root / "grades", jobs=2)
    return root / "grades"


@pytest.mark.slow
@pytest.mark.parametrize("mistake,notebook,function,edit", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_the_mistake_is_named_with_its_hint(diagnosed, mistake, notebook, function, edit):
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
