"""Course module of 03_forward_kinematics: case generators and misconception detectors, by function name.

FK cases run on shipped robots, robots students have not seen and a synthetic tree with every joint
type (``course/robots.py``); the oracle for ``forward_kinematics`` is Pinocchio. Conventions: column
vectors, homogeneous transforms ``T = [[R, t], [0, 1]]``, metres and radians.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from ..judge.cases import Case, CaseContext, CaseGenerator, Row
from ..judge.diagnose import Variants, from_variants
from . import families
from . import geometry as geo
from .forbidden import FORBIDDEN_NAMES as FORBIDDEN_NAMES  # the course's default for the rubric
from .misconceptions import hints
from .robots import ORACLE_ROBOTS, STUDENT_ROBOTS, SYNTHETIC_ROBOTS
from .tree import KinematicTree, random_configuration

__all__ = ["CASES", "DETECTORS", "MISCONCEPTIONS", "fk_chain_variant", "fk_tree_variant"]


# --- case generators ------------------------------------------------------------------------------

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
    yield "one point as a 1 x 3 array", (_homogeneous(*_transform_inputs(rng)), rng.normal(size=(1, 3))), {}, False, ("batch",)
    for _ in range(n):
        size = int(rng.integers(2, 40))
        transform = _homogeneous(*_transform_inputs(rng))
        yield f"random batch of {size}", (transform, rng.normal(size=(size, 3))), {}, False, ("random", "batch")


def _frame_points(public_args: tuple[np.ndarray, ...]) -> CaseGenerator:
    def generate(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[Row]:
        yield "public", public_args, {}, True, ("batch",)
        yield "a single point, not a stack", (*_transform_inputs(rng), rng.normal(size=3)), {}, False, ("single",)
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


CASES = {
    "make_transform": _make_transform, "invert_transform": _invert_transform,
    "transform_points": _transform_points,
    "local_to_global": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]))),
    "global_to_local": _frame_points((geo.elementary("z", 0.5), np.array([1.0, 1.0, 0.0]),
                                      np.array([[1.0, 1.0, 0.0], [2.0, 3.0, 0.0]]))),
    "fk_chain": _fk_chain, "forward_kinematics": _forward_kinematics,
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


def _wrong_fk_chain(case: Case, expected: Any) -> Variants:
    offsets, rotations = (np.asarray(a, dtype=float) for a in case.args)
    for bug in ("fk_order", "fk_child_rotation"):
        yield bug, fk_chain_variant(offsets, rotations, bug)


def _wrong_forward_kinematics(case: Case, expected: Any) -> Variants:
    tree, q = case.args
    for bug in ("fk_placement_rotation", "fk_order", "fk_world_axis", "fk_freeflyer_order", "fk_child_rotation"):
        yield bug, fk_tree_variant(tree, q, bug)


DETECTORS = {
    "fk_chain": (from_variants(_wrong_fk_chain),),
    "forward_kinematics": (from_variants(_wrong_forward_kinematics),),
}

MISCONCEPTIONS = hints("fk_order", "fk_child_rotation", "fk_placement_rotation", "fk_world_axis",
                       "fk_freeflyer_order")
