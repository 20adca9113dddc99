"""Textbook IK solvers, written from notebook 05's stated contracts alone, as a student who follows its text
would write them: scipy's ``Rotation`` for every rotation (never the grader's or the master's kinematics),
FK recomputed before each joint as the CCD section says, the straight-chain bend its contract names, and the
Levenberg-Marquardt damping rule the ``jacobian_ik`` contract states. ``tests/test_ik_textbook.py`` grades
them on the hidden cases: a hidden case that such code fails is a rule the text does not state.

Quaternions ``[w, x, y, z]`` (scipy's are ``[x, y, z, w]``); a local pose is ``(translations (M, 3),
rotations (M, 4))`` with ``Q_j = Q_parent R_j`` and ``x_j = x_parent + Q_parent t_j``.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["ccd", "damped_least_squares", "fk", "pin_foot", "turn"]

#: Where a solver stops: the end this near the target (m), far inside the 1 cm the grade allows.
SETTLED = 1e-5


def _rotation(wxyz: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.roll(np.asarray(wxyz, dtype=float), -1))


def _wxyz(rotation: Rotation) -> np.ndarray:
    return np.roll(rotation.as_quat(), 1)


def fk(parents: list[int], translations: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, list[Rotation]]:
    """Global positions (M, 3) and orientations (M scipy rotations) of a local pose."""
    positions = np.zeros((len(parents), 3))
    orientations: list[Rotation] = []
    for j, p in enumerate(parents):
        if p < 0:
            positions[j] = translations[j]
            orientations.append(_rotation(rotations[j]))
        else:
            orientations.append(orientations[p] * _rotation(rotations[j]))
            positions[j] = positions[p] + orientations[p].apply(translations[j])
    return positions, orientations


def turn(parents: list[int], rotations: np.ndarray, orientations: list[Rotation], j: int, world: Rotation) -> None:
    """In place: joint j's subtree turned about x_j by the world-frame rotation ``world``."""
    parent = orientations[parents[j]] if parents[j] >= 0 else Rotation.identity()
    rotations[j] = _wxyz(parent.inv() * world * parent * _rotation(rotations[j]))


def _unbend(parents: list[int], translations: np.ndarray, rotations: np.ndarray, chain: list[int],
            target: np.ndarray) -> None:
    """The contracts' start for a straight chain with the target on its line (every turn would be zero):
    each middle joint bent by half a radian."""
    positions = fk(parents, translations, rotations)[0]
    points = np.vstack([positions[chain], target]) - positions[chain[0]]
    if len(chain) < 3 or np.linalg.svd(points, compute_uv=False)[1] >= 1e-9:
        return
    for j in chain[1:-1]:
        positions, orientations = fk(parents, translations, rotations)
        bone = positions[chain[-1]] - positions[j]
        side = np.cross(bone, np.eye(3)[np.argmin(np.abs(bone))])
        turn(parents, rotations, orientations, j, Rotation.from_rotvec(0.5 * side / np.linalg.norm(side)))


def ccd(skeleton: dict, pose: tuple[Any, Any], chain: list[int], target: Any, iterations: int = 100) -> np.ndarray:
    """Cyclic coordinate descent: sweeps from ``chain[-2]`` to ``chain[0]``, each joint turned by the shortest
    rotation (``atan2(|u x v|, u . v)`` about ``u x v``; for opposite directions a half turn about an axis
    across them) taking the direction to the end onto the direction to the target, FK recomputed before every
    joint; stops when the end is within :data:`SETTLED`."""
    parents = skeleton["parents"]
    translations, rotations = (np.array(x, dtype=float) for x in pose)
    target = np.asarray(target, dtype=float)
    _unbend(parents, translations, rotations, chain, target)
    for _ in range(iterations):
        for j in reversed(chain[:-1]):
            positions, orientations = fk(parents, translations, rotations)
            u, v = positions[chain[-1]] - positions[j], target - positions[j]
            axis = np.cross(u, v)
            if np.linalg.norm(axis) >= 1e-12:
                angle = np.arctan2(np.linalg.norm(axis), u @ v)
            elif u @ v < 0 and np.linalg.norm(u) > 1e-12:   # opposite: a half turn across u (_rotation_between's text)
                axis, angle = np.cross(u, np.eye(3)[np.argmin(np.abs(u))]), np.pi
            else:
                continue
            turn(parents, rotations, orientations, j, Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)))
        if np.linalg.norm(fk(parents, translations, rotations)[0][chain[-1]] - target) < SETTLED:
            break
    return rotations


def damped_least_squares(skeleton: dict, pose: tuple[Any, Any], chain: list[int], target: Any,
                         iterations: int = 200, damping: float = 0.05, *, adapt: bool = True) -> np.ndarray:
    """Steps ``J^T (J J^T + lambda^2 I)^-1 e`` of the joints' world-frame rotation vectors, the Jacobian's
    columns ``e_i x (x_end - x_j)``; lambda starts at ``damping``, is raised (x4) while a step would not bring
    the end nearer and lowered (/2, not below ``damping``) after one that does; stops when settled or when no
    step helps. Without ``adapt`` (the rule the contract states left out) every step is taken at ``damping``."""
    parents = skeleton["parents"]
    translations, rotations = (np.array(x, dtype=float) for x in pose)
    target = np.asarray(target, dtype=float)
    _unbend(parents, translations, rotations, chain, target)
    lam = damping
    for _ in range(iterations):
        positions, orientations = fk(parents, translations, rotations)
        error = target - positions[chain[-1]]
        if np.linalg.norm(error) < SETTLED:
            break
        jacobian = np.hstack([np.cross(np.eye(3), positions[chain[-1]] - positions[j]).T for j in chain[:-1]])
        step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + lam ** 2 * np.eye(3), error)
        trial = rotations.copy()
        for k, j in enumerate(chain[:-1]):
            turn(parents, trial, orientations, j, Rotation.from_rotvec(step[3 * k:3 * k + 3]))
        if not adapt or np.linalg.norm(target - fk(parents, translations, trial)[0][chain[-1]]) < np.linalg.norm(error):
            rotations, lam = trial, max(damping, lam / 2)
        elif lam > 1e6:
            break
        else:
            lam *= 4
    return rotations


def pin_foot(skeleton: dict, clip: tuple[Any, Any], chain: list[int], frames: list[int],
             solver: Any = ccd) -> np.ndarray:
    """The clip's rotations (F, M, 4) with ``chain[-1]`` held, on ``frames``, where the clip has it at
    ``frames[0]``: each pinned frame solved by ``solver`` from the clip's own pose of that frame, as the
    contract's text advises."""
    translations, rotations = (np.asarray(x, dtype=float) for x in clip)
    target = fk(skeleton["parents"], translations[frames[0]], rotations[frames[0]])[0][chain[-1]]
    pinned = rotations.copy()
    for f in frames:
        pinned[f] = solver(skeleton, (translations[f], rotations[f]), chain, target)
    return pinned
