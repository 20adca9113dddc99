"""Course module of 02_quaternions: case generators and misconception detectors, by function name.

Edge cases: non-unit and antipodal quaternions, angles 0, pi and 2 pi, trace near -1, slerp between
equal and opposite quaternions. Conventions: quaternions ``[w, x, y, z]`` (scalar first, the
lecture's ``q = [w, v]``), active rotations, radians.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from ..judge.cases import Case, CaseContext, CaseGenerator, Row
from ..judge.diagnose import Variants, close, from_variants, quat_close
from ..rubric import FunctionRubric
from . import families
from . import geometry as geo
from .forbidden import FORBIDDEN_NAMES as FORBIDDEN_NAMES  # the course's default for the rubric
from .misconceptions import axis_angle_shape, hints

__all__ = ["CASES", "DETECTORS", "MISCONCEPTIONS"]


# --- case generators ------------------------------------------------------------------------------

def _nonunit_quat(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(size=4) * rng.uniform(0.3, 3.0)


def _complex_rotate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "[1, 0] by 90°", (np.array([1.0, 0.0]), np.pi / 2), {}, True, ()
    yield "angle 0", (rng.normal(size=2), 0.0), {}, False, ("zero",)
    yield "angle pi", (rng.normal(size=2), np.pi), {}, False, ("pi",)
    yield "negative angle", (rng.normal(size=2), -0.8), {}, False, ("negative",)
    for i in range(n):
        yield f"random {i}", (rng.normal(size=2) * 2, geo.random_angle(rng)), {}, False, ("random",)


_BASIS = {"1": [1.0, 0, 0, 0], "i": [0, 1.0, 0, 0], "j": [0, 0, 1.0, 0], "k": [0, 0, 0, 1.0]}


def _quat_mul(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "i j = k", (np.array(_BASIS["i"]), np.array(_BASIS["j"])), {}, True, ("basis",)
    yield "non-unit", (np.array([1.0, 2.0, -1.0, 0.5]), np.array([0.3, -0.2, 2.0, 1.0])), {}, True, ("nonunit",)
    for i, (a, b) in enumerate((("j", "i"), ("k", "k"), ("j", "k"), ("k", "i"))):
        yield f"a product of basis quaternions #{i}", (np.array(_BASIS[a]), np.array(_BASIS[b])), {}, False, ("basis",)
    yield "with zero", (np.zeros(4), _nonunit_quat(rng)), {}, False, ("zero",)
    edges = [q for _, q, _ in families.quaternion_edges()]
    for i, (first, second) in enumerate(zip(edges[::3], edges[1::3])):
        yield f"non-unit and tiny-norm quaternions #{i}", (first, second), {}, False, ("family", "nonunit")
    for i in range(n):
        yield f"random non-unit {i}", (_nonunit_quat(rng), _nonunit_quat(rng)), {}, False, ("random", "nonunit")


def _one_quat(public_q: list[float], *, zero_raises: bool = False, unit: bool = False) -> CaseGenerator:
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
    yield from families.axis_angle_family()
    for i in range(n):
        axis = geo.random_unit(rng) * rng.uniform(0.2, 5.0)
        yield f"random {i}", (axis, geo.random_angle(rng)), {}, False, ("random", "nonunit")


def _unit_quats(rng: np.random.Generator, n: int) -> Iterator[Row]:
    yield "identity", (np.array([1.0, 0.0, 0.0, 0.0]),), {}, False, ("identity",)
    yield "180° about a coordinate axis", (np.array([0.0, 1.0, 0.0, 0.0]),), {}, False, ("pi",)
    yield "180° about an axis with a zero component", (np.array([0.0, 0.6, 0.8, 0.0]),), {}, False, ("pi",)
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
    for label, quat, tags in families.quaternion_edges():  # the contract normalizes q first
        yield label, (quat, np.array([0.3, -1.2, 2.0])), {}, False, tags
    for i in range(n):
        q, tags = (_nonunit_quat(rng), ("random", "nonunit")) if i % 2 else (geo.random_unit(rng, 4), ("random",))
        yield f"random {i}", (q, rng.normal(size=3)), {}, False, tags


def _quat_to_matrix(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    q = np.array([0.4, -0.2, 0.8, 0.1])
    yield "q = normalize([0.4, -0.2, 0.8, 0.1])", (q / np.linalg.norm(q),), {}, True, ()
    yield from _unit_quats(rng, n)


def _matrix_to_quat(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
    yield "180° about (0.6, 0.8, 0): trace -1", (geo.quat_to_matrix(np.array([0.0, 0.6, 0.8, 0.0])),), {}, True, ("pi",)
    for i, axis in enumerate((np.eye(3)[0], np.eye(3)[1], np.eye(3)[2])):
        yield f"180° about a coordinate axis #{i}", (geo.axis_angle_to_matrix(axis, np.pi),), {}, False, ("pi",)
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
        if i % 3 == 2:  # the contract normalizes both inputs first
            q0, q1, tags = q0 * rng.uniform(0.3, 3.0), q1 * rng.uniform(0.3, 3.0), (*tags, "nonunit")
        yield f"random {i}", (q0, q1, float(rng.uniform(0, 1))), {}, False, tags


def _unit_near(q: np.ndarray, eps: float, rng: np.random.Generator) -> np.ndarray:
    p = q + eps * rng.normal(size=4)
    return p / np.linalg.norm(p)


CASES = {
    "complex_rotate": _complex_rotate, "quat_mul": _quat_mul,
    "quat_left_matrix": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_right_matrix": _one_quat([0.3, -0.2, 2.0, 1.0]),
    "quat_conj": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_norm": _one_quat([1.0, 2.0, -1.0, 0.5]),
    "quat_inv": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_normalize": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_from_axis_angle": _quat_from_axis_angle, "quat_to_axis_angle": _quat_to_axis_angle,
    "quat_rotate": _quat_rotate, "quat_to_matrix": _quat_to_matrix, "matrix_to_quat": _matrix_to_quat,
    "quat_slerp": _quat_slerp,
}


# --- misconceptions -------------------------------------------------------------------------------

def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def _qconj(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[:1], -q[1:]])


def _slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Slerp without the sign flip: the long arc when q0 . q1 < 0."""
    d = float(np.clip(q0 @ q1, -1.0, 1.0))
    omega = np.arccos(d)
    if abs(np.sin(omega)) < 1e-9:
        return q0
    return (np.sin((1 - t) * omega) * q0 + np.sin(t * omega) * q1) / np.sin(omega)


