"""The grader's own rotation helpers against scipy."""
from __future__ import annotations

import numpy as np
import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grader.course.rotations import ALL_ORDERS
from grader.kinematics import geometry as geo


@pytest.mark.parametrize("order", ALL_ORDERS)
def test_euler_matches_scipy(order, rng):
    angles = rng.uniform(-np.pi, np.pi, 3)
    np.testing.assert_allclose(geo.euler_to_matrix(angles, order), Rotation.from_euler(order, angles).as_matrix(),
                               atol=1e-12)


@scaled(50)
@given(st.integers(0, 2**31), st.floats(0, np.pi))
def test_geodesic_angle(seed, angle):
    R = Rotation.random(random_state=seed)
    axis = np.random.default_rng(seed).normal(size=3)
    other = R * Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
    assert abs(geo.geodesic_angle(R.as_matrix(), other.as_matrix()) - angle) < 1e-7


def test_geodesic_angle_is_accurate_for_tiny_angles():
    R = Rotation.from_rotvec([1e-9, 0, 0]).as_matrix()
    assert abs(geo.geodesic_angle(np.eye(3), R) - 1e-9) < 1e-15


def test_random_rotation_is_a_rotation(rng):
    R = geo.random_rotation(rng)
    assert geo.orthonormality_error(R) < 1e-12 and np.linalg.det(R) > 0
