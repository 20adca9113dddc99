"""The 02_quaternions references against scipy (which stores [x, y, z, w]) and the lecture's algebra."""
from __future__ import annotations

import numpy as np
import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

QUAT = st.lists(st.floats(-5, 5, allow_nan=False), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 1e-2)


def wxyz(xyzw: np.ndarray) -> np.ndarray:
    return np.roll(xyzw, 1, axis=-1)


def xyzw(wxyz_: np.ndarray) -> np.ndarray:
    return np.roll(wxyz_, -1, axis=-1)


def same_rotation(q1, q2, atol=1e-9) -> bool:
    return np.allclose(q1, q2, atol=atol) or np.allclose(q1, -np.asarray(q2), atol=atol)


def test_complex_rotation(refs, rng):
    for _ in range(5):
        p, alpha = rng.normal(size=2), rng.uniform(-4, 4)
        c, s = np.cos(alpha), np.sin(alpha)
        np.testing.assert_allclose(refs["complex_rotate"](p, alpha), [[c, -s], [s, c]] @ p, atol=1e-12)


def test_hamilton_basis(refs):
    one, i, j, k = np.eye(4)
    mul = refs["quat_mul"]
    for a in (i, j, k):
        np.testing.assert_allclose(mul(a, a), -one)
    np.testing.assert_allclose(mul(mul(i, j), k), -one)
    np.testing.assert_allclose(mul(i, j), k)
    np.testing.assert_allclose(mul(j, i), -k)
    np.testing.assert_allclose(mul(j, k), i)
    np.testing.assert_allclose(mul(k, i), j)


@scaled(80)
@given(QUAT, QUAT)
def test_product_matches_scipy_composition_and_matrix_forms(refs, q1, q2):
    q1, q2 = np.asarray(q1), np.asarray(q2)
    product = refs["quat_mul"](q1, q2)
    np.testing.assert_allclose(product, refs["quat_left_matrix"](q1) @ q2, atol=1e-9)
    np.testing.assert_allclose(product, refs["quat_right_matrix"](q2) @ q1, atol=1e-9)
    # norms multiply: the product is algebra, valid for non-unit quaternions
    assert np.isclose(np.linalg.norm(product), np.linalg.norm(q1) * np.linalg.norm(q2))
    # for unit quaternions, q1 q2 is the rotation q2 followed by q1 (scipy: r1 * r2)
    u1, u2 = q1 / np.linalg.norm(q1), q2 / np.linalg.norm(q2)
    composed = (Rotation.from_quat(xyzw(u1)) * Rotation.from_quat(xyzw(u2))).as_quat()
    assert same_rotation(refs["quat_mul"](u1, u2), wxyz(composed))


