"""Comparison knows rotations: every valid answer passes, every wrong one fails with a reason."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grader.judge.compare import judge
from grader.kinematics.tree import Joint, KinematicTree
from grader.model.cases import Case
from grader.model.values import Missing, Opaque, Raised
from grader.rubric import FunctionRubric


def rubric(compare: str, **kw) -> FunctionRubric:
    return FunctionRubric("f", 10, compare, **kw)


def case(*args) -> Case:
    return Case("c", args)


R = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()


def test_rotation_within_and_beyond_tolerance():
    tiny = R @ Rotation.from_rotvec([1e-8, 0, 0]).as_matrix()
    assert judge(case(), R, tiny, rubric("rotation")).passed
    off = R @ Rotation.from_rotvec([0.01, 0, 0]).as_matrix()
    verdict = judge(case(), R, off, rubric("rotation"))
    assert not verdict.passed and "0.573" in verdict.message and verdict.unit == "rad"


@pytest.mark.parametrize("received,pattern", [
    (np.eye(4), r"shape \(3, 3\), got shape \(4, 4\)"),
    (np.full((3, 3), np.nan), "NaN or Inf"),
    (2 * np.eye(3), "not orthonormal"),
    (np.diag([1.0, 1.0, -1.0]), "reflection"),
    (Opaque("str"), "got str"),
    (None, "None"),
    (Raised("TypeError", "rot_x() takes 0 positional arguments"), "raised TypeError"),
    (Raised("NotImplementedError", ""), "not implemented yet"),
    (Missing("the notebook does not define a function named f"), "does not define"),
])
def test_wrong_outputs_say_what_was_expected(received, pattern):
    verdict = judge(case(), R, received, rubric("rotation"))
    assert not verdict.passed
    assert __import__("re").search(pattern, verdict.message), verdict.message


@pytest.mark.parametrize("order", ["ZYX", "xyz", "ZXZ"])
def test_any_euler_decomposition_that_reproduces_the_matrix_passes(order):
    angles = np.array([0.4, np.pi / 2 if order[0] != order[2] else 0.0, -0.6])
    M = Rotation.from_euler(order, angles).as_matrix()
    other = Rotation.from_matrix(M).as_euler(order)  # scipy's choice at gimbal lock differs from ours
    assert judge(case(M, order), None, other, rubric("euler")).passed
    assert judge(case(M, order), None, angles, rubric("euler")).passed
    assert not judge(case(M, order), None, angles + np.array([0.1, 0.0, 0.0]), rubric("euler")).passed


def test_quaternion_sign_is_free_for_rotations_but_not_for_algebra():
    q = np.array([0.5, 0.5, -0.5, 0.5])
    assert judge(case(), q, -q, rubric("quat_rotation")).passed
    assert not judge(case(), q, -q, rubric("array")).passed
    assert not judge(case(), q, 2 * q, rubric("quat_rotation")).passed  # not unit


def test_axis_angle_checks_ranges_and_rotation():
    axis = np.array([0.0, 0.0, 1.0])
    assert judge(case(), (axis, 0.5), (axis, 0.5), rubric("axis_angle")).passed
    assert judge(case(), (axis, np.pi), (-axis, np.pi), rubric("axis_angle")).passed  # both axes are right at pi
    verdict = judge(case(), (axis, 0.5), (-axis, 2 * np.pi - 0.5), rubric("axis_angle"))
    assert not verdict.passed and "[0, pi]" in verdict.message
    assert "unit vector" in judge(case(), (axis, 0.5), (2 * axis, 0.5), rubric("axis_angle")).message
    assert "tuple" in judge(case(), (axis, 0.5), axis * 0.5, rubric("axis_angle")).message


def test_expected_value_error():
    expected = Raised("ValueError", "zero axis", value_error=True)
    public = Case("c", (), public=True)
    assert judge(public, expected, Raised("ValueError", "x", value_error=True), rubric("rotation")).passed
    verdict = judge(public, expected, np.eye(3), rubric("rotation"))
    assert not verdict.passed and "should raise ValueError" in verdict.message


def test_hidden_messages_never_state_the_expected_value():
    hidden = case()
    raises = judge(hidden, Raised("ValueError", "zero axis", value_error=True), np.eye(3), rubric("rotation"))
    assert not raises.passed and "raise" not in raises.message.split("(")[0] and "ValueError" not in raises.message
    wrong_bool = judge(hidden, True, False, rubric("bool"))
    assert not wrong_bool.passed and "True" not in wrong_bool.message and "False" not in wrong_bool.message
    assert judge(Case("c", (), public=True), True, False, rubric("bool")).message == "expected True"


def test_decomposition_accepts_any_valid_factorisation():
    flip = np.diag([-1.0, -1.0, 1.0])  # a proper rotation (180° about z)
    M = np.diag([1.0, 2.0, 3.0])
    assert judge(case(M), None, (flip, np.array([-1.0, -2.0, 3.0]), np.eye(3)), rubric("decomposition")).passed
    M = np.diag([1.0, 2.0, -3.0])
    assert judge(case(M), None, (np.eye(3), np.array([1.0, 2.0, -3.0]), np.eye(3)), rubric("decomposition")).passed
    # det M < 0: the contract asks for exactly one negative entry
    verdict = judge(case(M), None, (flip, np.array([-1.0, -2.0, -3.0]), np.eye(3)), rubric("decomposition"))
    assert not verdict.passed and "exactly one entry of s" in verdict.message
    verdict = judge(case(M), None, (np.eye(3), np.array([1.0, 2.0, 3.0]), np.diag([1.0, 1.0, -1.0])),
                    rubric("decomposition"))
    assert not verdict.passed and "R2 has det -1" in verdict.message


def test_fk_names_the_joint_and_uses_separate_tolerances():
    joints = tuple(Joint(name, k - 1, "spherical", tuple(map(tuple, np.eye(3))), (0.0, 0.0, 0.0), 4 * k, 4)
                   for k, name in enumerate(("hip", "knee")))
    tree = KinematicTree("t", 8, joints)
    rotations, translations = np.array([np.eye(3), R]), np.zeros((2, 3))
    moved = translations.copy()
    moved[1, 0] = 0.01
    verdict = judge(case(tree, None), (rotations, translations), (rotations, moved), rubric("fk_tree"))
    assert not verdict.passed and "joint 1 (knee)" in verdict.message and verdict.unit == "m"
    verdict = judge(case(tree, None), (rotations, translations), (rotations, moved), rubric("fk_tree", tol=0.1))
    assert verdict.passed
    turned = rotations.copy()
    turned[0] = Rotation.from_rotvec([0, 0, 0.01]).as_matrix()
    verdict = judge(case(tree, None), (rotations, translations), (turned, translations), rubric("fk_tree"))
    assert not verdict.passed and "orientation of joint 0 (hip)" in verdict.message


def test_bool_must_be_a_bool():
    assert judge(case(), True, True, rubric("bool")).passed
    assert not judge(case(), True, np.array(1.0), rubric("bool")).passed