def _wrong_quat_mul(case: Case, expected: Any) -> Variants:
    q1, q2 = (np.asarray(a, dtype=float) for a in case.args)
    yield "order_reversed", _qmul(q2, q1)
    yield "xyzw", np.roll(_qmul(np.roll(q1, 1), np.roll(q2, 1)), -1)


def _wrong_quat_rotate(case: Case, expected: Any) -> Variants:
    q, v = (np.asarray(a, dtype=float) for a in case.args)
    p = np.concatenate([[0.0], v])
    if abs(q @ q - 1.0) > 1e-9:  # q v q* of a non-unit q scales the vector by |q|^2
        yield "input_not_normalized", _qmul(_qmul(q, p), _qconj(q))[1:]
    u = q / np.linalg.norm(q)
    yield "order_reversed", _qmul(_qmul(_qconj(u), p), u)[1:]
    yield "xyzw", _qmul(_qmul(np.roll(u, 1), p), _qconj(np.roll(u, 1)))[1:]


def _quat_out(expected: Any) -> Variants:
    e = np.asarray(expected, dtype=float)
    yield "xyzw", np.roll(e, -1)
    yield "conjugate", _qconj(e)


def _wrong_quat_from_axis_angle(case: Case, expected: Any) -> Variants:
    axis, angle = np.asarray(case.args[0], dtype=float), float(case.args[1])
    if np.linalg.norm(axis) == 0:
        return
    u = axis / np.linalg.norm(axis)
    yield "half_angle", np.concatenate([[np.cos(angle)], np.sin(angle) * u])
    yield "axis_not_normalized", np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    yield "degrees", np.concatenate([[np.cos(np.radians(angle) / 2)], np.sin(np.radians(angle) / 2) * u])
    yield from _quat_out(expected)


