"""What the course modules' independent answers share: scipy's ``Rotation`` at the kit's boundary.

Each course module supplies the independent answers of its functions (``NotebookModule.independent``):
scipy's ``Rotation``, Pinocchio, or formulas other than the masters'. ``kinegrade audit`` judges surviving
mutants against them, and tests check the masters against them. :func:`answers` turns a table of plain
functions of a case's arguments into those answers.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``. scipy stores
``[x, y, z, w]``: :func:`from_wxyz` / :func:`to_wxyz` convert here, at this module's boundary.
"""
from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import UsageError
from ..model.cases import Case
from ..model.values import Raised
from .protocol import CaseContext, Independent

__all__ = ["answers", "rotation", "invalid", "to_wxyz", "from_wxyz", "unit_or_invalid", "rotvec_axis_angle",
           "rotvec_matrix"]


def answers(table: Mapping[str, Callable[..., Any]]) -> dict[str, Independent]:
    """Independent answers from functions of a case's arguments, computed with numpy's and scipy's warnings
    silenced (scipy's "gimbal lock detected": the locked cases are on purpose)."""
    def answer(function: Callable[..., Any]) -> Independent:
        def call(case: Case, ctx: CaseContext) -> Any:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return function(*case.args, **case.kwargs)
        return call
    return {name: answer(function) for name, function in table.items()}


def rotation() -> Any:
    """scipy's ``Rotation`` class (the audit extra)."""
    try:
        from scipy.spatial.transform import Rotation
    except ImportError as exc:
        raise UsageError("the independent check needs scipy: pip install 'kinegrade[audit]'") from exc
    return Rotation


def invalid(what: str) -> Raised:
    """The answer to an input the contract refuses: a ValueError."""
    return Raised("ValueError", what, value_error=True)


def to_wxyz(xyzw: np.ndarray, axis: int | None = None) -> np.ndarray:
    return np.roll(np.asarray(xyzw, dtype=float), 1, axis=axis)


def from_wxyz(q: Any, axis: int | None = None) -> np.ndarray:
    return np.roll(np.asarray(q, dtype=float), -1, axis=axis)


def rotvec_matrix(rotvec: Any) -> np.ndarray:
    """The rotation (3, 3) of a rotation vector (3,), by scipy."""
    return rotation().from_rotvec(np.asarray(rotvec, dtype=float)).as_matrix()


def unit_or_invalid(v: Any, what: str) -> np.ndarray | Raised:
    """``v`` divided by its norm, or :func:`invalid` for a zero vector."""
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-12 else invalid(what)


def rotvec_axis_angle(rotvec: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis, angle in [0, pi]) of a rotation vector; the x axis for angle 0."""
    angle = float(np.linalg.norm(rotvec))
    return (rotvec / angle, angle) if angle > 0 else (np.array([1.0, 0.0, 0.0]), 0.0)
