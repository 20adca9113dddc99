"""Course module of 03_forward_kinematics: case generators, misconception detectors, independent answers and
the Pinocchio oracle.

FK cases run on shipped robots, robots students have not seen and a synthetic tree with every joint type
(``course/robot_sets.py``, ``kinematics/robots.py``); the oracle for ``forward_kinematics`` is Pinocchio's
FK (``oracle = "pinocchio"``), which is also its independent answer. Conventions: column vectors,
homogeneous transforms ``T = [[R, t], [0, 1]]``, metres and radians.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from ..judge.diagnose import Variants, from_variants
from ..kinematics import geometry as geo
from ..kinematics.robots import pin_fk
from ..kinematics.tree import KinematicTree, random_configuration
from ..model.cases import Case
from . import families
from .independent import answers
from .misconceptions import function_hints, hints
from .protocol import CaseContext, CaseGenerator, CaseRow, CourseOracle, NotebookModule
from .robot_sets import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS

__all__ = ["NOTEBOOK", "fk_chain_variant", "fk_tree_variant", "pinocchio_fk"]


# --- case generators ------------------------------------------------------------------------------

def _transform_inputs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return geo.random_rotation(rng), rng.uniform(-2.0, 2.0, size=3)


#: A public rotation with no symmetry to hide a transpose or a swapped product: about a tilted axis, every
#: entry different; and a translation with three different components.
_TILTED = geo.axis_angle_to_matrix(np.array([1.0, -2.0, 0.5]), 2.1)
_T_TILTED = np.array([0.4, -1.3, 2.2])
#: Public points: no two alike, none on an axis.
_POINTS = np.array([[0.3, -0.7, 1.1], [-1.2, 0.4, 0.25], [2.0, 1.5, -0.6]])


def _make_transform_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("Rz(0.5), t = [1, 2, 3]", (geo.elementary("z", 0.5), np.array([1.0, 2.0, 3.0])), public=True)
    yield CaseRow("a rotation about a tilted axis", (_TILTED, _T_TILTED), public=True)


def _make_transform_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", _transform_inputs(rng))


def _homogeneous(R: np.ndarray, t: np.ndarray | list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _invert_transform_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("Rz(0.5), t = [1, 2, 3]", (_homogeneous(geo.elementary("z", 0.5), [1.0, 2.0, 3.0]),), public=True)
    yield CaseRow("a rotation about a tilted axis", (_homogeneous(_TILTED, _T_TILTED),), public=True)
    yield CaseRow("pure translation", (_homogeneous(np.eye(3), rng.normal(size=3)),), tags=("translation",))


def _invert_transform_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        yield CaseRow(f"random {i}", (_homogeneous(*_transform_inputs(rng)),))


def _transform_points_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    yield CaseRow("two points", (_homogeneous(geo.elementary("z", 0.5), [1.0, 2.0, 3.0]), points), public=True,
                  tags=("batch",))
    yield CaseRow("three points, a rotation about a tilted axis", (_homogeneous(_TILTED, _T_TILTED), _POINTS),
                  public=True, tags=("batch",))
    yield CaseRow("one point as a 1 x 3 array", (_homogeneous(*_transform_inputs(rng)), rng.normal(size=(1, 3))),
                  tags=("batch",))


def _transform_points_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for _ in range(n):
        size = int(rng.integers(2, 40))
        transform = _homogeneous(*_transform_inputs(rng))
        yield CaseRow(f"random batch of {size}", (transform, rng.normal(size=(size, 3))), tags=("batch",))


def _frame_points(public_args: tuple[np.ndarray, ...]) -> CaseGenerator:
    def fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
        yield CaseRow("public", public_args, public=True, tags=("batch",))
        yield CaseRow("three points, a frame about a tilted axis", (_TILTED, _T_TILTED, _POINTS), public=True,
                      tags=("batch",))
        yield CaseRow("one point (3,), a frame about a tilted axis", (_TILTED, _T_TILTED, _POINTS[1]), public=True,
                      tags=("single",))
        yield CaseRow("a single point, not a stack", (*_transform_inputs(rng), rng.normal(size=3)), tags=("single",))

    def random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
        for _ in range(n):
            size = int(rng.integers(1, 30))
            yield CaseRow(f"random batch of {size}", (*_transform_inputs(rng), rng.normal(size=(size, 3))),
                          tags=("batch",))
    return CaseGenerator(fixed, random)


def _fk_chain_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    offsets = np.array([[1.0, 0, 0], [1.0, 0, 0], [0.5, 0, 0]])
    rots = np.array([geo.elementary("z", np.pi / 2), geo.elementary("z", -np.pi / 2), np.eye(3)])
    yield CaseRow("planar L-shape", (offsets, rots), public=True)
    # rotations about different axes do not commute: composing the wrong way (R_i Q) or rotating a link by
    # its child's orientation shows here, as it cannot in a plane
    spatial = np.array([geo.elementary("x", 0.6), geo.elementary("z", 1.1), geo.axis_angle_to_matrix(
        np.array([0.3, 1.0, -0.4]), -0.8), geo.elementary("y", 0.9)])
    links = np.array([[0.2, 0.0, 0.5], [0.7, -0.1, 0.0], [0.0, 0.4, 0.3], [0.5, 0.2, -0.3]])
    yield CaseRow("four joints turning about x, z, a tilted axis and y", (links, spatial), public=True)
    yield CaseRow("one link", (rng.normal(size=(1, 3)), np.array([geo.random_rotation(rng)])), tags=("single",))
    yield CaseRow("straight, no rotation", (rng.normal(size=(4, 3)), np.array([np.eye(3)] * 4)), tags=("identity",))
    yield CaseRow("half turns about tilted axes", (rng.normal(size=(5, 3)), np.array(
        [geo.axis_angle_to_matrix(np.array(axis), np.pi) for axis in families.PI_AXES[5:10]])), tags=("pi",))


def _fk_chain_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for _ in range(n):
        links = int(rng.integers(2, 8))
        rotations = np.array([geo.random_rotation(rng) for _ in range(links)])
        yield CaseRow(f"random chain of {links}", (rng.normal(size=(links, 3)), rotations))


def _forward_kinematics_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    public = np.random.default_rng(0)  # the public configurations have a seed of their own (as released)
    for name in ("double_pendulum", "ur5", "mixed_joints"):  # mixed_joints: every joint type, placements rotated
        tree = ctx.robots.tree(name)
        yield CaseRow(f"{name} (public)", (tree, random_configuration(tree, public)), public=True, tags=("shipped",))
    yield from families.fk_edges(ctx.robots)


#: Every robot of the course with what it is to the students.
_ROBOTS = ([(name, "shipped") for name in STUDENT_ROBOTS] + [(name, "unseen") for name in ORACLE_ROBOTS]
           + [(name, "synthetic") for name in SYNTHETIC_ROBOTS])


def _forward_kinematics_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for name, kind in _ROBOTS:  # every robot once, whatever n
        tree = ctx.robots.tree(name)
        yield CaseRow(f"{name}", (tree, random_configuration(tree, rng)), tags=(kind,))
    for i in range(max(0, n - len(_ROBOTS))):
        name, kind = _ROBOTS[int(rng.integers(len(_ROBOTS)))]
        tree = ctx.robots.tree(name)
        yield CaseRow(f"{name} #{i}", (tree, random_configuration(tree, rng)), tags=(kind,))


CASES = {
    "make_transform": CaseGenerator(_make_transform_fixed, _make_transform_random),
    "invert_transform": CaseGenerator(_invert_transform_fixed, _invert_transform_random),
    "transform_points": CaseGenerator(_transform_points_fixed, _transform_points_random),
    "local_to_global": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]))),
    "global_to_local": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 1.0, 0.0], [2.0, 3.0, 0.0]]))),
    "fk_chain": CaseGenerator(_fk_chain_fixed, _fk_chain_random),
    "forward_kinematics": CaseGenerator(_forward_kinematics_fixed, _forward_kinematics_random),
}


# --- misconceptions -------------------------------------------------------------------------------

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


#: The free-flyer configuration read in Pinocchio's order [t, q_x, q_y, q_z, q_w] instead of [t, q_w, q_v].
_PINOCCHIO_FREE_FLYER = [0, 1, 2, 6, 3, 4, 5]


def fk_tree_variant(tree: KinematicTree, q: np.ndarray, bug: str = "") -> tuple[np.ndarray, np.ndarray]:
    """World placement of every joint, right (``bug=""``) or with one FK mistake of MISCONCEPTIONS."""
    q = np.asarray(q, dtype=float)
    n = len(tree.joints)
    rotations, translations = np.zeros((n, 3, 3)), np.zeros((n, 3))
    for k, joint in enumerate(tree.joints):
        v = q[joint.idx_q:joint.idx_q + joint.nq]
        if bug == "fk_freeflyer_order" and joint.type == "free_flyer":
            v = v[_PINOCCHIO_FREE_FLYER]
        Rq, tq = joint.motion(v)
        Rp, tp = joint.placement
        parent = joint.parent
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


def _wrong_make_transform(case: Case, expected: Any) -> Variants:
    R, t = (np.asarray(a, dtype=float) for a in case.args)
    yield "transposed", _homogeneous(R.T, t)


def _wrong_invert_transform(case: Case, expected: Any) -> Variants:
    T = np.asarray(case.args[0], dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    yield "inverse_translation", _homogeneous(R.T, -t)
    yield "inverse_translation", _homogeneous(R.T, -R @ t)
    yield "transposed", _homogeneous(R, -R.T @ t)
    yield "transposed", _homogeneous(R, -R @ t)


def _wrong_transform_points(case: Case, expected: Any) -> Variants:
    T, points = np.asarray(case.args[0], dtype=float), np.asarray(case.args[1], dtype=float)
    yield "transposed", points @ T[:3, :3] + T[:3, 3]


def _wrong_local_to_global(case: Case, expected: Any) -> Variants:
    R, t, p = (np.asarray(a, dtype=float) for a in case.args)
    yield "transposed", p @ R + t


def _wrong_global_to_local(case: Case, expected: Any) -> Variants:
    R, t, p = (np.asarray(a, dtype=float) for a in case.args)
    yield "inverse_translation", p @ R - t
    yield "transposed", (p - t) @ R.T


def _wrong_fk_chain(case: Case, expected: Any) -> Variants:
    offsets, rotations = (np.asarray(a, dtype=float) for a in case.args)
    for bug in ("fk_order", "fk_child_rotation"):
        yield bug, fk_chain_variant(offsets, rotations, bug)


def _wrong_forward_kinematics(case: Case, expected: Any) -> Variants:
    tree, q = case.args
    for bug in ("fk_placement_rotation", "fk_order", "fk_world_axis", "fk_freeflyer_order", "fk_child_rotation"):
        yield bug, fk_tree_variant(tree, q, bug)


DETECTORS = {
    "make_transform": (from_variants(_wrong_make_transform),),
    "invert_transform": (from_variants(_wrong_invert_transform),),
    "transform_points": (from_variants(_wrong_transform_points),),
    "local_to_global": (from_variants(_wrong_local_to_global),),
    "global_to_local": (from_variants(_wrong_global_to_local),),
    "fk_chain": (from_variants(_wrong_fk_chain),),
    "forward_kinematics": (from_variants(_wrong_forward_kinematics),),
}

# --- independent answers: homogeneous products, Pinocchio ---------------------------------------------

def _apply(T: np.ndarray, points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    flat = np.atleast_2d(p)
    out = np.einsum("ij,nj->ni", T, np.column_stack([flat, np.ones(len(flat))]))[:, :3]
    return out.reshape(p.shape)


def _chain_of_transforms(offsets: Any, rotations: Any) -> tuple[np.ndarray, np.ndarray]:
    T, positions, orientations = np.eye(4), [np.zeros(3)], []
    for o, R in zip(np.asarray(offsets, dtype=float), np.asarray(rotations, dtype=float)):
        T = T @ _homogeneous(R, np.zeros(3))  # rotate at the joint, then walk the link in the new frame
        orientations.append(T[:3, :3].copy())
        T = T @ _homogeneous(np.eye(3), o)
        positions.append(T[:3, 3].copy())
    return np.array(positions), np.array(orientations)


def pinocchio_fk(case: Case, ctx: CaseContext) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's placement of every joint of a ``(tree, q)`` case: (rotations (n, 3, 3), translations (n, 3))."""
    tree, q = case.args
    return pin_fk(ctx.robots.model(tree.name), q)


INDEPENDENT = {**answers({
    "make_transform": _homogeneous, "invert_transform": lambda T: np.linalg.inv(T), "transform_points": _apply,
    "local_to_global": lambda R, t, p: _apply(_homogeneous(R, t), p),
    "global_to_local": lambda R, t, p: _apply(np.linalg.inv(_homogeneous(R, t)), p),
    "fk_chain": _chain_of_transforms,
}), "forward_kinematics": pinocchio_fk}


MISCONCEPTIONS = hints("fk_order", "fk_child_rotation", "fk_placement_rotation", "fk_world_axis", "fk_freeflyer_order",
                       "transposed", "inverse_translation")

NOTEBOOK = NotebookModule(
    cases=CASES, detectors=DETECTORS, independent=INDEPENDENT,
    misconceptions=MISCONCEPTIONS,
    function_hints=function_hints(MISCONCEPTIONS, CASES),
    oracles={"pinocchio": CourseOracle(pinocchio_fk, "fk_tree", "computes FK of a (tree, q) case")})
