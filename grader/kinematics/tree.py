"""The kinematic tree: the course's robot format, as a typed value, and the one table of joint types.

A tree is what students' ``forward_kinematics(tree, q)`` receives, as JSON data::

    {"name": str, "nq": int,
     "joints": [{"name", "parent", "type", "placement": {"rotation", "translation"}, "idx_q", "nq", "axis"?}]}

``parent`` indexes the list (-1 is the world); ``placement`` is the joint frame in its parent
joint's frame (rotation (3, 3), translation (3,)); ``axis`` (3,), in the joint's own frame, only
for revolute and prismatic joints. The grader reads trees as :class:`KinematicTree` (``from_json``
checks all of the above) and hands them on as ``to_json()`` data.

Configuration layout per joint type (the course's, not Pinocchio's): revolute ``[theta]``,
prismatic ``[d]``, spherical ``[q_w, q_x, q_y, q_z]``, free_flyer ``[t_x, t_y, t_z, q_w, q_x, q_y,
q_z]``, planar ``[x, y, theta]``, translation ``[x, y, z]``. :data:`JOINT_TYPES` is the only place
that goes through the joint types: each one's size, motion, random configuration and Pinocchio
configuration (``[x, y, z, w]`` quaternions, ``(cos, sin)`` for unbounded angles) and its
configurations at rest and at its limits. Conventions:
column vectors, active rotations, radians, metres.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RobotModelError
from . import geometry as geo

__all__ = ["Joint", "KinematicTree", "JointType", "JOINT_TYPES", "random_configuration"]

Motion = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Joint:
    """One joint of a tree; ``placement_*`` is its frame in its parent joint's frame."""

    name: str
    parent: int
    type: str
    placement_rotation: tuple[tuple[float, float, float], ...]
    placement_translation: tuple[float, float, float]
    idx_q: int
    nq: int
    axis: tuple[float, float, float] | None = None

    def motion(self, v: np.ndarray) -> Motion:
        """The joint's own motion ``T_q`` (rotation (3, 3), translation (3,)) for its configuration ``v``."""
        return JOINT_TYPES[self.type].motion(self, np.asarray(v, dtype=float))

    @property
    def placement(self) -> Motion:
        """The placement as arrays: (rotation (3, 3), translation (3,))."""
        return np.array(self.placement_rotation, dtype=float), np.array(self.placement_translation, dtype=float)

    def to_json(self) -> dict[str, Any]:
        entry: dict[str, Any] = {
            "name": self.name, "parent": self.parent, "type": self.type,
            "placement": {"rotation": [list(row) for row in self.placement_rotation],
                          "translation": list(self.placement_translation)},
            "idx_q": self.idx_q, "nq": self.nq,
        }
        if self.axis is not None:
            entry["axis"] = list(self.axis)
        return entry


@dataclass(frozen=True)
class KinematicTree:
    """A robot as the course describes it: joints in topological order (a parent before its children)."""

    name: str
    nq: int
    joints: tuple[Joint, ...]

    @property
    def parents(self) -> list[int]:
        return [j.parent for j in self.joints]

    def to_json(self) -> dict[str, Any]:
        """The JSON data students receive (see the module docstring)."""
        return {"name": self.name, "nq": self.nq, "joints": [j.to_json() for j in self.joints]}

    @classmethod
    def from_json(cls, data: Any) -> KinematicTree:
        """A tree from its JSON data, every field checked; a :class:`RobotModelError` says what is wrong."""
        if not isinstance(data, dict) or not isinstance(data.get("name"), str) or not isinstance(data.get("joints"), list):
            raise RobotModelError("a kinematic tree is a dict with a `name` (str) and a `joints` list")
        name, joints, idx_q = data["name"], [], 0
        for k, entry in enumerate(data["joints"]):
            joint = _joint(entry, k, idx_q, f"tree {name!r}, joint {k}")
            joints.append(joint)
            idx_q += joint.nq
        if data.get("nq") != idx_q or isinstance(data.get("nq"), bool):
            raise RobotModelError(f"tree {name!r}: nq is {data.get('nq')!r}, but its joints need {idx_q}")
        return cls(name, idx_q, tuple(joints))


