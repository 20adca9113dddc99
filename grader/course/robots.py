"""Robots: Pinocchio models from example-robot-data, the kit's tree format, and the FK oracle.

This module is the only place that touches Pinocchio. Everything leaving it is numpy or plain
JSON-able data in the kit's conventions: column vectors, active rotations, radians, quaternions
``[w, x, y, z]`` (Pinocchio stores ``[x, y, z, w]``; the conversion happens here and nowhere else).

Tree format (one dict per robot)::

    {"name": str, "nq": int, "joints": [{"name", "parent", "type", "axis", "placement", "idx_q", "nq"}]}

``parent`` indexes the list (-1 is the world); joint k is Pinocchio's joint k+1; ``placement`` is the
joint frame in its parent joint's frame (``model.jointPlacements``). Configuration layout per joint
type (the kit's, not Pinocchio's): revolute ``[theta]``, prismatic ``[d]``, spherical ``[w, x, y, z]``,
free_flyer ``[t_x, t_y, t_z, q_w, q_x, q_y, q_z]``, planar ``[x, y, theta]``, translation ``[x, y, z]``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotModelError

__all__ = [
    "STUDENT_ROBOTS", "ORACLE_ROBOTS", "JOINT_NQ", "RobotLibrary", "model_to_tree",
    "kit_to_pin_configuration", "pin_fk", "random_configuration", "tree_from_joints",
    "SYNTHETIC_ROBOTS", "synthetic_model", "limit_configuration",
]

#: Robots whose trees ship to students in ``assignments/data/``; ``mixed_joints`` is synthetic.
STUDENT_ROBOTS = ("double_pendulum", "ur5", "panda", "solo12", "kinova", "finger_edu", "mixed_joints")
#: Robots only the grader uses for hidden cases.
ORACLE_ROBOTS = ("pr2", "tiago", "talos", "anymal_c", "baxter", "icub", "double_pendulum_continuous",
                 "hyq", "romeo", "z1")

JOINT_NQ = {"revolute": 1, "prismatic": 1, "spherical": 4, "free_flyer": 7, "planar": 3, "translation": 3}

_AXES = {"X": [1.0, 0.0, 0.0], "Y": [0.0, 1.0, 0.0], "Z": [0.0, 0.0, 1.0]}


def _joint_kind(joint: Any) -> tuple[str, list[float] | None, bool]:
    """(kit type, axis or None, unbounded) of a Pinocchio joint model."""
    name = joint.shortname().removeprefix("JointModel")
    if name in ("RX", "RY", "RZ"):
        return "revolute", _AXES[name[1]], False
    if name in ("RUBX", "RUBY", "RUBZ"):
        return "revolute", _AXES[name[3]], True
    if name == "RevoluteUnaligned":
        return "revolute", [float(a) for a in joint.extract().axis], False
    if name in ("PX", "PY", "PZ"):
        return "prismatic", _AXES[name[1]], False
    if name == "PrismaticUnaligned":
        return "prismatic", [float(a) for a in joint.extract().axis], False
    simple = {"FreeFlyer": "free_flyer", "Spherical": "spherical", "Planar": "planar",
              "Translation": "translation"}
    if name in simple:
        return simple[name], None, False
    raise RobotModelError(f"joint type {name} is not part of the kit's tree format; "
                          f"supported: revolute, prismatic, spherical, free_flyer, planar, translation")


def model_to_tree(model: Any, name: str) -> dict:
    """The kit's tree dict of a Pinocchio model (see the module docstring)."""
    joints, idx_q = [], 0
    for i in range(1, model.njoints):
        kind, axis, _ = _joint_kind(model.joints[i])
        M = model.jointPlacements[i]
        entry = {
            "name": str(model.names[i]),
            "parent": int(model.parents[i]) - 1,
            "type": kind,
            "placement": {"rotation": np.asarray(M.rotation).tolist(),
                          "translation": np.asarray(M.translation).tolist()},
            "idx_q": idx_q,
            "nq": JOINT_NQ[kind],
        }
        if axis is not None:
            entry["axis"] = axis
        joints.append(entry)
        idx_q += JOINT_NQ[kind]
    return {"name": name, "nq": idx_q, "joints": joints}


