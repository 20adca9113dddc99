"""Stage 4: judge one case: the student's output against the reference, knowing what rotations are.

Pure functions of (case, expected, received, rubric). Rotation matrices are compared by the
geodesic angle of ``R_ref^T R`` plus orthonormality; quaternions up to sign where they stand for
rotations and exactly where they are algebra; Euler angles and axis-angle by the rotation they
produce (every valid decomposition is right) and their stated ranges; FK positions in metres and
orientations in radians, each with its own tolerance. A wrong shape, NaN, Inf or wrong type fails
the case with a message saying what was expected. A comparator that raises anything else on the
student's value fails the case too (:mod:`grader.boundary`), unless it also raises on the expected value
itself: then the comparator is at fault, and the notebook is the grader's ``error``.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..boundary import COULD_NOT_COMPARE, Boundary, Stage
from ..kinematics import geometry as geo
from ..kinematics.tree import KinematicTree
from ..model.cases import Case
from ..model.values import Missing, Opaque, Raised
from ..model.verdicts import Mismatch, Verdict
from ..rubric import FunctionRubric
from .pictures import Picture, fk_chain_picture, fk_tree_picture, rotation_picture

__all__ = ["judge", "describe", "COMPARATORS", "Comparison", "Comparator", "JointErrors", "comparison", "array_of"]


def describe(value: Any) -> str:
    """A short description of a received value's type and shape, for messages."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}" if value.ndim else "a number"
    if isinstance(value, (float, int, np.floating)):
        return "a number"
    if isinstance(value, bool):
        return "a bool"
    if isinstance(value, tuple):
        return f"a tuple of {len(value)}"
    if value is None:
        return "None (did the function forget to return?)"
    if isinstance(value, Opaque):
        return value.description
    return type(value).__name__


