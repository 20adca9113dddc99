"""Course module of 05_inverse_kinematics: IK cases, and comparisons by what a pose does, not by one pose.

IK answers are not unique, so the IK functions are never compared with the master's pose: their
comparisons (``ik_*``) judge a returned pose by its properties, computed here by forward kinematics of
the returned local rotations: the end within ``tol`` of the target or, out of reach, within ``tol`` of the
nearest point the chain can reach (:func:`reach_bound`); unit quaternions; the joints off the chain
unchanged; finite numbers. The end Jacobian's expected values come from Pinocchio (``oracle =
"pinocchio_jacobian"``: a spherical joint per BVH joint), not from the master.

Skeletons are notebook 04's dicts (``names``, ``parents`` with -1 for the root, ``offsets`` (M, 3),
``channels``); a local pose is ``(translations (M, 3), rotations (M, 4))`` with ``Q_j = Q_parent R_j``,
``x_j = x_parent + Q_parent t_j`` (the root's t and R its global position and orientation); a chain is a
list of joint indices, each the parent of the next, of which ``chain[:-1]`` turn. Quaternions
``[w, x, y, z]``, metres, radians (degrees in channel values). Hidden cases use skeletons students have
not seen (``character_animation.random_skeleton``: other offsets, deep chains, several End Sites) and
targets inside the reachable set, 1% inside its outer edge, beyond it, nearer than its inner bound, on a joint
and on a straight chain's axis.
"""
from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UsageError
from ..judge.compare import Comparison, array_of, describe
from ..kinematics import geometry as geo
from ..model.cases import Case
from ..model.values import Raised
from ..model.verdicts import Mismatch, Verdict
from ..rubric import FunctionRubric
from .bvh_independent import read_bvh
from .character_animation import TAIT_BRYAN, random_skeleton, rotation_angles
from .independent import answers, invalid, rotation, to_wxyz
from .misconceptions import hints
from .protocol import CaseContext, CaseGenerator, CaseRow, CourseOracle, NotebookModule

__all__ = ["NOTEBOOK", "ARM", "arm_pose", "fk_local", "reach_bound", "chain_of", "straight_chain",
           "pinocchio_jacobian", "finite_difference_jacobian", "turn_world", "compare_ik_pose", "compare_two_bone",
           "compare_local_pose", "compare_channels", "compare_joint_path", "chain_picture"]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


# --- the kinematics the comparisons need (the grader's own, never the student's) ----------------------

def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def _conj(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[:1], -q[1:]])


def fk_local(parents: list[int], translations: Any, rotations: Any) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (M, 3) and unit orientations (M, 4) of a local pose; rotations are normalised first
    (whether they are unit is judged apart)."""
    t = np.asarray(translations, dtype=float)
    r = np.asarray(rotations, dtype=float)
    r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    positions, orientations = np.zeros_like(t), np.zeros_like(r)
    for j, p in enumerate(parents):
        if p < 0:
            positions[j], orientations[j] = t[j], r[j]
        else:
            orientations[j] = _mul(orientations[p], r[j])
            positions[j] = positions[p] + geo.quat_to_matrix(orientations[p]) @ t[j]
    return positions, orientations


def turn_world(parents: list[int], rotations: np.ndarray, orientations: np.ndarray, j: int, q: np.ndarray) -> np.ndarray:
    """A copy of ``rotations`` (M, 4) with joint j's subtree turned about x_j by the world-frame rotation q (4,):
    ``R_j <- Q_p^-1 q Q_p R_j`` with ``orientations`` (M, 4) the pose's global ones."""
    out = np.array(rotations, dtype=float)
    Q_p = orientations[parents[j]] if parents[j] >= 0 else IDENTITY
    out[j] = _mul(_conj(Q_p), _mul(q, _mul(Q_p, out[j])))
    return out


def bone_lengths(translations: Any, chain: list[int]) -> np.ndarray:
    """The lengths (n,) of the chain's bones: |t| of every joint after the first."""
    return np.linalg.norm(np.asarray(translations, dtype=float)[list(chain[1:])], axis=-1)


def reach_bound(distance: float, lengths: np.ndarray) -> float:
    """The least distance (m) from a target at ``distance`` from the chain's first joint that the chain's end
    can be: 0 inside the annulus ``[max(0, 2 max(l) - sum(l)), sum(l)]`` a chain of ball joints reaches,
    else the distance to the annulus."""
    total = float(np.sum(lengths))
    nearest = max(0.0, 2 * float(np.max(lengths)) - total)
    return max(0.0, distance - total, nearest - distance)


# --- skeletons and chains -------------------------------------------------------------------------

#: The notebook's arm (its public checks): hips, shoulder, elbow, wrist and its End Site, a hip and a knee.
ARM: dict[str, Any] = {"names": ["hips", "shoulder", "elbow", "wrist", "wrist_end", "hip", "knee"],
       "parents": [-1, 0, 1, 2, 3, 0, 5],
       "offsets": np.array([[0.0, 1.0, 0.0], [0.2, 0.4, 0.0], [0.3, 0.0, 0.0], [0.0, 0.25, 0.1],
                            [0.05, 0.0, 0.0], [-0.1, -0.1, 0.0], [0.0, -0.45, 0.0]]),
       "channels": [["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"],
                    ["Zrotation", "Xrotation", "Yrotation"], ["Zrotation", "Xrotation", "Yrotation"],
                    ["Zrotation", "Xrotation", "Yrotation"], [], ["Zrotation", "Xrotation", "Yrotation"], []]}
