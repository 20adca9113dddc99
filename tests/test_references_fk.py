"""03_forward_kinematics references: transforms in closed form, FK against Pinocchio's oMi."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grader.course.robot_sets import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS
from grader.kinematics.robots import pin_fk
from grader.kinematics.tree import random_configuration

ALL_ROBOTS = STUDENT_ROBOTS + ORACLE_ROBOTS + SYNTHETIC_ROBOTS


def random_transform(rng):
    return Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(), rng.normal(size=3)


def test_make_and_invert_transform(refs, rng):
    for _ in range(10):
        R, t = random_transform(rng)
        T = refs["make_transform"](R, t)
        np.testing.assert_allclose(T[:3, :3], R)
        np.testing.assert_allclose(T[:3, 3], t)
        np.testing.assert_allclose(T[3], [0, 0, 0, 1])
        np.testing.assert_allclose(refs["invert_transform"](T), np.linalg.inv(T), atol=1e-12)


def test_transform_points_is_homogeneous_multiplication(refs, rng):
    R, t = random_transform(rng)
    T = refs["make_transform"](R, t)
    points = rng.normal(size=(7, 3))
    homogeneous = (T @ np.c_[points, np.ones(7)].T).T[:, :3]
    np.testing.assert_allclose(refs["transform_points"](T, points), homogeneous, atol=1e-12)


@pytest.mark.parametrize("shape", [(3,), (1, 3), (9, 3)])
def test_local_global_round_trip(refs, rng, shape):
    R, t = random_transform(rng)
    p_local = rng.normal(size=shape)
    p = refs["local_to_global"](R, t, p_local)
    assert p.shape == shape
    np.testing.assert_allclose(p, Rotation.from_matrix(R).apply(p_local) + t, atol=1e-12)
    np.testing.assert_allclose(refs["03_forward_kinematics:global_to_local"](R, t, p), p_local, atol=1e-12)


def test_fk_chain_closed_form(refs):
    rz = lambda a: Rotation.from_euler("z", a).as_matrix()  # noqa: E731
    positions, orientations = refs["fk_chain"]([[1.0, 0, 0]] * 3, [rz(np.pi / 2), rz(-np.pi / 2), rz(0.0)])
    np.testing.assert_allclose(positions, [[0, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(orientations[2], np.eye(3), atol=1e-12)


def test_fk_chain_accumulates_parent_first(refs, rng):
    rotations = Rotation.random(5, random_state=9).as_matrix()
    offsets = rng.normal(size=(5, 3))
    positions, orientations = refs["fk_chain"](offsets, rotations)
    Q, p = np.eye(3), np.zeros(3)
    for i in range(5):
        Q = Q @ rotations[i]
        p = p + Q @ offsets[i]
        np.testing.assert_allclose(orientations[i], Q, atol=1e-12)
        np.testing.assert_allclose(positions[i + 1], p, atol=1e-12)


@pytest.mark.parametrize("robot", ALL_ROBOTS)
def test_forward_kinematics_matches_pinocchio(refs, robots, robot):
    tree = robots.tree(robot)
    rng = np.random.default_rng(sum(map(ord, robot)))
    worst = 0.0
    for _ in range(5):
        q = random_configuration(tree, rng)
        rotations, translations = refs["forward_kinematics"](tree.to_json(), q)
        pin_rotations, pin_translations = pin_fk(robots.model(robot), q)
        worst = max(worst, np.abs(rotations - pin_rotations).max(), np.abs(translations - pin_translations).max())
    assert worst <= 1e-9


def test_the_robot_set_covers_every_joint_kind(robots):
    kinds = {j.type for name in ALL_ROBOTS for j in robots.tree(name).joints}
    assert kinds == {"revolute", "prismatic", "spherical", "free_flyer", "planar", "translation"}
    assert len(ALL_ROBOTS) >= 10
    unaligned = [j for name in ALL_ROBOTS for j in robots.tree(name).joints
                 if j.axis is not None and np.count_nonzero(j.axis) > 1]
    assert unaligned, "some robot should have a joint axis that is not a coordinate axis"