def array_of(value: Any, shape: tuple[int, ...], what: str = "the result") -> np.ndarray:
    """``value`` as a finite float array of ``shape``; else :class:`Mismatch` saying what came instead."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (np.ndarray, float, int, np.floating)):
        raise Mismatch(f"{what} should be an array of shape {shape}, got {describe(value)}")
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise Mismatch(f"{what} should have shape {shape}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise Mismatch(f"{what} contains NaN or Inf")
    return array


def _scalar(value: Any, what: str) -> float:
    return float(array_of(value, (), what))


def _parts(value: Any, n: int, names: str) -> tuple[Any, ...]:
    if not isinstance(value, tuple) or len(value) != n:
        raise Mismatch(f"should return a tuple ({names}), got {describe(value)}")
    return value


def _within_tolerance(expected: np.ndarray, received: np.ndarray, tol: float, what: str = "the result") -> Verdict:
    """Entry by entry: max |error| <= tol * (1 + max |expected|), absolute near zero, relative for large values."""
    error = float(np.max(np.abs(expected - received))) if expected.size else 0.0
    scale = 1.0 + float(np.max(np.abs(expected))) if expected.size else 1.0
    if error <= tol * scale:
        return Verdict(True, error=error)
    return Verdict(False, f"{what} is off by up to {error:.3g}", error=error)


def _rotation(value: Any, tol: float, what: str = "the result") -> np.ndarray:
    R = array_of(value, (3, 3), what)
    if geo.orthonormality_error(R) > max(tol, 1e-6) * 10:
        raise Mismatch(f"{what} is not orthonormal (max |R^T R - I| = {geo.orthonormality_error(R):.2g})")
    if np.linalg.det(R) < 0:
        raise Mismatch(f"{what} has det -1: a reflection, not a rotation")
    return R


def _same_rotation(expected: np.ndarray, received: np.ndarray, tol: float, what: str = "the rotation") -> Verdict:
    angle = float(geo.geodesic_angle(expected, received))
    if angle <= tol:
        return Verdict(True, error=angle, unit="rad")
    return Verdict(False, f"{what} is off by {np.degrees(angle):.4g}° (geodesic angle)", error=angle, unit="rad")


# --- comparators ---------------------------------------------------------------------------------

def _cmp_array(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    expected = np.asarray(expected, dtype=float)
    return _within_tolerance(expected, array_of(received, expected.shape), rubric.tol)


def _cmp_scalar(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    return _within_tolerance(np.asarray(float(expected)), np.asarray(_scalar(received, "the result")), rubric.tol)


def _cmp_bool(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    if not isinstance(received, bool):
        raise Mismatch(f"should return True or False, got {describe(received)}")
    if received == bool(expected):
        return Verdict(True)
    # a hidden case's message must not state the answer: for a bool, the answer is all there is
    return Verdict(False, f"expected {bool(expected)}" if case.public else "the answer is wrong")


def _cmp_rotation(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    return _same_rotation(np.asarray(expected, dtype=float), _rotation(received, rubric.tol), rubric.tol)


def _cmp_euler(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    R, order = case.args[0], case.args[1]
    angles = array_of(received, (3,), "the angles")
    verdict = _same_rotation(R, geo.euler_to_matrix(angles, order), rubric.tol,
                             f"euler_to_matrix(angles, {order!r})")
    return verdict if verdict.passed else Verdict(False, verdict.message + " from the input matrix",
                                                  verdict.error, verdict.unit)


def _axis_angle_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return np.eye(3) if np.linalg.norm(axis) == 0 else geo.axis_angle_to_matrix(axis, angle)


def _cmp_axis_angle(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    axis_r, angle_r = _parts(received, 2, "axis, angle")
    axis = array_of(axis_r, (3,), "the axis")
    angle = _scalar(angle_r, "the angle")
    if abs(np.linalg.norm(axis) - 1.0) > 1e-6:
        raise Mismatch(f"the axis should be a unit vector, its norm is {np.linalg.norm(axis):.6g}")
    if not -rubric.tol <= angle <= np.pi + rubric.tol:
        raise Mismatch(f"the angle should be in [0, pi], got {angle:.6g}")
    return _same_rotation(_axis_angle_rotation(*expected), geo.axis_angle_to_matrix(axis, angle), rubric.tol)


def _cmp_rotvec(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    rotvec = array_of(received, (3,), "the rotation vector")
    norm = float(np.linalg.norm(rotvec))
    if norm > np.pi + rubric.tol:
        raise Mismatch(f"the rotation vector's norm should be at most pi, got {norm:.6g}")
    expected = np.asarray(expected, dtype=float)
    return _same_rotation(_axis_angle_rotation(expected, float(np.linalg.norm(expected))),
                          _axis_angle_rotation(rotvec, norm), rubric.tol)


def _cmp_quat_rotation(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    q = array_of(received, (4,), "the quaternion")
    if abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise Mismatch(f"the quaternion should be unit, its norm is {np.linalg.norm(q):.6g}")
    expected = np.asarray(expected, dtype=float)
    error = float(min(np.abs(q - expected).max(), np.abs(q + expected).max()))
    if error <= rubric.tol:
        return Verdict(True, error=error)
    return Verdict(False, f"the quaternion is off by up to {error:.3g} (q and -q both accepted)", error=error)


def _cmp_decomposition(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    M = np.asarray(case.args[0], dtype=float)
    R1r, sr, R2r = _parts(received, 3, "R1, s, R2")
    R1, R2 = _rotation(R1r, rubric.tol, "R1"), _rotation(R2r, rubric.tol, "R2")
    s = array_of(sr, (3,), "s")
    verdict = _within_tolerance(M, R1 @ np.diag(s) @ R2, rubric.tol, "R1 @ diag(s) @ R2 compared with M")
    if verdict.passed and np.linalg.det(M) < 0 and np.sum(s < 0) != 1:
        return Verdict(False, f"det M < 0, so exactly one entry of s should be negative; s = {np.round(s, 6).tolist()}")
    return verdict


def _positions(expected: np.ndarray, received: np.ndarray, tol: float, labels: list[str]) -> Verdict:
    error = np.linalg.norm(received - expected, axis=-1)
    worst = int(np.argmax(error)) if error.size else 0
    if error.size and error[worst] > tol:
        return Verdict(False, f"{labels[worst]} is {error[worst]:.4g} m from where it should be",
                       float(error[worst]), "m")
    return Verdict(True, error=float(error.max(initial=0.0)), unit="m")


def _orientations(expected: np.ndarray, received: np.ndarray, tol: float, labels: list[str]) -> Verdict:
    error = geo.geodesic_angle(expected, received)
    worst = int(np.argmax(error)) if error.size else 0
    if error.size and error[worst] > tol:
        return Verdict(False, f"the orientation of {labels[worst]} is off by {np.degrees(error[worst]):.4g}°",
                       float(error[worst]), "rad")
    return Verdict(True, error=float(error.max(initial=0.0)), unit="rad")


def _cmp_fk_chain(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    positions_e, orientations_e = (np.asarray(x, dtype=float) for x in expected)
    positions_r, orientations_r = _parts(received, 2, "positions, orientations")
    positions = array_of(positions_r, positions_e.shape, "positions")
    orientations = array_of(orientations_r, orientations_e.shape, "orientations")
    labels = [f"joint {i}" for i in range(len(positions_e))]
    verdict = _positions(positions_e, positions, rubric.tol, labels)
    return _orientations(orientations_e, orientations, rubric.angle_tol, labels) if verdict.passed else verdict


def _cmp_fk_tree(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    rotations_e, translations_e = (np.asarray(x, dtype=float) for x in expected)
    rotations_r, translations_r = _parts(received, 2, "rotations, translations")
    rotations = array_of(rotations_r, rotations_e.shape, "rotations")
    translations = array_of(translations_r, translations_e.shape, "translations")
    labels = [f"joint {i} ({j.name})" for i, j in enumerate(case.args[0].joints)]
    verdict = _positions(translations_e, translations, rubric.tol, labels)
    return _orientations(rotations_e, rotations, rubric.angle_tol, labels) if verdict.passed else verdict


#: The per-joint errors of a failed case: (joint name, position error in m, rotation error in degrees) per
#: joint, or () when the received value does not have the expected shapes. Feedback shows them as a table.
JointErrors = Callable[[Case, Any, Any], "tuple[tuple[str, float, float], ...]"]


def _joint_errors(expected: Any, received: Any, positions_first: bool, names: Callable[[int], list[str]]
                  ) -> tuple[tuple[str, float, float], ...]:
    """The errors of an FK answer, a pair of joint positions (n, 3) and rotations (n, 3, 3) in that order when
    ``positions_first``, else the other way round."""
    if isinstance(expected, Raised):
        return ()
    try:
        first, second = (np.asarray(x, dtype=float) for x in expected)
        got = _parts(received, 2, "")
        got_first, got_second = array_of(got[0], first.shape), array_of(got[1], second.shape)
    except Mismatch:
        return ()
    positions, rotations, got_positions, got_rotations = (
        (first, second, got_first, got_second) if positions_first else (second, first, got_second, got_first))
    position_error = np.linalg.norm(got_positions - positions, axis=-1)
    rotation_error = np.degrees(geo.geodesic_angle(rotations, got_rotations))
    return tuple((name, float(p), float(r)) for name, p, r in zip(names(len(positions)), position_error, rotation_error))


def _fk_chain_joints(case: Case, expected: Any, received: Any) -> tuple[tuple[str, float, float], ...]:
    return _joint_errors(expected, received, True, lambda n: [f"joint {i}" for i in range(n)])


def _fk_tree_joints(case: Case, expected: Any, received: Any) -> tuple[tuple[str, float, float], ...]:
    tree = case.args[0]
    names = [j.name for j in tree.joints] if isinstance(tree, KinematicTree) else [
        str(j.get("name", i)) for i, j in enumerate(tree["joints"])]
    return _joint_errors(expected, received, False, lambda n: names)


#: A comparator: (case, expected, received, rubric) -> Verdict; it may raise :class:`Mismatch`.
Comparator = Callable[[Case, Any, Any, FunctionRubric], Verdict]


@dataclass(frozen=True)
class Comparison:
    """What a rubric's ``compare`` names: the comparator that judges a case, and what feedback shows of a failed
    one besides its message: a per-joint error table (``joints``) and a picture (``picture``; a course module's
    picture of the function replaces it)."""

    judge: Comparator
    joints: JointErrors | None = None
    picture: Picture | None = None
    #: Whether feedback shows the expected value beside the student's: False for a comparison that judges what
    #: an answer does (IK: the answers are not unique), whose expected value is only the shape it needs.
    shows_expected: bool = True


COMPARATORS: dict[str, Comparison] = {
    "array": Comparison(_cmp_array), "scalar": Comparison(_cmp_scalar), "bool": Comparison(_cmp_bool),
    "rotation": Comparison(_cmp_rotation, picture=rotation_picture), "euler": Comparison(_cmp_euler),
    "axis_angle": Comparison(_cmp_axis_angle), "rotvec": Comparison(_cmp_rotvec),
    "quat_rotation": Comparison(_cmp_quat_rotation), "decomposition": Comparison(_cmp_decomposition),
    "fk_chain": Comparison(_cmp_fk_chain, _fk_chain_joints, fk_chain_picture),
    "fk_tree": Comparison(_cmp_fk_tree, _fk_tree_joints, fk_tree_picture),
}


def comparison(name: str, course: Mapping[str, Comparison] | None = None) -> Comparison:
    """The comparison ``name``: a built-in one or one of ``course`` (a course module's); KeyError if neither."""
    return COMPARATORS.get(name) or (course or {})[name]


def judge(case: Case, expected: Any, received: Any, rubric: FunctionRubric,
          course: Mapping[str, Comparison] | None = None, boundary: Boundary | None = None) -> Verdict:
    """Judge one case. ``expected`` is the reference's output, or :class:`Raised` when it raised;
    ``rubric.compare`` names a built-in comparison or one of ``course`` (a course module's). A comparator
    that raises on ``received`` (not :class:`Mismatch`) fails the case, its fault noted in ``boundary``."""
    if isinstance(received, Missing):
        return Verdict(False, received.reason)
    if isinstance(received, Raised) and received.ename == "NotImplementedError":
        return Verdict(False, "not implemented yet: replace `raise NotImplementedError()` with your code")
    if isinstance(expected, Raised):
        if isinstance(received, Raised) and received.value_error:
            return Verdict(True)
        got = f"it raised {received.ename}" if isinstance(received, Raised) else f"it returned {describe(received)}"
        if not case.public:  # saying what should happen would give the answer of a hidden case
            return Verdict(False, f"wrong for this input ({got}); the docstring says how invalid input is handled")
        return Verdict(False, f"this input is invalid and should raise ValueError; {got}")
    if isinstance(received, Raised):
        return Verdict(False, f"raised {received.ename}: {received.evalue}")
    comparator = comparison(rubric.compare, course).judge
    return (boundary or Boundary()).guard(
        Stage.COMPARE, rubric.name, case.public, lambda: _compared(comparator, case, expected, received, rubric),
        lambda: Verdict(False, COULD_NOT_COMPARE),
        own=lambda: _compared(comparator, case, expected, expected, rubric))


def _compared(comparator: Comparator, case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    try:
        verdict = comparator(case, expected, received, rubric)
    except Mismatch as exc:
        return Verdict(False, str(exc))
    # plain Python values: a course comparator's numpy bool or float must not reach the result files
    return Verdict(bool(verdict.passed), str(verdict.message),
                   None if verdict.error is None else float(verdict.error), str(verdict.unit))
