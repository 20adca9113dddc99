"""Course module of 01_rotations: case generators, misconception detectors and independent answers.

Each function's cases are its fixed rows (public cases, then hidden edge cases: gimbal lock, angles 0 and
pi, trace near -1) and its random rows, drawn from the grading seed's generator (``course/protocol.py``).
Independent answers come from scipy's ``Rotation`` and other formulas than the master's. Conventions:
column vectors, active rotations, radians; Euler sequences named as in scipy (uppercase intrinsic,
lowercase extrinsic).
"""
from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..judge.diagnose import Variants, close, from_variants
from ..kinematics import geometry as geo
from ..model.cases import Case
from ..model.values import Raised
from ..rubric import FunctionRubric
from . import families
from .cases import FIXED_SEED
from .independent import answers, invalid, rotation, rotvec_axis_angle, rotvec_matrix, unit_or_invalid
from .misconceptions import axis_angle_shape, function_hints, hints
from .protocol import CaseContext, CaseGenerator, CaseRow, NotebookModule, RandomRows

__all__ = ["NOTEBOOK", "EULER_ORDERS", "ALL_ORDERS"]

EULER_ORDERS = (*("".join(p) for p in itertools.permutations("XYZ")), "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
ALL_ORDERS = EULER_ORDERS + tuple(o.lower() for o in EULER_ORDERS)


# --- case generators ------------------------------------------------------------------------------

#: Public inputs with no symmetry to hide a transpose, a swapped product or a sign: a tilted axis, every
#: entry of its rotation different (the hidden cases use others of the kind).
_TILTED_AXIS = np.array([1.0, -2.0, 0.5])
_TILTED = geo.axis_angle_to_matrix(_TILTED_AXIS, 2.1)
_GENERAL = geo.euler_to_matrix(np.radians([72.0, 45.0, 60.0]), "ZYX")  # the lecture's example
#: A rotation whose Euler angles, in most sequences, have cosines of either sign (atan2, not atan, shows).
_WIDE = geo.euler_to_matrix([2.5, -0.6, -2.2], "ZYX")
#: Unit axes close to x, y and z: at large angles each makes another diagonal entry of R the largest.
_NEAR_AXES = {"x": np.array([0.9, 0.3, -0.3]), "y": np.array([0.2, -0.95, 0.25]), "z": np.array([-0.3, 0.2, 0.93])}


def _elementary_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    for angle in (np.pi / 2, 0.3, -2.4):
        yield CaseRow(f"angle {angle:.4f}", (angle,), public=True)
    for angle, tag, label in ((0.0, "zero", "angle 0"), (np.pi, "pi", "angle pi"), (-np.pi / 2, "negative", "negative angle"),
                              (2 * np.pi + 0.3, "wrap", "angle beyond 2 pi"), (1e-9, "small", "angle 1e-9")):
        yield CaseRow(label, (angle,), tags=(tag,))


def _elementary_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random angle {i}", (geo.random_angle(rng),))


def _scale_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("uniform 2", (2.0,), public=True)
    yield CaseRow("per-axis [1, 2, 3]", (np.array([1.0, 2.0, 3.0]),), public=True)
    yield CaseRow("negative per-axis", (np.array([-1.0, 0.5, 2.0]),), tags=("negative",))
    yield CaseRow("zero", (0.0,), tags=("zero",))


def _scale_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n // 2):
        yield CaseRow(f"random uniform {i}", (float(rng.uniform(-3, 3)),))
        yield CaseRow(f"random per-axis {i}", (rng.uniform(-3, 3, size=3),))


_SHEARS = ("hxy", "hxz", "hyx", "hyz", "hzx", "hzy")


def _shear_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("hxy=0.5", (), {"hxy": 0.5}, public=True)
    yield CaseRow("all six shears, each different", (), {"hxy": 0.5, "hxz": -0.3, "hyx": 0.7, "hyz": 1.1, "hzx": -0.9,
                                                         "hzy": 0.2}, public=True)
    yield CaseRow("no shear: the identity", (), public=True, tags=("zero",))
    yield CaseRow("no shear", (), tags=("zero",))
    for name in _SHEARS:
        yield CaseRow(f"only {name}", (), {name: 0.7}, tags=("single",))


def _shear_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        chosen = [m for m in _SHEARS if rng.random() < 0.5] or ["hzy"]
        yield CaseRow(f"random {i}", (), {m: float(rng.uniform(-2, 2)) for m in chosen})


def _is_rotation_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("a rotation", (geo.euler_to_matrix([0.3, 1.2, 0.0], "XYZ"),), public=True)
    yield CaseRow("a reflection", (np.diag([1.0, 1.0, -1.0]),), public=True)
    yield CaseRow("a rotation with a mirrored column (det -1)", (_TILTED @ np.diag([1.0, -1.0, 1.0]),), public=True,
                  tags=("reflection",))
    yield CaseRow("scaled by 1.5", (1.5 * _TILTED,), public=True)
    yield CaseRow("a shear", (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),), public=True)
    yield CaseRow("a rotation, every entry off by 1e-9 (within tol)", (_TILTED + 1e-9,), public=True, tags=("tolerance",))
    yield CaseRow("a rotation, every entry off by 1e-3 (beyond tol)", (_TILTED + 1e-3,), public=True, tags=("tolerance",))
    yield CaseRow("every entry off by 1e-3 with tol=1e-2", (_TILTED + 1e-3,), {"tol": 1e-2}, public=True,
                  tags=("tolerance",))
    yield CaseRow("R^T R = I within tol, det 1 + 3e-6", (_TILTED * (1 + 1e-6),), {"tol": 2.5e-6}, public=True,
                  tags=("tolerance",))
    yield CaseRow("identity", (np.eye(3),))
    yield CaseRow("scaled by 2", (2.0 * np.eye(3),))
    yield CaseRow("rotation with a mirrored column", (geo.random_rotation(rng) @ np.diag([1.0, -1.0, 1.0]),),
                  tags=("reflection",))
    yield CaseRow("rotation off by 1e-9", (geo.random_rotation(rng) + 1e-9,), tags=("tolerance",))
    yield CaseRow("rotation off by 1e-3", (geo.random_rotation(rng) + 1e-3,), tags=("tolerance",))
    yield CaseRow("off by 1e-3 with tol=1e-2", (geo.random_rotation(rng) + 1e-3,), {"tol": 1e-2}, tags=("tolerance",))
    yield CaseRow("a shear", (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),))


