"""Independent expected values for every graded function: scipy's ``Rotation``, Pinocchio, and formulas
other than the masters' (quaternions as 2x2 complex matrices, homogeneous products, QR for
Gram-Schmidt). ``kinegrade audit`` judges surviving mutants against them, and tests check the masters
against them.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``. scipy stores
``[x, y, z, w]``: :func:`_from_wxyz` / :func:`_to_wxyz` convert here, at this module's boundary.
"""
from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ..engine.harness import Raised
from ..errors import UsageError
from .robots import RobotLibrary, pin_fk

__all__ = ["independent_expected", "INDEPENDENT"]


def _rotation():
    try:
        from scipy.spatial.transform import Rotation
    except ImportError as exc:
        raise UsageError("the independent check needs scipy: pip install 'kinegrade[audit]'") from exc
    return Rotation


def _invalid(what: str) -> Raised:
    return Raised("ValueError", what, value_error=True)


def _to_wxyz(xyzw: np.ndarray) -> np.ndarray:
    return np.roll(np.asarray(xyzw, dtype=float), 1)


def _from_wxyz(q: Any) -> np.ndarray:
    return np.roll(np.asarray(q, dtype=float), -1)


def _complex(q: Any) -> np.ndarray:
    """q = w + x i + y j + z k as the 2x2 complex matrix [[w + x i, y + z i], [-y + z i, w - x i]]."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([[w + 1j * x, y + 1j * z], [-y + 1j * z, w - 1j * x]])


def _quat(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 0].real, m[0, 0].imag, m[0, 1].real, m[0, 1].imag])


def _qmul(a: Any, b: Any) -> np.ndarray:
    return _quat(_complex(a) @ _complex(b))


def _matrix(rotvec_or_none: Any) -> np.ndarray:
    return _rotation().from_rotvec(np.asarray(rotvec_or_none, dtype=float)).as_matrix()


def _unit_or_invalid(v: Any, what: str) -> np.ndarray | Raised:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-12 else _invalid(what)


def _axis_angle(rotvec: np.ndarray) -> tuple[np.ndarray, float]:
    angle = float(np.linalg.norm(rotvec))
    return (rotvec / angle, angle) if angle > 0 else (np.array([1.0, 0.0, 0.0]), 0.0)


def _shear(**h: float) -> np.ndarray:
    M = np.eye(3)
    for name, value in h.items():  # h_ab: the a coordinate adds to the b coordinate
        M["xyz".index(name[2]), "xyz".index(name[1])] = value
    return M


def _is_rotation(R: Any, tol: float = 1e-6) -> bool:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tol and abs(np.linalg.det(R) - 1.0) < tol)


def _sixd(x: Any) -> np.ndarray | Raised:
    x = np.asarray(x, dtype=float)
    if not np.linalg.norm(x[:3]) > 1e-12:
        return _invalid("zero first column")
    Q, T = np.linalg.qr(np.column_stack([x[:3], x[3:]]))
    if not abs(T[1, 1]) > 1e-12:
        return _invalid("parallel columns")
    Q = Q * np.sign(np.diag(T))  # Gram-Schmidt keeps each column's direction: positive diagonal
    return np.column_stack([Q, np.cross(Q[:, 0], Q[:, 1])])


def _slerp(q0: Any, q1: Any, t: float) -> np.ndarray:
    R = _rotation()
    r0, r1 = R.from_quat(_from_wxyz(q0)), R.from_quat(_from_wxyz(q1))
    return _to_wxyz((r0 * R.from_rotvec(t * (r0.inv() * r1).as_rotvec())).as_quat())


def _homogeneous(R: Any, t: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _apply(T: np.ndarray, points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    flat = np.atleast_2d(p)
    out = np.einsum("ij,nj->ni", T, np.column_stack([flat, np.ones(len(flat))]))[:, :3]
    return out.reshape(p.shape)


def _fk_chain(offsets: Any, rotations: Any) -> tuple[np.ndarray, np.ndarray]:
    T, positions, orientations = np.eye(4), [np.zeros(3)], []
    for o, R in zip(np.asarray(offsets, dtype=float), np.asarray(rotations, dtype=float)):
        T = T @ _homogeneous(R, np.zeros(3))  # rotate at the joint, then walk the link in the new frame
        orientations.append(T[:3, :3].copy())
        T = T @ _homogeneous(np.eye(3), o)
        positions.append(T[:3, 3].copy())
    return np.array(positions), np.array(orientations)


def _scipy(name: str) -> Callable[..., Any]:
    def euler(axis: str) -> Callable[[float], np.ndarray]:
        return lambda angle: _rotation().from_euler(axis, angle).as_matrix()

    table: dict[str, Callable[..., Any]] = {
        "rot_x": euler("x"), "rot_y": euler("y"), "rot_z": euler("z"),
        "scale_matrix": lambda s: np.eye(3) * np.asarray(s, dtype=float),
        "shear_matrix": _shear, "is_rotation_matrix": _is_rotation,
        "euler_to_matrix": lambda angles, order: _rotation().from_euler(order, angles).as_matrix(),
        "matrix_to_euler": lambda R, order: _rotation().from_matrix(R).as_euler(order),
        "skew": lambda v: np.column_stack([np.cross(v, e) for e in np.eye(3)]),
        "axis_angle_to_matrix": lambda axis, angle: (lambda u: u if isinstance(u, Raised) else _matrix(u * angle))(
            _unit_or_invalid(axis, "zero axis")),
        "matrix_to_axis_angle": lambda R: _axis_angle(_rotation().from_matrix(R).as_rotvec()),
        "rotvec_to_matrix": _matrix,
        "matrix_to_rotvec": lambda R: _rotation().from_matrix(R).as_rotvec(),
        "matrix_to_sixd": lambda R: np.asarray(R, dtype=float).T[:2].reshape(6),
        "sixd_to_matrix": _sixd,
        "decompose_linear": lambda M: None,  # judged by M == R1 diag(s) R2 alone
        "complex_rotate": lambda p, a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ p,
        "quat_mul": _qmul,
        "quat_left_matrix": lambda q: np.column_stack([_qmul(q, e) for e in np.eye(4)]),
        "quat_right_matrix": lambda q: np.column_stack([_qmul(e, q) for e in np.eye(4)]),
        "quat_conj": lambda q: _quat(_complex(q).conj().T),
        "quat_norm": lambda q: float(np.sqrt(np.linalg.det(_complex(q)).real)),
        "quat_inv": lambda q: _quat(np.linalg.inv(_complex(q))) if np.any(q) else _invalid("zero"),
        "quat_normalize": lambda q: (np.asarray(q, dtype=float) / np.sqrt(np.linalg.det(_complex(q)).real)
                                     if np.any(q) else _invalid("zero")),
        "quat_from_axis_angle": lambda axis, angle: (lambda u: u if isinstance(u, Raised) else _to_wxyz(
            _rotation().from_rotvec(u * angle).as_quat()))(_unit_or_invalid(axis, "zero axis")),
        "quat_to_axis_angle": lambda q: _axis_angle(_rotation().from_quat(_from_wxyz(q)).as_rotvec()),
        "quat_rotate": lambda q, v: _rotation().from_quat(_from_wxyz(q)).apply(v),
        "quat_to_matrix": lambda q: _rotation().from_quat(_from_wxyz(q)).as_matrix(),
        "matrix_to_quat": lambda R: _to_wxyz(_rotation().from_matrix(R).as_quat()),
        "quat_slerp": _slerp,
        "make_transform": _homogeneous,
        "invert_transform": lambda T: np.linalg.inv(T),
        "transform_points": _apply,
        "local_to_global": lambda R, t, p: _apply(_homogeneous(R, t), p),
        "global_to_local": lambda R, t, p: _apply(np.linalg.inv(_homogeneous(R, t)), p),
        "fk_chain": _fk_chain,
    }
    return table[name]


#: The functions with an independent expected value (forward_kinematics: Pinocchio).
INDEPENDENT = ("rot_x", "rot_y", "rot_z", "scale_matrix", "shear_matrix", "is_rotation_matrix", "euler_to_matrix",
               "matrix_to_euler", "skew", "axis_angle_to_matrix", "matrix_to_axis_angle", "rotvec_to_matrix",
               "matrix_to_rotvec", "matrix_to_sixd", "sixd_to_matrix", "decompose_linear", "complex_rotate",
               "quat_mul", "quat_left_matrix", "quat_right_matrix", "quat_conj", "quat_norm", "quat_inv",
               "quat_normalize", "quat_from_axis_angle", "quat_to_axis_angle", "quat_rotate", "quat_to_matrix",
               "matrix_to_quat", "quat_slerp", "make_transform", "invert_transform", "transform_points",
               "local_to_global", "global_to_local", "fk_chain", "forward_kinematics")


def independent_expected(function: str, args: tuple, kwargs: dict, robots: RobotLibrary) -> Any:
    """The right output of ``function(*args, **kwargs)`` (:class:`Raised` for input the contract rejects),
    computed without the masters."""
    if function == "forward_kinematics":
        tree, q = args
        return pin_fk(robots.model(tree.name), q)
    if function not in INDEPENDENT:
        raise UsageError(f"no independent check for {function!r}; known: {', '.join(INDEPENDENT)}")
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's "gimbal lock detected": the locked cases are on purpose
        return _scipy(function)(*args, **kwargs)