@scaled(50)
@given(QUAT)
def test_conjugate_norm_inverse(refs, q):
    q = np.asarray(q)
    np.testing.assert_allclose(refs["quat_mul"](q, refs["quat_conj"](q)), [np.dot(q, q), 0, 0, 0], atol=1e-9)
    assert np.isclose(refs["quat_norm"](q), np.linalg.norm(q))
    np.testing.assert_allclose(refs["quat_mul"](q, refs["quat_inv"](q)), [1, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(refs["quat_mul"](refs["quat_inv"](q), q), [1, 0, 0, 0], atol=1e-9)
    assert np.isclose(np.linalg.norm(refs["quat_normalize"](q)), 1.0)


@pytest.mark.parametrize("name", ["quat_inv", "quat_normalize"])
def test_zero_quaternion_raises(refs, name):
    with pytest.raises(ValueError):
        refs[name](np.zeros(4))


def test_axis_angle_round_trip_against_scipy(refs, rng):
    for _ in range(20):
        axis, angle = rng.normal(size=3), rng.uniform(-2 * np.pi, 2 * np.pi)
        q = refs["quat_from_axis_angle"](axis, angle)
        expected = wxyz(Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_quat())
        assert same_rotation(q, expected)
        back_axis, back_angle = refs["quat_to_axis_angle"](q)
        assert 0 <= back_angle <= np.pi
        assert same_rotation(refs["quat_from_axis_angle"](back_axis, back_angle), q)
    with pytest.raises(ValueError):
        refs["quat_from_axis_angle"](np.zeros(3), 1.0)
    axis, angle = refs["quat_to_axis_angle"](np.array([1.0, 0, 0, 0]))
    assert angle == 0.0 and np.isclose(np.linalg.norm(axis), 1.0)


def test_rotate_is_the_sandwich_and_matches_scipy(refs, rng):
    for xyzw_q in Rotation.random(20, random_state=5).as_quat():
        q, v = wxyz(xyzw_q), rng.normal(size=3)
        expected = Rotation.from_quat(xyzw_q).apply(v)
        np.testing.assert_allclose(refs["quat_rotate"](q, v), expected, atol=1e-12)
        np.testing.assert_allclose(refs["quat_rotate"](-q, v), expected, atol=1e-12)  # q and -q


def test_composition_q2_q1_applies_q1_first(refs, rng):
    q1, q2 = (wxyz(x) for x in Rotation.random(2, random_state=6).as_quat())
    v = rng.normal(size=3)
    np.testing.assert_allclose(refs["quat_rotate"](refs["quat_mul"](q2, q1), v),
                               refs["quat_rotate"](q2, refs["quat_rotate"](q1, v)), atol=1e-12)
    R = refs["quat_to_matrix"]
    np.testing.assert_allclose(R(refs["quat_mul"](q2, q1)), R(q2) @ R(q1), atol=1e-12)


def test_quat_to_matrix_matches_scipy(refs):
    for x in Rotation.random(30, random_state=7).as_quat():
        np.testing.assert_allclose(refs["quat_to_matrix"](wxyz(x)), Rotation.from_quat(x).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 1.0, 3.0, np.pi - 1e-6, np.pi - 1e-10, np.pi])
def test_matrix_to_quat_is_robust_including_trace_near_minus_one(refs, angle, rng):
    for _ in range(10):
        axis = rng.normal(size=3)
        R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
        q = refs["matrix_to_quat"](R)
        assert np.isclose(np.linalg.norm(q), 1.0)
        assert same_rotation(q, wxyz(Rotation.from_matrix(R).as_quat()), atol=1e-8)


@pytest.mark.parametrize("kind", ["random", "nearly_equal", "equal", "antipodal", "nearly_antipodal", "ends"])
def test_slerp_matches_scipy_along_the_shorter_arc(refs, kind, rng):
    for _ in range(10):
        q0 = wxyz(Rotation.random(random_state=rng.integers(1 << 30)).as_quat())
        q1 = {"random": wxyz(Rotation.random(random_state=rng.integers(1 << 30)).as_quat()),
              "nearly_equal": q0 + 1e-9, "equal": q0.copy(), "antipodal": -q0, "nearly_antipodal": -q0 + 1e-7,
              "ends": wxyz(Rotation.random(random_state=rng.integers(1 << 30)).as_quat())}[kind]
        q1 = q1 / np.linalg.norm(q1)
        ts = [0.0, 1.0] if kind == "ends" else rng.uniform(0, 1, 3)
        slerp = Slerp([0, 1], Rotation.from_quat([xyzw(q0), xyzw(q1)]))
        for t in ts:
            got = refs["quat_slerp"](q0, q1, t)
            assert np.isclose(np.linalg.norm(got), 1.0)
            assert np.all(np.isfinite(got))
            assert same_rotation(got, wxyz(slerp(t).as_quat()), atol=1e-7)


@scaled(60)
@given(QUAT, QUAT, st.floats(0, 1), st.lists(st.floats(-3, 3, allow_nan=False), min_size=3, max_size=3))
def test_rotate_and_slerp_normalize_their_inputs_as_scipy_does(refs, q0, q1, t, v):
    """scipy's from_quat normalizes: the contracts of quat_rotate and quat_slerp do the same."""
    q0, q1, v = np.array(q0), np.array(q1), np.array(v)
    np.testing.assert_allclose(refs["quat_rotate"](q0, v), Rotation.from_quat(xyzw(q0)).apply(v), atol=1e-9)
    got = refs["quat_slerp"](q0, q1, t)
    slerp = Slerp([0, 1], Rotation.from_quat([xyzw(q0), xyzw(q1)]))
    assert np.isclose(np.linalg.norm(got), 1.0)
    assert same_rotation(got, wxyz(slerp(t).as_quat()), atol=1e-7)


def test_q_and_minus_q_are_the_same_rotation(refs, rng):
    for x in Rotation.random(5, random_state=8).as_quat():
        np.testing.assert_allclose(refs["quat_to_matrix"](wxyz(x)), refs["quat_to_matrix"](-wxyz(x)), atol=1e-12)
