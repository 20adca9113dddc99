"""Edge-case families: hidden cases that every student gets, chosen to separate right code from wrong.

A family is fixed: it takes no random generator (the few "arbitrary" values it needs come from a
generator with a constant seed), so the grading seed decides only the random part of a student's
cases and two students with the same code get the same verdict on every family. Each function
yields fixed rows for the case generators (``course/protocol.py`` ``CaseRow``); every row is hidden and
tagged ``family`` plus what it probes. Labels name the kind of case, never its answer.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``; Euler
sequences named as in scipy (uppercase intrinsic, lowercase extrinsic).
"""
from __future__ import annotations

import functools
import itertools
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..kinematics import geometry as geo
from ..kinematics.robots import RobotLibrary, limit_configuration
from .protocol import CaseRow
from .robot_sets import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS

__all__ = ["ALL_ORDERS", "NEAR_LOCK", "QUATERNION_SCALES", "ZERO_NORM", "NEAR_DOTS", "PI_AXES", "axis_kind", "euler_lock",
           "euler_lock_angles", "rotation_edges", "quaternion_edges", "slerp_edges", "sixd_edges", "decompose_edges",
           "fk_edges"]

_TAIT_BRYAN = tuple("".join(p) for p in itertools.permutations("XYZ"))
_PROPER = ("XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
ALL_ORDERS = _TAIT_BRYAN + _PROPER + tuple(o.lower() for o in _TAIT_BRYAN + _PROPER)
#: q0 . q1 of the slerp family's nearly equal rotations: about the thresholds code switches to a lerp at.
NEAR_DOTS = (0.99, 0.999, 0.9999, 0.99999)
#: Distances from gimbal lock of the middle angle.
NEAR_LOCK = (1e-13, 1e-9, 1e-6, 1e-3)
#: Axes for angles near pi: the coordinate axes, axes with a zero, a tiny and negative components.
PI_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), (1.0, -1.0, 0.0), (0.0, 1.0, -1.0),
           (-1.0, 0.0, 1.0), (1e-9, 1.0, 1.0), (1.0, 1e-12, -1.0), (-0.3, 0.5, -0.8), (0.6, -0.48, 0.64),
           (-1.0, -1.0, -1.0), (1.0, 2.0, 3.0), (-2.0, 1.0, -0.5), (0.1, -0.7, -0.7))


def _fixed(name: str) -> np.random.Generator:
    """A generator with a constant seed per family: arbitrary-looking values, the same for everyone."""
    return np.random.default_rng(int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little"))


def axis_kind(axis: Any) -> str:
    """What kind of axis ``axis`` is, for a hidden case's label: its components are never written out,
    since fixed families are the same for every student and stated inputs could be answered offline."""
    a = np.asarray(axis, dtype=float)
    nonzero = a[a != 0]
    if len(nonzero) == 1:
        return "a coordinate axis"
    if np.any(np.abs(nonzero) < 1e-6 * np.max(np.abs(a))):
        return "an axis with a tiny component"
    if len(nonzero) < len(a):
        return "an axis with a zero component"
    if np.all(nonzero < 0):
        return "an axis with only negative components"
    return "a tilted axis with a negative component" if np.any(nonzero < 0) else "a tilted axis"


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def _matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion [w, x, y, z] as it is, not normalized again: the way
    scipy's Rotation builds matrices, so that they carry the same rounding noise (at gimbal lock,
    ``from_euler('ZYX', [-2.71, pi/2, 3.0])`` has R[2, 0] = -0.9999999999999997, not -1)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """Rotation (3, 3) of Euler angles built as scipy builds it: elementary quaternions multiplied."""
    quats = [np.concatenate([[np.cos(t / 2)], np.sin(t / 2) * np.eye(3)["xyz".index(a.lower())]])
             for a, t in zip(order, angles)]
    if order.islower():
        quats = quats[::-1]
    return _matrix(_qmul(_qmul(quats[0], quats[1]), quats[2]))