ARM_ROTVECS = np.array([[0.0, 0.3, 0.0], [0.0, 0.0, 0.4], [0.2, -0.3, 0.5], [0.1, 0.1, 0.0],
                        [0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
ARM_CHAIN = [1, 2, 3, 4]


def _rotvec_quat(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    return IDENTITY.copy() if angle < 1e-15 else np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * v / angle])


def arm_pose() -> tuple[np.ndarray, np.ndarray]:
    """The notebook's ``ARM_POSE``: the offsets and the rotations of ``ARM_ROTVECS``."""
    return ARM["offsets"].copy(), np.array([_rotvec_quat(v) for v in ARM_ROTVECS])


def random_pose(rng: np.random.Generator, skeleton: dict) -> tuple[np.ndarray, np.ndarray]:
    """A local pose of a skeleton: its offsets, the root somewhere near the origin, random rotations."""
    translations = np.array(skeleton["offsets"], dtype=float)
    translations[0] = rng.normal(size=3) * 0.3
    return translations, np.array([geo.random_unit(rng, 4) for _ in skeleton["names"]])


def chain_of(skeleton: dict, end: int, joints: int) -> list[int]:
    """The chain of ``joints`` joints ending at ``end``, walking parents (shorter when the root comes first)."""
    chain = [end]
    while len(chain) < joints and skeleton["parents"][chain[0]] >= 0:
        chain.insert(0, skeleton["parents"][chain[0]])
    return chain


def straight_chain(pose: tuple[np.ndarray, np.ndarray], chain: list[int], direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose with the chain's bones along one line: each bone's translation turned onto ``direction``
    (its length kept) and the chain's rotations the identity, so the chain points along Q_first direction."""
    translations, rotations = (np.array(x, dtype=float) for x in pose)
    for j in chain[1:]:
        translations[j] = np.linalg.norm(translations[j]) * direction / np.linalg.norm(direction)
    rotations[chain[:-1]] = IDENTITY
    return translations, rotations


def _leaves(skeleton: dict) -> list[int]:
    return [j for j in range(len(skeleton["names"])) if j not in skeleton["parents"]]


# --- case generators ------------------------------------------------------------------------------

def _orientation_variants(rng: np.random.Generator, orientations: np.ndarray) -> np.ndarray:
    """Orientations as a caller may pass them: some negated, some scaled (not unit)."""
    signs = rng.choice([-1.0, 1.0], size=(len(orientations), 1))
    return orientations * signs * rng.uniform(0.5, 2.0, size=(len(orientations), 1))


def _global_to_local_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    positions, orientations = fk_local(ARM["parents"], *arm_pose())
    yield CaseRow("the arm", (ARM["parents"], positions, orientations), public=True)
    skeleton = random_skeleton(np.random.default_rng(5), 8, end_sites=2)
    positions, orientations = fk_local(skeleton["parents"], *random_pose(np.random.default_rng(6), skeleton))
    yield CaseRow("a skeleton of 8 with two End Sites, general rotations", (skeleton["parents"], positions, orientations),
                  public=True)
    for label, skeleton, tags in (("deep chain of 20", random_skeleton(rng, 20, chain=True), ("deep",)),
                                  ("five children of the root", random_skeleton(rng, 9, root_children=5), ("branching",)),
                                  ("a joint with two End Sites", random_skeleton(rng, 6, end_sites=2), ("two_end_sites",))):
        positions, orientations = fk_local(skeleton["parents"], *random_pose(rng, skeleton))
        yield CaseRow(label, (skeleton["parents"], positions, orientations), tags=tags)
    skeleton = random_skeleton(rng, 7)
    positions, orientations = fk_local(skeleton["parents"], *random_pose(rng, skeleton))
    yield CaseRow("orientations not unit, some negated", (skeleton["parents"], positions,
                                                          _orientation_variants(rng, orientations)), tags=("not_unit",))
    translations, rotations = random_pose(rng, skeleton)
    rotations[:] = [np.cos(np.pi / 2 - 1e-9), 0.0, np.sin(np.pi / 2 - 1e-9), 0.0]   # half turns, w ~ 0
    yield CaseRow("half turns at every joint", (skeleton["parents"], *fk_local(skeleton["parents"], translations, rotations)),
                  tags=("pi",))


def _global_to_local_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(2, 12)))
        yield CaseRow(f"random skeleton #{i}", (skeleton["parents"], *fk_local(skeleton["parents"],
                                                                                  *random_pose(rng, skeleton))))


def _channels(order: str, positions: str = "") -> list[str]:
    rotations = [a + "rotation" for a in order]
    moved = ["Xposition", "Yposition", "Zposition"]
    return {"": rotations, "first": moved + rotations, "last": rotations + moved}[positions]


def _euler_quat(order: str, degrees: np.ndarray) -> np.ndarray:
    q = IDENTITY.copy()
    for axis, angle in zip(order, np.radians(degrees)):
        q = _mul(q, _rotvec_quat(np.eye(3)["XYZ".index(axis)] * angle))
    return q


def _local_to_channels_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("30° about z, ZXY with positions first", (_channels("ZXY", "first"), [0.0, 1.0, 0.0],
                                                            _rotvec_quat(np.array([0, 0, np.radians(30)])), [0.0, 1.0, 0.0]),
                  public=True)
    yield CaseRow("a general rotation, YXZ, position channels after the rotations",
                  (_channels("YXZ", "last"), [0.3, -0.2, 0.5], geo.random_unit(np.random.default_rng(7), 4),
                   [0.1, 0.1, 0.1]), public=True, tags=("positions_after",))
    yield CaseRow("a non-cyclic order XZY, w < 0", (_channels("XZY"), [0.0, 0.2, 0.0],
                                                    -np.abs(geo.random_unit(np.random.default_rng(8), 4)), [0.0, 0.2, 0.0]),
                  public=True, tags=("negative_w",))
    # public, because check must show them: angles beyond 90° (where arctan loses the quadrant arctan2 keeps),
    # and gimbal lock (the first and third axes line up, the general formulas divide 0 by 0)
    yield CaseRow("ZYX, the first and last angles beyond 90°", (_channels("ZYX"), [0.0, 0.2, 0.0],
                                                                 _euler_quat("ZYX", np.array([135.0, 25.0, -110.0])),
                                                                 [0.0, 0.2, 0.0]), public=True)
    yield CaseRow("gimbal lock: ZXY with its middle angle 90°", (_channels("ZXY"), [0.0, 0.1, 0.0],
                                                                  _euler_quat("ZXY", np.array([150.0, 90.0, -20.0])),
                                                                  [0.0, 0.1, 0.0]), public=True, tags=("gimbal",))
    for order in TAIT_BRYAN:
        yield CaseRow(f"order {order}", (_channels(order), [0.0, 0.3, 0.0], geo.random_unit(rng, 4), [0.0, 0.3, 0.0]),
                      tags=("order", order))
    for order in ("ZXY", "XYZ", "ZYX"):
        for middle in (90.0, -90.0):
            angles = np.array([rng.uniform(-180, 180), middle, rng.uniform(-180, 180)])
            yield CaseRow(f"gimbal lock in {order}", (_channels(order), [0.0, 0.1, 0.0], _euler_quat(order, angles),
                                                      [0.0, 0.1, 0.0]), tags=("gimbal", order))
    yield CaseRow("near 180° about a tilted axis", (_channels("YZX", "first"), [1.0, 2.0, 3.0],
                                                   np.array([1e-7, *geo.random_unit(rng)]), [0.5, 0.5, 0.5]),
                  tags=("near_180",))
    yield CaseRow("two rotation channels (not a general rotation)", (["Zrotation", "Xrotation"], [0.0, 0.1, 0.0],
                                                                     geo.random_unit(rng, 4), [0.0, 0.1, 0.0]),
                  tags=("invalid",))


def _local_to_channels_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        order = str(rng.choice(TAIT_BRYAN))
        offset = rng.normal(size=3) * 0.3
        yield CaseRow(f"random {order} #{i}", (_channels(order, str(rng.choice(["", "first", "last"]))),
                                                offset + rng.normal(size=3) * 0.1, geo.random_unit(rng, 4), offset))


def _joint_path_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("the wrist's End Site to the knee", (ARM, "wrist_end", "knee"), public=True)
    yield CaseRow("the shoulder down to the wrist's End Site", (ARM, "shoulder", "wrist_end"), public=True)
    yield CaseRow("the knee up to the hips", (ARM, "knee", "hips"), public=True)
    yield CaseRow("a joint to itself", (ARM, "elbow", "elbow"), public=True, tags=("same",))
    skeleton = random_skeleton(rng, 12, end_sites=2)
    leaves = _leaves(skeleton)
    names = skeleton["names"]
    yield CaseRow("between two End Sites of one joint", (skeleton, names[leaves[0]], names[leaves[1]]), tags=("siblings",))
    yield CaseRow("from one leaf to another", (skeleton, names[leaves[0]], names[leaves[-1]]))
    yield CaseRow("from the root to a leaf", (skeleton, names[0], names[leaves[-1]]), tags=("root",))
    deep = random_skeleton(rng, 20, chain=True)
    yield CaseRow("up a deep chain of 20", (deep, deep["names"][-1], deep["names"][3]), tags=("deep",))
    branching = random_skeleton(rng, 9, root_children=5)
    ends = _leaves(branching)
    yield CaseRow("between branches of the root", (branching, branching["names"][ends[1]], branching["names"][ends[3]]),
                  tags=("branching",))


def _joint_path_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(3, 14)))
        a, b = rng.choice(len(skeleton["names"]), size=2)
        yield CaseRow(f"random pair #{i}", (skeleton, skeleton["names"][a], skeleton["names"][b]))


def _two_bone(rng: np.random.Generator, l1: float, l2: float, distance: float) -> tuple[np.ndarray, ...]:
    """(a, b, c, target, pole) of a chain with bones l1, l2 and a target at ``distance`` from a."""
    a = rng.normal(size=3)
    b = a + l1 * geo.random_unit(rng)
    c = b + l2 * geo.random_unit(rng)
    u = geo.random_unit(rng)
    pole = a + np.cross(u, geo.random_unit(rng)) + 0.3 * u
    return a, b, c, a + distance * u, pole