def _is_rotation_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n // 2):
        yield CaseRow(f"random rotation {i}", (geo.random_rotation(rng),))
        yield CaseRow(f"random matrix {i}", (rng.normal(size=(3, 3)),))


def _euler_to_matrix_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("lecture example ZYX (72°, 45°, 60°)", (np.radians([72.0, 45.0, 60.0]), "ZYX"), public=True)
    yield CaseRow("extrinsic xyz", (np.array([0.1, 0.2, 0.3]), "xyz"), public=True)
    for order in ("YXZ", "zxy", "XZX", "yzy"):
        yield CaseRow(f"{order} (0.7, -1.2, 2.3)", (np.array([0.7, -1.2, 2.3]), order), public=True)
    yield CaseRow("gimbal lock ZYX", (np.array([0.4, np.pi / 2, -0.7]), "ZYX"), tags=("gimbal",))
    for order in families.ALL_ORDERS:
        yield CaseRow(f"gimbal lock angles, {order}", (families.euler_lock_angles(order), order), tags=("family", "gimbal"))


def _euler_to_matrix_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for order in ALL_ORDERS:  # every sequence once, whatever n
        kind = "intrinsic" if order.isupper() else "extrinsic"
        yield CaseRow(f"{kind} {order}", (rng.uniform(-np.pi, np.pi, size=3), order), tags=(kind,))


