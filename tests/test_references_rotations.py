"""The 01_rotations references against scipy's Rotation and closed forms."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grader.course.rotations import ALL_ORDERS, EULER_ORDERS

ANGLE = st.floats(-np.pi, np.pi, allow_nan=False)
VECTOR = st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3)


def random_rotations(n: int, seed: int = 0) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_matrix()


def test_there_are_24_sequences():
    assert len(EULER_ORDERS) == 12 and len(set(ALL_ORDERS)) == 24


@pytest.mark.parametrize("axis", "xyz")
def test_elementary_rotations_match_scipy(refs, axis, rng):
    for angle in [0.0, np.pi, -np.pi / 2, *rng.uniform(-4, 4, 5)]:
        expected = Rotation.from_euler(axis, angle).as_matrix()
        np.testing.assert_allclose(refs[f"rot_{axis}"](angle), expected, atol=1e-12)


def test_rotations_do_not_commute(refs):
    a, b = refs["rot_x"](0.3) @ refs["rot_y"](0.4), refs["rot_y"](0.4) @ refs["rot_x"](0.3)
    assert not np.allclose(a, b)


def test_scale_and_shear_layout(refs):
    np.testing.assert_allclose(refs["scale_matrix"](2.0), 2 * np.eye(3))
    np.testing.assert_allclose(refs["scale_matrix"]([1, 2, 3]), np.diag([1.0, 2.0, 3.0]))
    H = refs["shear_matrix"](hxy=1.0, hxz=2.0, hyx=3.0, hyz=4.0, hzx=5.0, hzy=6.0)
    np.testing.assert_allclose(H, [[1, 3, 5], [1, 1, 6], [2, 4, 1]])
    # hxy: x leaks into y
    np.testing.assert_allclose(refs["shear_matrix"](hxy=0.5) @ [2, 0, 0], [2, 1, 0])


def test_is_rotation_matrix(refs, rng):
    for R in random_rotations(5):
        assert refs["is_rotation_matrix"](R)
    assert not refs["is_rotation_matrix"](np.diag([1.0, 1.0, -1.0]))
    assert not refs["is_rotation_matrix"](2 * np.eye(3))
    assert refs["is_rotation_matrix"](np.eye(3) + 1e-9)
    assert not refs["is_rotation_matrix"](np.eye(3) + 1e-3)
    assert refs["is_rotation_matrix"](np.eye(3) + 1e-3, tol=1e-2)
    assert not refs["is_rotation_matrix"](np.eye(2))


@pytest.mark.parametrize("order", ALL_ORDERS)
def test_euler_to_matrix_matches_scipy(refs, order, rng):
    for angles in rng.uniform(-np.pi, np.pi, size=(5, 3)):
        expected = Rotation.from_euler(order, angles).as_matrix()
        np.testing.assert_allclose(refs["euler_to_matrix"](angles, order), expected, atol=1e-12)


def test_lecture_euler_example(refs):
    angles = np.radians([72, 45, 60])
    R = refs["euler_to_matrix"](angles, "ZYX")
    np.testing.assert_allclose(R, refs["rot_z"](angles[0]) @ refs["rot_y"](angles[1]) @ refs["rot_x"](angles[2]))
    # intrinsic ZYX (a, b, c) is extrinsic xyz (c, b, a)
    np.testing.assert_allclose(R, refs["euler_to_matrix"](angles[::-1], "xyz"), atol=1e-12)


@pytest.mark.parametrize("order", ["ZYZX", "ZZX", "XYz", "", "abc", 3])
def test_euler_rejects_bad_orders(refs, order):
    with pytest.raises(ValueError, match="order"):
        refs["euler_to_matrix"]([0.1, 0.2, 0.3], order)


@pytest.mark.parametrize("order", ALL_ORDERS)
def test_matrix_to_euler_reproduces_and_matches_scipy_ranges(refs, order):
    for R in random_rotations(20, seed=hash(order) % 1000):
        angles = refs["matrix_to_euler"](R, order)
        np.testing.assert_allclose(Rotation.from_euler(order, angles).as_matrix(), R, atol=1e-10)
        # away from gimbal lock the decomposition is unique within scipy's ranges
        np.testing.assert_allclose(angles, Rotation.from_matrix(R).as_euler(order), atol=1e-8)


@pytest.mark.parametrize("order", ALL_ORDERS)
@pytest.mark.parametrize("middle_sign", [1, -1])
def test_matrix_to_euler_at_gimbal_lock_compared_by_matrix(refs, order, middle_sign, rng):
    proper = order[0].lower() == order[2].lower()
    middle = (0.0 if middle_sign > 0 else np.pi) if proper else middle_sign * np.pi / 2
    for _ in range(3):
        angles = [rng.uniform(-np.pi, np.pi), middle, rng.uniform(-np.pi, np.pi)]
        R = Rotation.from_euler(order, angles).as_matrix()
        R[np.abs(R) < 1e-12] = 0.0  # exact zeros, as gimbal-locked matrices usually are
        result = refs["matrix_to_euler"](R, order)
        assert np.all(np.isfinite(result))
        np.testing.assert_allclose(Rotation.from_euler(order, result).as_matrix(), R, atol=1e-9)


def test_skew_is_the_cross_product(refs, rng):
    for _ in range(5):
        u, v = rng.normal(size=(2, 3))
        np.testing.assert_allclose(refs["skew"](u) @ v, np.cross(u, v))
        np.testing.assert_allclose(refs["skew"](u).T, -refs["skew"](u))


@scaled(60)
@given(VECTOR, st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False))
def test_rodrigues_matches_scipy_rotvec(refs, axis, angle):
    axis = np.asarray(axis)
    expected = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
    np.testing.assert_allclose(refs["axis_angle_to_matrix"](axis, angle), expected, atol=1e-10)


def test_zero_axis_raises(refs):
    with pytest.raises(ValueError):
        refs["axis_angle_to_matrix"](np.zeros(3), 0.3)


def test_lecture_worked_example_axis_angle(refs):
    R = refs["euler_to_matrix"](np.radians([72, 45, 60]), "ZYX")
    axis, angle = refs["matrix_to_axis_angle"](R)
    np.testing.assert_allclose(axis, [0.28, 0.83, 0.48], atol=0.01)
    assert abs(np.degrees(angle) - 81.1) < 0.1
    rotvec = Rotation.from_matrix(R).as_rotvec()
    np.testing.assert_allclose(axis * angle, rotvec, atol=1e-10)


@pytest.mark.parametrize("angle", [0.0, 1e-10, 1e-6, 0.5, np.pi / 2, 3.0, np.pi - 1e-6, np.pi - 1e-9, np.pi])
def test_matrix_to_axis_angle_is_robust(refs, angle, rng):
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = Rotation.from_rotvec(axis * angle).as_matrix()
        got_axis, got_angle = refs["matrix_to_axis_angle"](R)
        assert 0.0 <= got_angle <= np.pi
        assert abs(np.linalg.norm(got_axis) - 1) < 1e-12
        np.testing.assert_allclose(Rotation.from_rotvec(got_axis * got_angle).as_matrix(), R, atol=1e-9)
        assert abs(got_angle - angle) < 1e-7


def test_rotvec_round_trip_matches_scipy(refs):
    for R in random_rotations(30, seed=3):
        rotvec = refs["matrix_to_rotvec"](R)
        assert np.linalg.norm(rotvec) <= np.pi + 1e-12
        np.testing.assert_allclose(rotvec, Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
        np.testing.assert_allclose(refs["rotvec_to_matrix"](rotvec), R, atol=1e-12)
    np.testing.assert_allclose(refs["rotvec_to_matrix"](np.zeros(3)), np.eye(3))


def test_sixd_round_trip_and_gram_schmidt(refs, rng):
    for R in random_rotations(10, seed=4):
        x = refs["matrix_to_sixd"](R)
        np.testing.assert_allclose(x, np.concatenate([R[:, 0], R[:, 1]]))
        np.testing.assert_allclose(refs["sixd_to_matrix"](x), R, atol=1e-12)
    for x in rng.normal(size=(10, 6)) * 3:
        R = refs["sixd_to_matrix"](x)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
        # b1 is along a1; b2 lies in the plane of a1 and a2
        np.testing.assert_allclose(R[:, 0], x[:3] / np.linalg.norm(x[:3]))
        assert abs(np.dot(np.cross(x[:3], x[3:]), R[:, 1])) < 1e-10
    with pytest.raises(ValueError):
        refs["sixd_to_matrix"]([1, 0, 0, 2, 0, 0])


def test_sixd_is_continuous_where_quaternions_jump(refs):
    # a path through 180 degrees: the 6D vector changes smoothly
    path = [Rotation.from_rotvec([0, 0, a]).as_matrix() for a in np.linspace(np.pi - 0.01, np.pi + 0.01, 5)]
    sixd = np.array([refs["matrix_to_sixd"](R) for R in path])
    assert np.max(np.abs(np.diff(sixd, axis=0))) < 0.01


@pytest.mark.parametrize("kind", ["random", "shear", "reflection", "diag_negative", "singular"])
def test_decompose_linear(refs, kind, rng):
    M = {"random": rng.normal(size=(3, 3)), "shear": refs["shear_matrix"](hxy=0.8, hzx=-0.3),
         "reflection": np.diag([1.0, -1.0, 1.0]) @ Rotation.random(random_state=1).as_matrix(),
         "diag_negative": np.diag([1.0, 2.0, -3.0]), "singular": np.diag([1.0, 0.0, 2.0])}[kind]
    R1, s, R2 = refs["decompose_linear"](M)
    np.testing.assert_allclose(R1 @ np.diag(s) @ R2, M, atol=1e-12)
    for R in (R1, R2):
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
    if np.linalg.det(M) < 0:
        assert np.sum(s < 0) == 1
    np.testing.assert_allclose(np.sort(np.abs(s)), np.sort(np.linalg.svd(M, compute_uv=False)), atol=1e-12)


@pytest.mark.parametrize("a,b", list(itertools.combinations("xyz", 2)))
def test_composition_order(refs, a, b):
    """R1 R2 applies R2 first: rotating e_b's partner by R_a after R_b matches scipy's composition."""
    Ra, Rb = refs[f"rot_{a}"](0.7), refs[f"rot_{b}"](-0.4)
    expected = (Rotation.from_euler(a, 0.7) * Rotation.from_euler(b, -0.4)).as_matrix()
    np.testing.assert_allclose(Ra @ Rb, expected, atol=1e-12)


# The errata cell of 01_rotations: each claim as written there, and the rotation it must equal.
ERRATA = [
    (r"$R_y(69.2°)\,R_x(-3.9°)\,R_z(42.4°)$", "YXZ", [69.2, -3.9, 42.4]),
    (r"$R_x(-11.0°)\,R_y(68.9°)\,R_z(52.6°)$", "XYZ", [-11.0, 68.9, 52.6]),
]


def test_errata_numbers_are_the_lecture_examples_decompositions_to_the_printed_digits(layout):
    import nbformat
    from scipy.spatial.transform import Rotation

    errata = next(c.source for c in nbformat.read(layout.solution("01_rotations"), 4).cells if c.id == "errata-euler-md")
    example = Rotation.from_euler("ZYX", [72, 45, 60], degrees=True)
    for text, order, angles in ERRATA:
        assert text in errata
        np.testing.assert_allclose(example.as_euler(order, degrees=True), angles, atol=0.05)
    assert r"R_x(69.2°)\,R_y(4.0°)\,R_z(42.4°)" in errata  # the slide's version, named as wrong
    assert not Rotation.from_euler("XYZ", [69.2, 4.0, 42.4], degrees=True).approx_equal(example, atol=0.1).any()
    rotvec = example.as_rotvec()
    np.testing.assert_allclose(np.round(rotvec / np.linalg.norm(rotvec), 2), [0.28, 0.83, 0.49])
    assert "(0.28, 0.83, 0.49)" in errata and "81.1°" in errata
    assert round(float(np.degrees(np.linalg.norm(rotvec))), 1) == 81.1