def _two_bone_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("reachable, bent toward the pole", ([0, 0, 0], [1, 0, 0], [1, 1, 0], [1.2, 0.5, 0.3], [0, 0, 1]), public=True)
    yield CaseRow("out of reach: straight", ([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 3, 0], [0, 0, 1]), public=True,
                  tags=("unreachable",))
    yield CaseRow("unequal bones, tilted pole", _two_bone(np.random.default_rng(9), 0.45, 0.3, 0.5), public=True)
    for label, d, tags in (("reachable", 0.6, ()), ("exactly at full reach", 0.75, ("boundary",)),
                           ("exactly at the inner bound", 0.15, ("boundary",)), ("beyond reach", 1.3, ("unreachable",)),
                           ("nearer than the inner bound", 0.05, ("unreachable",))):
        yield CaseRow(label, _two_bone(rng, 0.45, 0.3, d), tags=tags)
    a, b, c, target, _ = _two_bone(rng, 0.4, 0.4, 0.3)
    u = (target - a) / np.linalg.norm(target - a)
    yield CaseRow("equal bones, the pole nearly on the axis", (a, b, c, target, a + 2 * u + 1e-3 * np.cross(u, [0.6, 0.8, 0])),
                  tags=("pole",))
    yield CaseRow("the pole behind the root", (a, b, c, target, a - 2 * u + np.cross(u, [0.0, 0.6, 0.8])), tags=("pole",))


def _two_bone_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        l1, l2 = rng.uniform(0.1, 1.0, size=2)
        yield CaseRow(f"random #{i}", _two_bone(rng, l1, l2, rng.uniform(abs(l1 - l2), l1 + l2)))


def _target_at(pose: tuple[np.ndarray, np.ndarray], skeleton: dict, chain: list[int], rng: np.random.Generator,
               fraction: float) -> np.ndarray:
    """A target in a random direction from the chain's first joint, ``fraction`` of the chain's length away."""
    start = fk_local(skeleton["parents"], *pose)[0][chain[0]]
    return start + fraction * float(np.sum(bone_lengths(pose[0], chain))) * geo.random_unit(rng)


def _ik_public() -> Iterator[CaseRow]:
    """The public rows of CCD and DLS, on the arm: each kind of target the hidden rows hold on unseen skeletons
    (check must show a solver that fails one: NaN at a target on a joint, a straight chain stuck on its axis)."""
    pose = arm_pose()
    yield CaseRow("the arm, a reachable target", (ARM, pose, ARM_CHAIN, [0.5, 1.2, 0.3]), public=True)
    yield CaseRow("the arm, out of reach", (ARM, pose, ARM_CHAIN, [0.5, 2.5, -0.5]), public=True, tags=("unreachable",))
    positions = fk_local(ARM["parents"], *pose)[0]
    yield CaseRow("the arm, the target on the shoulder itself", (ARM, pose, ARM_CHAIN, positions[1]), public=True,
                  tags=("on_joint",))
    direction = np.array([1.0, 0.2, 0.0]) / np.linalg.norm([1.0, 0.2, 0.0])
    straight = straight_chain(pose, ARM_CHAIN, direction)
    shoulder, hips = (x[k] for x, k in zip(fk_local(ARM["parents"], *straight), (1, 0)))
    axis = geo.quat_to_matrix(hips) @ direction   # the chain's line: every turn on it is 0 or a half turn
    yield CaseRow("the arm straight, the target on its axis within reach", (ARM, straight, ARM_CHAIN, shoulder + 0.3 * axis),
                  public=True, tags=("axis",))
    yield CaseRow("the arm straight, the target on its axis beyond reach", (ARM, straight, ARM_CHAIN, shoulder + axis),
                  public=True, tags=("axis", "unreachable"))
    # two bones: with a target on the middle joint the chain's points lie in one plane; out of reach it ends straight
    yield CaseRow("the shoulder to the wrist (two bones), the target on the elbow",
                  (ARM, pose, ARM_CHAIN[:-1], positions[2]), public=True, tags=("on_joint",))
    yield CaseRow("the shoulder to the wrist (two bones), out of reach", (ARM, pose, ARM_CHAIN[:-1], [0.9, 1.6, 0.4]),
                  public=True, tags=("unreachable", "straightened"))
    behind = positions[1] + 0.4 * (positions[1] - positions[4]) / np.linalg.norm(positions[1] - positions[4])
    yield CaseRow("the arm, a target behind the shoulder (turns beyond 90°)", (ARM, pose, ARM_CHAIN, behind), public=True)
    # a deep chain out of reach takes every sweep of the budget: a quaternion's norm drift, which grows at each
    # product of a chain of turns, shows there and not on the arm (its own draws: the grading stream is as before)
    rng = np.random.default_rng(1)
    deep = random_skeleton(rng, 10, chain=True)
    deep_chain = chain_of(deep, len(deep["names"]) - 1, 9)
    deep_pose = random_pose(rng, deep)
    yield CaseRow("a deep chain of 8 bones, out of reach", (deep, deep_pose, deep_chain,
                                                            _target_at(deep_pose, deep, deep_chain, rng, 1.5)),
                  public=True, tags=("unreachable", "deep"))


def _ik_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    """DLS's fixed rows: the public rows, then the hidden ones (CCD's add rows of its own: ``_ccd_fixed``)."""
    yield from _ik_public()
    yield from _ik_hidden(rng)


def _ik_hidden(rng: np.random.Generator) -> Iterator[CaseRow]:
    """The hidden rows of CCD and DLS: unseen skeletons, every kind of target, each kind once where its run is
    long (a target at or beyond the edge of reach takes a solver's whole budget: the public rows hold those kinds
    on the arm and on a deep chain)."""
    # CCD and DLS creep toward a target at exactly full reach (the error falls like 1 / iterations) and spend every
    # iteration there: the edge row is 1% inside it, where a DLS that never lowers its damping still misses by
    # over 1 cm and the master settles in a sixth of the CPU. Each skeleton draws all three targets, those it is
    # not asked included, so that the rows after them and the random rows are drawn as before.
    skeletons = (("an unseen skeleton, a chain of 3 bones", random_skeleton(rng, 8, end_sites=2), 4,
                  ("reachable", "edge", "beyond")),
                 ("a deep chain of 8 bones", random_skeleton(rng, 14, chain=True), 9, ("reachable",)),
                 ("a chain of 2 bones", random_skeleton(rng, 6), 3, ("reachable",)))
    kinds = {"reachable": ("reachable", 0.6, ()), "edge": ("1% inside full reach", 0.99, ("boundary",)),
             "beyond": ("beyond reach", 1.6, ("unreachable",))}
    for label, skeleton, joints, asked in skeletons:
        chain = chain_of(skeleton, _leaves(skeleton)[0], joints)
        pose = random_pose(rng, skeleton)
        targets = {kind: _target_at(pose, skeleton, chain, rng, fraction) for kind, (_, fraction, _) in kinds.items()}
        for kind in asked:
            target_label, _, tags = kinds[kind]
            yield CaseRow(f"{label}, {target_label}", (skeleton, pose, chain, targets[kind]), tags=tags)
        positions = fk_local(skeleton["parents"], *pose)[0]
        yield CaseRow(f"{label}, the target on a joint of the chain", (skeleton, pose, chain, positions[chain[1]]),
                      tags=("on_joint",))
    skeleton = random_skeleton(rng, 7, chain=True)
    chain = chain_of(skeleton, len(skeleton["names"]) - 1, 5)
    pose = random_pose(rng, skeleton)
    pose[0][chain[2]] *= 4.0 / np.linalg.norm(pose[0][chain[2]])   # one bone longer than all the others together
    # 1 m from the first joint, well inside the 2.9 m the end never comes nearer than (nearer still, DLS creeps longer)
    yield CaseRow("one bone longer than the rest, the target too near", (skeleton, pose, chain,
                                                                         _target_at(pose, skeleton, chain, rng, 0.2)),
                  tags=("unreachable", "inner"))
    straight = straight_chain(random_pose(rng, skeleton), chain, geo.random_unit(rng))
    positions = fk_local(skeleton["parents"], *straight)[0]
    axis = positions[chain[-1]] - positions[chain[0]]
    yield CaseRow("a straight chain, the target on its axis within reach", (skeleton, straight, chain,
                                                                            positions[chain[0]] + 0.5 * axis), tags=("axis",))
    yield CaseRow("a straight chain, the target on its axis beyond reach", (skeleton, straight, chain,
                                                                            positions[chain[0]] + 1.5 * axis),
                  tags=("axis", "unreachable"))
    near_axis = positions[chain[0]] + 0.5 * axis + 1e-3 * np.cross(axis, geo.random_unit(rng)) / np.linalg.norm(axis)
    yield CaseRow("a straight chain, the target off its axis by 1 mm", (skeleton, straight, chain, near_axis),
                  tags=("singular",))