def _snapped(R: np.ndarray) -> np.ndarray:
    """R with entries below 1e-12 set to exactly 0, as gimbal-lock matrices from a rig or a file arrive."""
    R = R.copy()
    R[np.abs(R) < 1e-12] = 0.0
    return R


def _gimbal_angles(order: str, rng: np.random.Generator) -> np.ndarray:
    proper = order[0].lower() == order[2].lower()
    middle = rng.choice([0.0, np.pi]) if proper else rng.choice([np.pi / 2, -np.pi / 2])
    return np.array([geo.random_angle(rng), middle, geo.random_angle(rng)])


_GIMBAL_ORDERS = ("ZYX", "XYZ", "zyx", "ZXZ", "zyz", "YXY")


def _matrix_to_euler_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("lecture example ZYX", (geo.euler_to_matrix(np.radians([72.0, 45.0, 60.0]), "ZYX"), "ZYX"), public=True)
    yield CaseRow("gimbal lock ZYX (pitch 90°)", (geo.euler_to_matrix([0.3, np.pi / 2, 0.5], "ZYX"), "ZYX"), public=True,
                  tags=("gimbal",))
    yield CaseRow("gimbal lock ZXZ (middle angle 0)", (geo.euler_to_matrix([0.3, 0.0, 0.5], "ZXZ"), "ZXZ"), public=True,
                  tags=("gimbal",))
    yield CaseRow("gimbal lock extrinsic xyz (pitch -90°)", (geo.euler_to_matrix([0.3, -np.pi / 2, 0.5], "xyz"), "xyz"),
                  public=True, tags=("gimbal",))
    for order in ALL_ORDERS:  # every sequence on two rotations: each index and sign of the general formulas shows
        yield CaseRow(f"the lecture's example in {order}", (_GENERAL, order), public=True)
        yield CaseRow(f"outer angles beyond 90°, in {order}", (_WIDE, order), public=True)
    for order in ("ZYX", "yxz", "XZX", "zyz"):
        proper = order[0].lower() == order[2].lower()
        for outer in ((2.2, 0.9), (2.2, -0.9)):  # the first angle at lock, a + c or a - c, beyond 90° in one of them
            R = families.euler_matrix(families.euler_lock_angles(order, 0.0, -1 if proper else 1, outer), order)
            yield CaseRow(f"gimbal lock {order}, outer angles {outer}, built from angles (rounding noise)", (R, order),
                          public=True, tags=("gimbal",))
        for distance in (1e-9, 1e-13):  # at 1e-13 atan2 of the tiny entries is noise: the lock test needs a tolerance
            near = families.euler_matrix(families.euler_lock_angles(order, distance, 1, (0.4, 1.1)), order)
            yield CaseRow(f"near gimbal lock ({distance:g}), {order}", (near, order), public=True, tags=("near_gimbal",))
    # Their angles come from a generator of their own (CASES_VERSION 1: the fixed generator's draws after one
    # rotation per sequence), so that the random part of the grading stream is drawn first, as it was.
    locked = np.random.default_rng(FIXED_SEED)
    for _ in ALL_ORDERS:
        geo.random_rotation(locked)
    for order in _GIMBAL_ORDERS:
        R = _snapped(geo.euler_to_matrix(_gimbal_angles(order, locked), order))
        yield CaseRow(f"gimbal lock {order}", (R, order), tags=("gimbal",))
    yield CaseRow("identity XYZ", (np.eye(3), "XYZ"), tags=("identity",))
    yield from families.euler_lock()


def _matrix_to_euler_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for order in ALL_ORDERS:  # every sequence once, whatever n
        kind = "intrinsic" if order.isupper() else "extrinsic"
        yield CaseRow(f"{kind} {order}", (geo.random_rotation(rng), order), tags=(kind,))
    for order in _GIMBAL_ORDERS:  # the grading stream goes on where the gimbal rows' draws left it (CASES_VERSION 1)
        _gimbal_angles(order, rng)