def _floats(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RobotModelError(f"{where} should be numbers of shape {shape}") from exc
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise RobotModelError(f"{where} should be finite numbers of shape {shape}, got shape {array.shape}")
    return array


def _joint(entry: Any, k: int, idx_q: int, where: str) -> Joint:
    if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
        raise RobotModelError(f"{where}: a joint is a dict with a `name` (str)")
    where = f"{where} ({entry['name']})"
    kind = entry.get("type")
    if kind not in JOINT_TYPES:
        raise RobotModelError(f"{where}: type {kind!r} is unknown; known: {', '.join(JOINT_TYPES)}")
    parent = entry.get("parent")
    if not isinstance(parent, int) or isinstance(parent, bool) or not -1 <= parent < k:
        raise RobotModelError(f"{where}: parent must be -1 (the world) or the index of an earlier joint, got {parent!r}")
    if entry.get("idx_q") != idx_q or entry.get("nq") != JOINT_TYPES[kind].nq:
        raise RobotModelError(f"{where}: idx_q and nq should be {idx_q} and {JOINT_TYPES[kind].nq} (a {kind} "
                              f"joint after the ones before it), got {entry.get('idx_q')!r} and {entry.get('nq')!r}")
    placement = entry.get("placement")
    if not isinstance(placement, dict):
        raise RobotModelError(f"{where}: placement should be a dict with rotation and translation")
    rotation = _floats(placement.get("rotation"), (3, 3), f"{where}: placement.rotation")
    translation = _floats(placement.get("translation"), (3,), f"{where}: placement.translation")
    axis = None
    if JOINT_TYPES[kind].has_axis:
        if "axis" not in entry:
            raise RobotModelError(f"{where}: a {kind} joint needs an axis (3,) in its own frame")
        axis = tuple(_floats(entry["axis"], (3,), f"{where}: axis").tolist())
    elif "axis" in entry:
        raise RobotModelError(f"{where}: a {kind} joint has no axis")
    return Joint(entry["name"], parent, kind, tuple(tuple(row) for row in rotation.tolist()),
                 tuple(translation.tolist()), idx_q, JOINT_TYPES[kind].nq, axis)


@dataclass(frozen=True)
class JointType:
    """Everything that depends on a joint's type.

    ``motion(joint, v)``: the joint's motion ``T_q`` as (rotation, translation); ``sample(rng)``: a
    random configuration in the course's layout; ``to_pinocchio(v, unbounded)``: the same
    configuration in Pinocchio's layout (``unbounded``: a continuous joint, stored as cos and sin);
    ``extreme(side, limit)``: the configuration at rest (``side`` 0: zero, identity quaternions) or
    at one end (-1, +1): the joint's ``limit`` where it has one, else -+pi for an angle and -+0.5 for
    a coordinate, with identity rotations."""

    nq: int
    motion: Callable[[Joint, np.ndarray], Motion]
    sample: Callable[[np.random.Generator], np.ndarray]
    to_pinocchio: Callable[[np.ndarray, bool], list[float]]
    extreme: Callable[[int, float | None], list[float]]
    has_axis: bool = False


def _unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    quat = rng.normal(size=4)
    return quat / np.linalg.norm(quat)


def _free_flyer_sample(rng: np.random.Generator) -> np.ndarray:
    quat = _unit_quaternion(rng)  # drawn before the translation: the order fixes every seeded case
    return np.concatenate([rng.uniform(-1.0, 1.0, size=3), quat])


def _axis(joint: Joint) -> np.ndarray:
    return np.array(joint.axis, dtype=float)


def _same(v: np.ndarray, unbounded: bool) -> list[float]:
    return [float(x) for x in v]


def _angle(v: np.ndarray, unbounded: bool) -> list[float]:
    return [float(np.cos(v[0])), float(np.sin(v[0]))] if unbounded else [float(v[0])]


def _end(unlimited: float) -> Callable[[int, float | None], list[float]]:
    """One coordinate at rest (0) or at an end: the limit, else ``unlimited`` times the side."""
    def extreme(side: int, limit: float | None) -> list[float]:
        if side == 0:
            return [0.0]
        return [limit if limit is not None else side * unlimited]
    return extreme


def _coordinates(n: int, rotation: bool) -> Callable[[int, float | None], list[float]]:
    """``n`` coordinates at -+0.5 (or 0), then an identity quaternion when the joint has one."""
    def extreme(side: int, limit: float | None) -> list[float]:
        return [0.5 * side] * n + ([1.0, 0.0, 0.0, 0.0] if rotation else [])
    return extreme


JOINT_TYPES: dict[str, JointType] = {
    "revolute": JointType(
        1, lambda j, v: (geo.axis_angle_to_matrix(_axis(j), v[0]), np.zeros(3)),
        lambda rng: np.array([rng.uniform(-np.pi, np.pi)]), _angle, _end(np.pi), has_axis=True),
    "prismatic": JointType(
        1, lambda j, v: (np.eye(3), v[0] * _axis(j)),
        lambda rng: np.array([rng.uniform(-0.5, 0.5)]), _same, _end(0.5), has_axis=True),
    "spherical": JointType(
        4, lambda j, v: (geo.quat_to_matrix(v), np.zeros(3)),
        _unit_quaternion, lambda v, u: [float(x) for x in (v[1], v[2], v[3], v[0])], _coordinates(0, True)),
    "free_flyer": JointType(
        7, lambda j, v: (geo.quat_to_matrix(v[3:7]), np.array(v[:3], dtype=float)),
        _free_flyer_sample, lambda v, u: [float(x) for x in (v[0], v[1], v[2], v[4], v[5], v[6], v[3])],
        _coordinates(3, True)),
    "planar": JointType(
        3, lambda j, v: (geo.elementary("z", v[2]), np.array([v[0], v[1], 0.0])),
        lambda rng: np.array([*rng.uniform(-1.0, 1.0, size=2), rng.uniform(-np.pi, np.pi)]),
        lambda v, u: [float(v[0]), float(v[1]), float(np.cos(v[2])), float(np.sin(v[2]))], _coordinates(3, False)),
    "translation": JointType(
        3, lambda j, v: (np.eye(3), np.array(v, dtype=float)),
        lambda rng: rng.uniform(-1.0, 1.0, size=3), _same, _coordinates(3, False)),
}


def random_configuration(tree: KinematicTree, rng: np.random.Generator) -> np.ndarray:
    """A random configuration (nq,) of ``tree`` in the course's layout; quaternions are unit."""
    q = np.zeros(tree.nq)
    for joint in tree.joints:
        q[joint.idx_q:joint.idx_q + joint.nq] = JOINT_TYPES[joint.type].sample(rng)
    return q
