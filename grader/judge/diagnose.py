"""Misconception detector: recognise the classic rotation and FK mistakes in a failed case.

For a failed case, the known wrong variants of the right answer are computed from the same input
(with the grader's own helpers, independent of the student's code) and compared with what the
student returned. The first variant that matches names the mistake, with a hint pointing to the
lecture's formula. Detectors never give points; the rubric's ``diagnosed_share`` may.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..course import geometry as geo
from ..engine.harness import Missing, Opaque, Raised
from ..rubric import FunctionRubric
from .cases import Case

__all__ = ["diagnose", "MISCONCEPTIONS", "fk_tree_variant", "fk_chain_variant"]

#: name -> the hint shown to the student.
MISCONCEPTIONS = {
    "transposed": "Your matrix is the transpose (the inverse) of the right one. The columns of R are the "
                  "images of the x, y, z axes; R^T undoes R.",
    "order_reversed": "The factors are multiplied in the wrong order. Products of rotations do not commute: "
                      "q1 q2 != q2 q1 (the v1 x v2 term changes sign) and R1 R2 != R2 R1.",
    "intrinsic_extrinsic": "Intrinsic and extrinsic are swapped. Uppercase 'ZYX' (a, b, c) is intrinsic: "
                           "R = Rz(a) Ry(b) Rx(c); lowercase 'xyz' (a, b, c) is extrinsic: R = Rz(c) Ry(b) Rx(a), "
                           "the first rotation rightmost.",
    "degrees": "Degrees and radians are mixed up: the course works in radians (np.radians / np.degrees "
               "convert at the boundary only).",
    "xyzw": "The quaternion is in [x, y, z, w] order; the course uses [w, x, y, z] (scalar first, q = [w, v]).",
    "conjugate": "That is the conjugate / inverse of the right quaternion: q* = [w, -v] rotates the other way.",
    "half_angle": "The half angle is off: q = [cos(theta/2), sin(theta/2) u] rotates by theta.",
    "negative_angle": "The rotation goes the wrong way: the sign of sin(theta) is flipped (check where the "
                      "minus sign sits; for R_y it is in the bottom-left entry).",
    "axis_not_normalized": "The axis is not normalized: Rodrigues' formula and q = [cos, sin u] need a unit axis "
                           "u = axis / |axis|.",
    "not_normalized": "The result is not normalized: divide by the norm (Gram-Schmidt normalizes each column; "
                      "a rotation quaternion has |q| = 1).",
    "long_arc": "Slerp went the long way round: if q0 . q1 < 0, use -q1 (the same rotation) to take the shorter arc.",
    "axis_angle_range": "Axis and angle describe the right rotation, but the angle must be in [0, pi]: "
                        "(u, theta) and (-u, 2 pi - theta) are the same rotation.",
    "axis_flipped": "The axis points the wrong way (the rotation is inverted): R - R^T = 2 sin(theta) [u]x fixes "
                    "its sign.",
    "gimbal_exact_test": "The gimbal-lock branch misses this matrix: built from angles, it is at lock only up to "
                         "rounding (R[2, 0] = -0.9999999999999997 for 'ZYX' [-2.71, pi/2, 3.0]), so a test for exactly "
                         "+-1 (or no test) lets atan2 read the first and third angles from rounding noise. Test with "
                         "a tolerance, e.g. |cos b| < 1e-7.",
    "pi_axis_sign": "At angle pi, R - R^T = 2 sin(theta) [u]x is zero up to rounding, so the signs taken from it are "
                    "noise. Take the axis from the column of R + R^T - (tr R - 1) I = 2 (1 - cos theta) u u^T with "
                    "the largest diagonal entry: it fixes the relative signs (u and -u are both right at pi).",
    "inverse_norm": "The inverse divides by |q|; it must divide by |q|^2: q^-1 = q* / |q|^2, so that q q^-1 = 1 "
                    "(the two agree only for unit quaternions).",
    "normalize_sign_flip": "Normalizing changed the sign: q / |q| keeps the sign of w. -q is the same rotation, but "
                           "quat_normalize's contract is q / |q|, not the hemisphere w >= 0.",
    "input_not_normalized": "q is used without normalizing it: the matrix formula is a rotation only for a unit "
                            "quaternion. Divide q by |q| first, as the docstring says.",
    "gimbal_lock": "Gimbal lock is not handled: when the middle angle makes the first and third axes line up, "
                   "only their sum or difference is defined. Set the third angle to 0 and solve for the first.",
    "fk_order": "The chain is composed in the wrong order: the parent's orientation stands on the left, "
                "Q_i = Q_{i-1} R_i (not R_i Q_{i-1}).",
    "fk_child_rotation": "Each link's offset is rotated by the wrong joint: p_{i+1} = p_i + Q_i o_i uses the "
                         "orientation of joint i, the link's parent.",
    "fk_placement_rotation": "The joint placement's rotation is ignored: T_k = T_parent * placement * T_q(q_k), "
                             "and the placement has a rotation as well as a translation.",
    "fk_world_axis": "The joint axis is taken in the world frame; it is given in the joint's own frame, so the "
                     "joint motion T_q comes after the parent and the placement: T_parent * placement * T_q.",
    "fk_freeflyer_order": "The free-flyer quaternion is read in Pinocchio's order [t_x, t_y, t_z, q_x, q_y, q_z, q_w]; "
                          "the course's layout is [t_x, t_y, t_z, q_w, q_x, q_y, q_z] (scalar first).",
}


# --- quaternion helpers (scalar first) -----------------------------------------------------------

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


def _rodrigues_raw(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula with the axis used as given (not normalized)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


# --- FK variants ---------------------------------------------------------------------------------

def fk_chain_variant(offsets: np.ndarray, rotations: np.ndarray, bug: str = "") -> tuple[np.ndarray, np.ndarray]:
    """fk_chain, right (``bug=""``) or with one of the mistakes ``fk_order`` / ``fk_child_rotation``."""
    n = len(offsets)
    Q = [np.eye(3)]
    for i in range(n):
        Q.append(rotations[i] @ Q[-1] if bug == "fk_order" else Q[-1] @ rotations[i])
    orientations = np.array(Q[1:])
    positions = np.zeros((n + 1, 3))
    for i in range(n):
        Qi = Q[min(i + 2, n)] if bug == "fk_child_rotation" else Q[i + 1]
        positions[i + 1] = positions[i] + Qi @ offsets[i]
    return positions, orientations


def _joint_motion(joint: dict[str, Any], v: np.ndarray, bug: str) -> tuple[np.ndarray, np.ndarray]:
    kind = joint["type"]
    if kind == "revolute":
        return geo.axis_angle_to_matrix(joint["axis"], v[0]), np.zeros(3)
    if kind == "prismatic":
        return np.eye(3), v[0] * np.asarray(joint["axis"], dtype=float)
    if kind == "spherical":
        return geo.quat_to_matrix(v), np.zeros(3)
    if kind == "free_flyer":
        quat = np.array([v[6], v[3], v[4], v[5]]) if bug == "fk_freeflyer_order" else v[3:7]
        return geo.quat_to_matrix(quat), np.asarray(v[:3], dtype=float)
    if kind == "planar":
        return geo.elementary("z", v[2]), np.array([v[0], v[1], 0.0])
    return np.eye(3), np.asarray(v, dtype=float)


def fk_tree_variant(tree: dict[str, Any], q: np.ndarray, bug: str = "") -> tuple[np.ndarray, np.ndarray]:
    """World placement of every joint, right (``bug=""``) or with one FK mistake of MISCONCEPTIONS."""
    q = np.asarray(q, dtype=float)
    n = len(tree["joints"])
    rotations, translations = np.zeros((n, 3, 3)), np.zeros((n, 3))
    for k, joint in enumerate(tree["joints"]):
        Rq, tq = _joint_motion(joint, q[joint["idx_q"]: joint["idx_q"] + joint["nq"]], bug)
        Rp = np.asarray(joint["placement"]["rotation"], dtype=float)
        tp = np.asarray(joint["placement"]["translation"], dtype=float)
        parent = joint["parent"]
        R0, t0 = (rotations[parent], translations[parent]) if parent >= 0 else (np.eye(3), np.zeros(3))
        if bug == "fk_placement_rotation":
            R_local, t_local = Rq, tq + tp
        else:
            R_local, t_local = Rp @ Rq, Rp @ tq + tp
        if bug == "fk_order":  # local transform on the left
            rotations[k], translations[k] = R_local @ R0, R_local @ t0 + t_local
        elif bug == "fk_world_axis":  # the joint motion applied in the world frame
            rotations[k], translations[k] = Rq @ R0 @ Rp, Rq @ (R0 @ tp + t0) + tq
        elif bug == "fk_child_rotation":  # the placement offset rotated by the child's own orientation
            rotations[k] = R0 @ R_local
            translations[k] = rotations[k] @ tp + t0
        else:
            rotations[k], translations[k] = R0 @ R_local, R0 @ t_local + t0
    return rotations, translations


# --- detectors -----------------------------------------------------------------------------------

def _close(a: Any, b: Any, tol: float) -> bool:
    try:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == b.shape and bool(np.all(np.isfinite(a))) and float(np.max(np.abs(a - b), initial=0.0)) <= tol


def _close_pair(a: Any, b: Any, tol: float) -> bool:
    return (isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b)
            and all(_close(x, y, tol) for x, y in zip(a, b)))


def _quat_close(a: Any, b: Any, tol: float) -> bool:
    return _close(a, b, tol) or _close(a, -np.asarray(b, dtype=float), tol)


Variants = Iterator[tuple[str, Any]]


def _angle_variants(make: Callable[[float], Any], angle: float) -> Variants:
    yield "negative_angle", make(-angle)
    yield "degrees", make(np.radians(angle))
    yield "degrees", make(np.degrees(angle))


def _rot_variants(axis: str) -> Callable[[Case, Any], Variants]:
    def variants(case: Case, expected: Any) -> Variants:
        yield from _angle_variants(lambda a: geo.elementary(axis, a), float(case.args[0]))
    return variants


def _transposed(case: Case, expected: Any) -> Variants:
    yield "transposed", np.asarray(expected).T


def _euler_to_matrix(case: Case, expected: Any) -> Variants:
    angles, order = case.args
    yield "intrinsic_extrinsic", geo.euler_to_matrix(angles, order.swapcase())
    yield "transposed", np.asarray(expected).T
    yield "degrees", geo.euler_to_matrix(np.radians(angles), order)
    for axis in "xyz":  # built on an elementary rotation whose sine has the wrong sign
        flipped = [-a if letter.lower() == axis else a for a, letter in zip(angles, order)]
        if axis in order.lower():
            yield "negative_angle", geo.euler_to_matrix(flipped, order)


def _axis_angle_to_matrix(case: Case, expected: Any) -> Variants:
    axis, angle = np.asarray(case.args[0], dtype=float), float(case.args[1])
    if np.linalg.norm(axis) > 0:
        yield "axis_not_normalized", _rodrigues_raw(axis, angle)
        yield from _angle_variants(lambda a: geo.axis_angle_to_matrix(axis, a), angle)
        yield "half_angle", geo.axis_angle_to_matrix(axis, angle / 2)
        yield "half_angle", geo.axis_angle_to_matrix(axis, 2 * angle)


def _quat_out(expected: Any) -> Variants:
    e = np.asarray(expected, dtype=float)
    yield "xyzw", np.roll(e, -1)
    yield "conjugate", _qconj(e)


def _quat_mul(case: Case, expected: Any) -> Variants:
    q1, q2 = (np.asarray(a, dtype=float) for a in case.args)
    yield "order_reversed", _qmul(q2, q1)
    yield "xyzw", np.roll(_qmul(np.roll(q1, 1), np.roll(q2, 1)), -1)


def _quat_rotate(case: Case, expected: Any) -> Variants:
    q, v = (np.asarray(a, dtype=float) for a in case.args)
    yield "order_reversed", _qmul(_qmul(_qconj(q), np.concatenate([[0.0], v])), q)[1:]
    yield "xyzw", _qmul(_qmul(np.roll(q, 1), np.concatenate([[0.0], v])), _qconj(np.roll(q, 1)))[1:]


def _quat_from_axis_angle(case: Case, expected: Any) -> Variants:
    axis, angle = np.asarray(case.args[0], dtype=float), float(case.args[1])
    if np.linalg.norm(axis) == 0:
        return
    u = axis / np.linalg.norm(axis)
    yield "half_angle", np.concatenate([[np.cos(angle)], np.sin(angle) * u])
    yield "axis_not_normalized", np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    yield "degrees", np.concatenate([[np.cos(np.radians(angle) / 2)], np.sin(np.radians(angle) / 2) * u])
    yield from _quat_out(expected)


def _quat_to_matrix(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if abs(q @ q - 1.0) > 1e-9:  # first: with a tiny q, a reordered one may look right by accident
        yield "input_not_normalized", _unit_quat_formula(q)
    yield "xyzw", geo.quat_to_matrix(np.roll(q, 1))
    yield "xyzw", geo.quat_to_matrix(np.roll(q, -1))
    yield "transposed", np.asarray(expected).T


def _unit_quat_formula(q: np.ndarray) -> np.ndarray:
    """The unit-quaternion matrix formula applied to q as it is (no rotation unless |q| = 1)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _matrix_to_quat(case: Case, expected: Any) -> Variants:
    yield from _quat_out(expected)