def _skew_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("v = [1, 2, 3]", (np.array([1.0, 2.0, 3.0]),), public=True)
    yield CaseRow("v = [-0.5, 1.5, -2.5]", (np.array([-0.5, 1.5, -2.5]),), public=True)
    yield CaseRow("zero", (np.zeros(3),), tags=("zero",))


def _normals(size: int) -> RandomRows:
    """Random rows of one standard normal array of ``size``."""
    def generate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
        for i in range(n):
            yield CaseRow(f"random {i}", (rng.normal(size=size),))
    return generate


def _axis_angle_to_matrix_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("z axis, 0.7", (np.array([0.0, 0.0, 1.0]), 0.7), public=True)
    yield CaseRow("non-unit z axis", (np.array([0.0, 0.0, 2.0]), 0.7), public=True, tags=("nonunit",))
    yield CaseRow("a tilted non-unit axis, 2.1", (_TILTED_AXIS, 2.1), public=True, tags=("nonunit",))
    yield CaseRow("a tilted axis, negative angle", (np.array([-0.3, 0.5, -0.8]), -1.3), public=True, tags=("negative",))
    yield CaseRow("zero axis: ValueError", (np.zeros(3), 0.5), public=True, tags=("invalid",))
    yield CaseRow("angle 0", (geo.random_unit(rng), 0.0), tags=("zero",))
    yield CaseRow("angle pi", (geo.random_unit(rng), np.pi), tags=("pi",))
    yield CaseRow("negative angle", (geo.random_unit(rng), -1.1), tags=("negative",))
    yield CaseRow("zero axis", (np.zeros(3), 0.5), tags=("invalid",))
    yield from families.axis_angle_family()


def _axis_angle_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    """Axes of any length (0.2 to 5) with an angle: the normalization is the function's."""
    for i in range(n):
        axis = geo.random_unit(rng) * rng.uniform(0.2, 5.0)
        yield CaseRow(f"random {i}", (axis, geo.random_angle(rng)), tags=("nonunit",))


def _rotation_inputs(rng: np.random.Generator) -> Iterator[CaseRow]:
    """Rotation matrices covering the hard spots of matrix -> axis-angle / rotvec / quaternion."""
    yield from families.rotation_edges()
    yield CaseRow("small angle 1e-8", (geo.axis_angle_to_matrix(geo.random_unit(rng), 1e-8),), tags=("small",))
    for axis in (np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.array([1.0, 1.0, 0.0]), geo.random_unit(rng)):
        yield CaseRow(f"angle pi about {families.axis_kind(axis)}", (geo.axis_angle_to_matrix(axis, np.pi),), tags=("pi",))
    for i in range(2):
        yield CaseRow(f"angle pi - 1e-6 #{i}", (geo.axis_angle_to_matrix(geo.random_unit(rng), np.pi - 1e-6),),
                      tags=("near_pi",))


