"""Course module of 02_quaternions: case generators, misconception detectors and independent answers.

Edge cases: non-unit and antipodal quaternions, angles 0, pi and 2 pi, trace near -1, slerp between
equal and opposite quaternions. Independent answers: quaternions as 2x2 complex matrices and scipy's
``Rotation``. Conventions: quaternions ``[w, x, y, z]`` (scalar first, the lecture's ``q = [w, v]``),
active rotations, radians.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from ..judge.diagnose import Variants, close, from_variants, quat_close
from ..kinematics import geometry as geo
from ..model.cases import Case
from ..model.values import Raised
from ..rubric import FunctionRubric
from . import families
from .independent import answers, from_wxyz, invalid, rotation, rotvec_axis_angle, to_wxyz, unit_or_invalid
from .misconceptions import axis_angle_shape, function_hints, hints
from .protocol import CaseContext, CaseGenerator, CaseRow, NotebookModule

__all__ = ["NOTEBOOK"]


# --- case generators ------------------------------------------------------------------------------

def _nonunit_quat(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(size=4) * rng.uniform(0.3, 3.0)


#: Public quaternions with no symmetry to hide a swapped product, a sign or an order: a rotation about a
#: tilted axis (every component different), the same scaled (not unit), and one with w < 0.
_TILTED = np.concatenate([[np.cos(1.05)], np.sin(1.05) * np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])])
_NONUNIT = 2.5 * _TILTED
_NEGATIVE_W = np.array([-0.3, 0.5, -0.7, 0.4])
#: The smallest norm the cases use: tiny for a student's code, far from every library's zero test.
_TINY = families.QUATERNION_SCALES[-1] * _NEGATIVE_W / np.linalg.norm(_NEGATIVE_W)
_VECTOR = np.array([0.3, -1.2, 2.0])


def _public_quats() -> Iterator[CaseRow]:
    yield CaseRow("a unit quaternion about a tilted axis", (_TILTED,), public=True)
    yield CaseRow("not unit (norm 2.5)", (_NONUNIT,), public=True, tags=("nonunit",))
    yield CaseRow("w < 0, not unit", (_NEGATIVE_W,), public=True, tags=("nonunit", "negative_w"))
    yield CaseRow("a tiny norm (1e-4), w < 0", (_TINY,), public=True, tags=("nonunit", "negative_w"))


def _complex_rotate_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("[1, 0] by 90°", (np.array([1.0, 0.0]), np.pi / 2), public=True)
    yield CaseRow("[0.3, -1.2] by 2.1", (np.array([0.3, -1.2]), 2.1), public=True)
    yield CaseRow("[-0.8, 0.5] by -0.6", (np.array([-0.8, 0.5]), -0.6), public=True, tags=("negative",))
    yield CaseRow("angle 0", (rng.normal(size=2), 0.0), tags=("zero",))
    yield CaseRow("angle pi", (rng.normal(size=2), np.pi), tags=("pi",))
    yield CaseRow("negative angle", (rng.normal(size=2), -0.8), tags=("negative",))


def _complex_rotate_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", (rng.normal(size=2) * 2, geo.random_angle(rng)))


_BASIS = {"1": [1.0, 0, 0, 0], "i": [0, 1.0, 0, 0], "j": [0, 0, 1.0, 0], "k": [0, 0, 0, 1.0]}


def _quat_mul_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("i j = k", (np.array(_BASIS["i"]), np.array(_BASIS["j"])), public=True, tags=("basis",))
    yield CaseRow("non-unit", (np.array([1.0, 2.0, -1.0, 0.5]), np.array([0.3, -0.2, 2.0, 1.0])), public=True,
                  tags=("nonunit",))
    yield CaseRow("j i = -k", (np.array(_BASIS["j"]), np.array(_BASIS["i"])), public=True, tags=("basis",))
    yield CaseRow("a tilted unit quaternion and one with w < 0", (_TILTED, _NEGATIVE_W), public=True, tags=("nonunit",))
    for i, (a, b) in enumerate((("j", "i"), ("k", "k"), ("j", "k"), ("k", "i"))):
        yield CaseRow(f"a product of basis quaternions #{i}", (np.array(_BASIS[a]), np.array(_BASIS[b])), tags=("basis",))
    yield CaseRow("with zero", (np.zeros(4), _nonunit_quat(rng)), tags=("zero",))
    edges = [q for _, q, _ in families.quaternion_edges()]
    for i, (first, second) in enumerate(zip(edges[::3], edges[1::3])):
        yield CaseRow(f"non-unit and tiny-norm quaternions #{i}", (first, second), tags=("family", "nonunit"))


def _quat_mul_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random non-unit {i}", (_nonunit_quat(rng), _nonunit_quat(rng)), tags=("nonunit",))


def _one_quat(public_q: list[float], *, zero_raises: bool = False, unit: bool = False) -> CaseGenerator:
    def fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
        yield CaseRow(f"q = {public_q}", (np.array(public_q),), public=True)
        yield from _public_quats()
        if zero_raises:
            yield CaseRow("zero quaternion: ValueError", (np.zeros(4),), public=True, tags=("invalid",))
        yield CaseRow("identity", (np.array([1.0, 0.0, 0.0, 0.0]),), tags=("identity",))
        for label, q, tags in families.quaternion_edges():
            if not unit or "nonunit" not in tags:
                yield CaseRow(label, (q,), tags=tags)

    def random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
        for i in range(n):
            q = geo.random_unit(rng, 4) if unit else _nonunit_quat(rng)
            yield CaseRow(f"random {i}", (q,), tags=() if unit else ("nonunit",))
    return CaseGenerator(fixed, random)


def _quat_from_axis_angle_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("90° about z", (np.array([0.0, 0.0, 1.0]), np.pi / 2), public=True)
    yield CaseRow("2.1 about a tilted non-unit axis", (np.array([1.0, -2.0, 0.5]), 2.1), public=True, tags=("nonunit",))
    yield CaseRow("-1.3 about a tilted axis", (np.array([-0.3, 0.5, -0.8]), -1.3), public=True, tags=("negative",))
    yield CaseRow("zero axis: ValueError", (np.zeros(3), 0.5), public=True, tags=("invalid",))
    yield CaseRow("angle 0", (geo.random_unit(rng), 0.0), tags=("zero",))
    yield CaseRow("angle pi", (geo.random_unit(rng), np.pi), tags=("pi",))
    yield CaseRow("angle 2 pi", (geo.random_unit(rng), 2 * np.pi), tags=("wrap",))
    yield CaseRow("negative angle", (geo.random_unit(rng), -0.9), tags=("negative",))
    yield CaseRow("zero axis", (np.zeros(3), 0.5), tags=("invalid",))
    yield from families.axis_angle_family()


def _quat_from_axis_angle_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        axis = geo.random_unit(rng) * rng.uniform(0.2, 5.0)
        yield CaseRow(f"random {i}", (axis, geo.random_angle(rng)), tags=("nonunit",))


def _unit_quats(rng: np.random.Generator) -> Iterator[CaseRow]:
    yield CaseRow("identity", (np.array([1.0, 0.0, 0.0, 0.0]),), tags=("identity",))
    yield CaseRow("180° about a coordinate axis", (np.array([0.0, 1.0, 0.0, 0.0]),), tags=("pi",))
    yield CaseRow("180° about an axis with a zero component", (np.array([0.0, 0.6, 0.8, 0.0]),), tags=("pi",))
    for label, q, tags in families.quaternion_edges():
        yield CaseRow(label, (q,), tags=tags)


def _unit_quats_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        q = geo.random_unit(rng, 4)
        yield CaseRow(f"random {i}", (q if i % 2 else -q,), tags=() if i % 2 else ("negative_w",))


def _quat_to_axis_angle_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    yield CaseRow("-(90° about z)", (-q,), public=True, tags=("negative_w",))
    yield from _public_quats()
    yield CaseRow("identity", (np.array([1.0, 0.0, 0.0, 0.0]),), public=True, tags=("identity",))
    yield CaseRow("angle pi, w = 0", (np.array([0.0, 0.6, 0.0, -0.8]),), public=True, tags=("pi",))
    yield CaseRow("angle pi, -q", (np.array([-0.0, -0.6, -0.0, 0.8]),), public=True, tags=("pi",))
    yield from _unit_quats(rng)


def _quat_rotate_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    yield CaseRow("90° about z, x axis", (q, np.array([1.0, 0.0, 0.0])), public=True)
    for row in _public_quats():
        yield CaseRow(f"{row.label}, a general vector", (*row.args, _VECTOR), public=True, tags=row.tags)
    yield CaseRow("identity", (np.array([1.0, 0, 0, 0]), rng.normal(size=3)), tags=("identity",))
    yield CaseRow("zero vector", (geo.random_unit(rng, 4), np.zeros(3)), tags=("zero",))
    for label, quat, tags in families.quaternion_edges():  # the contract normalizes q first
        yield CaseRow(label, (quat, np.array([0.3, -1.2, 2.0])), tags=tags)


def _quat_rotate_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        q, tags = (_nonunit_quat(rng), ("nonunit",)) if i % 2 else (geo.random_unit(rng, 4), ())
        yield CaseRow(f"random {i}", (q, rng.normal(size=3)), tags=tags)


def _quat_to_matrix_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    q = np.array([0.4, -0.2, 0.8, 0.1])
    yield CaseRow("q = normalize([0.4, -0.2, 0.8, 0.1])", (q / np.linalg.norm(q),), public=True)
    yield from _public_quats()
    yield from _unit_quats(rng)


def _matrix_to_quat_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("180° about (0.6, 0.8, 0): trace -1", (geo.quat_to_matrix(np.array([0.0, 0.6, 0.8, 0.0])),),
                  public=True, tags=("pi",))
    yield CaseRow("2.1 about a tilted axis", (geo.quat_to_matrix(_TILTED),), public=True)
    yield CaseRow("0.5 about a tilted axis: the trace is largest", (geo.axis_angle_to_matrix(np.array([1.0, -2.0, 0.5]),
                                                                                             0.5),), public=True)
    yield CaseRow("identity", (np.eye(3),), public=True, tags=("identity",))
    for i, R in enumerate((np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]))):
        yield CaseRow(f"180° about coordinate axis {'xyz'[i]}", (R,), public=True, tags=("pi",))
    noisy = [row for row in families.rotation_edges() if row.label.startswith("trace near -1")]
    for i, row in enumerate(noisy):  # at pi with rounding noise: which pivot is largest is decided by noise
        yield CaseRow(f"{row.label} #{i}", row.args, public=True, tags=tuple(t for t in row.tags if t != "family"))
    for pi_axis in families.PI_AXES[3:9]:  # zero and tiny components: two of w^2, x^2, y^2, z^2 nearly tie
        yield CaseRow(f"angle pi about {list(pi_axis)}", (families.axis_angle_matrix(pi_axis, np.pi),), public=True,
                      tags=("pi",))
        yield CaseRow(f"angle pi - 1e-9 about {list(pi_axis)}", (families.axis_angle_matrix(pi_axis, np.pi - 1e-9),),
                      public=True, tags=("near_pi",))
    for near, axis in (("x", [0.9, 0.3, -0.3]), ("y", [0.2, -0.95, 0.25]), ("z", [-0.3, 0.2, 0.93])):
        # the largest of w^2, x^2, y^2, z^2 is x^2, y^2 or z^2: each branch of Shepperd's method
        yield CaseRow(f"2.8 about an axis near {near}", (geo.axis_angle_to_matrix(np.array(axis), 2.8),), public=True,
                      tags=("large_angle",))
    for i, axis in enumerate((np.eye(3)[0], np.eye(3)[1], np.eye(3)[2])):
        yield CaseRow(f"180° about a coordinate axis #{i}", (geo.axis_angle_to_matrix(axis, np.pi),), tags=("pi",))
    for i in range(3):
        yield CaseRow(f"trace near -1 #{i}", (geo.axis_angle_to_matrix(geo.random_unit(rng), np.pi - 1e-6),),
                      tags=("near_pi",))
    yield CaseRow("identity", (np.eye(3),), tags=("identity",))
    yield from families.rotation_edges()


def _matrix_to_quat_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", (geo.random_rotation(rng),))


def _quat_slerp_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    z0 = np.array([1.0, 0.0, 0.0, 0.0])
    z1 = np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])
    yield CaseRow("about z, t = 0.5", (z0, z1, 0.5), public=True)
    yield CaseRow("about z, -q1 (shorter arc)", (z0, -z1, 0.5), public=True, tags=("flip",))
    far = np.array([0.2, 0.6, -0.3, 0.7]) / np.linalg.norm([0.2, 0.6, -0.3, 0.7])
    yield CaseRow("tilted axes, t = 0.3", (_TILTED, far, 0.3), public=True)
    yield CaseRow("not unit, q1 on the other side, t = 0.7", (_NONUNIT, -0.4 * far, 0.7), public=True,
                  tags=("nonunit", "flip"))
    yield CaseRow("nearly the same rotation (q0 . q1 = 0.9999), t = 0.4", (_TILTED, _dot_near(_TILTED, 0.9999), 0.4),
                  public=True, tags=("equal",))
    yield CaseRow("the same rotation twice, t = 0.3", (_TILTED, _TILTED.copy(), 0.3), public=True, tags=("equal",))
    yield CaseRow("q and -q: the same rotation, t = 0.6", (_NONUNIT, -_TILTED, 0.6), public=True,
                  tags=("flip", "antipodal", "nonunit"))
    q = geo.random_unit(rng, 4)
    yield CaseRow("equal inputs", (q, q.copy(), 0.3), tags=("equal",))
    yield CaseRow("nearly equal", (q, _unit_near(q, 1e-9, rng), 0.7), tags=("equal",))
    yield CaseRow("antipodal (q, -q)", (q, -q, 0.4), tags=("flip", "antipodal"))
    yield CaseRow("nearly antipodal", (q, -_unit_near(q, 1e-6, rng), 0.6), tags=("flip", "antipodal"))
    yield CaseRow("t = 0", (geo.random_unit(rng, 4), geo.random_unit(rng, 4), 0.0), tags=("ends",))
    yield CaseRow("t = 1", (geo.random_unit(rng, 4), geo.random_unit(rng, 4), 1.0), tags=("ends",))
    yield from families.slerp_edges()


def _quat_slerp_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        q0, q1 = geo.random_unit(rng, 4), geo.random_unit(rng, 4)
        tags: tuple[str, ...] = ("flip",) if q0 @ q1 < 0 else ()
        if i % 3 == 2:  # the contract normalizes both inputs first
            q0, q1, tags = q0 * rng.uniform(0.3, 3.0), q1 * rng.uniform(0.3, 3.0), (*tags, "nonunit")
        yield CaseRow(f"random {i}", (q0, q1, float(rng.uniform(0, 1))), tags=tags)


def _dot_near(q: np.ndarray, dot: float) -> np.ndarray:
    """A unit quaternion p with q . p = ``dot`` (q unit), turned away from q in a fixed direction."""
    away = np.array([0.5, -0.1, 0.7, 0.3])
    away = away - (away @ q) * q
    away /= np.linalg.norm(away)
    return dot * q + np.sqrt(1.0 - dot * dot) * away


def _unit_near(q: np.ndarray, eps: float, rng: np.random.Generator) -> np.ndarray:
    p = q + eps * rng.normal(size=4)
    return p / np.linalg.norm(p)


CASES = {
    "complex_rotate": CaseGenerator(_complex_rotate_fixed, _complex_rotate_random),
    "quat_mul": CaseGenerator(_quat_mul_fixed, _quat_mul_random),
    "quat_left_matrix": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_right_matrix": _one_quat([0.3, -0.2, 2.0, 1.0]),
    "quat_conj": _one_quat([1.0, 2.0, -1.0, 0.5]), "quat_norm": _one_quat([1.0, 2.0, -1.0, 0.5]),
    "quat_inv": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_normalize": _one_quat([1.0, 2.0, -1.0, 0.5], zero_raises=True),
    "quat_from_axis_angle": CaseGenerator(_quat_from_axis_angle_fixed, _quat_from_axis_angle_random),
    "quat_to_axis_angle": CaseGenerator(_quat_to_axis_angle_fixed, _unit_quats_random),
    "quat_rotate": CaseGenerator(_quat_rotate_fixed, _quat_rotate_random),
    "quat_to_matrix": CaseGenerator(_quat_to_matrix_fixed, _unit_quats_random),
    "matrix_to_quat": CaseGenerator(_matrix_to_quat_fixed, _matrix_to_quat_random),
    "quat_slerp": CaseGenerator(_quat_slerp_fixed, _quat_slerp_random),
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


def _wrong_complex_rotate(case: Case, expected: Any) -> Variants:
    p, alpha = np.asarray(case.args[0], dtype=float), float(case.args[1])
    z = complex(p[0], p[1]) * np.exp(-1j * alpha)
    yield "negative_angle", np.array([z.real, z.imag])


def _left(q: np.ndarray) -> np.ndarray:
    return np.column_stack([_qmul(q, e) for e in np.eye(4)])


def _right(q: np.ndarray) -> np.ndarray:
    return np.column_stack([_qmul(e, q) for e in np.eye(4)])


def _wrong_quat_left_matrix(case: Case, expected: Any) -> Variants:
    yield "left_right_swapped", _right(np.asarray(case.args[0], dtype=float))


def _wrong_quat_right_matrix(case: Case, expected: Any) -> Variants:
    yield "left_right_swapped", _left(np.asarray(case.args[0], dtype=float))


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
    "quat_slerp": (from_variants(_wrong_quat_slerp),), "complex_rotate": (from_variants(_wrong_complex_rotate),),
    "quat_left_matrix": (from_variants(_wrong_quat_left_matrix),),
    "quat_right_matrix": (from_variants(_wrong_quat_right_matrix),),
}

# --- independent answers: quaternions as 2x2 complex matrices, scipy's Rotation ----------------------

def _complex(q: Any) -> np.ndarray:
    """q = w + x i + y j + z k as the 2x2 complex matrix [[w + x i, y + z i], [-y + z i, w - x i]]."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([[w + 1j * x, y + 1j * z], [-y + 1j * z, w - 1j * x]])