def kit_to_pin_configuration(model: Any, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration vector for a configuration ``q`` (nq_kit,) in the kit's layout."""
    q = np.asarray(q, dtype=float)
    out = np.zeros(model.nq)
    k = 0
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind, _, unbounded = _joint_kind(joint)
        n, j = JOINT_NQ[kind], joint.idx_q
        v = q[k:k + n]
        if kind == "revolute" and unbounded:
            out[j:j + 2] = [np.cos(v[0]), np.sin(v[0])]
        elif kind == "spherical":
            out[j:j + 4] = [v[1], v[2], v[3], v[0]]
        elif kind == "free_flyer":
            out[j:j + 7] = [v[0], v[1], v[2], v[4], v[5], v[6], v[3]]
        elif kind == "planar":
            out[j:j + 4] = [v[0], v[1], np.cos(v[2]), np.sin(v[2])]
        else:
            out[j:j + n] = v
        k += n
    return out


def pin_fk(model: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World placement of every joint, Pinocchio's ``data.oMi[1:]``, for ``q`` in the kit's layout.

    Returns ``(rotations (n, 3, 3), translations (n, 3))``.
    """
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, kit_to_pin_configuration(model, q))
    rotations = np.array([data.oMi[i].rotation for i in range(1, model.njoints)])
    translations = np.array([data.oMi[i].translation for i in range(1, model.njoints)])
    return rotations, translations


def random_configuration(tree: dict, rng: np.random.Generator) -> np.ndarray:
    """A random configuration (nq,) of ``tree`` in the kit's layout; quaternions are unit."""
    q = np.zeros(tree["nq"])
    for joint in tree["joints"]:
        k, kind = joint["idx_q"], joint["type"]
        if kind == "revolute":
            q[k] = rng.uniform(-np.pi, np.pi)
        elif kind == "prismatic":
            q[k] = rng.uniform(-0.5, 0.5)
        elif kind in ("spherical", "free_flyer"):
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            if kind == "spherical":
                q[k:k + 4] = quat
            else:
                q[k:k + 3] = rng.uniform(-1.0, 1.0, size=3)
                q[k + 3:k + 7] = quat
        elif kind == "planar":
            q[k:k + 3] = [*rng.uniform(-1.0, 1.0, size=2), rng.uniform(-np.pi, np.pi)]
        else:
            q[k:k + 3] = rng.uniform(-1.0, 1.0, size=3)
    return q


def limit_configuration(tree: dict[str, Any], model: Any, side: int) -> np.ndarray:
    """A configuration (nq,) of ``tree`` in the kit's layout: ``side`` 0 is q = 0 (identity quaternions);
    -1 / +1 put every bounded revolute and prismatic joint at its lower / upper limit, unbounded
    revolute joints at -+pi, other joints' coordinates at -+0.5 with identity rotations."""
    q = np.zeros(tree["nq"])
    for i, joint in enumerate(tree["joints"], start=1):
        k, kind = joint["idx_q"], joint["type"]
        if kind in ("spherical", "free_flyer"):
            q[k + (3 if kind == "free_flyer" else 0)] = 1.0
            if kind == "free_flyer":
                q[k:k + 3] = 0.5 * side
            continue
        if side == 0:
            continue
        j = model.joints[i].idx_q
        lower, upper = float(model.lowerPositionLimit[j]), float(model.upperPositionLimit[j])
        limit = upper if side > 0 else lower
        # no limits in the URDF (both 0, or huge): a continuous joint, turned half round
        bounded = lower < upper and abs(limit) < 1e3 and not _joint_kind(model.joints[i])[2]
        if kind == "revolute":
            q[k] = limit if bounded else side * np.pi
        elif kind == "prismatic":
            q[k] = limit if bounded else 0.5 * side
        else:
            q[k:k + joint["nq"]] = 0.5 * side
    return q


def tree_from_joints(name: str, joints: list[tuple[str, int, Any, Any]]) -> Any:
    """A Pinocchio model from ``(joint name, parent index or -1, pin.JointModel, pin.SE3)`` rows.

    Used to build synthetic trees with the joint types no example-robot-data robot has.
    """
    import pinocchio as pin

    model = pin.Model()
    model.name = name
    for joint_name, parent, joint_model, placement in joints:
        model.addJoint(parent + 1, joint_model, placement, joint_name)
    return model


@dataclass
class RobotLibrary:
    """Loads example-robot-data models by name, once per library (one library per worker process).

    Models are built from the URDF alone with ``pin.buildModelFromUrdf`` (milliseconds), not with
    meshes. example-robot-data's ``ur3`` entry loads the UR5: names are used as that package defines them.
    """

    _models: dict[str, Any] = field(default_factory=dict)

    def model(self, name: str) -> Any:
        if name not in self._models:
            self._models[name] = synthetic_model(name) if name in _SYNTHETIC_SEEDS else _load_model(name)
        return self._models[name]

    def tree(self, name: str) -> dict:
        return model_to_tree(self.model(name), name)


def _load_model(name: str) -> Any:
    try:
        import example_robot_data as erd
        import pinocchio as pin
        from example_robot_data.robots_loader import getModelPath
    except ImportError as exc:
        raise RobotModelError(f"Pinocchio and example-robot-data are needed to load {name!r}: "
                              f"run `make install` ({exc})") from exc
    loader = erd.ROBOTS.get(name)
    if loader is None:
        raise RobotModelError(f"unknown robot {name!r}; example-robot-data has: {', '.join(sorted(erd.ROBOTS))}")
    if not loader.urdf_filename:
        raise RobotModelError(f"robot {name!r} is described by SDF only; the kit reads URDF models")
    relative = Path(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        path = Path(getModelPath(str(relative))) / relative
        root_joint = (pin.JointModelFreeFlyer(),) if loader.free_flyer else ()
        model = pin.buildModelFromUrdf(str(path), *root_joint)
    except (OSError, ValueError, RuntimeError) as exc:
        raise RobotModelError(f"cannot build robot {name!r} from {relative}: {exc}") from exc
    model_to_tree(model, name)  # fail here, with the joint named, if a joint type is unsupported
    return model


#: Synthetic trees for the joint types no example-robot-data robot has (spherical, planar, translation),
#: used only by the grader; ``mixed_joints`` is the public one students get.
SYNTHETIC_ROBOTS = ("synthetic_mixed",)
_SYNTHETIC_SEEDS = {"synthetic_mixed": 7, "mixed_joints": 3}


def synthetic_model(name: str) -> Any:
    """A fixed synthetic Pinocchio model with every joint type of the tree format.

    ``mixed_joints`` (public) has a free-flyer right below the root; ``synthetic_mixed`` (hidden) has
    one deeper in the tree and also unbounded and unaligned joints.
    """
    import pinocchio as pin

    if name not in _SYNTHETIC_SEEDS:
        raise RobotModelError(f"unknown synthetic robot {name!r}; known: {', '.join(_SYNTHETIC_SEEDS)}")
    rng = np.random.default_rng(_SYNTHETIC_SEEDS[name])

    def placement() -> Any:
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        return pin.SE3(pin.Quaternion(*quat).matrix(), rng.uniform(-0.3, 0.3, size=3))

    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    if name == "mixed_joints":
        rows = [("planar_base", -1, pin.JointModelPlanar(), placement()),
                ("ball", 0, pin.JointModelSpherical(), placement()),
                ("slider", 1, pin.JointModelTranslation(), placement()),
                ("hinge", 2, pin.JointModelRevoluteUnaligned(axis[::-1].copy()), placement()),
                ("floating", 0, pin.JointModelFreeFlyer(), placement()),
                ("rail", 4, pin.JointModelPY(), placement())]
        return tree_from_joints(name, rows)
    rows = [("planar_base", -1, pin.JointModelPlanar(), placement()),
            ("ball", 0, pin.JointModelSpherical(), placement()),
            ("slider", 1, pin.JointModelTranslation(), placement()),
            ("tilted_hinge", 2, pin.JointModelRevoluteUnaligned(axis), placement()),
            ("tilted_rail", 3, pin.JointModelPrismaticUnaligned(axis[::-1].copy()), placement()),
            ("branch_hinge", 1, pin.JointModelRZ(), placement()),
            ("floating", 5, pin.JointModelFreeFlyer(), placement()),
            ("wheel", 6, pin.JointModelRUBY(), placement())]
    return tree_from_joints(name, rows)