def axis_angle_matrix(axis: Any, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` about ``axis``, built as scipy's ``from_rotvec(...).as_matrix()``."""
    u = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return _matrix(np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * u]))


def _frozen(rows: Iterator[CaseRow]) -> tuple[CaseRow, ...]:
    """The rows with their arrays made read-only: cached rows are shared by every student's cases."""
    kept = tuple(rows)
    for row in kept:
        for value in row.args:
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
    return kept


def _kind(order: str) -> str:
    return "intrinsic" if order.isupper() else "extrinsic"


def euler_lock_angles(order: str, middle_offset: float = 0.0, sign: int = 1,
                      outer: tuple[float, float] = (-2.71, 3.0)) -> np.ndarray:
    """Angles at (offset 0) or near gimbal lock of ``order``: the middle angle +-pi/2 (Tait-Bryan) or
    0 / pi (proper Euler), moved by ``middle_offset`` towards the unlocked side."""
    if order[0].lower() == order[2].lower():  # proper Euler: locked at 0 and pi
        return np.array([outer[0], middle_offset if sign > 0 else np.pi - middle_offset, outer[1]])
    return np.array([outer[0], sign * (np.pi / 2 - middle_offset), outer[1]])


def _snapped(R: np.ndarray) -> np.ndarray:
    """R with entries below 1e-12 set to exactly 0 and +-1 entries exact, as a rig or a file gives them."""
    R = R.copy()
    R[np.abs(R) < 1e-12] = 0.0
    R[np.abs(np.abs(R) - 1.0) < 1e-12] = np.sign(R[np.abs(np.abs(R) - 1.0) < 1e-12])
    return R


@functools.cache  # fixed data, built once: the rows are read, never changed
def euler_lock() -> tuple[CaseRow, ...]:
    return _frozen(_euler_lock())


def _euler_lock() -> Iterator[CaseRow]:
    """matrix_to_euler at and near gimbal lock, every sequence, intrinsic and extrinsic."""
    outers = ((-2.71, 3.0), (0.4, 1.1), (2.2, -0.9))
    for order in ALL_ORDERS:
        kind = _kind(order)
        for sign, outer in itertools.product((1, -1), outers[:2]):
            R = euler_matrix(euler_lock_angles(order, 0.0, sign, outer), order)
            yield CaseRow(f"gimbal lock, {order} ({kind}), built from angles", (R, order), tags=("family", "gimbal", kind))
        R = _snapped(euler_matrix(euler_lock_angles(order, 0.0, -1, outers[2]), order))
        yield CaseRow(f"gimbal lock, {order} ({kind}), exact entries", (R, order), tags=("family", "gimbal", kind))
        for distance in NEAR_LOCK:
            R = euler_matrix(euler_lock_angles(order, distance, 1, outers[1]), order)
            yield CaseRow(f"near gimbal lock ({distance:g}), {order} ({kind})", (R, order), tags=("family", "near_gimbal", kind))


@functools.cache  # fixed data, built once: the rows are read, never changed
def rotation_edges() -> tuple[CaseRow, ...]:
    return _frozen(_rotation_edges())


def _rotation_edges() -> Iterator[CaseRow]:
    """Rotation matrices where matrix -> axis-angle / rotation vector / quaternion is hard: angle pi and
    just below it about many axes, angle 0 and tiny, trace near -1 with noise."""
    yield CaseRow("identity", (np.eye(3),), tags=("family", "identity"))
    yield CaseRow("angle 1e-9", (axis_angle_matrix([0.3, -0.5, 0.8], 1e-9),), tags=("family", "small"))
    yield CaseRow("angle 1e-6", (axis_angle_matrix([-0.6, 0.0, 0.8], 1e-6),), tags=("family", "small"))
    for axis in PI_AXES:
        name = axis_kind(axis)
        for gap, tag in ((0.0, "pi"), (1e-9, "near_pi"), (1e-6, "near_pi")):
            label = f"angle pi about {name}" if gap == 0 else f"angle pi - {gap:g} about {name}"
            yield CaseRow(label, (axis_angle_matrix(axis, np.pi - gap),), tags=("family", tag))
    # large angles about axes near x, y and z: the trace is not the largest diagonal candidate, and the
    # antisymmetric part is still large, so every branch of the largest-diagonal method is exercised
    for axis, near in (((0.9, 0.3, -0.3), "x"), ((0.2, -0.95, 0.25), "y"), ((-0.3, 0.2, 0.93), "z")):
        for angle, size in ((2.0, "large angle"), (2.8, "angle close to pi")):
            yield CaseRow(f"{size} about an axis near {near}", (axis_angle_matrix(axis, angle),), tags=("family", "large_angle"))
    noise = _fixed("trace near -1")
    for axis in PI_AXES[3:9]:
        R = axis_angle_matrix(axis, np.pi) + 1e-13 * noise.normal(size=(3, 3))
        yield CaseRow(f"trace near -1 with noise, about {axis_kind(axis)}", (R,), tags=("family", "pi"))


QuatRow = tuple[str, np.ndarray, tuple[str, ...]]


#: The norms of the quaternion family. The smallest, 1e-4, is tiny for a student's code yet far above every
#: zero test of the libraries students read (transforms3d's quat2mat returns the identity below a squared
#: norm of machine epsilon, transformations' quaternion_matrix below 4 machine epsilons, i.e. norms of about
#: 1.5e-8 and 3e-8): a norm of 1e-8 was a zero quaternion to them, and no contract can ask for more there.
QUATERNION_SCALES = (1.0, 2.5, 0.3, 1e-4)
#: Below this norm a quaternion may be taken for zero (the notebook says so): no case goes there but zero itself.
ZERO_NORM = 1e-7


@functools.cache  # fixed data, built once: the rows are read, never changed
def quaternion_edges(scales: tuple[float, ...] = QUATERNION_SCALES) -> tuple[QuatRow, ...]:
    rows = tuple(_quaternion_edges(scales))
    for _, q, _ in rows:
        q.setflags(write=False)
    return rows


def _quaternion_edges(scales: tuple[float, ...]) -> Iterator[QuatRow]:
    """(label, q, tags): rotations as quaternions, unit and not, with both signs, at angles 0 and pi."""
    fixed = _fixed("quaternions")
    quats = [("identity", np.array([1.0, 0.0, 0.0, 0.0])),
             *((f"angle pi about {axis_kind(q[1:])}", q) for q in (np.array([0.0, 1.0, 0.0, 0.0]),
                                                                   np.array([0.0, 0.6, 0.0, -0.8])))]
    quats += [(f"arbitrary #{i}", geo.random_unit(fixed, 4)) for i in range(2)]
    for (name, q), scale in itertools.product(quats, scales):
        for sign in (1.0, -1.0):
            tags = ("family",) + (("nonunit",) if scale != 1.0 else ()) + (("negative_w",) if sign * q[0] < 0 else ())
            norm = "unit" if scale == 1.0 else "tiny norm" if scale < 1e-3 else f"norm {'above' if scale > 1 else 'below'} 1"
            yield f"{'-' if sign < 0 else ''}q, {name}, {norm}", sign * scale * q, tags


@functools.cache  # fixed data, built once: the rows are read, never changed
def slerp_edges() -> tuple[CaseRow, ...]:
    return _frozen(_slerp_edges())


def _slerp_edges() -> Iterator[CaseRow]:
    """Slerp at its ends and midpoint with q1 close to q0, close to -q0, and nearly opposite rotations."""
    fixed = _fixed("slerp")
    q0 = geo.random_unit(fixed, 4)
    near = q0 + 1e-9 * fixed.normal(size=4)
    near /= np.linalg.norm(near)
    turn = np.concatenate([[np.cos((np.pi - 1e-3) / 2)], np.sin((np.pi - 1e-3) / 2) * geo.random_unit(fixed)])
    w0, v0, w1, v1 = q0[0], q0[1:], turn[0], turn[1:]
    opposite = np.concatenate([[w0 * w1 - v0 @ v1], w0 * v1 + w1 * v0 + np.cross(v0, v1)])  # q0 * turn
    for t, at in ((0.0, "t = 0"), (0.5, "midway"), (1.0, "t = 1")):
        yield CaseRow(f"q1 close to q0, {at}", (q0, near, t), tags=("family", "equal"))
        yield CaseRow(f"q1 close to -q0, {at}", (q0, -near, t), tags=("family", "flip"))
        yield CaseRow(f"rotations nearly opposite (angle pi - 1e-3), {at}", (q0, opposite, t), tags=("family",))
        yield CaseRow(f"the same rotation as -q1, {at}", (q0, -opposite, t), tags=("family", "flip"))
        yield CaseRow(f"q0 and q1 not unit, {at}", (2.5 * q0, 0.3 * opposite, t), tags=("family", "nonunit"))
        yield CaseRow(f"q0 not unit, q1 on the other side, {at}", (0.3 * q0, -4.0 * near, t), tags=("family", "nonunit", "flip"))
    # nearly the same rotation, where code switches to a (n)lerp: above q0 . q1 = 0.99 a lerp without normalizing
    # is 1e-4 off (Holden's slerp), above 0.9995 an nlerp stays within 5e-7 per entry (pyquaternion's)
    away = geo.random_unit(fixed, 4)
    away -= (away @ q0) * q0
    away /= np.linalg.norm(away)
    for dot in NEAR_DOTS:
        q1 = dot * q0 + np.sqrt(1.0 - dot * dot) * away
        gap = f"1 - q0 . q1 = {1 - dot:.0e}"
        for t, at in ((0.25, "a quarter of the way"), (0.5, "midway")):
            yield CaseRow(f"nearly the same rotation ({gap}), {at}", (q0, q1, t), tags=("family", "equal"))
            yield CaseRow(f"nearly the same rotation as -q1 ({gap}), {at}", (q0, -q1, t), tags=("family", "equal", "flip"))


@functools.cache  # fixed data, built once: the rows are read, never changed
def sixd_edges() -> tuple[CaseRow, ...]:
    return _frozen(_sixd_edges())


def _sixd_edges() -> Iterator[CaseRow]:
    """6D vectors whose columns are close to parallel (or antiparallel), or of very different lengths."""
    fixed = _fixed("sixd")
    a = geo.random_unit(fixed)
    perpendicular = np.cross(a, geo.random_unit(fixed))
    perpendicular /= np.linalg.norm(perpendicular)
    for gap in (1e-6, 1e-3):
        for sign, kind in ((1.0, "parallel"), (-1.0, "antiparallel")):
            b = sign * a + gap * perpendicular
            yield CaseRow(f"columns close to {kind} ({gap:g})", (np.concatenate([3.0 * a, b]),), tags=("family", "nonunit"))
    yield CaseRow("columns of lengths 1e-3 and 1e3", (np.concatenate([1e-3 * a, 1e3 * perpendicular + 5.0 * a]),), tags=(
        "family", "nonunit"))


@functools.cache  # fixed data, built once: the rows are read, never changed
def decompose_edges() -> tuple[CaseRow, ...]:
    return _frozen(_decompose_edges())


def _decompose_edges() -> Iterator[CaseRow]:
    """decompose_linear with repeated singular values, det < 0 and nearly singular matrices."""
    fixed = _fixed("decompose")
    R1, R2 = geo.random_rotation(fixed), geo.random_rotation(fixed)
    for name, s in (("two equal singular values", [2.0, 2.0, 1.0]), ("all singular values 3", [3.0, 3.0, 3.0]),
                    ("repeated singular values, det < 0", [1.5, 1.5, -0.5]), ("det < 0", [3.0, 1.0, -0.2]),
                    ("nearly singular (1e-9)", [2.0, 1.0, 1e-9]), ("nearly singular, det < 0", [2.0, 1.0, -1e-9]),
                    ("a rotation times -1", [-1.0, -1.0, -1.0])):
        yield CaseRow(name, (R1 @ np.diag(s) @ R2,), tags=("family", "negative_det") if np.prod(s) < 0 else ("family",))


def fk_edges(robots: RobotLibrary) -> Iterator[CaseRow]:
    """Every robot at q = 0 and at its joint limits (unbounded joints at +-pi, free flyers unit)."""
    names = (*STUDENT_ROBOTS, *ORACLE_ROBOTS, *SYNTHETIC_ROBOTS)
    for name in names:
        tree = robots.tree(name)
        kind = "unseen" if name in ORACLE_ROBOTS else "synthetic" if name in SYNTHETIC_ROBOTS else "shipped"
        yield CaseRow(f"{name} at q = 0", (tree, limit_configuration(tree, robots.model(name), 0)), tags=(
            "family", "zero", kind))
        for side, text in ((-1, "lower"), (1, "upper")):
            q = limit_configuration(tree, robots.model(name), side)
            yield CaseRow(f"{name} at its {text} joint limits", (tree, q), tags=("family", "limits", kind))


def axis_angle_family() -> Iterator[CaseRow]:
    """(axis, angle) inputs at the hard angles 0, 1e-9, pi and just below, about tilted axes, and a tiny axis."""
    for axis in PI_AXES[::3]:
        for angle, tag, size in ((0.0, "zero", "0"), (1e-9, "small", "1e-9"), (np.pi, "pi", "pi"),
                                 (np.pi - 1e-6, "near_pi", "pi - 1e-6")):
            yield CaseRow(f"angle {size} about {axis_kind(axis)}", (np.array(axis), angle), tags=("family", tag))
    yield CaseRow("tiny axis (norm 1e-9)", (1e-9 * np.array([0.6, 0.0, -0.8]), 0.5), tags=("family", "nonunit"))
