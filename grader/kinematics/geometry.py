"""Small, trusted rotation helpers for the grader's own use (case inputs and comparisons).

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``. These are
independent of the master notebooks and are tested against scipy's ``Rotation``.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["quat_to_matrix", "axis_angle_to_matrix", "elementary", "euler_to_matrix", "geodesic_angle",
           "orthonormality_error", "random_angle", "random_rotation", "random_unit"]


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation (3, 3) of a quaternion [w, x, y, z] (4,), normalized first."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def axis_angle_to_matrix(axis: ArrayLike, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` radians about ``axis`` (3,), any non-zero length."""
    axis = np.asarray(axis, dtype=float)
    half = angle / 2.0
    return quat_to_matrix(np.concatenate([[np.cos(half)], np.sin(half) * axis / np.linalg.norm(axis)]))


def elementary(axis: str, angle: float) -> np.ndarray:
    """R_x, R_y or R_z (3, 3) by ``angle`` radians; ``axis`` is a letter, either case."""
    return axis_angle_to_matrix(np.eye(3)["xyz".index(axis.lower())], angle)


def euler_to_matrix(angles: ArrayLike, order: str) -> np.ndarray:
    """Rotation (3, 3) from angles (3,); uppercase ``order`` intrinsic, lowercase extrinsic (as scipy)."""
    mats = [elementary(a, float(t)) for a, t in zip(order, np.asarray(angles, dtype=float))]
    if order.islower():
        mats = mats[::-1]
    return mats[0] @ mats[1] @ mats[2]


def geodesic_angle(Ra: ArrayLike, Rb: ArrayLike) -> np.ndarray:
    """Angle(s) in radians of ``Ra^T Rb`` for rotations (..., 3, 3); accurate for small angles too."""
    diff = np.linalg.norm(np.asarray(Ra) - np.asarray(Rb), axis=(-2, -1))
    return 2.0 * np.arcsin(np.clip(diff / (2.0 * np.sqrt(2.0)), 0.0, 1.0))


def orthonormality_error(R: ArrayLike) -> np.ndarray:
    """max |R^T R - I| for (..., 3, 3)."""
    R = np.asarray(R)
    return np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))


def random_angle(rng: np.random.Generator) -> float:
    """A uniformly random angle in [-pi, pi) radians."""
    return float(rng.uniform(-np.pi, np.pi))


def random_unit(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    """A uniformly random unit vector (n,)."""
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation (3, 3) (from a uniform unit quaternion)."""
    return quat_to_matrix(random_unit(rng, 4))