def _of_complex(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 0].real, m[0, 0].imag, m[0, 1].real, m[0, 1].imag])


def _complex_product(a: Any, b: Any) -> np.ndarray:
    return _of_complex(_complex(a) @ _complex(b))


def _scipy_slerp(q0: Any, q1: Any, t: float) -> np.ndarray:
    R = rotation()
    r0, r1 = R.from_quat(from_wxyz(q0)), R.from_quat(from_wxyz(q1))
    return to_wxyz((r0 * R.from_rotvec(t * (r0.inv() * r1).as_rotvec())).as_quat())


def _from_axis_angle(axis: Any, angle: float) -> np.ndarray | Raised:
    u = unit_or_invalid(axis, "zero axis")
    return u if isinstance(u, Raised) else to_wxyz(rotation().from_rotvec(u * angle).as_quat())


INDEPENDENT = answers({
    "complex_rotate": lambda p, a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ p,
    "quat_mul": _complex_product,
    "quat_left_matrix": lambda q: np.column_stack([_complex_product(q, e) for e in np.eye(4)]),
    "quat_right_matrix": lambda q: np.column_stack([_complex_product(e, q) for e in np.eye(4)]),
    "quat_conj": lambda q: _of_complex(_complex(q).conj().T),
    "quat_norm": lambda q: float(np.sqrt(np.linalg.det(_complex(q)).real)),
    "quat_inv": lambda q: _of_complex(np.linalg.inv(_complex(q))) if np.any(q) else invalid("zero"),
    "quat_normalize": lambda q: (np.asarray(q, dtype=float) / np.sqrt(np.linalg.det(_complex(q)).real)
                                 if np.any(q) else invalid("zero")),
    "quat_from_axis_angle": _from_axis_angle,
    "quat_to_axis_angle": lambda q: rotvec_axis_angle(rotation().from_quat(from_wxyz(q)).as_rotvec()),
    "quat_rotate": lambda q, v: rotation().from_quat(from_wxyz(q)).apply(v),
    "quat_to_matrix": lambda q: rotation().from_quat(from_wxyz(q)).as_matrix(),
    "matrix_to_quat": lambda R: to_wxyz(rotation().from_matrix(R).as_quat()),
    "quat_slerp": _scipy_slerp,
})


MISCONCEPTIONS = hints("transposed", "order_reversed", "degrees", "xyzw", "conjugate", "half_angle",
                       "axis_not_normalized", "not_normalized", "long_arc", "axis_angle_range", "axis_flipped",
                       "pi_axis_sign", "inverse_norm", "normalize_sign_flip", "input_not_normalized",
                       "negative_angle", "left_right_swapped")

NOTEBOOK = NotebookModule(
    cases=CASES, detectors=DETECTORS, independent=INDEPENDENT,
    misconceptions=MISCONCEPTIONS,
    function_hints=function_hints(MISCONCEPTIONS, CASES))