def _random_rotations(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", (geo.random_rotation(rng),))


def _matrix_to_axis_angle_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("lecture example Rz(72°)Ry(45°)Rx(60°)", (geo.euler_to_matrix(np.radians([72.0, 45.0, 60.0]), "ZYX"),),
                  public=True)
    yield CaseRow("angle pi about [1, 1, 0]", (geo.axis_angle_to_matrix([1.0, 1.0, 0.0], np.pi),), public=True,
                  tags=("pi",))
    yield from _public_rotations()
    yield from _rotation_inputs(rng)


def _public_rotations() -> Iterator[CaseRow]:
    """Public rotations for matrix -> axis-angle / rotation vector: each branch of the robust method."""
    yield CaseRow("identity", (np.eye(3),), public=True, tags=("identity",))
    yield CaseRow("angle 1e-6 about a tilted axis", (geo.axis_angle_to_matrix(_TILTED_AXIS, 1e-6),), public=True,
                  tags=("small",))
    yield CaseRow("angle 2.1 about a tilted axis", (_TILTED,), public=True)
    yield CaseRow("angle pi about a tilted axis with negative components",
                  (geo.axis_angle_to_matrix([-0.3, 0.5, -0.8], np.pi),), public=True, tags=("pi",))
    yield CaseRow("angle pi - 1e-6 about a tilted axis", (geo.axis_angle_to_matrix([0.6, -0.48, 0.64], np.pi - 1e-6),),
                  public=True, tags=("near_pi",))
    yield CaseRow("angle pi about an axis with a zero component", (families.axis_angle_matrix([1.0, -1.0, 0.0], np.pi),),
                  public=True, tags=("pi",))
    yield CaseRow("angle pi - 1e-9 about an axis with a zero component",
                  (families.axis_angle_matrix([0.0, 1.0, -1.0], np.pi - 1e-9),), public=True, tags=("near_pi",))
    noise = np.array([[0.3, -1.1, 0.4], [0.9, 0.2, -0.6], [-0.5, 0.7, 1.3]])
    yield CaseRow("angle pi with rounding noise (1e-13), about an axis with a zero component",
                  (families.axis_angle_matrix([-1.0, 0.0, 1.0], np.pi) + 1e-13 * noise,), public=True, tags=("pi",))
    for near, axis in _NEAR_AXES.items():
        yield CaseRow(f"angle 2.8 about an axis near {near}", (geo.axis_angle_to_matrix(axis, 2.8),), public=True,
                      tags=("large_angle",))


def _rotvec_to_matrix_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("0.7 about z", (np.array([0.0, 0.0, 0.7]),), public=True)
    yield CaseRow("norm 2.1 along a tilted axis", (2.1 * _TILTED_AXIS / np.linalg.norm(_TILTED_AXIS),), public=True)
    yield CaseRow("zero: the identity", (np.zeros(3),), public=True, tags=("zero",))
    yield CaseRow("norm 1e-9 along a tilted axis", (1e-9 * _TILTED_AXIS / np.linalg.norm(_TILTED_AXIS),), public=True,
                  tags=("small",))
    yield CaseRow("zero", (np.zeros(3),), tags=("zero",))
    yield CaseRow("norm pi", (np.pi * geo.random_unit(rng),), tags=("pi",))
    yield CaseRow("norm 1e-9", (1e-9 * geo.random_unit(rng),), tags=("small",))
    for axis in families.PI_AXES[::2]:
        u = np.array(axis) / np.linalg.norm(axis)
        for norm, tag, size in ((np.pi, "pi", "pi"), (np.pi - 1e-6, "near_pi", "pi - 1e-6")):
            yield CaseRow(f"norm {size} along {families.axis_kind(axis)}", (norm * u,), tags=("family", tag))


def _rotvec_to_matrix_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", (geo.random_unit(rng) * rng.uniform(0.0, np.pi),))


def _matrix_to_rotvec_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("0.7 about z", (geo.elementary("z", 0.7),), public=True)
    yield from _public_rotations()
    yield from _rotation_inputs(rng)


def _matrix_to_sixd_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("XYZ (0.4, -1.1, 2.0)", (geo.euler_to_matrix([0.4, -1.1, 2.0], "XYZ"),), public=True)
    yield CaseRow("2.1 about a tilted axis", (_TILTED,), public=True)
    yield CaseRow("identity", (np.eye(3),), tags=("identity",))


def _sixd_to_matrix_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("[2, 0, 0, 1, 1, 0]", (np.array([2.0, 0.0, 0.0, 1.0, 1.0, 0.0]),), public=True, tags=("nonunit",))
    yield CaseRow("two tilted columns, not unit, not orthogonal", (np.array([1.0, -2.0, 0.5, 0.3, 1.5, -1.0]),),
                  public=True, tags=("nonunit",))
    yield CaseRow("orthonormal columns", (np.concatenate([_TILTED[:, 0], _TILTED[:, 1]]),), public=True,
                  tags=("orthonormal",))
    a = _TILTED_AXIS / np.linalg.norm(_TILTED_AXIS)
    yield CaseRow("columns 1e-6 from parallel", (np.concatenate([2.0 * a, -a + 1e-6 * _TILTED[:, 1]]),), public=True,
                  tags=("nonunit",))
    for i in range(3):
        R = geo.random_rotation(rng)
        yield CaseRow(f"orthonormal columns {i}", (np.concatenate([R[:, 0], R[:, 1]]),), tags=("orthonormal",))
    yield from families.sixd_edges()


def _sixd_to_matrix_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random 6-vector {i}", (rng.normal(size=6) * rng.uniform(0.2, 4.0),), tags=("nonunit",))


def _decompose_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("shear hxy=0.8", (np.array([[1.0, 0.0, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]]),), public=True)
    yield CaseRow("diag(1, 2, -3)", (np.diag([1.0, 2.0, -3.0]),), public=True, tags=("negative_det",))
    general = np.array([[0.8, -1.2, 0.3], [0.5, 0.9, -1.4], [-0.7, 0.2, 1.1]])
    yield CaseRow("a general matrix (det > 0)", (general,), public=True)
    yield CaseRow("a general matrix with det < 0", (general @ np.diag([1.0, 1.0, -1.0]),), public=True,
                  tags=("negative_det",))
    yield CaseRow("a rotation times 3: all singular values equal", (3.0 * _TILTED,), public=True)
    yield CaseRow("two equal singular values, det < 0", (_TILTED @ np.diag([1.5, 1.5, -0.5]) @ _GENERAL,), public=True,
                  tags=("negative_det",))
    yield CaseRow("a rotation", (geo.random_rotation(rng),))
    yield CaseRow("a reflection", (geo.random_rotation(rng) @ np.diag([1.0, 1.0, -1.0]),), tags=("negative_det",))
    yield from families.decompose_edges()


def _decompose_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        M = rng.normal(size=(3, 3))
        yield CaseRow(f"random {i}", (M,), tags=("negative_det",) if np.linalg.det(M) < 0 else ())


_ELEMENTARY = CaseGenerator(_elementary_fixed, _elementary_random)

CASES = {
    "rot_x": _ELEMENTARY, "rot_y": _ELEMENTARY, "rot_z": _ELEMENTARY,
    "scale_matrix": CaseGenerator(_scale_fixed, _scale_random), "shear_matrix": CaseGenerator(_shear_fixed, _shear_random),
    "is_rotation_matrix": CaseGenerator(_is_rotation_fixed, _is_rotation_random),
    "euler_to_matrix": CaseGenerator(_euler_to_matrix_fixed, _euler_to_matrix_random),
    "matrix_to_euler": CaseGenerator(_matrix_to_euler_fixed, _matrix_to_euler_random),
    "skew": CaseGenerator(_skew_fixed, _normals(3)),
    "axis_angle_to_matrix": CaseGenerator(_axis_angle_to_matrix_fixed, _axis_angle_random),
    "matrix_to_axis_angle": CaseGenerator(_matrix_to_axis_angle_fixed, _random_rotations),
    "rotvec_to_matrix": CaseGenerator(_rotvec_to_matrix_fixed, _rotvec_to_matrix_random),
    "matrix_to_rotvec": CaseGenerator(_matrix_to_rotvec_fixed, _random_rotations),
    "matrix_to_sixd": CaseGenerator(_matrix_to_sixd_fixed, _random_rotations),
    "sixd_to_matrix": CaseGenerator(_sixd_to_matrix_fixed, _sixd_to_matrix_random),
    "decompose_linear": CaseGenerator(_decompose_fixed, _decompose_random),
}


# --- misconceptions -------------------------------------------------------------------------------

def _rodrigues_raw(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula with the axis used as given (not normalized)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def _angle_variants(make: Callable[[float], Any], angle: float) -> Variants:
    yield "negative_angle", make(-angle)
    yield "degrees", make(np.radians(angle))
    yield "degrees", make(np.degrees(angle))


def _wrong_rot_variants(axis: str) -> Callable[[Case, Any], Variants]:
    def variants(case: Case, expected: Any) -> Variants:
        yield from _angle_variants(lambda a: geo.elementary(axis, a), float(case.args[0]))
    return variants


def _wrong_transposed(case: Case, expected: Any) -> Variants:
    yield "transposed", np.asarray(expected).T


def _wrong_sixd(case: Case, expected: Any) -> Variants:
    R = np.asarray(case.args[0], dtype=float)
    yield "transposed", np.concatenate([R[0], R[1]])  # the first two rows


def _wrong_euler_to_matrix(case: Case, expected: Any) -> Variants:
    angles, order = case.args
    yield "intrinsic_extrinsic", geo.euler_to_matrix(angles, order.swapcase())
    yield "transposed", np.asarray(expected).T
    yield "degrees", geo.euler_to_matrix(np.radians(angles), order)
    for axis in "xyz":  # built on an elementary rotation whose sine has the wrong sign
        flipped = [-a if letter.lower() == axis else a for a, letter in zip(angles, order)]
        if axis in order.lower():
            yield "negative_angle", geo.euler_to_matrix(flipped, order)


def _wrong_axis_angle_to_matrix(case: Case, expected: Any) -> Variants:
    axis, angle = np.asarray(case.args[0], dtype=float), float(case.args[1])
    if np.linalg.norm(axis) > 0:
        yield "axis_not_normalized", _rodrigues_raw(axis, angle)
        yield from _angle_variants(lambda a: geo.axis_angle_to_matrix(axis, a), angle)
        yield "half_angle", geo.axis_angle_to_matrix(axis, angle / 2)
        yield "half_angle", geo.axis_angle_to_matrix(axis, 2 * angle)


def _euler_shape(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """Angles that are right for the other convention, in degrees, or gimbal lock left unhandled."""
    if "gimbal" in case.tags and np.shape(received) == (3,):
        R = np.asarray(case.args[0], dtype=float)
        near_one = np.abs(np.abs(R) - 1.0) < 1e-12
        # at lock with rounding noise (no entry exactly +-1): a lock test for exact equality misses it
        return "gimbal_exact_test" if near_one.any() and not np.all(np.abs(R[near_one]) == 1.0) else "gimbal_lock"
    if close(np.shape(received), (3,), 0):
        R, order = case.args
        if close(geo.euler_to_matrix(received, order.swapcase()), R, 1e-6):
            return "intrinsic_extrinsic"
        if np.all(np.isfinite(received)) and close(geo.euler_to_matrix(np.radians(received), order), R, 1e-6):
            return "degrees"
    return None


def _sixd_shape(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The right directions with columns that are not unit."""
    if close(np.shape(received), (3, 3), 0):
        r = np.asarray(received, dtype=float)
        norms = np.linalg.norm(r, axis=0)
        if np.all(norms > 0) and np.abs(norms - 1).max() > 1e-6 and close(r / norms, expected, 1e-6):
            return "not_normalized"
    return None


DETECTORS = {
    "rot_x": (from_variants(_wrong_rot_variants("x")),), "rot_y": (from_variants(_wrong_rot_variants("y")),),
    "rot_z": (from_variants(_wrong_rot_variants("z")),),
    "euler_to_matrix": (from_variants(_wrong_euler_to_matrix),), "matrix_to_euler": (_euler_shape,),
    "axis_angle_to_matrix": (from_variants(_wrong_axis_angle_to_matrix),),
    "matrix_to_axis_angle": (axis_angle_shape,), "rotvec_to_matrix": (from_variants(_wrong_transposed),),
    "sixd_to_matrix": (_sixd_shape,), "skew": (from_variants(_wrong_transposed),),
    "shear_matrix": (from_variants(_wrong_transposed),), "matrix_to_sixd": (from_variants(_wrong_sixd),),
}


# --- independent answers: scipy's Rotation, QR for Gram-Schmidt -------------------------------------

def _shear(**h: float) -> np.ndarray:
    M = np.eye(3)
    for name, value in h.items():  # h_ab: the a coordinate adds to the b coordinate
        M["xyz".index(name[2]), "xyz".index(name[1])] = value
    return M


def _is_rotation(R: Any, tol: float = 1e-6) -> bool:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    # Written apart from the master's: the Gram matrix from column dot products, det as a triple product.
    columns = R.T
    gram = np.array([[float(np.dot(a, b)) for b in columns] for a in columns])
    triple = float(np.dot(columns[0], np.cross(columns[1], columns[2])))
    return bool(np.max(np.abs(gram - np.eye(3))) <= tol and abs(triple - 1.0) <= tol)


def _sixd(x: Any) -> np.ndarray | Raised:
    x = np.asarray(x, dtype=float)
    if not np.linalg.norm(x[:3]) > 1e-12:
        return invalid("zero first column")
    Q, T = np.linalg.qr(np.column_stack([x[:3], x[3:]]))
    if not abs(T[1, 1]) > 1e-12:
        return invalid("parallel columns")
    Q = Q * np.sign(np.diag(T))  # Gram-Schmidt keeps each column's direction: positive diagonal
    return np.column_stack([Q, np.cross(Q[:, 0], Q[:, 1])])


def _elementary(axis: str) -> Callable[[float], np.ndarray]:
    return lambda angle: rotation().from_euler(axis, angle).as_matrix()


def _axis_angle_matrix(axis: Any, angle: float) -> np.ndarray | Raised:
    u = unit_or_invalid(axis, "zero axis")
    return u if isinstance(u, Raised) else rotvec_matrix(u * angle)


INDEPENDENT = answers({
    "rot_x": _elementary("x"), "rot_y": _elementary("y"), "rot_z": _elementary("z"),
    "scale_matrix": lambda s: np.eye(3) * np.asarray(s, dtype=float),
    "shear_matrix": _shear, "is_rotation_matrix": _is_rotation,
    "euler_to_matrix": lambda angles, order: rotation().from_euler(order, angles).as_matrix(),
    "matrix_to_euler": lambda R, order: rotation().from_matrix(R).as_euler(order),
    "skew": lambda v: np.column_stack([np.cross(v, e) for e in np.eye(3)]),
    "axis_angle_to_matrix": _axis_angle_matrix,
    "matrix_to_axis_angle": lambda R: rotvec_axis_angle(rotation().from_matrix(R).as_rotvec()),
    "rotvec_to_matrix": rotvec_matrix,
    "matrix_to_rotvec": lambda R: rotation().from_matrix(R).as_rotvec(),
    "matrix_to_sixd": lambda R: np.asarray(R, dtype=float).T[:2].reshape(6),
    "sixd_to_matrix": _sixd,
    "decompose_linear": lambda M: None,  # judged by M == R1 diag(s) R2 alone
})


MISCONCEPTIONS = hints("transposed", "intrinsic_extrinsic", "degrees", "half_angle", "negative_angle",
                       "axis_not_normalized", "not_normalized", "axis_angle_range", "axis_flipped", "gimbal_lock",
                       "gimbal_exact_test", "pi_axis_sign")

NOTEBOOK = NotebookModule(
    cases=CASES, detectors=DETECTORS, function_hints=function_hints(MISCONCEPTIONS, CASES), independent=INDEPENDENT,
    misconceptions=MISCONCEPTIONS)