def _straightened_row() -> CaseRow:
    """A chain of two bones, its target out of reach: the end must stay where the chain comes nearest once it is
    straight (a solver that keeps turning a straight chain off its line, or stops bent, ends too far)."""
    rng = np.random.default_rng(27)   # its own draws: the grading stream, and so the random rows, are as before
    found = 0
    while True:
        skeleton = random_skeleton(rng, 6)
        chain = chain_of(skeleton, _leaves(skeleton)[0], 3)
        pose = random_pose(rng, skeleton)
        if len(chain) == 3:
            found += 1
            target = _target_at(pose, skeleton, chain, rng, float(rng.uniform(1.2, 1.6)))
            # the second chain drawn: the first one's target a CCD that keeps turning a straight chain still reaches
            if found == 2:
                return CaseRow("a chain of 2 bones, a target out of reach", (skeleton, pose, chain, target),
                               tags=("unreachable", "straightened"))


def _ccd_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    """CCD's fixed rows: the IK rows with one public row more, then an out-of-reach target for a chain of two bones."""
    yield from _ik_public()
    # one bone, the target behind it on its line: CCD's turn there is a half turn about an axis across the bone
    # (DLS's Jacobian has no row along the bone: its step is 0, and it is not asked this)
    pose = arm_pose()
    positions = fk_local(ARM["parents"], *pose)[0]
    yield CaseRow("the wrist alone (one bone), the target on its line behind the wrist",
                  (ARM, pose, [3, 4], 2 * positions[3] - positions[4]), public=True, tags=("axis",))
    yield from _ik_hidden(rng)
    yield _straightened_row()


def _ik_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(4, 12)))
        end = int(rng.choice(_leaves(skeleton)))
        chain = chain_of(skeleton, end, int(rng.integers(3, 6)))
        if len(chain) < 2:
            continue
        pose = random_pose(rng, skeleton)
        # not within 10% of full reach, where CCD converges like 1/iterations (the fixed edge row is 1% inside, on a
        # chain of 3 bones): a textbook solver would fail a random row there within the budget the contract gives
        share = float(rng.uniform(0.2, 0.9) if rng.uniform() < 0.8 else rng.uniform(1.1, 1.3))
        yield CaseRow(f"random chain #{i}", (skeleton, pose, chain, _target_at(pose, skeleton, chain, rng, share)))


def _jacobian_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("the arm, from the shoulder to the wrist's End Site", (ARM, arm_pose(), ARM_CHAIN), public=True)
    yield CaseRow("the arm, one bone", (ARM, arm_pose(), [3, 4]), public=True)
    for label, skeleton, joints in (("an unseen skeleton, 3 bones", random_skeleton(rng, 8, end_sites=2), 4),
                                    ("a deep chain of 10 bones", random_skeleton(rng, 14, chain=True), 11)):
        chain = chain_of(skeleton, _leaves(skeleton)[-1], joints)
        yield CaseRow(label, (skeleton, random_pose(rng, skeleton), chain))
    skeleton = random_skeleton(rng, 6, chain=True)
    chain = chain_of(skeleton, 5, 5)
    yield CaseRow("a straight chain (singular)", (skeleton, straight_chain(random_pose(rng, skeleton), chain,
                                                                           geo.random_unit(rng)), chain), tags=("singular",))


def _jacobian_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(3, 12)))
        chain = chain_of(skeleton, int(rng.choice(_leaves(skeleton))), int(rng.integers(2, 6)))
        if len(chain) >= 2:
            yield CaseRow(f"random chain #{i}", (skeleton, random_pose(rng, skeleton), chain))


CASES = {"global_to_local": CaseGenerator(_global_to_local_fixed, _global_to_local_random),
         "local_to_channels": CaseGenerator(_local_to_channels_fixed, _local_to_channels_random),
         "joint_path": CaseGenerator(_joint_path_fixed, _joint_path_random),
         "two_bone_ik": CaseGenerator(_two_bone_fixed, _two_bone_random),
         "ccd_ik": CaseGenerator(_ccd_fixed, _ik_random),
         "end_jacobian": CaseGenerator(_jacobian_fixed, _jacobian_random),
         "jacobian_ik": CaseGenerator(_ik_fixed, _ik_random)}


# --- comparisons by properties ----------------------------------------------------------------------

def _unit(quats: np.ndarray, what: str) -> Verdict | None:
    norms = np.linalg.norm(quats, axis=-1)
    worst = int(np.argmax(np.abs(norms - 1)))
    if abs(norms[worst] - 1) > 1e-6:
        return Verdict(False, f"{what} should be unit quaternions; joint {worst}'s has norm {norms[worst]:.6g} "
                              "(normalise after composing)")
    return None


