"""Test cases: the inputs each graded function is called with.

Public cases are fixed (``kinegrade check`` runs them). Hidden cases are drawn from a
``numpy.random.Generator`` made from the grading seed, plus fixed edge cases (gimbal lock, angles 0
and pi, trace near -1, non-unit and antipodal quaternions, batched points, unseen robots). Each case
carries tags (``gimbal``, ``pi``, ``flip`` ...) that feedback and tests use to tell cases apart.

Conventions as everywhere in the kit: column vectors, active rotations, radians, quaternions
``[w, x, y, z]``.
"""
from __future__ import annotations

import hashlib
import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..course import families
from ..course import geometry as geo
from ..course.robots import (
    ORACLE_ROBOTS,
    STUDENT_ROBOTS,
    SYNTHETIC_ROBOTS,
    RobotLibrary,
    random_configuration,
)

__all__ = ["Case", "CaseContext", "generate_cases", "case_seed", "EULER_ORDERS", "GENERATORS", "CASES_VERSION"]

#: Raise it whenever a generator's output changes for the same seed: kept results then count as stale.
CASES_VERSION = 1

EULER_ORDERS = (*("".join(p) for p in itertools.permutations("XYZ")), "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
ALL_ORDERS = EULER_ORDERS + tuple(o.lower() for o in EULER_ORDERS)


@dataclass(frozen=True)
class Case:
    """One call: ``function(*args, **kwargs)``."""

    function: str
    label: str
    args: tuple[Any, ...]
    kwargs: dict[str, Any] = field(default_factory=dict)
    public: bool = False
    tags: tuple[str, ...] = ()


@dataclass
class CaseContext:
    """What generators need besides randomness: robot models for FK cases."""

    robots: RobotLibrary


def case_seed(seed: int | str, student: str, notebook: str, attempt: str = "") -> int:
    """A 64-bit seed for the random cases from the course seed (or secret), the student id, the notebook
    and, where the LMS names one (Gradescope's submission id), the attempt."""
    text = f"{seed}\x00{student}\x00{notebook}" + (f"\x00{attempt}" if attempt else "")
    digest = hashlib.sha256(text.encode()).digest()
    return int.from_bytes(digest[:8], "little")


# --- random inputs -------------------------------------------------------------------------------

def _angle(rng: np.random.Generator) -> float:
    return float(rng.uniform(-np.pi, np.pi))


def _nonunit_quat(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(size=4) * rng.uniform(0.3, 3.0)


# --- generators: each yields (label, args, kwargs, public, tags) ---------------------------------

Row = tuple[str, tuple[Any, ...], dict[str, Any], bool, tuple[str, ...]]
Generator = Callable[[np.random.Generator, int, CaseContext], Iterator[Row]]


def _elementary_rotation(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    for angle in (np.pi / 2, 0.3):
        yield f"angle {angle:.4f}", (angle,), {}, True, ()
    for angle, tag in ((0.0, "zero"), (np.pi, "pi"), (-np.pi / 2, "negative"), (2 * np.pi + 0.3, "wrap"),
                       (1e-9, "small")):
        yield f"angle {angle:g}", (angle,), {}, False, (tag,)
    for i in range(n):
        yield f"random angle {i}", (_angle(rng),), {}, False, ("random",)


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
    return np.array([_angle(rng), middle, _angle(rng)])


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
    yield from _axis_angle_family()
    for i in range(n):
        axis = geo.random_unit(rng) * rng.uniform(0.2, 5.0)
        yield f"random {i}", (axis, _angle(rng)), {}, False, ("random", "nonunit")


def _axis_angle_family() -> Iterator[Row]:
    for axis in families.PI_AXES[::3]:
        name = np.round(axis, 3).tolist()
        for angle, tag in ((0.0, "zero"), (1e-9, "small"), (np.pi, "pi"), (np.pi - 1e-6, "near_pi")):
            yield f"angle {angle:g} about {name}", (np.array(axis), angle), {}, False, ("family", tag)
    yield "tiny axis (norm 1e-9)", (1e-9 * np.array([0.6, 0.0, -0.8]), 0.5), {}, False, ("family", "nonunit")


def _rotation_inputs(rng: np.random.Generator, n: int) -> Iterator[Row]:
    """Rotation matrices covering the hard spots of matrix -> axis-angle / rotvec / quaternion."""
    yield from families.rotation_edges()
    yield "small angle 1e-8", (geo.axis_angle_to_matrix(geo.random_unit(rng), 1e-8),), {}, False, ("small",)
    for axis in (np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.array([1.0, 1.0, 0.0]), geo.random_unit(rng)):
        yield f"angle pi about {np.round(axis, 3).tolist()}", (geo.axis_angle_to_matrix(axis, np.pi),), {}, False, ("pi",)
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
        for norm, tag in ((np.pi, "pi"), (np.pi - 1e-6, "near_pi")):
            yield f"norm {norm:g} along {np.round(axis, 3).tolist()}", (norm * u,), {}, False, ("family", tag)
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


def _complex_rotate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "[1, 0] by 90°", (np.array([1.0, 0.0]), np.pi / 2), {}, True, ()
    yield "angle 0", (rng.normal(size=2), 0.0), {}, False, ("zero",)
    yield "angle pi", (rng.normal(size=2), np.pi), {}, False, ("pi",)
    yield "negative angle", (rng.normal(size=2), -0.8), {}, False, ("negative",)
    for i in range(n):
        yield f"random {i}", (rng.normal(size=2) * 2, _angle(rng)), {}, False, ("random",)


_BASIS = {"1": [1.0, 0, 0, 0], "i": [0, 1.0, 0, 0], "j": [0, 0, 1.0, 0], "k": [0, 0, 0, 1.0]}


def _quat_mul(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "i j = k", (np.array(_BASIS["i"]), np.array(_BASIS["j"])), {}, True, ("basis",)
    yield "non-unit", (np.array([1.0, 2.0, -1.0, 0.5]), np.array([0.3, -0.2, 2.0, 1.0])), {}, True, ("nonunit",)
    for a, b in (("j", "i"), ("k", "k"), ("j", "k"), ("k", "i")):
        yield f"{a} {b}", (np.array(_BASIS[a]), np.array(_BASIS[b])), {}, False, ("basis",)
    yield "with zero", (np.zeros(4), _nonunit_quat(rng)), {}, False, ("zero",)
    edges = [q for _, q, _ in families.quaternion_edges()]
    for i, (first, second) in enumerate(zip(edges[::3], edges[1::3])):
        yield f"non-unit and tiny-norm quaternions #{i}", (first, second), {}, False, ("family", "nonunit")
    for i in range(n):
        yield f"random non-unit {i}", (_nonunit_quat(rng), _nonunit_quat(rng)), {}, False, ("random", "nonunit")


def _one_quat(public_q: list[float], *, zero_raises: bool = False, unit: bool = False) -> Generator:
    def generate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
        yield f"q = {public_q}", (np.array(public_q),), {}, True, ()
        yield "identity", (np.array([1.0, 0.0, 0.0, 0.0]),), {}, False, ("identity",)
        if zero_raises:
            yield "zero quaternion", (np.zeros(4),), {}, False, ("invalid",)
        for label, q, tags in families.quaternion_edges():
            if not unit or "nonunit" not in tags:
                yield label, (q,), {}, False, tags
        for i in range(n):
            q = geo.random_unit(rng, 4) if unit else _nonunit_quat(rng)
            yield f"random {i}", (q,), {}, False, ("random",) if unit else ("random", "nonunit")
    return generate


def _quat_from_axis_angle(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "90° about z", (np.array([0.0, 0.0, 1.0]), np.pi / 2), {}, True, ()
    yield "angle 0", (geo.random_unit(rng), 0.0), {}, False, ("zero",)
    yield "angle pi", (geo.random_unit(rng), np.pi), {}, False, ("pi",)
    yield "angle 2 pi", (geo.random_unit(rng), 2 * np.pi), {}, False, ("wrap",)
    yield "negative angle", (geo.random_unit(rng), -0.9), {}, False, ("negative",)
    yield "zero axis", (np.zeros(3), 0.5), {}, False, ("invalid",)
    yield from _axis_angle_family()
    for i in range(n):
        yield f"random {i}", (geo.random_unit(rng) * rng.uniform(0.2, 5.0), _angle(rng)), {}, False, ("random", "nonunit")


def _unit_quats(rng: np.random.Generator, n: int) -> Iterator[Row]:
    yield "identity", (np.array([1.0, 0.0, 0.0, 0.0]),), {}, False, ("identity",)
    yield "180° about x", (np.array([0.0, 1.0, 0.0, 0.0]),), {}, False, ("pi",)
    yield "180° about (0.6, 0.8, 0)", (np.array([0.0, 0.6, 0.8, 0.0]),), {}, False, ("pi",)
    for label, q, tags in families.quaternion_edges():
        yield label, (q,), {}, False, tags
    for i in range(n):
        q = geo.random_unit(rng, 4)
        yield f"random {i}", (q if i % 2 else -q,), {}, False, ("random",) if i % 2 else ("random", "negative_w")


def _quat_to_axis_angle(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    yield "-(90° about z)", (-q,), {}, True, ("negative_w",)
    yield from _unit_quats(rng, n)


def _quat_rotate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    yield "90° about z, x axis", (q, np.array([1.0, 0.0, 0.0])), {}, True, ()
    yield "identity", (np.array([1.0, 0, 0, 0]), rng.normal(size=3)), {}, False, ("identity",)
    yield "zero vector", (geo.random_unit(rng, 4), np.zeros(3)), {}, False, ("zero",)
    for label, quat, tags in families.quaternion_edges(scales=(1.0,)):  # the contract: unit quaternions
        yield label, (quat, np.array([0.3, -1.2, 2.0])), {}, False, tags
    for i in range(n):
        yield f"random {i}", (geo.random_unit(rng, 4), rng.normal(size=3)), {}, False, ("random",)


def _quat_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    q = np.array([0.4, -0.2, 0.8, 0.1])
    yield "q = normalize([0.4, -0.2, 0.8, 0.1])", (q / np.linalg.norm(q),), {}, True, ()
    yield from _unit_quats(rng, n)


def _matrix_to_quat(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "180° about (0.6, 0.8, 0): trace -1", (geo.quat_to_matrix(np.array([0.0, 0.6, 0.8, 0.0])),), {}, True, ("pi",)
    for i, axis in enumerate((np.eye(3)[0], np.eye(3)[1], np.eye(3)[2])):
        yield f"180° about {'xyz'[i]}", (geo.axis_angle_to_matrix(axis, np.pi),), {}, False, ("pi",)
    for i in range(3):
        yield f"trace near -1 #{i}", (geo.axis_angle_to_matrix(geo.random_unit(rng), np.pi - 1e-6),), {}, False, ("near_pi",)
    yield "identity", (np.eye(3),), {}, False, ("identity",)
    yield from families.rotation_edges()
    for i in range(n):
        yield f"random {i}", (geo.random_rotation(rng),), {}, False, ("random",)


def _quat_slerp(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    z0 = np.array([1.0, 0.0, 0.0, 0.0])
    z1 = np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])
    yield "about z, t = 0.5", (z0, z1, 0.5), {}, True, ()
    yield "about z, -q1 (shorter arc)", (z0, -z1, 0.5), {}, True, ("flip",)
    q = geo.random_unit(rng, 4)
    yield "equal inputs", (q, q.copy(), 0.3), {}, False, ("equal",)
    yield "nearly equal", (q, _unit_near(q, 1e-9, rng), 0.7), {}, False, ("equal",)
    yield "antipodal (q, -q)", (q, -q, 0.4), {}, False, ("flip", "antipodal")
    yield "nearly antipodal", (q, -_unit_near(q, 1e-6, rng), 0.6), {}, False, ("flip", "antipodal")
    yield "t = 0", (geo.random_unit(rng, 4), geo.random_unit(rng, 4), 0.0), {}, False, ("ends",)
    yield "t = 1", (geo.random_unit(rng, 4), geo.random_unit(rng, 4), 1.0), {}, False, ("ends",)
    yield from families.slerp_edges()
    for i in range(n):
        q0, q1 = geo.random_unit(rng, 4), geo.random_unit(rng, 4)
        tags = ("random", "flip") if q0 @ q1 < 0 else ("random",)
        yield f"random {i}", (q0, q1, float(rng.uniform(0, 1))), {}, False, tags


def _unit_near(q: np.ndarray, eps: float, rng: np.random.Generator) -> np.ndarray:
    p = q + eps * rng.normal(size=4)
    return p / np.linalg.norm(p)


def _transform_inputs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return geo.random_rotation(rng), rng.uniform(-2.0, 2.0, size=3)


def _make_transform(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "Rz(0.5), t = [1, 2, 3]", (geo.elementary("z", 0.5), np.array([1.0, 2.0, 3.0])), {}, True, ()
    for i in range(n):
        yield f"random {i}", _transform_inputs(rng), {}, False, ("random",)


def _homogeneous(R: np.ndarray, t: np.ndarray | list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _invert_transform(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "Rz(0.5), t = [1, 2, 3]", (_homogeneous(geo.elementary("z", 0.5), [1.0, 2.0, 3.0]),), {}, True, ()
    yield "pure translation", (_homogeneous(np.eye(3), rng.normal(size=3)),), {}, False, ("translation",)
    for i in range(n):
        yield f"random {i}", (_homogeneous(*_transform_inputs(rng)),), {}, False, ("random",)


def _transform_points(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    yield "two points", (_homogeneous(geo.elementary("z", 0.5), [1.0, 2.0, 3.0]), points), {}, True, ("batch",)
    yield "one point as (1, 3)", (_homogeneous(*_transform_inputs(rng)), rng.normal(size=(1, 3))), {}, False, ("batch",)
    for _ in range(n):
        size = int(rng.integers(2, 40))
        transform = _homogeneous(*_transform_inputs(rng))
        yield f"random batch of {size}", (transform, rng.normal(size=(size, 3))), {}, False, ("random", "batch")


def _frame_points(public_args: tuple[np.ndarray, ...]) -> Generator:
    def generate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
        yield "public", public_args, {}, True, ("batch",)
        yield "a single point (3,)", (*_transform_inputs(rng), rng.normal(size=3)), {}, False, ("single",)
        for _ in range(n):
            size = int(rng.integers(1, 30))
            tags = ("random", "batch")
            yield f"random batch of {size}", (*_transform_inputs(rng), rng.normal(size=(size, 3))), {}, False, tags
    return generate


def _fk_chain(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    offsets = np.array([[1.0, 0, 0], [1.0, 0, 0], [0.5, 0, 0]])
    rots = np.array([geo.elementary("z", np.pi / 2), geo.elementary("z", -np.pi / 2), np.eye(3)])
    yield "planar L-shape", (offsets, rots), {}, True, ()
    yield "one link", (rng.normal(size=(1, 3)), np.array([geo.random_rotation(rng)])), {}, False, ("single",)
    yield "straight, no rotation", (rng.normal(size=(4, 3)), np.array([np.eye(3)] * 4)), {}, False, ("identity",)
    yield ("half turns about tilted axes", (rng.normal(size=(5, 3)), np.array(
        [geo.axis_angle_to_matrix(np.array(axis), np.pi) for axis in families.PI_AXES[5:10]])), {}, False, ("pi",))
    for _ in range(n):
        links = int(rng.integers(2, 8))
        rotations = np.array([geo.random_rotation(rng) for _ in range(links)])
        yield f"random chain of {links}", (rng.normal(size=(links, 3)), rotations), {}, False, ("random",)


def _forward_kinematics(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    public = np.random.default_rng(0)  # public cases must not depend on the grading seed
    for name in ("double_pendulum", "ur5"):
        tree = ctx.robots.tree(name)
        yield f"{name} (public)", (tree, random_configuration(tree, public)), {}, True, ("shipped",)
    yield from families.fk_edges(ctx.robots)
    robots = [(name, "shipped") for name in STUDENT_ROBOTS] + [(name, "unseen") for name in ORACLE_ROBOTS] + [
        (name, "synthetic") for name in SYNTHETIC_ROBOTS]
    for name, kind in robots:
        tree = ctx.robots.tree(name)
        yield f"{name}", (tree, random_configuration(tree, rng)), {}, False, ("random", kind)
    for i in range(max(0, n - len(robots))):
        name, kind = robots[int(rng.integers(len(robots)))]
        tree = ctx.robots.tree(name)
        yield f"{name} #{i}", (tree, random_configuration(tree, rng)), {}, False, ("random", kind)


GENERATORS: dict[str, Generator] = {
    "rot_x": _elementary_rotation, "rot_y": _elementary_rotation, "rot_z": _elementary_rotation,
    "scale_matrix": _scale_matrix, "shear_matrix": _shear_matrix, "is_rotation_matrix": _is_rotation_matrix,
    "euler_to_matrix": _euler_to_matrix, "matrix_to_euler": _matrix_to_euler, "skew": _skew,
    "axis_angle_to_matrix": _axis_angle_to_matrix, "matrix_to_axis_angle": _matrix_to_axis_angle,
    "rotvec_to_matrix": _rotvec_to_matrix, "matrix_to_rotvec": _matrix_to_rotvec,
    "matrix_to_sixd": _matrix_to_sixd, "sixd_to_matrix": _sixd_to_matrix, "decompose_linear": _decompose_linear,
    "complex_rotate": _complex_rotate, "quat_mul": _quat_mul,
    "quat_left_matrix": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_right_matrix": _one_quat([0.3, -0.2, 2.0, 1.0]),
    "quat_conj": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_norm": _one_quat([1.0, 2.0, -1.0, 0.5]),
    "quat_inv": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_normalize": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_from_axis_angle": _quat_from_axis_angle, "quat_to_axis_angle": _quat_to_axis_angle,
    "quat_rotate": _quat_rotate, "quat_to_matrix": _quat_to_matrix, "matrix_to_quat": _matrix_to_quat,
    "quat_slerp": _quat_slerp,
    "make_transform": _make_transform, "invert_transform": _invert_transform,
    "transform_points": _transform_points,
    "local_to_global": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]))),
    "global_to_local": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 1.0, 0.0], [2.0, 3.0, 0.0]]))),
    "fk_chain": _fk_chain, "forward_kinematics": _forward_kinematics,
}


#: The generator every student's fixed cases (public cases and edge families) are drawn from.
FIXED_SEED = 20260101


def generate_cases(function: str, hidden: int, rng: np.random.Generator, ctx: CaseContext,
                   *, public_only: bool = False) -> list[Case]:
    """The cases of one function: its public cases first, then (unless ``public_only``) the hidden ones.

    Rows tagged ``random`` come from ``rng`` (the grading seed's); every other row, public or an edge
    case, comes from a run of the same generator on a generator with a constant seed, so it is the
    same for every student: the seed decides only the random part.
    """
    fixed = [row for row in GENERATORS[function](np.random.default_rng(FIXED_SEED), hidden, ctx)
             if "random" not in row[4]]
    drawn = [] if public_only else [row for row in GENERATORS[function](rng, hidden, ctx) if "random" in row[4]]
    return [Case(function, label, tuple(args), dict(kwargs), public, tuple(tags))
            for label, args, kwargs, public, tags in fixed + drawn if public or not public_only]