def _wrong_quat_to_matrix(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if abs(q @ q - 1.0) > 1e-9:  # first: with a tiny q, a reordered one may look right by accident
        yield "input_not_normalized", _unit_quat_formula(q)
    yield "xyzw", geo.quat_to_matrix(np.roll(q, 1))
    yield "xyzw", geo.quat_to_matrix(np.roll(q, -1))
    yield "transposed", np.asarray(expected).T


def _wrong_matrix_to_quat(case: Case, expected: Any) -> Variants:
    yield from _quat_out(expected)


def _wrong_quat_conj(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    yield "conjugate", _qconj(q) / (q @ q) if q @ q else q
    yield "xyzw", np.roll(_qconj(np.roll(q, 1)), -1)


def _unit_quat_formula(q: np.ndarray) -> np.ndarray:
    """The unit-quaternion matrix formula applied to q as it is (no rotation unless |q| = 1)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _wrong_quat_normalize(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if q[0] < 0:
        yield "normalize_sign_flip", -q / np.linalg.norm(q)


def _wrong_quat_inv(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if abs(q @ q - 1.0) > 1e-9:
        yield "inverse_norm", _qconj(q) / np.sqrt(q @ q)
    yield "not_normalized", _qconj(q)
    yield "conjugate", q / (q @ q) if q @ q else q


def _wrong_quat_slerp(case: Case, expected: Any) -> Variants:
    q0, q1, t = np.asarray(case.args[0], dtype=float), np.asarray(case.args[1], dtype=float), float(case.args[2])
    if abs(q0 @ q0 - 1.0) > 1e-9 or abs(q1 @ q1 - 1.0) > 1e-9:  # the unit-quaternion formula on q0, q1 as given
        yield "input_not_normalized", _slerp(q0, -q1 if q0 @ q1 < 0 else q1, t)
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    if q0 @ q1 < 0:
        yield "long_arc", _slerp(q0, q1, t)
    yield "xyzw", np.roll(np.asarray(expected, dtype=float), -1)


def _unit_shape(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The right rotation as a quaternion that is not unit."""
    r = np.asarray(received, dtype=float) if close(np.shape(received), (4,), 0) else None
    if r is not None and np.linalg.norm(r) > 0 and abs(np.linalg.norm(r) - 1) > 1e-6 and \
            quat_close(r / np.linalg.norm(r), expected, 1e-6):
        return "not_normalized"
    return None


DETECTORS = {
    "quat_mul": (from_variants(_wrong_quat_mul),), "quat_rotate": (from_variants(_wrong_quat_rotate),),
    "quat_from_axis_angle": (_unit_shape, from_variants(_wrong_quat_from_axis_angle)),
    "quat_to_axis_angle": (axis_angle_shape,), "quat_normalize": (_unit_shape, from_variants(_wrong_quat_normalize)),
    "quat_to_matrix": (from_variants(_wrong_quat_to_matrix),),
    "matrix_to_quat": (_unit_shape, from_variants(_wrong_matrix_to_quat)),
    "quat_conj": (from_variants(_wrong_quat_conj),), "quat_inv": (from_variants(_wrong_quat_inv),),
    "quat_slerp": (from_variants(_wrong_quat_slerp),),
}

MISCONCEPTIONS = hints("transposed", "order_reversed", "degrees", "xyzw", "conjugate", "half_angle",
                       "axis_not_normalized", "not_normalized", "long_arc", "axis_angle_range", "axis_flipped",
                       "pi_axis_sign", "inverse_norm", "normalize_sign_flip", "input_not_normalized")