def _quat_conj(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    yield "conjugate", _qconj(q) / (q @ q) if q @ q else q
    yield "xyzw", np.roll(_qconj(np.roll(q, 1)), -1)


def _quat_inv(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if abs(q @ q - 1.0) > 1e-9:
        yield "inverse_norm", _qconj(q) / np.sqrt(q @ q)
    yield "not_normalized", _qconj(q)
    yield "conjugate", q / (q @ q) if q @ q else q


def _quat_normalize(case: Case, expected: Any) -> Variants:
    q = np.asarray(case.args[0], dtype=float)
    if q[0] < 0:
        yield "normalize_sign_flip", -q / np.linalg.norm(q)


def _quat_slerp(case: Case, expected: Any) -> Variants:
    q0, q1, t = np.asarray(case.args[0], dtype=float), np.asarray(case.args[1], dtype=float), float(case.args[2])
    if q0 @ q1 < 0:
        yield "long_arc", _slerp(q0, q1, t)
    yield "xyzw", np.roll(np.asarray(expected, dtype=float), -1)


def _fk_chain(case: Case, expected: Any) -> Variants:
    offsets, rotations = (np.asarray(a, dtype=float) for a in case.args)
    for bug in ("fk_order", "fk_child_rotation"):
        yield bug, fk_chain_variant(offsets, rotations, bug)


def _forward_kinematics(case: Case, expected: Any) -> Variants:
    tree, q = case.args
    for bug in ("fk_placement_rotation", "fk_order", "fk_world_axis", "fk_freeflyer_order", "fk_child_rotation"):
        yield bug, fk_tree_variant(tree, q, bug)


_VARIANTS: dict[str, Callable[[Case, Any], Variants]] = {
    "rot_x": _rot_variants("x"), "rot_y": _rot_variants("y"), "rot_z": _rot_variants("z"),
    "euler_to_matrix": _euler_to_matrix, "axis_angle_to_matrix": _axis_angle_to_matrix,
    "rotvec_to_matrix": _transposed, "quat_mul": _quat_mul, "quat_rotate": _quat_rotate,
    "quat_from_axis_angle": _quat_from_axis_angle, "quat_to_matrix": _quat_to_matrix,
    "matrix_to_quat": _matrix_to_quat, "quat_conj": _quat_conj, "quat_inv": _quat_inv,
    "quat_normalize": _quat_normalize,
    "quat_slerp": _quat_slerp, "fk_chain": _fk_chain, "forward_kinematics": _forward_kinematics,
}

# Comparisons whose outputs are quaternions standing for rotations (sign free).
_QUAT_ROTATION = ("quat_from_axis_angle", "matrix_to_quat", "quat_slerp")


def _structural(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """Mistakes seen in the shape of the answer rather than by recomputation."""
    name = rubric.name
    if name == "matrix_to_euler" and "gimbal" in case.tags and np.shape(received) == (3,):
        R = np.asarray(case.args[0], dtype=float)
        near_one = np.abs(np.abs(R) - 1.0) < 1e-12
        # at lock with rounding noise (no entry exactly +-1): a lock test for exact equality misses it
        return "gimbal_exact_test" if near_one.any() and not np.all(np.abs(R[near_one]) == 1.0) else "gimbal_lock"
    if name == "matrix_to_euler" and _close(np.shape(received), (3,), 0):
        R, order = case.args
        if _close(geo.euler_to_matrix(received, order.swapcase()), R, 1e-6):
            return "intrinsic_extrinsic"
        if np.all(np.isfinite(received)) and _close(geo.euler_to_matrix(np.radians(received), order), R, 1e-6):
            return "degrees"
    if name in ("matrix_to_axis_angle", "quat_to_axis_angle") and isinstance(received, tuple) and len(received) == 2:
        axis, angle = received
        exp_axis, exp_angle = expected
        try:
            axis, angle = np.asarray(axis, dtype=float), float(np.asarray(angle))
        except (TypeError, ValueError):
            return None
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or not np.isfinite(angle) or np.linalg.norm(axis) == 0:
            return None
        expected_R = np.eye(3) if np.linalg.norm(exp_axis) == 0 else geo.axis_angle_to_matrix(exp_axis, exp_angle)
        got_R = geo.axis_angle_to_matrix(axis, angle)
        if (angle < 0 or angle > np.pi + 1e-9) and geo.geodesic_angle(expected_R, got_R) < 1e-6:
            return "axis_angle_range"
        if geo.geodesic_angle(expected_R.T, got_R) < 1e-6:
            return "axis_flipped"
        exp_axis = np.asarray(exp_axis, dtype=float)
        if (exp_angle > np.pi - 1e-6 and abs(angle - exp_angle) < 1e-6 and _close(np.abs(axis), np.abs(exp_axis), 1e-6)
                and not _close(axis, exp_axis, 1e-6) and not _close(axis, -exp_axis, 1e-6)):
            return "pi_axis_sign"
        if exp_angle < 1e-3:  # tiny angles: degrees, half and double angles all look alike
            return None
        if abs(angle - np.degrees(exp_angle)) < 1e-6:
            return "degrees"
        if abs(angle - exp_angle / 2) < 1e-6 or abs(angle - 2 * exp_angle) < 1e-6:
            return "half_angle"
    if name in ("quat_normalize", "matrix_to_quat", "quat_from_axis_angle"):
        r = np.asarray(received, dtype=float) if _close(np.shape(received), (4,), 0) else None
        if r is not None and np.linalg.norm(r) > 0 and abs(np.linalg.norm(r) - 1) > 1e-6 and \
                _quat_close(r / np.linalg.norm(r), expected, 1e-6):
            return "not_normalized"
    if name == "sixd_to_matrix" and _close(np.shape(received), (3, 3), 0):
        r = np.asarray(received, dtype=float)
        norms = np.linalg.norm(r, axis=0)
        if np.all(norms > 0) and np.abs(norms - 1).max() > 1e-6 and _close(r / norms, expected, 1e-6):
            return "not_normalized"
    return None


def diagnose(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> tuple[str, str] | None:
    """(name, hint) of the mistake that explains ``received``, or None."""
    if isinstance(expected, Raised) or isinstance(received, (Raised, Missing, Opaque)) or received is None:
        return None  # only an actual answer can show a misconception
    try:
        name = _structural(rubric, case, expected, received)
        if name is None and rubric.name in _VARIANTS:
            tol = max(rubric.tol, 1e-6)
            for candidate, value in _VARIANTS[rubric.name](case, expected):
                if isinstance(value, tuple):
                    matched = _close_pair(received, value, tol)
                elif rubric.name in _QUAT_ROTATION:
                    matched = _quat_close(received, value, tol)
                else:
                    matched = _close(received, value, tol)
                if matched:
                    name = candidate
                    break
    except (ValueError, TypeError, IndexError, ZeroDivisionError, FloatingPointError):
        return None
    return (name, MISCONCEPTIONS[name]) if name else None
