"""Course module of 01_rotations: case generators and misconception detectors, by function name.

Generators yield ``(label, args, kwargs, public, tags)`` rows (see ``judge/cases.py``); public cases
are fixed, hidden ones drawn from the grading seed's generator plus fixed edge cases (gimbal lock,
angles 0 and pi, trace near -1). Conventions: column vectors, active rotations, radians; Euler
sequences named as in scipy (uppercase intrinsic, lowercase extrinsic).
"""
from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..judge.cases import Case, CaseContext, Row
from ..judge.diagnose import Variants, close, from_variants
from ..rubric import FunctionRubric
from . import families
from . import geometry as geo
from .forbidden import FORBIDDEN_NAMES as FORBIDDEN_NAMES  # the course's default for the rubric
from .misconceptions import FUNCTION_HINTS, axis_angle_shape, hints

__all__ = ["CASES", "DETECTORS", "MISCONCEPTIONS", "FUNCTION_HINTS", "EULER_ORDERS", "ALL_ORDERS"]

EULER_ORDERS = (*("".join(p) for p in itertools.permutations("XYZ")), "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
ALL_ORDERS = EULER_ORDERS + tuple(o.lower() for o in EULER_ORDERS)


# --- case generators ------------------------------------------------------------------------------

def _elementary_rotation(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    for angle in (np.pi / 2, 0.3):
        yield f"angle {angle:.4f}", (angle,), {}, True, ()
    for angle, tag, label in ((0.0, "zero", "angle 0"), (np.pi, "pi", "angle pi"), (-np.pi / 2, "negative", "negative angle"),
                              (2 * np.pi + 0.3, "wrap", "angle beyond 2 pi"), (1e-9, "small", "angle 1e-9")):
        yield label, (angle,), {}, False, (tag,)
    for i in range(n):
        yield f"random angle {i}", (geo.random_angle(rng),), {}, False, ("random",)


def _scale_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "uniform 2", (2.0,), {}, True, ()
    yield "per-axis [1, 2, 3]", (np.array([1.0, 2.0, 3.0]),), {}, True, ()
    yield "negative per-axis", (np.array([-1.0, 0.5, 2.0]),), {}, False, ("negative",)
    yield "zero", (0.0,), {}, False, ("zero",)
    for i in range(n // 2):
        yield f"random uniform {i}", (float(rng.uniform(-3, 3)),), {}, False, ("random",)
        yield f"random per-axis {i}", (rng.uniform(-3, 3, size=3),), {}, False, ("random",)


def _shear_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    names = ("hxy", "hxz", "hyx", "hyz", "hzx", "hzy")
    yield "hxy=0.5", (), {"hxy": 0.5}, True, ()
    yield "no shear", (), {}, False, ("zero",)
    for name in names:
        yield f"only {name}", (), {name: 0.7}, False, ("single",)
    for i in range(n):
        chosen = [m for m in names if rng.random() < 0.5] or ["hzy"]
        yield f"random {i}", (), {m: float(rng.uniform(-2, 2)) for m in chosen}, False, ("random",)


def _is_rotation_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "a rotation", (geo.euler_to_matrix([0.3, 1.2, 0.0], "XYZ"),), {}, True, ()
    yield "a reflection", (np.diag([1.0, 1.0, -1.0]),), {}, True, ()
    yield "identity", (np.eye(3),), {}, False, ()
    yield "scaled by 2", (2.0 * np.eye(3),), {}, False, ()
    yield "rotation with a mirrored column", (geo.random_rotation(rng) @ np.diag([1.0, -1.0, 1.0]),), {}, False, ("reflection",)
    yield "rotation off by 1e-9", (geo.random_rotation(rng) + 1e-9,), {}, False, ("tolerance",)
    yield "rotation off by 1e-3", (geo.random_rotation(rng) + 1e-3,), {}, False, ("tolerance",)
    yield "off by 1e-3 with tol=1e-2", (geo.random_rotation(rng) + 1e-3,), {"tol": 1e-2}, False, ("tolerance",)
    yield "a shear", (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),), {}, False, ()
    for i in range(n // 2):
        yield f"random rotation {i}", (geo.random_rotation(rng),), {}, False, ("random",)
        yield f"random matrix {i}", (rng.normal(size=(3, 3)),), {}, False, ("random",)


def _euler_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "lecture example ZYX (72°, 45°, 60°)", (np.radians([72.0, 45.0, 60.0]), "ZYX"), {}, True, ()
    yield "extrinsic xyz", (np.array([0.1, 0.2, 0.3]), "xyz"), {}, True, ()
    for order in ALL_ORDERS:
        kind = "intrinsic" if order.isupper() else "extrinsic"
        yield f"{kind} {order}", (rng.uniform(-np.pi, np.pi, size=3), order), {}, False, ("random", kind)
    yield "gimbal lock ZYX", (np.array([0.4, np.pi / 2, -0.7]), "ZYX"), {}, False, ("gimbal",)
    for order in families.ALL_ORDERS:
        yield f"gimbal lock angles, {order}", (families.euler_lock_angles(order), order), {}, False, ("family", "gimbal")


def _snapped(R: np.ndarray) -> np.ndarray:
    """R with entries below 1e-12 set to exactly 0, as gimbal-lock matrices from a rig or a file arrive."""
    R = R.copy()
    R[np.abs(R) < 1e-12] = 0.0
    return R


def _gimbal_angles(order: str, rng: np.random.Generator) -> np.ndarray:
    proper = order[0].lower() == order[2].lower()
    middle = rng.choice([0.0, np.pi]) if proper else rng.choice([np.pi / 2, -np.pi / 2])
    return np.array([geo.random_angle(rng), middle, geo.random_angle(rng)])


def _matrix_to_euler(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "lecture example ZYX", (geo.euler_to_matrix(np.radians([72.0, 45.0, 60.0]), "ZYX"), "ZYX"), {}, True, ()
    yield "gimbal lock ZYX (pitch 90°)", (geo.euler_to_matrix([0.3, np.pi / 2, 0.5], "ZYX"), "ZYX"), {}, True, ("gimbal",)
    yield "gimbal lock ZXZ (middle angle 0)", (geo.euler_to_matrix([0.3, 0.0, 0.5], "ZXZ"), "ZXZ"), {}, True, ("gimbal",)
    yield "gimbal lock extrinsic xyz (pitch -90°)", (geo.euler_to_matrix([0.3, -np.pi / 2, 0.5], "xyz"), "xyz"), {}, True, (
        "gimbal",)
    for order in ALL_ORDERS:
        kind = "intrinsic" if order.isupper() else "extrinsic"
        yield f"{kind} {order}", (geo.random_rotation(rng), order), {}, False, ("random", kind)
    for order in ("ZYX", "XYZ", "zyx", "ZXZ", "zyz", "YXY"):
        R = _snapped(geo.euler_to_matrix(_gimbal_angles(order, rng), order))
        yield f"gimbal lock {order}", (R, order), {}, False, ("gimbal",)
    yield "identity XYZ", (np.eye(3), "XYZ"), {}, False, ("identity",)
    yield from families.euler_lock()


def _skew(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "v = [1, 2, 3]", (np.array([1.0, 2.0, 3.0]),), {}, True, ()
    yield "zero", (np.zeros(3),), {}, False, ("zero",)
    for i in range(n):
        yield f"random {i}", (rng.normal(size=3),), {}, False, ("random",)


def _axis_angle_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "z axis, 0.7", (np.array([0.0, 0.0, 1.0]), 0.7), {}, True, ()
    yield "non-unit z axis", (np.array([0.0, 0.0, 2.0]), 0.7), {}, True, ("nonunit",)
    yield "angle 0", (geo.random_unit(rng), 0.0), {}, False, ("zero",)
    yield "angle pi", (geo.random_unit(rng), np.pi), {}, False, ("pi",)
    yield "negative angle", (geo.random_unit(rng), -1.1), {}, False, ("negative",)
    yield "zero axis", (np.zeros(3), 0.5), {}, False, ("invalid",)
    yield from families.axis_angle_family()
    for i in range(n):
        axis = geo.random_unit(rng) * rng.uniform(0.2, 5.0)
        yield f"random {i}", (axis, geo.random_angle(rng)), {}, False, ("random", "nonunit")


def _rotation_inputs(rng: np.random.Generator, n: int) -> Iterator[Row]:
    """Rotation matrices covering the hard spots of matrix -> axis-angle / rotvec / quaternion."""
    yield from families.rotation_edges()
    yield "small angle 1e-8", (geo.axis_angle_to_matrix(geo.random_unit(rng), 1e-8),), {}, False, ("small",)
    for axis in (np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.array([1.0, 1.0, 0.0]), geo.random_unit(rng)):
        yield f"angle pi about {families.axis_kind(axis)}", (geo.axis_angle_to_matrix(axis, np.pi),), {}, False, ("pi",)
    for i in range(2):
        yield f"angle pi - 1e-6 #{i}", (geo.axis_angle_to_matrix(geo.random_unit(rng), np.pi - 1e-6),), {}, False, ("near_pi",)
    for i in range(n):
        yield f"random {i}", (geo.random_rotation(rng),), {}, False, ("random",)


def _matrix_to_axis_angle(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "lecture example Rz(72°)Ry(45°)Rx(60°)", (geo.euler_to_matrix(np.radians([72.0, 45.0, 60.0]), "ZYX"),), {}, True, ()
    yield "angle pi about [1, 1, 0]", (geo.axis_angle_to_matrix([1.0, 1.0, 0.0], np.pi),), {}, True, ("pi",)
    yield from _rotation_inputs(rng, n)


def _rotvec_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "0.7 about z", (np.array([0.0, 0.0, 0.7]),), {}, True, ()
    yield "zero", (np.zeros(3),), {}, False, ("zero",)
    yield "norm pi", (np.pi * geo.random_unit(rng),), {}, False, ("pi",)
    yield "norm 1e-9", (1e-9 * geo.random_unit(rng),), {}, False, ("small",)
    for axis in families.PI_AXES[::2]:
        u = np.array(axis) / np.linalg.norm(axis)
        for norm, tag, size in ((np.pi, "pi", "pi"), (np.pi - 1e-6, "near_pi", "pi - 1e-6")):
            yield f"norm {size} along {families.axis_kind(axis)}", (norm * u,), {}, False, ("family", tag)
    for i in range(n):
        yield f"random {i}", (geo.random_unit(rng) * rng.uniform(0.0, np.pi),), {}, False, ("random",)


def _matrix_to_rotvec(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "0.7 about z", (geo.elementary("z", 0.7),), {}, True, ()
    yield from _rotation_inputs(rng, n)


def _matrix_to_sixd(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "XYZ (0.4, -1.1, 2.0)", (geo.euler_to_matrix([0.4, -1.1, 2.0], "XYZ"),), {}, True, ()
    yield "identity", (np.eye(3),), {}, False, ("identity",)
    for i in range(n):
        yield f"random {i}", (geo.random_rotation(rng),), {}, False, ("random",)


def _sixd_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "[2, 0, 0, 1, 1, 0]", (np.array([2.0, 0.0, 0.0, 1.0, 1.0, 0.0]),), {}, True, ("nonunit",)
    for i in range(3):
        R = geo.random_rotation(rng)
        yield f"orthonormal columns {i}", (np.concatenate([R[:, 0], R[:, 1]]),), {}, False, ("orthonormal",)
    yield from families.sixd_edges()
    for i in range(n):
        yield f"random 6-vector {i}", (rng.normal(size=6) * rng.uniform(0.2, 4.0),), {}, False, ("random", "nonunit")


def _decompose_linear(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "shear hxy=0.8", (np.array([[1.0, 0.0, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]]),), {}, True, ()
    yield "diag(1, 2, -3)", (np.diag([1.0, 2.0, -3.0]),), {}, True, ("negative_det",)
    yield "a rotation", (geo.random_rotation(rng),), {}, False, ()
    yield "a reflection", (geo.random_rotation(rng) @ np.diag([1.0, 1.0, -1.0]),), {}, False, ("negative_det",)
    yield from families.decompose_edges()
    for i in range(n):
        M = rng.normal(size=(3, 3))
        tags = ("random", "negative_det") if np.linalg.det(M) < 0 else ("random",)
        yield f"random {i}", (M,), {}, False, tags


CASES = {
    "rot_x": _elementary_rotation, "rot_y": _elementary_rotation, "rot_z": _elementary_rotation,
    "scale_matrix": _scale_matrix, "shear_matrix": _shear_matrix, "is_rotation_matrix": _is_rotation_matrix,
    "euler_to_matrix": _euler_to_matrix, "matrix_to_euler": _matrix_to_euler, "skew": _skew,
    "axis_angle_to_matrix": _axis_angle_to_matrix, "matrix_to_axis_angle": _matrix_to_axis_angle,
    "rotvec_to_matrix": _rotvec_to_matrix, "matrix_to_rotvec": _matrix_to_rotvec,
    "matrix_to_sixd": _matrix_to_sixd, "sixd_to_matrix": _sixd_to_matrix, "decompose_linear": _decompose_linear,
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
    "sixd_to_matrix": (_sixd_shape,),
}

MISCONCEPTIONS = hints("transposed", "intrinsic_extrinsic", "degrees", "half_angle", "negative_angle",
                       "axis_not_normalized", "not_normalized", "axis_angle_range", "axis_flipped", "gimbal_lock",
                       "gimbal_exact_test", "pi_axis_sign")