def compare_ik_pose(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """Local rotations (M, 4) an IK solver returned for ``(skeleton, pose, chain, target)``: finite, unit, the
    joints off ``chain[:-1]`` unchanged (up to sign, 1e-9 rad), and the end (FK of them) within ``tol`` of the
    target beyond :func:`reach_bound`. ``expected`` (the master's pose) gives only the shape."""
    skeleton, (translations, rotations_in), chain, target = case.args
    rotations = array_of(received, np.shape(expected), "the rotations")
    if (verdict := _unit(rotations, "the rotations")) is not None:
        return verdict
    rotations_in = np.asarray(rotations_in, dtype=float)
    moving = set(chain[:-1])
    off = [j for j in range(len(rotations)) if j not in moving]
    if off:
        turned = rotation_angles(rotations[off] / np.linalg.norm(rotations[off], axis=-1, keepdims=True),
                                 rotations_in[off] / np.linalg.norm(rotations_in[off], axis=-1, keepdims=True))
        if turned.max() > 1e-9:
            j = off[int(np.argmax(turned))]
            return Verdict(False, f"joint {j} ({skeleton['names'][j]}) is off the chain but turned by "
                                  f"{np.degrees(turned.max()):.3g}°: only chain[:-1] may turn")
    positions = fk_local(skeleton["parents"], translations, rotations)[0]
    start = positions[chain[0]]
    target = np.asarray(target, dtype=float)
    bound = reach_bound(float(np.linalg.norm(target - start)), bone_lengths(translations, chain))
    miss = float(np.linalg.norm(positions[chain[-1]] - target)) - bound
    if miss > rubric.tol:
        where = "from the target" if bound == 0 else "further from the target than the chain can come"
        return Verdict(False, f"the end ({skeleton['names'][chain[-1]]}) is {miss:.4g} m {where}", miss, "m")
    return Verdict(True, error=max(miss, 0.0), unit="m")


def compare_two_bone(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """New positions (3, 3) ``[a, b', c']`` for ``(a, b, c, target, pole)``: a kept, both lengths kept (1e-9
    relative), c' within ``tol`` of the target or (out of reach) of the nearest reachable point on the ray
    a -> target, b' on the pole's side of the line a-target."""
    a, b, c, target, pole = (np.asarray(x, dtype=float) for x in case.args)
    new = array_of(received, (3, 3), "the positions [a, b', c']")
    l1, l2 = np.linalg.norm(b - a), np.linalg.norm(c - b)
    if np.linalg.norm(new[0] - a) > 1e-9:
        return Verdict(False, f"the root a moved by {np.linalg.norm(new[0] - a):.3g} m; it must stay")
    for name, got, want in (("a-b", np.linalg.norm(new[1] - new[0]), l1), ("b-c", np.linalg.norm(new[2] - new[1]), l2)):
        if abs(got - want) > 1e-9 * max(1.0, float(want)):
            return Verdict(False, f"the bone {name} is {got:.6g} m long; it was {want:.6g} m", abs(got - want), "m")
    d = float(np.linalg.norm(target - a))
    u = (target - a) / d
    goal = a + np.clip(d, abs(l1 - l2), l1 + l2) * u
    miss = float(np.linalg.norm(new[2] - goal))
    if miss > rubric.tol:
        what = "the target" if np.allclose(goal, target) else "the nearest point it can reach toward the target"
        return Verdict(False, f"the end is {miss:.4g} m from {what}", miss, "m")
    side = (pole - a) - ((pole - a) @ u) * u
    bend = (new[1] - a) - ((new[1] - a) @ u) * u
    if np.linalg.norm(bend) > 1e-6 and bend @ side < 0:
        return Verdict(False, "the middle joint bends away from the pole (it should be on the pole's side)")
    return Verdict(True, error=miss, unit="m")


def compare_local_pose(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """A local pose ``(translations (M, 3), rotations (M, 4))`` of ``(parents, positions, orientations)``:
    unit rotations with w >= 0, and FK of it within ``tol`` m and ``angle_tol`` rad (either sign) of the pose."""
    parents, positions, orientations = case.args
    if not (isinstance(received, tuple) and len(received) == 2):
        raise Mismatch(f"should return a tuple (translations, rotations), got {describe(received)}")
    translations = array_of(received[0], np.shape(expected[0]), "the translations")
    rotations = array_of(received[1], np.shape(expected[1]), "the rotations")
    if (verdict := _unit(rotations, "the rotations")) is not None:
        return verdict
    if rotations[:, 0].min() < -1e-12:
        return Verdict(False, f"joint {int(np.argmin(rotations[:, 0]))}'s rotation has w < 0 (the contract asks w >= 0)")
    got_positions, got_orientations = fk_local(parents, translations, rotations)
    want = np.asarray(orientations, dtype=float)
    distance = np.linalg.norm(got_positions - np.asarray(positions, dtype=float), axis=-1)
    if distance.max() > rubric.tol:
        j = int(np.argmax(distance))
        return Verdict(False, f"FK of your local pose puts joint {j} {distance.max():.4g} m from its position",
                       float(distance.max()), "m")
    angles = rotation_angles(got_orientations, want / np.linalg.norm(want, axis=-1, keepdims=True))
    if angles.max() > rubric.angle_tol:
        j = int(np.argmax(angles))
        return Verdict(False, f"FK of your local pose turns joint {j} {np.degrees(angles.max()):.4g}° from its orientation",
                       float(angles.max()), "rad")
    return Verdict(True, error=float(distance.max()), unit="m")


def compare_channels(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """Channel values (C,) of ``(channels, translation, rotation, offset)``: the rotation channels give the
    rotation back (``angle_tol`` rad, either sign), the position channels ``translation - offset`` (``tol``)."""
    channels, translation, rotation_q, offset = case.args
    values = array_of(received, (len(channels),), "the channel values")
    order = "".join(c[0] for c in channels if c.endswith("rotation"))
    q = _euler_quat(order, np.array([v for c, v in zip(channels, values) if c.endswith("rotation")]))
    want = np.asarray(rotation_q, dtype=float)
    angle = float(rotation_angles(q, want / np.linalg.norm(want)))
    if angle > rubric.angle_tol:
        return Verdict(False, f"the rotation channels give a rotation {np.degrees(angle):.4g}° from the joint's", angle, "rad")
    shift = np.asarray(translation, dtype=float) - np.asarray(offset, dtype=float)
    for c, v in zip(channels, values):
        if c.endswith("position") and abs(v - shift["XYZ".index(c[0])]) > rubric.tol:
            return Verdict(False, f"{c} is {v:.6g}; it should be the translation minus the offset")
    return Verdict(True, error=angle, unit="rad")


def compare_joint_path(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """(path, toward_root) exactly: the path in a tree is unique. The outputs travel with the ``data`` codec."""
    if not (isinstance(received, tuple) and len(received) == 2):
        raise Mismatch(f"should return a tuple (path, toward_root), got {describe(received)}")
    path, up = ([x.item() if isinstance(x, np.generic) else x for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
                if isinstance(v, (list, np.ndarray)) else v for v in received)
    want_path, want_up = (list(x) for x in expected)
    if not isinstance(path, list) or [int(p) if isinstance(p, (int, float)) and not isinstance(p, bool) else p
                                      for p in path] != want_path:
        shown = repr(path)[:200] if case.public else "wrong"
        return Verdict(False, f"the path is {shown}" + (f"; it should be {want_path}" if case.public else ""))
    if not isinstance(up, list) or [bool(x) if isinstance(x, (bool, np.bool_)) else x for x in up] != want_up:
        return Verdict(False, "the path is right, but the directions of its steps (toward_root) are not")
    return Verdict(True)


# --- Pinocchio: the end Jacobian's oracle ------------------------------------------------------------

def pinocchio_jacobian(skeleton: dict, pose: tuple[Any, Any], chain: list[int]) -> np.ndarray:
    """The end's Jacobian (3, 3 n) from Pinocchio: a spherical joint per BVH joint placed at its translation;
    Pinocchio's LOCAL_WORLD_ALIGNED joint Jacobian of ``chain[-1]``, whose columns for a spherical joint are
    local angular velocities, turned to world-frame ones (``J_world = J_local Q_j^T``)."""
    import pinocchio as pin

    from ..kinematics.robots import tree_from_joints

    translations, rotations = (np.asarray(x, dtype=float) for x in pose)
    rows = [(f"j{j}", p, pin.JointModelSpherical(), pin.SE3(np.eye(3), translations[j]))
            for j, p in enumerate(skeleton["parents"])]
    model = tree_from_joints("skeleton", rows)
    data = model.createData()
    q = np.concatenate([np.roll(r / np.linalg.norm(r), -1) for r in rotations])   # [x, y, z, w] per joint
    pin.computeJointJacobians(model, data, q)
    J = pin.getJointJacobian(model, data, chain[-1] + 1, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    blocks = []
    for j in chain[:-1]:
        v = model.joints[j + 1].idx_v
        blocks.append(J[:, v:v + 3] @ data.oMi[j + 1].rotation.T)
    return np.hstack(blocks)


def finite_difference_jacobian(skeleton: dict, pose: tuple[Any, Any], chain: list[int], eps: float = 1e-6) -> np.ndarray:
    """The end's Jacobian (3, 3 n) by central differences of :func:`turn_world` about the world's axes."""
    parents = skeleton["parents"]
    translations, rotations = (np.asarray(x, dtype=float) for x in pose)
    orientations = fk_local(parents, translations, rotations)[1]
    columns = []
    for j in chain[:-1]:
        for axis in np.eye(3):
            ends = [fk_local(parents, translations, turn_world(parents, rotations, orientations, j,
                                                               _rotvec_quat(s * eps * axis)))[0][chain[-1]]
                    for s in (1.0, -1.0)]
            columns.append((ends[0] - ends[1]) / (2 * eps))
    return np.array(columns).T


def _pinocchio_oracle(case: Case, ctx: CaseContext) -> np.ndarray:
    return pinocchio_jacobian(*case.args)


def _rotations_shape(case: Case, ctx: CaseContext) -> np.ndarray:
    """What an IK solver's expected output needs to be for ``ik_pose``, which judges properties: its shape
    (M, 4). Running the master's solver for it would double the grading time of the slowest functions."""
    return np.zeros(np.shape(case.args[1][1]))


# --- misconceptions (their hints are in misconceptions.HINTS) ----------------------------------------

def _ik_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``ik_not_unit`` or ``ik_moved_off_chain`` on finite rotations of the right shape."""
    _, (_, rotations_in), chain, _ = case.args
    if not isinstance(received, np.ndarray) or received.shape != np.shape(rotations_in) or not np.all(np.isfinite(received)):
        return None
    norms = np.linalg.norm(received, axis=-1)
    if np.abs(norms - 1).max() > 1e-6 and norms.min() > 1e-12:
        return "ik_not_unit"
    rotations_in = np.asarray(rotations_in, dtype=float)
    off = [j for j in range(len(received)) if j not in set(chain[:-1])]
    if off and norms.min() > 1e-12 and rotation_angles(received[off] / norms[off, None], rotations_in[off]).max() > 1e-9:
        return "ik_moved_off_chain"
    return None


def _jacobian_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``ik_jacobian_local_axes`` when each block is the right one times Q_j, ``ik_jacobian_sign`` when negated."""
    if not isinstance(received, np.ndarray) or not isinstance(expected, np.ndarray) or received.shape != expected.shape:
        return None
    skeleton, pose, chain = case.args
    orientations = fk_local(skeleton["parents"], *pose)[1]
    local = np.hstack([expected[:, 3 * k:3 * k + 3] @ geo.quat_to_matrix(orientations[j]) for k, j in enumerate(chain[:-1])])
    tol = max(rubric.tol, 1e-6) * (1 + float(np.abs(expected).max(initial=0.0)))
    if np.abs(received - local).max() <= tol and np.abs(local - expected).max() > tol:
        return "ik_jacobian_local_axes"
    if np.abs(received + expected).max() <= tol and np.abs(expected).max() > tol:
        return "ik_jacobian_sign"
    return None


def _two_bone_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``ik_pole_side`` when the answer is the right one with b' mirrored across the line a-target."""
    if not isinstance(received, np.ndarray) or received.shape != (3, 3) or not np.all(np.isfinite(received)):
        return None
    verdict = compare_two_bone(case, expected, received, rubric)
    if verdict.passed or "bends away from the pole" not in verdict.message:
        return None
    return "ik_pole_side"


def _local_pose_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``ik_translation_world_frame`` when the translations are differences of global positions."""
    parents, positions, _ = case.args
    if not (isinstance(received, tuple) and len(received) == 2 and isinstance(received[0], np.ndarray)):
        return None
    positions = np.asarray(positions, dtype=float)
    world = np.array([positions[j] - positions[p] if p >= 0 else positions[j] for j, p in enumerate(parents)])
    right = np.asarray(expected[0], dtype=float)
    if received[0].shape == world.shape and np.abs(received[0] - world).max() < 1e-6 and np.abs(world - right).max() > 1e-6:
        return "ik_translation_world_frame"
    return None


DETECTORS = {"ccd_ik": (_ik_detector,), "jacobian_ik": (_ik_detector,), "end_jacobian": (_jacobian_detector,),
             "two_bone_ik": (_two_bone_detector,), "global_to_local": (_local_pose_detector,)}


# --- the picture of a failed IK case ------------------------------------------------------------------

def chain_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The chain before (the case's pose, solid) and after (FK of the returned rotations, dashed), the target
    and the reach error in the title; None when the answer is not rotations of the right shape."""
    from .. import figures  # matplotlib, only where a picture is drawn

    skeleton, (translations, rotations_in), chain, target = case.args
    got = figures.finite(received, np.shape(rotations_in))
    if got is None or np.any(np.linalg.norm(got, axis=-1) < 1e-12):
        return None
    parents = skeleton["parents"]
    before = fk_local(parents, translations, rotations_in)[0][chain]
    after = fk_local(parents, translations, got)[0][chain]
    target = np.asarray(target, dtype=float)
    plt = figures.pyplot()
    fig = plt.figure(figsize=(4.6, 4.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*before.T, "-", color="tab:blue", marker="o", ms=3.5, lw=2, label="before")
    ax.plot(*after.T, "--", color="tab:red", marker="o", ms=3.5, lw=2, label="yours")
    ax.scatter(*target, color="black", marker="x", s=60, label="target")
    both = np.vstack([before, after, target])
    center, radius = both.mean(axis=0), max(float(np.abs(both - both.mean(axis=0)).max()) * 1.1, 0.05)
    ax.set(xlim=(center[0] - radius, center[0] + radius), ylim=(center[1] - radius, center[1] + radius),
           zlim=(center[2] - radius, center[2] + radius))
    ax.set_title(f"{rubric.name}: {case.label}\nthe end {np.linalg.norm(after[-1] - target):.3g} m from the target",
                 fontsize=figures.FONT)
    ax.legend(fontsize=figures.FONT, loc="upper left", frameon=False)
    fig.tight_layout()
    return figures.figure_png(fig)


# --- the audit's independent answers ------------------------------------------------------------------

def _scipy_global_to_local(parents: list[int], positions: Any, orientations: Any) -> tuple[np.ndarray, np.ndarray]:
    R = rotation()
    positions = np.asarray(positions, dtype=float)
    Q = R.from_quat(np.roll(np.asarray(orientations, dtype=float), -1, axis=-1))
    translations, quats = positions.copy(), Q.as_quat()
    for j, p in enumerate(parents):
        if p >= 0:
            translations[j] = Q[p].inv().apply(positions[j] - positions[p])
            quats[j] = (Q[p].inv() * Q[j]).as_quat()
    q = to_wxyz(quats, axis=-1)
    return translations, np.where(q[:, :1] < 0, -q, q)


def _scipy_channels(channels: list[str], translation: Any, rotation_q: Any, offset: Any) -> Any:
    order = "".join(c[0] for c in channels if c.endswith("rotation"))
    if len(order) != 3 or len(set(order)) != 3:
        return invalid("three different rotation channels")
    turned = rotation().from_quat(np.roll(np.asarray(rotation_q, dtype=float), -1))
    angles = dict(zip(order, turned.as_euler(order, degrees=True)))
    shift = np.asarray(translation, dtype=float) - np.asarray(offset, dtype=float)
    return np.array([angles[c[0]] if c.endswith("rotation") else shift["XYZ".index(c[0])] for c in channels])


def _parent_walk_path(skeleton: dict, start: str, end: str) -> tuple[list[int], list[bool]]:
    """The path by sets of ancestors (the master walks both chains to the root and trims them)."""
    parents, names = skeleton["parents"], skeleton["names"]
    a, b = names.index(start), names.index(end)
    ancestors_b = {b}
    k = b
    while parents[k] >= 0:
        k = parents[k]
        ancestors_b.add(k)
    up = [a]
    while up[-1] not in ancestors_b:
        up.append(parents[up[-1]])
    down = [b]
    while down[-1] != up[-1]:
        down.append(parents[down[-1]])
    return up + down[-2::-1], [True] * (len(up) - 1) + [False] * (len(down) - 1)


INDEPENDENT = {**answers({
    "global_to_local": _scipy_global_to_local,
    "local_to_channels": _scipy_channels,
    "joint_path": _parent_walk_path,
    # judged by properties of the answer: only the shape of these is used
    "two_bone_ik": lambda a, b, c, target, pole: np.zeros((3, 3)),
    "ccd_ik": lambda skeleton, pose, chain, target: np.zeros(np.shape(pose[1])),
    "jacobian_ik": lambda skeleton, pose, chain, target: np.zeros(np.shape(pose[1])),
}), "end_jacobian": _pinocchio_oracle}


# --- a foot pinned over a clip (pin_foot) -------------------------------------------------------------
# Its cases are frames of the course's BVH clips (``ctx.data``/bvh, notebook 04's), cut to the legs so that
# the student's IK runs on 11 joints rather than 25 (every student's grading pays for these cases), and an
# unseen skeleton's smooth synthetic clip.

#: The clips the cases read, from the course data folder: GAMES-105's, notebook 04's (``data/bvh/README.md``).
PIN_CLIPS = ("walk60", "run_forward")


@functools.lru_cache(maxsize=4)
def _read_clip(path: str) -> tuple[dict, np.ndarray]:
    """(skeleton, motion (F, C)) of a BVH file, by the regular-expression reader of notebook 04's answers."""
    read = read_bvh(Path(path).read_text(encoding="utf-8"))
    if isinstance(read, Raised):
        raise UsageError(f"{path}: not a BVH clip the course can read ({read.evalue})")
    return read[0], read[1]


def _channels_local(skeleton: dict, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local translations (M, 3) and rotations (M, 4) of one BVH frame (C,): offsets plus position channels,
    rotation channels multiplied in listed order (degrees). numpy only: a student's light install has no scipy."""
    translations, rotations, start = np.array(skeleton["offsets"], dtype=float), [], 0
    for j, channels in enumerate(skeleton["channels"]):
        values = frame[start:start + len(channels)]
        start += len(channels)
        for c, v in zip(channels, values):
            if c.endswith("position"):
                translations[j, "XYZ".index(c[0])] += v
        rotations.append(_euler_quat("".join(c[0] for c in channels if c.endswith("rotation")),
                                     np.array([v for c, v in zip(channels, values) if c.endswith("rotation")])))
    return translations, np.array(rotations)


def legs_clip(data: Path, name: str, first: int, count: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """``count`` frames from ``first`` of ``<data>/bvh/<name>.bvh`` cut to its lower body (the root and the
    subtrees of its children named ``*Hip``): (skeleton, translations (F, M, 3), rotations (F, M, 4)), each
    quaternion on the side of the frame before's (a clip as notebook 04's ``local_pose`` gives it). A copy of
    what the process cut once: every student's grading draws the same windows again."""
    if not (data / "bvh" / f"{name}.bvh").is_file():
        raise UsageError(f"pin_foot's cases read the clip {name}.bvh from the course data folder's bvh/ "
                         f"({data}), which does not have it: restore the data folder (kinegrade release writes "
                         "assignments/data; a student's copy keeps it beside the notebooks)")
    legs, translations, rotations = _legs_clip(str(data / "bvh" / f"{name}.bvh"), first, count)
    return ({"names": list(legs["names"]), "parents": list(legs["parents"]), "offsets": legs["offsets"].copy(),
             "channels": [list(c) for c in legs["channels"]]}, translations.copy(), rotations.copy())


@functools.lru_cache(maxsize=16)
def _legs_clip(path: str, first: int, count: int) -> tuple[dict, np.ndarray, np.ndarray]:
    skeleton, motion = _read_clip(path)
    parents = skeleton["parents"]
    keep = [0]
    for j in range(1, len(parents)):
        top = j
        while parents[top] > 0:
            top = parents[top]
        if skeleton["names"][top].endswith("Hip"):
            keep.append(j)
    index = {j: k for k, j in enumerate(keep)}
    legs = {"names": [skeleton["names"][j] for j in keep], "parents": [index.get(parents[j], -1) for j in keep],
            "offsets": np.asarray(skeleton["offsets"], dtype=float)[keep],
            "channels": [list(skeleton["channels"][j]) for j in keep]}
    poses = [_channels_local(skeleton, frame) for frame in motion[first:first + count]]
    translations = np.array([t[keep] for t, _ in poses])
    rotations = np.array([r[keep] for _, r in poses])
    for f in range(1, len(rotations)):
        rotations[f] *= np.where(np.sum(rotations[f] * rotations[f - 1], axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return legs, translations, rotations


#: The stances of each toe in the clips, (first frame, frames): the runs of frames where it moves slower than
#: 0.5 m/s (by FK of the clip, which tests/test_inverse_kinematics.py redoes), the first stance of walk60's left
#: toe left out (6 frames at the clip's start).
STANCES = {("walk60", "l"): ((41, 37), (113, 37)), ("walk60", "r"): ((5, 37), (77, 37), (149, 33)),
           ("run_forward", "l"): ((26, 12),), ("run_forward", "r"): ((2, 13),)}


def _pin_row(label: str, data: Path, clip: str, side: str, end: str, window: tuple[int, int],
             pinned: tuple[int, int], public: bool = False, tags: tuple[str, ...] = ()) -> CaseRow:
    """A case on a window (first frame, frames) of a clip's legs: the chain from ``side``'s hip to ``end``
    (``Ankle`` or ``ToeJoint``), the frames ``pinned`` (first, count) of the window pinned."""
    skeleton, translations, rotations = legs_clip(data, clip, *window)
    names = skeleton["names"]
    chain = chain_of(skeleton, names.index(side + end), {"Ankle": 3, "ToeJoint": 4}[end])   # from the hip
    return CaseRow(label, (skeleton, (translations, rotations), chain, list(range(pinned[0], pinned[0] + pinned[1]))),
                   public=public, tags=("clip", clip, *tags))


def smooth_clip(rng: np.random.Generator, skeleton: dict, frames: int, turn: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """A smooth clip of a skeleton: every joint turning at a constant rate from a random pose (at most ``turn``
    rad over the clip), the root drifting 5 cm; quaternions on the side of the frame before's."""
    start = random_pose(rng, skeleton)
    rates = np.array([geo.random_unit(rng) for _ in skeleton["names"]]) * turn / max(frames - 1, 1)
    drift = geo.random_unit(rng) * 0.05 / max(frames - 1, 1)
    translations = np.repeat(start[0][None], frames, axis=0)
    translations[:, 0] += np.arange(frames)[:, None] * drift
    rotations = np.array([[_mul(start[1][j], _rotvec_quat(f * rates[j])) for j in range(len(rates))]
                          for f in range(frames)])
    return translations, rotations


def _pin_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield _pin_row("walk60's legs, the left toe held over 8 frames of its stance", ctx.data, "walk60", "l",
                   "ToeJoint", (38, 12), (2, 8), public=True)
    # public: an answer started from the frame before's drifts along the chain here until a joint jumps
    yield _pin_row("run_forward's legs (joints in another order), the left toe held", ctx.data, "run_forward", "l",
                   "ToeJoint", (26, 8), (1, 6), public=True)
    # a walk's stance leg is all but straight at the ankle, where CCD creeps: the run's knee is bent
    yield _pin_row("run_forward's legs, the right ankle held (two bones)", ctx.data, "run_forward", "r", "Ankle",
                   (2, 10), (1, 8), tags=("ankle",))
    yield _pin_row("walk60's legs, pinned from the window's first frame to its last", ctx.data, "walk60", "r",
                   "ToeJoint", (84, 6), (0, 6), tags=("whole",))
    yield _pin_row("walk60's legs, a single pinned frame", ctx.data, "walk60", "l", "ToeJoint", (44, 3), (1, 1),
                   tags=("single",))
    skeleton = random_skeleton(rng, 9, end_sites=2)
    chain = chain_of(skeleton, _leaves(skeleton)[0], 4)
    translations, rotations = smooth_clip(rng, skeleton, 8)
    yield CaseRow("an unseen skeleton's smooth clip, an End Site held", (skeleton, (translations, rotations), chain,
                                                                          list(range(1, 7))), tags=("unseen",))


def _pin_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    """Stances of either foot of either clip: a window of 2-8 pinned frames inside one, a frame before it."""
    for i in range(n):
        clip, side = PIN_CLIPS[int(rng.integers(2))], "lr"[int(rng.integers(2))]
        stances = STANCES[clip, side]
        first, length = stances[int(rng.integers(len(stances)))]
        count = int(rng.integers(2, min(8, length - 2) + 1))
        start = first + int(rng.integers(1, length - count))   # a frame of the stance before and after the pinned ones
        yield _pin_row(f"random stance #{i}", ctx.data, clip, side, "ToeJoint", (start - 1, count + 2), (1, count))


def compare_pinned(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """Rotations (F, M, 4) ``pin_foot`` returned for ``(skeleton, (translations, rotations), chain, frames)``:
    unit; every frame off ``frames`` and every joint off ``chain[:-1]`` the clip's (up to sign, 1e-9 rad); on
    each pinned frame the end (FK of them) within ``tol`` m of the clip's end at ``frames[0]`` beyond
    :func:`reach_bound`; and into each pinned frame f (from f - 1), each turning joint's step (the angle of
    R_{f-1}^-1 R_f) at most the clip's own step plus ``angle_tol`` rad."""
    skeleton, (translations, clip), chain, frames = case.args
    translations, clip = np.asarray(translations, dtype=float), np.asarray(clip, dtype=float)
    rotations = array_of(received, clip.shape, "the rotations")
    norms = np.linalg.norm(rotations, axis=-1)
    f, j = np.unravel_index(int(np.argmax(np.abs(norms - 1))), norms.shape)
    if abs(norms[f, j] - 1) > 1e-6:
        return Verdict(False, f"the rotations should be unit quaternions; frame {f}, joint {j} has norm "
                              f"{norms[f, j]:.6g} (normalise after composing)")
    unit = rotations / norms[..., None]
    pinned, moving = set(frames), set(chain[:-1])
    kept = np.array([[not (f in pinned and j in moving) for j in range(clip.shape[1])] for f in range(len(clip))], bool)
    turned = np.where(kept, rotation_angles(unit, clip), 0.0)
    if turned.max() > 1e-9:
        f, j = np.unravel_index(int(np.argmax(turned)), turned.shape)
        name, angle = skeleton["names"][j], np.degrees(turned.max())
        if f in pinned:
            return Verdict(False, f"joint {j} ({name}) is off the chain but turned by {angle:.3g}° on frame {f}: "
                                  "only chain[:-1] may turn")
        return Verdict(False, f"frame {f} is not pinned, but joint {j} ({name}) turned by {angle:.3g}° there: "
                              "the frames off `frames` are the clip's")
    parents, lengths, end = skeleton["parents"], bone_lengths(translations[frames[0]], chain), chain[-1]
    target = fk_local(parents, translations[frames[0]], clip[frames[0]])[0][end]
    worst = (0.0, frames[0])
    for f in frames:
        positions = fk_local(parents, translations[f], unit[f])[0]
        miss = (float(np.linalg.norm(positions[end] - target))
                - reach_bound(float(np.linalg.norm(target - positions[chain[0]])), lengths))
        worst = max(worst, (miss, f))
    if worst[0] > rubric.tol:
        return Verdict(False, f"at frame {worst[1]} the end ({skeleton['names'][end]}) is {worst[0]:.4g} m from where "
                              f"it is at the first pinned frame ({frames[0]}): it should stay there", worst[0], "m")
    steps = [f for f in frames if f > 0]
    if steps:
        ours = rotation_angles(unit[steps][:, chain[:-1]], unit[[f - 1 for f in steps]][:, chain[:-1]])
        theirs = rotation_angles(clip[steps][:, chain[:-1]], clip[[f - 1 for f in steps]][:, chain[:-1]])
        excess = ours - theirs
        if excess.max() > rubric.angle_tol:
            k, i = np.unravel_index(int(np.argmax(excess)), excess.shape)
            j = chain[i]
            return Verdict(False, f"a jump: from frame {steps[k] - 1} to {steps[k]} joint {j} ({skeleton['names'][j]}) "
                                  f"turns by {np.degrees(ours[k, i]):.3g}°, the clip's by {np.degrees(theirs[k, i]):.3g}° "
                                  f"(at most {np.degrees(rubric.angle_tol):.3g}° more is allowed)",
                           float(excess.max()), "rad")
    return Verdict(True, error=max(worst[0], 0.0), unit="m")


def _pin_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``ik_pin_moving_target`` when the answer is the clip itself (the foot held where it is at each frame), and
    the clip's foot moves by more than ``tol``; ``ik_not_unit`` for finite rotations off unit norm."""
    skeleton, (translations, clip), chain, frames = case.args
    clip = np.asarray(clip, dtype=float)
    if not isinstance(received, np.ndarray) or received.shape != clip.shape or not np.all(np.isfinite(received)):
        return None
    norms = np.linalg.norm(received, axis=-1)
    if norms.min() < 1e-12:
        return None
    if np.abs(norms - 1).max() > 1e-6:
        return "ik_not_unit"
    if rotation_angles(received / norms[..., None], clip).max() > 1e-9:
        return None
    parents, end = skeleton["parents"], chain[-1]
    path = np.array([fk_local(parents, translations[f], clip[f])[0][end] for f in frames])
    return "ik_pin_moving_target" if np.linalg.norm(path - path[0], axis=-1).max() > rubric.tol else None


def pin_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The end's path over the pinned frames in the clip (solid) and with the returned rotations (dashed), the
    point it should stay on, and the worst distance from it in the title; None for a malformed answer."""
    from .. import figures  # matplotlib, only where a picture is drawn

    skeleton, (translations, clip), chain, frames = case.args
    got = figures.finite(received, np.shape(clip))
    if got is None or np.any(np.linalg.norm(got, axis=-1) < 1e-12):
        return None
    parents, end = skeleton["parents"], chain[-1]
    theirs = np.array([fk_local(parents, translations[f], clip[f])[0][end] for f in frames])
    ours = np.array([fk_local(parents, translations[f], got[f])[0][end] for f in frames])
    plt = figures.pyplot()
    fig = plt.figure(figsize=(4.6, 4.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*theirs.T, "-", color="tab:blue", marker="o", ms=3, lw=2, label="the clip's")
    ax.plot(*ours.T, "--", color="tab:red", marker="o", ms=3, lw=2, label="yours")
    ax.scatter(*theirs[0], color="black", marker="x", s=60, label="where it should stay")
    both = np.vstack([theirs, ours])
    center, radius = both.mean(axis=0), max(float(np.abs(both - both.mean(axis=0)).max()) * 1.1, 0.02)
    ax.set(xlim=(center[0] - radius, center[0] + radius), ylim=(center[1] - radius, center[1] + radius),
           zlim=(center[2] - radius, center[2] + radius))
    ax.set_title(f"{rubric.name}: {case.label}\nthe end up to {np.linalg.norm(ours - theirs[0], axis=-1).max():.3g} m "
                 "from where it should stay", fontsize=figures.FONT)
    ax.legend(fontsize=figures.FONT, loc="upper left", frameon=False)
    fig.tight_layout()
    return figures.figure_png(fig)


NOTEBOOK = NotebookModule(
    cases={**CASES, "pin_foot": CaseGenerator(_pin_fixed, _pin_random)},
    independent={**INDEPENDENT, **answers({"pin_foot": lambda skeleton, clip, chain, frames: np.zeros(np.shape(clip[1]))})},
    detectors={**DETECTORS, "pin_foot": (_pin_detector,)},
    misconceptions=hints("ik_not_unit", "ik_moved_off_chain", "ik_jacobian_local_axes", "ik_jacobian_sign",
                         "ik_pole_side", "ik_translation_world_frame", "ik_pin_moving_target"),
    comparators={"ik_pose": Comparison(compare_ik_pose, shows_expected=False),
                 "ik_two_bone": Comparison(compare_two_bone, shows_expected=False),
                 "ik_local_pose": Comparison(compare_local_pose), "ik_channels": Comparison(compare_channels),
                 "ik_joint_path": Comparison(compare_joint_path),
                 "ik_pinned": Comparison(compare_pinned, shows_expected=False)},
    codecs={"joint_path": "data"},
    # every case of a solver is a run of it (about 0.1 s; pin_foot's a run per pinned frame): the audit's dense
    # test gets 10 random ones per seed (5 of pin_foot's)
    dense={"ccd_ik": 10, "jacobian_ik": 10, "pin_foot": 5},
    pictures={"ccd_ik": chain_picture, "jacobian_ik": chain_picture, "pin_foot": pin_picture},
    oracles={"pinocchio_jacobian": CourseOracle(_pinocchio_oracle, "array",
                                                "computes the end Jacobian of a (skeleton, pose, chain) case"),
             "ik_shape": CourseOracle(_rotations_shape, "ik_pose", "gives the shape of an IK solver's rotations"),
             "pin_shape": CourseOracle(_rotations_shape, "ik_pinned", "gives the shape of a clip's rotations")})
