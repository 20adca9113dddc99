"""Edge-case families are what their labels say (checked with scipy and Pinocchio), the same on every
call, and carry scipy's rounding noise where they are built from angles."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grader.course import families
from grader.kinematics.robots import pin_fk


@pytest.mark.parametrize("order", families.ALL_ORDERS)
def test_euler_matrices_are_scipys_to_rounding(order):
    rng = np.random.default_rng(3)
    for angles in [rng.uniform(-np.pi, np.pi, 3) for _ in range(5)] + [families.euler_lock_angles(order)]:
        np.testing.assert_allclose(families.euler_matrix(angles, order),
                                   Rotation.from_euler(order, angles).as_matrix(), rtol=0, atol=1e-15)


def tuples(rows):
    """The rows as (label, args, kwargs, public, tags)."""
    return [(r.label, r.args, r.kwargs, r.public, r.tags) for r in rows]


def test_lock_built_from_angles_carries_rounding_noise():
    R = families.euler_matrix([-2.71, np.pi / 2, 3.0], "ZYX")
    assert R[2, 0] == Rotation.from_euler("ZYX", [-2.71, np.pi / 2, 3.0]).as_matrix()[2, 0] == -0.9999999999999997


def _middle_distance(R: np.ndarray, order: str) -> float:
    """How far scipy's middle angle of R is from gimbal lock."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        middle = Rotation.from_matrix(R).as_euler(order)[1]
    if order[0].lower() == order[2].lower():
        return float(min(abs(middle), abs(np.pi - abs(middle))))
    return float(np.pi / 2 - abs(middle))


def test_every_lock_case_is_at_lock_and_every_near_case_at_its_distance():
    rows = tuples(families.euler_lock())
    assert len(rows) == 24 * (4 + 1 + len(families.NEAR_LOCK))
    assert {order for _, (_, order), *_ in rows} == set(families.ALL_ORDERS)
    for label, (R, order), _, public, tags in rows:
        assert not public and "family" in tags and order in label
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
        distance = _middle_distance(R, order)
        if "gimbal" in tags:
            assert distance < 2e-8, label
        else:
            stated = float(label.split("(")[1].split(")")[0])
            assert distance == pytest.approx(stated, rel=0.02, abs=3e-8), label
    exact = [R for label, (R, _), *_ in rows if "exact entries" in label]
    assert all(set(np.abs(R[np.abs(R) > 1 - 1e-9])) == {1.0} for R in exact)


def test_rotation_edges_have_the_angles_their_labels_say():
    rows = tuples(families.rotation_edges())
    pis = [r for r in rows if r[0].startswith("angle pi about")]
    assert len(pis) == len(families.PI_AXES) >= 12
    for label, (R,), _, _, tags in rows:
        angle = np.linalg.norm(Rotation.from_matrix(R).as_rotvec())
        if label.startswith("angle pi - "):
            assert np.pi - angle == pytest.approx(float(label.split()[3]), rel=1e-3), label
        elif "pi" in tags:
            assert angle == pytest.approx(np.pi, abs=1e-7), label
    axes = [np.array(a) for a in families.PI_AXES]
    assert any((a == 0).any() for a in axes) and any((np.abs(a) < 1e-6).any() & (a != 0).any() for a in axes)
    assert any((a < 0).sum() >= 2 for a in axes)


def test_quaternion_slerp_sixd_and_decompose_families():
    quats = list(families.quaternion_edges())
    assert {round(float(np.linalg.norm(q)), 9) for _, q, _ in quats} == {1.0, 2.5, 0.3, 1e-4}
    # the libraries' zero tests end at |q|^2 = 4 machine epsilons (ROS tf): the family stays far above them
    library_zero = np.sqrt(4 * np.finfo(float).eps)
    assert library_zero < families.ZERO_NORM and min(families.QUATERNION_SCALES) > 1e3 * library_zero
    assert any("negative_w" in t for *_, t in quats) and any(lbl.startswith("-q") for lbl, *_ in quats)
    for label, (q0, q1, t), *_ in tuples(families.slerp_edges()):
        relative = (Rotation.from_quat(np.roll(q0, -1)).inv() * Rotation.from_quat(np.roll(q1, -1))).magnitude()
        if "close" in label:
            assert relative < 1e-8, label
        elif label.startswith("nearly the same rotation"):
            dot = abs(float(q0 @ q1)) / (np.linalg.norm(q0) * np.linalg.norm(q1))
            assert any(dot == pytest.approx(d, abs=1e-12) for d in families.NEAR_DOTS), label
            assert f"1 - q0 . q1 = {1 - dot:.0e})" in label and (q0 @ q1 < 0) == ("-q1" in label)
            assert relative == pytest.approx(2 * np.arccos(dot), rel=1e-6), label
        elif "opposite" in label or "-q1" in label:
            assert relative == pytest.approx(np.pi - 1e-3, abs=1e-9), label
        assert t in (0.0, 0.25, 0.5, 1.0)
    near = [label for label, *_ in tuples(families.slerp_edges()) if label.startswith("nearly the same")]
    assert len(near) == 4 * len(families.NEAR_DOTS)
    for label, (x,), *_ in tuples(families.sixd_edges()):
        a, b = x[:3], x[3:]
        assert 0 < np.linalg.norm(np.cross(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)) < 0.01 or "lengths" in label
    for label, (M,), _, _, tags in tuples(families.decompose_edges()):
        s = np.linalg.svd(M, compute_uv=False)
        assert ("negative_det" in tags) == (np.linalg.det(M) < 0), label
        if "repeated" in label or "all singular" in label:
            assert np.isclose(s[0], s[1]) or np.isclose(s[1], s[2]), label
        if "nearly singular" in label:
            assert s[2] == pytest.approx(1e-9, rel=1e-3)


def test_families_are_the_same_on_every_call(robots):
    def flat(rows):
        return [np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in args if not isinstance(a, (str, dict))])
                for _, args, *_ in tuples(rows)]
    for make in (families.euler_lock, families.rotation_edges, families.slerp_edges, families.sixd_edges,
                 families.decompose_edges):
        assert all(np.array_equal(a, b) for a, b in zip(flat(make()), flat(make())))


def test_fk_family_puts_every_joint_at_its_limits(robots):
    rows = tuples(families.fk_edges(robots))
    names = {label.split()[0] for label, *_ in rows}
    assert len(rows) == 3 * len(names) and {"synthetic_mixed", "talos", "double_pendulum_continuous"} <= names
    for label, (tree, q), *_ in rows:
        model = robots.model(tree.name)
        for i, joint in enumerate(tree.joints, start=1):
            value = q[joint.idx_q:joint.idx_q + joint.nq]
            if joint.type in ("spherical", "free_flyer"):
                assert np.linalg.norm(value[-4:]) == pytest.approx(1.0)
            if model.joints[i].nq == 1:  # one coordinate in Pinocchio too: a bounded hinge or slider
                j = model.joints[i].idx_q
                low, high = model.lowerPositionLimit[j], model.upperPositionLimit[j]
                want = {"lower": low, "upper": high}.get(label.split()[-3], 0.0)
                if low < high and abs(want) < 1e3:
                    assert value[0] == want, (label, joint.name)
        rotations, translations = pin_fk(model, q)
        assert np.all(np.isfinite(translations)) and np.allclose(np.linalg.det(rotations), 1.0)
    ur5 = next(q for label, (tree, q), *_ in rows if label == "ur5 at its upper joint limits")
    assert np.allclose(ur5, robots.model("ur5").upperPositionLimit)
